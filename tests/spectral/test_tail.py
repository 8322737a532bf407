"""The far-field tail of a capped window (``extend_psf``) against a PSF computed on the larger window."""

import dataclasses
import math

import pytest
import torch

from torchglare import optics, spectral
from torchglare.eye import Eye
from torchglare.pipeline import Glare
from torchglare.spectral.tail import extend_psf

EYE = Eye(1.5e-3)
PITCH = 6e-6
GRID = optics.Grid(384, 3.2e-3)
WL = spectral.wavelength_samples(400e-9, 700e-9, 50e-9)


def _psf(m):
    return spectral.spectral_psf(EYE, GRID, out=optics.Grid(m, m * PITCH), wavelengths=WL, supersample=4,
                                 check_sampling="ignore", cache=False, progress=False, dtype=torch.float64)


@pytest.fixture(scope="module")
def pair():
    return _psf(41), _psf(121)


def _rings(k):
    n = k.shape[-1]
    y, x = torch.meshgrid(torch.arange(n) - n // 2, torch.arange(n) - n // 2, indexing="ij")
    r = torch.sqrt((x**2 + y**2).double()).round().long().flatten()
    return torch.bincount(r, k.flatten()) / torch.bincount(r)


def test_tail_follows_the_pattern_computed_on_the_larger_window(pair):
    small, big = pair
    ext = extend_psf(small, EYE, 121)
    assert ext.out.size == 121 and ext.out.spacing == pytest.approx(PITCH)
    for got, ref in zip(torch.cat([ext.kernels, ext.luminance]), torch.cat([big.kernels, big.luminance])):
        e, r = _rings(got), _rings(ref)
        assert torch.allclose(e[:16], r[:16], rtol=1e-6)  # inside the seam: the computed kernel itself
        ratio = e[22:41] / r[22:41]  # the tail, before its fade-out: the ensemble mean of the real pattern
        assert float(ratio.min()) > 0.7 and float(ratio.max()) < 1.4, ratio


def test_tail_conserves_energy_and_has_no_edge(pair):
    small, _ = pair
    ext = extend_psf(small, EYE, 121)
    assert torch.allclose(ext.kernels.sum((-2, -1)) + ext.outside, torch.ones(4, dtype=torch.float64), atol=1e-9)
    assert float(ext.outside.max()) < float(small.outside.min())  # the tail holds light the window dropped
    k = ext.luminance[0]
    assert float(k[0].abs().max()) == 0 and float(k[:, -1].abs().max()) == 0  # faded out before the square's border
    rings = _rings(k)[10:55]
    steps = rings[1:] / rings[:-1]
    assert float(steps.max()) <= 1.0 + 1e-9 and float(steps[:30].min()) > 0.75  # falls smoothly, no step at the seam


@pytest.mark.parametrize("share", [0.5, 0.2])
def test_tail_meets_the_seam_when_the_light_budget_binds(pair, share):
    """Less light reported outside than the model's far field would carry: the tail must still meet the
    computed kernel at the seam (no dark step around every source) and fall faster farther out."""
    small, _ = pair
    free = extend_psf(small, EYE, 121)
    gained = free.kernels.sum((-2, -1)) - small.kernels.sum((-2, -1))  # what the unconstrained tail holds
    assert float(gained.min()) > 0
    tight = dataclasses.replace(small, outside=small.outside - (1 - share) * gained)
    ext = extend_psf(tight, EYE, 121)
    assert torch.allclose(ext.kernels.sum((-2, -1)) + ext.outside, small.kernels.sum((-2, -1)) + tight.outside, atol=1e-12)
    assert float((ext.outside / tight.outside).max()) < 0.01  # (nearly) the whole budget is used
    for got, ref in zip(ext.kernels, free.kernels):
        e, r = _rings(got), _rings(ref)
        seam = small.out.size // 2
        assert torch.allclose(e[: seam - 3], r[: seam - 3], rtol=1e-9)  # the computed kernel
        ratio = e[seam - 3 : seam + 4] / r[seam - 3 : seam + 4]
        # across the seam the ratio bends, it does not step (a tail scaled down as a whole steps to ~share)
        assert float(ratio[4]) > 0.85 and float(ratio.diff().max()) <= 1e-9, ratio
        far = e[2 * seam : 2 * seam + 10] / r[2 * seam : 2 * seam + 10]
        assert float(far.max()) < 1.0, far  # the light that does not fit is taken from the far field


def test_tail_never_adds_light(pair):
    small, _ = pair
    closed = dataclasses.replace(small, outside=torch.zeros(4, dtype=torch.float64))  # nothing reported outside
    ext = extend_psf(closed, EYE, 121)
    assert bool((ext.kernels.sum((-2, -1)) <= small.kernels.sum((-2, -1)) + 1e-12).all())
    assert bool((ext.outside >= 0).all())
    assert torch.allclose(ext.kernels.sum((-2, -1)) + ext.outside, small.kernels.sum((-2, -1)), atol=1e-12)


def test_size_rules(pair):
    small, _ = pair
    assert extend_psf(small, EYE, 41) is small and extend_psf(small, EYE, 21) is small
    for bad in (0, -5, 40, 41.0):
        with pytest.raises(ValueError, match="size"):
            extend_psf(small, EYE, bad)


def test_capped_glare_gets_the_planned_window_with_a_tail():
    fov = math.radians(10)
    img = torch.full((1, 3, 48, 64), 0.05, dtype=torch.float64)
    img[..., 24, 32] = 1e6
    g = Glare(fov, eye=Eye(1.5e-3), max_wavelengths=7, max_window=21, max_pupil_size=512, ref_white=1.0, progress=False)
    _, info = g.forward_info(img)
    assert info.plan.out.size == 21 and info.plan.tail is not None and info.plan.tail.size > 21
    assert info.psf.out.size == info.plan.tail.size
    assert torch.allclose(info.psf.kernels.sum((-2, -1)) + info.psf.outside, torch.ones(4, dtype=info.psf.outside.dtype),
                          atol=1e-6)


def test_many_bright_pixels_reach_farther_than_one():
    fov = math.radians(10)
    g = Glare(fov, eye=Eye(1.5e-3), max_pupil_size=512, progress=False)
    one = torch.full((1, 3, 96, 128), 0.05, dtype=torch.float64)
    one[..., 48, 64] = 1e4  # one pixel's window stays inside the image's cap
    block = one.clone()
    block[..., 45:52, 61:68] = 1e4
    single, many = g.plan(one), g.plan(block)
    reach_one = single.out.size if single.tail is None else single.tail.size
    assert abs(many.out.size - single.out.size) <= 0.05 * single.out.size  # computed: the brightest pixel's
    assert many.tail is not None and many.tail.size > reach_one
    assert many.tail.size <= 2 * 128 - 1 and many.tail.size % 2 == 1


def test_plan_reach_is_the_window_for_one_pixel_and_grows_with_more():
    plan = spectral.plan_glare(1e5, background_luminance=0.5, pixel_angle=math.radians(40) / 960, eye=Eye(3e-3))
    assert abs(plan.reach(1.0) - plan.window_radius) <= plan.pixel_pitch
    reaches = [plan.reach(n) for n in (1, 10, 100, 1000)]
    assert all(b > a for a, b in zip(reaches, reaches[1:]))
    assert plan.reach(1e-9) == 0.0
