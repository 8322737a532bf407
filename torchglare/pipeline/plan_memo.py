"""Rounded planning inputs and a small memo of plans, so that a training loop plans once per level.

:class:`~torchglare.pipeline.Glare` plans from continuous numbers — the adaptation luminance (which
also sets the pupil), the brightest source's luminance. Rounded to levels of a relative step
(:func:`level`), they take the same value for images that differ a little, and the plans and
thresholds computed from a level are kept in a :class:`PlanMemo` (an explicit, bounded object
held by the module, emptied when it is pickled).

The error of the 1 % step (``benchmarks/pupil_step.py``, second table): moving the source and
background luminances by ±0.5 % left the plan (grids, window, wavelengths, supersampling — hence
the PSF) unchanged in 16 of 16 cases over backgrounds 0.1–500 cd/m², and moves the source
threshold by at most 0.5 %: only pixels within 0.5 % of the threshold, whose glare is at the edge
of visibility by the threshold's definition, can change between source and background.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any, Callable, Hashable

from .kernel_cache import KernelCache

__all__ = ["LUMINANCE_STEP", "PlanMemo", "level"]

LUMINANCE_STEP = 0.01  # relative step of the luminances the planner sees (±0.5 %)


def level(value: float, step: float = LUMINANCE_STEP) -> float:
    """``value > 0`` rounded to the nearest ``(1 + step)^k`` (relative error ≤ ``step / 2``); 0, inf and
    NaN, and any value with ``step = 0``, are returned as they are."""
    if step == 0 or not (0 < value < math.inf):
        return value
    base = math.log1p(step)
    return math.exp(round(math.log(value) / base) * base)


class PlanMemo:
    """At most ``size`` results of ``compute()`` by key, the least recently used dropped first.

    ``hits`` and ``misses`` count the look-ups (for tests and for users checking that a loop does
    not re-plan). ``kernels`` is a :class:`~torchglare.pipeline.kernel_cache.KernelCache` of the
    prepared convolutions (kernel spectra) of the plans' PSFs, emptied with the memo.
    """

    def __init__(self, size: int = 64):
        self.size = int(size)
        self.entries: OrderedDict[Hashable, Any] = OrderedDict()
        self.hits = self.misses = 0
        self.kernels = KernelCache()

    def get(self, key: Hashable, compute: Callable[[], Any]) -> Any:
        if key in self.entries:
            self.hits += 1
            self.entries.move_to_end(key)
            return self.entries[key]
        self.misses += 1
        value = compute()
        self.entries[key] = value
        while len(self.entries) > self.size:
            self.entries.popitem(last=False)
        return value

    def clear(self) -> None:
        self.entries.clear()
        self.kernels.clear()
        self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self.entries)
