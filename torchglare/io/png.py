"""Write display images as 8- or 16-bit PNG, atomically (:func:`write_png`)."""

from __future__ import annotations

import os

import kornia.io
import torch

from ..errors import PngError
from .atomic import atomic_path

__all__ = ["write_png"]


def write_png(path: str | os.PathLike, image: torch.Tensor, *, bits: int = 8) -> None:
    """Write a display image in [0, 1] as a PNG file (encoded by kornia-rs), atomically.

    Values are clamped to [0, 1] and rounded to the nearest code, ``round(v · (2^bits − 1))``. No
    transfer curve is applied: ``image`` must already be display-encoded (e.g. the output of the
    response stage). The file is written beside ``path`` and renamed onto it (see
    :func:`~torchglare.io.atomic.atomic_path`), so a failure never leaves a partial PNG.

    Args:
        path: the file to write (replaced if it exists).
        image: ``(3, H, W)`` RGB or ``(1, H, W)`` grey, floating point, any device.
        bits: 8 or 16 bits per sample.

    Raises:
        ValueError: for a bad ``image`` (shape, dtype, NaN) or ``bits``.
        PngError (an OSError): when the file cannot be written (the cause is in the message).
    """
    if bits not in (8, 16) or isinstance(bits, bool):
        raise ValueError(f"bits must be 8 or 16, got {bits!r}")
    if not isinstance(image, torch.Tensor) or not image.is_floating_point():
        raise ValueError(f"image must be a floating-point tensor, got {getattr(image, 'dtype', type(image).__name__)}")
    if image.dim() != 3 or image.shape[0] not in (1, 3) or image.shape[1] < 1 or image.shape[2] < 1:
        raise ValueError(f"image must have shape (3, H, W) or (1, H, W) with H, W ≥ 1, got {tuple(image.shape)}")
    image = image.detach()
    if torch.isnan(image).any():
        raise ValueError("image holds NaN values; a display image must be in [0, 1]")
    top = (1 << bits) - 1
    codes = (image.to(torch.float64).clamp(0.0, 1.0) * top).round()
    codes = codes.to(torch.uint8 if bits == 8 else torch.uint16).cpu().contiguous()
    path = os.fspath(path)
    try:
        with atomic_path(path, suffix=".png") as tmp:
            kornia.io.write_image(tmp, codes)
    except Exception as e:  # kornia-rs raises bare Exception; OSError for folders
        raise PngError(f"cannot write PNG file '{path}': {type(e).__name__}: {e}") from None
