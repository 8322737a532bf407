"""Buffers that a prepared convolution reuses from call to call (issue 13, item 4).

A 1080p frame's four channels in float32 take 33 MB, its zero-padded FFT inputs and spectra 44–46 MB:
above glibc's largest mmap threshold (32 MB), so every such temporary is a fresh mapping whose pages
fault in (about 10⁴ faults each). The convolutions therefore run one channel plane at a time (a plane's
temporaries, 9–11 MB, are reused from the heap), and a :class:`Workspace` held by the prepared
convolution (in the module's :class:`~torchglare.pipeline.kernel_cache.KernelCache`) lends the zero-padded
input planes, whose margins stay zero between calls: :meth:`Workspace.take` hands over the buffer kept
under a key (or makes one), :meth:`Workspace.give` returns it. A buffer is out of the workspace while it
is used, so two concurrent calls never share one (the second makes its own). Only temporaries that no
result refers to are lent, and none inside an autograd graph.
"""

from __future__ import annotations

from typing import Callable, Hashable

import torch

__all__ = ["Workspace"]


class Workspace:
    """Reusable temporaries by key (shape, dtype and device belong in the key)."""

    def __init__(self):
        self._free: dict[Hashable, torch.Tensor] = {}

    def take(self, key: Hashable, make: Callable[[], torch.Tensor]) -> torch.Tensor:
        buf = self._free.pop(key, None)
        return make() if buf is None else buf

    def give(self, key: Hashable, buf: torch.Tensor) -> None:
        self._free[key] = buf

    @property
    def nbytes(self) -> int:
        return sum(t.numel() * t.element_size() for t in self._free.values())

    def clear(self) -> None:
        self._free.clear()
