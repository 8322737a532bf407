"""Combined cone + rod brightness, Eq. 16."""

from __future__ import annotations

import torch

from ..broadcast import broadcast_shapes
from ..errors import ParameterError
from ._checks import as_like, check_luminance, check_scalar_or_tensor
from .brightness import BRIGHTNESS_FITS, brightness_unchecked

__all__ = ["combined_brightness"]

Scalar = float | torch.Tensor


def _is_one(k: Scalar) -> bool:
    return isinstance(k, (int, float)) and k == 1


def _is_zero(x: Scalar | None) -> bool:
    return x is None or (isinstance(x, (int, float)) and x == 0)


def combined_brightness_unchecked(
    photopic: torch.Tensor,
    scotopic: torch.Tensor,
    k_cone: Scalar,
    k_rod: Scalar,
    rod_saturation: Scalar,
    background: Scalar | None = None,
    background_rod: Scalar | None = None,
) -> torch.Tensor:
    """Eq. 16 of ``photopic + background`` and ``scotopic + background_rod``, without checks.

    The sensitivity and the background enter the brightness kernel's first pass as an affine map
    (``k·L + k·L_env``) rather than as two more passes over the image.
    """
    cone_scale = None if _is_one(k_cone) else k_cone
    cone_offset = None if _is_zero(background) else background * k_cone
    cones = brightness_unchecked(photopic, BRIGHTNESS_FITS["cone"], cone_scale, cone_offset)
    rod_offset = None if _is_zero(background_rod) else background_rod * k_rod
    if _is_one(k_rod) and rod_offset is None:
        rod = scotopic
    elif rod_offset is None:
        rod = scotopic * k_rod
    else:
        rod = torch.addcmul(as_like(rod_offset, scotopic), scotopic, as_like(k_rod, scotopic))
    rod = torch.minimum(rod, rod_saturation) if isinstance(rod_saturation, torch.Tensor) else rod.clamp_max(rod_saturation)
    rods = brightness_unchecked(rod, BRIGHTNESS_FITS["rod"])
    if broadcast_shapes(cones.shape, rods.shape) == cones.shape:
        return cones.add_(rods)  # cones is this function's own new tensor, saved by nobody
    return cones + rods


def combined_brightness(
    photopic: torch.Tensor,
    scotopic: torch.Tensor,
    k_cone: Scalar = 1.0,
    k_rod: Scalar = 1.0,
    rod_saturation: Scalar = 10.0,
    *,
    check_finite: bool = True,
) -> torch.Tensor:
    """Brightness seen by cones and rods together, Eq. 16.

    ``B = B^p(k_cone·L^p) + B^s(min(k_rod·L^s, rod_saturation))``: the sensitivities model
    adaptation (Sec. 3.3.4), the clamp models rod bleaching at 10 cd/m² (Ferwerda et al. 1996).

    Args:
        photopic: cone stimulus L^p in cd/m² (one cone channel, or luminance), any shape.
        scotopic: rod stimulus L^s in scotopic cd/m², broadcastable with ``photopic``.
        k_cone: cone sensitivity (≥ 0), a number or a tensor that broadcasts.
        k_rod: rod sensitivity (≥ 0), a number or a tensor that broadcasts.
        rod_saturation: the rod stimulus ceiling, cd/m²; ``float("inf")`` turns bleaching off.
        check_finite: raise ``ValueError`` if ``photopic`` or ``scotopic`` holds NaN or inf; pass
            ``False`` inside training loops and under ``torch.compile``.

    Returns:
        Brightness in levels, the broadcast shape of the inputs. Negative stimulus (after the
        sensitivities) counts as 0.

    Example:
        >>> combined_brightness(torch.tensor([1e-3, 1.0, 1e4]), torch.tensor([1e-3, 1.0, 1e4]))
        tensor([  0.7297,  20.6080, 159.0765])
    """
    check_luminance("photopic", photopic, check_finite)
    check_luminance("scotopic", scotopic, check_finite)
    for name, value in (("k_cone", k_cone), ("k_rod", k_rod)):
        check_scalar_or_tensor(name, value, check_finite)
    if not isinstance(rod_saturation, torch.Tensor) and not float(rod_saturation) > 0:
        raise ParameterError(f"rod_saturation must be positive (cd/m²), got {rod_saturation}")
    return combined_brightness_unchecked(photopic, scotopic, k_cone, k_rod, rod_saturation)
