"""Regression: a pupil grid capped by ``max_pupil_size`` must still hold the pupil; one too coarse to hold
even a 3-pixel window is refused, with the size it needs."""

import math

import pytest
import torch

from torchglare.errors import ParameterError
from torchglare.eye import Eye
from torchglare.spectral import plan_glare, spectral_psf


@pytest.mark.parametrize("cap", [128, 256])
def test_capped_pupil_grid_holds_the_pupil(cap):
    plan = plan_glare(1e5, background_luminance=1.0, pixel_angle=math.radians(60) / 480, max_pupil_size=cap)
    assert plan.grid.size == cap
    a = plan.eye.pupil_radius
    last = (plan.grid.size - 1 - plan.grid.size // 2) * plan.grid.spacing  # the last sample, grid convention
    assert last > a
    plan.eye.aperture(plan.grid)  # raised "does not fit in the grid" before the fix


@pytest.mark.parametrize("angle, cap", [(math.radians(60) / 480, 64), (math.radians(40) / 8, 256)])
def test_a_grid_whose_field_of_view_misses_a_pixel_is_refused_with_the_size_it_needs(angle, cap):
    """Before, the 3-pixel window took in the field's periodic copies: 40° over 8 pixels on a 256² grid gave
    kernels summing to 17–20 (and 'outside' fractions of 160–180). The size the message names is enough."""
    eye = Eye(2.5e-3, particles=None)
    with pytest.raises(ParameterError, match=r"max_pupil_size=\d+ is too small .* at least (\d+)") as err:
        plan_glare(1e5, background_luminance=0.1, pixel_angle=angle, eye=eye, max_pupil_size=cap)
    need = int(err.value.args[0].split("at least ")[1].split(",")[0])
    assert need > cap
    plan = plan_glare(1e5, background_luminance=0.1, pixel_angle=angle, eye=eye, max_pupil_size=need)
    psf = spectral_psf(plan=plan, aperture=None, wavelengths=[plan.wavelengths[0], plan.wavelengths[-1]],
                       check_sampling="ignore", progress=False, cache=False)
    sums = psf.kernels.double().sum((-2, -1))
    assert float(sums.max()) <= 1.0 + 1e-6 and float(psf.outside.max()) <= 1.0
