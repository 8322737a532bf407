"""What the viewer shows: one HDR image, its settings, and the cone and rod stimulus with glare.

The settings are those of ``torchglare render`` (the names of its options), so that the JSON
of :meth:`ViewerState.settings` is what ``torchglare render --settings FILE`` reads back
(:func:`apply_settings`). Scene settings (eye, spectrum, caps, exposure) need a new stimulus,
computed in torch by :class:`~torchglare.Glare` and kept per setting (a return is instant);
response settings (references, sensitivities, encoding) only change the shader's uniforms, and
:meth:`ViewerState.display` evaluates the same Eq. 15–18 with :class:`~torchglare.response.GlareResponse`.
"""

from __future__ import annotations

import json
import math
import threading
from dataclasses import dataclass
from pathlib import Path

import torch

from ..errors import ParameterError
from ..response import DEFAULT_ENCODING

__all__ = ["ViewerState", "Stimulus", "RESPONSE_SETTINGS", "SCENE_SETTINGS", "apply_settings", "read_settings"]

RESPONSE_SETTINGS = {"ref_white": 100.0, "ref_black": 0.0, "k_cone": 1.0, "k_rod": 1.0, "rod_saturation": 10.0,
                     "background": 0.0, "encoding": DEFAULT_ENCODING}
"""Settings the shader evaluates (no recomputation), with their defaults."""
SCENE_SETTINGS = {"fov": 40.0, "exposure": 1.0, "pupil_radius": None, "particle_density": None, "particle_seed": 0,
                  "particle_radius": None, "depiction": "fovea", "sources": "points", "point_size": 64,
                  "method": "ochoa", "spectrum": "D65", "max_wavelengths": None, "max_window": None,
                  "max_pupil_size": 8192, "precision": "float64"}
"""Settings that need a new stimulus (``pupil_radius`` None: adapted to the image), with defaults."""
INFO_KEYS = ("source",)  # said in the JSON, not a setting
_POSITIVE = ("fov", "exposure", "ref_white", "k_cone", "k_rod", "rod_saturation", "pupil_radius", "particle_radius")
_COUNTS = ("max_wavelengths", "max_window", "max_pupil_size", "point_size")
_CHOICES = {"method": ("ochoa", "rs", "fresnel"), "precision": ("float32", "float64"), "encoding": ("auto", "linear", "srgb"),
            "depiction": ("fovea", "physical"), "sources": ("points", "pixels")}


def check_settings(values: dict) -> dict:
    """``values`` checked (names and ranges; ParameterError naming the setting), numbers as floats."""
    if not isinstance(values, dict):
        raise ParameterError(f"settings must be a JSON object, got {type(values).__name__}")
    out = {}
    for name, v in values.items():
        if name in INFO_KEYS:
            out[name] = v
            continue
        if name not in RESPONSE_SETTINGS and name not in SCENE_SETTINGS:
            known = ", ".join(sorted([*RESPONSE_SETTINGS, *SCENE_SETTINGS]))
            raise ParameterError(f"unknown setting {name!r}; the settings are: {known}")
        if name in _CHOICES:
            if v not in _CHOICES[name]:
                raise ParameterError(f"{name} must be one of {_CHOICES[name]}, got {v!r}")
        elif name == "spectrum":
            if not isinstance(v, str):
                raise ParameterError(f"spectrum must be a name such as 'D65', got {v!r}")
        elif v is None and name in ("pupil_radius", "particle_density", "particle_radius", "max_wavelengths", "max_window"):
            pass
        elif name in _COUNTS or name == "particle_seed":
            if isinstance(v, bool) or not isinstance(v, int) or (name != "particle_seed" and v < 1):
                raise ParameterError(f"{name} must be a whole number{' ≥ 1' if name != 'particle_seed' else ''}, got {v!r}")
        else:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f"{name} must be a finite number, got {v!r}")
            v = float(v)
            if name in _POSITIVE and not v > 0:
                raise ParameterError(f"{name} must be positive, got {v!r}")
            if v < 0:
                raise ParameterError(f"{name} must be ≥ 0, got {v!r}")
            if name == "fov" and not v < 180:
                raise ParameterError(f"fov must lie below 180 degrees, got {v!r}")
            if name == "particle_density" and not v < 1:
                raise ParameterError(f"particle_density must lie in [0, 1), got {v!r}")
            if name == "particle_radius" and not 1e-7 <= v <= 1e-3:
                raise ParameterError(f"particle_radius (the median radius) must lie in 0.1 µm – 1 mm, got {v!r} m")
        out[name] = v
    return out


def read_settings(path) -> dict:
    """The checked settings of a JSON file written by the viewer (``GET /api/state``)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise OSError(f"cannot read the settings file {path}: {e.strerror or e}") from None
    try:
        values = json.loads(text)
    except json.JSONDecodeError as e:
        raise ParameterError(f"the settings file {path} is not JSON ({e.msg} at line {e.lineno})") from None
    return check_settings(values)


def apply_settings(args, settings: dict) -> None:
    """Set ``render``'s parsed ``args`` from viewer ``settings`` (the file's values win)."""
    if settings.get("background", 0.0) != 0.0:
        raise ParameterError("the settings' background override is the viewer's only; set it to 0 for render")
    for name, value in settings.items():
        if name not in INFO_KEYS and name != "background":
            setattr(args, name, value)
    if "pupil_radius" in settings:
        args.night = args.day = False
        if settings["pupil_radius"] is None:  # adapted: the viewer ignores the particle settings then
            args.particle_density, args.particle_seed, args.particle_radius = None, 0, None


@dataclass
class Stimulus:
    """The response stage's input for one scene setting: ``lms (3, H, W)``, ``rod (1, H, W)`` in cd/m²,
    with the run's :class:`~torchglare.pipeline.GlareInfo` and the reference white it chose."""

    lms: torch.Tensor
    rod: torch.Tensor
    info: object
    glare: object


def stimulus_of(glare, image: torch.Tensor) -> Stimulus:
    """Run ``glare`` on ``image (3, H, W)`` and keep the response's input (cone and rod stimulus)."""
    with torch.no_grad():
        _, info = glare.forward_info(image[None])
    return Stimulus(info.stimulus[0, :3], info.stimulus[0, 3:], info, glare)


class ViewerState:
    """The image, its settings and a cache of stimuli per scene setting (thread-safe).

    Args:
        image: ``(3, H, W)`` linear RGB HDR image (times ``exposure``: cd/m²).
        source: what it is (a path or ``scene:NAME``), said in the settings JSON.
        settings: initial settings (see :data:`RESPONSE_SETTINGS`, :data:`SCENE_SETTINGS`); a
            ``ref_white`` of None is the library's rule for the first stimulus.
        cache: the on-disk PSF cache of :class:`~torchglare.Glare` (True, False or a folder).
    """

    def __init__(self, image: torch.Tensor, source: str, settings: dict | None = None, *, cache=True) -> None:
        self.lock = threading.RLock()
        self.cache = cache
        self._stimuli: dict[str, Stimulus] = {}
        self.busy = False
        self._set_image(image, source)
        given = dict(settings or {})
        white = given.pop("ref_white", None)
        self._settings = {**RESPONSE_SETTINGS, **SCENE_SETTINGS, **check_settings(given)}
        if white is None:  # render's default: the 99th percentile of the luminance
            from ..render import reference_white

            white = reference_white(("percentile", 99.0), image, self._settings["exposure"])[0]
        self._settings["ref_white"] = check_settings({"ref_white": white})["ref_white"]

    def _set_image(self, image: torch.Tensor, source: str) -> None:
        if not isinstance(image, torch.Tensor) or image.dim() != 3 or image.shape[0] != 3:
            raise ParameterError(f"the viewer's image must have shape (3, H, W), got {getattr(image, 'shape', image)}")
        self.image, self.source = image, source
        self._stimuli = {}

    def settings(self) -> dict:
        """The current settings as render's options (what ``GET /api/state`` returns)."""
        with self.lock:
            return {"source": self.source, **self._settings}

    def update(self, values: dict) -> bool:
        """Change settings and compute the new stimulus; True when it was recomputed (a scene
        setting changed). A value that is refused, here or by the library, changes nothing."""
        checked = check_settings(values)
        checked.pop("source", None)
        with self.lock:
            new = {**self._settings, **checked}
            self._check_references(new)
            scene_changed = any(new[k] != self._settings[k] for k in SCENE_SETTINGS)
            old, self._settings = self._settings, new
            if scene_changed:
                try:
                    self.stimulus()
                except BaseException:  # a setting the library refuses: nothing changes
                    self._settings = old
                    raise
            return scene_changed

    @staticmethod
    def _check_references(s: dict) -> None:
        from ..response import combined_brightness

        x = torch.tensor([s["ref_black"], s["ref_white"]], dtype=torch.float64)
        b = combined_brightness(x, x, s["k_cone"], s["k_rod"], s["rod_saturation"])
        if not float(b[1]) > float(b[0]):
            raise ParameterError("ref_white must have a higher combined brightness than ref_black "
                                 f"(got ref_white {s['ref_white']:g}, ref_black {s['ref_black']:g} cd/m²)")

    def replace_image(self, image: torch.Tensor, source: str) -> None:
        """Show another image (the settings stay; if its stimulus fails, the old image stays)."""
        with self.lock:
            old = self.image, self.source, self._stimuli
            self._set_image(image, source)
            try:
                self.stimulus()
            except BaseException:
                self.image, self.source, self._stimuli = old
                raise

    def _key(self) -> str:
        return json.dumps({k: self._settings[k] for k in SCENE_SETTINGS}, sort_keys=True)

    def glare(self):
        """The :class:`~torchglare.Glare` of the current settings (what ``render`` builds)."""
        from ..pipeline import Glare

        s = self._settings
        eye = None
        if s["pupil_radius"] is not None:
            from ..eye import Eye, Particles

            if s["particle_density"] == 0:
                eye = Eye(s["pupil_radius"], particles=None)
            else:
                kw = {} if s["particle_density"] is None else {"area_fraction": s["particle_density"]}
                if s["particle_radius"] is not None:
                    kw.update(median_radius=s["particle_radius"], max_radius=max(40e-6, 4 * s["particle_radius"]))
                eye = Eye(s["pupil_radius"], particles=Particles(seed=s["particle_seed"], **kw))
        return Glare(math.radians(s["fov"]), exposure=s["exposure"], eye=eye, spectrum=s["spectrum"],
                     method=s["method"], ref_black=s["ref_black"], ref_white=s["ref_white"],
                     k_cone=s["k_cone"], k_rod=s["k_rod"], rod_saturation=s["rod_saturation"],
                     encoding=s["encoding"], max_wavelengths=s["max_wavelengths"], max_window=s["max_window"],
                     max_pupil_size=s["max_pupil_size"], depiction=s["depiction"], sources=s["sources"],
                     point_size=int(s["point_size"]), cache=self.cache, progress=True)

    def stimulus(self) -> Stimulus:
        """The stimulus of the current scene settings (computed once per setting)."""
        with self.lock:
            key = self._key()
            if key not in self._stimuli:
                dtype = torch.float64 if self._settings["precision"] == "float64" else torch.float32
                self.busy = True
                try:
                    self._stimuli[key] = stimulus_of(self.glare(), self.image.to(dtype))
                finally:
                    self.busy = False
            return self._stimuli[key]

    def display(self) -> torch.Tensor:
        """``(3, H, W)`` display RGB in [0, 1] of the current settings: :class:`GlareResponse` on the
        stimulus, clamped as :class:`~torchglare.Glare` does (what the shader draws, in float64)."""
        from ..response import GlareResponse

        with self.lock:
            s, st = self._settings, self.stimulus()
            response = GlareResponse(ref_black=s["ref_black"], ref_white=s["ref_white"], k_cone=s["k_cone"],
                                     k_rod=s["k_rod"], rod_saturation=s["rod_saturation"], encoding=s["encoding"],
                                     check_finite=False)
            background = None if s["background"] == 0 else s["background"]
            with torch.no_grad():
                return response(st.lms[None], st.rod[None], background)[0].clamp(0.0, 1.0)

    def hdr(self) -> torch.Tensor:
        """``(3, H, W)`` the stimulus with glare as linear RGB in cd/m² (as ``render --exr`` writes it)."""
        from ..colorimetry import lms_to_rgb_matrix

        lms = self.stimulus().lms
        return torch.einsum("rc,chw->rhw", torch.as_tensor(lms_to_rgb_matrix(), dtype=lms.dtype), lms)

    def texture(self) -> bytes:
        """The stimulus as float32 ``(H, W, 4)`` (L, M, S, rod), rows from the top: the shader's texture."""
        st = self.stimulus()
        return torch.cat([st.lms, st.rod]).permute(1, 2, 0).to(torch.float32).contiguous().numpy().tobytes()
