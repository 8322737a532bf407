"""The tail extension evaluated on the whole plane (``torchglare.spectral.tail.extend_psf`` until it was formed on
one quadrant): the reference that the quadrant evaluation is tested against."""

import dataclasses
import math

import numpy as np
import torch

from torchglare.optics.grid import Grid
from torchglare.spectral.tail import _RADII, _TAPER, _bands, _radial_model


def _steepening_full(free: torch.Tensor, rho: torch.Tensor, seam: float, fraction: torch.Tensor) -> torch.Tensor:
    """Per channel, the exponent ``α ≥ 0`` for which ``Σ free · (ρ/seam)^−α`` (``ρ ≥ seam``) is ``fraction``
    of ``Σ free``: 0 where ``fraction ≥ 1``, NaN where even a tail ending at the seam carries more.
    Solved by bisection on the ring sums (128 log-spaced bins of ``ρ`` beyond the seam)."""
    out = torch.zeros(free.shape[0], dtype=torch.float64)
    r = (rho / seam).clamp_min(1.0).reshape(-1)
    bins = torch.bucketize(r.log(), torch.linspace(0.0, float(r.max().log()) + 1e-9, 129, dtype=torch.float64)[1:-1])
    centre = torch.zeros(128, dtype=torch.float64).index_add_(0, bins, r) / torch.bincount(bins, minlength=128).clamp_min(1)
    centre[0] = 1.0  # the fade ring and the seam: never steepened
    for c in range(free.shape[0]):
        if not fraction[c] < 1:
            continue
        rings = torch.zeros(128, dtype=torch.float64).index_add_(0, bins, free[c].reshape(-1))
        goal = float(fraction[c]) * float(rings.sum())
        if float(rings[0]) >= goal:
            out[c] = float("nan")
            continue
        lo, hi = 0.0, 64.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if float((rings * centre ** -mid).sum()) > goal else (lo, mid)
        out[c] = hi
    return out


def extend_psf_full(psf, eye, size: int):
    """``extend_psf`` as it was: every term on the whole ``size × size`` plane."""
    if not (isinstance(size, int) and size > 0 and size % 2 == 1):
        raise ValueError(f"size must be a positive odd number of pixels, got {size!r}")
    m = psf.out.size
    if size <= m:
        return psf
    pitch = psf.out.spacing
    kernels = torch.cat([psf.kernels, psf.luminance], dim=0)  # (5, M, M): L, M, S, rod, V
    dtype, device = kernels.dtype, kernels.device

    coords = (torch.arange(size, dtype=torch.float64) - size // 2) * pitch
    rho = torch.sqrt(coords[:, None] ** 2 + coords[None, :] ** 2)
    # the model is smooth (ring-averaged): sampled at log-spaced radii, interpolated in log–log
    radii = torch.logspace(math.log10(pitch / 4), math.log10(float(rho.max()) * 1.001), _RADII, dtype=torch.float64)
    centres, weights = _bands(psf.wavelengths, psf.weights)
    prof = _radial_model(eye, centres, weights, radii)  # (4, R)
    prof = torch.cat([prof, 0.5 * (prof[:1] + prof[1:2])])  # V: the mean of the L and M shapes
    log_r = np.log(rho.clamp_min(pitch / 4).numpy())
    model = torch.stack([torch.from_numpy(np.exp(np.interp(log_r, np.log(radii.numpy()), np.log(p.clamp_min(1e-300).numpy()))))
                         for p in prof])
    # a disc, not a square, faded out over its outer _TAPER of radius: no edge shows at any contrast
    edge = (size // 2) * pitch
    fade = ((edge - rho) / (_TAPER * edge)).clamp(0.0, 1.0)
    model = model * (0.5 - 0.5 * torch.cos(math.pi * fade)) * pitch * pitch  # (5, size, size): fraction per pixel

    # computed kernel inside the window's inscribed circle, cross-faded into the tail over its outer ring
    lo, hi = size // 2 - m // 2, size // 2 + m // 2 + 1
    seam = (m // 2) * pitch
    band = max(2, m // 16) * pitch
    keep = torch.zeros(size, size, dtype=torch.float64)
    keep[lo:hi, lo:hi] = (0.5 - 0.5 * torch.cos(math.pi * ((seam - rho[lo:hi, lo:hi]) / band).clamp(0.0, 1.0)))
    ring = (keep > 0) & (keep < 1)
    big = torch.zeros(kernels.shape[0], size, size, dtype=torch.float64)
    big[:, lo:hi, lo:hi] = kernels.cpu().double()
    # c: the tail meets the computed kernel's mean over the fade ring, but adds no light: the kept
    # kernel plus the tail never exceeds what the window held plus what it reported outside
    outside = torch.cat([psf.outside.cpu().double(), (1.0 - psf.luminance.double().sum()).reshape(1).cpu()]).clamp_min(0.0)
    match = big[:, ring].sum(-1) / model[:, ring].sum(-1).clamp_min(1e-300)
    dropped = (big * (1 - keep)).sum((-2, -1))
    free = model * (1 - keep)
    budget = (dropped + outside) / free.sum((-2, -1)).clamp_min(1e-300)
    steep = _steepening_full(free, rho, seam, budget / match.clamp_min(1e-300))
    scale = torch.where(steep.isfinite(), match, torch.minimum(match, budget))
    tail = scale[:, None, None] * free * (rho / seam).clamp_min(1.0)[None] ** -steep.nan_to_num(0.0)[:, None, None]
    tail = tail * ((dropped + outside) / tail.sum((-2, -1)).clamp_min(1e-300)).clamp(max=1.0)[:, None, None]
    out = (big * keep + tail).to(dtype).to(device)
    held = tail.sum((-2, -1)) - dropped
    info = dict(psf.info, tail=dict(size=size, computed=m, scale=[float(s) for s in scale], held=[float(h) for h in held]))
    return dataclasses.replace(
        psf,
        lms=out[:3], rod=out[3:4], luminance=out[4:5],
        outside=(outside[:4] - held[:4]).clamp_min(0.0).to(psf.outside.dtype).to(psf.outside.device),
        out=Grid(size, size * pitch), info=info,
    )
