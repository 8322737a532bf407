"""The matrix zoom DFT on a window centred on the axis: ±ν share their cosines and sines (real GEMMs).

On a window whose frequencies are ``ν_q = (q − m//2)·step`` (no offset), with ``t = |q − m//2|``,

    X(±ν_t) = A_t ∓ j B_t,   A_t = Σ_p x_p cos 2πν_t p,   B_t = Σ_p x_p sin 2πν_t p,

so one axis is one *real* ``(2·(m//2 + 1)) × N`` matrix ``[cos; sin]`` times the real and imaginary planes
of the field: half the multiply-adds of the complex ``m × N`` matrix, and no complex temporary of the
full plane (a real aperture times a complex pupil factor becomes two real products with the factor's
planes: no cast of the aperture to complex). The second axis acts on ``[A; B]`` before they are
combined (the combination is a row operation and commutes with it), so everything after the first
GEMM is small. Cosines and sines come from float64 turns reduced exactly
(:func:`~torchglare.optics.phase.turns`), as in :func:`~torchglare.optics.czt.zoom_dft_matrix`; the
whole evaluation is a handful of large operations (few parallel regions: what a shared CPU rewards).
"""

from __future__ import annotations

import math

import torch

from .decimated_dft import decimated_product_rows, decimated_rows, decimation_plan
from .phase import complex_dtype, real_dtype, turns

__all__ = ["centred_zoom_dft2", "centred_dft_matrix"]

_TWO_PI = 2.0 * math.pi


def centred_dft_matrix(n: int, m: int, step, dtype: torch.dtype, device=None) -> torch.Tensor:
    """``[cos 2π t·step·p; sin 2π t·step·p]`` for ``t = 0 … m//2`` and ``p = j − n//2``, real ``dtype``
    (the real dtype of a complex one), phases in float64 reduced exactly.

    Shape:
        ``(*S, 2·(m//2 + 1), n)``, ``S`` the shape of ``step``.
    """
    sp = torch.as_tensor(step, dtype=torch.float64, device=device)[..., None, None]
    t = torch.arange(m // 2 + 1, device=device, dtype=torch.float64)[:, None]
    p = torch.arange(n, device=device) - n // 2
    th = turns(sp * t, p[None, :]) * _TWO_PI
    rdt = real_dtype(dtype) if dtype.is_complex else dtype
    return torch.cat([torch.cos(th), torch.sin(th)], dim=-2).to(rdt)


def _along_y(x: torch.Tensor, factor: torch.Tensor | None, cs: torch.Tensor, cdt):
    """``cs @ (x · factor)`` over dim −2 as real and imaginary planes ``(ry, iy)`` (``iy`` ``None`` when zero).

    A real ``x`` is multiplied into the factor's planes (two real products and two real GEMMs, no
    complex cast of the field); a complex product is contracted through its real view (one GEMM)."""
    rdt = real_dtype(cdt)
    if not x.is_complex():
        x = x.to(rdt)
        if factor is None:
            return cs @ x, None
        factor = factor.to(cdt)
        return cs @ (x * factor.real), cs @ (x * factor.imag)
    z = x.to(cdt) if factor is None else x.to(cdt) * factor.to(cdt)
    n = z.shape[-1]
    zr = torch.view_as_real(z)
    y = cs @ zr.reshape(*zr.shape[:-3], zr.shape[-3], 2 * n)
    y = torch.view_as_complex(y.reshape(*y.shape[:-1], n, 2))
    return y.real, y.imag


def _factor_planes(factor: torch.Tensor, cache: dict | None) -> torch.Tensor:
    """The factor's real and imaginary parts as contiguous planes ``(2, ..., N, N)`` (a real product with
    contiguous planes vectorises; with the strided ``.real`` view it runs ~2.5× slower), kept in ``cache``
    while the factor is the same, unmodified tensor (the slot holds it, so its memory cannot be reused)."""
    if cache is None or factor.requires_grad:
        return torch.view_as_real(factor).movedim(-1, 0).contiguous()
    key = ("planes", factor.dtype, factor.device)
    hit = cache.get(key)
    if (hit is not None and hit[0].data_ptr() == factor.data_ptr() and hit[0].shape == factor.shape
            and hit[0].stride() == factor.stride() and hit[1] == factor._version):
        return hit[2]
    planes = torch.view_as_real(factor).movedim(-1, 0).contiguous()
    cache[key] = (factor, factor._version, planes)
    return planes


def _decimated_along_y(x: torch.Tensor, factor: torch.Tensor | None, plan, cs: torch.Tensor, cdt, cache):
    """:func:`_along_y` through a :class:`~torchglare.optics.decimated_dft.DecimationPlan`: a real ``x``
    times the factor's planes by blocks of rows (product and block sums in one cache-sized pass); a
    complex product through its interleaved real view (no copy)."""
    rdt = real_dtype(cdt)
    if not x.is_complex() and factor is not None:
        planes = _factor_planes(factor.to(cdt), cache)
        y = decimated_product_rows(x.to(rdt), planes[0], planes[1], plan, cs, cache)
        return y[..., 0, :, :], y[..., 1, :, :]
    if not x.is_complex():
        return decimated_rows(x.to(rdt), plan, cs), None
    z = x.to(cdt) if factor is None else x.to(cdt) * factor.to(cdt)
    n = z.shape[-1]
    zr = torch.view_as_real(z)
    y = decimated_rows(zr.reshape(*zr.shape[:-3], n, 2 * n), plan, cs)
    y = y.reshape(*y.shape[:-1], n, 2)
    return y[..., 0], y[..., 1]


def _unfold(u: torch.Tensor, m: int) -> torch.Tensor:
    """Rows ``[A; B]`` (``2·(m//2 + 1)`` of them, dim −2) → the ``m`` rows ``q``: ``A_t − jB_t`` at
    ``q = m//2 + t``, ``A_t + jB_t`` at ``q = m//2 − t``."""
    c = m // 2
    a, jb = u[..., : c + 1, :], u[..., c + 1 :, :] * 1j
    up = a[..., : m - c, :] - jb[..., : m - c, :]
    down = (a[..., 1:, :] + jb[..., 1:, :]).flip(-2)
    return torch.cat([down, up], dim=-2)


def centred_zoom_dft2(x: torch.Tensor, m: int, step, *, factor: torch.Tensor | None = None,
                      cache: dict | None = None, decimate="auto", host_step=None) -> torch.Tensor:
    """``X[qy, qx] = Σ x[py, px]·factor[py, px]·e^{−2πj(ν_qy·py + ν_qx·px)}``, ``ν_q = (q − m//2)·step``.

    The separable matrix zoom DFT of :func:`~torchglare.optics.czt.zoom_dft2` for a window centred on
    the axis (``start = −(m//2)·step``), with half its multiply-adds (module docstring). ``factor``: an
    optional complex factor multiplied into ``x`` first (the pupil factor; broadcasting against ``x``);
    ``cache``: a dict in which the ``[cos; sin]`` matrix is kept (keyed by N, m, dtype, device and the
    shape of ``step``). ``decimate``: the first axis by blocks of rows and a rank-P factorisation
    (:mod:`~torchglare.optics.decimated_dft`, every kernel entry within the working precision's ε):
    ``"auto"`` when cheaper than the dense matrix, a ``cache`` keeps the plan, and ``step`` is on the CPU
    or ``host_step`` is given (the plan is formed from host values: reading a GPU's would be a host
    synchronisation), ``"force"`` whenever a rank below the
    block size exists, ``False`` the exact dense matrix. ``host_step``: ``step``'s values on the host
    (numpy), when the caller knows them: the plan is then formed without reading ``step`` back.

    Shape:
        ``x``: ``(..., N, N)`` real or complex; ``step``: broadcasting against the batch shape. Output
        ``(..., m, m)``, complex in the precision of ``x`` (complex64 for float32).
    """
    n, m = x.shape[-1], int(m)
    cdt = complex_dtype(x)
    step_t = torch.as_tensor(step, dtype=torch.float64, device=x.device)
    key = ("centred", n, m, cdt, x.device, step_t.shape)
    cs = None if cache is None else cache.get(key)
    if cs is None:
        cs = centred_dft_matrix(n, m, step_t, cdt, x.device)
        if cache is not None:
            cache[key] = cs
    plan = None
    # "auto" plans only where the plan is kept (``cache``): building one costs ~20–90 ms, about what it
    # saves on one 2048² call; and from host frequencies only (reading a GPU's would synchronise)
    if decimate == "force" or (decimate and cache is not None
                               and (host_step is not None or step_t.device.type == "cpu")):
        pkey = ("decimated", decimate, n, m, cdt, x.device, step_t.shape)
        plan = False if cache is None else cache.get(pkey, False)
        if plan is False:
            plan = decimation_plan(n, m, step_t, real_dtype(cdt), x.device, force=decimate == "force",
                                   host_step=host_step)
            if cache is not None:
                cache[pkey] = plan
    if plan is None:
        ry, iy = _along_y(x, factor, cs, cdt)  # [A; B] along y: (..., 2T_y, N_x)
    else:
        ry, iy = _decimated_along_y(x, factor, plan, cs, cdt, cache)
    cs_t = cs.transpose(-1, -2)
    wr = ry @ cs_t  # then along x on those 2T rows (small)
    wi = torch.zeros_like(wr) if iy is None else iy @ cs_t
    u = _unfold(torch.complex(wr, wi), m)  # (..., q_y, [A_x; B_x])
    return _unfold(u.transpose(-1, -2), m).transpose(-1, -2)  # (..., q_y, q_x)
