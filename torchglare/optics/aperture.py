"""Anti-aliased apertures and obstacles drawn by area coverage.

A pixel on a disk's edge gets the fraction of its area that lies inside the disk. The edge is
treated as a straight line across the pixel (its curvature is negligible once the radius spans a
few pixels): the covered fraction of a square pixel cut by a line at signed distance ``t`` from its
centre, with unit normal ``(nx, ny)``, is the distribution function of the sum of two uniform
variables of widths ``|nx|·Δ`` and ``|ny|·Δ`` — exact for straight edges at any angle. Disks smaller
than a few pixels are additionally rescaled so that their total coverage equals π·r²/Δ² exactly.
"""

from __future__ import annotations

import math

import torch

from ..errors import ParameterError, ShapeError
from .grid import Grid

__all__ = ["edge_coverage", "circular_aperture", "draw_disks", "add_disk_logs", "disk_logs"]

_ROWS = 256  # rows per block of circular_aperture's distances


def edge_coverage(t: torch.Tensor, nx: torch.Tensor, ny: torch.Tensor, spacing: float) -> torch.Tensor:
    """Fraction of a ``spacing``-wide square pixel on the inner side of a straight edge.

    Args:
        t: signed distance from the pixel centre to the edge, positive inside, metres.
        nx, ny: the edge's unit normal (broadcast with ``t``).
        spacing: pixel side, metres.

    Returns:
        Coverage in [0, 1], same shape as the broadcast inputs.
    """
    c = nx.abs() * spacing
    s = ny.abs() * spacing
    a = torch.minimum(c, s).clamp_min(1e-9 * spacing)
    b = torch.maximum(c, s)
    h1 = (b - a) / 2
    h2 = (b + a) / 2
    ab2 = 2 * a * b
    low = (t + h2).clamp_min(0) ** 2 / ab2
    mid = (t + h1) / b + a / (2 * b)
    high = 1 - (h2 - t).clamp_min(0) ** 2 / ab2
    out = torch.where(t <= -h1, low, torch.where(t < h1, mid, high))
    return out.clamp(0.0, 1.0)


def _disk_coverage(dx: torch.Tensor, dy: torch.Tensor, radius: torch.Tensor, spacing: float) -> torch.Tensor:
    """Coverage of pixels at offsets ``(dx, dy)`` from a disk's centre (float64)."""
    d = torch.sqrt(dx * dx + dy * dy)
    safe = d > 0
    d_safe = torch.where(safe, d, torch.ones_like(d))
    nx = torch.where(safe, dx / d_safe, torch.ones_like(d))
    ny = torch.where(safe, dy / d_safe, torch.zeros_like(d))
    return edge_coverage(radius - d, nx, ny, spacing)


def circular_aperture(
    grid: Grid,
    radius: float,
    *,
    centre: tuple[float, float] = (0.0, 0.0),
    dtype: torch.dtype = torch.float32,
    device=None,
) -> torch.Tensor:
    """Transmission of a clear circular pupil of ``radius`` metres, anti-aliased by area coverage.

    Edge pixels get their covered area (straight-edge formula), then are rescaled together so
    that the sampled area ``aperture.sum() * grid.spacing**2`` equals π·radius² (to rounding) at any N.

    Args:
        grid: the pupil-plane grid.
        radius: pupil radius in metres; the disk must lie inside the grid.
        centre: ``(x, y)`` of the disk centre, metres.
        dtype: a real floating dtype of the result.

    Shape:
        Output ``(grid.size, grid.size)``.
    """
    _check_radius(radius, "radius")
    cx, cy = (float(c) for c in centre)
    lo, hi = grid.extent
    half = grid.spacing / 2
    if cx - radius < lo - half or cx + radius > hi + half or cy - radius < lo - half or cy + radius > hi + half:
        raise ParameterError(
            f"radius={radius:g} m at centre {centre} does not fit in the grid "
            f"(width {grid.width:g} m, samples from {lo:g} to {hi:g} m); use a grid wider than "
            f"{2 * (radius + max(abs(cx), abs(cy))):g} m"
        )
    n, lim = grid.size, 0.75 * grid.spacing
    x = grid.coords(torch.float64, device)
    ex, ey = x - cx, (x - cy)[:, None]
    r = torch.tensor(float(radius), dtype=torch.float64, device=device)
    cov = torch.empty(n, n, dtype=torch.float64, device=device)
    flat, edges, interior = [], [], 0.0
    # in blocks of rows (temporaries of a few MB, not full-size float64 planes faulted in afresh); only the
    # pixels the edge passes through (|t| < Δ/√2) need the coverage formula
    for r0 in range(0, n, _ROWS):
        oy = ey[r0 : r0 + _ROWS]
        d = torch.sqrt(ex * ex + oy * oy)
        block = cov[r0 : r0 + _ROWS]
        block.copy_(d <= radius)
        band = (d - radius).abs() < lim
        where = band.nonzero()
        edges.append(_disk_coverage(ex[where[:, 1]], oy[where[:, 0], 0], r, grid.spacing))
        flat.append((where[:, 0] + r0) * n + where[:, 1])
        interior += float(block.sum() - block[band].sum())
    edge, flat = torch.cat(edges), torch.cat(flat)
    # the straight-edge formula misses the edge's curvature by ~(Δ/r)²; rescale the edge pixels
    # (never the interior) so that the total is exactly π·r²/Δ²
    target = math.pi * radius**2 / grid.spacing**2 - interior
    total = float(edge.sum())
    if total > 0 and target > 0:
        edge = edge * (target / total)
    cov.view(-1)[flat] = edge.clamp(0.0, 1.0)
    return cov.to(dtype)


def draw_disks(
    grid: Grid,
    centres: torch.Tensor,
    radii: torch.Tensor,
    transmission: torch.Tensor | float = 0.0,
    *,
    dtype: torch.dtype = torch.float32,
) -> torch.Tensor:
    """Multiplicative transmission mask of many small disks (obstacles), anti-aliased.

    Each disk k multiplies the pixels it covers by ``1 - (1 - transmission[k]) * coverage``, so
    overlapping obstacles compound. Each disk's total coverage equals π·r²/Δ² (its edge pixels are
    rescaled; fully covered pixels stay fully covered, so an opaque disk's interior is exactly 0).

    Args:
        grid: the pupil-plane grid.
        centres: ``(K, 2)`` disk centres ``(x, y)`` in metres.
        radii: ``(K,)`` radii in metres, positive.
        transmission: amplitude transmission of each disk, in [0, 1] (0 = opaque), scalar or ``(K,)``.

    Shape:
        Output ``(grid.size, grid.size)`` on the device of ``centres``.
    """
    n = grid.size
    if centres.ndim == 2 and centres.shape[0] == 0:
        return torch.ones(n, n, dtype=dtype, device=centres.device)
    log_mask = torch.zeros(n * n, dtype=torch.float64, device=centres.device)
    add_disk_logs(log_mask, grid, centres, radii, transmission)
    return torch.exp(log_mask).reshape(n, n).to(dtype)


def add_disk_logs(log_mask: torch.Tensor, grid: Grid, centres: torch.Tensor, radii, transmission=0.0) -> torch.Tensor:
    """Adds ``log(1 − (1 − transmission[k])·coverage)`` of each disk into ``log_mask`` (flat, float64, in
    place) and returns it: :func:`draw_disks` is ``exp`` of it from zeros, and many groups of disks drawn
    into one buffer cost one ``exp`` and no full-size temporary per group.

    Shape:
        ``log_mask``: ``(grid.size², )``; ``centres`` ``(K, 2)``, ``radii`` ``(K,)``.
    """
    index, logs = disk_logs(grid, centres, radii, transmission)
    return log_mask.index_add_(0, index, logs)


def disk_logs(grid: Grid, centres: torch.Tensor, radii, transmission=0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """``(index, log)``: the flat pixel indices the disks' stencils put on the grid and, for each,
    ``log(1 − (1 − transmission[k])·coverage)`` of its disk (0 where the stencil's pixel is not covered);
    :func:`add_disk_logs` sums them into a plane. A pixel appears once per disk whose stencil holds it.

    Shape:
        ``centres`` ``(K, 2)``, ``radii`` ``(K,)`` → two ``(P,)`` tensors (int64, float64).
    """
    if centres.ndim != 2 or centres.shape[-1] != 2:
        raise ShapeError(f"centres must have shape (K, 2), got {tuple(centres.shape)}")
    k = centres.shape[0]
    device = centres.device
    radii = torch.as_tensor(radii, dtype=torch.float64, device=device).reshape(-1)
    if radii.numel() != k:
        raise ShapeError(f"radii must have shape ({k},) to match centres, got {tuple(radii.shape)}")
    tau = torch.as_tensor(transmission, dtype=torch.float64, device=device).expand(k) if k else radii
    n = grid.size
    if k == 0:
        return torch.zeros(0, dtype=torch.int64, device=device), torch.zeros(0, dtype=torch.float64, device=device)
    if not torch.all(radii > 0):
        raise ParameterError("radii must be positive")
    if not torch.all((tau >= 0) & (tau <= 1)):
        raise ParameterError("transmission must lie in [0, 1]")
    dx = grid.spacing
    half = int(math.ceil(float(radii.max()) / dx)) + 1
    offs = torch.arange(-half, half + 1, device=device)
    c = centres.to(torch.float64)
    ic = torch.round(c / dx).to(torch.int64)  # nearest sample index, relative to the axis
    ix = ic[:, 0, None, None] + offs[None, None, :]  # (K, 1, P)
    iy = ic[:, 1, None, None] + offs[None, :, None]  # (K, P, 1)
    ox = ix.to(torch.float64) * dx - c[:, 0, None, None]
    oy = iy.to(torch.float64) * dx - c[:, 1, None, None]
    cov = _disk_coverage(ox, oy, radii[:, None, None], dx)  # (K, P, P)
    # rescale each disk's partially covered pixels (never its interior) to the exact area π·r²/Δ²
    full = cov >= 1.0
    interior = full.sum(dim=(-2, -1), keepdim=True).to(torch.float64)
    partial = torch.where(full, 0.0, cov).sum(dim=(-2, -1), keepdim=True)
    target = math.pi * radii[:, None, None] ** 2 / dx**2 - interior
    scale = torch.where((partial > 0) & (target > 0), target / partial.clamp_min(1e-300), torch.ones_like(partial))
    cov = torch.where(full, cov, cov * scale).clamp(0.0, 1.0)
    col = ix + grid.centre
    row = iy + grid.centre
    inside = (col >= 0) & (col < n) & (row >= 0) & (row < n)
    flat = (row * n + col).expand_as(cov)
    factor = 1 - (1 - tau[:, None, None]) * cov
    keep = inside.expand_as(cov)
    # product of overlapping factors as a sum of logs; an opaque, fully covered pixel gives exp(-690) = 0
    return flat[keep], torch.log(factor[keep].clamp_min(1e-300))


def _check_radius(radius, name: str) -> None:
    if not (isinstance(radius, (int, float)) and math.isfinite(radius) and radius > 0):
        raise ParameterError(f"{name} must be a positive, finite length in metres, got {radius!r}")
