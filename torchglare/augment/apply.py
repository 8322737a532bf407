"""Glare on a batch of images with per-sample kernels: the work of :class:`~torchglare.augment.RandomGlare`."""

from __future__ import annotations

import math
import numbers

import torch

from ..errors import ParameterError, ShapeError
from ..validation import choice
from ..colorimetry import lms_to_rgb_matrix
from ..pipeline.point_sources import POINT_SIZE, PointSources
from ..pipeline.sources import add_glare, clamp_unit
from ..pipeline.source_weight import source_ramp
from ..response import DEFAULT_ENCODING, ENCODINGS, glare_response, resolve_encoding
from ..response.colour import mix_channels
from ..response.srgb_table import srgb_curve
from ..response.stimulus import stimulus_matrix

__all__ = ["apply_glare", "source_weight", "check_ldr_input", "desaturate", "GAMUTS", "MODES", "OUTPUTS", "RESPONSES", "ENCODINGS",
           "LDR_TOLERANCE"]

MODES = ("ldr", "hdr")
SOURCES = ("points", "pixels")
GAMUTS = ("keep", "desaturate")
OUTPUTS = ("display", "hdr")
RESPONSES = ("linear", "brightness")
LDR_TOLERANCE = 0.01  # LDR input may leave [0, 1] by this much (rounding, interpolation overshoot)


def source_weight(r: torch.Tensor, threshold) -> torch.Tensor:
    """LDR source weight ``w = smoothstep((r − t) / (1 − t))``: 0 up to the threshold ``t``, 1 at ``r = 1``.

    ``smoothstep(s) = s²(3 − 2s)`` on ``s`` clamped to [0, 1]: continuous with its first derivative, so
    the output is differentiable at the threshold and at 1.0 (clipped highlights, whose channels tie,
    have ``dw/dr = 0``), and the gradient through the weight is in the graph.

    Shape:
        ``r``: ``(*, 1, H, W)``; ``threshold`` a number or broadcastable tensor; output like ``r``.
    """
    s = ((r - threshold) / (1.0 - threshold).clamp_min(1e-6)).clamp(0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def desaturate(rgb: torch.Tensor, luminance_row: torch.Tensor) -> torch.Tensor:
    """Linear RGB ``(B, 3, H, W)`` brought into the gamut: a pixel with a negative channel is moved
    towards the grey of its own luminance ``Y = row · rgb`` until its smallest channel is 0
    (``Y + t·(rgb − Y)``, ``t = Y / (Y − min_c rgb)``), so ``Y`` is kept; a pixel with ``Y ≤ 0``
    becomes 0. Pixels without a negative channel are returned as they are."""
    y = torch.einsum("c,bchw->bhw", luminance_row.to(dtype=rgb.dtype, device=rgb.device), rgb).unsqueeze(1)
    low = rgb.amin(dim=1, keepdim=True)
    outside = low < 0
    t = torch.where(outside & (y > 0), y / (y - low).clamp_min(torch.finfo(rgb.dtype).tiny), torch.ones_like(y))
    mapped = torch.where(y > 0, y + t * (rgb - y), torch.zeros_like(rgb))
    return torch.where(outside, mapped, rgb)


def check_ldr_input(image: torch.Tensor, *, mode: str, check_finite: bool = True) -> None:
    """Refuse what would silently turn into NaN or white: integer images, NaN/inf, and LDR values
    outside [0, 1] by more than :data:`LDR_TOLERANCE` (``check_finite=False`` skips the value checks)."""
    if not image.is_floating_point():
        hint = " (pass image.float() / 255)" if image.dtype == torch.uint8 else ""
        raise ShapeError(f"image must be floating point, got {image.dtype}{hint}")
    if not check_finite or image.numel() == 0:
        return
    with torch.no_grad():
        lo, hi = (float(v) for v in torch.aminmax(image))  # one pass; NaN and ±inf show in its ends
        if not (math.isfinite(lo) and math.isfinite(hi)):
            bad = int((~torch.isfinite(image)).sum())
            raise ValueError(f"image holds {bad} NaN or inf values (pass check_finite=False to skip this check)")
        if mode == "ldr":
            if lo < -LDR_TOLERANCE or hi > 1.0 + LDR_TOLERANCE:
                why = (" — is it in 0–255? divide it by 255" if hi > 10.0 else
                       " — is it linear HDR? pass mode='hdr'" if hi > 1.0 + LDR_TOLERANCE else "")
                raise ValueError(f"mode='ldr' needs display values in [0, 1], got values in [{lo:.4g}, {hi:.4g}]{why}"
                                 " (pass check_finite=False to skip this check)")


def _per_sample(value, like: torch.Tensor, name: str) -> torch.Tensor:
    """A number or a ``(B,)`` tensor as ``(B, 1, 1, 1)`` (or a scalar tensor) in ``like``'s dtype and device."""
    if isinstance(value, torch.Tensor):
        if value.ndim == 0:
            return value.to(dtype=like.dtype, device=like.device)
        if value.ndim != 1 or value.shape[0] not in (1, like.shape[0]):
            raise ShapeError(f"{name} must be a number or a ({like.shape[0]},) tensor, got shape {tuple(value.shape)}")
        return value.to(dtype=like.dtype, device=like.device).view(-1, 1, 1, 1)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name} must be a number or a tensor, got {type(value).__name__}")
    return torch.tensor(float(value), dtype=like.dtype, device=like.device)


def _luminance_row(like: torch.Tensor) -> torch.Tensor:
    """sRGB's luminance row ``Y = row · rgb`` (colour-science's RGB → XYZ matrix), like ``like``."""
    import colour

    return torch.as_tensor(colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ[1], dtype=like.dtype, device=like.device)


check_choice = choice  # the shared check (torchglare.validation.choice), under the name RandomGlare imports


def _points(stim: torch.Tensor, weight: torch.Tensor, sources: str, point_size: int) -> PointSources | None:
    """The compact highlights (``sources="points"``): components of the source weight, centred on their light."""
    if sources != "points":
        return None
    with torch.no_grad():
        light = weight.detach() * stim.detach()[:, :2].mean(dim=1, keepdim=True)  # (L + M)/2: Y of grey light
        if not bool((light > 0).any()):
            return None
        return PointSources(light, float(light[light > 0].min()), point_size)


def apply_glare(
    image: torch.Tensor,
    kernels: torch.Tensor,
    *,
    mode: str = "ldr",
    output: str = "display",
    response: str | None = None,
    encoding: str = DEFAULT_ENCODING,
    exposure: float = 1.0,
    white_luminance=100.0,
    source_threshold=0.9,
    source_gain=100.0,
    k_cone=1.0,
    k_rod=1.0,
    ref_white_scale=1.0,
    ref_black_scale=0.0,
    rod_saturation: float = 10.0,
    matrices: tuple[torch.Tensor, torch.Tensor] | None = None,
    check_finite: bool = True,
    source_gradient: bool = True,
    gamut: str = "keep",
    sources: str = "points",
    point_size: int = POINT_SIZE,
) -> torch.Tensor:
    """Add glare to ``image`` with one energy-normalised kernel set per sample (Eq. 13–14 stimulus ⊛ PSF).

    1. To retinal stimulus. ``mode="ldr"``: the image is a display image in [0, 1] (clamped), sRGB
       encoded; the inverse display is kornia's :func:`~kornia.color.rgb_to_linear_rgb` (by its chord table
       without a gradient, :func:`~torchglare.response.srgb_table.srgb_curve`, within 10⁻⁶ relative), then
       display white (1.0) stands for ``white_luminance`` cd/m². ``mode="hdr"``: the image is linear
       RGB and ``image · exposure`` is in cd/m². Then :func:`~torchglare.response.stimulus_matrix`
       gives L, M, S (and rod) stimulus.
    2. Sources. Per pixel, ``r`` is the largest channel relative to white (LDR: the encoded value;
       HDR: ``max_c(image·exposure) / white_luminance``). LDR: a pixel's weight rises smoothly
       (:func:`source_weight`, a smoothstep) from 0 at ``r = source_threshold`` to 1 at ``r = 1``
       (clipped highlights, whose true luminance the picture lost, are light sources), and its
       dependence on the pixel is in the graph (``source_gradient=False`` holds it fixed instead);
       HDR: the weight rises from 0 at ``r = source_threshold`` to 1 at 4× it, smoothly in ``ln r``
       (:func:`~torchglare.pipeline.source_weight.source_ramp`, as ``Glare``'s sources: a step turned a
       noisy gradient through the threshold into single white and dark pixels), in the graph unless
       ``source_gradient=False``.
    3. ``glared = kernels ⊛ (w · source_gain · stimulus) + (1 − w) · stimulus``: zero-padded FFT
       convolution (:func:`~torchglare.pipeline.fft_convolve`), each channel's total kept but for
       the kernels' ``outside`` fractions and the light that leaves the picture. Pixels more than
       about 1.25 kernel half-widths from every source are left as they are (not even the FFT's
       round-off reaches them).
    4. Back. ``output="hdr"``: linear RGB of the glared cone stimulus (LMS → RGB, Eq. 18's matrix) in
       the input's own linear scale (LDR: 1 = white, not clamped; HDR: divided by ``exposure``).
       The glared L, M, S stimulus is never negative, but its RGB can be: the L, M and S kernels
       differ (the pattern's size scales with wavelength), so around a saturated source the glare
       has colours outside the RGB gamut (a red source: negative G and B in the fringe where its
       M and S light reaches farther than its L light). ``gamut="keep"`` returns them (linear RGB,
       like EXR photographs, may be negative); ``gamut="desaturate"`` moves such pixels towards
       the grey of their own luminance until no channel is negative (:func:`desaturate`: the
       luminance is kept, the chroma reduced).
       ``output="display"``: ``response="linear"`` shows the glared image linearly between
       reference black and white (``ref_black_scale``, ``ref_white_scale`` × ``white_luminance``), so
       pixels away from the sources come back as they came in; ``response="brightness"`` is the
       paper's response (Eq. 16–18, :func:`torchglare.response.display`: brightness with the
       sensitivities ``k_cone``, ``k_rod`` and the rod ceiling: :func:`~torchglare.response.glare_response`,
       the response :class:`~torchglare.Glare` uses). Clamped to [0, 1]; the default ``encoding="auto"``
       (:data:`~torchglare.response.DEFAULT_ENCODING`) sRGB-encodes the linear response's output,
       like its input, and leaves the brightness response's as Eq. 17–18 give it; ``"srgb"`` and
       ``"linear"`` force one.

    Every setting after ``exposure`` is a number or a ``(B,)`` tensor (one value per sample).
    Differentiable with respect to ``image``: the gradient matches finite differences wherever the
    output is differentiable (LDR: everywhere inside [0, 1], the threshold and 1.0 included, where
    it is the derivative from inside the range; HDR: off the threshold). Clamps pass the gradient on
    their closed range and stop it outside.

    Args:
        image: ``(B, 3, H, W)`` RGB.
        kernels: ``(B, C, M, M)`` per-sample or ``(C, M, M)`` shared kernels in the order L, M, S,
            rod (``C = 4``; ``C = 3`` is enough unless ``response="brightness"``).
        mode, output, response, encoding: see above (``response`` default: ``"linear"`` for LDR,
            ``"brightness"`` for HDR; ignored for ``output="hdr"``).
        matrices: the ``(4, 3)`` RGB → stimulus and ``(3, 3)`` LMS → RGB matrices, if held by the caller.
        check_finite: refuse NaN/inf and (LDR) values outside [0, 1] by more than
            :data:`LDR_TOLERANCE` with a ``ValueError`` naming the likely cause; ``False`` skips it.
        source_gradient: let the gradient flow through the source weight (the true derivative).
        gamut: ``"keep"`` or ``"desaturate"`` out-of-gamut glare of ``output="hdr"`` (step 4).
        sources: ``"points"`` (default): each compact highlight (at most ``point_size`` pixels on a side)
            keeps its shape and gets the whole pattern of a point carrying its light around it
            (:mod:`torchglare.pipeline.point_sources`: a starburst, not the needles averaged over the
            highlight's width); ``"pixels"``: every source pixel convolved.

    Raises:
        ValueError: a bad setting, an integer image, NaN/inf values (in the image or the kernels), or LDR
            values out of range.

    Returns:
        ``(B, 3, H, W)`` in ``image``'s dtype.
    """
    check_choice(mode, "mode", MODES)
    check_choice(output, "output", OUTPUTS)
    response = ("linear" if mode == "ldr" else "brightness") if response is None else response
    check_choice(response, "response", RESPONSES)
    check_choice(encoding, "encoding", ENCODINGS)
    check_choice(gamut, "gamut", GAMUTS)
    check_choice(sources, "sources", SOURCES)
    if not isinstance(image, torch.Tensor) or image.ndim != 4 or image.shape[1] != 3:
        shape = tuple(image.shape) if isinstance(image, torch.Tensor) else type(image).__name__
        raise ShapeError(f"image must have shape (B, 3, H, W), got {shape}")
    check_ldr_input(image, mode=mode, check_finite=check_finite)
    rods = output == "display" and response == "brightness"
    channels = 4 if rods else 3
    if kernels.ndim not in (3, 4) or kernels.shape[-3] < channels or kernels.shape[-1] != kernels.shape[-2]:
        raise ShapeError(f"kernels must have shape (B, {channels} or 4, M, M) or ({channels}, M, M), got {tuple(kernels.shape)}")
    if check_finite and not bool(torch.isfinite(kernels.detach()).all()):
        raise ValueError("kernels hold NaN or inf values (pass check_finite=False to skip this check)")
    work = image.dtype if image.dtype in (torch.float32, torch.float64) else torch.float32
    x = image.to(work)
    if matrices is None:
        matrices = (stimulus_matrix(), torch.from_numpy(lms_to_rgb_matrix()))
    to_stim = matrices[0][:channels].to(dtype=work, device=x.device)
    to_rgb = matrices[1].to(dtype=work, device=x.device)
    white = _per_sample(white_luminance, x, "white_luminance")
    threshold = _per_sample(source_threshold, x, "source_threshold")

    if mode == "ldr":
        x = clamp_unit(x)
        w = source_weight(x.amax(dim=-3, keepdim=True), threshold) if source_gradient else \
            source_weight(x.detach().amax(dim=-3, keepdim=True), threshold)
        linear = srgb_curve(x, inverse=True)
        cd = linear.mul_(white) if not (linear.requires_grad or white.requires_grad) else linear * white
    else:
        cd = x * float(exposure) if exposure != 1.0 else x
        r = cd.amax(dim=-3, keepdim=True)
        w = source_ramp(r if source_gradient else r.detach(), threshold * white)
    stim = mix_channels(to_stim, cd)
    glared = add_glare(stim, kernels[..., :channels, :, :], w, gain=_per_sample(source_gain, x, "source_gain"),
                       far_round_off=False, points=_points(stim, w, sources, point_size))

    if output == "hdr":
        rgb = mix_channels(to_rgb, glared[:, :3])
        if gamut == "desaturate":
            rgb = desaturate(rgb, _luminance_row(x))
        out = rgb / white if mode == "ldr" else (rgb / float(exposure) if exposure != 1.0 else rgb)
        return out.to(image.dtype)
    black = _per_sample(ref_black_scale, x, "ref_black_scale") * white
    top = _per_sample(ref_white_scale, x, "ref_white_scale") * white
    if response == "brightness":  # the response stage itself (Eq. 16–18 and the encoding), then the clamp
        rgb = glare_response(glared[:, :3], glared[:, 3:], ref_black=black, ref_white=top,
                             k_cone=_per_sample(k_cone, x, "k_cone"), k_rod=_per_sample(k_rod, x, "k_rod"),
                             rod_saturation=float(rod_saturation), encoding=encoding, check_finite=False)
        return clamp_unit(rgb).to(image.dtype)
    rgb = clamp_unit((mix_channels(to_rgb, glared) - black) / (top - black))
    if resolve_encoding(encoding, linear_light=True) == "srgb":  # linear light: sRGB again, like the input
        rgb = srgb_curve(rgb)
    return rgb.to(image.dtype)
