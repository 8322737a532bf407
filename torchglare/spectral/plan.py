"""Model only what a scene needs: choose the window, pixel pitch, pupil grid, wavelengths and
photoreceptors of a spectral PSF from the scene's luminances (Sec. 7.1–7.2), with error bounds."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from ..colorimetry import K_M, luminous_weights, photopic_efficiency
from ..eye import Eye
from ..optics.grid import Grid
from ..optics.sampling import band_limited_supersample, fov_spacing, pupil_grid_size
from ..response.tvi import tvi
from ..errors import ParameterError
from ..validation import integer, positive
from .halo import halo_fraction_beyond, mean_profile
from .wavelength_step import needle_step
from .spectrum import quadrature_weights, spectral_power, wavelength_samples

__all__ = ["GlarePlan", "plan_glare", "glare_threshold", "wavelength_step", "stimulus_per_luminance", "STEP_ERROR"]

STEP_ERROR = ((0.5, 0.004), (0.9, 0.13), (math.inf, 0.40))
"""Measured relative error ε of an annulus of the kernel (95th percentile) when the needles there
move by up to ``c`` speckle sizes (``s = λ₀f/(2na)``) between neighbouring wavelengths: below half
a speckle the wavelength sum has converged, beyond one the needles break into dots. From
``python -m benchmarks.spectral_step`` (``benchmarks/results/spectral_step.md``)."""

_STEPS = (20e-9, 15e-9, 10e-9, 8e-9, 6e-9, 5e-9, 4e-9, 3e-9, 2.5e-9, 2e-9, 1.5e-9, 1e-9, 0.75e-9, 0.5e-9)
_NEEDLE_PEAK = 2.0  # a needle's peak over its ring's mean (needle contrast 0.2–0.4, a few standard deviations)
_MIN_STREAK = 1e-9  # the needle-streak rule never asks for a finer step than this (≤ 401 wavelengths)
_MODEL_MARGIN = 2.0  # the mean-halo model against a real kernel's annulus means

_REFERENCE_WAVELENGTH = {"cone": 555e-9, "rod": 507e-9}
_RANGE = {"cone": (380e-9, 780e-9), "rod": (380e-9, 700e-9)}


@dataclass(frozen=True)
class GlarePlan:
    """What a spectral PSF for one source in one scene must contain, and why.

    Attributes:
        needs_psf: ``False`` when no part of the pattern can exceed the threshold of the background.
        photoreceptors: the channels that can change the response, a subset of ``("cone", "rod")``.
        eye: the eye (pupil from the adaptation luminance unless given).
        spectrum: the source's spectrum.
        pixel_pitch: retinal size of one image pixel, metres (``(f/n)·tan θ``).
        window_radius: how far from the source the pattern can be seen, metres.
        out: the kernel's retinal window (pixel pitch = the image's), or ``None``.
        grid: the pupil-plane grid, or ``None``.
        supersample: sub-samples per pixel side for exact pixel integration.
        wavelengths: vacuum wavelengths, metres (a tuple), empty when no PSF is needed.
        bounds: the error each choice implies (see :func:`plan_glare`).
        reasons: one line per decision.
        tail: a wider window than ``out`` where the glare is still seen (``Glare`` sets it for a
            capped window or for many bright pixels), filled beyond ``out`` by
            :func:`~torchglare.spectral.tail.extend_psf`; ``None``: ``out`` is the whole kernel.
    """

    needs_psf: bool
    photoreceptors: tuple[str, ...]
    eye: Eye
    spectrum: object
    pixel_pitch: float
    window_radius: float
    out: Grid | None
    grid: Grid | None
    supersample: int
    wavelengths: tuple[float, ...]
    bounds: dict = field(default_factory=dict, compare=False, hash=False)
    reasons: dict = field(default_factory=dict, compare=False, hash=False)
    tail: Grid | None = None
    profiles: dict = field(default_factory=dict, compare=False, hash=False, repr=False)
    glare_profiles: dict = field(default_factory=dict, compare=False, hash=False, repr=False)

    def reach(self, source_pixels: float) -> float:
        """How far out (m) ``source_pixels`` pixels of this luminance, together, are still seen: the
        same test as the window's (ensemble-mean glare × ``peak_factor`` ≥ threshold), with the light
        of ``source_pixels`` pixels; at most the plan's image-diagonal cap. 0 when never seen."""
        rho = 0.0
        for radii, seen_per_pixel in self.profiles.values():
            seen = seen_per_pixel * float(source_pixels) >= 1.0
            if bool(seen.any()):
                rho = max(rho, float(radii[seen].max()))
        return rho

    def glare(self, radius: float, source_pixels: float = 1.0) -> float:
        """Ensemble-mean glare, as photopic luminance (cd/m²), that ``source_pixels`` pixels of this source
        cast at ``radius`` metres: the source's luminance spread by the wider of the planned channels'
        mean profiles (log–log interpolation; 0 without a profile)."""
        best = 0.0
        for radii, per_pixel in self.glare_profiles.values():
            r = float(min(max(radius, float(radii[0])), float(radii[-1])))
            lr, lg = torch.log(radii), torch.log(per_pixel.clamp_min(1e-300))
            value = float(np.exp(np.interp(math.log(r), lr.numpy(), lg.numpy())))
            best = max(best, value * float(source_pixels))
        return best

    @property
    def wavelength_count(self) -> int:
        return len(self.wavelengths)

    def replace(self, *, reasons: dict | None = None, bounds: dict | None = None, **changes) -> GlarePlan:
        """A new plan with ``changes`` (fields), its ``reasons`` and ``bounds`` copied and updated
        with the given entries; this plan is left as it is (for caps applied after planning)."""
        import dataclasses

        return dataclasses.replace(self, reasons={**self.reasons, **(reasons or {})},
                                   bounds={**self.bounds, **(bounds or {})}, **changes)

    def summary(self) -> str:
        """A table of the decisions, their reasons and bounds."""
        lines = [f"needs PSF: {self.needs_psf}  photoreceptors: {', '.join(self.photoreceptors) or 'none'}"]
        if self.needs_psf:
            lines.append(f"window: ±{self.window_radius * 1e6:.1f} µm, {self.out.size}² pixels of {self.pixel_pitch * 1e6:.3g} µm,"
                         f" supersample {self.supersample}")
            lines.append(f"pupil grid: {self.grid.size}² over {self.grid.width * 1e3:.3g} mm (Δx = {self.grid.spacing * 1e6:.3g} µm)")
            lines.append(f"wavelengths: {self.wavelength_count} from {self.wavelengths[0] * 1e9:.0f} to {self.wavelengths[-1] * 1e9:.0f} nm")
        for k, v in self.reasons.items():
            lines.append(f"  {k}: {v}")
        for k, v in self.bounds.items():
            lines.append(f"  bound[{k}] = {v:.3g}")
        return "\n".join(lines)


def _positive(x, name: str, allow_zero: bool = False) -> float:
    return positive(x, name, zero=allow_zero, what=f"a {'non-negative' if allow_zero else 'positive'} finite number")


def stimulus_per_luminance(spectrum, wavelengths: np.ndarray) -> tuple[np.ndarray, float]:
    """Per-unit-luminance L, M, S stimulus and scotopic/photopic ratio of ``spectrum``, integrated
    over ``wavelengths`` (metres) by the trapezoid rule: ``(lms (3,), scotopic / photopic)``."""
    p = spectral_power(spectrum, wavelengths) * quadrature_weights(wavelengths)
    y = float((photopic_efficiency(wavelengths) * p).sum()) * K_M
    w = luminous_weights(wavelengths) @ p
    return w[:3] / y, float(w[3] / y)


_ratio = stimulus_per_luminance  # the former private name, still imported by pipeline/stamp.py


@dataclass(frozen=True)
class _Scene:
    """What :func:`plan_glare` and :func:`glare_threshold` both derive from their arguments."""

    pixel_pitch: float
    ratio: dict  # cone (the largest L, M, S) and rod stimulus per cd/m² of the source
    background: dict  # cone and rod background stimulus
    k: dict  # sensitivities of Eq. 16

    def threshold(self, c: str) -> float:
        """The background's threshold ``TVI(k·L_bg)/k`` for photoreceptor ``c`` (Eq. 8–9)."""
        return float(tvi(torch.tensor(self.k[c] * self.background[c], dtype=torch.float64), c)) / self.k[c]

    def rods_saturated(self, rod_saturation: float) -> bool:
        return self.k["rod"] * self.background["rod"] >= rod_saturation


def _scene(background_luminance, pixel_angle, eye: Eye, spectrum, background_scotopic, k_cone, k_rod) -> _Scene:
    l_bg = _positive(background_luminance, "background_luminance", allow_zero=True)
    theta = _positive(pixel_angle, "pixel_angle")
    p = eye.focal_length / eye.refractive_index * math.tan(theta)
    wl_all = wavelength_samples(380e-9, 780e-9, 1e-9)
    lms_ratio, sp_ratio = stimulus_per_luminance(spectrum, wl_all)
    _, sp_bg = stimulus_per_luminance("D65", wl_all)
    l_bg_s = l_bg * sp_bg if background_scotopic is None else _positive(background_scotopic, "background_scotopic", True)
    return _Scene(p, {"cone": float(lms_ratio.max()), "rod": sp_ratio}, {"cone": l_bg, "rod": l_bg_s},
                  {"cone": _positive(k_cone, "k_cone"), "rod": _positive(k_rod, "k_rod")})


def plan_glare(
    source_luminance: float,
    *,
    background_luminance: float,
    pixel_angle: float,
    image_pixels: int = 1920,
    spectrum="D65",
    eye: Eye | None = None,
    pupil_radius: float | None = None,
    source_pixels: float = 1.0,
    background_scotopic: float | None = None,
    k_cone: float = 1.0,
    k_rod: float = 1.0,
    rod_saturation: float = 10.0,
    visible_error: float = 0.5,
    peak_factor: float = 10.0,
    max_supersample: int = 64,
    max_pupil_size: int = 16384,
) -> GlarePlan:
    """Decide what a spectral PSF must hold for a source of ``source_luminance`` on a background.

    The glare a source casts at retinal distance ρ is ``G(ρ) = L_src · A_src · K(ρ)``, with ``A_src``
    the source's retinal area and ``K`` the ensemble-mean PSF (pupil Airy pattern plus the particles'
    diffraction halos, :func:`torchglare.spectral.halo.mean_profile`). A part of the pattern is
    visible where ``peak_factor · G`` exceeds the background's threshold ``TVI(k·L_bg)/k`` (Eq. 8–9,
    with the sensitivities of Eq. 16); ``peak_factor`` covers speckle and needle peaks above the mean.

    Decisions and their bounds (``plan.bounds``):

    * photoreceptors: rods are dropped when the background saturates them (``k_rod·L_bg,s ≥
      rod_saturation``, Eq. 16's clamp) or their glare stays below threshold; cones likewise.
      ``needs_psf`` is ``False`` when neither can see the pattern.
    * window: ±ρ_vis, the largest ρ with visible glare (capped at the image's retinal diagonal);
      ``bounds["window"]`` is the mean-model fraction of the light beyond it.
    * pixel pitch: the image's, ``(f/n)·tan(pixel_angle)``; no finer.
    * supersample: the retinal irradiance is band-limited to ``2a/(λ_m f)``, so ``s`` midpoint
      samples per pixel integrate it exactly once ``s > p·2a/(λ_m f)``; ``bounds["pixel"]`` is 0 then.
    * pupil grid: the CZT's field of view ``λ_m z/Δx`` must hold the window (×2.2), and the light the
      particles' halos send beyond it — which the DFT folds back over the field of view — must stay
      below ``visible_error`` thresholds of the background; ``bounds["pupil_aliasing"]`` is that
      folded luminance in JND. Small particles need fine pupil sampling only for bright sources.
    * wavelengths: a step Δλ moves a needle at ρ by ``c = ρΔλ/(λ₀ s)`` speckle sizes
      (``s = λ₀f/(2na)``) between samples; the measured relative error per annulus ε(c)
      (:data:`STEP_ERROR`) times the glare (×2 for the mean model's uncertainty) is a luminance
      error, kept below ``visible_error`` times the local threshold ``TVI(k·(L_bg + G))/k`` (JND)
      at every ρ of the window; ``bounds["wavelengths"]`` is the largest such error, in JND.

    Args:
        source_luminance: the source's photopic luminance, cd/m².
        background_luminance: the photopic luminance around it (also the adaptation level), cd/m².
        pixel_angle: angle subtended by one image pixel, radians.
        image_pixels: the image's larger side in pixels (caps the window).
        spectrum: the source's spectrum.
        eye: the eye; default: :class:`~torchglare.eye.Eye` with the pupil of ``pupil_radius`` or,
            if that is ``None``, the radius the background adapts to.
        source_pixels: the source's area in image pixels.
        background_scotopic: scotopic background luminance (default: the background's photopic
            luminance times D65's S/P ratio).

    Returns:
        :class:`GlarePlan`.
    """
    l_src = _positive(source_luminance, "source_luminance", allow_zero=True)
    theta = _positive(pixel_angle, "pixel_angle")
    if theta >= math.pi / 4:
        raise ParameterError(f"pixel_angle must be below π/4 rad (one pixel), got {pixel_angle!r}")
    area_px = _positive(source_pixels, "source_pixels")
    image_pixels = integer(image_pixels, "image_pixels", what="the image's larger side in pixels (an integer ≥ 1)")
    visible_error = positive(visible_error, "visible_error", what="a positive, finite error in thresholds (JND)")
    max_supersample = integer(max_supersample, "max_supersample")
    max_pupil_size = integer(max_pupil_size, "max_pupil_size", minimum=16,
                             what="a pupil grid size of at least 16 samples (an integer ≥ 16)")
    if eye is None:
        l_bg = _positive(background_luminance, "background_luminance", allow_zero=True)
        eye = Eye(float(pupil_radius)) if pupil_radius is not None else Eye.adapted(max(l_bg, 1e-6))
    scene = _scene(background_luminance, pixel_angle, eye, spectrum, background_scotopic, k_cone, k_rod)
    p = scene.pixel_pitch
    source = {c: l_src * scene.ratio[c] for c in ("cone", "rod")}
    threshold = {c: scene.threshold(c) for c in ("cone", "rod")}
    rho_cap = p * image_pixels * math.sqrt(2)
    radii = torch.cat([torch.tensor([p]), torch.logspace(math.log10(p), math.log10(rho_cap), 400, dtype=torch.float64)[1:]])
    reasons, bounds = {}, {}
    visible, (profiles, glare_profiles) = _visibility(eye, scene, source, threshold, radii, area_px, rod_saturation,
                                                      peak_factor, reasons)
    if not visible:
        return GlarePlan(False, (), eye, spectrum, p, 0.0, None, None, 1, (), {}, reasons)

    receptors = tuple(c for c in ("cone", "rod") if c in visible)
    rho = max(visible[c][0] for c in receptors)
    rho = min(max(rho, 2 * p), rho_cap)
    half = math.ceil(rho / p)
    out = Grid(2 * half + 1, (2 * half + 1) * p)
    lo = min(_RANGE[c][0] for c in receptors)
    hi = max(_RANGE[c][1] for c in receptors)
    lam_min_m = lo / eye.refractive_index
    need_s = band_limited_supersample(p, eye.pupil_radius, lam_min_m, eye.focal_length)
    s = min(need_s, max_supersample)
    bounds["pixel"] = 0.0 if s >= need_s else 1.0 - s / need_s
    reasons["supersample"] = f"{need_s} sub-samples per pixel integrate the band-limited irradiance exactly" + (
        f"; capped at {s}" if s < need_s else "")

    window = float(half * p)
    floor = min(threshold[c] for c in receptors) * visible_error
    flux = max(source[c] for c in receptors) * area_px * p * p  # cd/m² × m² of the source on the retina
    grid = _pupil_grid(eye, window, lam_min_m, lo, flux, floor, visible_error, max_pupil_size, bounds, reasons)
    tail = None
    held = lam_min_m * eye.focal_length / grid.spacing / 2.2  # the half-width a (capped) grid's field of view holds
    if held < 1.5 * p * (1 - 1e-9):
        # not even a 3-pixel window fits (its edge 1.5 pixels out): its sub-samples would take in the field's
        # periodic copies (the light counted many times over: kernels summing to 17-20 at 1.25 mm pixels on a
        # 256² grid; 1.006 with the edge at 1.1 pixels)
        need = pupil_grid_size(eye.pupil_radius, fov_spacing(lam_min_m, eye.focal_length, 3.0 * p, 1.1))
        raise ParameterError(
            f"max_pupil_size={max_pupil_size} is too small for {p * 1e6:.0f} µm retinal pixels: the pupil grid's "
            f"field of view ({lam_min_m * eye.focal_length / grid.spacing * 1e6:.0f} µm) must hold a 3-pixel window "
            f"2.2 times ({3.3 * p * 1e6:.0f} µm); raise max_pupil_size to at least {need}, or use smaller pixels "
            f"(a narrower field of view or more of them)")
    if window > held * (1 + 1e-9):
        # a capped pupil grid's field of view is smaller than the window: its periodic copies would land in the
        # kernel (light gained). Compute what it holds; the tail (extend_psf) continues out to the planned window.
        keep = math.floor(held / p)  # ≥ 1 (checked above)
        tail, out = out, Grid(2 * keep + 1, (2 * keep + 1) * p)
        reasons["window"] = (f"the capped pupil grid's field of view holds ±{keep * p * 1e6:.0f} µm: computed on "
                             f"{out.size} pixels, the tail beyond out to the planned {tail.size}")
        window = keep * p
    bounds["window"] = _fraction_beyond(eye, window, _REFERENCE_WAVELENGTH[receptors[0]])

    # error(ρ) = ε(c(ρ))·G(ρ) against the local threshold TVI(k·(L_bg + G))/k, the JND there
    lam0 = _REFERENCE_WAVELENGTH["cone"]
    speckle = lam0 / eye.refractive_index * eye.focal_length / (2 * eye.pupil_radius)
    inside = radii <= max(window, float(radii[0]))  # a window capped to one pixel still has its first radius
    jnd = []
    for c in receptors:
        g = visible[c][1][inside] * _MODEL_MARGIN
        jnd.append(g / (tvi(scene.k[c] * (scene.background[c] + g), c) / scene.k[c]))
    jnd = torch.stack(jnd).amax(0)
    # needles stand out one by one where a needle's peak (≈ _NEEDLE_PEAK × the ring mean) exceeds the
    # local threshold: out to there they must stay streaks (at most one width per step), floored at _MIN_STREAK
    distinct = radii[inside][jnd / _MODEL_MARGIN * _NEEDLE_PEAK >= 1.0]
    needle_radius = float(distinct.max()) if distinct.numel() else 0.0
    streak = math.inf if needle_radius <= 0 else max(_MIN_STREAK, needle_step(
        needle_radius, eye.pupil_radius, pitch=p, focal_length=eye.focal_length,
        refractive_index=eye.refractive_index, wavelength=lam0))
    step, count, error = wavelength_step(radii[inside], jnd, lam0, speckle, lo, hi, visible_error, streak)
    wavelengths = tuple(float(x) for x in np.linspace(lo, hi, count))
    bounds["wavelengths"] = error
    reasons["wavelengths"] = (f"{count} samples ({(hi - lo) / (count - 1) * 1e9:.3g} nm): needles move ≤ "
                              f"{needle_radius * step / (lam0 * max(speckle, p)):.2g} widths per step out to "
                              f"{needle_radius * 1e6:.0f} µm, where they stand out (streaks, not dots); error ≤ "
                              f"{bounds['wavelengths']:.2g} JND (target {visible_error:g})")
    return GlarePlan(True, receptors, eye, spectrum, p, window, out, grid, s, wavelengths, bounds, reasons, tail=tail,
                     profiles=profiles, glare_profiles=glare_profiles)


def _visibility(eye, scene: _Scene, source, threshold, radii, area_px, rod_saturation, peak_factor, reasons):
    """Per photoreceptor, how far out its glare is seen: ``visible[c] = (ρ_vis, G(radii))`` and the
    per-pixel visibility profile ``profiles[c]`` (for :meth:`GlarePlan.reach`) with the per-pixel glare in
    cd/m² (for :meth:`GlarePlan.glare`); ``reasons`` gets a line each."""
    visible, profiles, glare_profiles = {}, {}, {}
    p = scene.pixel_pitch
    for c in ("cone", "rod"):
        if c == "rod" and scene.rods_saturated(rod_saturation):
            reasons[c] = (f"background saturates the rods ({scene.k['rod'] * scene.background['rod']:.3g} ≥ "
                          f"{rod_saturation:g} cd/m²)")
            continue
        per_pixel = source[c] * p * p * mean_profile(eye, radii, _REFERENCE_WAVELENGTH[c])
        profiles[c] = (radii, per_pixel * peak_factor / threshold[c])
        # in photopic cd/m² (the source's luminance times the channel's spread), whatever the channel
        glare_profiles[c] = (radii, per_pixel / scene.ratio[c] if scene.ratio[c] > 0 else per_pixel * 0.0)
        glare = per_pixel * area_px
        seen = peak_factor * glare >= threshold[c]
        if not bool(seen.any()):
            reasons[c] = (f"glare {float(glare[0]):.3g} cd/m² one pixel out stays below the threshold "
                          f"{threshold[c]:.3g} cd/m² (÷{peak_factor:g})")
            continue
        visible[c] = (float(radii[seen].max()), glare)
        reasons[c] = f"visible out to {visible[c][0] * 1e6:.1f} µm (threshold {threshold[c]:.3g} cd/m²)"
    return visible, (profiles, glare_profiles)


def _pupil_grid(eye, window, lam_min_m, lo, flux, floor, visible_error, max_pupil_size, bounds, reasons) -> Grid:
    """The pupil grid: the CZT field of view λ_m z/Δx must hold the window (2.2× its half-width);
    beyond it, the particles' halos fold back into the window about uniformly. Take the coarsest Δx
    whose folded light stays below ``visible_error`` thresholds of the background."""
    a, f = eye.pupil_radius, eye.focal_length

    def folded(dx: float) -> float:
        fov = lam_min_m * f / dx
        return flux * halo_fraction_beyond(eye, fov / 2, lo) / (fov * fov)

    dx = fov_spacing(lam_min_m, f, 2.0 * window, 1.1)
    while folded(dx) > floor and dx > 0.05e-6:
        dx /= math.sqrt(2)
    size = min(pupil_grid_size(a, dx), max_pupil_size)
    grid = Grid(size, max(size * dx, 2 * a * size / max(size - 4, 1)))  # a capped grid still holds the pupil, ≥ 1 sample spare
    bounds["pupil_aliasing"] = folded(grid.spacing) / floor * visible_error
    reasons["pupil grid"] = (f"Δx = {grid.spacing * 1e6:.3g} µm: field of view {lam_min_m * f / grid.spacing * 1e6:.0f} µm "
                             f"≥ 2.2× the window; particle halos beyond it fold back at "
                             f"{bounds['pupil_aliasing']:.2g} JND")
    return grid


def wavelength_step(radii, jnd, lam0: float, speckle: float, lo: float, hi: float, visible_error: float,
                    streak: float = math.inf):
    """The wavelength-step rule of :func:`plan_glare`, in one place: ``(step, count, error)``.

    A step Δλ moves a needle at ρ by ``c = ρΔλ/(λ₀ s)`` speckle sizes; the measured relative error
    ε(c) (:data:`STEP_ERROR`) times ``jnd`` (the glare in local thresholds, at ``radii``) is the
    error in JND. The coarsest step of :data:`_STEPS` whose error stays ≤ ``visible_error``, the
    number of samples from ``lo`` to ``hi`` it gives, and the error of that sampling. No step is
    coarser than ``streak`` (:func:`~torchglare.spectral.needle_step` at the window's edge), so the
    needles stay streaks wherever they are drawn.
    """

    def step_error(step: float) -> float:
        shift = radii * step / (lam0 * speckle)
        eps = torch.full_like(shift, STEP_ERROR[-1][1])
        for limit, value in reversed(STEP_ERROR):
            eps = torch.where(shift <= limit, torch.full_like(eps, value), eps)
        return float((eps * jnd).max())

    step = min(next((st for st in _STEPS if step_error(st) <= visible_error), _STEPS[-1]), streak)
    count = int(math.ceil((hi - lo) / step - 1e-9)) + 1
    return step, count, step_error((hi - lo) / (count - 1))


def _fraction_beyond(eye: Eye, radius: float, wavelength: float) -> float:
    """Mean-model fraction of the light beyond ``radius`` (pupil Airy tail plus particle halos)."""
    lam = wavelength / eye.refractive_index
    v = 2 * math.pi / lam * eye.pupil_radius * radius / eye.focal_length
    v = torch.tensor(v, dtype=torch.float64)
    pupil = float(torch.special.bessel_j0(v) ** 2 + torch.special.bessel_j1(v) ** 2)
    return pupil + halo_fraction_beyond(eye, radius, wavelength)


def glare_threshold(
    background_luminance: float,
    *,
    pixel_angle: float,
    eye: Eye,
    spectrum="D65",
    background_scotopic: float | None = None,
    k_cone: float = 1.0,
    k_rod: float = 1.0,
    rod_saturation: float = 10.0,
    peak_factor: float = 10.0,
) -> float:
    """The smallest luminance (cd/m²) of a one-pixel source whose glare :func:`plan_glare` finds visible.

    The glare is linear in the source luminance, so the threshold is, over the channels that can
    respond, ``min_c TVI_c / (peak_factor · ratio_c · A_px · max_ρ≥p K_c(ρ))`` — the same test as
    ``plan_glare(...).needs_psf``. ``inf`` when no channel can respond.
    """
    scene = _scene(background_luminance, pixel_angle, eye, spectrum, background_scotopic, k_cone, k_rod)
    p = scene.pixel_pitch
    radii = torch.logspace(math.log10(p), math.log10(p) + 1, 40, dtype=torch.float64)
    best = math.inf
    for c in ("cone", "rod"):
        if c == "rod" and scene.rods_saturated(rod_saturation):
            continue
        t = scene.threshold(c)
        peak = float(mean_profile(eye, radii, _REFERENCE_WAVELENGTH[c]).max())
        if scene.ratio[c] > 0 and peak > 0:
            best = min(best, t / (peak_factor * scene.ratio[c] * p * p * peak))
    return best
