"""Linear (zero-padded) FFT convolution of images with centred kernels — nothing wraps around."""

from __future__ import annotations

import itertools

import torch

from ..broadcast import broadcast_shapes
from ..errors import ShapeError
from ..optics.czt import next_fast_len
from .workspace import Workspace

__all__ = ["fft_convolve", "KernelSpectrum", "padded_size", "wrapped_spectrum", "padded_rfft2",
           "image_of_spectrum", "inverse_on_image"]


def _check(image_shape: tuple, kernel_shape: tuple) -> None:
    if len(image_shape) < 3:
        raise ShapeError(f"image must have shape (*B, C, H, W), got {tuple(image_shape)}")
    if len(kernel_shape) < 3 or kernel_shape[-1] != kernel_shape[-2]:
        raise ShapeError(f"kernel must have shape (C, M, M), got {tuple(kernel_shape)}")
    if kernel_shape[-1] % 2 == 0:
        raise ShapeError(f"kernel must have an odd side M (its centre on the pixel M//2), got {tuple(kernel_shape)}")
    if kernel_shape[-3] not in (1, image_shape[-3]):
        raise ShapeError(f"kernel has {kernel_shape[-3]} channels, the image {image_shape[-3]}")


def padded_size(height: int, width: int, ry: int, rx: int) -> tuple[int, int]:
    """The FFT size of a linear convolution of ``height × width`` images with a kernel of radii ``ry, rx``,
    read only on the image: ``next_fast_len(H + r_y) × next_fast_len(W + r_x)``. A circular convolution
    of length ``N ≥ H + r`` with the kernel wrapped (its centre at index 0) equals the linear one on
    rows ``0 … H − 1``: the offsets that fold over, ``H − 1 − N ≥ −r − 1`` and beyond, fall outside the
    kernel's support (half the ``H + 2r`` that returns the whole linear result)."""
    return next_fast_len(height + ry), next_fast_len(width + rx)


def wrapped_spectrum(kernel: torch.Tensor, padded: tuple[int, int]) -> torch.Tensor:
    """``rfft2`` at ``padded`` of a centred kernel with odd sides, its centre moved to index ``(0, 0)``
    (negative offsets at the end of each axis): convolving with it returns the image in place.

    Shape:
        ``(*, 2r_y + 1, 2r_x + 1)`` → ``(*, P_y, P_x // 2 + 1)`` complex.
    """
    ry, rx = kernel.shape[-2] // 2, kernel.shape[-1] // 2
    wrapped = kernel.new_zeros(*kernel.shape[:-2], *padded)
    for ys, yk in ((slice(0, ry + 1), slice(ry, None)), (slice(padded[0] - ry, None), slice(0, ry))):
        for xs, xk in ((slice(0, rx + 1), slice(rx, None)), (slice(padded[1] - rx, None), slice(0, rx))):
            wrapped[..., ys, xs] = kernel[..., yk, xk]
    return torch.fft.rfft2(wrapped)


def padded_buffer(x: torch.Tensor, padded: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """``(buffer, view)``: a new ``(*, P_y, P_x)`` tensor whose margins beyond ``x``'s ``H × W`` are zero
    and ``view`` its ``H × W`` corner, to be written by the caller (zeroing only the margins: one pass
    over the buffer instead of ``F.pad``'s fill and copy)."""
    h, w = x.shape[-2:]
    buf = x.new_empty(*x.shape[:-2], *padded)
    buf[..., h:, :].zero_()
    buf[..., :h, w:].zero_()
    return buf, buf[..., :h, :w]


def padded_rfft2(x: torch.Tensor, padded: tuple[int, int]) -> torch.Tensor:
    """``torch.fft.rfft2(x, s=padded)`` (zeros after ``x``) with one pass to build the padded input."""
    buf, view = padded_buffer(x, padded)
    view.copy_(x)
    return torch.fft.rfft2(buf)


def image_of_spectrum(spectrum: torch.Tensor, padded: tuple[int, int], height: int, width: int) -> torch.Tensor:
    """The ``height × width`` corner of ``irfft2(spectrum, s=padded)`` for one plane: the inverse along the
    columns, then along the rows for the image's rows only. The column transform returns its result
    column-major, so those rows are copied contiguous first (the row transform then reads them 1.2× faster).

    Shape:
        ``(P_y, P_x // 2 + 1)`` complex → ``(H, W)`` real (a view of an ``(H, P_x)`` result).
    """
    rows = torch.fft.ifft(spectrum, dim=-2)[:height].contiguous()
    return torch.fft.irfft(rows, n=padded[1], dim=-1)[:, :width]


def inverse_on_image(terms, padded: tuple[int, int], height: int, width: int, add=None) -> torch.Tensor:
    """The ``height × width`` corner of ``irfft2(Σ spectrum·kernel, s=padded)`` over ``terms``, pairs
    ``(spectrum, kernel)`` that broadcast (``kernel`` may be ``None``: 1). One image channel at a time:
    its products, the inverse along the columns, then along the rows for the image's rows only, then
    written into its place of the (contiguous) result. The channel stays in cache between the passes
    (about 1.5× faster than batched calls on 2 cores), and equal channels give bitwise equal results (a
    batched product rounds differently where its blocks start).
    The first term's spectrum is overwritten unless it is in an autograd graph.

    ``add``: ``None``, or ``add(idx, out, plane)`` writing ``plane`` plus whatever the caller adds into
    ``out`` (both ``(H, W)``; ``idx`` the channel's leading indices), so that the copy into the result
    and the caller's sum are one pass; outside autograd graphs only.

    Shape:
        each ``spectrum``: ``(*, P_y, P_x // 2 + 1)`` complex → ``(*, H, W)`` real.
    """
    terms = [(sp, k) for sp, k in terms]
    lead = broadcast_shapes(*(t.shape[:-2] for pair in terms for t in pair if t is not None))
    grad = torch.is_grad_enabled() and any(t is not None and t.requires_grad for pair in terms for t in pair)
    full = [(torch.broadcast_to(sp, (*lead, *sp.shape[-2:])), None if k is None else torch.broadcast_to(k, (*lead, *k.shape[-2:])))
            for sp, k in terms]
    own = not grad and terms[0][0].shape[:-2] == lead  # the first spectrum is the caller's temporary, one plane per channel

    def plane(idx) -> torch.Tensor:
        (sp, k), rest = full[0], full[1:]
        acc = sp[idx] if k is None else (sp[idx].mul_(k[idx]) if own else sp[idx] * k[idx])
        for sp2, k2 in rest:
            acc = (acc.addcmul_(sp2[idx], k2[idx]) if own else acc + sp2[idx] * k2[idx]) if k2 is not None \
                else (acc.add_(sp2[idx]) if own else acc + sp2[idx])
        return image_of_spectrum(acc, padded, height, width)

    indices = list(itertools.product(*(range(n) for n in lead)))
    if grad:
        if add is not None:
            raise ValueError("inverse_on_image: add is for calls outside autograd graphs")
        # each plane by unbinding (whose backward stacks the planes' gradients once): indexing a plane out of
        # a tensor in the graph made its backward fill a zero tensor of the whole batch, once per plane
        planes = [(_plane_views(sp, len(lead)), None if k is None else _plane_views(k, len(lead))) for sp, k in full]
        rows = []
        for idx in indices:
            (sp, k), rest = planes[0], planes[1:]
            acc = sp[idx] if k is None else sp[idx] * k[idx]
            for sp2, k2 in rest:
                acc = acc + (sp2[idx] if k2 is None else sp2[idx] * k2[idx])
            rows.append(image_of_spectrum(acc, padded, height, width))
        return torch.stack(rows).reshape(*lead, height, width)
    real = terms[0][0].real.dtype
    out = torch.empty(*lead, height, width, dtype=real, device=terms[0][0].device)
    for idx in indices:
        image = plane(idx)
        if add is None:
            out[idx].copy_(image)
        else:
            add(idx, out[idx], image)
    return out


def _plane_views(t: torch.Tensor, dims: int) -> dict:
    """``{index: plane}`` of the ``dims`` leading axes of ``t`` by nested ``unbind`` (views; an expanded axis
    is not copied)."""
    if dims == 0:
        return {(): t}
    return {(i, *k): v for i, sub in enumerate(t.unbind(0)) for k, v in _plane_views(sub, dims - 1).items()}


class KernelSpectrum:
    """A centred kernel's ``rfft2`` at the padded size of ``H × W`` images, computed once: calling it
    convolves an image as :func:`fft_convolve` does (one forward and one inverse FFT of the image).

    A kernel wider than ``2H − 1`` (``2W − 1``) is cropped to that first: the rest cannot reach the
    image. The FFT size is :func:`padded_size`'s ``H + r`` (the kernel wrapped, :func:`wrapped_spectrum`).
    ``nbytes`` is the memory the spectrum holds.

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
        self.padded = padded_size(self.height, self.width, self.ry, self.rx)
        self.dtype, self.channels = kernel.dtype, kernel.shape[-3]
        self.spectrum = wrapped_spectrum(cropped, self.padded)
        self.work = Workspace()  # the padded image and its spectrum, reused between calls outside autograd graphs

    @property
    def nbytes(self) -> int:
        return self.spectrum.numel() * self.spectrum.element_size() + self.work.nbytes

    def __call__(self, image: torch.Tensor) -> torch.Tensor:
        if image.shape[-2:] != (self.height, self.width):
            raise ValueError(f"this spectrum convolves {self.height}×{self.width} images, got {tuple(image.shape[-2:])}")
        if torch.is_grad_enabled() and (image.requires_grad or self.spectrum.requires_grad):
            spec = padded_rfft2(image, self.padded)
            return inverse_on_image([(spec, self.spectrum)], self.padded, self.height, self.width)
        # outside a graph, one plane at a time from the padded input to its place in the result: the
        # per-plane temporaries come from the heap (no page faults, no copies), one padded plane reused
        h, w = self.height, self.width
        lead = broadcast_shapes(image.shape[:-2], self.spectrum.shape[:-2])
        kernel = torch.broadcast_to(self.spectrum, (*lead, *self.spectrum.shape[-2:]))
        src = torch.broadcast_to(image, (*lead, h, w))
        out = torch.empty(*lead, h, w, dtype=image.dtype, device=image.device)
        key = ("plane", self.padded, image.dtype, image.device)
        buf = self.work.take(key, lambda: padded_buffer(image.reshape(-1, h, w)[0], self.padded)[0])
        for idx in itertools.product(*(range(n) for n in lead)):
            buf[:h, :w].copy_(src[idx])  # the margins are still zero
            spec = torch.fft.rfft2(buf)
            spec = spec.mul_(kernel[idx]) if spec.dtype == kernel.dtype else spec * kernel[idx]
            out[idx].copy_(image_of_spectrum(spec, self.padded, h, w))
        self.work.give(key, buf)
        return out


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
