"""Fresnel diffraction (Eq. 7).

A low-level method kernel under :func:`~torchglare.optics.propagate`: it takes ``wavelength_medium``
(λ/n, metres, a float64 tensor with the trailing axes that broadcast against the field), not the
vacuum ``wavelength`` of the public entry points (``docs/conventions.md#units``).
"""

from __future__ import annotations

import torch

from .fourier import fourier_method
from .grid import Grid
from .phase import real_dtype
from .pupil_factor import paths_cancel, pupil_factor_method

__all__ = ["fresnel", "fresnel_pupil_factor", "fresnel_path", "fresnel_cancels"]


def fresnel_path(radius2: torch.Tensor, distance: float) -> torch.Tensor:
    """The pupil-side quadratic path ``s / (2z)`` of Eq. 7, float64 metres."""
    return radius2.to(torch.float64) / (2.0 * distance)


fresnel_pupil_factor = pupil_factor_method("fresnel_pupil_factor", fresnel_path, doc="""\
``e^{jk s/(2z)} · e^{jk·extra_path(s)} · Δx²``; with a thin lens at z = f the two paths cancel exactly.

    ``fresnel_pupil_factor(grid, wavelength_medium, distance, extra_path, dtype, device=None, *, cancels=None,
    work=None)`` (:func:`~torchglare.optics.pupil_factor.pupil_factor_method`): ``extra_path`` a radial
    optical path (function of ``s``, metres) or ``None``; ``cancels`` the answer of :func:`fresnel_cancels`
    when the caller has it (default: found here), and then the factor is the constant ``Δx²`` of the
    shape of ``wavelength_medium`` (Fraunhofer); ``work``: buffers reused from call to call, as in
    :func:`~torchglare.optics.ochoa.ochoa_pupil_factor`.
    """)


def fresnel_cancels(grid: Grid, distance: float, extra_path) -> bool:
    """Whether ``extra_path`` cancels Eq. 7's quadratic path over ``grid`` (a thin lens at z = f): then the
    pupil factor is the constant ``Δx²`` (Fraunhofer); see :func:`~torchglare.optics.pupil_factor.paths_cancel`."""
    return paths_cancel(fresnel_path, grid, distance, extra_path)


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
