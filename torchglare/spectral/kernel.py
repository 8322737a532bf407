"""One source's PSF as an image kernel: the sampling of a kernel request and the kernel itself.

What ``torchglare psf`` writes, as library calls: :func:`kernel_sampling` chooses the pupil grid
and supersampling for a retinal window, :func:`psf_kernel` computes the energy-normalised kernel
(the fraction of the source's light per retinal pixel) of any channel and says how much light
falls outside the window.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import torch

from ..colorimetry import lms_to_rgb_matrix
from ..errors import ParameterError, SamplingWarning
from ..eye import Eye
from ..optics.grid import Grid
from ..optics.power import retinal_power
from ..optics.psf import psf
from ..optics.sampling import band_limited_supersample, fov_spacing, pupil_grid_size
from ..validation import choice
from .psf import spectral_psf

__all__ = ["KERNEL_CHANNELS", "PsfKernel", "kernel_sampling", "psf_kernel"]

KERNEL_CHANNELS = ("rgb", "lms", "rod", "luminance", "irradiance")
"""What :func:`psf_kernel` returns: linear sRGB of the cone kernels, L/M/S, the rod or the photopic
luminance kernel, or the plain irradiance averaged over the wavelengths."""

_FINEST_SPACING = 1e-6  # a pupil spacing that resolves the particles (radii 0.5–5 µm)


def kernel_sampling(eye: Eye, out: Grid, shortest_wavelength: float, *, method: str = "ochoa",
                    max_pupil_size: int = 4096, supersample: int | None = None,
                    max_supersample: int = 16) -> tuple[Grid, int]:
    """The pupil grid and supersampling of a kernel on window ``out`` (rules of :mod:`torchglare.optics.sampling`).

    * ``rs`` returns the retina on the pupil's lattice, so the pupil spacing is the pixel pitch;
    * Fourier methods: the field of view ``λ_m f/Δx`` holds the window 2.2 times, and Δx ≤ 1 µm
      resolves the particles;
    * the grid covers the pupil diameter + 2 %, at most ``max_pupil_size`` samples (``rs`` cannot be
      capped: :class:`~torchglare.errors.ParameterError`);
    * ``supersample`` (default): enough to integrate the band-limited irradiance exactly
      (:func:`~torchglare.optics.band_limited_supersample`), at most ``max_supersample``; where that
      caps the rule, a :class:`~torchglare.errors.SamplingWarning` says so (the pixels are then
      integrated from fewer sub-samples than the pattern's band needs).

    Returns:
        ``(grid, supersample)``.
    """
    lam_m = float(shortest_wavelength) / eye.refractive_index
    a, f = eye.pupil_radius, eye.focal_length
    dx = out.spacing if method == "rs" else min(fov_spacing(lam_m, f, out.width, 2.2), _FINEST_SPACING)
    size = pupil_grid_size(a, dx, margin=1.02, spare=2)
    if size > max_pupil_size:
        if method == "rs":
            raise ParameterError(f"the rs method needs a {size}² pupil grid at a {out.spacing:g} m pitch; "
                                 f"raise the pupil size limit to {size} or use a coarser pitch")
        size = max_pupil_size
    grid = Grid(size, max(size * dx, 2 * a * 1.02))
    if supersample is None:
        need = band_limited_supersample(out.spacing, a, lam_m, f)
        if need > max_supersample:
            warnings.warn(f"the {out.spacing * 1e6:.3g} µm pixels need {need}² sub-samples to integrate the "
                          f"irradiance's band exactly; capped at max_supersample = {max_supersample} (pass "
                          f"supersample={need}, or a finer pitch, for the exact pixel integral)", SamplingWarning,
                          stacklevel=2)
        supersample = min(max_supersample, need)
    return grid, supersample


@dataclass(frozen=True)
class PsfKernel:
    """A kernel of :func:`psf_kernel`: ``kernel`` ``(C, M, M)`` float64 (C = 3 for ``rgb``/``lms``,
    else 1), the largest fraction of the light ``outside`` the window, and how it was sampled."""

    kernel: torch.Tensor
    outside: float
    grid: Grid
    supersample: int
    wavelengths: np.ndarray


def psf_kernel(eye: Eye, out: Grid, wavelengths, *, channels: str = "rgb", spectrum="D65", method: str = "ochoa",
               supersample: int | None = None, max_pupil_size: int = 4096, cache=True) -> PsfKernel:
    """The energy-normalised kernel of one source seen by ``eye`` on window ``out``.

    ``channels`` is one of :data:`KERNEL_CHANNELS`; all but ``irradiance`` come from
    :func:`~torchglare.spectral.spectral_psf` (weighted by ``spectrum``). ``irradiance`` is the
    plain PSF of each wavelength divided by the light the method carries onto the whole retinal
    plane (:func:`~torchglare.optics.retinal_power`), averaged over the wavelengths (for
    monochromatic PSFs). Sampling by :func:`kernel_sampling`.

    Shape:
        ``kernel``: ``(3, M, M)`` for ``rgb`` and ``lms``, ``(1, M, M)`` otherwise.
    """
    choice(channels, "channels", KERNEL_CHANNELS)
    wl = np.asarray(wavelengths, dtype=np.float64).reshape(-1)
    grid, s = kernel_sampling(eye, out, float(wl.min()), method=method, max_pupil_size=max_pupil_size,
                              supersample=supersample)
    if channels == "irradiance":
        mask = eye.aperture(grid)
        lam = torch.as_tensor(wl, dtype=torch.float64)
        irr = psf(mask, grid, out, wavelength=lam, focal_length=eye.focal_length, refractive_index=eye.refractive_index,
                  method=method, supersample=s, check_sampling="ignore")
        power = retinal_power(mask, grid, wavelength=lam, distance=eye.focal_length,
                              refractive_index=eye.refractive_index, method=method)
        kernel = (irr.to(torch.float64) * out.spacing**2 / power[:, None, None]).mean(0, keepdim=True)
        return PsfKernel(kernel, 1.0 - float(kernel.sum()), grid, s, wl)
    result = spectral_psf(eye, grid, out=out, wavelengths=wl, spectrum=spectrum, method=method, supersample=s,
                          check_sampling="ignore", cache=cache)
    if channels == "rgb":
        kernel = torch.einsum("rc,chw->rhw", torch.as_tensor(lms_to_rgb_matrix(), dtype=torch.float64),
                              result.lms.to(torch.float64))
    else:
        kernel = {"lms": result.lms, "rod": result.rod, "luminance": result.luminance}[channels].to(torch.float64)
    return PsfKernel(kernel, float(result.outside.max()), grid, s, wl)
