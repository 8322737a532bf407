import math

import colour
import numpy as np
import pytest
import torch

from torchglare.eye import MAX_PUPIL_RADIUS, MIN_PUPIL_RADIUS, check_pupil_radius, pupil_diameter, pupil_radius

LUMINANCES = [1e-3, 0.1, 1.0, 100.0, 1e4]


def watson_yellott_mm(L, field_diameter_deg, age, eyes):
    """Watson & Yellott (2012) Eq. 21, typed from the paper independently of the library."""
    a = math.pi * field_diameter_deg**2 / 4
    F = L * a * (0.1 if eyes == 1 else 1.0)
    d_sd = 7.75 - 5.75 * ((F / 846) ** 0.41 / ((F / 846) ** 0.41 + 2))
    return d_sd + (age - 28.58) * (0.02132 - 0.009562 * d_sd)


class TestWatsonYellott:
    @pytest.mark.parametrize("field, age, eyes", [(60.0, 28.58, 2), (20.0, 45.0, 2), (10.0, 70.0, 1), (60.0, 20.0, 1)])
    def test_against_published_formula(self, field, age, eyes):
        got = pupil_diameter(torch.tensor(LUMINANCES, dtype=torch.float64), field_diameter_deg=field, age=age, eyes=eyes)
        ref = [watson_yellott_mm(L, field, age, eyes) * 1e-3 for L in LUMINANCES]
        assert got.tolist() == pytest.approx(ref, rel=1e-12)

    def test_limits(self):
        # dark: 7.75 mm at the reference age; very bright: towards 7.75 − 5.75 = 2 mm
        assert float(pupil_diameter(0.0)) == pytest.approx(7.75e-3, rel=1e-12)
        assert 2e-3 < float(pupil_diameter(1e8)) < 2.05e-3

    def test_paper_day_and_night_radii(self):
        # the paper's day (1 mm) and night (3 mm) radii fall inside the model's range
        assert 1.0e-3 < float(pupil_radius(1e4)) < 1.2e-3
        assert 2.9e-3 < float(pupil_radius(0.1)) < 3.3e-3


class TestBarten:
    @pytest.mark.parametrize("field", [10.0, 60.0])
    def test_against_colour_science(self, field):
        side = math.sqrt(math.pi) * field / 2  # square of the same area as the circular field
        ref = colour.contrast.pupil_diameter_Barten1999(np.array(LUMINANCES), side, side) * 1e-3
        got = pupil_diameter(torch.tensor(LUMINANCES, dtype=torch.float64), model="barten", field_diameter_deg=field)
        assert got.numpy() == pytest.approx(ref, rel=1e-12)

    def test_limits(self):
        assert float(pupil_diameter(0.0, model="barten")) == pytest.approx(8e-3, rel=1e-12)
        assert float(pupil_diameter(1e30, model="barten")) == pytest.approx(2e-3, rel=1e-6)


@pytest.mark.parametrize("model", ["watson_yellott", "barten"])
class TestCommon:
    def test_monotone_decreasing(self, model):
        L = torch.logspace(-6, 8, 300, dtype=torch.float64)
        d = pupil_diameter(L, model=model)
        assert bool((d.diff() < 0).all())
        assert bool((pupil_radius(L, model=model).diff() <= 0).all())

    def test_clipped_to_valid_radii(self, model):
        L = torch.cat([torch.zeros(1, dtype=torch.float64), torch.logspace(-8, 10, 100, dtype=torch.float64)])
        r = pupil_radius(L, model=model, age=20.0) if model == "watson_yellott" else pupil_radius(L, model=model)
        assert float(r.min()) >= MIN_PUPIL_RADIUS and float(r.max()) <= MAX_PUPIL_RADIUS
        assert float(r.max()) == MAX_PUPIL_RADIUS  # young eyes in the dark reach the 8 mm limit

    def test_finite_values_and_gradients_at_extremes(self, model):
        L = torch.tensor([0.0, 1e-30, 1e-3, 1e8], dtype=torch.float64, requires_grad=True)
        d = pupil_diameter(L, model=model)
        d.sum().backward()
        assert bool(torch.isfinite(d).all()) and bool(torch.isfinite(L.grad).all())
        assert bool((L.grad[1:] < 0).all())
        for dtype in (torch.float32, torch.float64):
            x = torch.tensor([0.0, 1e8], dtype=dtype, requires_grad=True)
            pupil_radius(x, model=model).sum().backward()
            assert bool(torch.isfinite(x.grad).all())

    def test_gradcheck(self, model):
        L = torch.tensor([1e-4, 0.03, 2.0, 500.0, 3e5], dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda x: pupil_diameter(x, model=model), (L,))

    def test_dtype_device_shape(self, model):
        L = torch.full((2, 3), 10.0, dtype=torch.float32)
        r = pupil_radius(L, model=model)
        assert r.dtype == torch.float32 and r.shape == (2, 3)
        assert pupil_radius(10.0, model=model).dtype == torch.float64


class TestBadInput:
    @pytest.mark.parametrize(
        "kwargs, name",
        [
            (dict(luminance=-1.0), "luminance"),
            (dict(luminance=math.nan), "luminance"),
            (dict(luminance=math.inf), "luminance"),
            (dict(luminance=torch.tensor([1.0, -2.0])), "luminance"),
            (dict(luminance="bright"), "luminance"),
            (dict(luminance=torch.tensor([1.0 + 1.0j])), "luminance"),
            (dict(luminance=1.0, model="moon_spencer"), "model"),
            (dict(luminance=1.0, age=10.0), "age"),
            (dict(luminance=1.0, age=90.0), "age"),
            (dict(luminance=1.0, eyes=3), "eyes"),
            (dict(luminance=1.0, field_diameter_deg=0.0), "field_diameter_deg"),
            (dict(luminance=1.0, field_diameter_deg=200.0), "field_diameter_deg"),
        ],
    )
    def test_raises_naming_parameter(self, kwargs, name):
        with pytest.raises(ValueError, match=name):
            pupil_radius(**kwargs)


class TestCheckPupilRadius:
    def test_accepts_range_and_float32_roundoff(self):
        assert check_pupil_radius(0.75e-3) == 0.75e-3
        assert check_pupil_radius(float(torch.tensor(4e-3, dtype=torch.float32))) > 4e-3

    @pytest.mark.parametrize("r", [0.7e-3, 4.1e-3, 0.0, -1e-3, math.nan, "3mm"])
    def test_rejects_outside(self, r):
        with pytest.raises(ValueError, match="pupil_radius"):
            check_pupil_radius(r)


def test_pupil_radius_takes_pupil_diameters_parameters():
    """One parameter list (pupil_diameter's): every setting reaches the formula, positional or by keyword."""
    import inspect

    assert inspect.signature(pupil_radius).parameters == inspect.signature(pupil_diameter).parameters
    lum = torch.logspace(-2, 3, 6, dtype=torch.float64)
    for kw in (dict(model="barten", field_diameter_deg=20.0), dict(age=60.0, eyes=1), dict()):
        want = (pupil_diameter(lum, **kw) / 2).clamp(MIN_PUPIL_RADIUS, MAX_PUPIL_RADIUS)
        assert torch.equal(pupil_radius(lum, **kw), want)
    assert not torch.equal(pupil_radius(lum, age=60.0), pupil_radius(lum))
    with pytest.raises(TypeError, match=r"pupil_radius\(\): got an unexpected keyword argument 'ages'"):
        pupil_radius(1.0, ages=30.0)
    with pytest.raises(TypeError, match="positional"):
        pupil_radius(1.0, "barten")  # the settings are keyword-only, as in pupil_diameter
