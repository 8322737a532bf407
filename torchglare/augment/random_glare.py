"""``RandomGlare``: physically based eye glare as a kornia intensity augmentation."""

from __future__ import annotations

import math
import numbers
from typing import Any

import torch
from kornia.augmentation import IntensityAugmentationBase2D

from ..errors import ParameterError, ShapeError
from ..cache import MemoCache
from ..colorimetry import lms_to_rgb_matrix
from ..eye.pupil import MAX_PUPIL_RADIUS, MIN_PUPIL_RADIUS
from ..response import DEFAULT_ENCODING, ENCODINGS
from ..response.stimulus import stimulus_matrix
from ..pipeline.point_sources import POINT_SIZE
from .apply import GAMUTS, MODES, OUTPUTS, RESPONSES, SOURCES, apply_glare, check_choice, check_ldr_input
from .bank import PSFBank
from .generator import GlareGenerator, parameter_range

__all__ = ["RandomGlare"]

_DEFAULT_GAIN = {"ldr": (10.0, 1000.0), "hdr": (1.0, 1.0)}
_DEFAULT_THRESHOLD = {"ldr": (0.85, 0.95), "hdr": (1.0, 1.0)}
_TOLERANCE = 1e-9  # metres, for matching bank radii to the pupil_radius range


class RandomGlare(IntensityAugmentationBase2D):
    r"""Add the glare an eye would see around the light sources of an image (Sun & Baranoski 2025).

    Per sample, with probability ``p``: a PSF bank entry (pupil radius, particle seed and density)
    and the scalar settings below are drawn, the image is turned into retinal stimulus, its
    sources are convolved with the entry's L, M, S (and rod) kernels and the result is shown again
    (:func:`~torchglare.augment.apply_glare` describes each step). A batch costs FFT convolutions
    only: the kernels come from a :class:`~torchglare.augment.PSFBank`, computed once and cached on
    disk, loaded on first use (in each process).

    Random parameters (per sample; a number fixes one; ``same_on_batch=True`` shares one draw;
    replay with ``params=``):

    ============================  =====================  ======================================================
    name                          default                meaning
    ============================  =====================  ======================================================
    ``pupil_radius``              (0.75e-3, 4e-3) m      bank entries whose radius lies in it, drawn uniformly
    ``area_fraction``             (0, 1)                 ... and whose particle density lies in it
    ``source_gain``               LDR (10, 1000), log;   factor on the sources' light (LDR: the lost luminance
                                  HDR 1                  of clipped highlights)
    ``source_threshold``          LDR (0.85, 0.95);      relative level where sources begin (LDR: ramp up to
                                  HDR 1                  1.0; HDR: from ``max_c = t·white_luminance``, ramp
                                                         up to 4× it)
    ``white_luminance``           100 cd/m², log         what display white stands for (LDR input, outputs)
    ``k_cone``, ``k_rod``         1, log                 sensitivities of Eq. 16 (``response="brightness"``)
    ``ref_white_scale``           1, log                 reference white ÷ ``white_luminance``
    ``ref_black_scale``           0                      reference black ÷ ``white_luminance``
    ============================  =====================  ======================================================

    The drawn values are in ``params`` (``psf_index`` for the entry; the bank's
    :attr:`~PSFBank.entries` gives its pupil radius, seed and density).

    LDR input (``mode="ldr"``, the default) is assumed to be sRGB-encoded display RGB in [0, 1]
    (clamped) whose white stands for ``white_luminance`` cd/m², and whose clipped pixels hide
    sources ``source_gain`` times brighter. HDR input (``mode="hdr"``) is linear RGB;
    ``image · exposure`` is in cd/m², and is not clamped. Display output is clamped to [0, 1]
    (kornia's unit-range convention: the gradient passes inside the range); HDR output is not.
    Samples the ``p`` gate skips are not computed and come back bitwise.

    Args:
        bank: the PSF bank (default :class:`PSFBank` ``()``; see its cost in the README).
        mode: ``"ldr"`` or ``"hdr"`` input.
        output: ``"display"`` (RGB in [0, 1], ``encoding`` applied) or ``"hdr"`` (linear RGB with
            glare in the input's linear scale, no response; LDR: 1 = white, unclamped).
        response: ``"linear"`` (default for LDR: pixels far from sources come back as they came in)
            or ``"brightness"`` (default for HDR: the paper's Eq. 16–18 response).
        encoding: ``"auto"`` (default, :data:`~torchglare.response.DEFAULT_ENCODING`: the linear response's
            output sRGB encoded, like the input; the brightness response's as Eq. 17–18 give it),
            ``"srgb"`` or ``"linear"``.
        exposure: HDR input's factor to cd/m².
        rod_saturation: rod ceiling of Eq. 16, cd/m².
        pupil_radius, area_fraction, source_gain, source_threshold, white_luminance, k_cone, k_rod,
        ref_white_scale, ref_black_scale: ranges (a number, or ``(low, high)``) of the table above.
        same_on_batch: one draw for the whole batch.
        p: probability of applying the glare to each sample.
        keepdim: keep a ``(3, H, W)`` input's shape.
        check_finite: refuse, with a ``ValueError`` naming the likely cause, NaN/inf pixels and LDR
            values outside [0, 1] by more than :data:`~torchglare.augment.apply.LDR_TOLERANCE`
            (0–255 images, HDR images given as LDR); ``False`` skips the check. Integer images are
            always refused (pass ``image.float() / 255``).
        gamut: ``output="hdr"`` only: ``"keep"`` returns the negative RGB values of out-of-gamut glare
            (saturated sources: the L, M, S kernels differ); ``"desaturate"`` maps them into the
            gamut, keeping each pixel's luminance (:func:`~torchglare.augment.apply.desaturate`).
        sources, point_size: ``"points"`` (default): each compact highlight (at most ``point_size``
            pixels on a side) gets the whole pattern of a point carrying its light, a starburst;
            ``"pixels"``: every source pixel convolved (see :func:`~torchglare.augment.apply_glare`).

    Shape:
        - Input: ``(B, 3, H, W)`` or ``(3, H, W)``.
        - Output: ``(B, 3, H, W)`` (``(3, H, W)`` with ``keepdim=True``), the input's dtype and device.

    Example:
        >>> bank = PSFBank(pupil_radii=(1e-3,), kernel_size=9, image_width=4096, wavelengths=3)
        >>> aug = RandomGlare(bank, p=1.0)
        >>> x = torch.rand(2, 3, 32, 32)
        >>> out = aug(x)
        >>> torch.equal(out, aug(x, params=aug._params))
        True
    """

    def __init__(
        self,
        bank: PSFBank | None = None,
        *,
        mode: str = "ldr",
        output: str = "display",
        response: str | None = None,
        encoding: str = DEFAULT_ENCODING,
        exposure: float = 1.0,
        rod_saturation: float = 10.0,
        pupil_radius=(MIN_PUPIL_RADIUS, MAX_PUPIL_RADIUS),
        area_fraction=(0.0, 1.0),
        source_gain=None,
        source_threshold=None,
        white_luminance=100.0,
        k_cone=1.0,
        k_rod=1.0,
        ref_white_scale=1.0,
        ref_black_scale=0.0,
        same_on_batch: bool = False,
        p: float = 0.5,
        keepdim: bool = False,
        check_finite: bool = True,
        gamut: str = "keep",
        sources: str = "points",
        point_size: int = POINT_SIZE,
    ) -> None:
        super().__init__(p=p, same_on_batch=same_on_batch, keepdim=keepdim)
        self.bank = PSFBank() if bank is None else bank
        if not isinstance(self.bank, PSFBank):
            raise ParameterError(f"bank must be a torchglare.augment.PSFBank, got {type(self.bank).__name__}")
        self.mode = check_choice(mode, "mode", MODES)
        self.output = check_choice(output, "output", OUTPUTS)
        self.response = check_choice(("linear" if mode == "ldr" else "brightness") if response is None else response,
                                     "response", RESPONSES)
        self.encoding = check_choice(encoding, "encoding", ENCODINGS)
        for name, value in (("exposure", exposure), ("rod_saturation", rod_saturation)):
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be a positive, finite number, got {value!r}")
        self.exposure, self.rod_saturation = float(exposure), float(rod_saturation)
        if not isinstance(check_finite, bool):
            raise ParameterError(f"check_finite must be True or False, got {check_finite!r}")
        self.check_finite = check_finite
        self.gamut = check_choice(gamut, "gamut", GAMUTS)
        self.sources = check_choice(sources, "sources", SOURCES)
        if isinstance(point_size, bool) or not isinstance(point_size, int) or point_size < 1:
            raise ParameterError(f"point_size must be a positive number of pixels, got {point_size!r}")
        self.point_size = point_size

        radii = parameter_range(pupil_radius, "pupil_radius", low=0.0)
        fractions = parameter_range(area_fraction, "area_fraction", low=0.0, high=1.0)
        indices = [i for i, (r, _, a) in enumerate(self.bank.entries)
                   if radii[0] - _TOLERANCE <= r <= radii[1] + _TOLERANCE and fractions[0] <= a <= fractions[1]]
        if not indices:
            raise ParameterError(f"no bank entry has a pupil radius in {radii[:2]} m and an area fraction in {fractions[:2]}; "
                             f"the bank holds radii {self.bank.pupil_radii} and fractions {self.bank.area_fractions}")
        ranges = {
            "source_gain": parameter_range(_DEFAULT_GAIN[mode] if source_gain is None else source_gain, "source_gain",
                                           low=0.0, log=True),
            "source_threshold": parameter_range(
                _DEFAULT_THRESHOLD[mode] if source_threshold is None else source_threshold, "source_threshold",
                low=0.0, high=1.0 if mode == "ldr" else math.inf, open_high=mode == "ldr"),
            "white_luminance": parameter_range(white_luminance, "white_luminance", low=0.0, log=True),
            "k_cone": parameter_range(k_cone, "k_cone", low=0.0, log=True),
            "k_rod": parameter_range(k_rod, "k_rod", low=0.0, log=True),
            "ref_white_scale": parameter_range(ref_white_scale, "ref_white_scale", low=0.0, log=True),
            "ref_black_scale": parameter_range(ref_black_scale, "ref_black_scale", low=0.0),
        }
        if not ranges["ref_black_scale"][1] < ranges["ref_white_scale"][0]:
            raise ParameterError(f"ref_black_scale {ranges['ref_black_scale'][:2]} must stay below ref_white_scale "
                             f"{ranges['ref_white_scale'][:2]}")
        self._param_generator = GlareGenerator(indices, ranges)
        self.kernel_copies = MemoCache()  # the bank's kernels on the latest device and dtype (dropped when pickled)
        self.register_buffer("rgb_to_stimulus", stimulus_matrix(), persistent=False)
        self.register_buffer("lms_to_rgb", torch.from_numpy(lms_to_rgb_matrix()), persistent=False)

    def _kernels(self, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
        """The bank's kernels on ``device`` in ``dtype`` (one copy kept in :attr:`kernel_copies`, for the
        latest device and dtype)."""
        key = (str(device), dtype)
        if key not in self.kernel_copies:
            self.kernel_copies.clear()
            self.kernel_copies[key] = self.bank.kernels.to(device=device, dtype=dtype)
        return self.kernel_copies[key]

    def forward(self, input: torch.Tensor, params: dict[str, torch.Tensor] | None = None, **kwargs) -> torch.Tensor:
        if isinstance(input, torch.Tensor) and not input.is_floating_point():  # before kornia's own TypeError
            check_ldr_input(input, mode=self.mode)
        return super().forward(input, params=params, **kwargs)

    def apply_transform(
        self,
        input: torch.Tensor,
        params: dict[str, torch.Tensor],
        flags: dict[str, Any],
        transform: torch.Tensor | None = None,
    ) -> torch.Tensor:
        if input.shape[-3] != 3:
            raise ShapeError(f"RandomGlare needs RGB images (B, 3, H, W), got {tuple(input.shape)}")
        check_ldr_input(input, mode=self.mode, check_finite=self.check_finite)
        if input.shape[0] == 0:
            return input
        selected = None
        if not (self.p == 1.0 and self.p_batch == 1.0):
            gate = torch.atleast_1d(params["batch_prob"] > 0.5).to(input.device)
            if not bool(gate.any()):
                return input
            if not bool(gate.all()):
                selected = gate.nonzero().squeeze(1)
        work = input.dtype if input.dtype in (torch.float32, torch.float64) else torch.float32
        index = params["psf_index"].to(input.device)
        names = ("source_gain", "source_threshold", "white_luminance", "k_cone", "k_rod", "ref_white_scale",
                 "ref_black_scale")
        values = {n: params[n].to(device=input.device) for n in names}
        x = input
        if selected is not None:
            x, index = input.index_select(0, selected), index.index_select(0, selected)
            values = {n: v.index_select(0, selected.to(v.device)) for n, v in values.items()}
        kernels = self._kernels(input.device, work).index_select(0, index)
        out = apply_glare(x, kernels, mode=self.mode, output=self.output, response=self.response, encoding=self.encoding,
                          exposure=self.exposure, rod_saturation=self.rod_saturation,
                          matrices=(self.rgb_to_stimulus, self.lms_to_rgb), check_finite=False, gamut=self.gamut,
                          sources=self.sources, point_size=self.point_size,
                          **values)
        if selected is None:
            return out
        return input.index_copy(0, selected, out)
