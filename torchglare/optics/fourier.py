"""The Fourier sum behind Eq. 4 and Eq. 7, evaluated on a retinal window by CZT or by FFT + resampling."""

from __future__ import annotations

import numpy as np
import torch

from ..broadcast import broadcast_shapes
from ..errors import ParameterError
from .centred_dft import centred_zoom_dft2
from .czt import zoom_dft2, zoom_dft_algorithm
from .grid import Grid
from .phase import apply, cis, complex_dtype, path_turns
from .resample import resample_field

__all__ = ["fourier_window", "fourier_propagate", "fourier_method", "pupil_factor_map", "output_phase", "TRANSFORMS"]

TRANSFORMS = ("czt", "fft")


def fourier_window(
    g: torch.Tensor,
    grid: Grid,
    out: Grid,
    scale: torch.Tensor,
    *,
    transform: str = "czt",
    offset: float = 0.0,
    algorithm: str = "auto",
    fft_size: int | None = None,
    cache: dict | None = None,
    factor: torch.Tensor | None = None,
    host_scale=None,
) -> torch.Tensor:
    """``G(x, y) = Σ_n g[n] exp(-2πj (x·x_n + y·y_n) / scale)`` at the samples of ``out``.

    With ``scale = λ_m·z`` this is the Fourier transform at ``(x/λz, y/λz)`` of Eq. 4 and 7
    (without the ``Δx²`` of the Riemann sum, which the caller folds into ``g``).

    * ``"czt"``: a separable zoom DFT straight onto the window (Sec. 6.6), any spacing, the same
      window for every wavelength.
    * ``"fft"``: an FFT of the pupil samples (zero-padded to ``fft_size`` when given), whose output
      spacing ``scale / (fft_size·Δx)`` depends on the wavelength, then bicubic interpolation of the
      complex field onto the window (the resampling the paper's Fig. 9–10 discusses).

    Args:
        g: sampled pupil function ``(..., N, N)``, complex.
        grid: its grid.
        out: the retinal window; sample i at ``(i - M//2)·out.spacing + offset``.
        scale: ``λ_m·z`` in m², a float64 tensor broadcasting against ``g.shape[:-2]``.
        cache: passed to :func:`~torchglare.optics.czt.zoom_dft2` (``czt``): keeps the DFT matrix
            for a caller whose window and scale are fixed (a module); ``None`` builds it per call.
        factor: an optional complex factor (the pupil factor): the sum is over ``g · factor``. With ``czt``, no ``offset`` and the matrix
            algorithm, the window is centred on the axis and
            :func:`~torchglare.optics.centred_dft.centred_zoom_dft2` evaluates it (real GEMMs, half
            the multiply-adds, a real ``g`` never cast to complex).
        host_scale: ``scale``'s values on the host (numpy), when the caller knows them: the centred
            DFT's block plan is then formed without reading ``scale`` back (no host synchronisation).

    Shape:
        Output ``(..., M, M)`` with the batch shape of ``g`` and ``scale`` broadcast.
    """
    scale = torch.as_tensor(scale, dtype=torch.float64, device=g.device)
    if transform == "czt" and offset == 0.0 and _matrix_path(g, out.size, algorithm):
        host_step = None if host_scale is None else out.spacing * grid.spacing / np.asarray(host_scale, dtype=np.float64)
        return centred_zoom_dft2(g, out.size, out.spacing * grid.spacing / scale, factor=factor, cache=cache,
                                 decimate=_DECIMATE[algorithm], host_step=host_step)
    if factor is not None:
        g = apply(g, factor)
    if transform == "czt":
        step = out.spacing * grid.spacing / scale
        start = (offset - out.centre * out.spacing) * grid.spacing / scale
        return zoom_dft2(g, out.size, step, start, algorithm="matmul" if algorithm == "decimated" else algorithm,
                         cache=cache)
    if transform != "fft":
        raise ParameterError(f"transform must be one of {TRANSFORMS}, got {transform!r}")
    n = grid.size
    size = n if fft_size is None else int(fft_size)
    if size < n:
        raise ParameterError(f"fft_size must be at least the pupil grid size {n}, got {size}")
    if size > n:
        lo = size // 2 - n // 2
        padded = g.new_zeros(*g.shape[:-2], size, size)
        padded[..., lo : lo + n, lo : lo + n] = g
        g = padded
    spectrum = torch.fft.fftshift(torch.fft.fft2(torch.fft.ifftshift(g, dim=(-2, -1))), dim=(-2, -1))
    lead = broadcast_shapes(scale.shape, spectrum.shape[:-2])
    spectrum = spectrum.expand(*lead, size, size)
    src_spacing = scale / (size * grid.spacing)
    if src_spacing.numel() > 1:
        # one spacing per leading index (wavelengths lead); the rest of the batch shares it
        src_spacing = src_spacing.expand(lead).reshape(lead[0], -1)[:, 0]
    return resample_field(spectrum, src_spacing.reshape(-1), out, offset=offset)


# algorithm → centred_zoom_dft2's decimate: "matmul" is the exact dense matrix
_DECIMATE = {"auto": "auto", "decimated": "force", "matmul": False}


def _matrix_path(g: torch.Tensor, m: int, algorithm: str) -> bool:
    n = g.shape[-1]
    return g.shape[-2] == n and (algorithm in ("matmul", "decimated")
                                 or (algorithm == "auto" and zoom_dft_algorithm(n, m) == "matmul"))


def output_phase(out: Grid, wavelength_medium: torch.Tensor, distance: float, offset: float, dtype) -> torch.Tensor:
    """``e^{jk ρ²/(2z)}`` on the window (the output-plane factor of Eq. 7's K), formed in float64."""
    x = out.coords(torch.float64, wavelength_medium.device) + offset
    rho2 = x[None, :] ** 2 + x[:, None] ** 2
    return cis(path_turns(rho2 / (2.0 * distance), wavelength_medium), dtype)


def fourier_propagate(
    field: torch.Tensor,
    factor: torch.Tensor,
    grid: Grid,
    out: Grid,
    *,
    wavelength_medium: torch.Tensor,
    distance: float,
    transform: str,
    offset: float,
    algorithm: str,
    fft_size: int | None,
    amplitude=None,
    cache: dict | None = None,
) -> torch.Tensor:
    """The shape shared by Eq. 4 and Eq. 7: ``U(x) = amplitude · e^{jkρ²/(2z)} · F[field · factor](x/(λz))``.

    ``factor`` is the method's pupil-side factor (with ``Δx²``); ``amplitude`` an optional constant
    (broadcasting like ``wavelength_medium``) such as Fresnel's ``1/(jλz)``. ``field=None``: ``factor``
    already holds ``field · factor`` (a caller that multiplied in place, into a buffer it reuses).
    """
    g, factor = (factor, None) if field is None else (field, factor)
    scale = (wavelength_medium * distance)[..., 0, 0]
    u = fourier_window(g, grid, out, scale, transform=transform, offset=offset, algorithm=algorithm, fft_size=fft_size,
                       cache=cache, factor=factor)
    post = output_phase(out, wavelength_medium, distance, offset, u.dtype)
    if amplitude is not None:
        post = post * amplitude
    return u * post


def fourier_method(name: str, pupil_factor, doc: str, amplitude=None):
    """The method kernel of one member of the Fourier family (Eq. 4, Eq. 7), named ``name``.

    The kernel builds the pupil-side factor ``pupil_factor(grid, wavelength_medium, distance, extra_path,
    complex dtype, device)`` (unless the caller hands it one as ``factor``), the optional constant
    ``amplitude(wavelength_medium, distance, complex dtype)``, and calls :func:`fourier_propagate`:
    the methods differ in these two functions only, so they share one signature and one body.
    """

    def kernel(
        field: torch.Tensor,
        grid: Grid,
        out: Grid,
        *,
        wavelength_medium: torch.Tensor,
        distance: float,
        extra_path=None,
        transform: str = "czt",
        offset: float = 0.0,
        algorithm: str = "auto",
        fft_size: int | None = None,
        factor: torch.Tensor | None = None,
        cache: dict | None = None,
    ) -> torch.Tensor:
        dtype = complex_dtype(field)
        if factor is None:
            factor = pupil_factor(grid, wavelength_medium, distance, extra_path, dtype, field.device)
        amp = None if amplitude is None else amplitude(wavelength_medium, distance, dtype)
        return fourier_propagate(field, factor, grid, out, wavelength_medium=wavelength_medium, distance=distance,
                                 transform=transform, offset=offset, algorithm=algorithm, fft_size=fft_size, amplitude=amp,
                                 cache=cache)

    kernel.__name__ = kernel.__qualname__ = name
    kernel.__module__ = pupil_factor.__module__
    kernel.__doc__ = doc
    return kernel


def pupil_factor_map(grid: Grid, factor, wavelength_medium: torch.Tensor, device=None, work: dict | None = None) -> torch.Tensor:
    """A method's radial pupil factor ``factor(s)`` on ``grid`` (see :meth:`~torchglare.optics.grid.Grid.radial`),
    evaluated on its quadrant in blocks of rows whose temporaries stay about 16 MB for all of
    ``wavelength_medium``'s wavelengths together (faster than one pass: they stay in cache)."""
    rows = max(1, 2**21 // max(1, wavelength_medium.numel() * (grid.centre + 1)))
    return grid.radial(factor, device, rows=rows, work=work)
