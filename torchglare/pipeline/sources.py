"""The one implementation of "convolve the sources, add the rest" shared by
:class:`~torchglare.pipeline.Glare` and :class:`~torchglare.augment.RandomGlare`, and the clamp of
their display output.

``glared = kernels ⊛ (w · gain · stimulus) + (1 − w) · stimulus``: each pixel's light is split by its
source weight ``w`` (``Glare`` and ``RandomGlare``'s HDR mode: rising from 0 at the glare threshold to
1 at 4× it, :mod:`~torchglare.pipeline.source_weight`; ``RandomGlare``'s LDR mode: its ramp up to
display white) into a part spread by the PSF and a part left in place.
"""

from __future__ import annotations

import torch

from .convolve import KernelSpectrum, _check
from .far_field import FarFieldConvolution, choose_split, tail_slope
from .near_field import NearField, bright_level
from .support import source_support

STAMP_SAMPLES = 2**23  # points stamped kernel by kernel up to this many kernel samples, else convolved

__all__ = ["add_glare", "prepare_convolution", "source_support", "clamp_unit"]


def _smooth_from(psf) -> int | None:
    """The radius (pixels) beyond which ``psf``'s kernels are the smooth ensemble-mean tail, or ``None``
    (no tail, or the fovea depiction, whose tail carries needles)."""
    info = getattr(psf, "info", None) or {}
    tail = info.get("tail")
    if not isinstance(tail, dict) or "depiction" in info:
        return None
    return int(tail["computed"]) // 2 + 1


def _centre(kernels: torch.Tensor, radius: int) -> torch.Tensor:
    c = kernels.shape[-1] // 2
    r = min(radius, c)
    return kernels[..., c - r : c + r + 1, c - r : c + r + 1]


def prepare_convolution(kernels: torch.Tensor, height: int, width: int, smooth_from: int | None = None):
    """The convolution of ``height × width`` images with ``kernels``: multi-resolution
    (:class:`~torchglare.pipeline.far_field.FarFieldConvolution`) where the kernels are smooth beyond
    ``smooth_from`` pixels and the split is cheaper (:func:`~torchglare.pipeline.far_field.choose_split`),
    else at full resolution: in float32 without a gradient to the kernels by
    :class:`~torchglare.pipeline.near_field.NearField` (the bright sources' round-off kept off dark
    pixels), otherwise by :class:`~torchglare.pipeline.convolve.KernelSpectrum`.

    Shape:
        ``kernels``: ``(C, M, M)`` or ``(*B, C, M, M)``.
    """
    split = None
    if smooth_from is not None and not kernels.requires_grad:
        split = choose_split(kernels.shape[-1], height, width, smooth_from, tail_slope(kernels, smooth_from))
    if split is not None:
        return FarFieldConvolution(kernels, height, width, split)
    if kernels.dtype == torch.float32 and not kernels.requires_grad:
        return NearField(kernels, height, width, kernels.dtype)
    return KernelSpectrum(kernels, height, width)


def add_glare(stimulus: torch.Tensor, kernels, weight: torch.Tensor, *, gain=None,
              far_round_off: bool = True, cache=None, points=None) -> torch.Tensor:
    """``kernels ⊛ (weight · gain · stimulus) + (1 − weight) · stimulus`` (zero-padded FFT convolution).

    Args:
        stimulus: ``(B, C, H, W)`` retinal stimulus (L, M, S[, rod]), cd/m².
        kernels: ``(C, M, M)`` shared or ``(B, C, M, M)`` per-sample energy-normalised kernels, or a
            :class:`~torchglare.spectral.SpectralPSF`: its kernels, and where it was continued by the
            smooth tail, the far field convolved on a coarser grid (:mod:`~torchglare.pipeline.far_field`).
        weight: ``(B, 1, H, W)`` source weights in [0, 1] (in the graph or not, as the caller chose).
        gain: ``None`` or a factor (number, or ``(B, 1, 1, 1)`` tensor) on the sources' light.
        far_round_off: ``False`` zeroes the convolution where no kernel reaches a source
            (:func:`source_support`), so pixels far from every source come back bitwise.
        cache: a :class:`~torchglare.pipeline.kernel_cache.KernelCache` keeping the kernels' spectra
            for the next call (``None``: prepared and dropped).
        points: ``None``, or a :class:`~torchglare.pipeline.point_sources.PointSources` of the call: its
            compact sources' patterns placed around their centres (``sources="points"``).

    Shape:
        Output ``(B, C, H, W)``, like ``stimulus``.
    """
    psf = kernels if hasattr(kernels, "lms") else None
    owners = (psf.lms, psf.rod) if psf is not None else (kernels,)
    lead = owners[0].shape
    shape = (*lead[:-3], sum(t.shape[-3] for t in owners), *lead[-2:])  # psf.kernels, not yet stacked
    _check(tuple(stimulus.shape), shape)
    smooth = _smooth_from(psf)
    h, w = stimulus.shape[-2:]

    sources = stimulus * weight if gain is None else stimulus * (weight * gain)
    near = None
    if points is not None:
        sources, share, near = points.collapse(sources, torch.cat([_centre(t, points.reach) for t in owners], dim=-3))
    # the points' concentrated light: a plain float32 FFT's round-off, relative to their peaks, would reach
    # the dark pixels (2-5/255 on RandomGlare's highlights, -0.4 cd/m² on the demo's road). A few points
    # are stamped kernel by kernel in float64, the rest of the light convolved as without points; many
    # points go with the rest into one convolution that keeps their round-off off the dark pixels (the
    # near field's bright/dim split, float32 kernels without a gradient) or, else, into a float64 one.
    stamped = near is not None and points.stamp_size(shape[-1], shape[-3]) <= STAMP_SAMPLES
    split = stimulus.dtype == torch.float32 and not any(t.requires_grad for t in owners)
    work = stimulus.dtype if near is None or stamped or split else torch.float64

    def prepare():
        k = psf.kernels if psf is not None else kernels
        if not bool(torch.isfinite(k).all()):  # checked where the spectra are made (once per kernels with a cache)
            raise ValueError("kernels hold NaN or inf values: an energy-normalised kernel is finite")
        return prepare_convolution(k.to(dtype=work, device=stimulus.device), h, w, smooth)

    def convolved(light):
        if cache is None or any(t.requires_grad for t in owners):
            convolve = prepare()
        else:
            convolve = cache.get(owners, (h, w, work, stimulus.device, smooth), prepare)
        if isinstance(convolve, (FarFieldConvolution, NearField)):  # the bright level: from the scene's dark pixels
            return convolve(light, bright_level(stimulus).to(work))  # the level from a subsample: no full-frame copy
        return convolve(light)

    if near is None:
        spread = convolved(sources)
    else:
        if stamped:
            spread = points.stamp(share, psf.kernels if psf is not None else kernels)
            if bool((sources != 0).any()):
                spread = spread + convolved(sources)
        else:
            spread = convolved(points.with_light(sources.to(work), share))
        spread = points.add(spread, near).to(stimulus.dtype)
    if not far_round_off:
        spread = spread * source_support(weight, shape[-1])
    if spread.requires_grad or stimulus.requires_grad or weight.requires_grad:
        return torch.addcmul(spread, stimulus, 1.0 - weight)  # one pass, no full-size temporary
    return spread.addcmul_(stimulus, 1.0 - weight)  # the convolution's result is this call's own: in place


def clamp_unit(x: torch.Tensor) -> torch.Tensor:
    """``x.clamp(0, 1)`` whose gradient is 1 on the closed range [0, 1], bounds included (the derivative
    from inside the range: a pixel at 1.0 can move back), 0 outside."""
    if not x.requires_grad:
        return x.clamp(0.0, 1.0)
    clamped = x.detach().clamp(0.0, 1.0)
    return torch.where(clamped == x, x, clamped)
