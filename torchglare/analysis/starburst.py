"""What a picture shows of one source's glare: its saturated core, where it fades into the
background, and the needles between (the README's depiction goals).

On display values (any encoding, in [0, 1]) about a source's centre:

* the **saturated radius** is the largest radius whose ring mean is at least ``1 − 0.5/255`` (a flat
  white disc);
* the **fade radius** is the largest radius whose ring mean exceeds the background by ``fade``
  (default 0.01 of the display range, about 2.5 codes of 8 bits): where the glare fades into it;
* the **needles** are the :func:`~torchglare.analysis.needle_measure` over the annulus from
  ``1.5×`` the saturated radius to ``0.8×`` the fade radius, of the display values themselves
  (``contrast``) and of the glare above the background (``glare_contrast``: the values minus the
  background, so a bright background's pedestal does not hide the needles' share of the glare).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .needles import needle_measure
from .profile import radial_profile

__all__ = ["Starburst", "starburst_measure"]

_SATURATED = 1.0 - 0.5 / 255


@dataclass(frozen=True)
class Starburst:
    """The measures of :func:`starburst_measure` (radii in pixels, values in display units).

    Attributes:
        background: the display value of the background.
        saturated_radius: radius of the flat white core (0 when nothing saturates).
        fade_radius: where the glare fades into the background.
        contrast, coherence: needle measure of the display values over the annulus (annulus means).
        glare_contrast: needle contrast of the display values minus the background.
        annulus: ``(r_min, r_max)`` measured.
    """

    background: float
    saturated_radius: float
    fade_radius: float
    contrast: float
    coherence: float
    glare_contrast: float
    annulus: tuple[float, float]

    @property
    def saturated_fraction(self) -> float:
        """Saturated radius over fade radius (the goal: at most 0.3)."""
        return self.saturated_radius / self.fade_radius if self.fade_radius > 0 else float("inf")


def starburst_measure(display: torch.Tensor, centre: tuple[float, float], *, background: float | None = None,
                      fade: float = 0.01) -> Starburst:
    """Saturated core, fade radius and needles of the glare about ``centre`` (see the module docstring).

    Args:
        display: ``(H, W)`` or ``(C, H, W)`` display values in [0, 1] (channels are averaged).
        centre: ``(row, column)`` of the source.
        background: the background's display value (default: the image's median).
        fade: display step above the background where the glare counts as faded.

    Raises:
        ValueError: if the glare never rises ``fade`` above the background, or the annulus is empty.
    """
    g = display.detach().to(torch.float64)
    if g.ndim == 3:
        g = g.mean(0)
    if g.ndim != 2:
        raise ValueError(f"display must have shape (H, W) or (C, H, W), got {tuple(display.shape)}")
    bg = float(g.median()) if background is None else float(background)
    r, p = radial_profile(g, 1.0, centre=centre, log=False)
    sat = float(r[p >= _SATURATED].max()) if bool((p >= _SATURATED).any()) else 0.0
    above = p > bg + fade
    if not bool(above.any()):
        raise ValueError(f"the glare never rises {fade} above the background {bg:.3g}: nothing to measure")
    fade_radius = float(r[above].max())
    lo, hi = max(1.5 * sat, 3.0), 0.8 * fade_radius
    if not hi > lo * 1.1:
        raise ValueError(f"the annulus {lo:.1f}–{hi:.1f} px between the saturated core and the fade is empty")
    m = needle_measure(g, lo, hi, centre=centre)
    mg = needle_measure((g - bg).clamp_min(0.0), lo, hi, centre=centre)
    return Starburst(bg, sat, fade_radius, float(m.mean_contrast), float(m.mean_coherence), float(mg.mean_contrast),
                     (lo, hi))
