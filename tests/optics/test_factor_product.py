"""``factor_product_intensity``: |zoom DFT of aperture × radial factor|² with the factor formed a block of rows
at a time, against a direct float64 sum of the Fourier integral and against the factor-map path."""

import functools

import numpy as np
import pytest
import torch

from torchglare import optics
from torchglare.eye import Eye
from torchglare.optics import factor_product
from torchglare.optics.czt import zoom_dft_algorithm
from torchglare.optics.fourier import fourier_window
from torchglare.optics.lens import lens_path
from torchglare.optics.ochoa import ochoa_pupil_factor
from torchglare.optics.sweep import PSFSweep

F = 20e-3


def _factor_fn(grid, lam_m, dtype):
    extra = functools.partial(lens_path, focal_length=F, kind="thin")
    fn, const = ochoa_pupil_factor.radial(grid, lam_m.reshape(-1, 1, 1), F, extra, dtype)
    assert const is None
    return fn


def _direct(mask, grid, fn, out, scale, offset):
    """Σ_n g[n] e^{−2πj(x·x_n + y·y_n)/scale} by a plain float64/complex128 sum (numpy, no torch transform)."""
    g = (fn(grid.radius2()) * mask.to(torch.complex128)).numpy()  # (K, N, N): every sample evaluated
    x = grid.coords().numpy()
    u = out.coords().numpy() + offset
    res = []
    for k, sc in enumerate(scale.tolist()):
        e = np.exp(-2j * np.pi * np.outer(u, x) / sc)  # (M, N)
        res.append(np.abs(e @ g[k] @ e.T) ** 2)
    return torch.as_tensor(np.stack(res))


@pytest.mark.parametrize("n, m, offset_px, complex_mask", [
    (48, 9, 0.0, False),   # centred real GEMMs
    (49, 8, 0.0, True),    # centred, odd grid, complex aperture
    (48, 9, 0.5, False),   # matrix zoom DFT with an offset window (even sub-samples)
    (400, 600, 0.5, False),  # Bluestein (output beyond the matrix crossover)
])
def test_blocked_product_matches_a_direct_sum(n, m, offset_px, complex_mask, monkeypatch):
    monkeypatch.setattr(factor_product, "_BLOCK_ELEMENTS", 3 * 40 * 3)  # a few rows per block: every seam tested
    a = 1e-3
    grid, out = optics.Grid(n, 2.2 * a), optics.Grid(m, m * 2e-6)
    torch.manual_seed(1)
    mask = optics.circular_aperture(grid, a, dtype=torch.float64) * (0.5 + torch.rand(n, n, dtype=torch.float64))
    if complex_mask:
        mask = mask * torch.exp(1j * torch.rand(n, n, dtype=torch.float64))
    lam_m = torch.tensor([420e-9, 550e-9, 690e-9], dtype=torch.float64) / 1.4
    scale = lam_m * F
    fn = _factor_fn(grid, lam_m, torch.complex128)
    offset = offset_px * out.spacing
    expected_path = zoom_dft_algorithm(n, m) == "bluestein"
    assert expected_path == (m == 600)
    got = factor_product.factor_product_intensity(mask, grid, fn, out, scale, offset=offset, dtype=torch.complex128)
    ref = _direct(mask, grid, fn, out, scale, offset)
    assert got.shape == (3, m, m) and got.dtype == torch.float64
    assert float((got - ref).abs().max() / ref.max()) < 1e-11


@pytest.mark.parametrize("supersample, m", [(1, 33), (2, 33), (5, 101)])
def test_sweep_without_factor_map_equals_the_factor_map_path(supersample, m):
    """The sweep's default (blocked product, float32 aperture never cast to complex) against the map path."""
    a = 1.5e-3
    grid, out = optics.Grid(300, 2.2 * a), optics.Grid(m, m * 4e-6)
    mask = Eye(a).aperture(grid)
    wl = [450e-9, 530e-9, 610e-9]
    sweep = PSFSweep(mask, grid, out, wl, supersample=supersample, check_sampling="ignore")
    got = sweep(0, 3, binned=False)
    n = sweep.grid.size  # no complex aperture, no factor plane or product formed
    assert sweep._field is None and all(tuple(t.shape[-2:]) != (n, n) for t in sweep.work.values())
    lam_m = torch.tensor(wl, dtype=torch.float64)[:, None, None] / 1.4
    g = sweep.build(sweep.grid, lam_m, F, sweep.extra, torch.complex64) * mask.to(torch.complex64)
    u = fourier_window(g, sweep.grid, sweep.fine, (lam_m * F)[:, 0, 0], offset=sweep.offset)
    ref = u.real.square() + u.imag.square()
    assert float((got - ref).abs().max() / ref.max()) < 3e-6


def test_a_mask_that_needs_gradients_takes_the_differentiable_path():
    a = 1e-3
    grid, out = optics.Grid(64, 2.2 * a), optics.Grid(9, 9 * 4e-6)
    mask = optics.circular_aperture(grid, a, dtype=torch.float64).requires_grad_()
    sweep = PSFSweep(mask, grid, out, [500e-9, 600e-9], check_sampling="ignore")
    psf = sweep(0, 2)
    psf.sum().backward()
    assert mask.grad is not None and torch.isfinite(mask.grad).all() and mask.grad.abs().max() > 0
