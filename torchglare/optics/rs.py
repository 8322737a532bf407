"""Rayleigh–Sommerfeld diffraction by linear FFT convolution (Eq. 1–3), the reference method.

A low-level method kernel under :func:`~torchglare.optics.propagate`: it takes ``wavelength_medium``
(λ/n, metres, a float64 tensor with the trailing axes that broadcast against the field), not the
vacuum ``wavelength`` of the public entry points (``docs/conventions.md#units``).
"""

from __future__ import annotations

import math

import torch

from ..broadcast import broadcast_shapes
from .czt import next_fast_len
from .grid import Grid, radial_map
from .lens import as_radial_path
from .phase import apply, cis, complex_dtype, path_turns, real_dtype

__all__ = ["rayleigh_sommerfeld", "rs_kernel_spectrum", "rs_fft_size", "radial_phase"]


def radial_phase(grid: Grid, path_fn, wavelength_medium: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """``exp(jk·path(s))`` on the grid for a radial optical path ``path_fn(s)`` (e.g. a lens)."""
    lam = wavelength_medium.to(torch.float64)
    return grid.radial(lambda s: cis(path_turns(path_fn(s), lam), dtype), device=lam.device)


def rs_fft_size(grid: Grid, window: Grid) -> int:
    """FFT length of the linear convolution that yields ``window`` from ``grid`` (no wrap-around)."""
    return next_fast_len(grid.size + window.size - 1)


def rs_kernel_spectrum(
    grid: Grid,
    window: Grid,
    wavelength_medium: torch.Tensor,
    distance: float,
    dtype: torch.dtype,
    device=None,
) -> torch.Tensor:
    """FFT of the impulse response v of Eq. 2b, sampled at every pupil-to-window offset, times Δx².

    ``v = z/(2π) (1/r − jk) e^{jk(r − z)} / r²`` with ``r − z = s/(r + z)`` (global ``e^{jkz}``
    dropped). ``window`` must share the pupil grid's spacing; offsets run from
    ``-(N - 1 - N//2) - M//2`` to ``M - 1 - M//2 + N//2`` samples.

    Shape:
        ``(..., L, L)`` with ``L = rs_fft_size(grid, window)``.
    """
    n, m = grid.size, window.size
    dx = grid.spacing
    z = float(distance)
    lam = wavelength_medium.to(device=device, dtype=torch.float64)
    k = 2.0 * math.pi / lam
    rdt = real_dtype(dtype)
    c = z * dx * dx / (2.0 * math.pi)

    def kernel(s: torch.Tensor) -> torch.Tensor:
        r = torch.sqrt(s + z * z)
        amp = c / (r * r)
        shape = broadcast_shapes(lam.shape, s.shape)
        return torch.complex((amp / r).to(rdt).expand(shape), (-k * amp).to(rdt)) * cis(path_turns(s / (r + z), lam), dtype)

    t = torch.arange(-(n - 1 - grid.centre) - window.centre, m - window.centre + grid.centre, device=device)
    size = rs_fft_size(grid, window)
    return torch.fft.fft2(radial_map(t, t, dx, kernel), s=(size, size))


def rayleigh_sommerfeld(
    field: torch.Tensor,
    grid: Grid,
    window: Grid,
    *,
    wavelength_medium: torch.Tensor,
    distance: float,
    extra_path=None,
    kernel: torch.Tensor | None = None,
) -> torch.Tensor:
    """Eq. 3: ``U = u ⊛ v`` as a linear (zero-padded) FFT convolution, on ``window``.

    ``window`` is a block of the pupil lattice (same spacing, centred on the axis): the output
    sampling of the convolution equals its input sampling (Fig. 9b). Only the window is kept, so
    the FFTs are of length ``N + M - 1`` rather than ``2N``.

    Shape:
        ``field``: ``(..., N, N)``; output ``(..., M, M)``.
    """
    if kernel is None:
        kernel = rs_kernel_spectrum(grid, window, wavelength_medium, distance, complex_dtype(field), field.device)
    u = field
    extra_fn = as_radial_path(extra_path)
    if extra_fn is not None:
        u = apply(u, radial_phase(grid, extra_fn, wavelength_medium, complex_dtype(field)))
    size = kernel.shape[-1]
    conv = torch.fft.ifft2(torch.fft.fft2(u, s=(size, size)) * kernel)
    n, m = grid.size, window.size
    return conv[..., n - 1 : n - 1 + m, n - 1 : n - 1 + m]
