"""The source weight of a pixel of linear HDR light: how much of its light the PSF spreads.

A hard split (sources at or above the glare threshold ``t`` spread by the PSF, the rest left in place)
is discontinuous: a pixel just above ``t`` keeps only the kernel's centre share of its light (0.22 at a
3.3 mm night pupil over 2-arcmin pixels), its neighbour just below keeps all of it and receives light
besides. Where ``t`` falls inside a smooth, noisy gradient (a photograph's sky) that turns the noise
into a band of white and dark single pixels. The weight therefore rises smoothly in ``ln L`` over a
factor ``ramp`` above the threshold,

    w(L) = smoothstep(ln(L/t) / ln ramp),   smoothstep(s) = s²(3 − 2s) on s clamped to [0, 1],

0 up to ``t`` (nothing below the threshold is spread, as before), 1 from ``ramp·t`` on (to
rounding). A pixel's own output ``L·(1 − w·(1 − k_c))`` then changes with its luminance at the rate
``1 − (1 − k_c)·(w + L·w′)``, where ``max(w + L·w′) = 1.70`` for the default ``ramp = 4``: a step
of noise is carried over at −0.33 to 1 times its size for kernel centre shares ``k_c ≥ 0.22`` (the
hard split: a jump of ``1 − k_c`` of the pixel's light, 0.78 of it). A wider ramp is smoother
(``ramp = 10``: −0.04 to 1) but holds back more of the glare of pixels a few times the threshold.
The ramp lies above the threshold, not below: below it, it spread (blurred) surfaces whose glare
cannot be seen, such as a candle's lit wax. The weight is C¹, so gradients through it are continuous.
"""

from __future__ import annotations

import math

import torch

__all__ = ["SOURCE_RAMP", "source_ramp"]

SOURCE_RAMP = 4.0
"""The factor above the glare threshold over which the source weight rises from 0 to 1."""


def source_ramp(luminance: torch.Tensor, threshold, ramp: float = SOURCE_RAMP) -> torch.Tensor:
    """The source weight ``w(L)`` of the module docstring, differentiable where ``luminance`` (or a tensor
    ``threshold``) needs a gradient.

    Args:
        luminance: photopic luminance, cd/m² (any shape).
        threshold: the glare threshold ``t`` ≥ 0, cd/m² (a number, or a tensor broadcasting against
            ``luminance``: one per image); 0 makes every pixel with light a whole source.
        ramp: the factor above ``t`` where the weight reaches 1, > 1.

    Shape:
        Output like ``luminance``.
    """
    if not bool((torch.as_tensor(threshold) >= 0).all()):
        raise ValueError(f"threshold must be non-negative, got {threshold!r}")
    if not ramp > 1:
        raise ValueError(f"ramp must be > 1, got {ramp!r}")
    inv = 1.0 / math.log(ramp)
    tiny = torch.finfo(luminance.dtype).tiny  # a threshold of 0: every pixel with light is a whole source
    ratio = luminance / threshold.clamp_min(tiny) if isinstance(threshold, torch.Tensor) else \
        luminance * (1.0 / max(float(threshold), tiny))
    # s = ln(max(L/t, 1))/ln(ramp): exactly 0 up to t, 1 at ramp·t to rounding
    if torch.is_grad_enabled() and ratio.requires_grad:
        s = torch.log(ratio.clamp_min(1.0)).mul(inv).clamp_max(1.0)
        return s * s * (3.0 - 2.0 * s)
    s = ratio.clamp_min_(1.0).log_().mul_(inv).clamp_max_(1.0)
    return torch.mul(s, -2.0).add_(3.0).mul_(s).mul_(s)
