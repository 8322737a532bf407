import pytest
import torch

from torchglare import optics
from torchglare.errors import SamplingWarning, UndersampledError

GRID = optics.Grid(64, 1.6e-3)
OUT = optics.Grid(17, 17e-6)
AP = optics.circular_aperture(GRID, 0.5e-3)


@pytest.mark.parametrize(
    "kwargs,name",
    [
        (dict(wavelength=0.0), "wavelength"),
        (dict(wavelength=-550e-9), "wavelength"),
        (dict(wavelength=float("nan")), "wavelength"),
        (dict(wavelength=550.0), "wavelength"),  # nanometres by mistake
        (dict(wavelength=torch.tensor([550e-9, -1.0])), "wavelength"),
        (dict(focal_length=0.0), "focal_length"),
        (dict(refractive_index=-1.0), "refractive_index"),
        (dict(distance=-1e-3), "distance"),
        (dict(method="huygens"), "method"),
        (dict(transform="dct"), "transform"),
        (dict(lens="fisheye"), "lens"),
        (dict(supersample=0), "supersample"),
        (dict(check_sampling="maybe"), "check_sampling"),
    ],
)
def test_bad_parameters_name_themselves(kwargs, name):
    args = dict(wavelength=550e-9, out=OUT) | kwargs
    with pytest.raises(ValueError, match=name):
        optics.psf(AP, GRID, **args)


@pytest.mark.parametrize("offset", [float("nan"), float("inf"), True, "1e-6"])
def test_offset_must_be_a_finite_shift(offset):
    with pytest.raises(ValueError, match="offset must be a finite shift"):
        optics.propagate(AP, GRID, wavelength=550e-9, distance=20e-3, out=OUT, focal_length=20e-3, offset=offset)
    with pytest.raises(ValueError, match="offset must be a finite shift"):
        optics.Propagation(GRID, OUT, wavelength=550e-9, distance=20e-3, focal_length=20e-3, offset=offset)


@pytest.mark.parametrize("factor_cache", [True, False])
@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_non_finite_aperture_is_refused_not_returned_as_nan(bad, factor_cache):
    ap = AP.clone()
    ap[32, 30] = bad
    with pytest.raises(ValueError, match="holds NaN or inf"):
        optics.psf(ap, GRID, wavelength=550e-9, out=OUT, factor_cache=factor_cache)
    with pytest.raises(ValueError, match="holds NaN or inf"):
        optics.propagate(ap, GRID, wavelength=550e-9, distance=20e-3, out=OUT, focal_length=20e-3)


def test_an_intensity_that_overflows_float32_says_so():
    with pytest.raises(ValueError, match="overflowed its dtype torch.float32"):
        optics.psf(AP * 1e30, GRID, wavelength=550e-9, out=OUT)
    assert bool(torch.isfinite(optics.psf(AP.double() * 1e30, GRID, wavelength=550e-9, out=OUT)).all())  # float64 holds it


def test_wrong_aperture_shape():
    with pytest.raises(ValueError, match=r"\(\.\.\., 64, 64\)"):
        optics.psf(AP[:, :10], GRID, wavelength=550e-9, out=OUT)
    with pytest.raises(TypeError, match="out"):
        optics.psf(AP, GRID, wavelength=550e-9, out=(17, 17e-6))


def test_out_window_must_be_positive():
    with pytest.raises(ValueError, match="size"):
        optics.Grid(0, 1e-6)
    with pytest.raises(ValueError, match="width"):
        optics.Grid(17, 0.0)


def test_eq19_reproduces_the_paper():
    dr = optics.rs_sampling_interval(360e-9, 8e-3, 20e-3, 1.4)
    assert abs(dr - 0.6924e-6) < 1e-9
    assert optics.rs_required_size(8e-3, 360e-9, 8e-3, 20e-3, 1.4) == 11555


def test_undersampled_rs_warns_or_raises_with_the_size_needed():
    g = optics.Grid(512, 6.4e-3)
    ap = optics.circular_aperture(g, 3e-3)
    out = optics.Grid(9, 9 * g.spacing)
    need = optics.rs_required_size(6.4e-3, 360e-9, 3.2e-3 + 4 * g.spacing, 20e-3, 1.4)
    with pytest.warns(SamplingWarning, match=f"≥ {need}"):
        optics.psf(ap, g, wavelength=360e-9, out=out, method="rs")
    with pytest.raises(UndersampledError, match=f"≥ {need}"):
        optics.psf(ap, g, wavelength=360e-9, out=out, method="rs", check_sampling="raise")


def test_window_beyond_the_fourier_field_of_view():
    g = optics.Grid(64, 6.4e-3)  # 100 µm pupil samples: field of view λz/Δx ≈ 51 µm at 360 nm
    ap = optics.circular_aperture(g, 3e-3)
    with pytest.raises(UndersampledError, match="field of view"):
        optics.psf(ap, g, wavelength=360e-9, out=optics.Grid(65, 130e-6), check_sampling="raise")


def test_unfocused_fresnel_phase_needs_finer_pupil_sampling():
    g = optics.Grid(256, 6.4e-3)
    ap = optics.circular_aperture(g, 3e-3)
    with pytest.raises(UndersampledError, match="turns between samples"):
        optics.propagate(ap, g, wavelength=360e-9, distance=20e-3, out=optics.Grid(33, 33e-6), method="fresnel",
                         check_sampling="raise")
