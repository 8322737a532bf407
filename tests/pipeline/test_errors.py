"""The image pipeline and the augmentation raise one exception type per kind of mistake (issue 11 item 2):
``ShapeError`` for a tensor of the wrong shape or dtype, ``ParameterError`` for a bad setting."""

from __future__ import annotations

import math

import pytest
import torch

from torchglare.augment import RandomGlare, apply_glare
from torchglare.errors import ParameterError, ShapeError
from torchglare.pipeline import Glare, GlareStamp, stamp_glare

KERNELS = torch.ones(4, 1, 1)


@pytest.mark.parametrize("make, error", [
    (lambda: Glare(4.0), ParameterError),  # a field of view in degrees
    (lambda: Glare(0.5, exposure=-1.0), ParameterError),
    (lambda: Glare(0.5, depiction="retina"), ParameterError),
    (lambda: Glare(0.5, pupil_step=0.5), ParameterError),
    (lambda: Glare(0.5)(torch.ones(1, 4, 8, 8)), ShapeError),
    (lambda: Glare(0.5)(torch.ones(1, 3, 8, 8, dtype=torch.int32)), ShapeError),
    (lambda: stamp_glare(torch.zeros(1, 3, 8, 8), torch.zeros(2, 3), torch.ones(2), KERNELS), ShapeError),
    (lambda: stamp_glare(torch.zeros(1, 3, 8, 8), torch.zeros(1, 2), -torch.ones(1), KERNELS), ParameterError),
    (lambda: GlareStamp(torch.ones(3, 1, 1)), ShapeError),
    (lambda: apply_glare(torch.rand(1, 3, 8, 8), KERNELS, mode="raw"), ParameterError),
    (lambda: apply_glare(torch.rand(1, 3, 8, 8), torch.ones(2, 3, 3)), ShapeError),
    (lambda: apply_glare(torch.rand(1, 3, 8, 8), KERNELS, response="brightness", k_cone="one"), ParameterError),
    (lambda: RandomGlare(bank=object()), ParameterError),
])
def test_one_type_per_kind_of_mistake(make, error):
    with pytest.raises(error):
        make()
    assert issubclass(error, ValueError)  # still a ValueError for callers that catch that


def test_a_glare_angle_in_degrees_is_named():
    with pytest.raises(ParameterError, match="radians"):
        Glare(math.degrees(0.5))


@pytest.mark.parametrize("settings, name", [
    (dict(max_window=0), "max_window"), (dict(max_window=2), "max_window"), (dict(max_window=9.0), "max_window"),
    (dict(max_wavelengths=0), "max_wavelengths"), (dict(max_wavelengths=True), "max_wavelengths"),
    (dict(max_pupil_size=0), "max_pupil_size"), (dict(max_pupil_size=8), "max_pupil_size"),
    (dict(visible_error=0.0), "visible_error"), (dict(visible_error=math.nan), "visible_error"),
])
def test_plan_caps_and_target_are_checked_when_the_module_is_made(settings, name):
    """They were taken as given: max_window=0 asked for a window of −1 pixels, max_wavelengths=0 for none."""
    with pytest.raises(ParameterError, match=name):
        Glare(0.5, **settings)


@pytest.mark.parametrize("threshold", [-1.0, math.nan, math.inf, "1"])
def test_a_fixed_threshold_is_a_luminance(threshold):
    """A NaN threshold made no pixel a source, a negative one every pixel; both without a word."""
    with pytest.raises(ParameterError, match="threshold must be a non-negative, finite luminance"):
        Glare(0.5)(torch.rand(1, 3, 8, 8), threshold=threshold)


def test_even_and_non_finite_kernels_are_refused():
    """An even kernel has no centre pixel (it was an opaque broadcasting error deep in the convolution);
    a NaN kernel made every output pixel NaN."""
    from torchglare.pipeline import add_glare, fft_convolve

    image = torch.rand(1, 3, 16, 16)
    with pytest.raises(ShapeError, match="odd side"):
        fft_convolve(torch.rand(1, 4, 16, 16), torch.ones(4, 4, 4) / 16)
    with pytest.raises(ShapeError, match="odd side"):
        apply_glare(image, torch.ones(4, 4, 4) / 16)
    bad = torch.ones(4, 3, 3) / 9
    bad[1, 1, 1] = math.nan
    with pytest.raises(ValueError, match="kernels hold NaN or inf"):
        apply_glare(image, bad)
    with pytest.raises(ValueError, match="kernels hold NaN or inf"):
        add_glare(torch.rand(1, 4, 16, 16), bad, torch.ones(1, 1, 16, 16))


def test_a_psf_that_is_not_a_spectral_psf_and_negative_sensitivities_are_named():
    from torchglare.response import GlareResponse, glare_response

    with pytest.raises(ParameterError, match="psf must be a torchglare.spectral.SpectralPSF"):
        Glare(0.5)(torch.rand(1, 3, 8, 8), psf=torch.ones(4, 3, 3))  # was AttributeError: no 'outside'
    lms, rod = torch.rand(1, 3, 4, 4), torch.rand(1, 1, 4, 4)
    for name in ("k_cone", "k_rod"):
        with pytest.raises(ParameterError, match=f"{name} must be a sensitivity ≥ 0"):
            GlareResponse(**{name: -1.0})
        with pytest.raises(ParameterError, match=f"{name} must be a sensitivity ≥ 0"):
            glare_response(lms, rod, **{name: -0.5})
    GlareResponse(k_cone=0.0)(lms, rod)  # 0 is a sensitivity: the cones see nothing
