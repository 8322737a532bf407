"""Spectral data shared by the spectral PSF (Eq. 13–14) and the response stage (Eq. 17–18).

Everything here comes from colour-science's tables; nothing is typed in by hand.

**The LMS basis.** Cone stimulus is kept per channel (Eq. 17 indexes L, M, S) in
*luminance-equivalent* units: the Stockman & Sharpe (2000) 2° cone fundamentals, each scaled so
that the D65 white gives ``L = M = S = Y`` (its photopic luminance, CIE 1924 V(λ), K_m = 683 lm/W).
A grey of Y cd/m² therefore has L = M = S = Y cd/m², the TVI curves of Eq. 8 apply to each channel
as they do to luminance, and the LMS → RGB matrix maps the white to equal RGB.

**Scotopic stimulus** is the CIE 1951 V′(λ) with K′_m = 1700 lm/W (Eq. 14), in scotopic cd/m².

**From linear RGB.** For images given as linear RGB in cd/m² (the luminance of a pixel is its Y),
the 3×3 maps are derived from spectra: the XYZ → LMS matrix is the least-squares fit of the scaled
cone fundamentals by the CIE 1931 colour-matching functions (380–780 nm, 1 nm; residual 2.4 % RMS for L and M,
13 % for S, where CIE 1931's blue is known to be off), rows rescaled so that XYZ(D65) maps exactly
to equal LMS; the RGB → scotopic weights are the non-negative least-squares
fit of (K′_m / K_m)·V′(λ) by the colourspace's colour-matching functions, rescaled so that its
white gets D65's scotopic/photopic ratio (2.46). Both use the colourspace's own RGB → XYZ matrix
from colour-science.
"""

from __future__ import annotations

import importlib
import sys
import warnings

import numpy as np

from .errors import ParameterError

# colour-science's package imports colour.plotting, hence matplotlib (about 1 s on 2 cores), which
# torchglare never uses. While it is imported here, matplotlib (and what colour.plotting mocks in its
# place) cannot be imported; afterwards the mocks and colour.plotting are dropped, and
# ``colour.plotting`` is imported afresh, with the real matplotlib, the first time someone uses it.
_PLOTTING = ("matplotlib", "mpl_toolkits", "cycler")
_NOTICE = '"Matplotlib" related API features are not available'


class _NoPlotting:
    """A meta-path finder that refuses matplotlib (as if it were not installed)."""

    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in _PLOTTING:
            raise ImportError(f"{name} is not imported while torchglare imports colour-science")
        return None


def _plotting_on_demand(inner) -> None:
    """Forget colour.plotting (built on mocks) and import it again when it is first asked for."""
    for name in [n for n in sys.modules if n == "colour.plotting" or n.startswith("colour.plotting.")]:
        del sys.modules[name]
    inner.__dict__.pop("plotting", None)
    previous = inner.__dict__.get("__getattr__")

    def __getattr__(name: str):
        if name == "plotting":
            return importlib.import_module("colour.plotting")
        if previous is not None:
            return previous(name)
        raise AttributeError(f"module 'colour' has no attribute {name!r}")

    inner.__getattr__ = __getattr__


def _import_colour():
    """colour-science, imported quietly and, unless matplotlib is already loaded, without it."""
    if "colour" in sys.modules:
        return sys.modules["colour"]
    block = "matplotlib" not in sys.modules
    finder = _NoPlotting()
    with warnings.catch_warnings():
        # the notice colour prints when matplotlib is absent (or blocked here): torchglare needs none of its
        # plots, and it would be printed once per DataLoader worker
        warnings.filterwarnings("ignore", message=_NOTICE, module=r"colour(\.|$)")
        if block:
            sys.meta_path.insert(0, finder)
        try:
            import colour
        finally:
            if block:
                sys.meta_path.remove(finder)
                from unittest.mock import MagicMock

                for name in [n for n, m in sys.modules.items() if n.split(".")[0] in _PLOTTING and isinstance(m, MagicMock)]:
                    del sys.modules[name]
    if block:
        _plotting_on_demand(getattr(colour, "_module", colour))  # colour's ModuleAPI wraps the module
    return colour


colour = _import_colour()

__all__ = [
    "K_M",
    "K_M_SCOTOPIC",
    "CHANNELS",
    "cone_fundamentals",
    "photopic_efficiency",
    "scotopic_efficiency",
    "luminous_weights",
    "xyz_to_lms_matrix",
    "rgb_to_lms_matrix",
    "lms_to_rgb_matrix",
    "rgb_to_scotopic_weights",
]

K_M: float = float(colour.constants.CONSTANT_K_M)
"""Maximum photopic luminous efficacy, lm/W."""
K_M_SCOTOPIC: float = float(colour.constants.CONSTANT_KP_M)
"""Maximum scotopic luminous efficacy, lm/W."""
CHANNELS = ("L", "M", "S", "rod")

_CONES = "Stockman & Sharpe 2 Degree Cone Fundamentals"
_PHOTOPIC = "CIE 1924 Photopic Standard Observer"
_SCOTOPIC = "CIE 1951 Scotopic Standard Observer"
_XYZ = "CIE 1931 2 Degree Standard Observer"
_WHITE = "D65"
_FIT = np.arange(380.0, 781.0, 1.0)  # nm, the range every table here covers


def _sample(table, wavelengths_nm: np.ndarray) -> np.ndarray:
    """Values of a colour-science (multi-)spectral distribution at wavelengths (nm), 0 outside its domain."""
    wl = np.asarray(wavelengths_nm, dtype=np.float64)
    lo, hi = table.shape.start, table.shape.end
    out = np.zeros(wl.shape + ((table.values.shape[1],) if table.values.ndim == 2 else ()))
    inside = (wl >= lo) & (wl <= hi)
    if inside.any():
        out[inside] = np.asarray(table[wl[inside]], dtype=np.float64)
    return out


def _nm(wavelengths) -> np.ndarray:
    wl = np.atleast_1d(np.asarray(wavelengths, dtype=np.float64))
    if not np.all(np.isfinite(wl)) or np.any(wl <= 0):
        raise ParameterError("wavelengths must be positive and finite (metres)")
    return wl * 1e9


def _cone_scale() -> np.ndarray:
    """Per-cone factors that make D65 give L = M = S = Y."""
    d65 = _sample(colour.SDS_ILLUMINANTS[_WHITE], _FIT)
    v = _sample(colour.SDS_LEFS[_PHOTOPIC], _FIT)
    lms = _sample(colour.MSDS_CMFS[_CONES], _FIT)
    return (v @ d65) / (lms.T @ d65)


def cone_fundamentals(wavelengths) -> np.ndarray:
    """Scaled L, M, S cone fundamentals at ``wavelengths`` (metres): ``(3, K)`` float64, dimensionless."""
    lms = _sample(colour.MSDS_CMFS[_CONES], _nm(wavelengths))
    return (lms * _cone_scale()).T


def photopic_efficiency(wavelengths) -> np.ndarray:
    """CIE 1924 V(λ) at ``wavelengths`` (metres): ``(K,)`` float64."""
    return _sample(colour.SDS_LEFS[_PHOTOPIC], _nm(wavelengths))


def scotopic_efficiency(wavelengths) -> np.ndarray:
    """CIE 1951 V′(λ) at ``wavelengths`` (metres): ``(K,)`` float64."""
    return _sample(colour.SDS_LEFS[_SCOTOPIC], _nm(wavelengths))


def luminous_weights(wavelengths) -> np.ndarray:
    """Factors (lm/W) turning spectral radiance into L, M, S and rod stimulus, Eq. 13–14.

    Row c holds ``K_M·l̄(λ)``, ``K_M·m̄(λ)``, ``K_M·s̄(λ)`` and ``K′_M·V′(λ)``: summing
    ``weights[c] * L_e(λ) * Δλ`` gives channel c in cd/m² (luminance-equivalent for the cones).

    Shape:
        ``(4, K)`` for ``K`` wavelengths.
    """
    cones = cone_fundamentals(wavelengths) * K_M
    rods = scotopic_efficiency(wavelengths)[None] * K_M_SCOTOPIC
    return np.concatenate([cones, rods], axis=0)


def _cmfs_fit(targets: np.ndarray) -> np.ndarray:
    """Least-squares weights w with ``w @ xyz̄(λ) ≈ targets(λ)`` over 380–780 nm."""
    xyz = _sample(colour.MSDS_CMFS[_XYZ], _FIT)  # (K, 3)
    w, *_ = np.linalg.lstsq(xyz, targets.T, rcond=None)
    return w.T


def xyz_to_lms_matrix() -> np.ndarray:
    """3×3 matrix from CIE 1931 XYZ (Y in cd/m²) to the LMS basis of this module."""
    m = _cmfs_fit(cone_fundamentals(_FIT * 1e-9))
    xyz = _sample(colour.MSDS_CMFS[_XYZ], _FIT)
    white = xyz.T @ _sample(colour.SDS_ILLUMINANTS[_WHITE], _FIT)
    return m * (white[1] / (m @ white))[:, None]


def _rgb_to_xyz(colourspace: str) -> np.ndarray:
    try:
        space = colour.RGB_COLOURSPACES[colourspace]
    except KeyError:
        raise ParameterError(f"colourspace {colourspace!r} is not one of colour-science's RGB colourspaces") from None
    return np.asarray(space.matrix_RGB_to_XYZ, dtype=np.float64)


def rgb_to_lms_matrix(colourspace: str = "sRGB") -> np.ndarray:
    """3×3 matrix from linear RGB (luminance in cd/m²) to LMS.

    Rows are rescaled so that the colourspace's white (1, 1, 1) maps exactly to (1, 1, 1) (the
    colourspace's own white point differs from the D65 spectrum in the fifth digit).
    """
    m = xyz_to_lms_matrix() @ _rgb_to_xyz(colourspace)
    return m / m.sum(axis=1, keepdims=True)


def lms_to_rgb_matrix(colourspace: str = "sRGB") -> np.ndarray:
    """Eq. 18's M_RGB^LMS: inverse of :func:`rgb_to_lms_matrix`; equal LMS maps to equal RGB."""
    return np.linalg.inv(rgb_to_lms_matrix(colourspace))


def rgb_to_scotopic_weights(colourspace: str = "sRGB") -> np.ndarray:
    """Weights ``w`` (3,) with scotopic luminance ≈ ``w · RGB`` for linear RGB in photopic cd/m².

    The non-negative least-squares fit of (K′_m/K_m)·V′(λ) by the colourspace's colour-matching
    functions (the CIE 1931 functions through the inverse of its RGB → XYZ matrix), rescaled so
    that the white (1, 1, 1) gets the scotopic/photopic ratio of the D65 spectrum exactly (2.46).
    Non-negative, so no colour gets a negative rod stimulus.
    """
    m = _rgb_to_xyz(colourspace)
    rgb_bar = np.linalg.solve(m, _sample(colour.MSDS_CMFS[_XYZ], _FIT).T)  # (3, K)
    target = (K_M_SCOTOPIC / K_M) * scotopic_efficiency(_FIT * 1e-9)
    best, best_err = np.zeros(3), np.inf
    for mask in range(1, 8):  # non-negative least squares by enumerating the active sets
        idx = [i for i in range(3) if mask >> i & 1]
        w, *_ = np.linalg.lstsq(rgb_bar[idx].T, target, rcond=None)
        if np.all(w >= 0):
            full = np.zeros(3)
            full[idx] = w
            err = float(np.sum((full @ rgb_bar - target) ** 2))
            if err < best_err:
                best, best_err = full, err
    d65 = _sample(colour.SDS_ILLUMINANTS[_WHITE], _FIT)
    ratio = (K_M_SCOTOPIC * scotopic_efficiency(_FIT * 1e-9) @ d65) / (K_M * photopic_efficiency(_FIT * 1e-9) @ d65)
    return best * (ratio / best.sum())
