"""Linear (zero-padded) FFT convolution of images with centred kernels — nothing wraps around."""

from __future__ import annotations

import torch

from ..optics.czt import next_fast_len

__all__ = ["fft_convolve", "KernelSpectrum"]


def _check(image_shape: tuple, kernel_shape: tuple) -> None:
    if len(image_shape) < 3:
        raise ValueError(f"image must have shape (*B, C, H, W), got {tuple(image_shape)}")
    if len(kernel_shape) < 3 or kernel_shape[-1] != kernel_shape[-2]:
        raise ValueError(f"kernel must have shape (C, M, M), got {tuple(kernel_shape)}")
    if kernel_shape[-3] not in (1, image_shape[-3]):
        raise ValueError(f"kernel has {kernel_shape[-3]} channels, the image {image_shape[-3]}")


class KernelSpectrum:
    """A centred kernel's ``rfft2`` at the padded size of ``H × W`` images, computed once: calling it
    convolves an image as :func:`fft_convolve` does (one forward and one inverse FFT of the image).

    A kernel wider than ``2H − 1`` (``2W − 1``) is cropped to that first: the rest cannot reach the
    image. ``nbytes`` is the memory the spectrum holds.

    Shape:
        ``kernel``: ``(C, M, M)`` or ``(*B, C, M, M)`` (or ``(…, M_y, M_x)``, odd sides); call with
        ``(*B, C, H, W)`` → ``(*B, C, H, W)``.
    """

    def __init__(self, kernel: torch.Tensor, height: int, width: int):
        cy, cx = kernel.shape[-2] // 2, kernel.shape[-1] // 2  # odd sides: centred (square or not)
        self.height, self.width = int(height), int(width)
        # kernel samples more than H − 1 rows (W − 1 columns) from the centre put no light on the image
        self.ry, self.rx = min(cy, self.height - 1), min(cx, self.width - 1)
        cropped = kernel[..., cy - self.ry : cy + self.ry + 1, cx - self.rx : cx + self.rx + 1]
        self.padded = (next_fast_len(self.height + 2 * self.ry), next_fast_len(self.width + 2 * self.rx))
        self.dtype, self.channels = kernel.dtype, kernel.shape[-3]
        self.spectrum = torch.fft.rfft2(cropped, s=self.padded)

    @property
    def nbytes(self) -> int:
        return self.spectrum.numel() * self.spectrum.element_size()

    def __call__(self, image: torch.Tensor) -> torch.Tensor:
        if image.shape[-2:] != (self.height, self.width):
            raise ValueError(f"this spectrum convolves {self.height}×{self.width} images, got {tuple(image.shape[-2:])}")
        full = torch.fft.irfft2(torch.fft.rfft2(image, s=self.padded) * self.spectrum, s=self.padded)
        return full[..., self.ry : self.ry + self.height, self.rx : self.rx + self.width]


def fft_convolve(image: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """``image ⊛ kernel`` per channel, the same size as ``image``, with zero padding (no wrap-around).

    The kernel's centre is its sample ``(M//2, M//2)`` (the grid convention), so a kernel that is a
    single 1 at its centre returns the image unchanged. Light that the kernel carries beyond the
    image's border is lost from the result (it fell outside the picture), never folded back in.
    A kernel wider than ``2H − 1`` (``2W − 1``) is cropped to that first: the rest cannot reach
    the image, so the result is the same at a smaller FFT. (:class:`KernelSpectrum` keeps the
    kernel's spectrum for the next image.)

    Args:
        image: ``(*B, C, H, W)`` real.
        kernel: ``(C, M, M)`` or ``(*B, C, M, M)`` real, broadcasting against the image's channels.

    Shape:
        Output ``(*B, C, H, W)``.
    """
    _check(tuple(image.shape), tuple(kernel.shape))
    return KernelSpectrum(kernel.to(image.dtype), *image.shape[-2:])(image)
