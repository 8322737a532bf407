"""The sRGB curve of float32 by a chord table on the float's bit pattern: the one-pass frame's encoding.

:func:`kornia.color.linear_rgb_to_rgb` takes a clamp, a ``pow``, two affine passes, a comparison and a
``where``; on a 1080p frame the ``pow`` alone is about as costly as all of Eq. 16–18 by the brightness
tables. As in :mod:`~torchglare.response.brightness_table`, the top 17 bits of the pattern name one of
256 segments per octave, and the curve on that segment is its chord, ``c₀[i] + c₁[i]·x``, ``c₀``, ``c₁``
from the curve (:data:`~torchglare.response.SRGB_CURVE`, as kornia evaluates it) at the segment's ends in
float64, stored in float32.

**Error bound** against the curve in float64: the chord's error is at most ``h²/8·max|f''|`` with
``h ≤ x/256``, i.e. ``1.055·a(1 − a)/(8·256²)·x^a ≈ 4.9·10⁻⁷·x^a`` (``a = 1/2.4``): 5·10⁻⁷ at display
white, and below the threshold the curve is linear, so the chords are exact to rounding (the one
segment that holds the threshold's kink is off by less than 10⁻⁷). With float32 rounding of the
coefficients and the sum, **|Δ| ≤ 10⁻⁶·max(1, x^a)** (tested at every segment's midpoint and on random
values; measured 5.6·10⁻⁷, the order of kornia's own float32 evaluation, 5.5–8.8·10⁻⁷) — 0.0003/255 of
display white.

Entries of negative patterns (−0 included) are ``c₀ = 0, c₁ = 12.92``, the curve's linear part, which
kornia applies below the threshold; +inf and the NaNs above it are ``c₀ = 0, c₁ = 1``. So NaN stays
NaN and ±inf stays ±inf, as in kornia.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from .brightness_table import _FIRST_NEGATIVE, _FIRST_NON_FINITE, _SHIFT, TABLE_BITS

__all__ = ["srgb_chord_table", "table_srgb_"]


def _curve(x: np.ndarray, c: dict) -> np.ndarray:

    above = c["scale"] * np.maximum(x, c["threshold"]) ** c["exponent"] - c["offset"]
    return np.where(x > c["threshold"], above, c["linear_slope"] * x)


@functools.lru_cache(maxsize=1)
def srgb_chord_table() -> tuple[torch.Tensor, torch.Tensor]:
    """``(c0, c1)``: the ``(2¹⁷,)`` float32 CPU chord coefficients of the sRGB curve, turned by half their
    length so that the sign-extended index ``(bits >> 15) + 2¹⁶`` reads them (negative patterns first, as
    :func:`~torchglare.response.brightness_table.joint_chord_table` lays its tables). Never written."""
    from .constants import SRGB_CURVE  # not at import: constants imports the response module, which imports this one

    bits = (np.arange(_FIRST_NON_FINITE, dtype=np.int64) << _SHIFT).astype(np.uint32)
    nodes = np.append(bits.view(np.float32).astype(np.float64), 2.0**128)
    values = _curve(nodes, SRGB_CURVE)
    c0, c1 = np.zeros(1 << TABLE_BITS), np.zeros(1 << TABLE_BITS)
    c1[:_FIRST_NON_FINITE] = np.diff(values) / np.diff(nodes)
    c0[:_FIRST_NON_FINITE] = values[:-1] - c1[:_FIRST_NON_FINITE] * nodes[:-1]
    c1[_FIRST_NON_FINITE:_FIRST_NEGATIVE] = 1.0  # +inf stays inf, NaN stays NaN
    c1[_FIRST_NEGATIVE:] = SRGB_CURVE["linear_slope"]  # negative values (and −0, −inf, negative NaNs)
    half = 1 << (TABLE_BITS - 1)
    return tuple(torch.from_numpy(np.roll(t, half).astype(np.float32)) for t in (c0, c1))


def table_srgb_(x: torch.Tensor, index: torch.Tensor, gathered: torch.Tensor) -> torch.Tensor:
    """The sRGB curve of float32 CPU ``x`` by the chord table, written into ``x`` and returned. ``index``
    (int32) and ``gathered`` (``(2, n)`` float32, ``n ≥ x.numel()``) are the caller's scratch buffers;
    ``x`` may be a strided view whose rows are contiguous.

    Shape:
        ``x``: ``(R, n)`` (any shape whose last axis has stride 1); ``index``: at least ``x.numel()``.
    """
    n = x.numel()
    at = index[:n].view(x.shape)
    torch.bitwise_right_shift(x.view(torch.int32), _SHIFT, out=at)
    at.add_(1 << (TABLE_BITS - 1))
    flat = at.view(-1)
    c0, c1 = srgb_chord_table()
    g0, g1 = gathered[0, :n], gathered[1, :n]
    torch.index_select(c0, 0, flat, out=g0)
    torch.index_select(c1, 0, flat, out=g1)
    return torch.addcmul(g0.view(x.shape), x, g1.view(x.shape), out=x)
