"""``|F[aperture · pupil factor]|²`` on a retinal window, the factor formed a block of rows at a time (Eq. 4, Eq. 7).

The Fourier methods' pupil factor is radial, ``fn(x² + y²)``: the rows at ±y share it. A block of row
offsets is evaluated (on its right half, mirrored: :meth:`~torchglare.optics.grid.Grid.radial_rows`),
multiplies the aperture's rows above and below the axis, and is transformed along x at once; then
the y axis. Neither the factor nor the product is formed on the whole plane — K·N² complex samples
per chunk of wavelengths, whose first touch (page faults) was as much of the spectral PSF's time as
the transforms — and no complex copy of a real aperture is made. The zoom DFT is the one
:func:`~torchglare.optics.fourier.fourier_window` takes for ``transform="czt"``: the centred real-GEMM
form on an axis-centred window (:mod:`~torchglare.optics.centred_dft`), else the matrix or Bluestein
zoom DFT (:mod:`~torchglare.optics.czt`), chosen by the same rule.
"""

from __future__ import annotations

import torch

from .centred_dft import _unfold, centred_dft_matrix
from .czt import bluestein, bluestein_chirps, zoom_dft_algorithm, zoom_dft_matrix
from .grid import Grid, _buffer
from .phase import real_dtype

__all__ = ["factor_product_intensity"]

_BLOCK_ELEMENTS = 2**19  # complex samples of one block's temporaries (4 MB in complex64): they stay in cache


def _planes(f: torch.Tensor, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Real and imaginary planes of ``f · rows``, contiguous (a real aperture multiplies each plane)."""
    if rows.is_complex():
        z = f * rows
        return z.real.contiguous(), z.imag.contiguous()
    return f.real * rows, f.imag * rows


def _intensity(u: torch.Tensor, out: torch.Tensor | None) -> torch.Tensor:
    """``|u|²``, into ``out`` when given."""
    if out is None:
        return u.real.square().add_(u.imag.square())
    return torch.mul(u.real, u.real, out=out).addcmul_(u.imag, u.imag)


def _row_blocks(grid: Grid, width: int, k: int):
    """``(rows below, rows above, factor rows)`` per block of row offsets ``|y|``: the plane's row slices at
    ``+i`` and ``−i`` (ascending) and, for each, the slice of the block's factor rows and whether to flip."""
    n, c = grid.size, grid.centre
    b = max(1, _BLOCK_ELEMENTS // max(1, k * width))
    for i0 in range(0, c + 1, b):
        i1 = min(c + 1, i0 + b)
        parts = []
        below = min(i1, n - c) - i0  # offsets i0 … i0 + below − 1 at rows c + i
        if below > 0:
            parts.append((slice(c + i0, c + i0 + below), slice(0, below), False))
        a0 = max(i0, 1)  # offsets a0 … i1 − 1 at rows c − i, ascending rows: flipped factor rows
        if a0 < i1:
            parts.append((slice(c - i1 + 1, c - a0 + 1), slice(a0 - i0, i1 - i0), True))
        yield i0, i1, parts


def _factor_rows(grid: Grid, fn, width: int, k: int, device):
    """``(plane rows, their factor rows)`` block by block: each block of offsets evaluated once, for the rows
    below the axis and (flipped) above it."""
    for i0, i1, parts in _row_blocks(grid, width, k):
        f = grid.radial_rows(fn, i0, i1, device)
        for rows, sel, flip in parts:
            yield rows, (f[..., sel, :].flip(-2) if flip else f[..., sel, :])


def factor_product_intensity(mask: torch.Tensor, grid: Grid, fn, out: Grid, scale: torch.Tensor, *,
                             offset: float = 0.0, dtype: torch.dtype = torch.complex64, out_buffer: torch.Tensor | None = None,
                             work: dict | None = None) -> torch.Tensor:
    """``|Σ_n mask[n]·fn(x_n² + y_n²)·exp(−2πj (x·x_n + y·y_n)/scale)|²`` at the samples of ``out``.

    What ``fourier_window(mask · factor_map, grid, out, scale, transform="czt", offset=offset)`` gives,
    squared, without the factor map (module docstring). ``fn``: float64 ``s`` ``(a, b)`` → complex
    ``dtype`` ``(K, a, b)`` (a method's ``pupil_factor.radial``); ``scale``: ``λ_m·z`` ``(K,)`` float64.
    Not differentiable (the rows are written into buffers): callers with a mask that needs gradients
    form the factor map. ``out_buffer``: a ``(K, M, M)`` tensor to write the result into; ``work``: a dict
    in which the intermediate planes are kept and reused by the next call of the same shape.

    Shape:
        ``mask``: ``(N, N)`` real or complex on ``grid``; output ``(K, M, M)`` real, ``M = out.size``.
    """
    n, m, dev = grid.size, out.size, mask.device
    k = scale.shape[0]
    rdt = real_dtype(dtype)
    step = out.spacing * grid.spacing / scale
    algorithm = zoom_dft_algorithm(n, m)
    if algorithm == "matmul" and offset == 0.0:
        cs = centred_dft_matrix(n, m, step, dtype, dev)  # (K, 2T, N)
        cs_t = cs.transpose(-1, -2)
        re, im = (_buffer(work, name, (k, n, cs.shape[-2]), rdt, dev) for name in ("re", "im"))
        for rows, fr in _factor_rows(grid, fn, n, k, dev):
            zr, zi = _planes(fr, mask[rows])
            re[:, rows] = zr @ cs_t
            im[:, rows] = zi @ cs_t
        u = _unfold(torch.complex(cs @ re, cs @ im), m)  # (K, q_y, [A_x; B_x])
        return _intensity(_unfold(u.transpose(-1, -2), m).transpose(-1, -2), out_buffer)
    start = (offset - out.centre * out.spacing) * grid.spacing / scale
    along = _buffer(work, "along", (k, n, m), dtype, dev)  # transformed along x
    if algorithm == "matmul":
        e = zoom_dft_matrix(n, m, step, start, dtype, dev)  # (K, m, N)
        e_t = e.transpose(-1, -2)
        for rows, fr in _factor_rows(grid, fn, n, k, dev):
            along[:, rows] = (fr * mask[rows]) @ e_t
        return _intensity(e @ along, out_buffer)
    chirps = bluestein_chirps(n, m, step[:, None, None], start[:, None, None], dtype, dev)  # both axes: same frequencies
    width = chirps[3]
    for rows, fr in _factor_rows(grid, fn, width, k, dev):
        along[:, rows] = bluestein(fr * mask[rows], chirps)
    intensity = torch.empty(k, m, m, dtype=rdt, device=dev) if out_buffer is None else out_buffer
    cols = max(1, _BLOCK_ELEMENTS // max(1, k * width))
    for j0 in range(0, m, cols):
        u = bluestein(along[..., j0 : j0 + cols].transpose(-1, -2), chirps)  # (K, cols, m): along y
        intensity[..., j0 : j0 + cols] = u.real.square().add_(u.imag.square()).transpose(-1, -2)
    return intensity
