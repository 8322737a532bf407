"""A strided subsample of a frame for the automatic references' percentiles (issue 13, item 4).

The reference white and black (:meth:`~torchglare.pipeline.Glare.auto_white`,
:meth:`~torchglare.pipeline.Glare._auto_black`, :func:`~torchglare.pipeline.reference_white.saturation_white`)
are percentiles of the frame's pixels: a selection over every pixel of a 1080p frame costs as much as
the rest of the response. Every ``s``-th row and column (``s`` the smallest stride that leaves at
most :data:`SAMPLE_PIXELS` per image) estimates them; frames up to that size are used whole, so their
references are exactly those of the whole frame. ``benchmarks/pipeline_cost.py`` reports the display
error of the subsampled references against the whole frame's on the demo's night scene.
"""

from __future__ import annotations

import math

import torch

__all__ = ["SAMPLE_PIXELS", "sample_stride", "strided_sample"]

SAMPLE_PIXELS = 1 << 19  # pixels per image kept for a percentile (a 1080p frame: every 2nd row and column)


def sample_stride(height: int, width: int, pixels: int | None = None) -> int:
    """The smallest ``s ≥ 1`` with ``⌈H/s⌉·⌈W/s⌉ ≤ pixels`` (default :data:`SAMPLE_PIXELS`, read at the call)."""
    pixels = SAMPLE_PIXELS if pixels is None else int(pixels)
    s = max(1, math.isqrt(max(1, (height * width) // max(1, pixels))))
    while -(-height // s) * -(-width // s) > pixels:
        s += 1
    return s


def strided_sample(x: torch.Tensor, pixels: int | None = None) -> torch.Tensor:
    """``x[..., ::s, ::s]`` with :func:`sample_stride`'s ``s`` (a view; ``x`` itself when ``s = 1``).

    Shape:
        ``(*, H, W)`` → ``(*, ⌈H/s⌉, ⌈W/s⌉)``.
    """
    s = sample_stride(*x.shape[-2:], pixels)
    return x if s == 1 else x[..., ::s, ::s]
