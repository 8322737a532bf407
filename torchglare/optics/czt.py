"""Chirp-Z transform and zoom DFT in torch (Bluestein 1970), with a matrix-DFT path for small outputs.

Chirp phases are formed in float64 as *turns* and reduced exactly (:func:`torchglare.optics.phase.turns`)
before they become complex exponentials of the input's precision: a chirp ``π·α·t²`` reaches 10⁴ rad
and more for the grids of the paper, and a float32 phase of that size is wrong in the third digit.
"""

from __future__ import annotations

import math
from typing import Literal

import torch

from ..broadcast import broadcast_shapes
from ..errors import ParameterError
from .phase import cis as _cis, complex_dtype as _complex_dtype, real_dtype as _real_dtype, turns, wrap as _wrap

__all__ = ["czt", "zoom_dft", "zoom_dft2", "zoom_dft_algorithm", "next_fast_len", "bluestein_chirps", "bluestein"]

Algorithm = Literal["auto", "bluestein", "matmul"]

_TWO_PI = 2.0 * math.pi


def next_fast_len(n: int) -> int:
    """Smallest integer ≥ n whose prime factors are 2, 3 and 5 (fast for pocketfft and cuFFT)."""
    if n <= 6:
        return max(n, 1)
    best = 1 << (n - 1).bit_length()
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            q = -(-n // p35)  # ceil(n / p35)
            p2 = 1 << (q - 1).bit_length()
            best = min(best, p2 * p35)
            p35 *= 3
        p5 *= 5
    return best


def _as_param(v, device) -> torch.Tensor:
    return torch.as_tensor(v, dtype=torch.float64, device=device)


def czt(x: torch.Tensor, m: int | None = None, w: complex | None = None, a: complex = 1.0, *, dim: int = -1) -> torch.Tensor:
    """Chirp-Z transform along ``dim``: ``X[k] = Σ_n x[n] a^(-n) w^(n k)``, ``k = 0 … m-1``.

    The same convention as ``scipy.signal.czt`` (default ``w = exp(-2πj/m)``, the DFT for
    ``m = N``). ``a`` and ``w`` may be any nonzero complex numbers; on the unit circle their
    phases are reduced exactly (see :func:`turns`).

    Shape:
        ``x``: ``(..., N, ...)``; output: ``(..., m, ...)`` with ``m`` at ``dim``.
    """
    n = x.shape[dim]
    m = n if m is None else int(m)
    if m <= 0:
        raise ParameterError(f"m must be a positive integer, got {m}")
    if w is None:
        w = complex(math.cos(-_TWO_PI / m), math.sin(-_TWO_PI / m))
    w, a = complex(w), complex(a)
    if w == 0 or a == 0:
        raise ParameterError("a and w must be nonzero")
    cdt = _complex_dtype(x)
    rdt = _real_dtype(cdt)
    xt = x.to(cdt).movedim(dim, -1)
    dev = x.device
    # log w = ln|w| + 2πj·θ_w with θ in turns, so w^(t²/2) = exp(ln|w|·t²/2)·exp(2πj·θ_w·t²/2)
    ln_w, th_w = math.log(abs(w)), math.atan2(w.imag, w.real) / _TWO_PI
    ln_a, th_a = math.log(abs(a)), math.atan2(a.imag, a.real) / _TWO_PI

    def power(ln_mag: float, theta: float, e: torch.Tensor) -> torch.Tensor:  # exp((ln_mag + 2πjθ)·e), e integer
        mag = torch.exp(ln_mag * e.to(torch.float64)).to(rdt)
        return _cis(turns(_as_param(theta, dev), e), cdt) * mag

    nn_ = torch.arange(n, device=dev)
    kk = torch.arange(m, device=dev)
    t = torch.arange(-(n - 1), m, device=dev)  # k - n
    # n·k = (n² + k² - (k - n)²) / 2; the halves are taken on the logarithm, so n² etc. stay integers
    y = xt * (power(-ln_a, -th_a, nn_) * power(ln_w / 2, th_w / 2, nn_ * nn_))
    kernel = power(-ln_w / 2, -th_w / 2, t * t)
    length = next_fast_len(n + m - 1)
    conv = torch.fft.ifft(torch.fft.fft(y, length) * torch.fft.fft(kernel, length), length)
    out = conv[..., n - 1 : n - 1 + m] * power(ln_w / 2, th_w / 2, kk * kk)
    return out.movedim(-1, dim)


def zoom_dft_algorithm(n: int, m: int) -> str:
    """The cheaper way to evaluate an ``n → m`` zoom DFT per row: ``"matmul"`` or ``"bluestein"``.

    Cost model per transformed row: a matrix DFT costs ``m·n`` complex multiply-adds at BLAS speed;
    Bluestein costs two FFTs of length ``L = next_fast_len(n + m - 1)`` plus three pointwise
    products, ``≈ c·L·log2(L)`` with ``c = 20`` the measured ratio of FFT to GEMM time per unit of
    work on a 2-core AVX-512 CPU with MKL (N = 512–4096). The crossover sits near ``m ≈ 300`` for
    ``n = 2048``.
    """
    length = next_fast_len(n + m - 1)
    return "matmul" if m * n <= 20.0 * length * math.log2(max(length, 2)) else "bluestein"


def zoom_dft(
    x: torch.Tensor,
    m: int,
    step,
    start=0.0,
    *,
    dim: int = -1,
    algorithm: Algorithm = "auto",
) -> torch.Tensor:
    """Zoom DFT on the grid convention: ``X[q] = Σ_n x[n] exp(-2πj (start + q·step)(n - N//2))``.

    Frequencies are in cycles per input sample, for ``q = 0 … m-1``; the input is indexed from
    its centre sample ``N//2`` as everywhere in torchglare. ``step`` and ``start`` may be floats or
    float64 tensors that broadcast against ``x``'s batch shape (``x.shape`` without ``dim``), for
    instance one value per wavelength.

    Args:
        x: real or complex input.
        m: number of output samples.
        step, start: output frequency step and first frequency, in cycles per sample.
        dim: the transformed dimension.
        algorithm: ``"bluestein"`` (three FFTs of length ≥ N + m - 1), ``"matmul"`` (an ``m × N``
            matrix of exponentials) or ``"auto"`` (by :func:`zoom_dft_algorithm`).

    Shape:
        ``x``: ``(..., N, ...)``; output: ``(..., m, ...)`` with ``m`` at ``dim``.
    """
    m = int(m)
    if m <= 0:
        raise ParameterError(f"m must be a positive integer, got {m}")
    cdt = _complex_dtype(x)
    xt = x.to(cdt).movedim(dim, -1)
    n = xt.shape[-1]
    dev = x.device
    step_b, start_b = torch.broadcast_tensors(_as_param(step, dev), _as_param(start, dev))
    if algorithm == "auto":
        algorithm = zoom_dft_algorithm(n, m)
    p = torch.arange(n, device=dev) - n // 2  # input index from the centre
    q = torch.arange(m, device=dev)
    if algorithm == "matmul":
        # E[q, p] = exp(-2πj ν_q p) with ν_q = start + q·step formed once per row (|ν_q·p| ≤ N/2,
        # so float64 keeps 1e-13 turns); one GEMM when the parameters do not vary along the row
        # axis (the last batch axis), a batched matrix-vector product otherwise.
        rows_shared = step_b.ndim == 0 or step_b.shape[-1] == 1
        shape = step_b.shape[:-1] if step_b.ndim else ()
        if rows_shared:
            st, sp = start_b.reshape(*shape, 1, 1), step_b.reshape(*shape, 1, 1)
        else:
            st, sp = start_b[..., None, None], step_b[..., None, None]
        nu = st + sp * q[:, None].to(torch.float64)  # (..., m, 1)
        e = _cis(turns(-nu, p[None, :]), cdt)
        out = xt @ e.transpose(-1, -2) if rows_shared else (e @ xt[..., :, None])[..., 0]
        return out.movedim(-1, dim)
    if algorithm != "bluestein":
        raise ParameterError(f"algorithm must be 'auto', 'bluestein' or 'matmul', got {algorithm!r}")
    out = bluestein(xt, bluestein_chirps(n, m, step_b[..., None], start_b[..., None], cdt, dev))
    return out.movedim(-1, dim)


def bluestein_chirps(n: int, m: int, step: torch.Tensor, start: torch.Tensor, dtype: torch.dtype, device=None):
    """What the Bluestein zoom DFT of :func:`zoom_dft` needs besides its input, for a caller that transforms
    many blocks of rows with the same frequencies: ``(pre-chirp (..., N), kernel spectrum (..., L),
    post-chirp (..., m), L)``, ``step``/``start`` float64 with a trailing axis of 1 that broadcasts against
    the rows. Uses ``q·p = (q² + p² − (q − p)²) / 2``; phases in float64 turns, reduced exactly."""
    p = torch.arange(n, device=device) - n // 2
    q = torch.arange(m, device=device)
    half_step = step / 2
    pre = _cis(_wrap(turns(-start, p) + turns(-half_step, p * p)), dtype)
    length = next_fast_len(n + m - 1)
    t = torch.arange(-(n - 1 - n // 2), m + n // 2, device=device)  # q - p, ordered for the convolution
    spectrum = torch.fft.fft(_cis(turns(half_step, t * t), dtype), length)
    return pre, spectrum, _cis(turns(-half_step, q * q), dtype), length


def bluestein(x: torch.Tensor, chirps) -> torch.Tensor:
    """The zoom DFT of the rows of ``x`` (last axis, ``N``) by Bluestein's convolution, with ``chirps`` from
    :func:`bluestein_chirps`; output ``(..., m)``."""
    pre, spectrum, post, length = chirps
    n, m = x.shape[-1], post.shape[-1]
    conv = torch.fft.fft(x * pre, length).mul_(spectrum)
    conv = torch.fft.ifft(conv, length)
    return conv[..., n - 1 : n - 1 + m] * post


def zoom_dft_matrix(n: int, m: int, step, start, dtype: torch.dtype, device=None) -> torch.Tensor:
    """``E[..., q, p] = exp(-2πj (start + q·step)(p − n//2))``, phases formed in float64 and reduced
    exactly: the matrix of the ``"matmul"`` zoom DFT (``step``/``start`` broadcast as leading axes).

    Shape:
        ``(*S, m, n)`` with ``S`` the broadcast shape of ``step`` and ``start``.
    """
    st = _as_param(start, device)[..., None, None]
    sp = _as_param(step, device)[..., None, None]
    p = torch.arange(n, device=device) - n // 2
    q = torch.arange(m, device=device)
    return _cis(turns(-(st + sp * q[:, None].to(torch.float64)), p[None, :]), dtype)


def zoom_dft2(
    x: torch.Tensor,
    m: int,
    step,
    start=0.0,
    *,
    algorithm: Algorithm = "auto",
    cache: dict | None = None,
) -> torch.Tensor:
    """Separable 2-D zoom DFT over the last two dimensions (same frequencies along y and x).

    ``cache``: a dict in which the matrix path keeps its :func:`zoom_dft_matrix`, keyed by ``n``,
    ``m``, dtype, device and the frequencies' shape — for a caller whose ``step`` and ``start`` are
    fixed (a module); ``None`` builds the matrix per call.

    Shape:
        ``x``: ``(..., N, N)``; output ``(..., m, m)``. ``step``/``start`` broadcast against ``x.shape[:-2]``.
    """
    n, m = x.shape[-1], int(m)
    if m <= 0:
        raise ParameterError(f"m must be a positive integer, got {m}")
    if x.shape[-2] == n and (algorithm == "matmul" or (algorithm == "auto" and zoom_dft_algorithm(n, m) == "matmul")):
        # one matrix E[q, p] = exp(-2πj ν_q p) serves both axes: X = E · x · Eᵀ
        cdt = _complex_dtype(x)
        key = (n, m, cdt, x.device, broadcast_shapes(_as_param(step, x.device).shape, _as_param(start, x.device).shape))
        e = None if cache is None else cache.get(key)
        if e is None:
            e = zoom_dft_matrix(n, m, step, start, cdt, x.device)
            if cache is not None:
                cache[key] = e
        return (e @ x.to(e.dtype)) @ e.transpose(-1, -2)
    step_t = _as_param(step, x.device)[..., None]
    start_t = _as_param(start, x.device)[..., None]
    y = zoom_dft(x, m, step_t, start_t, dim=-1, algorithm=algorithm)
    # along y the batch shape seen by zoom_dft is (..., m) with m the x-columns
    return zoom_dft(y, m, step_t, start_t, dim=-2, algorithm=algorithm)
