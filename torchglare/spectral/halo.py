"""Ensemble-mean glare profile: the pupil's Airy pattern plus each particle's diffraction halo.

For particles at random positions the cross terms of their fields average out, so the mean
irradiance is the sum of the pupil's Fraunhofer pattern and, by Babinet's principle, one Airy
halo per particle (amplitude ``(1 − t)``). The planner uses it to decide how far out a pattern can
be seen; the real PSF's speckle and needles fluctuate about it.
"""

from __future__ import annotations

import math

import torch

__all__ = ["mean_profile", "halo_fraction_beyond"]


def _airy(v: torch.Tensor) -> torch.Tensor:
    safe = torch.where(v == 0, torch.ones_like(v), v)
    return torch.where(v == 0, torch.ones_like(v), (2 * torch.special.bessel_j1(safe) / safe) ** 2)


_RING = torch.linspace(-0.5, 0.5, 9, dtype=torch.float64) * math.pi


_FIRST_ZERO = 3.8317
_BLOCK = 1 << 19  # float64 samples of one block's temporaries (4 MB): full-size ones were 0.7 million page faults


def _airy_mean(v: torch.Tensor) -> torch.Tensor:
    """(2J1(v)/v)² averaged over one ring period (π in v) beyond the core: the Airy pattern without
    its outer dark rings, → 4/(πv³) far out (the real patterns' rings are filled by the other
    particles and wavelengths); exact inside the first dark ring."""
    width = torch.clamp((v - _FIRST_ZERO) / math.pi, min=0.0, max=1.0)[..., None]
    return _airy(v[..., None] + _RING.to(v.device) * width).mean(-1)


def _particles(eye):
    if eye.particles is None:
        return torch.zeros(0, dtype=torch.float64), 0.0
    ps = eye.particle_set().touching(eye.pupil_radius)
    t = eye.particles.complex_transmission
    return ps.radii.to(torch.float64), abs(1 - t) ** 2


def mean_profile(eye, radii: torch.Tensor, wavelength: float) -> torch.Tensor:
    """Mean retinal irradiance per unit incident power, ``K(ρ)`` in 1/m², at distances ``radii`` (m).

    The Airy patterns are averaged over their ring period (no dark rings), so ``K`` is smooth and
    follows the annulus means of real PSFs (within a factor of 2 where speckle dominates; tested).
    ``∫ K dA ≈ 1``. Shape: like ``radii``.
    """
    rho = torch.as_tensor(radii, dtype=torch.float64)
    lam = wavelength / eye.refractive_index
    f, a = eye.focal_length, eye.pupil_radius
    k = 2 * math.pi / lam
    area = math.pi * a * a
    out = (area / (lam * f)) ** 2 * _airy_mean(k * a * rho / f) / area
    r, weight = _particles(eye)
    if r.numel():
        # sum over a radius histogram: the halos depend on each particle's radius only
        hist_r, counts = torch.unique(torch.round(r / 1e-8) * 1e-8, return_counts=True)
        amp = (math.pi * hist_r**2 / (lam * f)) ** 2 * counts.to(torch.float64)
        flat = rho.reshape(-1)
        halos = torch.empty_like(flat)
        step = max(1, _BLOCK // (hist_r.numel() * _RING.numel()))  # radii per block: its temporaries stay small
        for i in range(0, flat.numel(), step):
            v = k * hist_r[:, None] * flat[None, i : i + step] / f
            halos[i : i + step] = (amp[:, None] * _airy_mean(v)).sum(0)
        out = out + weight * halos.reshape(rho.shape) / area
    return out


def halo_fraction_beyond(eye, radius: float, wavelength: float) -> float:
    """Fraction of the incident light that the particle halos send beyond ``radius`` on the retina.

    Uses the encircled energy of an Airy pattern, ``1 − J0(v)² − J1(v)²``; a pupil grid whose
    Fourier field of view ends at ``radius`` folds this light back into the window.
    """
    r, weight = _particles(eye)
    if not r.numel():
        return 0.0
    lam = wavelength / eye.refractive_index
    v = 2 * math.pi / lam * r * radius / eye.focal_length
    beyond = torch.special.bessel_j0(v) ** 2 + torch.special.bessel_j1(v) ** 2
    return float(weight * (math.pi * r**2 * beyond).sum() / (math.pi * eye.pupil_radius**2))
