"""The pupil factors of Ochoa (Eq. 4) and Fresnel (Eq. 7), written once (optics/pupil_factor.py), against
their formulas evaluated directly on the whole grid in float64 (no quadrant, no turn splitting)."""

from __future__ import annotations

import math

import pytest
import torch

from torchglare.optics import Grid
from torchglare.optics.fresnel import fresnel_cancels, fresnel_pupil_factor
from torchglare.optics.lens import lens_path
from torchglare.optics.ochoa import ochoa_pupil_factor
from torchglare.optics.pupil_factor import paths_cancel

GRID = Grid(33, 2e-3)
LAM = torch.tensor([450e-9, 600e-9], dtype=torch.float64).reshape(2, 1, 1) / 1.4


def _s():
    x = GRID.coords(torch.float64)
    return x[None, :] ** 2 + x[:, None] ** 2


def _direct(method, z, lens, f):
    s, k = _s(), 2 * math.pi / LAM
    extra = 0.0 if lens is None else lens_path(s, f, lens)
    if method == "ochoa":
        r = torch.sqrt(s + z * z)
        amp = z / (2 * math.pi) * (1 / r - 1j * k) / r**2
        return amp * torch.exp(1j * k * (r - z + extra)) * GRID.spacing**2
    return torch.exp(1j * k * (s / (2 * z) + extra)) * GRID.spacing**2


@pytest.mark.parametrize("method, build", [("ochoa", ochoa_pupil_factor), ("fresnel", fresnel_pupil_factor)])
@pytest.mark.parametrize("lens, z", [(None, 20e-3), ("thin", 20e-3), ("thin", 21e-3), ("spherical", 20e-3)])
def test_factor_is_the_formula(method, build, lens, z):
    f = 20e-3
    extra = None if lens is None else (lambda s: lens_path(s, f, lens))
    got = build(GRID, LAM, z, extra, torch.complex128)
    want = _direct(method, z, lens, f)
    got = got.expand(want.shape) if got.ndim < want.ndim or got.shape[-1] == 1 else got
    # the direct phases k·(r − z) are ~1e5 rad: their float64 rounding bounds the agreement
    assert float((got - want).abs().max() / want.abs().max()) < 1e-9


def test_which_lens_cancels_which_path():
    thin, spherical = (lambda s: lens_path(s, 20e-3, "thin")), (lambda s: lens_path(s, 20e-3, "spherical"))
    from torchglare.optics.ochoa import ochoa_path

    assert fresnel_cancels(GRID, 20e-3, thin) and not fresnel_cancels(GRID, 21e-3, thin)
    assert not fresnel_cancels(GRID, 20e-3, spherical) and not fresnel_cancels(GRID, 20e-3, None)
    assert paths_cancel(ochoa_path, GRID, 20e-3, spherical) and not paths_cancel(ochoa_path, GRID, 20e-3, thin)
    # Fresnel's flat factor is the constant Δx² (one value per wavelength), Ochoa's keeps its obliquity
    assert fresnel_pupil_factor(GRID, LAM, 20e-3, thin, torch.complex64).shape == (2, 1, 1)
    flat = ochoa_pupil_factor(GRID, LAM, 20e-3, spherical, torch.complex128, cancels=True)  # the phase skipped
    assert flat.shape == (2, 33, 33)
    assert torch.equal(flat, ochoa_pupil_factor(GRID, LAM, 20e-3, spherical, torch.complex128))
    assert not torch.equal(flat, ochoa_pupil_factor(GRID, LAM, 20e-3, thin, torch.complex128, cancels=False))
