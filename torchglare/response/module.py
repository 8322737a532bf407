"""The whole response stage (Eq. 15–18): :func:`glare_response` and its module twin :class:`GlareResponse`."""

from __future__ import annotations

import functools
from collections.abc import Iterable

import kornia
import torch
from torch import nn

from ..colorimetry import lms_to_rgb_matrix
from ..errors import ParameterError, ShapeError
from ..validation import choice
from ._checks import as_like, check_luminance, check_scalar_or_tensor
from .colour import mix_channels
from .combine import combined_brightness_unchecked
from .display import display_unchecked
from .one_pass import one_pass_response
from .stimulus import _check_rgb, stimulus_from_matrix, stimulus_matrix

__all__ = ["GlareResponse", "glare_response", "ENCODINGS", "DEFAULT_ENCODING", "resolve_encoding"]

SETTINGS = ("k_cone", "k_rod", "rod_saturation", "ref_black", "ref_white")
ENCODINGS = ("auto", "linear", "srgb")
"""The display encodings: display-linear RGB, or the sRGB transfer function on top."""
def _check_encoding(encoding) -> str:
    return choice(encoding, "encoding", ENCODINGS)


DEFAULT_ENCODING = "auto"
"""The one default display encoding of every public entry point (stated here, used everywhere):
``"auto"`` writes each output in the encoding its values already have. Eq. 17–18's values are a
brightness scale — levels of Eq. 15 between the reference black and white, already perceptual —
and are written as they are (``"linear"``, the paper's shader output; the sRGB curve on top would
lift a night road from 0.17 to 0.44). Outputs that are linear light — ``apply_glare`` /
``RandomGlare`` with ``response="linear"``, which add the glare to decoded sRGB input — are sRGB
encoded again, like their input (``"srgb"``). :func:`resolve_encoding` is the rule; ``"linear"``
and ``"srgb"`` force one."""


def resolve_encoding(encoding: str, *, linear_light: bool = False) -> str:
    """``"linear"`` or ``"srgb"``: ``encoding`` itself, or for ``"auto"`` ``"srgb"`` when the values are
    linear light and ``"linear"`` when they are Eq. 17's brightness (:data:`DEFAULT_ENCODING`)."""
    encoding = _check_encoding(encoding)
    if encoding == "auto":
        return "srgb" if linear_light else "linear"
    return encoding


@functools.lru_cache(maxsize=8)
def _lms_to_rgb(colourspace: str) -> torch.Tensor:
    """Eq. 18's matrix as a float64 CPU tensor (computed once per colourspace; read, never written)."""
    return torch.from_numpy(lms_to_rgb_matrix(colourspace))


def _check_stimulus(lms, rod, background, background_rod, check_finite: bool) -> None:
    for name, value, channels in (("lms", lms, 3), ("rod", rod, 1)):
        if not isinstance(value, torch.Tensor) or value.dim() < 3 or value.shape[-3] != channels:
            shape = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
            raise ShapeError(f"{name} must have shape (*, {channels}, H, W), got {shape}")
        check_luminance(name, value, check_finite)
    for name, value in (("background", background), ("background_rod", background_rod)):
        if value is not None:
            check_scalar_or_tensor(name, value, check_finite)


def _display_args(lms, background, background_rod, settings: dict) -> tuple:
    """The settings, cast to ``lms``'s dtype and device, and the backgrounds, in the order of
    ``display_unchecked``'s arguments after the stimulus."""
    s = {name: as_like(settings[name], lms).to(dtype=lms.dtype, device=lms.device) for name in SETTINGS}
    return (s["ref_black"], s["ref_white"], 0.0 if background is None else background, background_rod,
            s["k_cone"], s["k_rod"], s["rod_saturation"])


def _respond(lms, rod, background, background_rod, settings: dict, matrix: torch.Tensor, encoding: str,
             check_finite: bool) -> torch.Tensor:
    """Eq. 16–18 on checked inputs; ``settings`` maps :data:`SETTINGS` to tensors or numbers."""
    args = _display_args(lms, background, background_rod, settings)
    if check_finite:
        black, white = args[0], args[1]
        sensitivities = args[4:]
        span = combined_brightness_unchecked(white, white, *sensitivities) - combined_brightness_unchecked(
            black, black, *sensitivities
        )
        if not bool((span > 0).all()):
            raise ParameterError("ref_white must have a higher combined brightness than ref_black")
    if torch.compiler.is_compiling():
        rgb = _fused(lms, rod, args, matrix)
    else:
        names = ("ref_black", "ref_white", "background", "background_rod", "k_cone", "k_rod", "rod_saturation")
        rgb = one_pass_response(lms, rod, matrix, encoding, **dict(zip(names, args)))
        if rgb is not None:  # a float32 CPU frame without gradient: the sRGB curve is applied too
            return rgb
        rgb = mix_channels(matrix, display_unchecked(lms, rod, *args)[0])
    if encoding == "srgb":
        rgb = kornia.color.linear_rgb_to_rgb(rgb)
    return rgb


def _fused(lms: torch.Tensor, rod: torch.Tensor, args: tuple, matrix: torch.Tensor) -> torch.Tensor:
    """The same computation written per channel, so that torch.compile's code generator can
    produce one loop over pixels (Eq. 17 for L, M and S, then Eq. 18) without storing the
    brightness of each channel and reading it back for the 3×3 mix."""

    def channel(x, c: int):  # channel c of anything that broadcasts with (*, 3, H, W), as (*, H, W)
        if isinstance(x, torch.Tensor) and x.dim() >= 3:
            return x[..., c if x.shape[-3] == 3 else 0, :, :]
        return x

    values = [display_unchecked(channel(lms, c), channel(rod, c), *(channel(a, c) for a in args))[0] for c in range(3)]
    m = matrix.to(dtype=lms.dtype)
    return torch.stack([sum(m[i, j] * values[j] for j in range(3)) for i in range(3)], dim=-3)


def glare_response(
    lms: torch.Tensor,
    rod: torch.Tensor,
    background: float | torch.Tensor | None = None,
    ref_black: float | torch.Tensor = 0.0,
    ref_white: float | torch.Tensor = 100.0,
    *,
    background_rod: float | torch.Tensor | None = None,
    k_cone: float | torch.Tensor = 1.0,
    k_rod: float | torch.Tensor = 1.0,
    rod_saturation: float | torch.Tensor = 10.0,
    colourspace: str = "sRGB",
    encoding: str = DEFAULT_ENCODING,
    check_finite: bool = True,
) -> torch.Tensor:
    """Display RGB of cone stimulus ``lms`` and rod stimulus ``rod`` (cd/m²): Eq. 16 brightness,
    Eq. 17 lerp between reference black and white, Eq. 18 LMS → RGB, then the ``encoding``.

    The functional twin of :class:`GlareResponse` (same settings, same result); the arguments are
    those of :meth:`GlareResponse.forward` and of :class:`GlareResponse` (see there).

    Shape:
        - ``lms``: ``(*, 3, H, W)`` cone stimulus, cd/m².
        - ``rod``: ``(*, 1, H, W)`` rod stimulus, scotopic cd/m².
        - Output: ``(*, 3, H, W)`` display RGB.

    Example:
        >>> lms, rod = torch.full((1, 3, 2, 2), 100.0), torch.full((1, 1, 2, 2), 100.0)
        >>> glare_response(lms, rod, ref_white=100.0).mean().item()  # doctest: +ELLIPSIS
        1.0...
    """
    _check_encoding(encoding)
    settings = dict(k_cone=k_cone, k_rod=k_rod, rod_saturation=rod_saturation, ref_black=ref_black, ref_white=ref_white)
    for name, value in settings.items():  # numbers always; tensors when check_finite (a host synchronisation)
        check_scalar_or_tensor(name, value, check_finite or not isinstance(value, torch.Tensor))
    if (check_finite or not isinstance(rod_saturation, torch.Tensor)) and not bool((torch.as_tensor(rod_saturation) > 0).all()):
        raise ParameterError(f"rod_saturation must be positive (cd/m²), got {rod_saturation}")
    for name, k in (("k_cone", k_cone), ("k_rod", k_rod)):
        if (check_finite or not isinstance(k, torch.Tensor)) and not bool((torch.as_tensor(k) >= 0).all()):
            raise ParameterError(f"{name} must be a sensitivity ≥ 0, got {k}")
    _check_stimulus(lms, rod, background, background_rod, check_finite)
    matrix = _lms_to_rgb(colourspace).to(lms.device)
    return _respond(lms, rod, background, background_rod, settings, matrix, encoding, check_finite)


class GlareResponse(nn.Module):
    """Retinal stimulus (cd/m²) → display RGB: Eq. 16 brightness, Eq. 17 lerp, Eq. 18 LMS → RGB.

    Holds the sensitivities ``k_cone`` and ``k_rod``, the rod bleaching ceiling, the reference
    black and white (luminances in cd/m²; numbers or tensors that broadcast with the image, e.g.
    ``(3, 1, 1)`` per channel or ``(B, 1, 1, 1)`` per image) as buffers, or as ``nn.Parameter`` for
    the names in ``learnable``. Numbers are held in float64 and tensors as given; everything is
    cast to the input's dtype in ``forward`` (so a float64 input sees the settings unrounded).
    Also held, as non-persistent float64 buffers, are the LMS → RGB matrix of Eq. 18
    (:func:`torchglare.colorimetry.lms_to_rgb_matrix`: equal LMS gives equal RGB) and the
    RGB → (L, M, S, rod) matrix of :func:`~torchglare.response.stimulus_matrix` used by
    :meth:`forward_rgb`.

    Args:
        ref_black: luminance shown as 0, cd/m².
        ref_white: luminance shown as 1, cd/m².
        k_cone: cone sensitivity (≥ 0).
        k_rod: rod sensitivity (≥ 0).
        rod_saturation: rod stimulus ceiling (bleaching), cd/m².
        colourspace: RGB colourspace of the output (and of :meth:`forward_rgb`'s input), any of
            colour-science's ``RGB_COLOURSPACES``.
        encoding: ``"auto"`` (the default, :data:`DEFAULT_ENCODING`) or ``"linear"``: the display values
            of Eq. 17–18 as they are, 1 at reference white; ``"srgb"``: the sRGB transfer function
            (:func:`kornia.color.linear_rgb_to_rgb`) on top. Nothing is clamped in any case.
        learnable: ``True`` for all of the five settings above, or an iterable of their names, to
            hold them as ``nn.Parameter`` (learnt sensitivities should stay ≥ 0: negative stimulus
            counts as 0).
        check_finite: check every call's inputs for NaN/inf (``ValueError`` naming the argument)
            and ``B(ref_white) > B(ref_black)``. Each check is one reduction and one host
            synchronisation (a graph break under ``torch.compile``); set ``False`` inside
            training loops and for ``torch.compile(fullgraph=True)``. Under ``torch.compile`` the
            stage is written per channel so that it compiles to one loop over the pixels. Eagerly on
            the CPU, a float32 frame of more than 16384 pixels that needs no gradient, with settings
            and background that are numbers (or one per image), takes one sweep over cache-sized pixel blocks
            (:mod:`~torchglare.response.one_pass`; brightness by the chord table of
            :mod:`~torchglare.response.brightness_table`, within 7e-5 levels of the fit): 2–3× faster;
            it differs from the exact path by that bound carried through Eq. 17–18 (8e-6 of display
            white for references 90 levels apart).

    Shape:
        - ``lms``: ``(*, 3, H, W)`` cone stimulus, cd/m².
        - ``rod``: ``(*, 1, H, W)`` rod stimulus, scotopic cd/m².
        - Output: ``(*, 3, H, W)`` display RGB.

    Example:
        >>> response = GlareResponse(ref_black=0.0, ref_white=100.0, encoding="srgb")
        >>> image = torch.rand(2, 3, 64, 64) * 1e3     # linear sRGB, cd/m²
        >>> response.forward_rgb(image).shape
        torch.Size([2, 3, 64, 64])
    """

    def __init__(
        self,
        ref_black: float | torch.Tensor = 0.0,
        ref_white: float | torch.Tensor = 100.0,
        *,
        k_cone: float | torch.Tensor = 1.0,
        k_rod: float | torch.Tensor = 1.0,
        rod_saturation: float | torch.Tensor = 10.0,
        colourspace: str = "sRGB",
        encoding: str = DEFAULT_ENCODING,
        learnable: bool | Iterable[str] = False,
        check_finite: bool = True,
    ) -> None:
        super().__init__()
        _check_encoding(encoding)
        if learnable is True:
            learn = set(SETTINGS)
        elif learnable is False:
            learn = set()
        else:
            learn = set(learnable)
            unknown = learn - set(SETTINGS)
            if unknown:
                raise ParameterError(f"learnable names must be among {SETTINGS}, got {sorted(unknown)}")
        values = dict(
            k_cone=k_cone, k_rod=k_rod, rod_saturation=rod_saturation, ref_black=ref_black, ref_white=ref_white
        )
        for name, value in values.items():
            check_scalar_or_tensor(name, value, True)
            if isinstance(value, torch.Tensor):
                tensor = value.detach().clone()
                if not tensor.is_floating_point():
                    tensor = tensor.to(torch.get_default_dtype())
            else:
                tensor = torch.tensor(float(value), dtype=torch.float64)
            if name in learn:
                setattr(self, name, nn.Parameter(tensor))
            else:
                self.register_buffer(name, tensor)
        if not bool((self.rod_saturation > 0).all()):
            raise ParameterError(f"rod_saturation must be positive (cd/m²), got {rod_saturation}")
        for name in ("k_cone", "k_rod"):  # learnt ones may drift below 0 later (counted as 0 then), not start there
            if not bool((getattr(self, name).detach() >= 0).all()):
                raise ParameterError(f"{name} must be a sensitivity ≥ 0, got {values[name]}")
        self.colourspace = colourspace
        self.encoding = encoding
        self.check_finite = check_finite
        self.register_buffer("lms_to_rgb", torch.from_numpy(lms_to_rgb_matrix(colourspace)), persistent=False)
        self.register_buffer("rgb_to_stimulus", stimulus_matrix(colourspace), persistent=False)

    def forward(
        self,
        lms: torch.Tensor,
        rod: torch.Tensor,
        background: float | torch.Tensor | None = None,
        *,
        background_rod: float | torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Display RGB of cone stimulus ``lms`` and rod stimulus ``rod`` (cd/m²).

        Args:
            lms: ``(*, 3, H, W)`` cone stimulus (e.g. image ⊛ PSF), cd/m².
            rod: ``(*, 1, H, W)`` rod stimulus, scotopic cd/m².
            background: environment luminance L_env added to every cone channel (a number, or a
                tensor broadcasting with ``lms``, per channel allowed) and, as Eq. 17 is printed,
                to the rod stimulus unless ``background_rod`` is given.
            background_rod: the environment's scotopic luminance, added to ``rod`` instead.

        Returns:
            ``(*, 3, H, W)`` display RGB, 0 at reference black and 1 at reference white (before
            the optional sRGB encoding).
        """
        _check_stimulus(lms, rod, background, background_rod, self.check_finite)
        return self._respond(lms, rod, background, background_rod)

    def _respond(self, lms, rod, background, background_rod) -> torch.Tensor:
        settings = {name: getattr(self, name) for name in SETTINGS}
        return _respond(lms, rod, background, background_rod, settings, self.lms_to_rgb, self.encoding, self.check_finite)

    def forward_rgb(self, image: torch.Tensor, background: float | torch.Tensor | None = None) -> torch.Tensor:
        """Display RGB of a linear-RGB HDR image in cd/m² (in this module's ``colourspace``).

        The cone and rod stimulus are derived with :func:`~torchglare.response.rgb_to_stimulus`'s
        matrix. ``background`` is linear RGB in cd/m² too (a number or a 1-channel tensor is a
        grey); it is converted the same way, so its scotopic luminance is its own, not its
        photopic one.
        """
        _check_rgb(image)
        check_luminance("image", image, self.check_finite)
        lms, rod = stimulus_from_matrix(self.rgb_to_stimulus, image)
        if background is None:
            return self._respond(lms, rod, None, None)
        check_scalar_or_tensor("background", background, self.check_finite)
        if isinstance(background, torch.Tensor) and background.dim() >= 3 and background.shape[-3] == 3:
            bg_lms, bg_rod = stimulus_from_matrix(self.rgb_to_stimulus, background.to(image.dtype))
        else:
            scotopic_per_grey = self.rgb_to_stimulus[3].sum().to(image.dtype)
            bg_lms = background
            bg_rod = background * scotopic_per_grey
        return self._respond(lms, rod, bg_lms, bg_rod)

    def extra_repr(self) -> str:
        return f"colourspace={self.colourspace!r}, encoding={self.encoding!r}, check_finite={self.check_finite}"
