"""Pupil radius: the valid range and the light-adapted pupil size from the adapting luminance.

The paper (Sec. 3.1, after Pamplona et al. 2009) takes pupil diameters of 1.5–8 mm, i.e. radii of
0.75–4 mm. The size as a function of the adapting luminance follows one of two published formulas:

* ``"watson_yellott"`` (default) — the unified formula of A. B. Watson and J. I. Yellott, "A unified
  formula for light-adapted pupil size", *Journal of Vision* 12(10):12, 2012, doi:10.1167/12.10.12
  (their Eq. 21, built on the Stanley & Davies 1995 formula ``D_SD``): with the effective corneal
  flux density ``F = L·a·M(e)`` (``L`` in cd/m², ``a`` the adapting field's area in deg², and the
  monocular factor ``M(1) = 0.1``, ``M(2) = 1`` for ``e`` adapted eyes)::

      D_SD(F) = 7.75 − 5.75·(F/846)^0.41 / ((F/846)^0.41 + 2)           [mm]
      D_U     = D_SD(F) + (y − y0)·(0.02132 − 0.009562·D_SD(F)),   y0 = 28.58 years

  valid for ages ``y`` of 20–83 years. At the default age ``y = y0`` the age term vanishes.
* ``"barten"`` — P. G. J. Barten, *Contrast sensitivity of the human eye and its effects on image
  quality*, SPIE Press, 1999 (as reviewed by Watson & Yellott 2012; the same formula as
  ``colour.contrast.pupil_diameter_Barten1999``)::

      D_B = 5 − 3·tanh(0.4·log10(L·a / 40²))                            [mm]

Both are evaluated in a form that is finite, with a finite gradient, at ``L = 0`` (written as
rational functions of a power of ``L``; at exactly 0 the gradient is 0, the limit of a clamp at the
smallest normal number) and at very large ``L``.

Moon & Spencer (1944), which Pamplona et al. (2009) use, is not offered: the published conversions
of it to cd/m² disagree on its luminance offset (0, +1 or −0.5 log units in three common sources),
so it cannot be cited exactly.
"""

from __future__ import annotations

import math
import numbers

import torch

from ..errors import ParameterError
from ..twins import same_parameters
from ..validation import is_real

__all__ = [
    "MIN_PUPIL_RADIUS",
    "MAX_PUPIL_RADIUS",
    "PUPIL_MODELS",
    "check_pupil_radius",
    "pupil_diameter",
    "pupil_radius",
]

MIN_PUPIL_RADIUS = 0.75e-3
"""Smallest pupil radius accepted, metres (1.5 mm diameter; paper Sec. 3.1)."""
MAX_PUPIL_RADIUS = 4e-3
"""Largest pupil radius accepted, metres (8 mm diameter; paper Sec. 3.1)."""

PUPIL_MODELS = ("watson_yellott", "barten")

_WY_REFERENCE_AGE = 28.58  # mean age of Stanley & Davies' observers (Watson & Yellott 2012)
_WY_AGE_RANGE = (20.0, 83.0)
_BARTEN_EXPONENT = 0.8 / math.log(10.0)  # tanh(0.4·log10 y) = (y^p − 1)/(y^p + 1) with p = 0.8/ln 10


def check_pupil_radius(radius: float, name: str = "pupil_radius") -> float:
    """Return ``radius`` as a float after checking it lies in 0.75–4 mm (paper Sec. 3.1).

    Values within a relative 1e-6 of a bound (float32 round-off of a clipped value) are accepted
    and returned unchanged.

    Raises:
        ValueError: naming ``name`` when the radius is not a finite number in [0.75e-3, 4e-3] m.
    """
    if not is_real(radius) or not math.isfinite(radius):
        raise ParameterError(f"{name} must be a finite length in metres in [{MIN_PUPIL_RADIUS:g}, {MAX_PUPIL_RADIUS:g}], got {radius!r}")
    r = float(radius)
    if not (MIN_PUPIL_RADIUS * (1 - 1e-6) <= r <= MAX_PUPIL_RADIUS * (1 + 1e-6)):
        raise ParameterError(
            f"{name} must lie in [{MIN_PUPIL_RADIUS:g}, {MAX_PUPIL_RADIUS:g}] m (pupil diameters of 1.5–8 mm, "
            f"paper Sec. 3.1), got {r:g} m"
        )
    return r


def pupil_diameter(
    luminance,
    *,
    model: str = "watson_yellott",
    field_diameter_deg: float = 60.0,
    age: float = _WY_REFERENCE_AGE,
    eyes: int = 2,
) -> torch.Tensor:
    """Light-adapted pupil diameter in metres from the adapting luminance (published formula, unclipped).

    Args:
        luminance: adapting luminance in cd/m², ``>= 0`` and finite; a tensor (any shape) or a number.
        model: ``"watson_yellott"`` (unified formula, Watson & Yellott 2012) or ``"barten"``
            (Barten 1999); see the module docstring for the formulas.
        field_diameter_deg: angular diameter of the (circular) adapting field in degrees, in
            (0, 180]; its area ``π·(d/2)²`` deg² enters both formulas.
        age: observer's age in years, 20–83 (``"watson_yellott"`` only; the default 28.58 is the
            formula's reference age, where the age term vanishes).
        eyes: number of adapted eyes, 1 or 2 (``"watson_yellott"`` only).

    Returns:
        Diameter in metres, same shape as ``luminance``; float64 for Python numbers, else the
        input's floating dtype and device. Differentiable in ``luminance``.
    """
    lum = _as_luminance(luminance)
    area = _field_area(field_diameter_deg)
    if model == "watson_yellott":
        age = _check_age(age)
        if isinstance(eyes, bool) or eyes not in (1, 2):
            raise ParameterError(f"eyes must be 1 or 2 (number of adapted eyes), got {eyes!r}")
        flux = lum * (area * (0.1 if eyes == 1 else 1.0) / 846.0)
        w = _safe_pow(flux, 0.41)
        d_sd = 7.75 - 5.75 * w / (w + 2.0)
        d_mm = d_sd + (age - _WY_REFERENCE_AGE) * (0.02132 - 0.009562 * d_sd)
    elif model == "barten":
        w = _safe_pow(lum * (area / 40.0**2), _BARTEN_EXPONENT)
        d_mm = 2.0 + 6.0 / (w + 1.0)  # = 5 − 3·tanh(0.4·log10(L·a/40²))
    else:
        raise ParameterError(f"model must be one of {PUPIL_MODELS}, got {model!r}")
    return d_mm * 1e-3


@same_parameters(pupil_diameter)
def pupil_radius(*args, **kwargs) -> torch.Tensor:
    """Pupil radius in metres for an adapting luminance, clipped to 0.75–4 mm (paper Sec. 3.1).

    Half of :func:`pupil_diameter` (same arguments), clamped to
    [:data:`MIN_PUPIL_RADIUS`, :data:`MAX_PUPIL_RADIUS`]; the gradient is zero where the clamp
    binds (e.g. young observers in the dark with ``"watson_yellott"``).

    Example:
        >>> r = pupil_radius(1.0)  # 1 cd/m², 60° binocular field, reference age
        >>> round(float(r) * 1e3, 3)
        2.58
    """
    return (pupil_diameter(*args, **kwargs) / 2).clamp(MIN_PUPIL_RADIUS, MAX_PUPIL_RADIUS)


def _as_luminance(luminance) -> torch.Tensor:
    if isinstance(luminance, torch.Tensor):
        if luminance.is_complex():
            raise ParameterError("luminance must be real")
        lum = luminance if luminance.is_floating_point() else luminance.to(torch.float64)
    elif isinstance(luminance, numbers.Real) and not isinstance(luminance, bool):
        lum = torch.tensor(float(luminance), dtype=torch.float64)
    else:
        raise ParameterError(f"luminance must be a real tensor or number in cd/m², got {type(luminance).__name__}")
    if not torch.compiler.is_compiling():
        bad = ~(torch.isfinite(lum) & (lum >= 0))
        if bool(bad.any()):
            raise ParameterError(f"luminance must be finite and >= 0 cd/m², got {lum[bad].flatten()[0].item()!r}")
    return lum


def _safe_pow(x: torch.Tensor, p: float) -> torch.Tensor:
    """``x**p`` for ``0 < p < 1`` with a finite gradient at ``x = 0`` (zero there)."""
    return x.clamp_min(torch.finfo(x.dtype).tiny) ** p


def _field_area(field_diameter_deg) -> float:
    if not is_real(field_diameter_deg):
        raise ParameterError(f"field_diameter_deg must be a number of degrees in (0, 180], got {field_diameter_deg!r}")
    d = float(field_diameter_deg)
    if not (0 < d <= 180):
        raise ParameterError(f"field_diameter_deg must lie in (0, 180] degrees, got {d!r}")
    return math.pi * (d / 2) ** 2


def _check_age(age) -> float:
    if not is_real(age) or not math.isfinite(age):
        raise ParameterError(f"age must be a number of years in [20, 83], got {age!r}")
    lo, hi = _WY_AGE_RANGE
    if not (lo <= float(age) <= hi):
        raise ParameterError(f"age must lie in [{lo:g}, {hi:g}] years (range of the Watson & Yellott formula), got {age!r}")
    return float(age)
