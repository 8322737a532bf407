"""Fresnel diffraction (Eq. 7).

A low-level method kernel under :func:`~torchglare.optics.propagate`: it takes ``wavelength_medium``
(λ/n, metres, a float64 tensor with the trailing axes that broadcast against the field), not the
vacuum ``wavelength`` of the public entry points (``docs/conventions.md#units``).
"""

from __future__ import annotations


import torch

from .fourier import fourier_method, pupil_factor_map
from .grid import Grid
from .lens import as_radial_path
from .phase import cis, path_turns, real_dtype

__all__ = ["fresnel", "fresnel_pupil_factor", "fresnel_path", "fresnel_cancels"]


def fresnel_path(radius2: torch.Tensor, distance: float) -> torch.Tensor:
    """The pupil-side quadratic path ``s / (2z)`` of Eq. 7, float64 metres."""
    return radius2.to(torch.float64) / (2.0 * distance)


def fresnel_pupil_factor(
    grid: Grid,
    wavelength_medium: torch.Tensor,
    distance: float,
    extra_path,
    dtype: torch.dtype,
    device=None,
    cancels: bool | None = None,
    work: dict | None = None,
) -> torch.Tensor:
    """``e^{jk s/(2z)} · e^{jk·extra_path(s)} · Δx²``; with a thin lens at z = f the two paths cancel exactly.

    ``extra_path``: a radial optical path (function of ``s``, metres) or ``None``. ``cancels``: the
    answer of :func:`fresnel_cancels` when the caller has it (default: found here). ``work``: buffers
    reused from call to call, as in :func:`~torchglare.optics.ochoa.ochoa_pupil_factor`.
    """
    extra_fn = as_radial_path(extra_path)
    lam = wavelength_medium.to(device=device, dtype=torch.float64)
    if (fresnel_cancels(grid, distance, extra_fn) if cancels is None else cancels):
        # a thin lens at z = f cancels Eq. 7's quadratic phase exactly: Fraunhofer, a constant factor
        return torch.full(lam.shape, grid.spacing**2, dtype=dtype, device=device)

    def factor(s: torch.Tensor) -> torch.Tensor:
        path = fresnel_path(s, distance) if extra_fn is None else fresnel_path(s, distance) + extra_fn(s)
        return cis(path_turns(path, lam), dtype) * grid.spacing**2

    return pupil_factor_map(grid, factor, lam, device, work)


def fresnel_cancels(grid: Grid, distance: float, extra_path) -> bool:
    """Whether ``extra_path`` cancels Eq. 7's quadratic path over ``grid`` (a thin lens at z = f): then the
    pupil factor is the constant ``Δx²`` (Fraunhofer). Evaluated on the CPU; 1e-21 m is 1e-12 of the
    shortest wavelength the entry points take (1 nm)."""
    extra_fn = as_radial_path(extra_path)
    reach = torch.arange(0.0, grid.width, grid.spacing / 2, dtype=torch.float64) ** 2
    line = fresnel_path(reach, distance) if extra_fn is None else fresnel_path(reach, distance) + extra_fn(reach)
    return float(line.abs().max()) < 1e-21


def _amplitude(wavelength_medium: torch.Tensor, distance: float, dtype: torch.dtype) -> torch.Tensor:
    """Eq. 7's ``1/(jλz)`` in the real dtype matching ``dtype``."""
    return -1j / (wavelength_medium * distance).to(real_dtype(dtype))


fresnel = fourier_method("fresnel", fresnel_pupil_factor, amplitude=_amplitude, doc="""Eq. 7: ``U = K·F[U e^{jk s/(2z)}](x_i/(λz))``, ``K = e^{jk ρ²/(2z)} / (jλz)`` (global ``e^{jkz}`` dropped).

    ``fresnel(field, grid, out, *, wavelength_medium, distance, extra_path=None, transform="czt", offset=0.0,
    algorithm="auto", fft_size=None, factor=None, cache=None)``, as :func:`~torchglare.optics.ochoa.ochoa`
    (:func:`~torchglare.optics.fourier.fourier_method`).

    Shape:
        ``field``: ``(..., N, N)``; output ``(..., M, M)``.
    """)
