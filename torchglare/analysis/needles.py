"""The needle measure: how much a glare pattern is made of radial streaks (the ciliary corona).

Along a circle of radius r about the source, a pattern of radial needles varies strongly with
angle (azimuthal contrast: std/mean of the values on the circle) and varies the same way on the
next circle out (radial coherence: the correlation of the angular profiles on the circles r and
``ratio``·r). Rings have contrast 0; random radial streaks have coherence near 1; isotropic speckle
has contrast but low coherence once ``(ratio − 1)·r`` exceeds its grain. The needles' width is the
arc length over which the angular profile stays correlated (autocorrelation above 1/2, both sides):
a needle of the pupil's grain λf/(2na) is that wide at every radius, while a texture stretched
around the ring widens with r.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

__all__ = ["NeedleMeasure", "needle_measure"]


@dataclass(frozen=True)
class NeedleMeasure:
    """Per-circle and annulus values of the needle measure.

    Attributes:
        radii: ``(R,)`` circle radii, in the units of ``spacing`` (geometric, factor ``ratio``).
        contrast: ``(..., R)`` std/mean of the image on each circle.
        coherence: ``(..., R − 1)`` Pearson correlation of the angular profiles on circles k and k + 1.
        width: ``(..., R)`` arc length (units of ``spacing``) over which each circle's angular
            autocorrelation is above 1/2, both sides (the needles' width across).
        mean_contrast, mean_coherence: ``(...)`` their means over the annulus.
    """

    radii: torch.Tensor
    contrast: torch.Tensor
    coherence: torch.Tensor
    width: torch.Tensor

    @property
    def mean_contrast(self) -> torch.Tensor:
        return self.contrast.mean(dim=-1)

    @property
    def mean_coherence(self) -> torch.Tensor:
        return self.coherence.mean(dim=-1)

    @property
    def mean_width(self) -> torch.Tensor:
        return self.width.mean(dim=-1)

    def summary(self) -> str:
        c, k = self.mean_contrast, self.mean_coherence
        fmt = lambda t: f"{float(t):.3f}" if t.numel() == 1 else str([round(float(v), 3) for v in t.reshape(-1)])  # noqa: E731
        return f"needle contrast {fmt(c)}, radial coherence {fmt(k)}, width {fmt(self.mean_width)} over r = {float(self.radii[0]):.4g}–{float(self.radii[-1]):.4g}"


def needle_measure(image: torch.Tensor, r_min: float, r_max: float, *, spacing: float = 1.0,
                   centre: tuple[float, float] | None = None, ratio: float = 1.04,
                   samples: int | None = None) -> NeedleMeasure:
    """Azimuthal contrast and radial coherence of ``image`` over the annulus ``r_min``–``r_max`` about ``centre``.

    The image is sampled (bilinearly) on circles of radii ``r_min·ratio^k`` up to ``r_max``, all at
    the same ``samples`` angles (default: two samples per pixel of arc on the outer circle).

    Args:
        image: ``(..., H, W)`` non-negative values (a kernel, a stimulus, display values).
        r_min, r_max: the annulus, in units of ``spacing``; ``0 < r_min < r_max``, and the outer
            circle must lie inside the image.
        spacing: pixel pitch (metres for a retinal kernel; 1 for radii in pixels).
        centre: ``(row, col)`` of the source in pixels (default ``(H // 2, W // 2)``).
        ratio: radius ratio of neighbouring circles, ``> 1`` (Issue: 1.04).

    Shape:
        image ``(..., H, W)``; ``contrast`` ``(..., R)``, ``coherence`` ``(..., R − 1)``.
    """
    if image.ndim < 2:
        raise ValueError(f"image must have shape (..., H, W), got {tuple(image.shape)}")
    if not (0 < r_min < r_max):
        raise ValueError(f"the annulus needs 0 < r_min < r_max, got r_min={r_min!r}, r_max={r_max!r}")
    if not ratio > 1:
        raise ValueError(f"ratio must be > 1, got {ratio!r}")
    if not spacing > 0:
        raise ValueError(f"spacing must be positive, got {spacing!r}")
    h, w = image.shape[-2:]
    cy, cx = (h // 2, w // 2) if centre is None else (float(centre[0]), float(centre[1]))
    lo, hi = r_min / spacing, r_max / spacing
    if hi > min(cy, cx, h - 1 - cy, w - 1 - cx):
        raise ValueError(f"r_max = {r_max:g} reaches outside the image (centre {(cy, cx)}, shape {(h, w)})")
    count = max(2, int(math.floor(math.log(hi / lo) / math.log(ratio))) + 1)
    radii = lo * ratio ** torch.arange(count, dtype=torch.float64)
    n = samples or max(64, int(math.ceil(4 * math.pi * hi)))
    theta = torch.arange(n, dtype=torch.float64) * (2 * math.pi / n)
    ys = cy + radii[:, None] * torch.sin(theta)[None, :]
    xs = cx + radii[:, None] * torch.cos(theta)[None, :]
    # grid_sample with align_corners=True: -1 and 1 are the centres of the first and last pixels
    grid = torch.stack([2 * xs / (w - 1) - 1, 2 * ys / (h - 1) - 1], dim=-1).to(image.device)
    lead = image.shape[:-2]
    flat = image.reshape(-1, 1, h, w).to(torch.float64)
    vals = F.grid_sample(flat, grid[None].expand(flat.shape[0], -1, -1, -1), mode="bilinear", align_corners=True)[:, 0]
    mean = vals.mean(dim=-1)
    std = vals.std(dim=-1, correction=0)
    contrast = torch.where(mean > 0, std / mean.clamp_min(torch.finfo(torch.float64).tiny), torch.zeros_like(mean))
    z = vals - mean[..., None]
    num = (z[:, :-1] * z[:, 1:]).mean(dim=-1)
    den = std[:, :-1] * std[:, 1:]
    coherence = torch.where(den > 0, num / den.clamp_min(torch.finfo(torch.float64).tiny), torch.zeros_like(num))
    # angular autocorrelation (circular, by FFT) → the first lag below 1/2, linearly interpolated
    spec = torch.fft.rfft(z, dim=-1)
    acf = torch.fft.irfft(spec.abs() ** 2, n=n, dim=-1)[..., : n // 2 + 1]
    acf = acf / acf[..., :1].clamp_min(torch.finfo(torch.float64).tiny)
    below = acf < 0.5
    first = torch.where(below.any(-1), below.to(torch.int8).argmax(-1), torch.full_like(mean, n // 2, dtype=torch.int64))
    a0 = acf.gather(-1, (first - 1).clamp_min(0)[..., None])[..., 0]
    a1 = acf.gather(-1, first[..., None])[..., 0]
    lag = (first - 1).clamp_min(0) + ((a0 - 0.5) / (a0 - a1).clamp_min(1e-12)).clamp(0, 1)
    width = 2 * lag * (2 * math.pi / n) * radii[None, :].to(lag.device)
    return NeedleMeasure(radii * spacing, contrast.reshape(*lead, count), coherence.reshape(*lead, count - 1),
                         (width * spacing).reshape(*lead, count))
