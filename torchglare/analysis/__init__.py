"""Measures of glare patterns: the Eq. 20 radial profile and the needle measure, with plots.

These take any kernel or image (a PSF, a retinal stimulus, display values) and a centre, so the
same numbers describe the physics (``SpectralPSF.luminance``) and what a picture shows.
"""

from .needles import NeedleMeasure, needle_measure
from .plot import plot_needles, plot_radial_profile
from .profile import radial_profile
from .starburst import Starburst, starburst_measure

__all__ = ["radial_profile", "needle_measure", "NeedleMeasure", "plot_radial_profile", "plot_needles", "Starburst",
           "starburst_measure"]
