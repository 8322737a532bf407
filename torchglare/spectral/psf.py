"""Spectral glare PSF: one propagation per wavelength onto one retinal window, accumulated into
cone (L, M, S; Eq. 13 per channel) and rod (Eq. 14) stimulus kernels (Sec. 4.3.1, 6.6)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm.auto import tqdm

from .. import cache as _cache
from ..colorimetry import CHANNELS, K_M, K_M_SCOTOPIC, luminous_weights, photopic_efficiency, scotopic_efficiency
from ..errors import ParameterError, ShapeError
from ..optics.grid import Grid
from ..optics.power import retinal_power
from ..optics.sweep import PSFSweep
from .anchors import ANCHOR_WAVES, SCALED_METHODS, scaled_accumulate, sub_samples_resolve
from .wavelength_step import needle_wavelengths
from .spectrum import quadrature_weights, spectral_power, wavelength_samples

__all__ = ["SpectralPSF", "spectral_psf", "DEFAULT_WAVELENGTHS"]

DEFAULT_WAVELENGTHS = wavelength_samples(380e-9, 780e-9, 5e-9)
"""The dense default: 81 wavelengths, 380–780 nm in 5 nm steps."""

_VERSION = 5  # 5: a window finer than half the anchors' sub-samples gets its own; 4: coarse sub-samples scaled per
# window (were the exact path); 3: channels blind to every wavelength get the radiant kernel (were NaN)


@dataclass
class SpectralPSF:
    """Energy-normalised retinal kernels of one source, per photoreceptor channel.

    ``lms[c]`` (and ``rod[0]``) hold the fraction of that channel's light (light weighted by the
    channel's spectral sensitivity and the source spectrum) that lands in each retinal pixel of
    ``out``; ``outside[c]`` is the fraction that falls beyond the window (by Parseval on the pupil
    plane), so each kernel's sum plus its ``outside`` is 1. A scene in cd/m² convolved with these
    kernels stays in cd/m².

    Attributes:
        lms: ``(3, M, M)`` L, M, S kernels.
        rod: ``(1, M, M)`` rod (scotopic) kernel.
        outside: ``(4,)`` fractions outside the window, in the order L, M, S, rod.
        luminance: ``(1, M, M)`` the photopic luminance (CIE 1924 V(λ)) kernel, for Eq. 20 profiles.
        out: the retinal window (pixel pitch ``out.spacing``).
        wavelengths: ``(K,)`` vacuum wavelengths used, metres.
        weights: ``(4, K)`` each channel's quadrature weights (``K_m·sensitivity·M_rel·Δλ``).
        photopic, scotopic: luminous efficacy of the source spectrum over these wavelengths,
            ``K_m Σ V M Δλ / Σ M Δλ`` (lm/W) and the same with ``K′_m``, ``V′``.
        info: how it was computed (method, transform, grid, supersample, cache key, …).
    """

    lms: torch.Tensor
    rod: torch.Tensor
    outside: torch.Tensor
    luminance: torch.Tensor
    out: Grid
    wavelengths: torch.Tensor
    weights: torch.Tensor
    photopic: float
    scotopic: float
    info: dict = field(default_factory=dict)

    @property
    def kernels(self) -> torch.Tensor:
        """``(4, M, M)``: L, M, S and rod kernels stacked."""
        return torch.cat([self.lms, self.rod], dim=0)

    def to(self, device=None, dtype=None) -> SpectralPSF:
        """A copy with the kernels on ``device`` / in ``dtype``."""
        move = lambda t: t.to(device=device, dtype=dtype if (dtype is not None and t.is_floating_point()) else None)  # noqa: E731
        return SpectralPSF(move(self.lms), move(self.rod), self.outside.to(device), move(self.luminance), self.out, self.wavelengths,
                           self.weights, self.photopic, self.scotopic, dict(self.info))

    def _entry(self) -> dict:
        return {
            "lms": self.lms.cpu(), "rod": self.rod.cpu(), "outside": self.outside.cpu(), "luminance": self.luminance.cpu(),
            "out": [self.out.size, self.out.width], "wavelengths": self.wavelengths.cpu(),
            "weights": self.weights.cpu(), "photopic": self.photopic, "scotopic": self.scotopic,
            "info": {k: v for k, v in self.info.items() if isinstance(v, (int, float, str, bool, list))},
        }

    @classmethod
    def _from_entry(cls, e: dict, device=None) -> SpectralPSF:
        return cls(e["lms"].to(device), e["rod"].to(device), e["outside"].to(device), e["luminance"].to(device), Grid(*e["out"]),
                   e["wavelengths"], e["weights"], float(e["photopic"]), float(e["scotopic"]), dict(e["info"]))


class _Drawn:
    """An eye's mask on ``grid``, drawn on first use; ``dtype`` and ``device`` known before."""

    def __init__(self, eye, grid, dtype, device) -> None:
        self.eye, self.grid, self.dtype, self.given = eye, grid, dtype, device
        self.device = torch.device("cpu") if device is None else torch.device(device)
        self.mask = None

    def __call__(self) -> torch.Tensor:
        if self.mask is None:  # the device as given: the eye's memo of its mask is keyed by it
            self.mask = self.eye.aperture(self.grid, dtype=self.dtype, device=self.given)
        return self.mask


def _aperture_and_eye(aperture, grid, focal_length, refractive_index, device, dtype):
    """Accept a mask tensor or a :class:`torchglare.eye.Eye` (drawn on ``grid``)."""
    if hasattr(aperture, "aperture") and hasattr(aperture, "cache_key"):
        eye = aperture  # the mask is drawn only when the PSF is not in the cache (drawing particles takes seconds)
        return _Drawn(eye, grid, dtype or torch.float32, device), eye.focal_length, eye.refractive_index, eye.cache_key()
    if not isinstance(aperture, torch.Tensor):
        raise ParameterError(f"aperture must be a tensor or a torchglare.eye.Eye, got {type(aperture).__name__}")
    if aperture.ndim != 2:
        raise ShapeError(f"aperture must have shape (N, N), got {tuple(aperture.shape)}")
    mask = aperture if device is None else aperture.to(device)
    if dtype is not None and not mask.is_complex():
        mask = mask.to(dtype)
    return mask, focal_length, refractive_index, None


def _accumulate(sweep: PSFSweep, w: torch.Tensor, chunks, m: int, bar) -> torch.Tensor:
    """``Σ_k w[:, k] · I_k``, ``(5, M, M)`` float64: the per-wavelength loop of Eq. 13–14. It queues device
    work only (no host synchronisation): the weights are on the device and the sweep reads nothing back."""
    acc = torch.zeros(w.shape[0], m, m, dtype=torch.float64, device=w.device)
    for idx in chunks:
        irr = sweep(idx.start, idx.stop)
        acc.add_(torch.einsum("ck,kij->cij", w[:, idx.start : idx.stop], irr.to(torch.float64)))
        bar.update(len(idx))
    return acc


def spectral_psf(
    aperture,
    grid: Grid | None = None,
    *,
    out: Grid | None = None,
    spectrum=None,
    wavelengths=None,
    focal_length: float = 20e-3,
    refractive_index: float = 1.4,
    method: str = "ochoa",
    transform: str = "czt",
    supersample: int | None = None,
    lens: str = "thin",
    plan=None,
    chunk_size: int | None = None,
    progress: bool | None = None,
    cache=True,
    device=None,
    dtype: torch.dtype | None = None,
    check_sampling: str = "warn",
    anchor_waves: float | None = ANCHOR_WAVES,
    also: tuple = (),
) -> SpectralPSF:
    """Spectral glare PSF of a source seen through ``aperture``, as energy-normalised L, M, S and rod kernels.

    Each wavelength is propagated (:func:`torchglare.optics.psf`) onto the same window ``out``
    (the CZT needs no resampling, Sec. 6.6), weighted by the source's relative spectral power
    ``M_rel(λ)`` and each channel's sensitivity — Stockman & Sharpe cone fundamentals scaled to
    D65-equal LMS, and the CIE 1951 V′(λ) with K′_m = 1700 lm/W (see
    :mod:`torchglare.colorimetry`) — and integrated over λ by the trapezoid rule (Eq. 13–14).
    Each channel is then divided by the light that the method carries onto the whole retinal
    plane (:func:`torchglare.optics.retinal_power`), so ``kernel.sum() + outside == 1``.

    Args:
        aperture: pupil-plane amplitude mask ``(N, N)`` on ``grid``, or a
            :class:`torchglare.eye.Eye` (drawn on ``grid``; its focal length and index are used).
        grid: pupil-plane grid (from ``plan`` when given).
        out: retinal window; its spacing is the pixel pitch of the kernels (from ``plan`` when given).
        spectrum: the source's spectrum (see :func:`torchglare.spectral.spectral_power`; default
            the plan's, else ``"D65"``).
        wavelengths: vacuum wavelengths in metres (default: the plan's; for an eye, 380–780 nm in steps of
            at most 5 nm that keep the needles streaks out to the window's edge,
            :func:`~torchglare.spectral.needle_wavelengths`; for a bare mask :data:`DEFAULT_WAVELENGTHS`).
        method, transform, lens: see :func:`torchglare.optics.psf`.
        supersample: sub-samples per pixel side; each kernel pixel is the mean irradiance over it
            (default the plan's, else 1).
        plan: a :class:`~torchglare.spectral.GlarePlan`; supplies ``grid``, ``out``,
            ``wavelengths``, ``supersample``, ``spectrum`` and the eye when those are not given
            (an explicit value always wins, ``spectrum="D65"`` and ``supersample=1`` included).
        chunk_size: wavelengths propagated together (bounds memory; default from the grid size).
        progress: show a tqdm bar (default: when more than one chunk is computed).
        cache: ``True`` (default folder, see :mod:`torchglare.cache`), a folder, or ``False``.
        device, dtype: where and in which real precision to compute (default: the aperture's).
        anchor_waves: spectral scaling (:mod:`torchglare.spectral.anchors`): propagate only at anchor
            wavelengths and rescale each to the wavelengths whose residual lens phase is within this many
            waves of it (czt Ochoa/Fresnel); ``None``: one propagation per wavelength (the exact path).
        also: further windows ``((Grid, supersample), ...)`` of the same source (e.g. the fovea's); with spectral
            scaling they are read from the same anchor propagations (their ``supersample`` unused), else (also when
            ``out``'s sub-samples are coarser than the band-limited rule) each is propagated with its own. Given, the result is the tuple ``(psf, *psfs of also)``.

    Returns:
        :class:`SpectralPSF` with ``.lms`` ``(3, M, M)``, ``.rod`` ``(1, M, M)`` and ``.outside`` ``(4,)``;
        ``None`` for a ``plan`` whose source needs no PSF (its glare stays below threshold).
    """
    if plan is not None:
        if not plan.needs_psf:
            return None
        aperture, grid, out, wavelengths, supersample, spectrum = _plan_defaults(
            plan, aperture, grid, out, wavelengths, supersample, spectrum)
    spectrum = "D65" if spectrum is None else spectrum
    supersample = 1 if supersample is None else supersample
    if grid is None or out is None:
        raise ParameterError("spectral_psf needs a pupil grid and an out window (or a plan)")
    mask, f, n, eye_key = _aperture_and_eye(aperture, grid, focal_length, refractive_index, device, dtype)
    wl = _wavelength_array(wavelengths, aperture if eye_key is not None else None, out, f, n)
    power = spectral_power(spectrum, wl)
    dlam = quadrature_weights(wl)
    weights = luminous_weights(wl) * (power * dlam)[None, :]  # (4, K)
    scaled = anchor_waves is not None and method in SCALED_METHODS and transform == "czt"
    windows = [(out, int(supersample))] + [(g, int(ss)) for g, ss in also]
    keys = [None] * len(windows)
    folder = _cache.cache_dir(cache)
    if folder is not None:
        keys = _cache_keys(windows, anchor_waves, version=_VERSION, aperture=eye_key or mask, grid=grid,
                           wavelengths=wl.tolist(), weights=weights.ravel().tolist(), focal_length=f, refractive_index=n,
                           method=method, transform=transform, lens=lens, dtype=str(mask.dtype))
        hits = [_cache.load(folder, k) for k in keys]
        if all(h is not None for h in hits):
            got = [SpectralPSF._from_entry(h, mask.device) for h in hits]
            return tuple(got) if also else got[0]
    if isinstance(mask, _Drawn):
        mask = mask()

    w = _channel_weights(weights, wl, power, dlam, mask.device)
    total = retinal_power(mask, grid, wavelength=torch.as_tensor(wl, dtype=torch.float64, device=mask.device),
                          distance=f, refractive_index=n, method=method)  # (K,)
    # sub-samples that meet the band-limited rule hold cell means that a window of pixels at least twice as wide
    # can re-divide: such windows share the anchors; coarser sub-samples are point samples, and every other window
    # is scaled from anchors at its own sub-samples
    resolved = scaled and sub_samples_resolve(mask, grid, out, wl, supersample, f, n)
    shared = [i == 0 or (resolved and out.spacing / supersample <= 0.5 * g.spacing * (1 + 1e-9))
              for i, (g, _) in enumerate(windows)] if scaled else [False] * len(windows)
    accs, anchors = _accumulate_windows(mask, grid, windows, wl, w, total, scaled=scaled, shared=shared,
                                        chunk_size=chunk_size,
                                        progress=progress, anchor_waves=anchor_waves, focal_length=f,
                                        refractive_index=n, method=method, transform=transform, lens=lens,
                                        check_sampling=check_sampling)
    radiant = float((power * dlam).sum())
    results = []
    for (g, ss), acc, key, common in zip(windows, accs, keys, shared):
        info = {"method": method, "transform": transform, "grid": [grid.size, grid.width],
                "supersample": int(supersample if common else ss), "lens": lens, "channels": list(CHANNELS),
                "wavelength_count": int(len(wl)), "cache_key": key or "", "focal_length": f, "refractive_index": n,
                "radiant": radiant, "propagations": int(anchors), "anchor_waves": float(anchor_waves) if scaled else 0.0}
        results.append(_normalised(acc, g, w, total, wl, weights, power * dlam, mask.dtype, info))
        if folder is not None:
            _cache.store(folder, key, results[-1]._entry())
    return tuple(results) if also else results[0]


def _plan_defaults(plan, aperture, grid, out, wavelengths, supersample, spectrum) -> tuple:
    """``(aperture, grid, out, wavelengths, supersample, spectrum)``: what is not given taken from ``plan``."""
    return (plan.eye if aperture is None else aperture, grid or plan.grid, out or plan.out,
            plan.wavelengths if wavelengths is None else wavelengths,
            plan.supersample if supersample is None else supersample, plan.spectrum if spectrum is None else spectrum)


def _wavelength_array(wavelengths, eye, out: Grid, f: float, n: float) -> np.ndarray:
    """The wavelengths (metres, float64, checked): as given; else, for an ``eye``, steps fine enough that the
    needles stay streaks out to the window's edge (no coarser than the dense default); else the default."""
    if wavelengths is None and eye is not None:
        wavelengths = needle_wavelengths(out.width / 2, eye.pupil_radius, pitch=out.spacing, focal_length=f,
                                         refractive_index=n, max_step=float(DEFAULT_WAVELENGTHS[1] - DEFAULT_WAVELENGTHS[0]))
    wl = DEFAULT_WAVELENGTHS if wavelengths is None else np.atleast_1d(np.asarray(
        wavelengths.detach().cpu().numpy() if isinstance(wavelengths, torch.Tensor) else wavelengths, dtype=np.float64))
    if wl.ndim != 1 or wl.size == 0 or np.any(~np.isfinite(wl)) or np.any(wl <= 0) or np.any(wl > 1e-5):
        raise ParameterError("wavelengths must be a non-empty 1-D array of positive wavelengths in metres")
    return wl


def _cache_keys(windows, anchor_waves, **common) -> list[str]:
    """The on-disk key of each window; with spectral scaling a further window's names the first (it is
    read from the same anchor propagations)."""
    if anchor_waves is not None:
        common["anchor_waves"] = float(anchor_waves)
    (out, supersample), keys = windows[0], []
    for i, (g, ss) in enumerate(windows):
        if i == 0 or anchor_waves is None:
            keys.append(_cache.cache_key("spectral_psf", out=g, supersample=ss, **common))
        else:
            keys.append(_cache.cache_key("spectral_psf", out=g, shared=[out, int(supersample)], **common))
    return keys


def _channel_weights(weights: np.ndarray, wl: np.ndarray, power: np.ndarray, dlam: np.ndarray, device) -> torch.Tensor:
    """``(5, K)`` float64 quadrature weights of L, M, S, rod and the V(λ) luminance channel (Eq. 13–14)."""
    w = np.concatenate([weights, (K_M * photopic_efficiency(wl) * power * dlam)[None]])
    # A channel blind to every wavelength here (e.g. S cones for a 650 nm source) receives no light from the
    # source; its kernel is then the radiant one (any kernel is exact for zero light) instead of 0/0 = NaN.
    blind = ~(w > 0).any(axis=1)
    w[blind] = power * dlam
    return torch.as_tensor(w, dtype=torch.float64, device=device)


def _accumulate_windows(mask, grid: Grid, windows, wl, w, total, *, scaled: bool, shared: list, chunk_size, progress,
                        anchor_waves, focal_length, refractive_index, method, transform, lens, check_sampling) -> tuple[list, int]:
    """``([Σ_k w[:, k]·I_k per window], propagations)``: the anchor propagations rescaled to every wavelength
    (``scaled``; the windows marked in ``shared`` read from the first window's anchors, the others each from its
    own), or one propagation per wavelength and window, in chunks of ``chunk_size`` wavelengths."""
    (out, supersample) = windows[0]
    m = max(g.size * ss for g, ss in windows) // max(1, int(supersample))
    if chunk_size is None:
        budget = 2**28  # complex samples in flight per chunk (~2 GB in complex64 with temporaries)
        chunk_size = max(1, min(len(wl), budget // max(1, 4 * grid.size**2 + 2 * (m * supersample) ** 2)))
    chunks = [range(i, min(i + chunk_size, len(wl))) for i in range(0, len(wl), chunk_size)]
    alone = [i for i in range(1, len(windows)) if not shared[i]]  # scaled from anchors of their own
    bar = tqdm(total=len(wl) * (1 + len(alone) if scaled else len(windows)), desc="spectral PSF", unit="λ",
               disable=(len(chunks) < 2) if progress is None else not progress)
    optics = dict(focal_length=focal_length, refractive_index=refractive_index, method=method, lens=lens,
                  check_sampling=check_sampling)
    accs, anchors = [None] * len(windows), 0
    if scaled:
        common = [i for i in range(1, len(windows)) if shared[i]]
        got, anchors = scaled_accumulate(mask, grid, out, wl, w, total, supersample=supersample,
                                         tolerance=float(anchor_waves), bar=bar, also=[windows[i][0] for i in common],
                                         **optics)
        for i, acc in zip([0, *common], got):
            accs[i] = acc
        for i in alone:
            g, ss = windows[i]
            got, count = scaled_accumulate(mask, grid, g, wl, w, total, supersample=ss, tolerance=float(anchor_waves),
                                           bar=bar, **optics)
            accs[i], anchors = got[0], anchors + count
    else:
        for i, (g, ss) in enumerate(windows):
            # arguments, support and sampling are checked once here; the loop below reads no device value
            sweep = PSFSweep(mask, grid, g, wl, transform=transform, supersample=ss, **optics)
            accs[i] = _accumulate(sweep, w, chunks, g.size, bar)
        anchors = len(wl)
    bar.close()
    return accs, anchors


def _normalised(acc, g: Grid, w, total, wl, weights, radiance, mask_dtype, info: dict) -> SpectralPSF:
    """The :class:`SpectralPSF` of one window: each channel divided by the light the method carries onto the
    whole retinal plane (so ``kernel.sum() + outside == 1``), with the source's luminous efficacies
    (``radiance``: the source's ``M_rel·Δλ`` per wavelength)."""
    real = torch.float64 if mask_dtype in (torch.float64, torch.complex128) else torch.float32
    channel_power = (w * total[None, :]).sum(dim=1)  # (5,)
    kernels = acc * g.spacing**2 / channel_power[:, None, None]
    outside = 1.0 - kernels[:4].sum(dim=(-2, -1))
    y = K_M * float((photopic_efficiency(wl) * radiance).sum())
    ys = K_M_SCOTOPIC * float((scotopic_efficiency(wl) * radiance).sum())
    return SpectralPSF(
        lms=kernels[:3].to(real), rod=kernels[3:4].to(real), outside=outside.to(real), luminance=kernels[4:].to(real),
        out=g, wavelengths=torch.as_tensor(wl), weights=torch.as_tensor(weights), photopic=y / info["radiant"],
        scotopic=ys / info["radiant"], info=info)
