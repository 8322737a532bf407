"""Depicting what the retina resolves: the needles of the foveal PSF on the display's pixel grid.

A display pixel stands for 5–15 µm of retina, while a needle is λf/(2na) ≈ 1–4 µm wide, so at the
display's pitch each pixel averages several needles and the physical kernel looks smooth. The fovea
samples at about 0.5 arcmin (≈ 2 µm). ``depiction="fovea"`` keeps the physical kernel's ring means —
how much light falls at each distance from the source, hence the pattern's fall-off, extent and
visibility — and takes the variation along each ring from the kernel computed at the fovea's
pitch, each of its pixels drawn as one display pixel. The needles are thus magnified by
``display pitch / foveal pitch`` across, while the energy per ring stays physical.

Beyond the foveal kernel's own window the needle texture is continued with copies of its outer
annulus scaled radially by 2, 4, 8, … (needles lengthen with the radius, as the spectral smear
makes them) with arc lengths kept (needles keep their width across: each ring is several turns of
the source ring, each rotated by its own golden-angle multiple), power-preserving cross-fades
between the copies, and each ring's deviation from 1 scaled to the source ring's std times
``c(r) / c(r_source)``, the needles' relative contrast at the two radii (:func:`needle_contrast`):
``c² = h(2 − h) / (1 + β·ρ/w)``. ``h(ρ)`` is the particles' share of the ensemble-mean light
(:mod:`~torchglare.spectral.halo`; the rest is the pupil's azimuthally uniform Airy pattern, so the
share rises away from the core), and the variance of the pupil's field plus the particles' speckle
is ``2AH + H²`` of the mean ``A + H``; the denominator is the spectral smear (a needle at ρ averages
``ρ·Δλ/λ`` of speckle of width ``w`` along its length; ``β = 0.2``, the width of V(λ) over its
centre). Without an eye the smear alone, ``ρ^(-1/2)``, is used.
"""

from __future__ import annotations

import dataclasses
import math

import torch
import torch.nn.functional as F

from ..analysis.profile import ring_bins
from ..optics.grid import Grid

__all__ = ["FOVEA_ARCMIN", "foveal_pitch", "ring_means", "needle_texture", "needle_contrast", "continue_texture",
           "depict_psf"]

FOVEA_ARCMIN = 0.5
"""Foveal cone spacing in arcminutes (visual angle): the finest detail the depiction keeps."""

_INNER, _OUTER = 0.45, 0.9  # the annulus (fractions of the foveal window's radius) that is copied outward
_FADE = 0.25  # the most of each period (in log radius) cross-faded from the previous one
_GOLDEN = math.pi * (3 - math.sqrt(5))  # rotation between copies: no two periods line up
_BANDWIDTH = 0.2  # β: the relative spectral width over which a needle's speckle is averaged


def foveal_pitch(focal_length: float = 20e-3, refractive_index: float = 1.4, arcmin: float = FOVEA_ARCMIN) -> float:
    """Retinal distance (m) of ``arcmin`` of visual angle: ``(f/n)·tan(arcmin)``."""
    if not (math.isfinite(arcmin) and arcmin > 0):
        raise ValueError(f"arcmin must be positive, got {arcmin!r}")
    return focal_length / refractive_index * math.tan(math.radians(arcmin / 60))


def ring_means(kernels: torch.Tensor) -> torch.Tensor:
    """Each pixel replaced by the mean of its one-pixel ring about the centre sample.

    Shape: ``(..., M, M)`` → ``(..., M, M)``.
    """
    m = kernels.shape[-1]
    idx, counts = ring_bins(m, m, (m // 2, m // 2), device=kernels.device)
    flat = kernels.reshape(-1, m * m).to(torch.float64)
    sums = torch.zeros(flat.shape[0], counts.numel(), dtype=torch.float64, device=kernels.device).index_add_(1, idx, flat)
    return (sums / counts)[:, idx].reshape(kernels.shape).to(kernels.dtype)


def needle_texture(kernels: torch.Tensor) -> torch.Tensor:
    """``kernels`` divided by their ring means: 1 on average along every ring (1 where a ring is dark).

    Shape: ``(..., M, M)`` → ``(..., M, M)``.
    """
    k = kernels.to(torch.float64)
    mean = ring_means(k)
    return torch.where(mean > 0, k / mean.clamp_min(torch.finfo(torch.float64).tiny), torch.ones_like(k))


def needle_contrast(eye, pitch: float, wavelength: float = 555e-9):
    """The needles' relative contrast ``c(r)`` of the module docstring, for radii ``r`` in pixels of
    ``pitch`` (m): a function from a float64 tensor of radii to one of the same shape."""
    from .halo import mean_profile

    clear = dataclasses.replace(eye, particles=None)
    grain = max(wavelength / eye.refractive_index * eye.focal_length / (2 * eye.pupil_radius), pitch)

    def c(r: torch.Tensor) -> torch.Tensor:
        r = r.to(torch.float64)
        # smooth in r: evaluated on a log-spaced table, interpolated in log r
        table = torch.logspace(math.log10(0.5), math.log10(max(1.0, float(r.max())) * 1.01), 256, dtype=torch.float64)
        rho = table * pitch
        total = mean_profile(eye, rho, wavelength)
        share = (1.0 - mean_profile(clear, rho, wavelength) / total.clamp_min(1e-300)).clamp(1e-3, 1.0)
        values = torch.sqrt(share * (2.0 - share) / (1.0 + _BANDWIDTH * rho / grain))
        x = torch.log(r.clamp_min(0.5).reshape(-1).cpu())
        lx = torch.log(table)
        i = torch.searchsorted(lx, x).clamp(1, lx.numel() - 1)
        t = (x - lx[i - 1]) / (lx[i] - lx[i - 1])
        return (values[i - 1] + t * (values[i] - values[i - 1])).reshape(r.shape).to(r.device)

    return c


def _smear(r: torch.Tensor) -> torch.Tensor:
    return r.clamp_min(1.0).rsqrt()


def _ring_std(texture: torch.Tensor) -> torch.Tensor:
    """``(C, M//2 + 1)`` std of ``texture − 1`` on each one-pixel ring (index = radius in pixels)."""
    m = texture.shape[-1]
    idx, counts = ring_bins(m, m, (m // 2, m // 2), device=texture.device)
    dev2 = ((texture - 1.0) ** 2).reshape(texture.shape[0], -1)
    sums = torch.zeros(texture.shape[0], counts.numel(), dtype=torch.float64, device=texture.device).index_add_(1, idx, dev2)
    return torch.sqrt(sums / counts)[:, : m // 2 + 1]


def _lerp(table: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``table`` ``(C, R)`` read at fractional indices ``x`` (any shape) by linear interpolation: ``(C, *x.shape)``."""
    x = x.clamp(0, table.shape[-1] - 1)
    i = x.floor().to(torch.int64).clamp(max=table.shape[-1] - 2)
    t = x - i
    return table[:, i] * (1 - t) + table[:, i + 1] * t


def continue_texture(texture: torch.Tensor, size: int, contrast=None) -> torch.Tensor:
    """A needle texture ``(C, M, M)`` continued to ``(C, size, size)`` (see the module docstring).

    Inside radius ``r_b = 0.9·(M//2)`` it is the texture itself. Beyond, period k (radii
    ``r_b·2^(k−1)`` to ``r_b·2^k``) is the annulus ``r_a = 0.45·(M//2)`` … ``r_b`` scaled radially by
    ``2^k`` — so needles lengthen with the radius, as the spectral smear makes them — with arc lengths
    kept (the ring is ``2^k`` turns of the source ring, each rotated by its own multiple of the golden
    angle), so needles keep their width; the start of each period is cross-faded (power-preserving)
    from the previous one, read past ``r_b``. On every ring the deviation from 1 is scaled to the source ring's own std times
    ``contrast(r) / contrast(r_source)`` (radii in pixels; default ``r^(-1/2)``, :func:`needle_contrast`
    for an eye), so resampling does not smooth the needles away.
    """
    c, m = texture.shape[0], texture.shape[-1]
    if m % 2 == 0 or size % 2 == 0:
        raise ValueError(f"texture and size must be odd (centre on a sample), got {m} and {size}")
    if size <= m:
        lo = m // 2 - size // 2
        return texture[:, lo:lo + size, lo:lo + size]
    half = m // 2
    r_a, r_b = _INNER * half, _OUTER * half
    log_q = math.log(r_b / r_a)
    fade = min(_FADE, math.log(half / r_b) / log_q)  # the previous copy is read past r_b, up to the window's edge
    dev = texture.device
    coords = torch.arange(size, dtype=torch.float64, device=dev) - size // 2
    yy, xx = torch.meshgrid(coords, coords, indexing="ij")
    r = torch.sqrt(xx**2 + yy**2)
    theta = torch.atan2(yy, xx) % (2 * math.pi)
    t64 = texture.to(torch.float64)
    src_std = _ring_std(t64)

    def sample(k: torch.Tensor, rs: torch.Tensor) -> torch.Tensor:
        """The texture at source radius ``rs = r / 2^k``, arc lengths kept: the ring at r is ``2^k``
        turns of the source ring, each from its own rotation (``(C, size, size)``)."""
        turns = theta * torch.exp2(k)
        j = torch.floor(turns / (2 * math.pi))
        ang = turns - 2 * math.pi * j + _GOLDEN * (k + 17 * j)
        grid = torch.stack([rs * torch.cos(ang) / half, rs * torch.sin(ang) / half], dim=-1)[None]
        return F.grid_sample(t64[None], grid, mode="bicubic", align_corners=True)[0]  # ±1: ±half from the centre

    beyond = r > r_b
    idx, counts = ring_bins(size, size, (size // 2, size // 2), device=dev)

    def per_ring(v: torch.Tensor) -> torch.Tensor:
        """Sums over each one-pixel ring of ``v`` ``(C | 1, size, size)``: ``(C | 1, R)``."""
        flat = v.reshape(v.shape[0], -1)
        return torch.zeros(flat.shape[0], counts.numel(), dtype=torch.float64, device=dev).index_add_(1, idx, flat)

    def periods(radius: torch.Tensor):
        """Source radii of the current and previous copy and the cross-fade weight at ``radius``."""
        s = torch.log(radius.clamp_min(r_b) / r_b) / log_q  # periods past the copied annulus
        k, u = torch.floor(s) + 1, s - torch.floor(s)
        r_cur = r_a * torch.exp(u * log_q)
        return k, r_cur, (r_cur * (r_b / r_a)).clamp(max=float(half)), (u / fade).clamp(0.0, 1.0)

    k, r_cur, r_prev, w = periods(r)
    cur, prev = sample(k, r_cur), sample(k - 1, r_prev)
    norm = torch.sqrt(w**2 + (1 - w) ** 2)
    mix = (w * (cur - 1) + (1 - w) * (prev - 1)) / norm
    # the std each ring should have: the source rings' own, times the needles' contrast at r relative to theirs
    # (all of it a function of the ring's radius, evaluated once per ring)
    ring_r = (per_ring(r[None]) / counts)[0]
    _, rc, rp, wr = periods(ring_r)
    contrast_at = _smear if contrast is None else contrast
    n = ring_r.numel()
    values = contrast_at(torch.cat([rc, rp, ring_r]))
    g_cur, g_prev = values[2 * n:] / values[:n].clamp_min(1e-12), values[2 * n:] / values[n:2 * n].clamp_min(1e-12)
    target2 = ((wr * g_cur * _lerp(src_std, rc)) ** 2 + ((1 - wr) * g_prev * _lerp(src_std, rp)) ** 2) / (wr**2 + (1 - wr) ** 2)
    gain = torch.sqrt(target2 * counts / per_ring(mix**2).clamp_min(1e-300))
    mix = 1 + mix * gain[:, idx].reshape(c, size, size)
    big = torch.ones(c, size, size, dtype=torch.float64, device=dev)
    lo = size // 2 - half
    big[:, lo:lo + m, lo:lo + m] = t64
    out = torch.where(beyond[None], mix.clamp_min(0.0), big)
    return needle_texture(out).to(texture.dtype)


def depict_psf(physical, foveal, eye=None):
    """The ``fovea`` depiction of ``physical``: its ring means times the needle texture of ``foveal``.

    Args:
        physical: :class:`~torchglare.spectral.SpectralPSF` at the display's pitch (its tail included).
        foveal: the same source's :class:`~torchglare.spectral.SpectralPSF` at the foveal pitch (any
            size; each of its pixels is drawn as one pixel of ``physical``'s grid).
        eye: the :class:`~torchglare.eye.Eye` of both (optional): the continued needles then follow
            :func:`needle_contrast`, else ``r^(-1/2)``.

    Returns:
        A :class:`~torchglare.spectral.SpectralPSF` on ``physical``'s grid with the same ring means
        per channel (so the same light at every distance and the same ``outside``), ``info["depiction"]``
        saying what was done.

    Shape:
        ``physical.lms (3, M, M)`` and ``foveal.lms (3, M_f, M_f)`` → ``(3, M, M)`` (rod, luminance alike).
    """
    size = physical.out.size
    phys = torch.cat([physical.kernels, physical.luminance], dim=0)
    fov = torch.cat([foveal.kernels, foveal.luminance], dim=0)
    contrast = None if eye is None else needle_contrast(eye, foveal.out.spacing)
    texture = continue_texture(needle_texture(fov), size, contrast).to(phys.device)
    out = (ring_means(phys.to(torch.float64)) * texture.to(torch.float64)).to(phys.dtype)
    info = dict(physical.info, depiction=dict(mode="fovea", foveal_pitch=foveal.out.spacing,
                                              magnification=physical.out.spacing / foveal.out.spacing,
                                              foveal_window=foveal.out.size))
    return dataclasses.replace(physical, lms=out[:3], rod=out[3:4], luminance=out[4:5], info=info,
                               out=Grid(size, physical.out.width))
