"""``extend_psf`` formed on one quadrant and mirrored equals the whole-plane evaluation it replaced
(``reference_tail.extend_psf_full``): free and budget-bound tails, float64 and float32 kernels."""

import dataclasses

import pytest
import torch

from torchglare import optics, spectral
from torchglare.eye import Eye
from torchglare.spectral.tail import _mirror, extend_psf

from .reference_tail import extend_psf_full

EYE = Eye(1.5e-3)
GRID = optics.Grid(256, 3.2e-3)
WL = spectral.wavelength_samples(400e-9, 700e-9, 100e-9)


@pytest.fixture(scope="module")
def small():
    return spectral.spectral_psf(EYE, GRID, out=optics.Grid(31, 31 * 6e-6), wavelengths=WL, supersample=4,
                                 check_sampling="ignore", cache=False, progress=False, dtype=torch.float64)


def test_mirror_places_each_offset_at_its_four_pixels():
    q = torch.arange(16.0).reshape(4, 4)
    full = _mirror(q, 7)
    i = torch.arange(7) - 3
    assert torch.equal(full, q[i.abs()[:, None], i.abs()[None, :]])


@pytest.mark.parametrize("size", [33, 91])
@pytest.mark.parametrize("share", [None, 0.5])  # the free tail, and one whose light budget binds
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_quadrant_tail_equals_the_whole_plane_evaluation(small, size, share, dtype):
    psf = small
    if share is not None:
        gained = extend_psf_full(psf, EYE, size).kernels.sum((-2, -1)) - psf.kernels.sum((-2, -1))
        psf = dataclasses.replace(psf, outside=psf.outside - (1 - share) * gained)
    psf = psf.to(dtype=dtype)
    got, ref = extend_psf(psf, EYE, size), extend_psf_full(psf, EYE, size)
    assert got.kernels.shape == ref.kernels.shape == (4, size, size) and got.kernels.dtype == dtype
    tol = 1e-12 if dtype == torch.float64 else 1e-6
    assert float((got.kernels - ref.kernels).abs().max() / ref.kernels.abs().max()) < tol
    assert float((got.luminance - ref.luminance).abs().max() / ref.luminance.abs().max()) < tol
    torch.testing.assert_close(got.outside, ref.outside, rtol=tol, atol=tol * 1e-3)
    assert got.info["tail"]["scale"] == pytest.approx(ref.info["tail"]["scale"], rel=1e-9)
