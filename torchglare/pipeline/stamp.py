"""Stamping mode (paper Sec. 7.3): place the glare pattern around given light sources, before the response.

Instead of finding the sources in an image (:class:`~torchglare.pipeline.Glare`), the caller says
where they are and how bright: each source adds ``luminance × area × kernel_c`` to channel ``c``
(L, M, S, rod) of the retinal stimulus, centred on its position. The sources are splatted onto a
delta image and convolved with :func:`~torchglare.pipeline.fft_convolve`, so a source near an edge,
or outside the frame by less than the kernel's radius, puts exactly its share of light into the
picture and nothing wraps around.
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import ParameterError, ShapeError
from ..response import rgb_to_stimulus
from ..spectral import SpectralPSF
from ..spectral.depiction import depict_psf
from .convolve import fft_convolve

__all__ = ["stamp_glare", "GlareStamp", "source_stimulus"]


def source_stimulus(psf: SpectralPSF) -> torch.Tensor:
    """``(4,)`` float64: the L, M, S and rod stimulus of the PSF's source per cd/m² of its luminance.

    From the PSF's spectral weights (Eq. 13–14): channel ``c`` is ``Σ w_c(λ) M(λ) Δλ / (K_m Σ V(λ) M(λ) Δλ)``;
    for D65 it is ``(1, 1, 1, 2.46)`` (the LMS basis makes D65 equal-energy in L, M, S).
    """
    if not isinstance(psf, SpectralPSF):
        raise ShapeError(f"psf must be a torchglare.spectral.SpectralPSF, got {type(psf).__name__}")
    photopic = float(psf.photopic) * float(psf.info.get("radiant", 1.0))
    if not photopic > 0:
        raise ParameterError("the PSF's source spectrum has no photopic luminance (its wavelengths miss V(λ))")
    return psf.weights.to(torch.float64).sum(dim=1) / photopic


def _kernels(psf) -> torch.Tensor:
    if isinstance(psf, SpectralPSF):
        return psf.kernels
    if isinstance(psf, torch.Tensor) and psf.ndim == 3 and psf.shape[0] == 4 and psf.shape[1] == psf.shape[2]:
        return psf
    shape = tuple(psf.shape) if isinstance(psf, torch.Tensor) else type(psf).__name__
    raise ShapeError(f"psf must be a SpectralPSF or a (4, M, M) tensor of L, M, S, rod kernels, got {shape}")


def _as_stimulus(background: torch.Tensor) -> torch.Tensor:
    if not isinstance(background, torch.Tensor) or background.ndim != 4 or background.shape[1] not in (3, 4):
        shape = tuple(background.shape) if isinstance(background, torch.Tensor) else type(background).__name__
        raise ShapeError(f"background must be linear RGB (B, 3, H, W) or stimulus (B, 4, H, W) in cd/m², got {shape}")
    if not background.is_floating_point():
        raise ShapeError(f"background must be floating point, got {background.dtype}")
    if background.shape[1] == 4:
        return background
    lms, rod = rgb_to_stimulus(background)
    return torch.cat([lms, rod], dim=1)


def stamp_glare(
    background: torch.Tensor,
    positions: torch.Tensor,
    luminance: torch.Tensor,
    psf: SpectralPSF | torch.Tensor,
    *,
    area: torch.Tensor | float = 1.0,
    ratio: torch.Tensor | None = None,
    fft_dtype: torch.dtype | None = torch.float64,
    depiction: SpectralPSF | None = None,
) -> torch.Tensor:
    """Retinal stimulus of ``background`` with a glare pattern stamped around each source (Sec. 7.3).

    ``out[b, c] = background[b, c] + Σ_n luminance[b, n] · area[n] · ratio[c] · kernel_c(· − position[b, n])``.
    A fractional position is split over its four nearest pixels (bilinear weights, so the light is
    conserved and the result is differentiable in the positions too). Sources may lie outside the
    image: the part of their pattern that reaches it is added.

    Args:
        background: linear RGB ``(B, 3, H, W)`` in cd/m² (converted with
            :func:`~torchglare.response.rgb_to_stimulus`) or a stimulus ``(B, 4, H, W)`` (L, M, S, rod).
        positions: ``(N, 2)`` or ``(B, N, 2)`` source centres ``(x, y)`` in pixels (column, row;
            pixel centres at integers).
        luminance: ``(N,)`` or ``(B, N)`` photopic luminance of each source in cd/m² (its L, M, S,
            rod stimulus is this times ``ratio``), or ``(N, 4)`` / ``(B, N, 4)`` stimulus given per channel.
        psf: a :class:`~torchglare.spectral.SpectralPSF` (its energy-normalised kernels, pixel pitch
            = the image's) or a ``(4, M, M)`` tensor of kernels.
        area: each source's area in pixels, a number or ``(N,)`` / ``(B, N)`` (its light is
            ``luminance × area`` pixel·cd/m²).
        ratio: ``(4,)`` stimulus per cd/m² for luminance given as ``(…, N)``; default
            :func:`source_stimulus` of ``psf`` (``(1, 1, 1, 2.46)`` for D65 kernels given as a tensor).
        fft_dtype: precision of the convolution (default float64: a float32 FFT of sources of
            10⁶ cd/m² leaves an error of about 10⁻⁷ of their light everywhere, which dark
            backgrounds show); ``None`` uses the background's dtype.
        depiction: the same source's :class:`~torchglare.spectral.SpectralPSF` at the fovea's pitch
            (:func:`~torchglare.spectral.depiction.foveal_pitch`): stamp the fovea depiction of ``psf``
            (its ring means, the foveal kernel's needles; :func:`~torchglare.spectral.depiction.depict_psf`).
            ``None`` (default) stamps ``psf`` as it is.

    Returns:
        ``(B, 4, H, W)`` stimulus (L, M, S in cd/m², rod in scotopic cd/m²), the background's dtype,
        ready for :class:`~torchglare.response.GlareResponse`.

    Example:
        >>> stim = stamp_glare(torch.full((1, 3, 64, 64), 0.1), torch.tensor([[32.0, 20.0]]),
        ...                    torch.tensor([1e5]), torch.ones(4, 1, 1))
        >>> stim.shape, round(float(stim[0, 3, 20, 32]) / 1e5, 2)   # rods: 2.46 × the luminance
        (torch.Size([1, 4, 64, 64]), 2.46)
    """
    stim = _as_stimulus(background)
    if depiction is not None:
        if not isinstance(psf, SpectralPSF) or not isinstance(depiction, SpectralPSF):
            raise ShapeError("depiction needs psf and depiction as SpectralPSFs (the display's and the fovea's)")
        psf = depict_psf(psf, depiction)
    kernels = _kernels(psf)
    b, _, h, w = stim.shape
    dev = stim.device
    pos = torch.as_tensor(positions, device=dev)
    if pos.ndim == 2:
        pos = pos.expand(b, *pos.shape)
    if pos.ndim != 3 or pos.shape[0] != b or pos.shape[-1] != 2:
        raise ShapeError(f"positions must have shape (N, 2) or (B, N, 2) with B = {b}, got {tuple(positions.shape)}")
    n = pos.shape[1]
    work = stim.dtype if fft_dtype is None else fft_dtype
    lum = torch.as_tensor(luminance, device=dev)
    lum = lum.to(work)
    per_channel = lum.ndim >= 2 and lum.shape[-1] == 4 and lum.shape[-2] == n
    if not per_channel:
        if lum.shape not in ((n,), (b, n)):
            raise ShapeError(f"luminance must have shape (N,), (B, N), (N, 4) or (B, N, 4) with N = {n}, "
                             f"got {tuple(lum.shape)}")
        if ratio is None:
            ratio = source_stimulus(psf) if isinstance(psf, SpectralPSF) else _d65_ratio()
        ratio = torch.as_tensor(ratio, device=dev).to(work)
        if ratio.shape != (4,):
            raise ShapeError(f"ratio must have shape (4,), got {tuple(ratio.shape)}")
        values = lum.expand(b, n)[..., None] * ratio
    else:
        values = lum.expand(b, n, 4)
    areas = torch.as_tensor(area, device=dev).to(work)
    if areas.ndim == 1:
        areas = areas.expand(b, n)
    values = values * (areas[..., None] if areas.ndim == 2 else areas)
    if not bool(torch.isfinite(pos).all()):
        raise ParameterError("positions must be finite")
    if not bool(torch.isfinite(values).all()) or bool((values.detach() < 0).any()):
        raise ParameterError("luminance and area must be finite and non-negative")

    m = kernels.shape[-1]
    r = m // 2
    hp, wp = h + 2 * r, w + 2 * r
    x = pos[..., 0].to(torch.float64)
    y = pos[..., 1].to(torch.float64)
    x0, y0 = torch.floor(x), torch.floor(y)
    fx, fy = (x - x0).to(work), (y - y0).to(work)
    ix, iy = x0.to(torch.int64) + r, y0.to(torch.int64) + r
    bidx = torch.arange(b, device=dev)[:, None].expand(b, n)
    delta = torch.zeros(b, 4, hp * wp, dtype=work, device=dev)
    for dx, dy, weight in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        cx, cy = ix + dx, iy + dy
        keep = (cx >= 0) & (cx < wp) & (cy >= 0) & (cy < hp)
        if not bool(keep.any()):
            continue
        flat = (cy * wp + cx)[keep]  # (K,)
        contrib = (values * weight[..., None])[keep]  # (K, 4)
        index = (bidx[keep] * 4 * hp * wp)[:, None] + torch.arange(4, device=dev)[None, :] * (hp * wp) + flat[:, None]
        delta = delta.reshape(-1).index_add(0, index.reshape(-1), contrib.reshape(-1)).reshape(b, 4, hp * wp)
    glare = fft_convolve(delta.reshape(b, 4, hp, wp), kernels.to(device=dev, dtype=work))[..., r : r + h, r : r + w]
    return stim + glare.to(stim.dtype)


def _d65_ratio() -> torch.Tensor:
    """``(4,)`` stimulus per cd/m² of a D65 source (the planner's, 380–780 nm at 1 nm)."""
    from ..spectral.plan import _ratio
    from ..spectral.spectrum import wavelength_samples

    lms, scotopic = _ratio("D65", wavelength_samples(380e-9, 780e-9, 1e-9))
    return torch.tensor([*(float(v) for v in lms), scotopic], dtype=torch.float64)


class GlareStamp(nn.Module):
    """Module twin of :func:`stamp_glare`: holds the kernels (and the source's stimulus ratio) as buffers.

    Args:
        psf: a :class:`~torchglare.spectral.SpectralPSF`, or a ``(4, M, M)`` tensor of kernels.
        ratio: stimulus per cd/m² (default from ``psf``, see :func:`source_stimulus`).
        fft_dtype, depiction: see :func:`stamp_glare` (the depiction is applied once, to the kernels held).

    Example:
        >>> stamp = GlareStamp(torch.ones(4, 1, 1))
        >>> stamp(torch.zeros(1, 3, 8, 8), torch.tensor([[2.0, 3.0]]), torch.tensor([5.0])).shape
        torch.Size([1, 4, 8, 8])
    """

    def __init__(self, psf: SpectralPSF | torch.Tensor, *, ratio: torch.Tensor | None = None,
                 fft_dtype: torch.dtype | None = torch.float64, depiction: SpectralPSF | None = None) -> None:
        super().__init__()
        if depiction is not None:
            if not isinstance(psf, SpectralPSF) or not isinstance(depiction, SpectralPSF):
                raise ShapeError("depiction needs psf and depiction as SpectralPSFs (the display's and the fovea's)")
            psf = depict_psf(psf, depiction)
        if ratio is None:
            ratio = source_stimulus(psf) if isinstance(psf, SpectralPSF) else _d65_ratio()
        self.register_buffer("kernels", _kernels(psf).detach().clone())
        self.register_buffer("ratio", torch.as_tensor(ratio, dtype=torch.float64).clone())
        self.fft_dtype = fft_dtype

    def forward(self, background: torch.Tensor, positions: torch.Tensor, luminance: torch.Tensor, *,
                area: torch.Tensor | float = 1.0) -> torch.Tensor:
        """See :func:`stamp_glare`."""
        return stamp_glare(background, positions, luminance, self.kernels, area=area, ratio=self.ratio,
                           fft_dtype=self.fft_dtype)
