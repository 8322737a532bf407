"""Procedural scenes: shapes, units, sources, seeds, resolution independence."""

import math

import pytest
import torch

from torchglare.pipeline import luminance_of
from torchglare.scenes import SCENES, Scene, daytime, night_driving
from torchglare.scenes.draw import Canvas, rgb_of


@pytest.fixture(scope="module", params=sorted(SCENES))
def scene(request) -> Scene:
    return SCENES[request.param](90, 160)


def test_shapes_dtype_and_finite(scene):
    assert scene.image.shape == scene.background.shape == (3, 90, 160)
    assert scene.image.dtype == torch.float32 and bool(torch.isfinite(scene.image).all())
    assert float(scene.image.min()) >= 0
    n = len(scene.luminance)
    assert n > 0 and scene.positions.shape == (n, 2) and scene.area.shape == (n,)
    assert scene.size == (90, 160) and math.isclose(scene.pixel_angle, scene.field_of_view / 160)


def test_luminance_ranges_in_cd_per_m2():
    night, day = night_driving(90, 160), daytime(90, 160)
    yn, yd = luminance_of(night.image[None]), luminance_of(day.image[None])
    # night: most of the frame below 5 cd/m², the headlights about 1e6
    assert float(yn.median()) < 1.0 and float(yn.max()) > 1e5 and night.luminance.max() == pytest.approx(1e6)
    # day: the median in the hundreds to thousands, sun glints above 1e7
    assert 200 < float(yd.median()) < 5000 and float(day.luminance.min()) > 1e7
    assert night.pupil_radius == 3e-3 and day.pupil_radius == 1e-3  # paper Sec. 7.3


def test_sources_are_where_the_image_is_bright_and_absent_from_the_background(scene):
    y = luminance_of(scene.image[None].double())[0, 0]
    yb = luminance_of(scene.background[None].double())[0, 0]
    pos = scene.positions
    gap = torch.cdist(pos, pos) + torch.eye(len(pos)) * 1e9
    checked = 0
    for (x, yy), lum, area, near in zip(pos.tolist(), scene.luminance.tolist(), scene.area.tolist(), gap.min(1).values):
        i, j = round(yy), round(x)
        if 1 <= i < 89 and 1 <= j < 159 and lum > 1e4 and area < 2 and near > 4:
            checked += 1
            # the source's light is drawn there (a sub-pixel source is spread over its pixel)
            assert float((y - yb)[i - 1 : i + 2, j - 1 : j + 2].sum()) == pytest.approx(lum * area, rel=0.05)
            assert float(yb[i - 1 : i + 2, j - 1 : j + 2].max()) < 0.01 * lum
    assert checked >= 2


def test_source_light_matches_the_drawn_light():
    """Each source's luminance × area equals the light it adds over the background (exact-area discs)."""
    s = daytime(180, 320)  # glints do not overlap each other
    added = (luminance_of(s.image[None].double()) - luminance_of(s.background[None].double())).sum()
    expected = float((s.luminance * s.area).sum())
    assert float(added) == pytest.approx(expected, rel=0.02)  # minus the background the glints cover


def test_seeded_and_reproducible():
    a, b, c = night_driving(60, 100, seed=3), night_driving(60, 100, seed=3), night_driving(60, 100, seed=4)
    assert torch.equal(a.image, b.image)
    assert not torch.equal(a.image, c.image)


def test_resolution_independent_light():
    """The same scene at two resolutions holds the same sources and the same total light per solid angle."""
    lo, hi = night_driving(108, 192), night_driving(216, 384)
    assert len(lo.luminance) == len(hi.luminance)
    assert torch.allclose(lo.luminance, hi.luminance)
    # area in pixels scales with the pixel count; positions with the pixel size
    assert torch.allclose(hi.area, lo.area * 4, rtol=1e-6)
    assert torch.allclose((hi.positions + 0.5) / 2, lo.positions + 0.5, atol=1e-9)
    mean_lo = float(luminance_of(lo.image[None].double()).mean())
    mean_hi = float(luminance_of(hi.image[None].double()).mean())
    assert mean_hi == pytest.approx(mean_lo, rel=0.05)


def test_device_dtype_and_bad_arguments():
    s = daytime(32, 48, dtype=torch.float64, device="cpu")
    assert s.image.dtype == torch.float64
    for kwargs in ({"height": 8, "width": 48}, {"height": 32, "width": 4000}, {"height": 32.5, "width": 48}):
        with pytest.raises(ValueError, match="height|width"):
            night_driving(**kwargs)
    with pytest.raises(ValueError, match="field_of_view_deg"):
        daytime(32, 48, field_of_view_deg=0.1)


def test_canvas_disc_area_and_colour():
    cv = Canvas(40, 60)
    area = cv.disc(0.7, 0.5, 0.3 / 40, rgb_of(10.0), exact_area=True)  # a sub-pixel disc
    assert area == pytest.approx(math.pi * 0.09)
    y = luminance_of(cv.image[None])
    assert float(y.sum()) == pytest.approx(10.0 * area, rel=1e-9)
    assert float(luminance_of(rgb_of(7.0, (1.0, 0.2, 0.1)).reshape(1, 3, 1, 1))) == pytest.approx(7.0)


def test_the_builders_share_one_signature_and_their_own_pupil():
    import inspect

    day, night = inspect.signature(daytime), inspect.signature(night_driving)
    assert day == night and list(day.parameters) == ["height", "width", "field_of_view_deg", "seed", "dtype", "device"]
    assert day.parameters["height"].default == 540 and day.parameters["dtype"].default == torch.float32
    for fn, name, mm in ((daytime, "day", "1 mm"), (night_driving, "night", "3 mm")):
        assert fn(32, 48).name == name and f"{name} pupil ({mm}" in fn.__doc__ and "seed: seed of" in fn.__doc__
    assert daytime(32, 48).pupil_radius == 1e-3 and night_driving(32, 48).pupil_radius == 3e-3
    assert daytime(32, 48, field_of_view_deg=20).field_of_view == pytest.approx(math.radians(20))
