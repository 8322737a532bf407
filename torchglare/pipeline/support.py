"""Where a kernel of a given size can reach from the sources: the rest of the picture keeps out the FFT's round-off."""

from __future__ import annotations

import torch
import torch.nn.functional as F

__all__ = ["source_support"]


def source_support(weights: torch.Tensor, size: int, steps: int = 4) -> torch.Tensor:
    """0 where no kernel of ``size`` pixels centred on a source pixel (``weights > 0``) reaches, 1
    elsewhere: the FFT's round-off (≈ 1e-7 of the brightest source in float32) stays out of the rest
    of the picture.

    A dilation on blocks of ``b = ⌈(size // 2) / steps⌉`` pixels (one pass over the image, whatever the
    kernel size): the support holds every pixel within ``size // 2`` of a source and none farther than
    ``(steps + 1)·b − 1``.

    Shape:
        ``weights``: ``(B, 1, H, W)``; output the same, no gradient.
    """
    r = size // 2
    h, w = weights.shape[-2:]
    with torch.no_grad():
        m = (weights > 0).to(weights.dtype)
        b = max(1, -(-r // steps))
        k = -(-r // b)  # blocks to dilate by
        coarse = F.max_pool2d(m, b, stride=b, ceil_mode=True) if b > 1 else m
        coarse = F.max_pool2d(coarse, 2 * k + 1, stride=1, padding=k)
        if b > 1:
            hc, wc = coarse.shape[-2:]
            coarse = F.interpolate(coarse, size=(hc * b, wc * b), mode="nearest")[..., :h, :w]
        return coarse
