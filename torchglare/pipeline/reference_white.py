"""A reference white that keeps the brightest source's fall-off visible (Eq. 17's rW, chosen per scene).

Whatever is brighter than the reference white is one flat colour (Eq. 17). A white at the
background's level turns the whole glare pattern — and a uniform background itself — white; a
white far above it hides the scene. The rule: the brightest source's pattern is visible out to
``ρ_vis`` (where its ensemble-mean glare, ``peak_factor`` included, meets the background's
threshold: :meth:`GlarePlan.reach`; at most the picture's half-width); the white is set to the luminance at ``core_fraction·ρ_vis``,
``L_bg + G(core_fraction·ρ_vis)`` (:meth:`GlarePlan.glare`), so only the inner ``core_fraction`` of
the visible extent saturates and the fall-off beyond it is drawn in brightness steps. It is never
below the background rule (5× the adaptation luminance, or the background's 99th percentile), so
the scene itself does not clip, and dark scenes stay dark: their white is set by their lamps.

Where the glare of many or large lamps covers the whole picture, that radius is the frame's and
the rule alone would saturate wide discs; :func:`saturation_white` then raises the white to the
luminance (with glare) that only ``SATURATED_FRACTION`` of the pixels exceed.
"""

from __future__ import annotations

import math

import torch

__all__ = ["CORE_FRACTION", "SATURATED_FRACTION", "DARK_TARGET", "BLACK_FLOOR", "fall_off_white", "saturation_white",
           "background_target", "dark_black"]

CORE_FRACTION = 0.3
"""Fraction of the brightest source's visible glare radius that may saturate."""

SATURATED_FRACTION = 0.01
"""Largest fraction of the picture's pixels that the automatic white lets saturate."""


def fall_off_white(plan, source_pixels: float, background: float, floor: float, *, extent: float | None = None,
                   core_fraction: float = CORE_FRACTION) -> float:
    """The reference white (cd/m²) of the module docstring's rule.

    Args:
        plan: the :class:`~torchglare.spectral.GlarePlan` of the brightest source.
        source_pixels: how many pixels of that luminance the sources hold together.
        background: the luminance around the source, cd/m².
        floor: the background rule's white (the result is never lower).
        extent: how far the picture reaches from the source, metres (the visible radius is at most
            this: a pattern seen beyond the frame fades out within it).
        core_fraction: the fraction of the visible radius that may saturate, in (0, 1).
    """
    if not 0.0 < core_fraction < 1.0:
        raise ValueError(f"core_fraction must lie in (0, 1), got {core_fraction!r}")
    if plan is None or not plan.needs_psf:
        return float(floor)
    rho = plan.reach(source_pixels)
    if extent is not None:
        rho = min(rho, float(extent))
    if rho <= 0:
        return float(floor)
    return max(float(floor), float(background) + plan.glare(core_fraction * rho, source_pixels))


def saturation_white(luminance: torch.Tensor, fraction: float = SATURATED_FRACTION) -> float:
    """The luminance (cd/m²) that only ``fraction`` of the pixels of ``luminance`` (with glare) exceed.

    Shape: ``luminance`` any shape (all its elements count).
    """
    if not 0.0 < fraction < 1.0:
        raise ValueError(f"fraction must lie in (0, 1), got {fraction!r}")
    flat = luminance.detach().reshape(-1)
    if flat.numel() == 0:
        return 0.0
    k = max(1, min(flat.numel(), int(round((1.0 - fraction) * flat.numel()))))
    return float(flat.kthvalue(k).values)  # in the input's dtype: the same value as its float64 copy's


DARK_TARGET = ((0.1, 0.18), (10.0, 1.0))
"""``(adaptation cd/m², display value)`` ends of the background's largest displayed value (log-linear
between, constant beyond): a night scene's background is shown dark, a day scene's is left alone."""

BLACK_FLOOR = 0.02
"""The display value the scene's 1st-percentile pixel keeps: the automatic black never crushes the
darkest content to 0."""


def background_target(adaptation: float) -> float:
    """The largest display value of the median background pixel at ``adaptation`` (:data:`DARK_TARGET`)."""
    (l0, t0), (l1, t1) = DARK_TARGET
    if not adaptation > 0:
        return t0
    u = (math.log10(adaptation) - math.log10(l0)) / (math.log10(l1) - math.log10(l0))
    return t0 + (t1 - t0) * min(1.0, max(0.0, u))


def _bisect_decreasing(f, target: float, high: float, steps: int = 40) -> float:
    """The smallest ``x`` in ``[0, high]`` with ``f(x) ≤ target`` for ``f`` decreasing (``high`` if none)."""
    if f(0.0) <= target:
        return 0.0
    if f(high) > target:
        return high
    lo, hi = 0.0, high
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if f(mid) <= target else (mid, hi)
    return hi


def dark_black(respond, median_pixel, darkest_pixel, adaptation: float, ref_white: float) -> float:
    """The reference black (cd/m²) that shows a dark scene dark without crushing it.

    Eq. 17 counts brightness levels up from the reference black, and at night the threshold curves
    put only a few levels between darkness and the background, so with ``rB = 0`` a night road
    shows mid-grey (a 0.05 cd/m² background at 0.7 of white). The black is raised, from 0, until the
    median background pixel displays at most :func:`background_target` ``(adaptation)`` — but no
    further than where the scene's darkest pixel (its 1st percentile) would fall to
    :data:`BLACK_FLOOR`, and below the white. Day scenes (target 1) keep ``rB = 0``.

    Args:
        respond: ``respond(ref_black, pixel) -> float``, the display value (mean over RGB) of one
            pixel's stimulus with that reference black (the module's own response, its white fixed).
        median_pixel, darkest_pixel: the stimulus of the median and 1st-percentile background pixels,
            in the form ``respond`` takes.
        adaptation: the adaptation luminance, cd/m².
        ref_white: the reference white in use, cd/m² (the black stays below 0.99 of it).
    """
    target = background_target(adaptation)
    if target >= 1.0:
        return 0.0
    high = 0.99 * float(ref_white)
    ceiling = _bisect_decreasing(lambda b: respond(b, darkest_pixel), BLACK_FLOOR, high)
    return _bisect_decreasing(lambda b: respond(b, median_pixel), target, ceiling)
