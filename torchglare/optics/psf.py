"""Point spread function of the eye: irradiance on the retina for a unit plane wave (Sec. 4.1–4.2)."""

from __future__ import annotations

import torch
from torch import nn

from ..errors import ParameterError
from ..twins import arguments, module_settings
from ..validation import integer
from .grid import Grid
from .propagate import Propagation, _check_field, _finite_result, _positive, propagate

__all__ = ["psf", "PSF", "supersampled_window"]


def supersampled_window(out: Grid, supersample: int) -> tuple[Grid, float]:
    """The fine grid (and its offset, metres) whose ``s × s`` blocks tile the pixels of ``out``.

    Sub-sample ``j`` of pixel ``i`` sits at ``(i - M//2)·Δ + (j - (s - 1)/2)·Δ/s``.
    """
    s = _check_supersample(supersample)
    fine = Grid(out.size * s, out.width)
    offset = (fine.centre - s * out.centre - (s - 1) / 2) * fine.spacing
    return fine, offset


def _check_supersample(supersample) -> int:
    return integer(supersample, "supersample")


def _propagation_settings(settings: dict) -> tuple[int, dict]:
    """``(s, settings of propagate)`` for the settings of :func:`psf`: the retina at ``distance`` (default
    the focal length) behind a lens of ``focal_length``, sampled on the supersampled window."""
    s = dict(settings)
    supersample = _check_supersample(s.pop("supersample"))
    f = _positive(s["focal_length"], "focal_length")
    s["out"], s["offset"] = supersampled_window(s["out"], supersample) if supersample > 1 else (s["out"], 0.0)
    s["distance"] = f if s["distance"] is None else s["distance"]
    return supersample, s


def _bin(irradiance: torch.Tensor, m: int, s: int) -> torch.Tensor:
    if s == 1:
        return irradiance
    lead = irradiance.shape[:-2]
    return irradiance.reshape(*lead, m, s, m, s).mean(dim=(-3, -1))


def psf(
    aperture: torch.Tensor,
    grid: Grid,
    out: Grid,
    *,
    wavelength,
    focal_length: float = 20e-3,
    refractive_index: float = 1.4,
    method: str = "ochoa",
    transform: str = "czt",
    distance: float | None = None,
    lens: str = "thin",
    supersample: int = 1,
    algorithm: str = "auto",
    fft_size: int | None = None,
    check_sampling: str = "warn",
    crop: bool = True,
    factor_cache=True,
) -> torch.Tensor:
    """Irradiance ``|U|²`` on the retinal window for a unit-amplitude plane wave through ``aperture``.

    The eye of Sec. 4.1: plane wave (Eq. 10a, A = 1), pupil/obstacle mask ``aperture`` (real or
    complex), thin lens of ``focal_length`` (Eq. 10b; ``lens="spherical"`` for an aberration-free
    one), retina at ``distance`` (default: the focal length). In the absolute scale of Eq. 1, so
    ``I.sum() * out.spacing**2`` is the power (W for 1 W/m² incident) that reaches the window; for
    a clear pupil of radius a the centre value is ≈ (π a² / (λ_m f))².

    Args:
        aperture: amplitude transmission on ``grid``, ``(*B, N, N)``.
        grid: pupil-plane grid.
        wavelength: vacuum wavelength, metres: a float or a 1-D tensor of K values.
        out: retinal window.
        method: ``"rs"``, ``"ochoa"`` or ``"fresnel"``.
        transform: ``"czt"`` or ``"fft"`` (``rs`` is always the FFT convolution).
        supersample: each output pixel is the mean irradiance over ``s × s`` sub-samples (pixel
            integration instead of point sampling, so the sum stays the power even when the pattern
            is finer than the pixels).
        algorithm, fft_size, check_sampling, crop: see :func:`propagate`.
        factor_cache: see :func:`propagate`: by default the pupil factor is kept in the shared,
            bounded :data:`~torchglare.optics.pupil_factors`, so a second call with the same grid,
            wavelengths and eye costs what :class:`PSF` costs; ``False`` turns that off. Then a single
            ``(N, N)`` aperture without gradient through Ochoa or Fresnel by ``czt`` (the eye at the focal
            length, ``algorithm="auto"``) never forms the factor as a plane: it is evaluated a block of rows
            at a time and transformed at once (:mod:`~torchglare.optics.factor_product`, as
            :class:`~torchglare.optics.sweep.PSFSweep` does).

    Returns:
        A real tensor (float32 for float32/complex64 apertures, float64 otherwise); one that would not be
        finite (a NaN or inf aperture, or ``|U|²`` beyond the dtype) is refused (``ValueError``).

    Shape:
        ``(*B, M, M)``, or ``(K, *B, M, M)`` for K wavelengths.

    Example:
        >>> from torchglare import optics
        >>> g = optics.Grid(512, 2.4e-3)
        >>> I = optics.psf(optics.circular_aperture(g, 1e-3), g, wavelength=555e-9,
        ...                out=optics.Grid(65, 65e-6))
        >>> I.shape
        torch.Size([65, 65])
    """
    if factor_cache is False and _by_rows(aperture, grid, wavelength, method, transform, distance, focal_length, algorithm):
        from .sweep import PSFSweep  # which imports this module

        one = not isinstance(wavelength, torch.Tensor) or wavelength.ndim == 0
        wl = [float(wavelength)] if one else wavelength.detach().cpu().tolist()
        sweep = PSFSweep(aperture, grid, out, wl, focal_length=focal_length, refractive_index=refractive_index,
                         method=method, transform=transform, lens=lens, supersample=supersample,
                         check_sampling=check_sampling, crop=crop)
        got = _finite_result(sweep(0, len(wl)), aperture, "aperture")
        return got[0] if one else got
    s, settings = _propagation_settings(arguments(psf, locals(), inputs=("aperture",)))
    if isinstance(grid, Grid):
        _check_field(aperture, grid, "aperture")
    u = propagate(aperture, **settings)
    return _finite_result(_bin(u.real.square() + u.imag.square(), out.size, s), aperture, "aperture")


def _by_rows(aperture, grid, wavelength, method, transform, distance, focal_length, algorithm) -> bool:
    """Whether :func:`psf` without a factor cache takes the row-block product (its docstring)."""
    if not (isinstance(aperture, torch.Tensor) and isinstance(grid, Grid) and aperture.ndim == 2):
        return False
    if aperture.requires_grad and torch.is_grad_enabled():
        return False
    if isinstance(wavelength, torch.Tensor) and (wavelength.ndim > 1 or wavelength.requires_grad):
        return False
    return (method in ("ochoa", "fresnel") and transform == "czt" and algorithm == "auto"
            and (distance is None or distance == focal_length))


class PSF(nn.Module):
    """Module twin of :func:`psf`: the same settings in ``__init__``, the aperture in ``forward``.

    Holds a :class:`Propagation` whose pupil factor is precomputed once (``dtype`` and ``device``
    say where) and checks sampling as :func:`psf` does. ``aperture`` (optional) is held as a buffer,
    or as an ``nn.Parameter`` to learn it; ``forward(aperture=None)`` then uses it.

    Shape:
        ``aperture``: ``(*B, N, N)``; output ``(*B, M, M)`` or ``(K, *B, M, M)``.
    """

    @module_settings(psf, inputs=("aperture",))
    def __init__(self, settings, *, aperture: torch.Tensor | None = None, dtype: torch.dtype = torch.complex64,
                 device=None) -> None:
        super().__init__()
        self.out = settings.out
        self.supersample, kw = _propagation_settings(vars(settings))
        self.propagation = Propagation(**kw, dtype=dtype, device=device)
        grid = settings.grid
        if aperture is None:
            self.aperture = None
        else:
            _check_field(aperture, grid, "aperture")
            if isinstance(aperture, nn.Parameter):
                self.aperture = aperture
            else:
                self.register_buffer("aperture", aperture)

    def forward(self, aperture: torch.Tensor | None = None) -> torch.Tensor:
        a = self.aperture if aperture is None else aperture
        if a is None:
            raise ParameterError("PSF holds no aperture: pass one to forward() or to the constructor")
        u = self.propagation(a)
        return _bin(u.real.square() + u.imag.square(), self.out.size, self.supersample)
