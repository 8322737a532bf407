"""Spectral scaling: exact propagations at a few anchor wavelengths, each rescaled to the wavelengths near it.

For a pupil mask that does not depend on λ, the focal-plane irradiance of the Fourier methods is a
scaled copy of itself, ``I_λ(x) = (λa/λ)² I_λa(x·λa/λ)``: the zoom DFT's kernel is
``exp(−2πj x·x′/(λ_m f))`` (Eq. 4, Eq. 7). What breaks the scaling is the optical path that the lens
leaves uncancelled, ``W(s) = path(s) + lens(s)`` (Ochoa's ``r_n − z`` against the thin lens's
``−s/(2f)`` leaves ``≈ −s²/(8f³)``), whose phase ``k·W`` goes as 1/λ; the obliquity ``1/r_n − jk``
departs from ``−jk`` by ``1/(k r_n) ≈ 10⁻⁵``. So the wavelengths are grouped such that, within a group,
the phase of ``W`` at the pupil grid's edge is within ``tolerance`` waves of the anchor's (and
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

import numpy as np
import torch

from ..optics.grid import Grid
from ..optics.lens import lens_path
from ..optics.ochoa import ochoa_path
from ..optics.sweep import PSFSweep

__all__ = ["ANCHOR_WAVES", "MAX_SCALE", "residual_path", "anchor_groups", "scaled_accumulate"]

ANCHOR_WAVES = 0.05
"""Default tolerance (waves) on the λ-dependent residual phase within one anchor group
(``benchmarks/spectral_scaling.py`` measures the kernel's error against the exact path)."""

MAX_SCALE = 0.05
"""Largest ``|λa/λ − 1|`` an anchor serves: bounds the padding of its window (≤ 5 % of the window)."""

SCALED_METHODS = ("ochoa", "fresnel")


def residual_path(method: str, grid: Grid, focal_length: float, lens: str = "thin") -> float:
    """Largest ``|path(s) + lens(s)|`` (metres) over ``s ≤ (grid.width/2)²``: the lens's uncancelled path."""
    s = torch.linspace(0.0, (grid.width / 2) ** 2, 1025, dtype=torch.float64)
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


def _edge_indices(sigma: np.ndarray, m: int, padded: int, s: int, device):
    """Summed-area-table taps of each wavelength's scaled pixel edges: ``(K, 4, M+1)`` indices and weights.

    The table is read between its entries by cubic convolution (Keys, a = −½; exact for cubics, so the
    sub-samples are integrated as a smooth curve, not as steps); taps beyond the table repeat its ends.
    """
    last = padded * s
    e = np.arange(m + 1, dtype=np.float64) - m // 2 - 0.5  # pixel edges, in pixels from the axis
    x = np.clip((sigma[:, None] * e[None, :] + padded // 2 + 0.5) * s, 0.0, last)  # in sub-samples from the first edge
    lo = np.minimum(np.floor(x), last - 1)
    t = x - lo
    weights = np.stack([((-0.5 * t + 1.0) * t - 0.5) * t, (1.5 * t - 2.5) * t * t + 1.0,
                        ((-1.5 * t + 2.0) * t + 0.5) * t, (0.5 * t - 0.5) * t * t], axis=1)
    taps = np.clip(lo[:, None, :] + np.arange(-1, 3)[None, :, None], 0, last)
    return (torch.as_tensor(taps, dtype=torch.int64, device=device),
            torch.as_tensor(weights, dtype=torch.float64, device=device))


def _cubic_select(table: torch.Tensor, dim: int, taps: torch.Tensor, weights: torch.Tensor, work: dict,
                  name: str) -> torch.Tensor:
    """``table`` read at the points whose taps and weights are ``(4, P)`` along ``dim``, into reused buffers."""
    shape = list(table.shape)
    shape[dim] = taps.shape[-1]
    res = work.get(name)
    if res is None or list(res.shape) != shape:
        res = work[name] = table.new_empty(shape)
        work[name + "tap"] = table.new_empty(shape)
    tap = work[name + "tap"]
    res.zero_()
    for d in range(4):
        torch.index_select(table, dim, taps[d], out=tap)
        res.addcmul_(tap, weights[d] if dim == table.ndim - 1 else weights[d][:, None])
    return res


def scaled_accumulate(mask: torch.Tensor, grid: Grid, out: Grid, wl: np.ndarray, w: torch.Tensor, total: torch.Tensor,
                      *, supersample: int, tolerance: float, bar=None, **sweep_kwargs) -> tuple[torch.Tensor, int]:
    """``Σ_k w[:, k] · I_k`` as :func:`~torchglare.spectral.psf._accumulate` gives it, from anchor propagations.

    Args:
        w: ``(C, K)`` float64 weights on the device; total: ``(K,)`` each wavelength's retinal power.
        sweep_kwargs: ``focal_length``, ``refractive_index``, ``method``, ``lens``, ``check_sampling``
            (as for :class:`~torchglare.optics.PSFSweep`, transform ``"czt"``).

    Returns:
        ``(C, M, M)`` float64 and the number of anchors propagated. No device value is read back.
    """
    f, n = sweep_kwargs["focal_length"], sweep_kwargs["refractive_index"]
    residual = residual_path(sweep_kwargs["method"], grid, f, sweep_kwargs.get("lens", "thin"))
    groups = anchor_groups(wl, residual, n, tolerance)
    anchor_of = np.empty(len(wl), dtype=np.int64)
    for members, a in groups:
        anchor_of[members] = a
    sigma = wl[anchor_of] / wl
    m, s, dev = out.size, int(supersample), w.device
    pad = int(math.ceil(max(0.0, float(sigma.max()) - 1.0) * (m / 2 + 1))) + (1 if sigma.max() > 1 else 0)
    padded = m + 2 * pad
    sweep = PSFSweep(mask, grid, Grid(padded, padded * out.spacing), wl[[a for _, a in groups]], supersample=s,
                     transform="czt", **sweep_kwargs)
    lo, frac = _edge_indices(sigma, m, padded, s, dev)
    anchor_t = torch.as_tensor(anchor_of, device=dev)
    coef = w * (total / total[anchor_t])[None, :] / (s * s)  # each wavelength's own power; sub-sample sums → means
    acc = torch.zeros(w.shape[0], m, m, dtype=torch.float64, device=dev)
    _scaled_loop(sweep, groups, lo, frac, coef, acc, padded * s + 1, bar)
    return acc, len(groups)


def _scaled_loop(sweep: PSFSweep, groups, lo: torch.Tensor, frac: torch.Tensor, coef: torch.Tensor, acc: torch.Tensor,
                 side: int, bar) -> None:
    """Adds every wavelength's rescaled anchor into ``acc`` ``(C, M, M)``; queues device work only (no host read)."""
    m = acc.shape[-1]
    table = torch.zeros(side, side, dtype=torch.float64, device=acc.device)  # the summed-area table, reused
    work: dict = {}
    box = acc.new_empty(m, m)
    for g, (members, _) in enumerate(groups):
        fine = sweep(g, g + 1, binned=False)[0]
        table[1:, 1:].copy_(fine)
        del fine
        table[1:, 1:].cumsum_(dim=-1).cumsum_(dim=-2)
        for k in members.tolist():
            cols = _cubic_select(table, 1, lo[k], frac[k], work, "x")  # (L, M+1)
            c = _cubic_select(cols, 0, lo[k], frac[k], work, "y")  # (M+1, M+1)
            # the cubic may undershoot by rounding where the table is flat: no negative irradiance
            torch.sub(c[1:, 1:], c[:-1, 1:], out=box).sub_(c[1:, :-1]).add_(c[:-1, :-1]).clamp_(min=0.0)
            acc.addcmul_(coef[:, k, None, None], box[None])
        if bar is not None:
            bar.update(len(members))
