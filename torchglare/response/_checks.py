"""Argument checks shared by the response stage (private)."""

from __future__ import annotations

import torch

from ..errors import ParameterError, ShapeError

PHOTORECEPTORS = ("cone", "rod")


def as_like(value, like: torch.Tensor) -> torch.Tensor:
    """``value`` as a tensor of ``like``'s dtype and device (tensors are returned as they are)."""
    if isinstance(value, torch.Tensor):
        return value
    return torch.tensor(value, dtype=like.dtype, device=like.device)


def check_photoreceptor(photoreceptor: str) -> str:
    if photoreceptor not in PHOTORECEPTORS:
        raise ParameterError(f"photoreceptor must be 'cone' or 'rod', got {photoreceptor!r}")
    return photoreceptor


def check_luminance(name: str, x, check_finite: bool) -> None:
    """Raise ``ShapeError`` unless ``x`` is a floating tensor, ``ParameterError`` if it holds NaN or inf,
    or values above :func:`max_luminance` (finite, but Eq. 16's ratios to the first level overflow).

    The test is one reduction (``aminmax`` propagates NaN and keeps ±inf) and one host
    synchronisation; ``check_finite=False`` skips it.
    """
    if not isinstance(x, torch.Tensor):
        raise ShapeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if not x.is_floating_point():
        raise ShapeError(f"{name} must be a floating-point tensor (luminance in cd/m²), got {x.dtype}")
    if check_finite and x.numel():
        lo, hi = torch.aminmax(x.detach())
        if not bool(torch.isfinite(lo) & torch.isfinite(hi)):
            raise ParameterError(
                f"{name} contains NaN or inf; luminance must be finite "
                "(pass check_finite=False to skip this check inside training loops)"
            )
        top = max_luminance(x.dtype)
        if float(hi) > top:
            raise ParameterError(
                f"{name} reaches {float(hi):.3g} cd/m²; {x.dtype} luminance must be at most {top:.3g} cd/m² "
                "(its brightness overflows beyond; the sun's disc is about 1.6e9 cd/m²)"
            )


def max_luminance(dtype: torch.dtype) -> float:
    """The largest luminance the response takes in ``dtype``: 1e-8 of its largest finite value, so that
    ``L / L₁`` (L₁ of rods: 0.0014 cd/m²) stays finite for sensitivities up to 10⁵."""
    return float(torch.finfo(dtype).max) * 1e-8


def check_scalar_or_tensor(name: str, x, check_finite: bool) -> None:
    """Like :func:`check_luminance` for parameters that may also be Python numbers."""
    if isinstance(x, torch.Tensor):
        check_luminance(name, x, check_finite)
        return
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ParameterError(f"{name} must be a number or a floating-point tensor, got {type(x).__name__}")
    if check_finite and not (float("-inf") < float(x) < float("inf")):
        raise ParameterError(f"{name} must be finite, got {x}")
