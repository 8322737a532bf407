"""The first axis of the centred zoom DFT on blocks of D rows, through a rank-P factorisation of each block.

The window's frequencies are tiny against the pupil grid's band (|ν| ≤ (m//2)·step, a few 10⁻³ cycles
per sample for the eye), so inside a block of ``D`` consecutive rows the exponentials vary little. With
row ``p = P_k + u`` (``P_k`` the centre of block ``k``, ``u = r − (D − 1)/2``):

    cos 2πν p = cos 2πν P_k · cos 2πν u − sin 2πν P_k · sin 2πν u     (sin alike)

and the ``(2T × D)`` matrix ``[cos 2πν_t u; sin 2πν_t u]`` (all windows' ``ν_t`` stacked) has a tiny
numerical rank: a real basis ``V`` ``(P × D)`` gives ``[cos; sin] ≈ A·V``. So

    Σ_p x_p [cos; sin](2πν_t p) ≈ Σ_{k,d} W[t, (k, d)] Z[(k, d)],   Z[k, d] = Σ_r V[d, r] x[kD + r]

(``W`` built in float64 from the exact block-centre phases and ``A``): ``P·N`` multiply-adds for ``Z``
and ``2T·P·N/D`` for ``W·Z`` instead of ``2T·N`` per column. ``V`` comes from the SVD of the in-block
kernel at 64 Chebyshev frequencies over ``[0, max ν]`` (small whatever the number of windows); ``P``
is the smallest rank whose projection reproduces every in-block entry at the actual frequencies
within the tolerance (measured; by default the working precision's ε). Each kernel entry is then off
by at most √2 times that, and each output by at most that times ``Σ|x_p|``. The last ``N mod D`` rows
are summed exactly with the dense matrix.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
import torch

from ..broadcast import broadcast_shapes
from .phase import turns

__all__ = ["DecimationPlan", "decimation_plan", "decimated_rows", "decimated_product_rows"]

_TWO_PI = 2.0 * math.pi
_BLOCKS = (8, 16, 32, 64, 128, 256)
# the block products V·x are D-by-small GEMMs (poor BLAS efficiency): their multiply-adds count double
_STAGE0_WEIGHT = 2.0


@dataclass(frozen=True)
class DecimationPlan:
    """``D`` rows per block, rank ``P``, ``basis`` V ``(P, D)`` and ``weights`` W ``(*S, 2T, (N//D)·P)``
    (real, the working dtype), ``error_bound``: the largest error of a kernel entry (measured)."""

    block: int
    rank: int
    basis: torch.Tensor
    weights: torch.Tensor
    error_bound: float


def _kernel(nu: np.ndarray, d: int) -> np.ndarray:
    """The stacked ``[cos 2πν u; sin 2πν u]`` for the block's offsets ``u`` (ν float64, on the host)."""
    u = np.arange(d, dtype=np.float64) - (d - 1) / 2
    th = _TWO_PI * nu[:, None] * u[None, :]
    return np.concatenate([np.cos(th), np.sin(th)])


def _basis(nu: np.ndarray, d: int, tol: float) -> tuple[np.ndarray, float] | None:
    """The smallest real orthonormal basis ``V`` ``(P, D)``, ``P < D``, of polynomials in the block
    offset whose projection reproduces every entry of :func:`_kernel` within ``tol``, and that largest
    entry error; ``None`` when none of degree < min(D, 48) does.

    Polynomials (Legendre in ``u / (D/2)``, orthonormalised on the block's points by modified
    Gram–Schmidt, twice) rather than an SVD: no LAPACK call, whose threads stall for seconds on a busy
    machine (a 132 × 256 SVD: 4 ms at one thread, up to 2 s at two under load); the error is measured
    on the actual frequencies, entry by entry, as the rank grows one at a time."""
    u = (np.arange(d, dtype=np.float64) - (d - 1) / 2) / (d / 2)
    c = _kernel(nu, d)
    residual = c.copy()
    prev, cur = np.zeros(d), np.ones(d)
    basis = []
    for k in range(min(d - 1, 48)):
        v = cur.copy()
        for _ in range(2):
            for w in basis:
                v -= (w @ v) * w
        v /= np.linalg.norm(v)
        basis.append(v)
        residual -= np.outer(residual @ v, v)
        err = float(np.abs(residual).max())
        if err <= tol:
            return np.stack(basis), err
        prev, cur = cur, ((2 * k + 1) * u * cur - k * prev) / (k + 1)  # Legendre recurrence
    return None


def decimation_plan(n: int, m: int, step: torch.Tensor, dtype: torch.dtype, device=None,
                    tolerance: float | None = None, force: bool = False, host_step=None) -> DecimationPlan | None:
    """The cheapest block size for an ``n``-row centred zoom DFT onto ``m`` samples at ``step`` (cycles
    per sample, float64, any shape ``S``), or ``None`` when no block size beats the dense matrix
    (``force``: the cheapest one even then, ``None`` only when every rank reaches its block size).

    ``tolerance``: the largest error of a kernel entry allowed (default ``torch.finfo(dtype).eps``).
    ``host_step``: the same frequencies as host values (numpy), from which the basis and the rank are
    chosen; by default ``step`` is read back (a host synchronisation when it lives on a GPU). The
    weights are formed from ``step`` on its device.

    Shape:
        ``basis`` ``(P, D)``, ``weights`` ``(*S, 2·(m//2 + 1), (n//D)·P)``.
    """
    tol = torch.finfo(dtype).eps if tolerance is None else float(tolerance)
    t_count = m // 2 + 1
    sp = np.asarray(step.detach().cpu().numpy() if host_step is None else host_step, dtype=np.float64)
    nu = np.unique(np.abs(sp.reshape(-1)[:, None] * np.arange(t_count, dtype=np.float64)[None, :]))
    dense = 2 * t_count * n
    best = None
    for d in _BLOCKS:
        if 4 * d > n:
            break
        found = _basis(nu, d, tol)
        if found is None:
            continue
        v, err = found
        err *= math.sqrt(2.0)  # cos a·Δcos b − sin a·Δsin b: at most √2 times the larger
        p = v.shape[0]
        cost = _STAGE0_WEIGHT * p * (n // d) * d + 2 * t_count * p * (n // d) + 2 * t_count * (n % d)
        if best is None or cost < best[0]:
            best = (cost, d, p, v, err)
        elif cost > 1.5 * best[0]:
            break  # the cost rises with the block size from here on
    if best is None or (best[0] >= dense and not force):
        return None
    _, d, p, vh, err = best
    spd = step.detach().to(dtype=torch.float64)
    dev = spd.device
    basis = torch.as_tensor(vh, device=dev)  # (P, D)
    u = torch.arange(d, dtype=torch.float64, device=dev) - (d - 1) / 2
    t = torch.arange(t_count, dtype=torch.float64, device=dev)
    th = _TWO_PI * (spd[..., None] * t)[..., :, None] * u  # (*S, T, D)
    a = torch.cat([torch.cos(th), torch.sin(th)], dim=-2) @ basis.T  # (*S, 2T, P)
    ac, as_ = a[..., :t_count, :, None], a[..., t_count:, :, None]  # (*S, T, P, 1)
    # block centres P_k = kD + (D − 1)/2 − n//2, phases ν_t·P_k = (ν_t/2)·(2P_k) with 2P_k an integer
    nb = n // d
    twice = 2 * torch.arange(nb, device=dev) * d + (d - 1) - 2 * (n // 2)
    phase = turns(spd[..., None, None] * t[:, None] / 2, twice[None, :]) * _TWO_PI  # (*S, T, nb)
    ca, sa = torch.cos(phase)[..., None, :], torch.sin(phase)[..., None, :]  # (*S, T, 1, nb)
    w_cos = ca * ac - sa * as_  # (*S, T, P, nb)
    w_sin = sa * ac + ca * as_
    w = torch.cat([w_cos, w_sin], dim=-3).transpose(-1, -2)  # (*S, 2T, nb, P): index (k, d) → k·P + d
    w = w.reshape(*w.shape[:-2], nb * p)
    return DecimationPlan(d, p, basis.to(device=device, dtype=dtype), w.to(device=device, dtype=dtype), err)


def decimated_rows(x: torch.Tensor, plan: DecimationPlan, dense: torch.Tensor) -> torch.Tensor:
    """``dense @ x`` over dim −2 (``dense`` the ``(*S, 2T, N)`` matrix ``[cos; sin]``) through ``plan``:
    the first ``(N//D)·D`` rows by blocks, the rest exactly.

    Shape:
        ``x``: ``(..., N, C)`` real; output ``(..., 2T, C)``.
    """
    n, d = x.shape[-2], plan.block
    nb = n // d
    main = x[..., : nb * d, :].reshape(*x.shape[:-2], nb, d, x.shape[-1])
    z = plan.basis @ main  # (..., nb, P, C)
    y = plan.weights @ z.reshape(*x.shape[:-2], nb * plan.rank, x.shape[-1])
    if nb * d < n:
        y = y + dense[..., nb * d :] @ x[..., nb * d :, :]
    return y


_CHUNK_BYTES = 2**26  # the product of one chunk of rows, in a buffer kept from call to call


def decimated_product_rows(x: torch.Tensor, re: torch.Tensor, im: torch.Tensor, plan: DecimationPlan,
                           dense: torch.Tensor, work: dict | None = None) -> torch.Tensor:
    """:func:`decimated_rows` of the planes ``x·re`` and ``x·im`` (a real field times a complex factor),
    formed a chunk of rows at a time (up to 64 MB: one chunk for a 2048² plane) into a buffer kept in
    ``work``, then summed over its blocks. Few large operations: on a shared CPU with two threads each
    parallel region waits for the slower thread, so cache-sized chunks (many small regions) lost 2–3×
    under load, while at one thread they won only ~5 % (interleaved A/B, load 7); a reused buffer
    faults no fresh pages in.

    Shape:
        ``x``, ``re``, ``im``: broadcasting to ``(*L, N, N)``; output ``(*L', 2, 2T, N)``, the planes
        (real, imaginary) at dim −3 and ``L'`` the batch ``L`` broadcast with the plan's frequencies.
    """
    shape = broadcast_shapes(x.shape, re.shape)
    re, im = re.expand(shape), im.expand(shape)  # a constant factor (Fresnel's, when the lens cancels it) too
    lead, n, c = shape[:-2], shape[-2], shape[-1]
    d = plan.block
    nb = n // d
    batch = math.prod(lead) if lead else 1
    step = max(1, _CHUNK_BYTES // max(1, 2 * batch * d * c * x.element_size()))  # blocks per chunk
    record = torch.is_grad_enabled() and (x.requires_grad or re.requires_grad or im.requires_grad)
    buf = None
    if not record:
        size = (*lead, 2, min(step, nb) * d, c)
        key = ("chunk", threading.get_ident(), size, x.dtype, x.device)
        buf = None if work is None else work.get(key)
        if buf is None:
            buf = torch.empty(size, dtype=x.dtype, device=x.device)
            if work is not None:
                work[key] = buf
    parts = []
    for k0 in range(0, nb, step):
        k1 = min(nb, k0 + step)
        rows = slice(k0 * d, k1 * d)
        xs, rs, js = x[..., rows, :], re[..., rows, :], im[..., rows, :]
        if record:
            prod = torch.stack([(xs * rs).expand(*lead, -1, c), (xs * js).expand(*lead, -1, c)], dim=-3)
        else:
            prod = buf[..., : (k1 - k0) * d, :]
            torch.mul(xs, rs, out=prod[..., 0, :, :])
            torch.mul(xs, js, out=prod[..., 1, :, :])
        parts.append(plan.basis @ prod.reshape(*lead, 2, k1 - k0, d, c))  # (*L, 2, blocks, P, C)
    z = torch.cat(parts, dim=-3) if len(parts) > 1 else parts[0]
    y = plan.weights[..., None, :, :] @ z.reshape(*lead, 2, nb * plan.rank, c)
    if nb * d < n:
        rest = slice(nb * d, n)
        xs = x[..., rest, :]
        tail = torch.stack([(xs * re[..., rest, :]).expand(*lead, -1, c), (xs * im[..., rest, :]).expand(*lead, -1, c)],
                           dim=-3)
        y = y + dense[..., None, :, rest] @ tail
    return y
