"""B^p / B^s of float32 by a table on the float's bit pattern: the eager CPU forward without gradient.

The brightness functions of :mod:`~torchglare.response.brightness` take about 16 elementwise passes
(a logarithm, clamps, a degree-7 Horner scheme). For a float32 ``r = x / L₁ ≥ 0`` the top 17 bits
of its pattern (sign, exponent, 8 mantissa bits) name one of 256 segments per octave, inside which
the value is linear in the low 15 bits; B on that segment is replaced by its chord,
``B ≈ c₀[i] + c₁[i]·r`` (``i = bits >> 15``), with ``c₀``, ``c₁`` computed in float64 from the fit
at the segment's two ends and stored in float32. Four passes (the index, two gathers, one
``addcmul``), no logarithm. The chord is exact at every node and, to rounding, below level 1, where
B is linear; zero, subnormal and huge values are segments like any other (the last finite one ends
at 2¹²⁸).

**Error bound** against the float64 fit, for float32 luminances up to 10¹² cd/m² (tested at every
node, at every segment's midpoint and on random values, both photoreceptors): **7·10⁻⁵ levels for
cones, 2·10⁻⁵ levels for rods**. The chord's error is at most ``h²/8·max|B''|`` with ``h ≤ r/256``:
on the Weber branch ``w/(8·256²)``, 3.5·10⁻⁵ levels for cones (``w`` = 18.5 levels per unit of
ln L) and 6·10⁻⁶ for rods; the rest is float32 rounding of ``c₀`` and of the sum (half an ulp of B
each, 1.5·10⁻⁵ levels at B ≈ 470, i.e. 10¹² cd/m²) — the order of the exact function's own float32
rounding. It is far below the fit's error at the exact levels of Eq. 15 (0.0168 and 0.0315 levels).

Entries for negative patterns (−0 included) are ``c₀ = c₁ = 0``: negative stimulus gives 0, as
the exact function's clamp does; those of +inf and NaN are ``c₀ = 0, c₁ = 1``, so +inf gives inf
and NaN stays NaN. Only −inf differs (0·(−inf) is NaN): callers send −inf (and NaN) elsewhere or
clamp it to a finite negative first.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

__all__ = ["TABLE_BITS", "chord_table", "joint_chord_table", "segment_index", "chord_into_", "table_brightness_"]

TABLE_BITS = 17
"""Bits of the float32 pattern that index the table (sign, 8 exponent and 8 mantissa bits)."""

_SHIFT = 32 - TABLE_BITS
_FIRST_NON_FINITE = 0x7F800000 >> _SHIFT  # the index of +inf's pattern (and of NaNs above it)
_FIRST_NEGATIVE = 1 << (TABLE_BITS - 1)


@functools.lru_cache(maxsize=4)
def chord_table(fit) -> tuple[torch.Tensor, torch.Tensor]:
    """``(c0, c1)``: the ``(2¹⁷,)`` float32 CPU coefficients of each segment's chord of ``fit``
    (a :class:`~torchglare.response.BrightnessFit`), as a function of ``r = x / L₁``. Computed once
    per fit and never written: the arithmetic in numpy and the fit in blocks of ATen's grain size, all
    in this thread (a thread-pool round per pass can wait milliseconds for a descheduled thread on a
    loaded machine: so built, the two tables took 40 ms at load 2, against 0.5–1 s with whole-table passes)."""
    from .brightness import _CHUNK, _value_of_ratio  # the exact float64 function whose chords these are

    bits = (np.arange(_FIRST_NON_FINITE, dtype=np.int64) << _SHIFT).astype(np.uint32)
    nodes = np.append(bits.view(np.float32).astype(np.float64), 2.0**128)  # the finite non-negative nodes, then 2¹²⁸
    levels = np.concatenate([_value_of_ratio(torch.from_numpy(nodes[i : i + _CHUNK].copy()), fit).numpy()
                             for i in range(0, len(nodes), _CHUNK)])
    c0, c1 = np.zeros(1 << TABLE_BITS), np.zeros(1 << TABLE_BITS)
    c1[:_FIRST_NON_FINITE] = np.diff(levels) / np.diff(nodes)
    c0[:_FIRST_NON_FINITE] = levels[:-1] - c1[:_FIRST_NON_FINITE] * nodes[:-1]
    c1[_FIRST_NON_FINITE:_FIRST_NEGATIVE] = 1.0  # +inf stays inf, NaN stays NaN
    return torch.from_numpy(c0.astype(np.float32)), torch.from_numpy(c1.astype(np.float32))


@functools.lru_cache(maxsize=4)
def joint_chord_table(*fits) -> tuple[torch.Tensor, torch.Tensor]:
    """The chord tables of ``fits`` laid end to end, each turned by half its length so that the
    sign-extended index ``(bits >> 15) + 2¹⁶ + j·2¹⁷`` reads fit ``j`` (negative patterns first: no mask)."""
    half = 1 << (TABLE_BITS - 1)
    tables = [chord_table(fit) for fit in fits]
    return tuple(torch.from_numpy(np.concatenate([np.roll(t[k].numpy(), half) for t in tables])) for k in (0, 1))


def segment_index(r: torch.Tensor, low: float) -> torch.Tensor:
    """The table index of every element of ``r`` (a contiguous float32 CPU tensor whose minimum is
    ``low``), a new int32 tensor of ``r``'s shape: the top 17 bits of its pattern."""
    index = r.view(torch.int32) >> _SHIFT
    if not low > 0.0:  # negative patterns (−0 included) have the sign bit: index them from 2¹⁶ up
        index.bitwise_and_((1 << TABLE_BITS) - 1)
    return index


def chord_into_(r: torch.Tensor, index: torch.Tensor, c0: torch.Tensor, c1: torch.Tensor) -> torch.Tensor:
    """``c0[index] + c1[index]·r`` written into ``r`` (contiguous) and returned."""
    flat, at = r.view(-1), index.view(-1)
    return torch.addcmul(torch.index_select(c0, 0, at), flat, torch.index_select(c1, 0, at), out=flat).view_as(r)


def table_brightness_(r: torch.Tensor, fit, low: float) -> torch.Tensor:
    """B from ``r = x / L₁`` by the chord table, written into ``r`` and returned.

    ``r``: a contiguous float32 CPU tensor without NaN or −inf (the caller checked; ``low`` is its
    minimum, which says whether a negative or −0 pattern may be present).
    """
    return chord_into_(r, segment_index(r, low), *chord_table(fit))
