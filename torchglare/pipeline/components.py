"""The compact bright sources among an image's glare sources (the lights a viewer sees as points):
8-connected components of a pixel mask (:func:`scipy.ndimage.label`, on the CPU) and their sizes. A
component too large to be a point is searched again for brighter cores within its own bounding box
(on the demo's 1080p night frame 30 ms against 76 ms for labelling the whole frame at every level)."""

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
    first = 0
    for i in range(y.shape[0]):
        # each large component is searched again within its own bounding box (a small part of the frame)
        work = [(slice(0, y.shape[1]), slice(0, y.shape[2]), None, float(threshold))]
        while work:
            rows, cols, inside, level = work.pop()
            first, large = _compact_in(y[i, rows, cols], out[i, rows, cols], inside, level, max_size, first)
            work += [(_within(r, rows), _within(c, cols), pixels, level * step) for r, c, pixels in large]
    return torch.from_numpy(out).to(luminance.device)


def _within(inner: slice, outer: slice) -> slice:
    """``inner`` (a slice of a crop) as a slice of the frame the crop ``outer`` was taken from."""
    return slice(outer.start + inner.start, outer.start + inner.stop)


def _compact_in(y: np.ndarray, out: np.ndarray, inside, level: float, max_size: int, first: int) -> tuple[int, list]:
    """One level of :func:`compact_components` on a crop ``y`` (``inside``: the pixels of the component being
    searched, or None): its compact components' ids (from ``first``) written into ``out`` (the crop's view).
    Returns the next free id and, per large component, ``(rows, cols, pixels)``: its bounding box within the
    crop and its pixels there."""
    from scipy import ndimage

    candidate = y >= level
    if inside is not None:
        candidate &= inside
    labels, n = ndimage.label(candidate, structure=_EIGHT)
    if n == 0:
        return first, []
    boxes = ndimage.find_objects(labels)
    small = np.array([max(r.stop - r.start, c.stop - c.start) <= max_size for r, c in boxes])
    ids = np.full(n + 1, -1, dtype=np.int64)
    ids[1:][small] = first + np.arange(int(small.sum()))
    np.copyto(out, ids[labels], where=labels > 0)
    large = [(*boxes[k], labels[boxes[k]] == k + 1) for k in np.flatnonzero(~small)]
    return first + int(small.sum()), large
