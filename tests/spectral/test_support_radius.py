"""``support_radius`` (row extents, no r² plane) against the brute-force maximum over every open sample."""

import math

import pytest
import torch

from torchglare import optics
from torchglare.spectral.anchors import support_radius


def _brute(mask: torch.Tensor, grid: optics.Grid) -> float:
    x = grid.coords(dtype=torch.float64)
    r2 = x[:, None] ** 2 + x[None, :] ** 2
    on = mask != 0
    return math.sqrt(float(r2[on].max())) if bool(on.any()) else 0.0


@pytest.mark.parametrize("n", [64, 65])
@pytest.mark.parametrize("dtype", [torch.float32, torch.complex64])
def test_support_radius_matches_brute_force(n, dtype):
    g = optics.Grid(n, 2.2e-3)
    gen = torch.Generator().manual_seed(n)
    for density in (0.0, 0.002, 0.05, 1.0):
        mask = (torch.rand(n, n, generator=gen) < density).to(dtype) * (1 - 2j if dtype.is_complex else -0.5)
        assert support_radius(mask, g) == _brute(mask, g)
    lone = torch.zeros(n, n, dtype=dtype)
    lone[n - 1, 2] = 1  # one open sample in a corner row, left of the axis
    assert support_radius(lone, g) == _brute(lone, g) > 0
