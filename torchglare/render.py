"""Glare on one HDR image with everything a report needs: the display image, the stimulus with glare
as linear RGB, what was planned (and what the caps changed), and the time per stage.

This is what the ``torchglare`` command runs; it is plain library code so that scripts and
notebooks get the same numbers and lines the command prints.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import torch

from .colorimetry import lms_to_rgb_matrix
from .errors import ParameterError
from .eye import Eye

__all__ = ["GlareRun", "reference_white", "run_glare", "uncapped_plan", "describe_run", "timed"]

RELATIVE_PEAK = 100.0  # cd/m²: a brightest pixel below this in a dim scene (exposure 1) gets a note on --exposure


def reference_white(spec, image: torch.Tensor, exposure: float = 1.0) -> tuple[float | None, str]:
    """The ``ref_white`` for :class:`~torchglare.Glare` and a line saying where it came from.

    ``spec`` is ``"auto"`` (the library's rule), ``("percentile", q)`` (the q-th percentile of the
    image's luminance times ``exposure``) or a luminance in cd/m².
    """
    from .pipeline import luminance_of

    if spec == "auto":
        return None, "library rule: only the inner 0.3 of the brightest source's visible glare saturates"
    if isinstance(spec, tuple):
        if spec[0] != "percentile" or not (0 < spec[1] <= 100):
            raise ParameterError(f"ref_white must be 'auto', ('percentile', q) with 0 < q ≤ 100 or cd/m², got {spec!r}")
        y = (luminance_of(image.detach()) * exposure).flatten().to(torch.float64)
        if y.numel() > 4_000_000:  # quantile's limit; a strided sample is plenty
            y = y[:: math.ceil(y.numel() / 4_000_000)]
        value = float(torch.quantile(y, spec[1] / 100.0))
        return max(value, 1e-6), f"the {spec[1]:g}th percentile of the luminance"
    return float(spec), "given"


@dataclass
class GlareRun:
    """What :func:`run_glare` returns.

    Attributes:
        display: ``(3, H, W)`` display RGB.
        hdr: ``(3, H, W)`` the stimulus with glare as linear RGB in cd/m² (the response's input).
        info: the :class:`~torchglare.pipeline.GlareInfo` of the call (plan, sources, timings).
        uncapped: the plan without the caps (``None`` when nothing glares), to say what they changed.
        timings: seconds per stage (``plan``, ``psf``, ``convolve``, ``response``).
        peak: the image's largest luminance (× exposure), cd/m².
    """

    display: torch.Tensor
    hdr: torch.Tensor
    info: object
    uncapped: object = None
    timings: dict = field(default_factory=dict)
    peak: float = math.inf


def uncapped_plan(glare, image: torch.Tensor, plan=None):
    """The plan of ``glare`` for ``image`` ``(3, H, W)`` without its caps.

    ``plan``: the capped plan, if known. When none of the caps bound it (fewer wavelengths, a smaller
    window and a smaller pupil grid than their caps), it is the uncapped plan too and is returned as it
    is; otherwise the plan is made again without caps (about 0.5 s: the planner's mean profiles)."""
    import copy

    if plan is not None and _caps_free(glare, plan):
        return plan
    free = copy.copy(glare)
    free.max_wavelengths, free.max_window, free.max_pupil_size = None, None, 1 << 20
    return free.plan(image[None])


def _caps_free(glare, plan) -> bool:
    """Whether no cap of ``glare`` bound ``plan``: a bound cap leaves its value at the cap (the window at
    ``max_window`` or the odd size below it), so anything below the cap was planned without it."""
    return ((glare.max_wavelengths is None or plan.wavelength_count < glare.max_wavelengths)
            and (glare.max_window is None or plan.out.size < glare.max_window - 1)
            and plan.grid.size < glare.max_pupil_size)


def run_glare(glare, image: torch.Tensor, *, psf=None, threshold: float | None = None) -> GlareRun:
    """Apply ``glare`` (a :class:`~torchglare.Glare`) to one image ``(3, H, W)`` without gradients.

    ``psf`` and ``threshold`` as in :meth:`~torchglare.Glare.forward` (kernels shared by a batch: then
    ``info.plan`` is ``None``)."""
    with torch.no_grad():
        display, info = glare.forward_info(image, psf=psf, threshold=threshold)
    lms = info.stimulus[0, :3]
    m = torch.as_tensor(lms_to_rgb_matrix(), dtype=lms.dtype, device=lms.device)
    hdr = torch.einsum("rc,chw->rhw", m, lms)
    free = uncapped_plan(glare, image, info.plan) if info.plan is not None else None
    from .pipeline.glare import luminance_of

    peak = float(luminance_of(image).max()) * glare.exposure
    return GlareRun(display, hdr, info, free, dict(info.timings), peak)


def _capped_lines(plan, free) -> str:
    capped = []
    if free is not None:
        if free.wavelength_count > plan.wavelength_count:
            capped.append(f"wavelengths {free.wavelength_count} → {plan.wavelength_count} (--max-wavelengths)")
        if free.out.size > plan.out.size:
            capped.append(f"window {free.out.size} → {plan.out.size} pixels computed, the tail beyond (--max-window)")
        if free.grid.size > plan.grid.size:
            capped.append(f"pupil grid {free.grid.size} → {plan.grid.size} (--max-pupil-size; particle halos fold back "
                          f"at {plan.bounds.get('pupil_aliasing', float('nan')):.2g} JND)")
    return "capped: " + ("; ".join(capped) if capped else "nothing (the plan as computed)")


def describe_run(glare, run: GlareRun, why_white: str, timings: dict, *, indent: str = "  ") -> list[str]:
    """The lines that say what ``run`` did: adaptation, sources, plan, caps, references, time."""
    info, p = run.info, run.info.plan
    eye = glare.eye if glare.eye is not None else Eye.adapted(info.adaptation)
    lines = [f"adaptation luminance {info.adaptation:.3g} cd/m² (geometric mean); pupil radius "
             f"{eye.pupil_radius * 1e3:.2f} mm" + ("" if glare.eye is not None else " (adapted)"),
             f"sources: {info.source_pixels} pixels at or above {info.threshold:.3g} cd/m² (where their glare can be seen; "
             f"whole sources from {(glare.source_ramp or 1.0) * info.threshold:.3g} cd/m²)"]
    if glare.exposure == 1.0 and run.peak < RELATIVE_PEAK and info.adaptation < 1.0:
        lines.append(f"note: the brightest pixel is {run.peak:.3g} cd/m², so the eye sees a dim scene (night vision below "
                     f"about 0.1 cd/m²); if the file's values are relative, not cd/m², --exposure X scales them "
                     f"(e.g. --exposure 1000 for daylight)")
    if p is None:
        lines.append("no glare: no pixel is bright enough for its glare to exceed the threshold of the background")
    else:
        lines.append(f"plan: window {p.out.size}² pixels of {p.pixel_pitch * 1e6:.3g} µm (±{p.window_radius * 1e6:.0f} µm), "
                     f"supersample {p.supersample}; pupil grid {p.grid.size}² over {p.grid.width * 1e3:.3g} mm; "
                     f"{p.wavelength_count} wavelengths {p.wavelengths[0] * 1e9:.0f}–{p.wavelengths[-1] * 1e9:.0f} nm; "
                     f"photoreceptors: {', '.join(p.photoreceptors)}")
        dep = info.psf.info.get("depiction") if info.psf is not None else None
        if p.tail is not None:
            lines.append(f"tail: beyond the window, the smooth ensemble-mean profile out to {p.tail.size}² pixels "
                         f"(±{(p.tail.size // 2) * p.pixel_pitch * 1e6:.0f} µm; "
                         + ("its needles continued from the foveal kernel)" if dep else "no needles there)"))
        if dep:
            lines.append(f"depiction fovea: the light per ring is the physical kernel's; along each ring, the needles of "
                         f"the kernel at the fovea's {dep['foveal_pitch'] * 1e6:.2f} µm (0.5 arcmin), each drawn as one "
                         f"display pixel (×{dep['magnification']:.1f} across; --depiction physical for the retinal image)")
        elif glare.depiction == "fovea":
            lines.append("depiction fovea: the display's pixels are as fine as the fovea's, so the physical kernel is drawn")
        if glare.sources == "points":
            lines.append(f"sources as points: {info.points} compact light(s) (≤ {glare.point_size} pixels on a side) keep "
                         f"their shape, each with the whole pattern of a point carrying its light around it, as the paper "
                         f"places its patterns (Sec. 7.3); --sources pixels convolves every source pixel (the retinal image)")
        lines.append(_capped_lines(p, run.uncapped))
    lines.append(f"reference white {info.ref_white:.3g} cd/m² ({why_white}), black {info.ref_black:.3g} cd/m²"
                 + (" (library rule: raised until a dark background shows dark)" if glare.fixed_black is None else ""))
    lines.append("time: " + ", ".join(f"{k} {v:.2f} s" for k, v in timings.items()))
    return [indent + line for line in lines]


def timed(fn, *args, **kwargs):
    """``(fn(*args, **kwargs), seconds)``."""
    t0 = time.perf_counter()
    return fn(*args, **kwargs), time.perf_counter() - t0

