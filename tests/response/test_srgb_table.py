"""The sRGB curve and its inverse by their chord tables against kornia's curves in float64."""

import math

import kornia
import pytest
import torch

from torchglare.response.srgb_table import DECODE_BITS, ENCODE_BITS, srgb_chord_table, srgb_curve, table_srgb_


def _kornia(v: torch.Tensor, inverse: bool) -> torch.Tensor:
    n = v.numel()
    padded = torch.cat([v, v.new_zeros(-n % 3)]).view(3, 1, -1)  # kornia takes (*, 3, H, W)
    f = kornia.color.rgb_to_linear_rgb if inverse else kornia.color.linear_rgb_to_rgb
    return f(padded).reshape(-1)[:n]


def _table(v: torch.Tensor, inverse: bool) -> torch.Tensor:
    return table_srgb_(v.clone().view(1, -1), torch.empty(v.numel(), dtype=torch.int32), torch.empty(2, v.numel()),
                       inverse).view(-1)


def _midpoints(bits: int, top: float) -> torch.Tensor:
    """The middle of every finite positive segment up to ``top`` (where a chord is farthest from the curve)."""
    shift = 32 - bits
    b = (torch.arange(0, 0x7F800000 >> shift, dtype=torch.int64) << shift) + (1 << (shift - 1))
    mid = b.to(torch.int32).view(torch.float32)
    return mid[mid < top]


def _error(x: torch.Tensor, inverse: bool, got: torch.Tensor) -> torch.Tensor:
    """|Δ| over the module's bound's scale: max(1, x^(1/2.4)) encoding; f(x) + 0.02·10⁻⁶ decoding."""
    ref = _kornia(x.double(), inverse)
    if inverse:
        return (got.double() - ref).abs() / (ref.abs() + 0.02)
    return (got.double() - ref).abs() / torch.maximum(torch.ones_like(ref), x.double().abs() ** (1 / 2.4))


@pytest.mark.parametrize("inverse", [False, True])
@pytest.mark.parametrize("values", ["midpoints", "random"])
def test_table_is_the_curve_within_its_bound(values, inverse):
    if values == "midpoints":
        x = _midpoints(DECODE_BITS if inverse else ENCODE_BITS, 1e15 if inverse else 1e30)
    else:
        g = torch.Generator().manual_seed(0)
        x = torch.cat([10 ** (torch.rand(200_000, generator=g) * 12 - 8), torch.rand(20_000, generator=g) * 2 - 1,
                       torch.tensor([0.0031308, 0.0031309, 0.04045, 0.0404499, 1.0, 0.5, 1e-30])])
    err = _error(x, inverse, _table(x, inverse))
    assert float(err.max()) <= 1e-6
    # the bound is the chord's and float32's, not slack: the table is off somewhere, by more than rounding alone
    assert float(err.max()) > 1e-8


@pytest.mark.parametrize("inverse", [False, True])
def test_table_keeps_non_finite_and_negative_values_as_kornia_does(inverse):
    x = torch.tensor([math.nan, -math.nan, math.inf, -math.inf, -1.0, -1e-3, -0.0, 0.0])
    got, ref = _table(x, inverse), _kornia(x, inverse)
    assert torch.equal(torch.isnan(got), torch.isnan(ref))
    finite = ~torch.isnan(ref)
    torch.testing.assert_close(got[finite], ref[finite], rtol=1e-6, atol=0)  # ±inf, the linear part, zero
    assert float(_table(torch.tensor([1e20, 3e38]), True).min()) == math.inf  # beyond float32: inf, as kornia's


def test_tables_are_built_once_and_turned_for_the_sign_extended_index():
    for inverse, bits, slope in ((False, ENCODE_BITS, 12.92), (True, DECODE_BITS, 1 / 12.92)):
        c0, c1 = srgb_chord_table(inverse)
        assert srgb_chord_table(inverse)[0] is c0 and c0.shape == c1.shape == (1 << bits,)
        half = 1 << (bits - 1)
        assert float(c1[half - 1]) == pytest.approx(slope) and float(c0[half - 1]) == 0.0  # −0: the linear part
        assert float(c0[half]) == 0.0 and float(c1[half]) == pytest.approx(slope)  # +0's segment, below the knee


@pytest.mark.parametrize("inverse", [False, True])
def test_srgb_curve_takes_the_table_only_where_no_gradient_is_kept(inverse):
    g = torch.Generator().manual_seed(1)
    x = torch.rand(2, 3, 40, 70, generator=g)
    exact = (kornia.color.rgb_to_linear_rgb if inverse else kornia.color.linear_rgb_to_rgb)(x)
    fast = srgb_curve(x, inverse)
    assert not torch.equal(fast, exact) and fast.shape == x.shape and fast.is_contiguous()
    torch.testing.assert_close(fast, exact, rtol=2e-6, atol=3e-8)
    strided = srgb_curve(x.transpose(-1, -2), inverse)  # a non-contiguous input: its values, its shape
    assert torch.equal(strided, fast.transpose(-1, -2))
    leaf = x.clone().requires_grad_()
    assert torch.equal(srgb_curve(leaf, inverse), exact) and srgb_curve(leaf, inverse).requires_grad  # kornia's
    wide = (kornia.color.rgb_to_linear_rgb if inverse else kornia.color.linear_rgb_to_rgb)(x.double())
    assert torch.equal(srgb_curve(x.double(), inverse), wide)  # float64: kornia's exact curve
