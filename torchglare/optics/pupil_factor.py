"""The pupil-side factor of the Fourier methods (Eq. 4, Eq. 7): ``a(s) · e^{jk·(p(s) + extra(s))}`` on the grid.

Ochoa and Fresnel differ in their path ``p`` (``s / (r_n + z)`` or ``s / (2z)``) and amplitude ``a``
(Ochoa's obliquity ``z/(2π) (1/r_n − jk) / r_n² · Δx²``, Fresnel's constant ``Δx²``); everything else —
the lens path added in float64, the exact phase, the quadrant evaluation, the shortcut where the lens
cancels the method's path — is written once here (:func:`pupil_factor_method`).
"""

from __future__ import annotations

import torch

from .fourier import pupil_factor_map
from .grid import Grid
from .lens import as_radial_path
from .phase import cis, path_turns

__all__ = ["radial_path", "paths_cancel", "pupil_factor_method"]


def radial_path(own, distance: float, extra_path):
    """The pupil-side path of a method, ``own(s, distance)``, plus ``extra_path(s)`` (a lens, or ``None``):
    a function of ``s = x² + y²`` (m²) → float64 metres."""
    extra = as_radial_path(extra_path)
    return (lambda s: own(s, distance)) if extra is None else (lambda s: own(s, distance) + extra(s))


def paths_cancel(own, grid: Grid, distance: float, extra_path) -> bool:
    """Whether ``extra_path`` cancels the method's path ``own`` over ``grid`` (a thin lens at z = f for
    Fresnel, a spherical one for Ochoa): then the factor has no phase. Evaluated on the CPU; 1e-21 m is
    1e-12 of the shortest wavelength the entry points take (1 nm)."""
    reach = torch.arange(0.0, grid.width, grid.spacing / 2, dtype=torch.float64) ** 2
    return float(radial_path(own, distance, extra_path)(reach).abs().max()) < 1e-21


def pupil_factor_method(name: str, own_path, doc: str, amplitude=None):
    """The pupil factor of one Fourier method, named ``name``: ``amplitude(s, λ_m, z, grid, dtype)`` (complex,
    ``Δx²`` included; ``None``: the constant ``Δx²``) times the phase of ``own_path(s, z)`` plus the
    extra path.

    The factor is ``f(grid, wavelength_medium, distance, extra_path, dtype, device=None, *, cancels=None,
    work=None)``: ``extra_path`` a radial optical path (function of ``s``, metres) or ``None``; ``cancels``
    the answer of :func:`paths_cancel` when the caller has it (default: found here for a method without
    ``amplitude``, the only case where it pays, else ``False``); where the paths cancel the phase is 1
    and, without ``amplitude``, the factor is the constant ``Δx²`` of shape ``wavelength_medium.shape``
    (Fraunhofer); ``work`` a dict of buffers reused from call to call (see
    :func:`~torchglare.optics.grid.radial_map`). ``f.radial(...)`` (the same arguments but ``work``) gives
    the factor as a function of ``s`` instead of its map, ``(fn, None)``, or ``(None, Δx²)`` for the constant.
    """

    def radial(
        grid: Grid,
        wavelength_medium: torch.Tensor,
        distance: float,
        extra_path,
        dtype: torch.dtype,
        device=None,
        *,
        cancels: bool | None = None,
    ):
        """``(fn, constant)``: the factor as a function of ``s`` (float64 ``(a, b)`` → complex ``(..., a, b)``),
        or, where it is the constant ``Δx²`` (cancelling paths, no amplitude), ``(None, that constant)``."""
        path = radial_path(own_path, distance, extra_path)
        lam = wavelength_medium.to(device=device, dtype=torch.float64)
        if cancels is None:  # found only where it makes the factor a constant (it reads a value on the host)
            cancels = amplitude is None and paths_cancel(own_path, grid, distance, extra_path)
        if cancels and amplitude is None:
            return None, torch.full(lam.shape, grid.spacing**2, dtype=dtype, device=device)

        def at(s: torch.Tensor) -> torch.Tensor:
            if cancels:
                return amplitude(s, lam, distance, grid, dtype)
            phase = cis(path_turns(path(s), lam), dtype)
            return phase * grid.spacing**2 if amplitude is None else amplitude(s, lam, distance, grid, dtype) * phase

        return at, None

    def factor(
        grid: Grid,
        wavelength_medium: torch.Tensor,
        distance: float,
        extra_path,
        dtype: torch.dtype,
        device=None,
        *,
        cancels: bool | None = None,
        work: dict | None = None,
    ) -> torch.Tensor:
        at, constant = radial(grid, wavelength_medium, distance, extra_path, dtype, device, cancels=cancels)
        if at is None:
            return constant
        return pupil_factor_map(grid, at, wavelength_medium.to(device=device, dtype=torch.float64), device, work)

    factor.__name__ = factor.__qualname__ = name
    factor.__module__ = own_path.__module__
    factor.__doc__ = doc
    factor.radial = radial
    return factor
