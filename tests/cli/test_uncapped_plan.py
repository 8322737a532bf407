"""``render.uncapped_plan`` reuses the capped plan only when no cap bound it (the line "capped: ..." stays true)."""

import pytest
import torch

from torchglare import Glare
from torchglare.render import uncapped_plan

FOV = 0.7  # rad, about 40°


@pytest.fixture(scope="module")
def image():
    im = torch.full((3, 96, 96), 50.0, dtype=torch.float64)  # cd/m²: a 1.9 mm pupil, a 1080² pupil grid
    im[:, 47:50, 47:50] = 1e4
    return im


def _fields(plan):
    return plan.grid, plan.out, plan.wavelengths, plan.supersample, plan.tail, plan.window_radius


def test_a_plan_no_cap_bound_is_its_own_uncapped_plan(image):
    g = Glare(FOV)
    plan = g.plan(image[None])
    assert plan.grid.size < g.max_pupil_size
    assert uncapped_plan(g, image, plan) is plan
    assert _fields(uncapped_plan(g, image)) == _fields(plan)  # planned again without caps: the same


@pytest.mark.parametrize("cap", ["max_wavelengths", "max_window", "max_pupil_size"])
def test_a_bound_cap_is_planned_again_without_it(image, cap):
    free = Glare(FOV).plan(image[None])
    value = {"max_wavelengths": free.wavelength_count - 1, "max_window": free.out.size - 2,
             "max_pupil_size": free.grid.size // 2}[cap]
    g = Glare(FOV, **{cap: value})
    plan = g.plan(image[None])
    got = uncapped_plan(g, image, plan)
    assert got is not plan and _fields(got) != _fields(plan)
    assert _fields(got) == _fields(free)


@pytest.mark.parametrize("cap", ["max_wavelengths", "max_window", "max_pupil_size"])
def test_a_cap_at_the_planned_value_is_checked_by_planning_again(image, cap):
    """At the cap itself the plan cannot tell whether the cap bound: it is planned again, and agrees."""
    free = Glare(FOV).plan(image[None])
    value = {"max_wavelengths": free.wavelength_count, "max_window": free.out.size,
             "max_pupil_size": free.grid.size}[cap]
    g = Glare(FOV, **{cap: value})
    plan = g.plan(image[None])
    got = uncapped_plan(g, image, plan)
    assert got is not plan and _fields(got) == _fields(free)
