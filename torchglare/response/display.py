"""Display values from retinal stimulus, Eq. 17: inverse lerp between reference black and white."""

from __future__ import annotations

import torch

from ..broadcast import broadcast_shapes
from ..errors import ParameterError
from ._checks import as_like, check_luminance, check_scalar_or_tensor
from .combine import Scalar, combined_brightness_unchecked

__all__ = ["display"]


def display_unchecked(
    photopic: torch.Tensor,
    scotopic: torch.Tensor,
    ref_black: Scalar,
    ref_white: Scalar,
    background: Scalar,
    background_rod: Scalar | None,
    k_cone: Scalar,
    k_rod: Scalar,
    rod_saturation: Scalar,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 17 without argument checks; also returns ``B(rW) − B(rB)`` for the caller to check."""
    if background_rod is None:
        background_rod = background
    level = combined_brightness_unchecked(
        photopic, scotopic, k_cone, k_rod, rod_saturation, background, background_rod
    )
    black = as_like(ref_black, photopic)
    white = as_like(ref_white, photopic)
    b_black = combined_brightness_unchecked(black, black, k_cone, k_rod, rod_saturation)
    b_white = combined_brightness_unchecked(white, white, k_cone, k_rod, rod_saturation)
    span = b_white - b_black
    if broadcast_shapes(level.shape, span.shape) == level.shape:
        return level.sub_(b_black).mul_(1.0 / span), span  # level is new here and saved by nobody
    return (level - b_black) * (1.0 / span), span


def display(
    photopic: torch.Tensor,
    scotopic: torch.Tensor,
    *,
    ref_black: Scalar,
    ref_white: Scalar,
    background: Scalar = 0.0,
    background_rod: Scalar | None = None,
    k_cone: Scalar = 1.0,
    k_rod: Scalar = 1.0,
    rod_saturation: Scalar = 10.0,
    check_finite: bool = True,
) -> torch.Tensor:
    """Display value of each cone channel, Eq. 17.

    ``c[i] = (B(L^p[i] + L_env[i], L^s + L_env^s) − B(rB, rB)) / (B(rW, rW) − B(rB, rB))`` with B
    the combined brightness of Eq. 16 (sensitivities and rod clamp applied to the stimulus and to
    the references alike). Reference black maps to 0 and reference white to 1; nothing is clamped
    (clamping is the caller's choice). With ``ref_black`` equal to the background, a pixel that
    holds only background maps to exactly 0 and the glare pattern is isolated (Fig. 12).

    As in the paper, a reference luminance r stands for the stimulus (r, r): the same value for
    cones and rods. A grey image pixel of luminance r has a larger scotopic stimulus (×2.46 for
    D65), so in mesopic scenes it maps slightly above r's display value; with rods saturated (the
    default clamp, r ≥ 10 cd/m² and k_rod = 1) the two agree.

    Args:
        photopic: cone stimulus in cd/m², ``(*, C, H, W)`` (usually the L, M, S channels of
            :func:`~torchglare.response.rgb_to_stimulus`), or any shape.
        scotopic: rod stimulus in scotopic cd/m², broadcastable with ``photopic`` — usually
            ``(*, 1, H, W)``, shared by every channel.
        ref_black: luminance that maps to 0 (cd/m²), a number or a tensor that broadcasts (e.g.
            ``(C, 1, 1)`` per channel).
        ref_white: luminance that maps to 1; must have a higher combined brightness than
            ``ref_black``.
        background: environment luminance L_env added to the stimulus, cd/m², a number or a
            tensor that broadcasts with ``photopic`` (per channel allowed).
        background_rod: the environment's scotopic luminance, added to ``scotopic``. ``None`` (the
            default) adds ``background`` itself, as Eq. 17 is printed; pass the scotopic value
            when it is known, since a background's scotopic luminance differs from its photopic
            one (for the D65 spectrum, V′-weighted with K′_m = 1700 lm/W, it is 2.46× larger).
            A per-channel ``background`` with ``background_rod=None`` makes the rod term per
            channel too.
        k_cone, k_rod, rod_saturation: as in :func:`~torchglare.response.combined_brightness`.
        check_finite: raise ``ValueError`` if a luminance argument holds NaN or inf, or if
            ``B(ref_white) ≤ B(ref_black)`` anywhere. The checks cost a reduction and a host
            synchronisation each; pass ``False`` inside training loops and under ``torch.compile``.

    Returns:
        Display values (0 at reference black, 1 at reference white), the broadcast shape of the
        stimulus and background.

    Example:
        >>> display(torch.tensor([0.0, 1.0, 100.0]), torch.tensor([0.0, 1.0, 100.0]), ref_black=0.0, ref_white=100.0)
        tensor([0.0000, 0.2787, 1.0000])
    """
    for name, value in (("photopic", photopic), ("scotopic", scotopic)):
        check_luminance(name, value, check_finite)
    for name, value in (
        ("ref_black", ref_black),
        ("ref_white", ref_white),
        ("background", background),
        ("k_cone", k_cone),
        ("k_rod", k_rod),
    ):
        check_scalar_or_tensor(name, value, check_finite)
    if background_rod is not None:
        check_scalar_or_tensor("background_rod", background_rod, check_finite)
    if not isinstance(ref_black, torch.Tensor) and not isinstance(ref_white, torch.Tensor):
        if not float(ref_white) > float(ref_black):
            raise ParameterError(f"ref_white ({ref_white}) must exceed ref_black ({ref_black}) (cd/m²)")
    out, span = display_unchecked(
        photopic, scotopic, ref_black, ref_white, background, background_rod, k_cone, k_rod, rod_saturation
    )
    if check_finite and not bool((span > 0).all()):
        raise ParameterError(
            "ref_white must have a higher combined brightness than ref_black "
            "(check the references, k_cone and k_rod)"
        )
    return out
