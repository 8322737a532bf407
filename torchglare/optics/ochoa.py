"""Ochoa's approximation of the Rayleigh–Sommerfeld integral (Eq. 4).

A low-level method kernel under :func:`~torchglare.optics.propagate`: it takes ``wavelength_medium``
(λ/n, metres, a float64 tensor with the trailing axes that broadcast against the field), not the
vacuum ``wavelength`` of the public entry points (``docs/conventions.md#units``).
"""

from __future__ import annotations

import math

import torch

from ..broadcast import broadcast_shapes
from .fourier import fourier_method
from .grid import Grid
from .phase import real_dtype
from .pupil_factor import pupil_factor_method

__all__ = ["ochoa", "ochoa_pupil_factor", "ochoa_path"]


def ochoa_path(radius2: torch.Tensor, distance: float) -> torch.Tensor:
    """``r_n - z`` of Eq. 4b as ``s / (r_n + z)``, float64 metres (the global ``e^{jkz}`` is dropped)."""
    s = radius2.to(torch.float64)
    return s / (torch.sqrt(s + distance**2) + distance)


def _obliquity(s: torch.Tensor, lam: torch.Tensor, distance: float, grid: Grid, dtype: torch.dtype) -> torch.Tensor:
    """Eq. 4's ``z/(2π) (1/r_n − jk) / r_n² · Δx²`` at ``s`` (float64 m²) for ``lam`` = λ/n (float64 m)."""
    z = float(distance)
    rn = torch.sqrt(s + z * z)
    amp = (z * grid.spacing**2 / (2.0 * math.pi)) / (rn * rn)
    shape = broadcast_shapes(lam.shape, s.shape)
    rdt = real_dtype(dtype)
    return torch.complex((amp / rn).to(rdt).expand(shape), (-(2.0 * math.pi / lam) * amp).to(rdt))


ochoa_pupil_factor = pupil_factor_method("ochoa_pupil_factor", ochoa_path, amplitude=_obliquity, doc="""\
``z/(2π) (1/r_n − jk) e^{jk(r_n − z)} / r_n² · Δx²``, times ``e^{jk·extra_path(s)}`` (e.g. a lens).

    ``ochoa_pupil_factor(grid, wavelength_medium, distance, extra_path, dtype, device=None, *, cancels=None,
    work=None)`` (:func:`~torchglare.optics.pupil_factor.pupil_factor_method`): ``extra_path`` is a radial
    optical path, a function of ``s = x² + y²`` (float64, metres), or ``None``; the factor is evaluated on
    one quadrant of the grid and mirrored, in blocks of rows whose temporaries stay small. ``work``: a
    dict of buffers reused from call to call (see :func:`~torchglare.optics.grid.radial_map`).

    Shape:
        ``(..., N, N)`` complex ``dtype``, the leading shape that of ``wavelength_medium`` minus its
        two trailing singleton axes.
    """)


ochoa = fourier_method("ochoa", ochoa_pupil_factor, doc="""Eq. 4: ``U(x_i) = z/(2π) F[U (1/r_n − jk) e^{jkr_n} / r_n²](x_i/(λz))``, on the window ``out``.

    The global phase ``e^{jkz}`` is dropped, and the output-plane phase ``e^{jk ρ_i²/(2z)}`` that Eq. 4
    leaves out (it does not change |U|²) is applied, so the complex field agrees with ``rs`` and
    ``fresnel``. ``wavelength_medium`` (λ/n, metres, float64) broadcasts against the batch shape of
    ``field`` with two trailing singleton axes.

    ``ochoa(field, grid, out, *, wavelength_medium, distance, extra_path=None, transform="czt", offset=0.0,
    algorithm="auto", fft_size=None, factor=None, cache=None)``: ``extra_path`` a radial optical path added
    to the pupil's (a lens), ``factor`` the pupil factor when the caller holds it, ``cache`` the zoom-DFT
    matrices (:func:`~torchglare.optics.fourier.fourier_method`).

    Shape:
        ``field``: ``(..., N, N)``; output ``(..., M, M)``.
    """)
