"""Depicting what the retina resolves: the needles of the foveal PSF on the display's pixel grid.

A display pixel stands for 5–15 µm of retina, while a needle is λf/(2na) ≈ 1–4 µm wide, so at the
display's pitch each pixel averages several needles and the physical kernel looks smooth. The fovea
samples at about 0.5 arcmin (≈ 2 µm). ``depiction="fovea"`` keeps the physical kernel's ring means —
how much light falls at each distance from the source, hence the pattern's fall-off, extent and
visibility — and takes the variation along each ring from the kernel computed at the fovea's
pitch, each of its pixels drawn as one display pixel. The needles are thus magnified by
``display pitch / foveal pitch`` across, while the energy per ring stays physical.

Beyond the foveal kernel's own window the needle texture is continued with rotated copies of its
outer annulus (radially periodic, power-preserving cross-fades), its deviation from 1 scaled by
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
_FADE = 0.25  # fraction of each period cross-faded into the next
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


def continue_texture(texture: torch.Tensor, size: int, contrast=None) -> torch.Tensor:
    """A needle texture ``(C, M, M)`` continued to ``(C, size, size)`` (see the module docstring).

    Inside radius ``0.9·(M//2)`` it is the texture itself; beyond, period k copies the annulus
    ``0.45–0.9·(M//2)`` rotated by k golden angles, each period cross-faded into the next, its
    deviation from 1 scaled by ``contrast(r) / contrast(r_source)`` (radii in pixels; default
    ``r^(-1/2)``, :func:`needle_contrast` for an eye).
    """
    c, m = texture.shape[0], texture.shape[-1]
    if m % 2 == 0 or size % 2 == 0:
        raise ValueError(f"texture and size must be odd (centre on a sample), got {m} and {size}")
    if size <= m:
        lo = m // 2 - size // 2
        return texture[:, lo:lo + size, lo:lo + size]
    half = m // 2
    r_a, r_b = _INNER * half, _OUTER * half
    period = r_b - r_a
    dev = texture.device
    coords = torch.arange(size, dtype=torch.float64, device=dev) - size // 2
    yy, xx = torch.meshgrid(coords, coords, indexing="ij")
    r = torch.sqrt(xx**2 + yy**2)
    theta = torch.atan2(yy, xx)
    t64 = texture.to(torch.float64)

    def sample(k: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        """The texture at source radius ``r_a + u·period``, rotated by ``k`` golden angles: ``(C, size, size)``."""
        rs = r_a + u * period
        ang = theta + _GOLDEN * k
        gx = rs * torch.cos(ang) / half
        gy = rs * torch.sin(ang) / half
        grid = torch.stack([gx, gy], dim=-1)[None]  # align_corners: ±1 are the outer pixels, ±half from the centre
        return F.grid_sample(t64[None], grid, mode="bilinear", align_corners=True)[0]

    beyond = r > r_b
    s = (r - r_b).clamp_min(0.0) / period  # periods past the copied annulus
    k = torch.floor(s) + 1
    u = s - torch.floor(s)
    cur = sample(k, u)
    # the first _FADE of a period fades in from the previous one (which continues past its annulus)
    w = (u / _FADE).clamp(0.0, 1.0)
    prev_u = (u + 1.0).clamp(max=1.0 / period * (half - r_a))  # the previous copy, read a little past r_b
    prev = sample(k - 1, prev_u)
    mix = 1 + (w * (cur - 1) + (1 - w) * (prev - 1)) / torch.sqrt(w**2 + (1 - w) ** 2)
    # the needles' contrast at r relative to the copied radius
    r_src = r_a + u * period
    contrast_at = _smear if contrast is None else contrast
    radii = torch.cat([r_src[beyond], r[beyond]])
    values = contrast_at(radii)
    gain = torch.ones_like(r)
    gain[beyond] = values[radii.numel() // 2:] / values[: radii.numel() // 2].clamp_min(1e-12)
    mix = 1 + (mix - 1) * gain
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
