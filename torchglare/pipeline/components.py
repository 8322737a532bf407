"""The compact bright sources among an image's glare sources (the lights a viewer sees as points):
8-connected components of a pixel mask (:func:`scipy.ndimage.label`, on the CPU) and their sizes."""

from __future__ import annotations

import numpy as np
import torch

from ..errors import ParameterError, ShapeError

__all__ = ["label_components", "compact_components", "LEVEL_STEP"]

LEVEL_STEP = 10.0  # a source too large to be a point is searched for compact cores above 10× its level
_EIGHT = np.ones((3, 3), dtype=bool)


def _label(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(labels, sides)`` of a ``(B, H, W)`` bool array: labels 1… unique over the batch (0 off the
    mask), and each component's bounding-box side (the larger of its rows and columns), index = label."""
    from scipy import ndimage

    labels = np.zeros(mask.shape, dtype=np.int64)
    sides = [np.zeros(1, dtype=np.int64)]
    count = 0
    for i, image in enumerate(mask):
        lab, n = ndimage.label(image, structure=_EIGHT)
        if n == 0:
            continue
        boxes = ndimage.find_objects(lab)
        sides.append(np.array([max(r.stop - r.start, c.stop - c.start) for r, c in boxes], dtype=np.int64))
        labels[i] = np.where(lab > 0, lab + count, 0)
        count += n
    return labels, np.concatenate(sides)


def label_components(mask: torch.Tensor) -> torch.Tensor:
    """Labels of ``mask``'s 8-connected components, unique over the batch (components never join across
    images), -1 off the mask.

    Shape:
        ``(B, H, W)`` bool → ``(B, H, W)`` int64, on the mask's device.
    """
    if not isinstance(mask, torch.Tensor) or mask.ndim != 3 or mask.dtype != torch.bool:
        raise ShapeError(f"mask must be a (B, H, W) bool tensor, got {getattr(mask, 'shape', type(mask).__name__)}")
    labels, _ = _label(mask.cpu().numpy())
    return torch.from_numpy(labels - 1).to(mask.device)


def compact_components(luminance: torch.Tensor, threshold: float, max_size: int,
                       step: float = LEVEL_STEP) -> torch.Tensor:
    """The compact bright sources of an image: components of ``luminance ≥ threshold`` whose bounding
    box is at most ``max_size`` pixels on each side; a larger component is searched again above
    ``step ×`` the level, within itself, and so on up to its peak (a lamp's filament inside its
    glowing shade, a candle's flame above its lit wax). Pixels of a large component that no compact
    core takes stay ordinary sources.

    Returns ``(B, H, W)`` int64 labels: one id ≥ 0 per compact source, -1 elsewhere.

    Shape:
        ``luminance``: ``(B, 1, H, W)`` or ``(B, H, W)``, cd/m².
    """
    if isinstance(max_size, bool) or not isinstance(max_size, int) or max_size < 1:
        raise ParameterError(f"max_size must be a positive number of pixels, got {max_size!r}")
    if not (threshold > 0 and step > 1):
        raise ParameterError(f"threshold must be > 0 and step > 1, got {threshold!r} and {step!r}")
    y = luminance.detach()
    y = y[:, 0] if y.ndim == 4 else y
    if y.ndim != 3:
        raise ShapeError(f"luminance must have shape (B, 1, H, W) or (B, H, W), got {tuple(luminance.shape)}")
    y = y.cpu().numpy()
    out = np.full(y.shape, -1, dtype=np.int64)
    candidate = y >= threshold
    level, first = float(threshold), 0
    while candidate.any():
        labels, sides = _label(candidate)
        small = (sides <= max_size)[labels] & (labels > 0)
        out[small] = labels[small] + first
        first += len(sides)
        level *= step
        candidate = (labels > 0) & ~small & (y >= level)
    return torch.from_numpy(out).to(luminance.device)
