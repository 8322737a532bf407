"""Large temporaries from the heap: glibc's malloc tuned for the command line's big FFT work.

glibc serves every block above its mmap threshold (at most 32 MB by default, adjusted upward as such
blocks are freed) with a fresh mapping and hands it back on ``free``, so each new temporary of a spectral
PSF's propagations (a 2560² pupil grid: 52–105 MB per complex plane, several per anchor chunk) faults
all its pages in again: 6.2 million minor faults and 12.4 s of system time in an 18 s uncached
``torchglare render`` of a 1000² photograph. :func:`large_blocks_from_heap` raises the mmap and trim
thresholds to 1 GiB (``mallopt``), so such blocks come from the heap and are reused after ``free``: on
that render 2.5 million faults, 8.0 s system time, 15.2 s wall, at a peak resident size of 4.5 GB instead
of 3.0 GB (freed memory stays with the process). The command line calls it once at start; a library
user may call it too. It changes the whole process's allocator, so the library never calls it by
itself; where ``MALLOC_MMAP_THRESHOLD_`` or ``MALLOC_TRIM_THRESHOLD_`` is set in the environment (the
user's own choice), or the C library has no ``mallopt``, it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

__all__ = ["LARGE_BLOCK_THRESHOLD", "large_blocks_from_heap"]

LARGE_BLOCK_THRESHOLD = 1 << 30
"""Bytes below which blocks come from the heap, and free memory kept at its top (1 GiB)."""

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)


def large_blocks_from_heap(threshold: int = LARGE_BLOCK_THRESHOLD) -> bool:
    """Serve blocks below ``threshold`` bytes from the heap and keep up to ``threshold`` of freed memory
    (glibc ``mallopt(M_MMAP_THRESHOLD)`` and ``mallopt(M_TRIM_THRESHOLD)``); returns whether it did
    (not where the environment sets either threshold, or without glibc's ``mallopt``)."""
    if not (isinstance(threshold, int) and threshold > 0):
        raise ValueError(f"threshold must be a positive number of bytes, got {threshold!r}")
    if "MALLOC_MMAP_THRESHOLD_" in os.environ or "MALLOC_TRIM_THRESHOLD_" in os.environ:
        return False
    name = ctypes.util.find_library("c")
    try:
        mallopt = ctypes.CDLL(name).mallopt if name else None
    except (OSError, AttributeError):
        mallopt = None
    if mallopt is None:
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    value = min(threshold, 2**31 - 1)
    return bool(mallopt(_M_MMAP_THRESHOLD, value)) and bool(mallopt(_M_TRIM_THRESHOLD, value))
