"""Far-field tail of a spectral PSF: the ensemble-mean glare profile beyond the computed window.

A window capped for speed ends where the pattern is still visible, and a square kernel with a
hard edge then shows as a bright box around each source. Beyond the computed window the kernels
are continued with the ensemble-mean model of :mod:`torchglare.spectral.halo` (pupil Airy tail
plus one diffraction halo per particle, each wavelength weighted as in the channel), scaled to
meet the computed kernel on its border, and never carrying more light than the window reported
as ``outside``. The tail is radially smooth: the needles of the ciliary corona end at the seam.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import torch

from ..optics.grid import Grid
from .halo import mean_profile

__all__ = ["extend_psf"]

_MAX_BANDS = 8  # wavelengths the smooth tail is evaluated at (consecutive ones pooled)
_RADII = 256  # log-spaced radii the tail is evaluated at
_TAPER = 0.3  # the tail fades to zero over the outer 30 % of its radius


def _bands(wavelengths: torch.Tensor, weights: torch.Tensor) -> tuple[list[float], torch.Tensor]:
    """Pool consecutive wavelengths into at most ``_MAX_BANDS`` bands: centres and ``(4, B)`` weights."""
    k = wavelengths.numel()
    groups = np.array_split(np.arange(k), min(k, _MAX_BANDS))
    wl = wavelengths.double().cpu()
    w = weights.double().cpu()
    centres = [float(wl[g].mean()) for g in groups]
    pooled = torch.stack([w[:, g].sum(-1) for g in groups], dim=-1)
    return centres, pooled


def _radial_model(eye, centres, weights, radii: torch.Tensor) -> torch.Tensor:
    """``(4, R)`` per-channel mean irradiance per unit power (1/m²) at ``radii``; a channel blind to
    every band (zero weights) gets the unweighted mean, as :func:`spectral_psf` does."""
    per_band = torch.stack([mean_profile(eye, radii, lam) for lam in centres])  # (B, R)
    w = weights.clone()
    blind = w.sum(-1) <= 0
    w[blind] = 1.0
    w = w / w.sum(-1, keepdim=True)
    return w @ per_band


def _steepening(free: torch.Tensor, rho: torch.Tensor, seam: float, fraction: torch.Tensor,
                weight: torch.Tensor) -> torch.Tensor:
    """Per channel, the exponent ``α ≥ 0`` for which ``Σ free · (ρ/seam)^−α`` (``ρ ≥ seam``) is ``fraction``
    of ``Σ free``: 0 where ``fraction ≥ 1``, NaN where even a tail ending at the seam carries more.
    Solved by bisection on the ring sums (128 log-spaced bins of ``ρ`` beyond the seam); ``weight``: how many
    pixels of the plane each sample stands for (a quadrant's, mirrored)."""
    out = torch.zeros(free.shape[0], dtype=torch.float64)
    r = (rho / seam).clamp_min(1.0).reshape(-1)
    wt = weight.reshape(-1)
    bins = torch.bucketize(r.log(), torch.linspace(0.0, float(r.max().log()) + 1e-9, 129, dtype=torch.float64)[1:-1])
    count = torch.zeros(128, dtype=torch.float64).index_add_(0, bins, wt)
    centre = torch.zeros(128, dtype=torch.float64).index_add_(0, bins, r * wt) / count.clamp_min(1)
    centre[0] = 1.0  # the fade ring and the seam: never steepened
    for c in range(free.shape[0]):
        if not fraction[c] < 1:
            continue
        rings = torch.zeros(128, dtype=torch.float64).index_add_(0, bins, free[c].reshape(-1) * wt)
        goal = float(fraction[c]) * float(rings.sum())
        if float(rings[0]) >= goal:
            out[c] = float("nan")
            continue
        lo, hi = 0.0, 64.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if float((rings * centre ** -mid).sum()) > goal else (lo, mid)
        out[c] = hi
    return out


def _mirror(quadrant: torch.Tensor, size: int) -> torch.Tensor:
    """The odd ``size × size`` plane whose samples at offsets ``(±i, ±j)`` from the centre are ``quadrant[i, j]``.

    Shape:
        ``(..., size // 2 + 1, size // 2 + 1)`` → ``(..., size, size)``.
    """
    c = size // 2
    full = quadrant.new_empty(*quadrant.shape[:-2], size, size)
    full[..., c:, c:] = quadrant
    full[..., c:, :c] = quadrant[..., :, 1:].flip(-1)
    full[..., :c, :] = full[..., c + 1 :, :].flip(-2)
    return full


def extend_psf(psf, eye, size: int):
    """``psf`` on a ``size × size`` window of the same pitch, its tail from the ensemble-mean model.

    The computed ``M × M`` kernels are kept inside their inscribed circle and cross-faded (raised
    cosine over its outer ``M/16`` pixels) into ``c · K̄_c(ρ) · (ρ/ρ_s)^−α · Δ²`` (``K̄_c`` the
    channel-weighted mean profile, Δ the pixel pitch, ρ_s the seam's radius, the power 1 inside it), ``c``
    matching the computed kernel over the fade ring, so the ring mean is continuous across the seam.
    The kernel gains no light (its sum stays at most what the window held plus ``outside``): where the
    model's far field would carry more than that, it falls faster beyond the seam (``α > 0``, the
    smallest that fits) instead of being lowered as a whole, which would show as a dark step around
    every bright source. Only where even ``α → ∞`` cannot fit is ``c`` lowered. The tail is a disc of
    radius ``(size // 2)·Δ`` that fades to zero (raised cosine) over its outer 30 %, so no edge
    shows however bright the source. ``outside`` changes by what the kernel gains, so every
    kernel's sum plus its ``outside`` is still 1. ``size ≤ M``
    returns ``psf`` unchanged.

    Args:
        psf: a :class:`~torchglare.spectral.SpectralPSF`.
        eye: the :class:`~torchglare.eye.Eye` it was computed for (pupil, particles).
        size: odd side of the extended window, pixels.

    Shape:
        ``psf.lms (3, M, M)``, ``rod (1, M, M)`` → ``(3, size, size)``, ``(1, size, size)``.
    """
    if not (isinstance(size, int) and size > 0 and size % 2 == 1):
        raise ValueError(f"size must be a positive odd number of pixels, got {size!r}")
    m = psf.out.size
    if size <= m:
        return psf
    pitch = psf.out.spacing
    kernels = torch.cat([psf.kernels, psf.luminance], dim=0).cpu().double()  # (5, M, M): L, M, S, rod, V
    dtype, device = psf.kernels.dtype, psf.kernels.device

    # every term but the computed kernel is radial: formed on one quadrant (offsets 0 … size // 2), each sample
    # standing for the 1, 2 or 4 pixels it mirrors to, and mirrored once at the end (full-size float64 planes,
    # several per channel, were most of an uncached frame's time)
    c = size // 2
    off = torch.arange(c + 1, dtype=torch.float64) * pitch
    rho = torch.sqrt(off[:, None] ** 2 + off[None, :] ** 2)
    twice = torch.full((c + 1,), 2.0, dtype=torch.float64)
    twice[0] = 1.0
    weight = twice[:, None] * twice[None, :]
    # the model is smooth (ring-averaged): sampled at log-spaced radii, interpolated in log–log
    radii = torch.logspace(math.log10(pitch / 4), math.log10(float(rho.max()) * 1.001), _RADII, dtype=torch.float64)
    centres, weights = _bands(psf.wavelengths, psf.weights)
    prof = _radial_model(eye, centres, weights, radii)  # (4, R)
    prof = torch.cat([prof, 0.5 * (prof[:1] + prof[1:2])])  # V: the mean of the L and M shapes
    log_r = np.log(rho.clamp_min(pitch / 4).numpy())
    model = torch.stack([torch.from_numpy(np.exp(np.interp(log_r, np.log(radii.numpy()), np.log(p.clamp_min(1e-300).numpy()))))
                         for p in prof])
    # a disc, not a square, faded out over its outer _TAPER of radius: no edge shows at any contrast
    edge = c * pitch
    fade = ((edge - rho) / (_TAPER * edge)).clamp(0.0, 1.0)
    model = model * (0.5 - 0.5 * torch.cos(math.pi * fade)) * pitch * pitch  # (5, q, q): fraction per pixel

    # computed kernel inside the window's inscribed circle (radial, so zero outside its square), cross-faded
    # into the tail over its outer ring
    h = m // 2
    seam = h * pitch
    band = max(2, m // 16) * pitch
    keep = 0.5 - 0.5 * torch.cos(math.pi * ((seam - rho) / band).clamp(0.0, 1.0))
    ring = (keep > 0) & (keep < 1)
    keep_m = _mirror(keep[: h + 1, : h + 1], m)
    ring_m = (keep_m > 0) & (keep_m < 1)
    # c: the tail meets the computed kernel's mean over the fade ring, but adds no light: the kept
    # kernel plus the tail never exceeds what the window held plus what it reported outside
    outside = torch.cat([psf.outside.cpu().double(), (1.0 - psf.luminance.double().sum()).reshape(1).cpu()]).clamp_min(0.0)
    match = kernels[:, ring_m].sum(-1) / (model * weight)[:, ring].sum(-1).clamp_min(1e-300)
    dropped = (kernels * (1 - keep_m)).sum((-2, -1))
    free = model * (1 - keep)
    budget = (dropped + outside) / (free * weight).sum((-2, -1)).clamp_min(1e-300)
    steep = _steepening(free, rho, seam, budget / match.clamp_min(1e-300), weight)
    scale = torch.where(steep.isfinite(), match, torch.minimum(match, budget))
    tail = scale[:, None, None] * free * (rho / seam).clamp_min(1.0)[None] ** -steep.nan_to_num(0.0)[:, None, None]
    tail = tail * ((dropped + outside) / (tail * weight).sum((-2, -1)).clamp_min(1e-300)).clamp(max=1.0)[:, None, None]
    out = _mirror(tail.to(dtype), size)
    lo, hi = c - h, c + h + 1  # the computed kernel's square: its sum with the tail in float64, then cast
    out[:, lo:hi, lo:hi] = (kernels * keep_m + _mirror(tail[:, : h + 1, : h + 1], m)).to(dtype)
    out = out.to(device)
    held = (tail * weight).sum((-2, -1)) - dropped
    info = dict(psf.info, tail=dict(size=size, computed=m, scale=[float(s) for s in scale], held=[float(h) for h in held]))
    return dataclasses.replace(
        psf,
        lms=out[:3], rod=out[3:4], luminance=out[4:5],
        outside=(outside[:4] - held[:4]).clamp_min(0.0).to(psf.outside.dtype).to(psf.outside.device),
        out=Grid(size, size * pitch), info=info,
    )
