"""The PSF of one aperture over many wavelengths, a chunk at a time, without host synchronisation.

:func:`~torchglare.optics.psf` checks its arguments, searches the aperture's support and checks
the sampling on every call; each of those reads a device value (a host synchronisation on a GPU).
:class:`PSFSweep` does them once, for all wavelengths, in ``__init__``; each call then only queues
device work: the pupil factor of its wavelengths evaluated a block of rows at a time, multiplied into
the aperture's rows and transformed at once (:mod:`~torchglare.optics.factor_product`: no plane of the
factor or of the product), or, with a :class:`PupilFactorCache` or an aperture that needs gradients, the
factor's map times the aperture (cast to complex once) and the zoom DFT; then the binning.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from ..errors import ParameterError
from .factor_cache import resolve_factor_cache
from .factor_product import factor_product_intensity
from .fourier import fourier_window
from .fresnel import fresnel_cancels, fresnel_pupil_factor
from .grid import Grid, _buffer
from .lens import lens_path
from .ochoa import ochoa_pupil_factor
from .phase import complex_dtype
from .propagate import (_check_field, _check_options, _check_support_sampling, _grid_sampled, _medium, _positive,
                        _support_crop, _vacuum_wavelengths, cached_factor, factor_key)
from .psf import _bin, _check_supersample, psf, supersampled_window

__all__ = ["PSFSweep"]


class PSFSweep:
    """``sweep(i, j)`` is ``psf(aperture, grid, out, wavelength=wavelengths[i:j], ...)``, ``(j − i, M, M)``.

    Args:
        aperture: ``(N, N)`` real or complex mask on ``grid`` (held, not copied: do not modify it).
        grid, out: pupil grid and retinal window.
        wavelengths: vacuum wavelengths in metres, a 1-D array-like of host values (K,).
        focal_length, refractive_index, method, transform, lens, supersample, check_sampling,
        crop: as in :func:`~torchglare.optics.psf` (the eye at the focal length).
        factor_cache: ``False`` (default) builds each chunk's pupil factor and drops it;
            ``True`` or a :class:`PupilFactorCache` keeps it (worth it when the same sweep runs again).

    ``method="rs"`` and ``transform="fft"`` fall back to :func:`~torchglare.optics.psf` per call
    (which reads device values). Sampling is checked once, over all wavelengths, in ``__init__``.

    Shape:
        output ``(j − i, M, M)``, real (float32 for float32/complex64 apertures, else float64).
    """

    def __init__(self, aperture: torch.Tensor, grid: Grid, out: Grid, wavelengths, *, focal_length: float = 20e-3,
                 refractive_index: float = 1.4, method: str = "ochoa", transform: str = "czt", lens: str = "thin",
                 supersample: int = 1, check_sampling: str = "warn", crop: bool = True, factor_cache=False) -> None:
        _check_options(method, transform, lens, check_sampling, grid, out)
        _check_field(aperture, grid, "aperture")
        if aperture.ndim != 2:
            raise ParameterError(f"aperture must have shape (N, N) for a sweep, got {tuple(aperture.shape)}")
        wl = np.atleast_1d(np.asarray(wavelengths, dtype=np.float64))
        if wl.ndim != 1:
            raise ParameterError(f"wavelengths must be 1-D, got shape {wl.shape}")
        self.wavelengths = wl
        self.s = _check_supersample(supersample)
        self.f = _positive(focal_length, "focal_length")
        self.n = _positive(refractive_index, "refractive_index")
        self.out, self.method, self.transform, self.lens = out, method, transform, lens
        self.fine, self.offset = supersampled_window(out, self.s) if self.s > 1 else (out, 0.0)
        self.cache = resolve_factor_cache(factor_cache)
        device = aperture.device
        lam = _vacuum_wavelengths(torch.as_tensor(wl, dtype=torch.float64), "cpu")  # checked on the host
        self.fallback = method == "rs" or transform != "czt"
        self.kwargs = dict(focal_length=self.f, refractive_index=self.n, method=method, transform=transform, lens=lens,
                           supersample=self.s, check_sampling=check_sampling, crop=crop, factor_cache=factor_cache)
        self.aperture, self.grid = aperture, grid
        if self.fallback:
            return
        self.extra = functools.partial(lens_path, focal_length=self.f, kind=lens)
        lam_m = _medium(lam, self.n, 0)
        if check_sampling != "ignore" and not _grid_sampled(method, transform, grid, self.fine, lam_m, self.f, self.n,
                                                            self.extra):
            _check_support_sampling(aperture, method, transform, grid, self.fine, lam_m, self.f, self.n, self.extra,
                                    check_sampling)
        block = _support_crop(aperture, grid) if crop else None
        if block is not None:
            aperture, grid = aperture[..., block[0], block[0]], block[1]
        self.cdt = complex_dtype(aperture)
        self.mask, self._field = aperture, None
        self.grid = grid
        self.lam = lam.to(device)  # one host-to-device copy for all wavelengths
        self.work: dict = {}  # buffers reused from chunk to chunk (transformed rows; or quadrant, factor, product)
        factor = ochoa_pupil_factor if method == "ochoa" else fresnel_pupil_factor
        cancels = None if method == "ochoa" else fresnel_cancels(grid, self.f, self.extra)
        self.build = functools.partial(factor, cancels=cancels)
        self.radial = functools.partial(factor.radial, cancels=cancels)

    @property
    def field(self) -> torch.Tensor:
        """The (cropped) aperture in the complex dtype, cast on first use: only the factor-map paths need it."""
        if self._field is None:
            self._field = self.mask.to(self.cdt)
        return self._field

    def __call__(self, start: int, stop: int, binned: bool = True, out: torch.Tensor | None = None) -> torch.Tensor:
        """The PSF of wavelengths ``start:stop``; ``binned=False`` gives the sub-samples themselves
        (``(j − i, M·s, M·s)`` on ``supersampled_window(out, s)``; czt Ochoa/Fresnel only), written into
        ``out`` when given (a caller's buffer, reused from call to call)."""
        if not (0 <= start < stop <= len(self.wavelengths)):
            raise ParameterError(f"wavelength range must satisfy 0 ≤ start < stop ≤ {len(self.wavelengths)}, "
                                 f"got {start}:{stop}")
        if self.fallback:
            if not binned:
                raise ParameterError("binned=False needs method 'ochoa' or 'fresnel' with transform 'czt'")
            lam = torch.as_tensor(self.wavelengths[start:stop], dtype=torch.float64, device=self.aperture.device)
            return psf(self.aperture, self.grid, self.out, wavelength=lam, **self.kwargs)
        lam_m = _medium(self.lam[start:stop], self.n, 0)  # (K, 1, 1)
        dev = self.mask.device
        k, n = stop - start, self.grid.size
        fn = None
        if self.cache is None and not (self.mask.requires_grad and torch.is_grad_enabled()):
            fn, _ = self.radial(self.grid, lam_m, self.f, self.extra, self.cdt, dev)
        if fn is not None:
            # the factor a block of rows at a time, multiplied and transformed at once (no plane of it)
            irradiance = factor_product_intensity(self.mask, self.grid, fn, self.fine, (lam_m * self.f)[..., 0, 0],
                                                  offset=self.offset, dtype=self.cdt, work=self.work,
                                                  out_buffer=None if binned else out)
        elif self.cache is not None:
            key = factor_key(self.method, self.grid, self.wavelengths[start:stop].tolist(), True, self.n, self.f, self.f,
                             self.lens, self.cdt, dev)
            factor, _ = cached_factor(self.cache, key, self.grid, self.fine, self.offset, self.transform, lam_m, self.f,
                                      self.extra, 0, self.cdt, dev, build=self.build)
            self.cache.trim()
            g = torch.mul(self.field, factor, out=_buffer(self.work, "product", (k, n, n), self.cdt, dev))
        else:
            # built into buffers that the next chunk reuses, then multiplied by the aperture in place: the
            # large temporaries are not allocated (and their pages faulted in by the kernel) per chunk
            g = self.build(self.grid, lam_m, self.f, self.extra, self.cdt, dev, work=self.work)
            if g.shape[-1] != n:  # Fresnel's constant when the lens cancels its phase
                g = torch.mul(self.field, g.reshape(-1, 1, 1), out=_buffer(self.work, "product", (k, n, n), self.cdt, dev))
            else:
                g.mul_(self.field)
        if fn is None:
            # |U|² only: the output-plane phase e^{jkρ²/(2z)} of fourier_propagate has modulus 1 and is not formed
            u = fourier_window(g, self.grid, self.fine, (lam_m * self.f)[..., 0, 0], transform="czt",
                               offset=self.offset, algorithm="auto", fft_size=None,
                               host_scale=self.wavelengths[start:stop] / self.n * self.f)
            irradiance = u.real.square().add_(u.imag.square())
        if self.method == "fresnel":  # Fresnel's amplitude 1/(jλz)
            irradiance.mul_((lam_m * self.f).square().reciprocal().to(irradiance.dtype))
        if binned:
            return _bin(irradiance, self.out.size, self.s)
        return irradiance if out is None or irradiance is out else out.copy_(irradiance)
