"""The sRGB curve by its chord table (the one-pass frame's encoding) against kornia's curve in float64."""

import math

import kornia
import pytest
import torch

from torchglare.response.brightness_table import _SHIFT
from torchglare.response.srgb_table import srgb_chord_table, table_srgb_


def _kornia(v: torch.Tensor) -> torch.Tensor:
    n = v.numel()
    padded = torch.cat([v, v.new_zeros(-n % 3)]).view(3, 1, -1)  # kornia takes (*, 3, H, W)
    return kornia.color.linear_rgb_to_rgb(padded).reshape(-1)[:n]


def _table(v: torch.Tensor) -> torch.Tensor:
    return table_srgb_(v.clone().view(1, -1), torch.empty(v.numel(), dtype=torch.int32), torch.empty(2, v.numel())).view(-1)


def _midpoints() -> torch.Tensor:
    """The middle of every finite positive segment up to 1e30 (where the chord is farthest from the curve)."""
    bits = (torch.arange(0, 0x7F800000 >> _SHIFT, dtype=torch.int64) << _SHIFT) + (1 << (_SHIFT - 1))
    mid = bits.to(torch.int32).view(torch.float32)
    return mid[mid < 1e30]


@pytest.mark.parametrize("values", ["midpoints", "random"])
def test_table_is_the_curve_within_its_bound(values):
    if values == "midpoints":
        x = _midpoints()
    else:
        g = torch.Generator().manual_seed(0)
        x = torch.cat([10 ** (torch.rand(200_000, generator=g) * 12 - 8), torch.rand(20_000, generator=g) * 2 - 1,
                       torch.tensor([0.0031308, 0.0031309, 1.0, 0.5, 1e-30])])
    ref = _kornia(x.double())
    err = (_table(x).double() - ref).abs() / torch.maximum(torch.ones_like(ref), x.double().abs() ** (1 / 2.4))
    assert float(err.max()) <= 1e-6
    # the bound is the chord's and float32's, not slack: the table is off somewhere, by more than rounding alone
    assert float(err.max()) > 1e-8


def test_table_keeps_non_finite_and_negative_values_as_kornia_does():
    x = torch.tensor([math.nan, -math.nan, math.inf, -math.inf, -1.0, -1e-3, -0.0, 0.0])
    got, ref = _table(x), _kornia(x)
    assert torch.equal(torch.isnan(got), torch.isnan(ref))
    finite = ~torch.isnan(ref)
    assert torch.equal(got[finite], ref[finite])  # ±inf, the linear part below the threshold, zero


def test_table_is_built_once_and_turned_for_the_sign_extended_index():
    c0, c1 = srgb_chord_table()
    assert srgb_chord_table()[0] is c0 and c0.shape == c1.shape == (1 << 17,)
    half = 1 << 16
    assert float(c1[half - 1]) == pytest.approx(12.92) and float(c0[half - 1]) == 0.0  # −0's pattern: the linear part
    assert float(c0[half]) == 0.0 and float(c1[half]) == pytest.approx(12.92)  # +0's segment, below the threshold
