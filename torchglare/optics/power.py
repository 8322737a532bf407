"""Total power on the retinal plane, by Parseval on the pupil plane (for energy bookkeeping)."""

from __future__ import annotations

import torch

from ..errors import ParameterError
from .grid import Grid

__all__ = ["retinal_power"]

_ROWS = 256  # rows per block of the sums


def retinal_power(aperture: torch.Tensor, grid: Grid, *, wavelength, distance: float, refractive_index: float = 1.4,
                  method: str = "ochoa") -> torch.Tensor:
    """Power each method carries onto the whole retinal plane, for a unit plane wave (m² × W/m²).

    * ``fresnel`` and ``rs``: the power through the pupil, Σ|P|²Δx² (Parseval; for ``rs`` the
      evanescent part is negligible for a pupil much wider than λ).
    * ``ochoa``: Eq. 4 is a Fourier transform of ``U z/(2π)(1/r_n − jk)e^{jkr_n}/r_n²`` at
      ``x/(λz)``, so by Parseval its power is Σ|P|² (z/r_n)⁴ (1 + 1/(k r_n)²) Δx² — short of the
      pupil power by about a²/z² (0.25 % at 1 mm, 2 % at 3 mm).

    ``power_on_window / retinal_power`` is the fraction of the light that lands on a window.

    Shape:
        ``aperture`` ``(*B, N, N)``; output ``(*B,)``, or ``(K, *B)`` for a 1-D tensor of K wavelengths.
    """
    lam = torch.as_tensor(wavelength, dtype=torch.float64, device=aperture.device) / refractive_index
    dx2 = grid.spacing**2
    if method not in ("rs", "ochoa", "fresnel"):
        raise ParameterError(f"method must be 'rs', 'ochoa' or 'fresnel', got {method!r}")
    z2 = float(distance) ** 2
    x2 = grid.coords(torch.float64, aperture.device) ** 2
    a = b = None
    # in blocks of rows: every temporary (the block's |P|², r_n² and weights) stays a few MB, reused from
    # the heap instead of full-size float64 planes faulted in afresh
    for r0 in range(0, aperture.shape[-2], _ROWS):
        block = aperture.detach()[..., r0 : r0 + _ROWS, :]
        p2 = block.abs().to(torch.float64).square_() if block.is_complex() else block.to(torch.float64).square()
        if method != "ochoa":
            part_a = p2.sum(dim=(-2, -1))
            a = part_a if a is None else a + part_a
            continue
        inv = (x2[None, :] + x2[r0 : r0 + _ROWS, None]).add_(z2).reciprocal_()  # 1/r_n²
        w4 = inv.square().mul_(z2 * z2)  # (z/r_n)⁴
        part_a, part_b = (p2 * w4).sum(dim=(-2, -1)), (p2 * w4.mul_(inv)).sum(dim=(-2, -1))
        a, b = (part_a, part_b) if a is None else (a + part_a, b + part_b)
    a = a * dx2
    if method != "ochoa":
        return a.expand(*lam.shape, *a.shape).clone() if lam.ndim else a
    b = b * dx2
    k2 = (2 * torch.pi / lam) ** 2
    if lam.ndim:
        k2 = k2.reshape(-1, *([1] * a.ndim))
    return a + b / k2
