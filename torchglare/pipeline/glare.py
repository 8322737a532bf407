"""Glare on an HDR image: find the sources, convolve them with the spectral PSF, add the background,
apply the response (the whole framework of Fig. 5 on a picture)."""

from __future__ import annotations

import dataclasses
import math
import numbers
import time
from dataclasses import dataclass, field

import torch
from torch import nn

from ..errors import ParameterError, ShapeError
from ..validation import choice, integer, non_negative, positive
from ..cache import MemoCache
from ..twins import arguments, module_settings
from ..eye import Eye
from ..eye.pupil import MAX_PUPIL_RADIUS, MIN_PUPIL_RADIUS, pupil_radius
from ..optics.grid import Grid
from ..response import DEFAULT_ENCODING, GlareResponse, glare_response
from ..response.colour import mix_channels
from ..spectral import SpectralPSF, spectral_psf
from ..spectral.plan import GlarePlan, glare_threshold, plan_glare
from ..optics.sampling import band_limited_supersample
from ..spectral.depiction import foveal_pitch
from .derived_psf import derived_psf
from .reference_white import dark_black, fall_off_white, saturation_white
from .plan_memo import LUMINANCE_STEP, PlanMemo, level
from .point_sources import POINT_SIZE, PointSources
from .sources import add_glare, clamp_unit
from .source_weight import SOURCE_RAMP, source_ramp
from .strided_sample import strided_sample

__all__ = ["Glare", "glare", "GlareInfo", "luminance_of", "quantised_pupil_radius", "PUPIL_STEP"]

PUPIL_STEP = 0.001  # relative step of the adapted pupil radius (see quantised_pupil_radius)
_COMPUTE = (torch.float32, torch.float64)  # other floating dtypes are computed in float32


DEPICTIONS = ("physical", "fovea")
SOURCES = ("pixels", "points")


def quantised_pupil_radius(luminance: float, step: float = PUPIL_STEP) -> float:
    """The adapted pupil radius (:func:`~torchglare.eye.pupil_radius`) rounded to the nearest level
    ``MIN_PUPIL_RADIUS · (1 + step)^k`` (metres), clamped to [0.75, 4] mm; ``step = 0``: not rounded.

    Rounding makes the PSF (and its cache entry) of a slowly changing adaptation luminance the same
    from call to call instead of new at every digit. The radius moves by at most ``step / 2``
    relative; the default step, 0.1 %, changes the glare by less than 0.1 JND of the local cone
    threshold (0.072 JND at most in ``benchmarks/pupil_step.py``, whole spectral PSFs of the worst
    rounding on the same plan; the error grows linearly with the step: 0.74 JND at 1 %).
    """
    r = float(pupil_radius(float(luminance)))
    if step == 0:
        return r
    k = round(math.log(r / MIN_PUPIL_RADIUS) / math.log1p(step))
    return min(max(MIN_PUPIL_RADIUS * (1.0 + step) ** k, MIN_PUPIL_RADIUS), MAX_PUPIL_RADIUS)


def _scalar(value) -> float:
    """A setting as one number for planning (the largest, when it is per channel or per image)."""
    if isinstance(value, torch.Tensor):
        return float(value.detach().max())
    return float(value)


def luminance_of(image: torch.Tensor, colourspace: str = "sRGB") -> torch.Tensor:
    """Photopic luminance Y of linear RGB ``(*, 3, H, W)`` → ``(*, 1, H, W)`` (colour-science's matrix row)."""
    import colour

    row = torch.as_tensor(colour.RGB_COLOURSPACES[colourspace].matrix_RGB_to_XYZ[1], dtype=image.dtype, device=image.device)
    return torch.einsum("c,...chw->...hw", row, image).unsqueeze(-3)


@dataclass
class GlareInfo:
    """What one call of :class:`Glare` did (:meth:`Glare.forward_info`): the adaptation luminance and the
    source threshold (cd/m²), the number of source pixels (at or above the threshold; whole sources from
    ``source_ramp`` × it), the plan and the PSF (``None`` when nothing
    glares), the PSF's ``outside`` fractions, the reference white used (cd/m²), the seconds per stage
    (``plan``, ``psf``, ``convolve``, ``response``), the response's input: ``stimulus``, the glared
    L, M, S, rod stimulus ``(B, 4, H, W)`` in cd/m² (scotopic cd/m² for rods), the reference
    black used (cd/m²) and the number of sources drawn as points (``sources="points"``)."""

    adaptation: float
    threshold: float
    source_pixels: int
    plan: GlarePlan | None
    psf: SpectralPSF | None
    outside: torch.Tensor | None
    ref_white: float
    timings: dict = field(default_factory=dict)
    stimulus: torch.Tensor | None = None
    ref_black: float = 0.0
    points: int = 0


def _check_image(image: torch.Tensor, check_finite: bool) -> None:
    if not isinstance(image, torch.Tensor) or image.ndim not in (3, 4) or image.shape[-3] != 3:
        shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
        raise ShapeError(f"image must be a linear RGB tensor of shape (B, 3, H, W) or (3, H, W), got {shape}")
    if not image.is_floating_point():
        raise ShapeError(f"image must be floating point, got {image.dtype}")
    if check_finite and image.numel() and not bool(torch.isfinite(torch.stack(torch.aminmax(image))).all()):  # one pass
        raise ValueError("image holds NaN or inf values (pass check_finite=False to skip this check)")


def _angle(field_of_view) -> float:
    if isinstance(field_of_view, bool) or not isinstance(field_of_view, numbers.Real) or not (0 < field_of_view < math.pi):
        raise ParameterError(f"field_of_view must be the image's horizontal angle in radians, in (0, π), got {field_of_view!r}")
    return float(field_of_view)


_INPUTS = ("image", "psf", "threshold")  # what Glare takes in forward


def glare(
    image: torch.Tensor,
    field_of_view: float,
    *,
    psf: SpectralPSF | None = None,
    threshold: float | None = None,
    exposure: float = 1.0,
    eye: Eye | None = None,
    spectrum="D65",
    method: str = "ochoa",
    transform: str = "czt",
    ref_black: float | None = 0.0,
    ref_white: float | None = None,
    k_cone: float = 1.0,
    k_rod: float = 1.0,
    rod_saturation: float = 10.0,
    encoding: str = DEFAULT_ENCODING,
    visible_error: float = 0.5,
    max_wavelengths: int | None = None,
    max_window: int | None = None,
    max_pupil_size: int = 8192,
    clamp: bool = True,
    cache=True,
    progress: bool | None = None,
    check_finite: bool = True,
    pupil_step: float = PUPIL_STEP,
    depiction: str = "physical",
    sources: str = "pixels",
    point_size: int = POINT_SIZE,
    source_ramp: float | None = SOURCE_RAMP,
) -> torch.Tensor:
    """Functional twin of :class:`Glare` (the same settings; ``psf`` and ``threshold`` as in
    :meth:`Glare.forward`; ``learnable`` is the module's alone): display RGB of ``image`` with glare.

    The settings are listed here only: :class:`Glare` takes them from this signature
    (:func:`torchglare.twins.module_settings`). Each call plans anew (the spectral PSF comes from
    the on-disk ``cache``); hold a :class:`Glare` to keep the plans and the PSF in memory between calls.

    Shape:
        ``(B, 3, H, W)`` or ``(3, H, W)`` linear RGB in, the same shape out.
    """
    module = Glare(**arguments(glare, locals(), inputs=_INPUTS))
    return module(image, psf=psf, threshold=threshold)


class Glare(nn.Module):
    """Physically based glare for linear HDR images ``(B, 3, H, W)`` in cd/m² → display RGB.

    1. The image becomes cone (L, M, S) and rod stimulus (:func:`torchglare.response.rgb_to_stimulus`).
    2. The eye adapts to the geometric mean luminance (the pupil follows it unless an ``eye`` is
       given); pixels bright enough for their glare to exceed the background's threshold are the
       sources (:func:`torchglare.spectral.plan.glare_threshold`); a pixel's weight as a source rises
       smoothly from 0 at that threshold to 1 at 4× it
       (:func:`~torchglare.pipeline.source_weight.source_ramp`: a step turned the noise of a gradient
       through the threshold into single white and dark pixels).
    3. The brightest source sets the plan (:func:`~torchglare.spectral.plan_glare`: window, pixel
       pitch ``(f/n)·tan(fov/W)``, pupil grid, wavelengths, photoreceptors) and the spectral PSF is
       computed once (cached on disk and in this module). Where the glare is seen beyond that
       window — a capped window, or many bright pixels together (their summed far field reaches
       farther than one pixel's) — the kernels are continued by the smooth ensemble-mean tail
       (:func:`~torchglare.spectral.tail.extend_psf`), at most ``2·max(H, W) − 1`` pixels wide.
    4. The sources (each pixel's light times its weight) are convolved with the energy-normalised L,
       M, S and rod kernels (zero-padded FFT convolution, nothing wraps around) and the rest of the
       image is added back unchanged: each channel's total equals the input's minus ``outside`` × the
       sources' light.
    5. :func:`~torchglare.response.glare_response` maps the stimulus to display RGB (Eq. 16–18) with the
       settings held by :attr:`response` (a :class:`~torchglare.response.GlareResponse`) and the call's
       reference white.

    Differentiable with respect to the image (through the source weight too; the plan and threshold
    are held fixed for a call)
    and to the response's parameters. Picklable; no global state. ``forward`` returns the display
    image; :meth:`forward_info` also returns what the call did (:class:`GlareInfo`: plan, PSF,
    sources, reference white, timings, stimulus). A call changes no state a second call sees except
    the documented caches, which a pickled or copied module drops: :attr:`plans`
    (:class:`~torchglare.pipeline.plan_memo.PlanMemo`: thresholds and plans by luminance level),
    :attr:`eyes` (:class:`~torchglare.cache.MemoCache`: the latest adapted :class:`~torchglare.eye.Eye`,
    so its apertures are drawn once) and the latest spectral PSF (:meth:`psf_for`).

    Args:
        field_of_view: the image's horizontal field of view, radians.
        exposure: factor turning the image's values into cd/m² (for relative HDR images).
        eye: the eye; default: the pupil adapts to the image's luminance (default particles).
        spectrum: the sources' spectrum (see :func:`torchglare.spectral.spectral_power`).
        method, transform: propagation method (default Ochoa + CZT, as in the paper's Sec. 7).
        ref_black, ref_white: luminances shown as 0 and 1; ``ref_white=None`` picks one per call:
            the larger of :meth:`auto_white` (5× the adaptation luminance or the background's 99th
            percentile), the luminance at 0.3 of the brightest source's visible glare radius
            (:func:`~torchglare.pipeline.reference_white.fall_off_white`) and the luminance with glare
            that only 1 % of the pixels exceed (``saturation_white``), so the pattern's fall-off stays
            visible and only its core saturates. ``ref_black=None`` picks one per call too
            (:func:`~torchglare.pipeline.reference_white.dark_black`): 0 for day scenes; for dark
            ones raised until the median background shows dark (0.18 of white at 0.1 cd/m² and
            below), never crushing the darkest 1 % of the picture.
        k_cone, k_rod, rod_saturation, encoding: response settings (Eq. 16; ``encoding`` default
            :data:`~torchglare.response.DEFAULT_ENCODING`, sRGB; ``"linear"`` for Eq. 17–18's values as they are).
        visible_error: the planner's target error, in thresholds (JND).
        max_wavelengths, max_window: caps on the plan (cost control for interactive use). A capped
            window is continued out to the planned one by the smooth ensemble-mean tail
            (:func:`~torchglare.spectral.tail.extend_psf`), so no square edge shows.
        clamp: clamp the display values to [0, 1].
        cache: on-disk PSF cache (see :mod:`torchglare.cache`).
        check_finite: refuse NaN/inf pixels (``False`` skips the check).
        learnable: ``True`` or names among ``k_cone, k_rod, rod_saturation, ref_black, ref_white``:
            the response holds them as ``nn.Parameter`` (as :class:`~torchglare.response.GlareResponse`).
            A learnable ``ref_white`` needs a value (``ref_white=None`` is refused with it); the
            planner uses the detached values (the largest, for per-channel settings).
        pupil_step: relative step of the adapted pupil radius (:func:`quantised_pupil_radius`;
            ignored with ``eye``): images whose adaptation differs a little share one PSF.
        depiction: ``"physical"`` (the retinal image at the display's pitch, exact) or ``"fovea"``
            (:mod:`torchglare.spectral.depiction`: the same light per ring around each source, with
            the needles the fovea resolves, each 0.5 arcmin drawn as one display pixel; the same as
            ``"physical"`` when the display's pixels are that fine already).
        sources: ``"pixels"`` (every source pixel convolved with the PSF: the retinal image, exact) or
            ``"points"`` (:mod:`~torchglare.pipeline.point_sources`: each compact bright source — at most
            ``point_size`` pixels on a side, found by :func:`~torchglare.pipeline.components.compact_components`
            — keeps its own shape near its centre and gets the whole pattern of a point carrying its
            light around it, as the paper places its patterns around the lights (Sec. 7.3); the same
            light per channel, the needles not averaged over the source's width).
        point_size: the largest side, in pixels, of a source drawn as a point (``sources="points"``).
        source_ramp: the factor above the threshold where a pixel's source weight, rising from 0 at
            the threshold, reaches 1 (:func:`~torchglare.pipeline.source_weight.source_ramp`, default 4);
            ``None``: the step at the threshold (sources 1, the rest 0).

    Shape:
        - Input: ``(B, 3, H, W)`` or ``(3, H, W)``, linear RGB (× ``exposure`` in cd/m²).
        - Output: the input's shape, dtype and memory format.
    """

    @module_settings(glare, inputs=_INPUTS)
    def __init__(self, settings, *, learnable=False) -> None:
        super().__init__()
        s = settings
        self.depiction = choice(s.depiction, "depiction", DEPICTIONS)
        self.sources = choice(s.sources, "sources", SOURCES)
        if isinstance(s.point_size, bool) or not isinstance(s.point_size, int) or not 1 <= s.point_size <= 4096:
            raise ParameterError(f"point_size must be a number of pixels in [1, 4096], got {s.point_size!r}")
        self.point_size = s.point_size
        if s.source_ramp is not None and not (isinstance(s.source_ramp, numbers.Real) and not isinstance(s.source_ramp, bool)
                                              and 1 < s.source_ramp < math.inf):
            raise ParameterError(f"source_ramp must be a finite factor > 1 or None (a step), got {s.source_ramp!r}")
        self.source_ramp = None if s.source_ramp is None else float(s.source_ramp)
        self.field_of_view = _angle(s.field_of_view)
        if not (isinstance(s.exposure, numbers.Real) and math.isfinite(s.exposure) and s.exposure > 0):
            raise ParameterError(f"exposure must be a positive, finite factor, got {s.exposure!r}")
        self.exposure = float(s.exposure)
        self.eye, self.spectrum, self.method, self.transform = s.eye, s.spectrum, s.method, s.transform
        self.fixed_white, self.fixed_black = s.ref_white, s.ref_black
        if s.ref_black is None and learnable is not False and (learnable is True or "ref_black" in learnable):
            raise ParameterError("a learnable ref_black needs a starting value: pass ref_black= (None picks one per call)")
        learnt = set(("k_cone", "k_rod", "rod_saturation", "ref_black", "ref_white") if learnable is True else
                     () if learnable is False else learnable)
        if s.ref_white is None and "ref_white" in learnt:
            raise ParameterError("a learnable ref_white needs a starting value: pass ref_white= (None picks one per call)")
        if isinstance(s.pupil_step, bool) or not isinstance(s.pupil_step, numbers.Real) or not 0 <= s.pupil_step <= 0.1:
            raise ParameterError(f"pupil_step must be a relative step in [0, 0.1], got {s.pupil_step!r}")
        self.pupil_step = float(s.pupil_step)
        self.response = GlareResponse(ref_black=0.0 if s.ref_black is None else s.ref_black,
                                      ref_white=100.0 if s.ref_white is None else s.ref_white, k_cone=s.k_cone,
                                      k_rod=s.k_rod, rod_saturation=s.rod_saturation, encoding=s.encoding,
                                      learnable=learnable, check_finite=False)
        self.visible_error = positive(s.visible_error, "visible_error", what="a positive, finite error in thresholds (JND)")
        self.max_wavelengths = None if s.max_wavelengths is None else integer(s.max_wavelengths, "max_wavelengths")
        self.max_window = None if s.max_window is None else integer(
            s.max_window, "max_window", minimum=3, what="a window of at least 3 pixels (an integer ≥ 3)")
        self.max_pupil_size = integer(s.max_pupil_size, "max_pupil_size", minimum=16,
                                      what="a pupil grid size of at least 16 samples (an integer ≥ 16)")
        self.clamp, self.cache, self.progress, self.check_finite = s.clamp, s.cache, s.progress, s.check_finite
        self._psf: SpectralPSF | None = None
        self._psf_key = None
        self.plans = PlanMemo()  # thresholds and plans by rounded luminance levels
        self.eyes = MemoCache()  # the latest adapted eye, by its quantised pupil radius

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_psf"], state["_psf_key"] = None, None  # recomputed (or read from disk)
        state["plans"] = PlanMemo(self.plans.size)
        return state

    def __getattr__(self, name: str):
        if name == "last_info":  # removed: forward keeps no record of the call
            raise AttributeError("Glare no longer keeps the last call's info (forward changes no state): "
                                 "use `display, info = glare.forward_info(image)`")
        return super().__getattr__(name)

    def _key(self, image: torch.Tensor, eye: Eye, *values) -> tuple:
        settings = tuple(sorted(self._settings().items()))
        return (*values, eye.cache_key(), image.shape[-1], max(image.shape[-2:]), self.field_of_view,
                repr(self.spectrum), settings, self.visible_error, self.max_pupil_size)

    def _settings(self) -> dict:
        """The response settings the planner sees, rounded to 1 % levels (a learnt sensitivity that
        moves a little between steps re-plans nothing)."""
        r = self.response
        return {name: level(_scalar(getattr(r, name)), LUMINANCE_STEP) for name in ("k_cone", "k_rod", "rod_saturation")}

    @staticmethod
    def auto_white(y: torch.Tensor, mask: torch.Tensor, adaptation: float) -> float:
        """Reference white for ``ref_white=None``: the larger of 5× the adaptation luminance (a white
        surface under the scene's light, against an average reflectance of about 18 %) and the
        99th percentile of the background (non-source) luminance, so that little of it clips.
        The percentile is taken on :func:`~torchglare.pipeline.strided_sample.strided_sample`'s pixels
        (every pixel of frames up to 2¹⁹ pixels), by a selection in ``y``'s own dtype (exact)."""
        y, mask = strided_sample(y.detach()), strided_sample(mask.detach())
        background = mask < 0.5
        n = int(background.sum())
        if n == 0:
            return 5.0 * adaptation
        k = max(1, int(round(0.99 * n)))
        # the sources set below every value: the background's k-th is the (sources + k)-th of the whole sample
        # (the same value as selecting from the background's pixels, without gathering them from a strided view)
        ranked = torch.where(background, y, float("-inf")).reshape(-1)
        p99 = float(ranked.kthvalue(y.numel() - n + k).values)
        return max(5.0 * adaptation, p99)

    def _auto_black(self, stim: torch.Tensor, mask: torch.Tensor, adaptation: float, white: float) -> float:
        """Reference black for ``ref_black=None`` (:func:`~torchglare.pipeline.reference_white.dark_black`),
        from the median and 1st-percentile background pixels of the scene's stimulus (without glare:
        the scene is shown dark, the glare on top of it), among
        :func:`~torchglare.pipeline.strided_sample.strided_sample`'s pixels."""
        r = self.response
        if not white > 0:
            return 0.0
        stim, mask = strided_sample(stim.detach()), strided_sample(mask.detach())
        keep = (mask.reshape(-1, *mask.shape[-2:]) < 0.5)  # (B, h, w)
        if not bool(keep.any()):
            return 0.0
        channels = stim.reshape(-1, *stim.shape[-3:]).movedim(-3, -1)[keep]  # (n, 4): the background pixels only
        y = 0.5 * (channels[:, 0].double() + channels[:, 1].double())
        n = y.numel()
        # the pixel at quantile q (a selection, not a full sort of the frame)
        pick = lambda q: channels[y.kthvalue(min(n, int(q * n) + 1)).indices].double().reshape(1, -1, 1, 1)  # noqa: E731
        settings = dict(ref_white=white, k_cone=_scalar(r.k_cone), k_rod=_scalar(r.k_rod),
                        rod_saturation=_scalar(r.rod_saturation), colourspace=r.colourspace, encoding=r.encoding)

        def respond(black: float, pixel: torch.Tensor) -> float:
            out = glare_response(pixel[:, :3], pixel[:, 3:4], ref_black=black, **settings)
            return float(out.clamp(0.0, 1.0).mean())

        return dark_black(respond, pick(0.5), pick(0.01), adaptation, white)

    def _adapted_eye(self, adaptation: float) -> Eye:
        """The given eye, or the one adapted to ``adaptation``, its pupil radius rounded to a level of
        :func:`quantised_pupil_radius` (kept in :attr:`eyes` while the level stays)."""
        if self.eye is not None:
            return self.eye
        radius = quantised_pupil_radius(adaptation, self.pupil_step)
        if radius not in self.eyes:
            self.eyes.clear()  # one adapted eye held: the latest level's
            self.eyes[radius] = Eye(radius)
        return self.eyes[radius]

    def adapt(self, image: torch.Tensor) -> tuple[torch.Tensor, float, Eye, float]:
        """``(luminance, adaptation, eye, threshold)`` for ``image``: Y in cd/m² ``(B, 1, H, W)``, the
        geometric-mean adaptation luminance, the adapted eye and the source threshold (cd/m²)."""
        y = luminance_of(image.detach()) * self.exposure
        adaptation = float(torch.exp(torch.log(y.clamp_min(1e-6)).mean()))
        eye = self._adapted_eye(adaptation)
        return y, adaptation, eye, self._threshold(image, adaptation, eye)

    def _threshold(self, image: torch.Tensor, adaptation: float, eye: Eye) -> float:
        """Source threshold of the adaptation's level (:func:`~torchglare.pipeline.plan_memo.level`)."""
        lev = level(adaptation, LUMINANCE_STEP)
        return self.plans.get(("threshold", *self._key(image, eye, lev)), lambda: glare_threshold(
            lev, pixel_angle=self.field_of_view / image.shape[-1], eye=eye, spectrum=self.spectrum, **self._settings()))

    def plan(self, image: torch.Tensor) -> GlarePlan | None:
        """The spectral-PSF plan for ``image`` set by its brightest source, or ``None`` if nothing glares."""
        y, adaptation, eye, threshold = self.adapt(image)
        return self._plan(image, y, adaptation, eye, threshold)

    def _plan(self, image, y, adaptation, eye, threshold, peak: float | None = None,
              equivalent: float | None = None) -> GlarePlan | None:
        """``peak`` (``y.max()``) and ``equivalent`` (:meth:`_equivalent_pixels`): from ``y`` unless given."""
        peak = float(y.max()) if peak is None else peak
        if not peak >= threshold:
            return None
        peak_level, background_level = level(peak, LUMINANCE_STEP), level(adaptation, LUMINANCE_STEP)
        plan = self.plans.get(("plan", *self._key(image, eye, peak_level, background_level)), lambda: plan_glare(
            peak_level, background_luminance=background_level, pixel_angle=self.field_of_view / image.shape[-1],
            image_pixels=max(image.shape[-2:]), spectrum=self.spectrum, eye=eye, visible_error=self.visible_error,
            max_pupil_size=self.max_pupil_size, **self._settings()))
        if not plan.needs_psf:
            return None
        plan = _capped(dataclasses.replace(plan, reasons=dict(plan.reasons)), self.max_wavelengths, self.max_window)
        # Many bright pixels together are seen farther out than the brightest alone: the far field,
        # where their patterns overlap and average, is the smooth tail (extend_psf) out to that reach.
        equivalent = self._equivalent_pixels(y, threshold) if equivalent is None else equivalent
        reach = plan.tail if plan.tail is not None else plan.out
        if equivalent > 1.5:
            half = math.ceil(plan.reach(equivalent) / plan.pixel_pitch)
            if 2 * half + 1 > reach.size:
                reach = Grid(2 * half + 1, (2 * half + 1) * plan.pixel_pitch)
        largest = 2 * max(image.shape[-2:]) - 1  # a wider kernel puts no light on the image
        if reach.size > largest:
            reach = Grid(largest, largest * plan.pixel_pitch)
        if reach.size > plan.out.size:
            plan = dataclasses.replace(plan, tail=reach)
        return plan

    @staticmethod
    def _equivalent_pixels(y: torch.Tensor, threshold: float, mask: torch.Tensor | None = None,
                           peak: float | None = None) -> float:
        """The sources' light in pixels of the brightest one's luminance (the largest over the batch);
        ``mask`` (``y >= threshold``) and ``peak`` (``y.max()``) where the caller has them."""
        peak = float(y.max()) if peak is None else peak
        mask = y >= threshold if mask is None else mask
        return float(((y * mask).flatten(1).sum(1) / peak).max()) if peak > 0 else 0.0

    def psf_for(self, plan: GlarePlan, device=None) -> SpectralPSF:
        """The spectral PSF of ``plan`` (held in memory for the next call with the same plan)."""
        key = (plan.grid, plan.out, plan.wavelengths, plan.supersample, plan.eye.cache_key(), repr(self.spectrum),
               self.method, self.transform, plan.tail, self.depiction)
        if self._psf is None or self._psf_key != key:
            kw = dict(wavelengths=list(plan.wavelengths), spectrum=self.spectrum, method=self.method,
                      transform=self.transform, cache=self.cache, progress=self.progress, check_sampling="ignore")
            fovea = foveal_pitch(plan.eye.focal_length, plan.eye.refractive_index)
            also = ()
            if self.depiction == "fovea" and plan.pixel_pitch > 1.05 * fovea:
                # the same number of pixels at the fovea's pitch: a smaller window, which the plan's pupil grid and
                # wavelengths already sample (its needles move less per step than the display's); with spectral
                # scaling it is read from the display window's anchor propagations
                lam_min = plan.wavelengths[0] / plan.eye.refractive_index
                s = min(16, band_limited_supersample(fovea, plan.eye.pupil_radius, lam_min, plan.eye.focal_length))
                also = ((Grid(plan.out.size, plan.out.size * fovea), s),)
            got = spectral_psf(plan.eye, plan.grid, out=plan.out, supersample=plan.supersample, also=also, **kw)
            psf, foveal = got if also else (got, None)
            psf = derived_psf(psf, plan.eye, tail=None if plan.tail is None else plan.tail.size, foveal=foveal,
                              cache=self.cache)  # extend_psf, depict_psf (on disk beside the raw PSFs)
            self._psf, self._psf_key = psf, key
        return self._psf.to(device)

    def forward(self, image: torch.Tensor, *, psf: SpectralPSF | None = None, threshold: float | None = None) -> torch.Tensor:
        """Display RGB of ``image`` with glare.

        ``psf`` fixes the kernels (no planning); ``threshold`` fixes the source luminance threshold
        (cd/m²) instead of deriving it from the adaptation.

        Shape:
            ``(B, 3, H, W)`` or ``(3, H, W)`` in, the same shape out, in the input's dtype (float16
            and bfloat16 are computed in float32) and memory format (``channels_last`` kept); an
            empty batch comes back empty.
        """
        return self.forward_info(image, psf=psf, threshold=threshold)[0]

    def forward_info(self, image: torch.Tensor, *, psf: SpectralPSF | None = None,
                     threshold: float | None = None) -> tuple[torch.Tensor, GlareInfo | None]:
        """``(display, info)``: :meth:`forward`'s output and the :class:`GlareInfo` of the call (``None``
        for an empty batch), whose ``stimulus`` is ``(B, 4, H, W)`` also for a ``(3, H, W)`` input."""
        _check_image(image, self.check_finite)
        if psf is not None and not isinstance(psf, SpectralPSF):
            raise ParameterError(f"psf must be a torchglare.spectral.SpectralPSF (e.g. a GlareInfo's psf), got {type(psf).__name__}")
        if threshold is not None:
            threshold = non_negative(float(threshold) if isinstance(threshold, torch.Tensor) and threshold.numel() == 1
                                     else threshold, "threshold", what="a non-negative, finite luminance in cd/m²")
        x = image.unsqueeze(0) if image.ndim == 3 else image
        if x.shape[0] == 0:
            return image.new_empty(image.shape), None
        out, info = self._glare(x if x.dtype in _COMPUTE else x.float(), psf, threshold)
        out = out.to(image.dtype)
        if image.ndim == 3:
            return out[0], info
        if image.is_contiguous(memory_format=torch.channels_last) and not image.is_contiguous():
            out = out.contiguous(memory_format=torch.channels_last)
        return out, info

    def _glare(self, image: torch.Tensor, psf: SpectralPSF | None, threshold: float | None) -> tuple[torch.Tensor, GlareInfo]:
        t = {}
        t0 = time.perf_counter()
        scaled = image * self.exposure if self.exposure != 1.0 else image
        # the response's (4, 3) RGB → L, M, S, rod matrix (rgb_to_stimulus, held: not rebuilt per call) and
        # luminance_of's row for Y, as two products: on a 1080p frame the CPU matmul of the stacked (5, 3)
        # matrix took 9.5 ms in a process that had not called torch.set_num_threads (3.4 ms in one that
        # had); the (4, 3) and (1, 3) ones take 4.3 ms together either way
        import colour

        row = torch.as_tensor(colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ[1], dtype=scaled.dtype, device=scaled.device)
        stim = mix_channels(self.response.rgb_to_stimulus.to(dtype=scaled.dtype, device=scaled.device), scaled)
        y_graph = mix_channels(row[None], scaled)  # in the graph where the image is: the source weight's gradient
        y = y_graph.detach()
        adaptation = float(y.clamp_min(1e-6).log_().mean().exp())
        eye = self._adapted_eye(adaptation)
        if threshold is None:
            threshold = self._threshold(image, adaptation, eye)
        # the sources, their count and their light in pixels of the brightest (Glare._equivalent_pixels), once
        peak = float(y.max())
        hard = (y >= threshold).to(stim.dtype)
        n_src = int(hard.sum())
        equivalent = self._equivalent_pixels(y, threshold, hard, peak) if n_src else 0.0
        plan = None
        if psf is None:
            plan = self._plan(image, y, adaptation, eye, threshold, peak, equivalent)
        t["plan"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        if psf is None and plan is not None:
            psf = self.psf_for(plan, image.device)
        t["psf"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        points = None
        if psf is not None and n_src:
            if self.sources == "points":
                points = PointSources(y, threshold, self.point_size)
            mask = hard if self.source_ramp is None else source_ramp(y_graph, threshold, self.source_ramp)
            glared = add_glare(stim, psf, mask, cache=self.plans.kernels, points=points)
        else:
            glared, mask = stim, hard
        t["convolve"] = time.perf_counter() - t2
        t3 = time.perf_counter()
        r = self.response
        white = r.ref_white
        black = 0.0 if self.fixed_black is None else r.ref_black  # the automatic one is set once the white is known
        if self.fixed_white is None:  # only where the user asked for it (a learnt white is never touched)
            white = self.auto_white(y, mask, adaptation)
            if plan is not None:
                white = fall_off_white(plan, equivalent, adaptation, white,
                                       extent=max(image.shape[-2:]) / 2 * plan.pixel_pitch)
            if psf is not None and n_src:
                # photopic luminance with glare: (L + M)/2 is Y for the D65-balanced cone basis of grey light
                sample = strided_sample(glared.detach())
                white = max(white, saturation_white(0.5 * (sample[..., 0, :, :] + sample[..., 1, :, :])))
            white = max(white, _scalar(black) * 1.01 + 1e-6)
        if self.fixed_black is None:
            black = self._auto_black(stim, mask, adaptation, _scalar(white))
        out = glare_response(glared[..., :3, :, :], glared[..., 3:, :, :], ref_black=black, ref_white=white,
                             k_cone=r.k_cone, k_rod=r.k_rod, rod_saturation=r.rod_saturation, colourspace=r.colourspace,
                             encoding=r.encoding, check_finite=False)
        if self.clamp:  # the response's output is this call's own: clamped in place outside a graph
            out = clamp_unit(out) if out.requires_grad else out.clamp_(0.0, 1.0)
        t["response"] = time.perf_counter() - t3
        info = GlareInfo(adaptation, threshold, n_src, plan, psf, None if psf is None else psf.outside, _scalar(white), t,
                         glared.detach(), _scalar(black), 0 if points is None else points.count)
        return out, info


def _capped(plan: GlarePlan, max_wavelengths: int | None, max_window: int | None) -> GlarePlan:
    """``plan`` with at most ``max_wavelengths`` wavelengths and a window of at most ``max_window`` pixels."""
    changes = {}
    if max_wavelengths is not None and plan.wavelength_count > max_wavelengths:
        import numpy as np

        changes["wavelengths"] = tuple(float(x) for x in np.linspace(plan.wavelengths[0], plan.wavelengths[-1], max_wavelengths))
        plan.reasons["wavelengths"] += f"; capped at {max_wavelengths} (error bound no longer holds)"
    if max_window is not None and plan.out.size > max_window:
        m = max_window if max_window % 2 else max_window - 1
        changes["out"] = Grid(m, m * plan.pixel_pitch)
        changes["window_radius"] = (m // 2) * plan.pixel_pitch
        changes["tail"] = plan.tail if plan.tail is not None else plan.out
        plan.reasons["window"] = (f"computed on {m} pixels; beyond, out to the planned {changes['tail'].size}, the "
                                  f"ensemble-mean tail (smooth; its needles with depiction='fovea')")
    return dataclasses.replace(plan, **changes) if changes else plan
