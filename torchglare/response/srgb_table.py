"""The sRGB curve and its inverse on float32 by chord tables on the float's bit pattern.

:func:`kornia.color.linear_rgb_to_rgb` takes a clamp, a ``pow``, two affine passes, a comparison and a
``where``, and :func:`kornia.color.rgb_to_linear_rgb` as many: on a 1080p frame the ``pow`` alone costs
about as much as all of Eq. 16–18 by the brightness tables, and the two curves were 40 % of a
:class:`~torchglare.augment.RandomGlare` batch. As in :mod:`~torchglare.response.brightness_table`, the
top bits of the pattern (sign, exponent and the leading mantissa bits) name one segment of an octave,
and the curve on that segment is its chord, ``c₀[i] + c₁[i]·x``, with ``c₀``, ``c₁`` from the curve (as
kornia evaluates it, :data:`~torchglare.response.SRGB_CURVE`) at the segment's ends in float64, stored in
float32.

**Error bounds** against the curves in float64: a chord is off by at most ``h²/8·max|f''|`` with ``h`` the
segment's width. The encoding ``1.055·x^a − 0.055`` (``a = 1/2.4``) on 256 segments per octave (17 bits):
``1.055·a(1 − a)/(8·256²)·x^a ≈ 4.9·10⁻⁷·x^a``; the decoding ``((x + 0.055)/1.055)^2.4`` on 1024 (19 bits):
``2.4·1.4/(8·1024²)·f(x) ≈ 4·10⁻⁷·f(x)``. Below the threshold both are linear, so the chords are exact to
rounding (the one segment that holds the kink is off by less than 10⁻⁷). With float32 rounding of the
coefficients and the sum, **encoding: |Δ| ≤ 10⁻⁶·max(1, x^a); decoding: |Δ| ≤ 10⁻⁶·f(x) + 2·10⁻⁸**
(the constant: the chord across the decoding's kink at 0.04045, 1.1·10⁻⁸; tested at every segment's
midpoint and on random values; measured 5.5·10⁻⁷ and 5.9·10⁻⁷ relative, the order of kornia's own float32
evaluation, 5.5·10⁻⁷ and 5.9·10⁻⁷).

Entries of negative patterns (−0 included) hold the curve's linear part (``c₀ = 0``, ``c₁`` = 12.92 or
1/12.92), which kornia applies below the threshold; +inf and the NaNs above it are ``c₀ = 0, c₁ = 1``.
So NaN stays NaN and ±inf stays ±inf, as in kornia.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

__all__ = ["ENCODE_BITS", "DECODE_BITS", "srgb_chord_table", "table_srgb_", "srgb_curve"]

ENCODE_BITS = 17  # sign, 8 exponent and 8 mantissa bits: 256 segments per octave
DECODE_BITS = 19  # 1024 segments per octave: the decoding's exponent 2.4 bends 6× more than 1/2.4
BLOCK = 1 << 16  # elements per block of srgb_curve: its int32 index and two gathers stay in cache


def _encode(x: np.ndarray, c: dict) -> np.ndarray:
    above = c["scale"] * np.maximum(x, c["threshold"]) ** c["exponent"] - c["offset"]
    return np.where(x > c["threshold"], above, c["linear_slope"] * x)


def _decode(x: np.ndarray, c: dict) -> np.ndarray:
    knee = 0.04045  # kornia's threshold of rgb_to_linear_rgb (threshold × slope to 6 digits)
    above = ((np.maximum(x, knee) + c["offset"]) / c["scale"]) ** (1.0 / c["exponent"])
    return np.where(x > knee, above, x / c["linear_slope"])


@functools.lru_cache(maxsize=2)
def srgb_chord_table(inverse: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """``(c0, c1)``: the float32 CPU chord coefficients of the sRGB encoding (``inverse=False``,
    ``2^ENCODE_BITS`` entries) or decoding (``2^DECODE_BITS``), turned by half their length so that the
    sign-extended index ``(bits >> (32 − b)) + 2^(b−1)`` reads them (negative patterns first, as
    :func:`~torchglare.response.brightness_table.joint_chord_table` lays its tables). Never written."""
    from .constants import SRGB_CURVE  # not at import: constants imports the response module, which imports this one

    b = DECODE_BITS if inverse else ENCODE_BITS
    shift = 32 - b
    first_non_finite, first_negative = 0x7F800000 >> shift, 1 << (b - 1)
    bits = (np.arange(first_non_finite, dtype=np.int64) << shift).astype(np.uint32)
    nodes = np.append(bits.view(np.float32).astype(np.float64), 2.0**128)
    with np.errstate(over="ignore"):  # the decoding of the last segments exceeds float64: those chords are inf
        values = (_decode if inverse else _encode)(nodes, SRGB_CURVE)
        c0, c1 = np.zeros(1 << b), np.zeros(1 << b)
        c1[:first_non_finite] = np.diff(values) / np.diff(nodes)
        c0[:first_non_finite] = values[:-1] - c1[:first_non_finite] * nodes[:-1]
    top = np.finfo(np.float32).max
    over = ~((np.abs(c0[:first_non_finite]) <= top) & (np.abs(c1[:first_non_finite]) <= top) & (np.abs(values[1:]) <= top))
    c0[:first_non_finite][over], c1[:first_non_finite][over] = 0.0, np.inf  # the curve (or a chord's coefficients) beyond float32 there: inf
    c1[first_non_finite:first_negative] = 1.0  # +inf stays inf, NaN stays NaN
    slope = SRGB_CURVE["linear_slope"]
    c1[first_negative:] = 1.0 / slope if inverse else slope  # negative values (and −0, −inf, negative NaNs)
    half = 1 << (b - 1)
    return tuple(torch.from_numpy(np.roll(t, half).astype(np.float32)) for t in (c0, c1))


def table_srgb_(x: torch.Tensor, index: torch.Tensor, gathered: torch.Tensor, inverse: bool = False,
                out: torch.Tensor | None = None) -> torch.Tensor:
    """The sRGB encoding (or with ``inverse`` its decoding) of float32 CPU ``x`` by the chord table, written
    into ``out`` (default: ``x`` itself) and returned. ``index`` (int32) and ``gathered`` (``(2, n)`` float32,
    ``n ≥ x.numel()``) are the caller's scratch buffers; ``x`` may be a strided view whose rows are contiguous.

    Shape:
        ``x``, ``out``: ``(R, n)`` (any shape whose last axis has stride 1); ``index``: at least ``x.numel()``.
    """
    b = DECODE_BITS if inverse else ENCODE_BITS
    n = x.numel()
    at = index[:n].view(x.shape)
    torch.bitwise_right_shift(x.view(torch.int32), 32 - b, out=at)
    at.add_(1 << (b - 1))
    flat = at.view(-1)
    c0, c1 = srgb_chord_table(inverse)
    g0, g1 = gathered[0, :n], gathered[1, :n]
    torch.index_select(c0, 0, flat, out=g0)
    torch.index_select(c1, 0, flat, out=g1)
    return torch.addcmul(g0.view(x.shape), x, g1.view(x.shape), out=x if out is None else out)


def srgb_curve(x: torch.Tensor, inverse: bool = False) -> torch.Tensor:
    """:func:`kornia.color.linear_rgb_to_rgb` of ``x`` (``inverse``: :func:`kornia.color.rgb_to_linear_rgb`),
    a new tensor: by the chord tables (within the module's bounds) for a float32 CPU tensor that needs no
    gradient, in blocks of :data:`BLOCK` elements; otherwise by kornia itself (the exact curve, autograd).

    Shape:
        ``(*, 3, H, W)`` → the same.
    """
    from kornia.color import linear_rgb_to_rgb, rgb_to_linear_rgb

    exact = rgb_to_linear_rgb if inverse else linear_rgb_to_rgb
    if (x.dtype != torch.float32 or x.device.type != "cpu" or (torch.is_grad_enabled() and x.requires_grad)
            or torch.compiler.is_compiling()):
        return exact(x)
    if x.dim() < 3 or x.shape[-3] != 3:
        return exact(x)  # kornia's own shape error
    x = x.contiguous()
    out = torch.empty_like(x)
    index = torch.empty(BLOCK, dtype=torch.int32)
    gathered = torch.empty(2, BLOCK, dtype=torch.float32)
    for block, into in zip(x.view(-1).split(BLOCK), out.view(-1).split(BLOCK)):
        table_srgb_(block, index, gathered, inverse, out=into)
    return out
