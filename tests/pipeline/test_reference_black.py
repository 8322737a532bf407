"""The automatic reference black: dark scenes shown dark, day scenes left alone, nothing crushed."""

import math

import pytest
import torch

from torchglare.eye import Eye, Particles
from torchglare.pipeline import Glare
from torchglare.pipeline.reference_white import BLACK_FLOOR, DARK_TARGET, background_target, dark_black
from torchglare.response import glare_response

FOV = math.radians(10)
EYE = Eye(1.5e-3, particles=Particles(area_fraction=0.02, seed=3))


def test_background_target_runs_from_dark_to_day():
    (l0, t0), (l1, t1) = DARK_TARGET
    assert background_target(l0 / 10) == t0 and background_target(l1 * 10) == t1
    values = [background_target(x) for x in (0.1, 0.3, 1.0, 3.0, 10.0)]
    assert values == sorted(values) and values[0] < values[-1]


def _respond(white):
    def respond(black, pixel):  # a grey pixel's display value (the library's own response)
        return float(glare_response(pixel[0], pixel[1], ref_black=black, ref_white=white, encoding="linear").clamp(0, 1).mean())
    return respond


def _grey(y, scotopic=2.3):
    return torch.full((1, 3, 1, 1), y, dtype=torch.float64), torch.full((1, 1, 1, 1), scotopic * y, dtype=torch.float64)


def test_dark_black_brings_a_night_background_to_its_target():
    white, respond = 2.0, _respond(2.0)
    median, darkest = _grey(0.05), _grey(0.035)
    assert respond(0.0, median) > 0.4  # Eq. 17 from rB = 0: a 0.05 cd/m² road shows mid-grey
    black = dark_black(respond, median, darkest, 0.05, white)
    assert 0 < black < white
    assert respond(black, median) == pytest.approx(background_target(0.05), abs=1e-3)
    assert respond(black, darkest) >= BLACK_FLOOR - 1e-6  # the darkest content is not crushed


def test_dark_black_stops_where_the_darkest_pixel_would_vanish():
    respond = _respond(2.0)
    median, darkest = _grey(0.05), _grey(0.004)  # deep shadows in the picture
    black = dark_black(respond, median, darkest, 0.05, 2.0)
    assert respond(black, darkest) == pytest.approx(BLACK_FLOOR, abs=2e-3)
    assert respond(black, median) > background_target(0.05)  # the target is given up rather than crush them


def test_day_scenes_keep_black_at_zero():
    assert dark_black(_respond(5e3), _grey(500.0), _grey(50.0), 500.0, 5e3) == 0.0


def test_glare_with_automatic_black_shows_the_night_dark():
    img = torch.full((1, 3, 48, 64), 0.05, dtype=torch.float64)
    img[..., 24, 32] = 2e4
    kw = dict(eye=EYE, max_wavelengths=9, max_window=21)
    auto = Glare(FOV, ref_black=None, **kw)
    out, info = auto.forward_info(img)
    fixed = Glare(FOV, ref_black=0.0, **kw)(img)
    black = info.ref_black
    assert black > 0
    far = (slice(None), slice(None), slice(0, 6), slice(0, 6))  # a corner, far from the source
    assert float(out[far].mean()) < float(fixed[far].mean()) - 0.05
    assert float(out[far].mean()) == pytest.approx(background_target(0.05), abs=0.05)
    assert float(out.max()) > 0.9  # the source still reaches white
    # the black is chosen per call: a brighter scene gets its own
    out2, info2 = auto.forward_info(img * 100)
    assert info2.ref_black != black and torch.isfinite(out2).all()
    assert float(auto.response.ref_black) == 0.0  # chosen per call, not written into the module
    assert torch.equal(auto(img), out)


def test_learnable_black_needs_a_value():
    with pytest.raises(ValueError, match="ref_black"):
        Glare(FOV, ref_black=None, learnable=("ref_black",))
