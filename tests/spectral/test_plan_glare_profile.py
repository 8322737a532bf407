"""GlarePlan.glare (the planned mean glare in cd/m²) and the fall-off reference white built on it."""

import math

import pytest
import torch

from torchglare.eye import Eye
from torchglare.pipeline.reference_white import fall_off_white
from torchglare.spectral import plan_glare
from torchglare.spectral.halo import mean_profile


def _plan(l_src=1e5, bg=0.05):
    return plan_glare(l_src, background_luminance=bg, pixel_angle=math.radians(20) / 768, eye=Eye(2e-3))


def test_glare_is_the_mean_model_times_the_source_light():
    plan = _plan()
    p = plan.pixel_pitch
    rho = 200e-6
    # photopic luminance: source × pixel area × K(ρ) (the cone channel's at 555 nm, the rods' at 507 nm)
    r = torch.tensor([rho], dtype=torch.float64)
    k = max(float(mean_profile(plan.eye, r, lam)[0]) for lam in (555e-9, 507e-9))
    assert plan.glare(rho, 4.0) == pytest.approx(4.0 * 1e5 * p * p * k, rel=5e-3)  # D65: max(L, M, S) ≈ Y
    assert plan.glare(2 * rho) < plan.glare(rho)  # falls off


def test_fall_off_white_saturates_only_the_inner_part():
    plan = _plan()
    n = 9.0
    white = fall_off_white(plan, n, 0.05, 0.0)
    rho = plan.reach(n)
    assert fall_off_white(plan, n, 0.05, 10 * white) == 10 * white  # never below the background rule
    floor = white / 2
    # the mean-model luminance exceeds the white only inside 0.3·ρ_vis
    assert 0.05 + plan.glare(0.29 * rho, n) >= white * 0.999
    assert 0.05 + plan.glare(0.31 * rho, n) <= white
    # a much brighter source pushes the white up; no visible source leaves the floor
    assert fall_off_white(_plan(1e8), n, 0.05, floor) > 2 * white
    assert fall_off_white(None, n, 0.05, floor) == floor
    with pytest.raises(ValueError, match="core_fraction"):
        fall_off_white(plan, n, 0.05, floor, core_fraction=1.5)


def test_a_capped_pupil_grid_never_gains_light():
    """A pupil grid capped below what the window needs computes only what its field of view holds
    (the rest is the tail): the kernel's periodic copies would otherwise add light."""
    from torchglare import spectral

    plan = plan_glare(1e6, background_luminance=0.05, pixel_angle=math.radians(60) / 240, eye=Eye(3e-3),
                      max_pupil_size=512)
    fov = plan.wavelengths[0] / plan.eye.refractive_index * plan.eye.focal_length / plan.grid.spacing
    assert plan.out.width / 2 <= fov / 2.2 + plan.pixel_pitch
    assert plan.tail is not None and plan.tail.size > plan.out.size
    psf = spectral.spectral_psf(plan=plan, aperture=None, wavelengths=list(plan.wavelengths[::max(1, len(plan.wavelengths) // 4)]),
                                check_sampling="ignore", progress=False, cache=False)
    total = psf.kernels.double().sum((-2, -1)) + psf.outside.double()
    assert torch.allclose(total, torch.ones_like(total), atol=1e-6)
    assert float(psf.kernels.double().sum((-2, -1)).max()) <= 1.0 + 1e-6


def test_saturation_white_is_the_upper_percentile():
    from torchglare.pipeline.reference_white import saturation_white

    x = torch.arange(1000, dtype=torch.float64)
    assert saturation_white(x, 0.03) == 969.0  # 3 % of the values (970…999) exceed it
    with pytest.raises(ValueError, match="fraction"):
        saturation_white(x, 0.0)


def test_automatic_white_keeps_a_small_source_and_a_dark_background():
    """The issue's case in small: a 3×3 source of 1e5 cd/m² on 0.05 cd/m². The old rule (the background's
    99th percentile) drew the whole frame white; the automatic white saturates ≤ 3 % and keeps the
    background below mid-grey."""
    from torchglare import Glare

    img = torch.full((1, 3, 96, 96), 0.05, dtype=torch.float64)
    img[..., 47:50, 47:50] = 1e5
    g = Glare(math.radians(5), eye=Eye(3e-3), max_wavelengths=4, max_pupil_size=256, max_window=31, progress=False,
              encoding="linear")  # the display values of Eq. 17-18, as the reference-white rule is stated
    out, info = g.forward_info(img)
    saturated = (out[0].min(0).values >= 0.999).double().mean()
    assert float(saturated) <= 0.031
    assert float(out[0, :, :8, :8].mean()) < 0.5  # a corner of the background
    assert info.ref_white > 10 * 0.05
