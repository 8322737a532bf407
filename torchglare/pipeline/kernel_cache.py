"""A small, explicit cache of prepared convolutions (kernel spectra), held with the kernels' owner.

:func:`~torchglare.pipeline.sources.add_glare` convolves every frame with the same kernels; their
spectra (and, for the multi-resolution split, the coarse far kernel and its on-image fractions)
depend only on the kernels, the image size, dtype and device. :class:`KernelCache` keeps the last few
by the identity of the kernel tensors (checked through weak references, so a freed tensor whose id
is reused never hits) and their in-place version counter (a kernel edited in place is a miss).
"""

from __future__ import annotations

import weakref
from collections import OrderedDict
from typing import Any, Callable, Hashable, Sequence

import torch

__all__ = ["KernelCache"]


class KernelCache:
    """At most ``size`` prepared convolutions and ``max_bytes`` of memory (by their ``nbytes``), the
    least recently used dropped first; ``size = 0`` turns it off. ``hits`` and ``misses`` count look-ups.
    """

    def __init__(self, size: int = 2, max_bytes: int = 2 * 2**30):
        self.size, self.max_bytes = int(size), int(max_bytes)
        self.entries: OrderedDict[Hashable, tuple[tuple, Any]] = OrderedDict()
        self.hits = self.misses = 0

    def get(self, tensors: Sequence[torch.Tensor], extra: Hashable, compute: Callable[[], Any]) -> Any:
        """The value for ``tensors`` (by identity and version) and ``extra``, computed on a miss."""
        key = (tuple((id(t), t._version) for t in tensors), extra)
        entry = self.entries.get(key)
        if entry is not None and all(ref() is t for ref, t in zip(entry[0], tensors)):
            self.hits += 1
            self.entries.move_to_end(key)
            return entry[1]
        self.misses += 1
        value = compute()
        if self.size > 0:
            self.entries[key] = (tuple(weakref.ref(t) for t in tensors), value)
            self.entries.move_to_end(key)
            while len(self.entries) > self.size or (len(self.entries) > 1 and self.nbytes > self.max_bytes):
                self.entries.popitem(last=False)
        return value

    @property
    def nbytes(self) -> int:
        return sum(getattr(v, "nbytes", 0) for _, v in self.entries.values())

    def clear(self) -> None:
        self.entries.clear()
        self.hits = self.misses = 0

    def __len__(self) -> int:
        return len(self.entries)
