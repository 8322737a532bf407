"""The centred zoom DFT (real GEMMs over ±ν) against a direct DFT with exactly reduced phases, and the
propagation paths that use it against the Bluestein path that does not."""

from fractions import Fraction

import numpy as np
import pytest
import torch

from torchglare import optics
from torchglare.optics.centred_dft import centred_zoom_dft2

TOL = {torch.float32: 2e-6, torch.complex64: 2e-6, torch.float64: 1e-12, torch.complex128: 1e-12}


def _direct_matrix(n: int, m: int, step: float) -> np.ndarray:
    """``E[q, p] = exp(−2πj (q − m//2)·step·(p − n//2))`` with the phase reduced in rational arithmetic."""
    fs = Fraction(step)
    p = np.arange(n) - n // 2
    ph = np.array([[float((fs * (q - m // 2) * int(pp)) % 1) for pp in p] for q in range(m)])
    return np.exp(-2j * np.pi * ph)


def _rel(a, b) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.complex64, torch.complex128])
@pytest.mark.parametrize("n,m", [(16, 5), (17, 6), (64, 33), (65, 32), (40, 129)])
def test_centred_matches_direct_dft(dtype, n, m):
    rng = np.random.default_rng(n * 100 + m)
    x = rng.standard_normal((2, n, n))
    if dtype.is_complex:
        x = x + 1j * rng.standard_normal((2, n, n))
    p = np.arange(n) - n // 2
    r2 = p[None, :] ** 2 + p[:, None] ** 2
    f = np.exp(1j * 0.37 * r2) / (1 + r2) * (1 + 0.3j * np.cos(p)[None, :])  # not even in x: any factor
    steps = (0.0123, 0.031)
    cdt = torch.complex64 if dtype in (torch.float32, torch.complex64) else torch.complex128
    got = centred_zoom_dft2(torch.tensor(x, dtype=dtype), m, torch.tensor(steps, dtype=torch.float64),
                            factor=torch.tensor(f, dtype=cdt)).numpy()
    for i, s in enumerate(steps):
        e = _direct_matrix(n, m, s)
        assert _rel(got[i], e @ (x[i] * f) @ e.T) < TOL[dtype]


def test_centred_without_factor_and_cache_reuse():
    x = torch.randn(3, 31, 31, dtype=torch.float64)
    cache = {}
    a = centred_zoom_dft2(x, 9, 0.02, cache=cache)
    b = centred_zoom_dft2(x, 9, 0.02, cache=cache)
    # the [cos; sin] matrix, and the block plan (none: 31 rows are too few for blocks), built once
    assert sorted(k[0] for k in cache) == ["centred", "decimated"] and torch.equal(a, b)
    assert [v for k, v in cache.items() if k[0] == "decimated"] == [None]
    e = _direct_matrix(31, 9, 0.02)
    assert _rel(a.numpy(), e @ x.numpy() @ e.T) < 1e-12


def test_centred_gradcheck():
    x = torch.randn(9, 9, dtype=torch.complex128, requires_grad=True)
    f = torch.randn(9, 9, dtype=torch.complex128)
    assert torch.autograd.gradcheck(lambda t: centred_zoom_dft2(t, 5, 0.07, factor=f), (x,))
    xr = torch.randn(8, 8, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda t: centred_zoom_dft2(t, 4, 0.05, factor=f[:8, :8]), (xr,))


@pytest.mark.parametrize("method", ["ochoa", "fresnel"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_psf_centred_path_equals_bluestein(method, dtype):
    """psf on a centred window (matrix path → centred DFT) equals the Bluestein zoom DFT of the same sum,
    for one wavelength and for several (per-wavelength steps), real and complex apertures."""
    g = optics.Grid(96, 2.2e-3)
    ap = optics.circular_aperture(g, 1e-3, dtype=dtype)
    ap_c = ap * torch.polar(torch.ones_like(ap), 0.3 * torch.linspace(-1, 1, 96, dtype=dtype)[None, :])
    out = optics.Grid(17, 17 * 0.5e-6)
    for wl in (360e-9, torch.tensor([400e-9, 550e-9, 700e-9], dtype=torch.float64)):
        for a in (ap, ap_c):
            kw = dict(wavelength=wl, method=method, check_sampling="ignore", factor_cache=False)
            fast = optics.psf(a, g, out, algorithm="matmul", **kw)
            ref = optics.psf(a, g, out, algorithm="bluestein", **kw)
            assert fast.dtype == ref.dtype
            assert _rel(fast.numpy(), ref.numpy()) < (5e-6 if dtype == torch.float32 else 1e-11)


def test_off_axis_window_keeps_the_general_path():
    """An offset window (even supersampling) is not centred: the general matrix path serves it, same result
    as Bluestein."""
    g = optics.Grid(64, 2.2e-3)
    ap = optics.circular_aperture(g, 1e-3, dtype=torch.float64)
    out = optics.Grid(9, 9 * 1e-6)
    kw = dict(wavelength=550e-9, supersample=2, check_sampling="ignore", factor_cache=False)
    a = optics.psf(ap, g, out, algorithm="matmul", **kw)
    b = optics.psf(ap, g, out, algorithm="bluestein", **kw)
    assert _rel(a.numpy(), b.numpy()) < 1e-11
