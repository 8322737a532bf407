"""The first axis of the centred zoom DFT by blocks of rows and a rank-P factorisation
(``optics/decimated_dft.py``) against the exact dense ``[cos; sin]`` matrix."""

import math

import numpy as np
import pytest
import torch

from torchglare import optics
from torchglare.optics.centred_dft import centred_dft_matrix, centred_zoom_dft2
from torchglare.optics.decimated_dft import decimated_product_rows, decimated_rows, decimation_plan


@pytest.mark.parametrize("n,m,steps", [(256, 33, 0.0005), (300, 32, 0.0004), (257, 65, (0.0001, 0.00015, 0.0002))])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_kernel_entries_within_bound(n, m, steps, dtype):
    """The plan applied to the identity is the approximated kernel: every entry within the plan's bound
    (at most √2·ε, plus float64 rounding of the evaluation) of the exact one, for block-multiple and
    ragged row counts alike."""
    step = torch.tensor(steps, dtype=torch.float64)
    plan = decimation_plan(n, m, step, torch.float64, force=True,
                           tolerance=torch.finfo(dtype).eps)
    assert plan is not None and plan.rank < plan.block
    assert plan.error_bound <= math.sqrt(2.0) * torch.finfo(dtype).eps
    cs = centred_dft_matrix(n, m, step, torch.float64)
    eye = torch.eye(n, dtype=torch.float64)
    approx = decimated_rows(eye, plan, cs)
    err = float((approx - cs).abs().max())
    assert err <= plan.error_bound * 1.01 + 64 * 2.0**-52
    # and the bound is not vacuous: a lower rank misses it (float32's tolerance: above float64 rounding)
    if dtype == torch.float32 and plan.rank > 1:
        lower = decimation_plan(n, m, step, torch.float64, force=True, tolerance=plan.error_bound * 4)
        if lower is not None and lower.block == plan.block and lower.rank < plan.rank:
            assert float((decimated_rows(eye, lower, cs) - cs).abs().max()) > 64 * 2.0**-52 + plan.error_bound


@pytest.mark.parametrize("n", [256, 301])
def test_product_rows_match_dense(n):
    """Real field × complex factor, chunked product (several chunks) = the dense matrix on x·factor."""
    import torchglare.optics.decimated_dft as dd

    rng = np.random.default_rng(n)
    step = torch.tensor([0.0011, 0.0023], dtype=torch.float64)[:, None]  # (K, 1) against a (K, B, N, N) batch
    x = torch.tensor(rng.random((3, n, n)))
    f = torch.polar(torch.tensor(rng.random((2, 1, n, n))), torch.tensor(rng.random((2, 1, n, n)) * 6))
    plan = decimation_plan(n, 17, step, torch.float64, force=True)
    cs = centred_dft_matrix(n, 17, step, torch.float64)
    old, dd._CHUNK_BYTES = dd._CHUNK_BYTES, 1  # one block per chunk
    try:
        got = decimated_product_rows(x, f.real.contiguous(), f.imag.contiguous(), plan, cs)
    finally:
        dd._CHUNK_BYTES = old
    g = x * f
    want = torch.stack([cs @ g.real, cs @ g.imag], dim=-3)
    bound = plan.error_bound * float(g.abs().sum(-2).max())
    assert got.shape == want.shape == (2, 3, 2, 2 * (17 // 2 + 1), n)
    assert float((got - want).abs().max()) <= 1.01 * bound + 1e-12


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.complex64, torch.complex128])
def test_zoom_dft_decimated_vs_exact(dtype):
    """``decimate="force"`` against ``decimate=False`` on every input kind (real, real × factor, complex),
    within the bound ε·Σ|g| per output sample (cross-dtype: against complex128 exact)."""
    n, m = 320, 41
    rng = np.random.default_rng(7)
    x = rng.random((n, n)) + (1j * rng.random((n, n)) if dtype.is_complex else 0)
    p = np.arange(n) - n // 2
    r2 = p[None, :] ** 2 + p[:, None] ** 2
    f = torch.tensor(np.exp(1j * 1e-4 * r2) / (1 + 1e-4 * r2))
    step = torch.tensor([0.0008, 0.0012], dtype=torch.float64)
    xt = torch.tensor(x, dtype=dtype)
    cdt = torch.complex64 if dtype in (torch.float32, torch.complex64) else torch.complex128
    eps = torch.finfo(dtype).eps
    for factor in (None, f):
        ref = centred_zoom_dft2(torch.tensor(x), m, step, factor=factor, decimate=False)
        got = centred_zoom_dft2(xt, m, step, factor=None if factor is None else factor.to(cdt), decimate="force",
                                cache={})
        g = torch.tensor(x) * (1 if factor is None else factor)
        scale = float(g.abs().sum())
        assert float((got.to(torch.complex128) - ref).abs().max()) <= 50 * eps * scale


def test_factor_planes_follow_in_place_change():
    """The cached planes of the factor are rebuilt when the factor is modified in place."""
    n = 256
    x = torch.rand(n, n, dtype=torch.float64)
    f = torch.polar(torch.ones(n, n, dtype=torch.float64), torch.rand(n, n, dtype=torch.float64))
    step = torch.tensor(0.001, dtype=torch.float64)
    cache = {}
    a = centred_zoom_dft2(x, 17, step, factor=f, decimate="force", cache=cache)
    f.mul_(2.0)
    b = centred_zoom_dft2(x, 17, step, factor=f, decimate="force", cache=cache)
    assert torch.allclose(b, 2 * a, rtol=1e-12, atol=0)


def test_gradcheck_through_decimation():
    n = 64
    step = torch.tensor(0.002, dtype=torch.float64)
    x = torch.rand(n, n, dtype=torch.float64, requires_grad=True)
    f = torch.polar(torch.ones(n, n, dtype=torch.float64), torch.rand(n, n, dtype=torch.float64))
    assert decimation_plan(n, 9, step, torch.float64, force=True) is not None
    torch.autograd.gradcheck(lambda v: torch.view_as_real(centred_zoom_dft2(v, 9, step, factor=f, decimate="force")),
                             (x,))


def test_psf_auto_decimates_and_agrees_with_exact():
    """The goal's geometry at N = 512: ``algorithm="auto"`` picks the blocks in complex64 (a plan lands in
    the cache; complex128 keeps the dense matrix there: no rank under ε pays) and its PSF is within 1e-6
    of the peak of the exact dense matrix's."""
    a = 1e-3
    g, out = optics.Grid(512, 2.2 * a), optics.Grid(129, 129 * 0.25e-6)
    kw = dict(wavelength=360e-9, refractive_index=1.4, focal_length=20e-3)
    for dt, tol in ((torch.float32, 1e-6), (torch.float64, 1e-13)):
        ap = optics.circular_aperture(g, a).to(dt)
        cache = optics.PupilFactorCache()
        fast = optics.psf(ap, g, out, factor_cache=cache, **kw)
        plans = [v for _, memo in cache._store.items() if isinstance(memo, dict)
                 for k, v in memo.items() if k[0] == "decimated"]
        assert plans and all((p is not None) == (dt == torch.float32) for p in plans)
        exact = optics.psf(ap.double(), g, out, factor_cache=False, algorithm="matmul", **kw)
        assert float((fast.double() - exact).abs().max() / exact.max()) < tol
        forced = optics.psf(ap, g, optics.Grid(64, 64 * 0.25e-6), supersample=2, algorithm="decimated", **kw)
        assert torch.isfinite(forced).all()
