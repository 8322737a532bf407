"""The demo's caps keep its pictures free of what the plan itself reports as visible: the night scene's folded
particle halos (18 JND at the former 2048² pupil grid) and pixels integrated below the band-limited rule."""

import pytest
import torch

from torchglare import Glare
from torchglare.commands import DEMO_DEFAULT
from torchglare.eye import Eye
from torchglare.scenes import daytime, night_driving


@pytest.mark.parametrize("scene", [night_driving, daytime])
def test_demo_caps_leave_no_visible_plan_error(scene):
    (width, height), wavelengths, window, pupil = DEMO_DEFAULT
    sc = scene(height, width, dtype=torch.float64)
    glare = Glare(sc.field_of_view, eye=Eye(sc.pupil_radius), depiction="fovea", sources="points", ref_black=None,
                  progress=False, max_wavelengths=wavelengths, max_window=window, max_pupil_size=pupil)
    plan = glare.plan(sc.image[None])
    assert plan.bounds["pupil_aliasing"] < 1.0  # JND of folded halo light
    assert plan.bounds["pixel"] == 0.0  # the sub-samples meet the band-limited rule: shared anchors
    assert plan.grid.size <= pupil and plan.out.size <= window and plan.wavelength_count <= wavelengths
