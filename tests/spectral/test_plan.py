import math

import pytest
import torch

from torchglare import spectral
from torchglare.eye import Eye, Particles
from torchglare.response import tvi
from torchglare.spectral.profile import radial_profile

PIXEL = math.radians(60) / 1920  # a 60° wide 1080p frame
EYE = Eye(2e-3)


def _plan(ls, lb, **kw):
    return spectral.plan_glare(ls, background_luminance=lb, pixel_angle=kw.pop("pixel_angle", PIXEL), eye=kw.pop("eye", EYE), **kw)


def test_window_and_wavelengths_grow_with_the_source():
    plans = [_plan(ls, 1.0) for ls in (1e3, 1e4, 1e5, 1e6)]
    radii = [p.window_radius for p in plans]
    counts = [p.wavelength_count for p in plans]
    assert all(p.needs_psf for p in plans)
    assert radii == sorted(radii) and radii[-1] > 2 * radii[0], radii
    assert counts == sorted(counts), counts


def test_window_and_wavelengths_shrink_with_the_background():
    plans = [_plan(1e5, lb) for lb in (0.01, 1.0, 100.0, 1e4)]
    radii = [p.window_radius for p in plans]
    counts = [p.wavelength_count for p in plans]
    assert radii == sorted(radii, reverse=True) and radii[0] > 2 * radii[-1], radii
    assert counts == sorted(counts, reverse=True), counts


def test_source_below_threshold_needs_no_psf():
    t = spectral.glare_threshold(10.0, pixel_angle=PIXEL, eye=EYE)
    assert _plan(t * 1.02, 10.0).needs_psf
    below = _plan(t * 0.98, 10.0)
    assert not below.needs_psf and below.out is None and below.wavelength_count == 0
    assert spectral.spectral_psf(None, plan=below) is None


def test_photoreceptors_follow_the_luminances():
    assert _plan(1e5, 100.0).photoreceptors == ("cone",)  # rods saturated by the background
    assert "rod saturates" in _plan(1e5, 100.0).reasons["rod"] or "saturates the rods" in _plan(1e5, 100.0).reasons["rod"]
    night = _plan(0.3, 1e-4)  # a dim source in the dark: above the rods' threshold, below the cones'
    assert night.needs_psf and night.photoreceptors == ("rod",)
    assert night.wavelengths[-1] <= 700e-9  # V′ needs no red end
    assert set(_plan(1e4, 0.05).photoreceptors) == {"cone", "rod"}


def test_pixel_pitch_matches_the_image():
    plan = _plan(1e5, 1.0)
    assert math.isclose(plan.pixel_pitch, 20e-3 / 1.4 * math.tan(PIXEL), rel_tol=1e-12)
    assert math.isclose(plan.out.spacing, plan.pixel_pitch, rel_tol=1e-12)
    assert plan.out.size % 2 == 1
    # the supersampling integrates the band-limited irradiance exactly
    band = 2 * EYE.pupil_radius / (plan.wavelengths[0] / 1.4 * 20e-3)
    assert plan.supersample > plan.pixel_pitch * band and plan.bounds["pixel"] == 0.0


def test_bad_scene_parameters():
    with pytest.raises(ValueError, match="source_luminance"):
        _plan(-1.0, 1.0)
    with pytest.raises(ValueError, match="background_luminance"):
        _plan(1.0, float("nan"))
    with pytest.raises(ValueError, match="pixel_angle"):
        _plan(1.0, 1.0, pixel_angle=0.0)


def test_wavelength_count_meets_its_stated_error_against_a_dense_reference():
    eye = Eye(1.5e-3, particles=Particles(area_fraction=0.02, seed=2))
    ls, lb, pixel = 3e4, 1.0, math.radians(8) / 256
    plan = spectral.plan_glare(ls, background_luminance=lb, pixel_angle=pixel, eye=eye, visible_error=0.5)
    assert plan.needs_psf and 5 <= plan.wavelength_count <= 200, plan.summary()
    psf = spectral.spectral_psf(None, plan=plan, check_sampling="ignore", cache=False)
    dense = torch.linspace(plan.wavelengths[0], plan.wavelengths[-1], 4 * (plan.wavelength_count - 1) + 1, dtype=torch.float64)
    ref = spectral.spectral_psf(None, plan=plan, wavelengths=dense, check_sampling="ignore", cache=False)
    p = plan.pixel_pitch
    _, diff = radial_profile((psf.luminance[0] - ref.luminance[0]).abs().double(), p, log=False)
    radii, mean = radial_profile(ref.luminance[0].double(), p, log=False)
    glare = ls * mean  # cd/m² in each annulus from a one-pixel source (the kernel is per pixel)
    jnd = tvi(lb + glare, "cone")
    err = (ls * diff / jnd)[radii >= p]
    assert float(err.max()) <= plan.bounds["wavelengths"], (float(err.max()), plan.bounds["wavelengths"])


@pytest.mark.parametrize("setting, name", [
    (dict(image_pixels=0), "image_pixels"), (dict(visible_error=0.0), "visible_error"),
    (dict(max_supersample=0), "max_supersample"), (dict(max_pupil_size=8), "max_pupil_size"),
])
def test_plan_settings_name_themselves(setting, name):
    """They were a math domain error, a ZeroDivisionError, a supersample of 0 and a Grid's own message."""
    from torchglare.errors import ParameterError

    with pytest.raises(ParameterError, match=name):
        spectral.plan_glare(1e5, background_luminance=1.0, pixel_angle=1e-3, **setting)


def test_a_bank_names_the_radius_it_refuses():
    from torchglare.augment import PSFBank
    from torchglare.errors import ParameterError

    with pytest.raises(ParameterError, match=r"pupil_radii must lie in \[0.00075, 0.004\] m"):
        PSFBank(pupil_radii=(0.0,))  # was "must be a number or a sequence of numbers, got (0.0,)"
