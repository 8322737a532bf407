"""Response stage (Sec. 3.3, 4.3, 4.4): retinal stimulus → brightness → display.

* :func:`tvi` — thresholds of Eq. 8 (cones) and Eq. 9 (rods);
* :func:`brightness_levels` — the exact levels of Eq. 15; :func:`brightness` — their inverse;
* :func:`combined_brightness` — Eq. 16; :func:`display` — Eq. 17; :func:`lms_to_rgb` — Eq. 18;
* :func:`rgb_to_stimulus` — cone and rod stimulus of a linear-RGB HDR image;
* :func:`glare_response` — all of it (Eq. 16–18 and the display encoding); :class:`GlareResponse`
  — its ``nn.Module`` twin. :data:`DEFAULT_ENCODING` is the one default display encoding;
* :func:`response_constants` — the numbers of Eq. 15–18 as a dict (for the viewer's shader).
"""

from .brightness import BRIGHTNESS_FITS, BrightnessFit, brightness
from .colour import lms_to_rgb, mix_channels
from .constants import SRGB_CURVE, response_constants
from .combine import combined_brightness
from .display import display
from .levels import brightness_levels
from .module import DEFAULT_ENCODING, ENCODINGS, GlareResponse, glare_response, resolve_encoding
from .stimulus import RgbToStimulus, rgb_to_stimulus, stimulus_matrix
from .tvi import TVI_CURVES, TviCurve, tvi

__all__ = [
    "BRIGHTNESS_FITS",
    "BrightnessFit",
    "DEFAULT_ENCODING",
    "ENCODINGS",
    "resolve_encoding",
    "GlareResponse",
    "RgbToStimulus",
    "SRGB_CURVE",
    "TVI_CURVES",
    "TviCurve",
    "brightness",
    "brightness_levels",
    "combined_brightness",
    "display",
    "glare_response",
    "lms_to_rgb",
    "mix_channels",
    "response_constants",
    "rgb_to_stimulus",
    "stimulus_matrix",
    "tvi",
]
