"""Spectral scaling: exact propagations at a few anchor wavelengths, each rescaled to the wavelengths near it.

For a pupil mask that does not depend on λ, the focal-plane irradiance of the Fourier methods is a
scaled copy of itself, ``I_λ(x) = (λa/λ)² I_λa(x·λa/λ)``: the zoom DFT's kernel is
``exp(−2πj x·x′/(λ_m f))`` (Eq. 4, Eq. 7). What breaks the scaling is the optical path that the lens
leaves uncancelled, ``W(s) = path(s) + lens(s)`` (Ochoa's ``r_n − z`` against the thin lens's
``−s/(2f)`` leaves ``≈ −s²/(8f³)``), whose phase ``k·W`` goes as 1/λ; the obliquity ``1/r_n − jk``
departs from ``−jk`` by ``1/(k r_n) ≈ 10⁻⁵``. So the wavelengths are grouped such that, within a group,
the phase of ``W`` at the mask's outermost open sample is within ``tolerance`` waves of the anchor's (and
``|λa/λ − 1| ≤`` :data:`MAX_SCALE`).

Each wavelength's pixel is the anchor's irradiance integrated over that pixel scaled by ``λa/λ``,
read from the summed-area table of the anchor's sub-samples (the table's entries at the sub-sample
edges are exact, as the binning of the exact path takes them; between them it is read by cubic
convolution), times the ratio of the two
wavelengths' retinal power, so every wavelength's light is the exact one. The anchor's window is padded
by what the largest scale needs. At ``λ = λa`` the result is the exact path's binning.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch

from ..optics.grid import Grid
from ..optics.lens import lens_path
from ..optics.ochoa import ochoa_path
from ..optics.sampling import band_limited_supersample
from ..optics.phase import real_dtype
from ..optics.sweep import PSFSweep

__all__ = ["ANCHOR_WAVES", "MAX_SCALE", "support_radius", "sub_samples_resolve", "residual_path", "anchor_groups", "scaled_accumulate"]

ANCHOR_WAVES = 0.1
"""Default tolerance (waves) on the λ-dependent residual phase within one anchor group. Measured against
the exact path (``benchmarks/spectral_scaling.py``; 3 mm pupil, 401 wavelengths, 6.49 µm and 2.08 µm pixels):
12 propagations instead of 401, kernel L1 ≤ 0.2 %, ring means ≤ 0.4 %, needle contrast ≤ 0.3 %."""

MAX_SCALE = 0.05
"""Largest ``|λa/λ − 1|`` an anchor serves: bounds the padding of its window (≤ 5 % of the window)."""

SCALED_METHODS = ("ochoa", "fresnel")


def support_radius(mask: torch.Tensor, grid: Grid) -> float:
    """Distance (m) from the axis to the farthest sample of ``mask`` that lets light through (one host read).

    Row by row, the farthest open sample is the first or the last open one: only byte-sized planes of
    N² are formed (no float64 r² plane, whose pages were a visible part of ``spectral_psf``'s system time)."""
    x = grid.coords(dtype=torch.float64, device=mask.device)
    on = (mask != 0).view(torch.uint8)
    n = on.shape[-1]
    first = on.argmax(dim=-1)  # the first open column of each row (0 for a closed row)
    last = (n - 1) - on.flip(-1).argmax(dim=-1)
    reach = torch.maximum(x[first] ** 2, x[last] ** 2) + x ** 2
    r2 = torch.where(on.amax(dim=-1) > 0, reach, torch.zeros_like(reach)).max()
    return math.sqrt(float(r2))


def sub_samples_resolve(mask: torch.Tensor, grid: Grid, out: Grid, wavelengths, supersample: int, focal_length: float,
                        refractive_index: float) -> bool:
    """Whether ``out``'s sub-samples meet the band-limited rule (:func:`~torchglare.optics.band_limited_supersample`)
    at the shortest wavelength: only then do they hold each pixel's light as cell means that can be re-divided
    at scaled pixel edges, for ``out`` and any finer window. (The mask's outermost open sample, less one grid
    spacing for its anti-aliased edge, stands for the pupil radius.) Coarser sub-samples are point samples of
    the pixel, as on the exact path: each window is then scaled from anchors at its own sub-samples
    (:func:`~torchglare.spectral.spectral_psf`), within twice the exact path's own error at those sub-samples."""
    radius = max(0.0, support_radius(mask, grid) - grid.spacing)
    lam = float(np.min(wavelengths)) / refractive_index
    return int(supersample) >= band_limited_supersample(out.spacing, radius, lam, focal_length)


def residual_path(method: str, grid: Grid, focal_length: float, lens: str = "thin", radius: float | None = None) -> float:
    """Largest ``|path(s) + lens(s)|`` (metres) over ``s ≤ radius²`` (default the grid's half-width): the
    lens's uncancelled path."""
    reach = grid.width / 2 if radius is None else radius
    s = torch.linspace(0.0, reach**2, 1025, dtype=torch.float64)
    path = ochoa_path(s, focal_length) if method == "ochoa" else s / (2.0 * focal_length)
    return float((path + lens_path(s, focal_length, lens)).abs().max())


def anchor_groups(wavelengths, residual: float, refractive_index: float, tolerance: float,
                  max_scale: float = MAX_SCALE) -> list[tuple[np.ndarray, int]]:
    """Groups of wavelength indices and each group's anchor index (wavelengths in any order).

    Scanning from the shortest wavelength, each anchor is the longest wavelength within ``tolerance``
    waves (of ``residual·n/λ``) and ``max_scale`` of the group's first one; the group then runs on while
    its members stay within both of the anchor.
    """
    wl = np.asarray(wavelengths, dtype=np.float64)
    waves = residual * refractive_index / wl
    order = np.argsort(wl, kind="stable")

    def near(p: int, q: int) -> bool:
        return abs(waves[p] - waves[q]) <= tolerance and abs(wl[p] / wl[q] - 1.0) <= max_scale

    groups, i, k = [], 0, len(order)
    while i < k:
        a = i
        while a + 1 < k and near(order[i], order[a + 1]):
            a += 1
        j = a
        while j + 1 < k and near(order[a], order[j + 1]):
            j += 1
        groups.append((order[i : j + 1], int(order[a])))
        i = j + 1
    return groups


def _edge_indices(sigma: np.ndarray, m: int, padded: int, s: int, device, pitch: float = 1.0):
    """Summed-area-table taps of each wavelength's scaled pixel edges: ``(K, T, M+1)`` indices (distinct and
    ascending per edge; ``T = 4``, fewer only for a table shorter than four entries) and weights, the indices counted from the start of the block (a slice) of the table
    that they read.

    ``pitch``: the window's pixel pitch in pixels of the anchor's (padded) window. The table is read between
    its entries by cubic convolution (Keys, a = −½; exact for cubics, so the sub-samples are integrated as a
    smooth curve, not as steps); taps beyond the table repeat its ends.
    """
    last = padded * s
    e = np.arange(m + 1, dtype=np.float64) - m // 2 - 0.5  # pixel edges, in pixels from the axis
    x = np.clip((sigma[:, None] * e[None, :] * pitch + padded // 2 + 0.5) * s, 0.0, last)  # in sub-samples from the first edge
    lo = np.minimum(np.floor(x), last - 1)
    t = x - lo
    weights = np.stack([((-0.5 * t + 1.0) * t - 0.5) * t, (1.5 * t - 2.5) * t * t + 1.0,
                        ((-1.5 * t + 2.0) * t + 0.5) * t, (0.5 * t - 0.5) * t * t], axis=1)
    # the taps beyond the table repeat its ends: their weights are merged into the end entries, so that every
    # pixel edge reads n_t distinct, ascending entries (a canonical sparse row: no duplicates to sum)
    n_t = min(4, last + 1)
    start = np.clip(lo - 1, 0, last - (n_t - 1))
    merged = np.zeros((weights.shape[0], n_t, weights.shape[2]))
    kk, pp = np.meshgrid(np.arange(weights.shape[0]), np.arange(weights.shape[2]), indexing="ij")
    for d in range(4):
        np.add.at(merged, (kk, (np.clip(lo + d - 1, 0, last) - start).astype(np.int64), pp), weights[:, d])
    weights = merged
    taps = start[:, None, :] + np.arange(n_t)[None, :, None]
    first = int(taps.min())  # the block of the table a window reads (a finer window reads only its middle)
    return (torch.as_tensor(taps - first, dtype=torch.int64, device=device),
            torch.as_tensor(weights, dtype=torch.float64, device=device), slice(first, int(taps.max()) + 1))


def scaled_accumulate(mask: torch.Tensor, grid: Grid, out: Grid, wl: np.ndarray, w: torch.Tensor, total: torch.Tensor,
                      *, supersample: int, tolerance: float, bar=None, also=(), **sweep_kwargs) -> tuple[list, int]:
    """``Σ_k w[:, k] · I_k`` as :func:`~torchglare.spectral.psf._accumulate` gives it, from anchor propagations.

    Args:
        w: ``(C, K)`` float64 weights on the device; total: ``(K,)`` each wavelength's retinal power.
        also: further windows (any pitch) read from the same anchors: the anchors' window is padded to hold them.
        sweep_kwargs: ``focal_length``, ``refractive_index``, ``method``, ``lens``, ``check_sampling``
            (as for :class:`~torchglare.optics.PSFSweep`, transform ``"czt"``).

    Returns:
        ``[(C, M, M) float64 for out, then one per window of also]`` and the number of anchors propagated.
        No device value is read back in the loop.
    """
    f, n = sweep_kwargs["focal_length"], sweep_kwargs["refractive_index"]
    residual = residual_path(sweep_kwargs["method"], grid, f, sweep_kwargs.get("lens", "thin"), support_radius(mask, grid))
    groups = anchor_groups(wl, residual, n, tolerance)
    anchor_of = np.empty(len(wl), dtype=np.int64)
    for members, a in groups:
        anchor_of[members] = a
    sigma = wl[anchor_of] / wl
    windows = [out, *also]
    s, dev, p = int(supersample), w.device, out.spacing
    # the anchors' window holds every window's pixels at the largest scale, with a pixel to spare
    reach = max(max(1.0, float(sigma.max())) * (g.size / 2 + 1) * g.spacing / p for g in windows)
    pad = max(0, int(math.ceil(reach - out.size / 2)) + (1 if sigma.max() > 1 or len(windows) > 1 else 0))
    padded = out.size + 2 * pad
    sweep = PSFSweep(mask, grid, Grid(padded, padded * p), wl[[a for _, a in groups]], supersample=s,
                     transform="czt", **sweep_kwargs)
    taps = [_edge_indices(sigma, g.size, padded, s, dev, g.spacing / p) for g in windows]
    anchor_t = torch.as_tensor(anchor_of, device=dev)
    coef = w * (total / total[anchor_t])[None, :]  # each wavelength's own power
    accs = [torch.zeros(w.shape[0], g.size, g.size, dtype=torch.float64, device=dev) for g in windows]
    # table sums of sub-samples → mean irradiance over each window's pixel (area (pitch·s)² sub-samples)
    norms = [1.0 / (s * g.spacing / p) ** 2 for g in windows]
    _scaled_loop(sweep, groups, taps, coef, accs, norms, padded * s + 1, bar)
    return accs, len(groups)


def _summed_area_(plane: torch.Tensor) -> torch.Tensor:
    """``plane.cumsum(-1).cumsum(-2)`` in place, bitwise: the cumulative sum down the columns as one row added
    to the next (a contiguous pass each; torch's in-place cumsum along dim −2 strides through the plane, 3-5×
    slower on 7525² float64)."""
    plane.cumsum_(dim=-1)
    for i in range(1, plane.shape[-2]):
        plane[i].add_(plane[i - 1])
    return plane


def _tap_rows(taps: torch.Tensor, weights: torch.Tensor, width: int) -> torch.Tensor:
    """The ``(T, P)`` taps (distinct, ascending per edge: :func:`_edge_indices`) as a sparse ``(P, width)`` CSR
    matrix: one sparse product reads the table's rows once, where four gathers and weighted sums pass over them
    eight times. Built from the index tensors as they are (no coalescing, which reads a count back)."""
    t, p = taps.shape
    crow = torch.arange(0, t * p + 1, t, device=taps.device)
    with warnings.catch_warnings():  # "sparse CSR support is in beta"; products with a dense matrix are not
        warnings.simplefilter("ignore", UserWarning)
        return torch.sparse_csr_tensor(crow, taps.t().reshape(-1), weights.t().reshape(-1), (p, width),
                                       check_invariants=False)


def _scaled_loop(sweep: PSFSweep, groups, taps: list, coef: torch.Tensor, accs: list, norms: list, side: int, bar) -> None:
    """Adds every wavelength's rescaled anchor into each ``accs[i]`` ``(C, M_i, M_i)``; queues device work only."""
    table = torch.zeros(side, side, dtype=torch.float64, device=coef.device)  # the summed-area table, reused
    boxes = [acc.new_empty(acc.shape[-2:]) for acc in accs]
    # the reads' outputs, reused (megabytes per wavelength: as fresh blocks, glibc maps and faults them in)
    reads = [(table.new_empty(idx.shape[-1], block.stop - block.start), table.new_empty(idx.shape[-1], idx.shape[-1]))
             for idx, _, block in taps]
    n = sweep.grid.size
    chunk = max(1, min(len(groups), 2**28 // max(1, 4 * n * n + 2 * (side - 1) ** 2)))  # as spectral_psf's chunks
    fine_all = None
    for start in range(0, len(groups), chunk):
        stop = min(start + chunk, len(groups))
        if fine_all is None:
            fine_all = table.new_empty((stop - start, side - 1, side - 1), dtype=real_dtype(sweep.cdt))
        fine = sweep(start, stop, binned=False, out=fine_all[: stop - start])  # anchors propagated together
        for j, (members, _) in enumerate(groups[start:stop]):
            table[1:, 1:].copy_(fine[j])
            _summed_area_(table[1:, 1:])
            for k in members.tolist():
                for i, ((idx, wts, block), acc, box) in enumerate(zip(taps, accs, boxes)):
                    sub = table[block, block]  # the block the window reads: its rows, then their columns
                    tap = _tap_rows(idx[k], wts[k], sub.shape[0])
                    rows, c = reads[i]
                    torch.mm(torch.mm(tap, sub, out=rows), tap.t(), out=c)  # (M+1, L), then (M+1, M+1)
                    # the cubic may undershoot by rounding where the table is flat: no negative irradiance
                    torch.sub(c[1:, 1:], c[:-1, 1:], out=box).sub_(c[1:, :-1]).add_(c[:-1, :-1]).clamp_(min=0.0)
                    acc.addcmul_(coef[:, k, None, None] * norms[i], box[None])
            if bar is not None:
                bar.update(len(members))
