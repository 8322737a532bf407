"""Eq. 16–18 of a float32 CPU frame without gradient in one sweep over cache-sized pixel blocks.

:func:`~torchglare.response.glare_response` on a 1080p frame otherwise streams about ten full-size
planes through memory (the sensitivities, the rod clamp, the two brightness functions, their sum,
Eq. 17's lerp, Eq. 18's mix), each a fresh allocation whose pages fault in. Here each block of
pixels, all four channels, is read once and its display RGB written once, in about ten passes
over the block while it is in cache:

1. ``r = k·(L + L_env) / L₁`` for L, M, S and ``min(k′·(L^s + L^s_env), L_sat) / L′₁`` for the rods,
   into one ``(4, n)`` block;
2. B^p of the three cone rows and B^s of the rod row by one lookup in the two chord tables of
   :mod:`~torchglare.response.brightness_table` laid end to end (the rod row's index moved to the
   second);
3. Eq. 17 and 18 as one ``addmm`` written into the output:
   ``rgb = [M/Δ | M·1/Δ] · (B_L, B_M, B_S, B_rod) − M·1·B(r_B)/Δ`` with ``Δ = B(r_W) − B(r_B)``
   (the rod term and the black's level enter every cone channel, so they meet M's row sums);
4. for ``encoding="srgb"``, the sRGB curve on the block by its chord table
   (:mod:`~torchglare.response.srgb_table`, within 10⁻⁶·max(1, x^(1/2.4)) of the curve).

The reference levels ``B(r_B)``, ``B(r_W)`` are taken in float64 by the exact function. The result
is the exact path's to the tables' bound and float32 rounding: at most ``(Σⱼ|M_ij|·7e-5 + 2e-5)/Δ``
in channel i (sRGB's red row has Σ|M| = 10: 8e-6 of display white for references 90 levels apart,
0.002/255). Non-finite stimulus (possible only with ``check_finite=False``) comes out as on the
exact path: NaN stays NaN, +inf gives inf, −inf is clamped to −FLT_MAX first and gives 0.
"""

from __future__ import annotations

import math

import torch

from .brightness import BRIGHTNESS_FITS, _CHUNK, _table_applies, _value_of_ratio
from .brightness_table import _SHIFT, TABLE_BITS, joint_chord_table
from .srgb_table import table_srgb_

__all__ = ["BLOCK_PIXELS", "one_pass_response"]

BLOCK_PIXELS = 1 << 13
"""Pixels per block: four float32 channels of them are 128 kB, and every pass over a block stays at
ATen's grain size (32768 elements), so it runs in the calling thread without a thread-pool round.

The blocks are taken in turn by the calling thread. On the shared 2-core machine of the benchmarks
(load 2–3) that measured 40–47 ms a 1080p frame against 49–70 ms with the blocks shared among two
Python threads (each of a block's dozen short passes hands the interpreter lock over) and 0.2–2 s
with larger blocks whose passes are spread over torch's threads (each pass waits for a descheduled
thread); the exact path took 130–180 ms."""

_LOWEST = -torch.finfo(torch.float32).max


def _per_image(value, lms: torch.Tensor) -> list[float] | None:
    """``value`` as one Python float per image of ``lms`` (``(*, 3, H, W)``): a number, a one-element
    tensor, or a tensor of shape ``(*, 1, 1, 1)`` with ``lms``'s leading shape; else None."""
    images = lms[..., 0, 0, 0].numel()
    if not isinstance(value, torch.Tensor) or value.numel() == 1:
        return [float(value)] * images
    if value.dim() == lms.dim() and value.shape[-3:] == (1, 1, 1) and value.shape[:-3] == lms.shape[:-3]:
        return value.detach().reshape(-1).tolist()
    return None


def _exact_level(x: float, photoreceptor: str) -> float:
    fit = BRIGHTNESS_FITS[photoreceptor]
    return float(_value_of_ratio(torch.tensor(x / fit.level_one, dtype=torch.float64), fit))


def _coefficients(matrix: torch.Tensor, values: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 17–18 as ``rgb = weights @ (B_L, B_M, B_S, B_rod) + bias``: ``(3, 4)`` and ``(3, 1)`` float32."""
    k, k_rod, ceiling = values["k_cone"], values["k_rod"], values["rod_saturation"]

    def level(luminance: float) -> float:  # Eq. 16 of a reference luminance, as display_unchecked takes it
        return _exact_level(k * luminance, "cone") + _exact_level(min(k_rod * luminance, ceiling), "rod")

    b_black = level(values["ref_black"])
    span = level(values["ref_white"]) - b_black
    m = matrix.detach().to(device="cpu", dtype=torch.float64)
    rows = m.sum(1, keepdim=True)
    return (torch.cat([m, rows], 1) / span).float(), (-rows * (b_black / span)).float()


def _eligible(lms: torch.Tensor, rod: torch.Tensor, settings: dict) -> list[dict] | None:
    """The settings of each image as Python floats where the one-pass path applies, else None."""
    if not (_table_applies(lms, *settings.values()) and _table_applies(rod, *settings.values())):
        return None
    if lms.dim() < 3 or rod.shape[:-3] != lms.shape[:-3] or rod.shape[-2:] != lms.shape[-2:] or rod.shape[-3] != 1:
        return None
    if 4 * lms[..., 0, :, :].numel() <= 2 * _CHUNK:  # small inputs: the exact path (no table)
        return None
    per_image = {name: _per_image(value, lms) for name, value in settings.items()}
    if any(v is None or any(math.isnan(x) for x in v) for v in per_image.values()):
        return None
    return [dict(zip(per_image, image)) for image in zip(*per_image.values())]


def one_pass_response(lms: torch.Tensor, rod: torch.Tensor, matrix: torch.Tensor, encoding: str, *, ref_black,
                      ref_white, background, background_rod, k_cone, k_rod, rod_saturation) -> torch.Tensor | None:
    """Display RGB of Eq. 16–18 (and the sRGB curve for ``encoding="srgb"``) in one sweep, or None
    where it does not apply: not float32, not the CPU, under ``torch.compile``, a gradient to keep, a
    setting or background that is neither a number nor one per image (``(*, 1, 1, 1)``), a rod
    stimulus that broadcasts, or at most 16384 pixels in all. One thread (:data:`BLOCK_PIXELS`).

    Shape:
        - ``lms``: ``(*, 3, H, W)``; ``rod``: ``(*, 1, H, W)``, the same leading shape.
        - Output: ``(*, 3, H, W)`` float32, contiguous.
    """
    settings = dict(ref_black=ref_black, ref_white=ref_white, background=background,
                    background_rod=background if background_rod is None else background_rod,
                    k_cone=k_cone, k_rod=k_rod, rod_saturation=rod_saturation)
    values = _eligible(lms, rod, settings)
    if values is None:
        return None
    pixels = lms.shape[-2] * lms.shape[-1]
    out = torch.empty(lms.shape, dtype=torch.float32)
    stimulus = _joint_view(lms, rod)
    step = BLOCK_PIXELS
    if stimulus is not None:  # one (4, n) view per block: one pass for the four channels' step 1
        images = [[(x,) for x in image.split(step, -1)] for image in stimulus.view(-1, 4, pixels)]
    else:
        images = [list(zip(image.split(step, -1), rods.split(step)))
                  for image, rods in zip(lms.reshape(-1, 3, pixels), rod.reshape(-1, pixels))]
    space = _Workspace(step)
    for inputs, rgb, image_values in zip(images, out.view(-1, 3, pixels), values):
        weights, bias = _coefficients(matrix, image_values)
        sweep = _Sweep(image_values)
        for x, y in zip(inputs, rgb.split(step, -1)):
            torch.addmm(bias, weights, sweep.levels(space.take(y.shape[-1]), *x), out=y)
            if encoding == "srgb":
                table_srgb_(y, space.index, space.gathered)
    return out


def _joint_view(lms: torch.Tensor, rod: torch.Tensor) -> torch.Tensor | None:
    """``(*, 4, H, W)``: the one tensor whose channels 0–2 are ``lms`` and channel 3 is ``rod``, where
    they are such views (the glared stimulus of the pipeline, :func:`rgb_to_stimulus`'s results), else None."""
    if lms.stride() != rod.stride() or lms.stride(-1) != 1 or lms.stride(-2) != lms.shape[-1]:
        return None
    if rod.data_ptr() != lms.data_ptr() + 3 * lms.stride(-3) * lms.element_size():
        return None
    if lms.untyped_storage().data_ptr() != rod.untyped_storage().data_ptr():
        return None
    joint = lms.as_strided((*lms.shape[:-3], 4, *lms.shape[-2:]), lms.stride())
    try:
        joint.view(-1, 4, lms.shape[-2] * lms.shape[-1])
    except RuntimeError:  # leading dimensions that do not flatten to one
        return None
    return joint


class _Workspace:
    """One thread's block buffers: the ``(4, n)`` levels, their int32 table index and the two gathers."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.flat = torch.empty(4 * n, dtype=torch.float32)
        self.index = torch.empty(4 * n, dtype=torch.int32)
        self.gathered = torch.empty(2, 4 * n, dtype=torch.float32)
        self.full = self._views(n)

    def _views(self, n: int) -> tuple:
        part, index = self.flat[: 4 * n].view(4, n), self.index[: 4 * n].view(4, n)
        return part, part[:3], part[3], index, self.gathered[0, : 4 * n], self.gathered[1, : 4 * n]

    def take(self, n: int) -> tuple:
        """The views for a block of ``n ≤ self.n`` pixels: ``(part, cone rows, rod row, index, c0 gather,
        c1 gather)``, all contiguous."""
        return self.full if n == self.n else self._views(n)


class _Sweep:
    """The per-call constants of steps 1–2 and the block kernel that applies them."""

    def __init__(self, values: dict) -> None:
        cone, rod = BRIGHTNESS_FITS["cone"], BRIGHTNESS_FITS["rod"]
        cone_scale, rod_scale = values["k_cone"] / cone.level_one, values["k_rod"] / rod.level_one
        self.scale = torch.tensor([[cone_scale]] * 3 + [[rod_scale]], dtype=torch.float32)
        offsets = [values["background"] * cone_scale] * 3 + [values["background_rod"] * rod_scale]
        self.offset = None if not any(offsets) else torch.tensor(offsets, dtype=torch.float32)[:, None]
        self.ceiling = values["rod_saturation"] / rod.level_one
        self.c0, self.c1 = joint_chord_table(cone, rod)
        half = 1 << (TABLE_BITS - 1)
        self.table_of_row = torch.tensor([[half]] * 3 + [[half + (1 << TABLE_BITS)]], dtype=torch.int32)

    def levels(self, space: tuple, *stimulus: torch.Tensor) -> torch.Tensor:
        """``(4, n)``: B^p of the cone rows and B^s of the rod row of a ``(4, n)`` block of stimulus
        (or of a ``(3, n)`` cone and an ``(n,)`` rod block), in ``space``'s buffers (:meth:`_Workspace.take`)."""
        part, cones, rods, index, c0, c1 = space
        if len(stimulus) == 1:
            _affine_into(part, stimulus[0], self.scale, self.offset)
        else:
            _affine_into(cones, stimulus[0], self.scale[:3], None if self.offset is None else self.offset[:3])
            _affine_into(rods, stimulus[1], self.scale[3], None if self.offset is None else self.offset[3])
        cones.clamp_min_(_LOWEST)  # −inf becomes a finite negative, whose brightness is 0 as the exact function's
        rods.clamp_(_LOWEST, self.ceiling)  # and the rod ceiling; NaN stays NaN
        torch.bitwise_right_shift(part.view(torch.int32), _SHIFT, out=index)  # negative patterns (−0 too) < 0
        index.add_(self.table_of_row)  # into joint_chord_table's layout: the rod row reads the second table
        flat, at = part.view(-1), index.view(-1)
        torch.index_select(self.c0, 0, at, out=c0)
        torch.index_select(self.c1, 0, at, out=c1)
        return torch.addcmul(c0, flat, c1, out=flat).view_as(part)


def _affine_into(out: torch.Tensor, x: torch.Tensor, scale: torch.Tensor, offset: torch.Tensor | None) -> torch.Tensor:
    if offset is None:
        return torch.mul(x, scale, out=out)
    return torch.addcmul(offset, x, scale, out=out)

