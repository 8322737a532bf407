"""Square sampling grids on the pupil and retina planes (``docs/conventions.md#grid``)."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import torch

from ..errors import ParameterError
from ..validation import integer

__all__ = ["Grid", "radial_map"]


def _buffer(work: dict | None, name: str, shape, dtype, device) -> torch.Tensor:
    """A tensor of ``shape`` kept in ``work`` under ``name`` and reused while the shape and dtype stay."""
    t = None if work is None else work.get(name)
    if t is None or tuple(t.shape) != tuple(shape) or t.dtype != dtype or t.device != torch.device(device):
        t = torch.empty(shape, dtype=dtype, device=device)
        if work is not None:
            work[name] = t
    return t


def _quadrant(nx: int, ny: int, spacing: float, fn, rows, work, device) -> torch.Tensor:
    """``fn((j² + i²)·spacing²)`` for ``i < ny``, ``j < nx``, in blocks of ``rows`` rows (see :func:`radial_map`)."""
    u = torch.arange(max(nx, ny), device=device, dtype=torch.float64) * spacing
    ux2, uy2 = u[:nx] ** 2, u[:ny] ** 2
    if rows is None or rows >= ny:
        return fn(ux2[None, :] + uy2[:, None])
    first = fn(ux2[None, :] + uy2[:rows, None])
    quarter = _buffer(work, "quarter", (*first.shape[:-2], ny, nx), first.dtype, first.device)
    quarter[..., :rows, :] = first
    del first
    for r0 in range(rows, ny, rows):
        quarter[..., r0 : r0 + rows, :] = fn(ux2[None, :] + uy2[r0 : r0 + rows, None])
    return quarter


def radial_map(ix: torch.Tensor, iy: torch.Tensor, spacing: float, fn, *, reach: int | None = None,
               rows: int | None = None, work: dict | None = None) -> torch.Tensor:
    """``fn(s)`` at ``s = (ix[j]² + iy[i]²)·spacing²`` for integer offsets ``ix`` (columns) and ``iy`` (rows).

    A function of x² + y² alone is the same at ±x and ±y: it is evaluated once per distinct
    ``(|ix|, |iy|)`` pair (a quarter of the plane) in float64 and gathered back. ``fn`` receives a
    float64 ``(a, b)`` tensor and may return any dtype and extra leading axes. ``reach``: the
    largest ``|index|`` of both, when the caller knows it (then no device value is read, so no
    host synchronisation). ``rows``: evaluate ``fn`` on that many quadrant rows at a time (its
    temporaries stay small); ``work``: a dict in which the quadrant and the result are kept and
    reused by the next call of the same shape (the result is then overwritten by that call).
    (An octant evaluation gathered through one flat index was measured slower on the CPU.)

    Shape:
        ``(..., len(iy), len(ix))``.
    """
    ax, ay = ix.abs(), iy.abs()
    if reach is None:
        nx, ny = int(ax.max()) + 1, int(ay.max()) + 1
    else:
        nx = ny = int(reach) + 1
    quarter = _quadrant(nx, ny, spacing, fn, rows, work, ix.device)
    if work is None:
        return quarter.index_select(-1, ax).index_select(-2, ay)
    lead = quarter.shape[:-2]
    mid = _buffer(work, "mid", (*lead, ny, ix.shape[-1]), quarter.dtype, quarter.device)
    torch.index_select(quarter, -1, ax, out=mid)
    result = _buffer(work, "result", (*lead, iy.shape[-1], ix.shape[-1]), quarter.dtype, quarter.device)
    return torch.index_select(mid, -2, ay, out=result)


@dataclass(frozen=True)
class Grid:
    """A square grid of ``size × size`` samples spanning ``width`` metres per side.

    Sample ``i`` sits at ``(i - size // 2) * width / size``, so the optical axis falls exactly on
    sample ``size // 2`` for odd and even sizes alike. The same convention holds for pupil grids,
    retinal windows and PSF kernels handed to image code. Rows (dim -2) run along y, columns
    (dim -1) along x.

    Args:
        size: samples per side, a positive integer.
        width: side length in metres, positive and finite.

    Example:
        >>> g = Grid(5, 5e-3)
        >>> g.coords().tolist()
        [-0.002, -0.001, 0.0, 0.001, 0.002]
    """

    size: int
    width: float

    def __post_init__(self) -> None:
        integer(self.size, "Grid size")
        try:
            width = float(self.width)
        except (TypeError, ValueError):
            raise ParameterError(f"Grid width must be a positive length in metres, got {self.width!r}") from None
        if not math.isfinite(width) or width <= 0:
            raise ParameterError(f"Grid width must be a positive, finite length in metres, got {self.width!r}")
        object.__setattr__(self, "size", int(self.size))
        object.__setattr__(self, "width", width)

    @classmethod
    def from_spacing(cls, size: int, spacing: float) -> Grid:
        """The grid of ``size`` samples ``spacing`` metres apart."""
        if not (isinstance(spacing, numbers.Real) and math.isfinite(spacing) and spacing > 0):
            raise ParameterError(f"Grid spacing must be a positive, finite length in metres, got {spacing!r}")
        return cls(size, float(size) * float(spacing))

    @property
    def spacing(self) -> float:
        """Distance between neighbouring samples, metres."""
        return self.width / self.size

    @property
    def centre(self) -> int:
        """Index of the sample on the optical axis."""
        return self.size // 2

    @property
    def extent(self) -> tuple[float, float]:
        """Coordinates of the first and last samples, metres."""
        return (-self.centre * self.spacing, (self.size - 1 - self.centre) * self.spacing)

    def indices(self, device=None) -> torch.Tensor:
        """Signed sample indices ``i - size // 2`` as int64, ``(size,)``."""
        return torch.arange(self.size, device=device, dtype=torch.int64) - self.centre

    def coords(self, dtype: torch.dtype = torch.float64, device=None) -> torch.Tensor:
        """Sample coordinates in metres, ``(size,)``; formed in float64, then cast."""
        x = self.indices(device).to(torch.float64) * self.spacing
        return x.to(dtype)

    def meshgrid(self, dtype: torch.dtype = torch.float64, device=None) -> tuple[torch.Tensor, torch.Tensor]:
        """``(x, y)`` coordinate planes, each ``(size, size)``; x varies along dim -1, y along dim -2."""
        c = self.coords(dtype, device)
        return c[None, :].expand(self.size, self.size), c[:, None].expand(self.size, self.size)

    def radius2(self, dtype: torch.dtype = torch.float64, device=None) -> torch.Tensor:
        """Squared distance from the axis, ``x² + y²``, ``(size, size)``, formed in float64."""
        c = self.coords(torch.float64, device)
        return (c[None, :] ** 2 + c[:, None] ** 2).to(dtype)

    def radial(self, fn, device=None, *, rows: int | None = None, work: dict | None = None) -> torch.Tensor:
        """``fn(x² + y²)`` on this grid, evaluated on one quadrant and mirrored (see :func:`radial_map`)."""
        n, c = self.size, self.centre
        q = _quadrant(c + 1, c + 1, self.spacing, fn, rows, work, device)  # offsets 0..c on both axes
        lead, r = q.shape[:-2], n - c  # offsets 0..r-1 right of and below the axis, c..1 left and above
        out = _buffer(work, "result", (*lead, n, n), q.dtype, q.device)
        # mirrored by flips and block copies (faster on the CPU than two index_select gathers), a few
        # rows at a time so that the flipped temporaries stay small
        out[..., c:, c:] = q[..., :r, :r]
        if not c:
            return out
        blk = max(1, 2**21 // max(1, q[..., :1, :1].numel() * n))
        for a in range(0, r, blk):
            b = min(r, a + blk)
            out[..., c + a : c + b, :c] = q[..., a:b, 1 : c + 1].flip(-1)
        for a in range(0, c, blk):  # out rows a..b-1 sit at offsets c-a..c-b+1 above the axis
            b = min(c, a + blk)
            rows_up = q[..., c - b + 1 : c - a + 1, :].flip(-2)
            out[..., a:b, c:] = rows_up[..., :r]
            out[..., a:b, :c] = rows_up[..., 1 : c + 1].flip(-1)
        return out

    def radial_rows(self, fn, first: int, stop: int, device=None) -> torch.Tensor:
        """``fn(x² + y²)`` on the whole rows at the row offsets ``first … stop − 1`` from the axis (which the
        rows at minus those offsets share): ``fn`` evaluated on their right halves in float64, mirrored.

        Shape:
            ``(..., stop − first, size)``, the leading shape ``fn``'s.
        """
        n, c = self.size, self.centre
        u = torch.arange(max(c + 1, stop), device=device, dtype=torch.float64) * self.spacing
        half = fn(u[None, : c + 1] ** 2 + u[first:stop, None] ** 2)  # column offsets 0 … c
        return torch.cat([half[..., 1 : c + 1].flip(-1), half[..., : n - c]], dim=-1)

    def contains(self, other: Grid, rtol: float = 1e-9) -> bool:
        """Whether ``other``'s samples all lie on this grid's lattice and inside it."""
        if not math.isclose(other.spacing, self.spacing, rel_tol=rtol):
            return False
        return other.centre <= self.centre and (other.size - other.centre) <= (self.size - self.centre)
