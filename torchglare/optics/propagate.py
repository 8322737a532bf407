"""Propagation from the pupil plane to the retina by RS, Ochoa or Fresnel (Sec. 3.2, 4.1–4.2)."""

from __future__ import annotations

import functools
import math
import numbers
import warnings
import weakref

import torch
from torch import nn

from ..cache import MemoCache
from ..twins import module_settings
from ..errors import ParameterError, ResamplingWarning, ShapeError, UndersampledError
from ..validation import choice, positive
from .fourier import TRANSFORMS
from .fresnel import fresnel, fresnel_path, fresnel_pupil_factor
from .grid import Grid
from .lens import LENSES, lens_path
from .factor_cache import resolve_factor_cache
from .ochoa import ochoa, ochoa_path, ochoa_pupil_factor
from .phase import apply, complex_dtype
from .pupil_factor import radial_path
from .resample import resample_field
from .rs import radial_phase, rayleigh_sommerfeld, rs_kernel_spectrum
from .sampling import MODES
from .sampling import check_sampling as _check_sampling

__all__ = ["propagate", "Propagation", "METHODS"]

METHODS = ("rs", "ochoa", "fresnel")


def _positive(value, name: str) -> float:
    return positive(value, name, what="a positive, finite number (SI units)")


def _offset(value) -> float:
    """The window's shift in metres, a finite real number (0 allowed, negative allowed)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ParameterError(f"offset must be a finite shift in metres, got {value!r}")
    return float(value)


def _finite_result(u: torch.Tensor, field: torch.Tensor, name: str = "field (aperture)") -> torch.Tensor:
    """``u`` (a window, small next to the pupil plane), refused where it holds NaN or inf: then the input
    (read only on this error path) or an overflow is named."""
    if bool(torch.isfinite(u).all()):
        return u
    culprit = f"{name} holds NaN or inf values" if not bool(torch.isfinite(field).all()) else \
        f"the result overflowed its dtype {u.dtype} (scale the {name} down or compute in float64)"
    raise ValueError(f"the propagated window is not finite: {culprit}")


def _vacuum_wavelengths(wavelength, device) -> torch.Tensor:
    """Float64 tensor of vacuum wavelengths: shape ``()`` for a scalar, ``(K,)`` for a 1-D tensor."""
    if isinstance(wavelength, torch.Tensor):
        lam = wavelength.detach().to(device=device, dtype=torch.float64)
        if lam.ndim > 1:
            raise ShapeError(f"wavelength must be a scalar or a 1-D tensor, got shape {tuple(lam.shape)}")
        if lam.numel() == 0:
            raise ShapeError("wavelength must hold at least one value")
    else:
        lam = torch.tensor(_positive(wavelength, "wavelength"), dtype=torch.float64, device=device)
    if not bool(torch.all(torch.isfinite(lam) & (lam > 0))):
        raise ParameterError(f"wavelength must be positive and finite (metres), got {wavelength!r}")
    if bool(torch.any(lam > 1e-3)) or bool(torch.any(lam < 1e-9)):
        raise ParameterError(f"wavelength must be in metres (e.g. 555e-9); got values outside 1 nm–1 mm: {wavelength!r}")
    return lam


def _medium(lam_vacuum: torch.Tensor, refractive_index: float, batch_dims: int) -> torch.Tensor:
    """λ/n shaped to broadcast against a field ``(*batch, N, N)``: ``(K, 1…, 1, 1)`` or ``(1, 1)``."""
    lam = lam_vacuum / refractive_index
    if lam.ndim == 0:
        return lam.reshape(1, 1)
    return lam.reshape(-1, *([1] * batch_dims), 1, 1)


def _check_field(field: torch.Tensor, grid: Grid, name: str = "field") -> None:
    if not isinstance(field, torch.Tensor):
        raise ShapeError(f"{name} must be a tensor, got {type(field).__name__}")
    if field.ndim < 2 or field.shape[-1] != grid.size or field.shape[-2] != grid.size:
        raise ShapeError(
            f"{name} must have shape (..., {grid.size}, {grid.size}) to match Grid(size={grid.size}), "
            f"got {tuple(field.shape)}"
        )
    if not (field.is_floating_point() or field.is_complex()):
        raise ShapeError(f"{name} must be a real or complex floating tensor, got {field.dtype}")


def _check_options(method: str, transform: str, lens: str, check: str, grid, out) -> None:
    if not isinstance(grid, Grid):
        raise ParameterError(f"grid must be a torchglare.optics.Grid, got {type(grid).__name__}")
    if not isinstance(out, Grid):
        raise ParameterError(f"out must be a torchglare.optics.Grid (the retinal window), got {type(out).__name__}")
    choice(method, "method", METHODS)
    choice(transform, "transform", TRANSFORMS)
    choice(lens, "lens", LENSES)
    choice(check, "check_sampling", MODES)


def _rs_window(grid: Grid, out: Grid, offset: float) -> tuple[Grid, bool]:
    """The lattice block that ``rs`` computes, and whether it is ``out`` itself (no resampling)."""
    exact = math.isclose(out.spacing, grid.spacing, rel_tol=1e-9) and abs(offset / grid.spacing - round(offset / grid.spacing)) < 1e-9
    if exact and abs(offset) < 1e-12 * grid.width:
        return out, True
    reach = max(abs(out.extent[0] + offset), abs(out.extent[1] + offset))
    half = math.ceil(reach / grid.spacing) + 3
    return Grid(2 * half + 1, (2 * half + 1) * grid.spacing), False


def _pupil_path(method: str, distance: float, extra):
    """The radial pupil-side path a Fourier method adds (lens included), as a function of s."""
    return radial_path(ochoa_path if method == "ochoa" else fresnel_path, distance, extra)


def _support_radius(field: torch.Tensor, grid: Grid) -> float:
    """Distance from the axis of the farthest nonzero pupil sample (over the whole batch)."""
    nz = (field.detach() != 0).reshape(-1, grid.size, grid.size).any(0)
    x = grid.coords(torch.float32, field.device)
    r2 = (x[None, :] ** 2 + x[:, None] ** 2).masked_fill(~nz, 0.0)
    return math.sqrt(float(r2.max()))


def _support_crop(field: torch.Tensor, grid: Grid) -> tuple[slice, Grid] | None:
    """The centred block of ``grid`` that holds every nonzero sample of ``field`` (whole batch), when
    it is notably smaller than the grid: ``(slice, sub-grid)`` with the same spacing and coordinates.

    Skipped (``None``) when ``field`` requires grad: its zero samples then have gradients too.
    """
    if field.requires_grad:
        return None
    n, c = grid.size, grid.size // 2
    f = field.detach().reshape(-1, n, n)
    if f.is_complex():
        size = f.real.abs() + f.imag.abs()
        rows, cols = size.amax(-1).amax(0), size.amax(-2).amax(0)
    else:  # reductions without an |f| pass; a non-negative field (a mask) needs no column minimum
        low = f.amin(-1).amin(0)
        rows = (f.amax(-1).amax(0) != 0) | (low != 0)
        cols = f.amax(-2).amax(0) != 0
        if not bool((low >= 0).all()):
            cols |= f.amin(-2).amin(0) != 0
    rows, cols = torch.nonzero(rows).flatten(), torch.nonzero(cols).flatten()
    if rows.numel() == 0:
        h = 0
    else:
        h = int(torch.stack([c - rows[0], rows[-1] - c, c - cols[0], cols[-1] - c]).max())
    if c + h + 1 > n or 2 * h + 1 > 0.9 * n:
        return None
    return slice(c - h, c + h + 1), Grid(2 * h + 1, (2 * h + 1) * grid.spacing)


def _sampling_args(method, transform, grid, out, lam_m, distance, refractive_index, extra) -> dict:
    path = None if method == "rs" else _pupil_path(method, distance, extra)
    return dict(method=method, transform=transform, grid=grid, out=out, wavelength_medium=float(lam_m.min()),
                distance=distance, refractive_index=refractive_index, path=path)


def _grid_sampled(method, transform, grid, out, lam_m, distance, refractive_index, extra) -> bool:
    """Whether the whole grid meets the sampling rules (then no field on it can fail them)."""
    try:
        _check_sampling(**_sampling_args(method, transform, grid, out, lam_m, distance, refractive_index, extra),
                        mode="raise")
    except UndersampledError:
        return False
    return True


def _check_support_sampling(field, method, transform, grid, out, lam_m, distance, refractive_index, extra, mode) -> None:
    """The sampling rules over ``field``'s actual support (its farthest nonzero sample), in ``mode``."""
    radius = None if method == "rs" else _support_radius(field, grid)
    _check_sampling(**_sampling_args(method, transform, grid, out, lam_m, distance, refractive_index, extra),
                    support_radius=radius, mode=mode)


def propagate(
    field: torch.Tensor,
    grid: Grid,
    out: Grid,
    *,
    wavelength,
    distance: float,
    refractive_index: float = 1.4,
    method: str = "ochoa",
    transform: str = "czt",
    focal_length: float | None = None,
    lens: str = "thin",
    algorithm: str = "auto",
    fft_size: int | None = None,
    check_sampling: str = "warn",
    offset: float = 0.0,
    crop: bool = True,
    factor_cache=True,
) -> torch.Tensor:
    """Complex field on the retinal window ``out`` for a field on the pupil plane, in the scale of Eq. 1.

    Methods: ``"rs"`` (Eq. 1–3, linear FFT convolution; exact on ``out`` only when
    ``out.spacing == grid.spacing``, otherwise computed on the pupil lattice and interpolated with a
    :class:`~torchglare.errors.ResamplingWarning`; ``transform`` does not apply), ``"ochoa"`` (Eq. 4)
    and ``"fresnel"`` (Eq. 7), each by ``transform="czt"`` (straight onto the window) or ``"fft"``
    (then resampled). The global phase ``e^{jkz}`` is dropped.

    Args:
        field: complex amplitude on the pupil plane (real tensors are taken as real amplitudes).
        grid: pupil-plane grid.
        wavelength: vacuum wavelength(s), metres: a float, or a 1-D tensor of K values (adds a
            leading axis of size K to the output).
        distance: pupil-to-retina distance z, metres.
        out: the retinal window.
        refractive_index: of the eye's medium; k = 2π·n/λ.
        focal_length: when given, a lens of this focal length (``lens="thin"``, Eq. 10b, or
            ``"spherical"``) is applied to ``field``, its phase combined in float64 with the method's.
        algorithm: zoom-DFT evaluation, ``"auto"``, ``"bluestein"``, ``"matmul"`` (the exact dense matrix)
            or ``"decimated"`` (its first axis by blocks of rows, within ε; ``"auto"`` picks it where cheaper)
            (``czt`` only).
        fft_size: zero-padded FFT length (``fft`` only; default the pupil size N).
        check_sampling: ``"warn"``, ``"raise"`` (:class:`~torchglare.errors.UndersampledError`) or
            ``"ignore"`` when the grid is too coarse (see :func:`~torchglare.optics.check_sampling`):
            first over the whole grid, and only if that fails over the field's nonzero support.
        offset: shift of every window sample, metres (both axes).
        crop: for ``transform="czt"``, sum only over the centred block of the grid that holds the
            field's nonzero samples (exact: the same samples at the same coordinates; a pupil of
            radius a on a plane of width W costs ≈ (2a/W)² of the full sum). Skipped when ``field``
            requires grad.
        factor_cache: where the Fourier methods keep their pupil factor (and the zoom-DFT matrix)
            between calls: ``True`` the shared, bounded :data:`~torchglare.optics.pupil_factors`,
            ``False`` build them per call, or a :class:`~torchglare.optics.PupilFactorCache`.

    Returns:
        complex64 for float32/complex64 input, complex128 for float64/complex128 input. A window that is
        not finite (a NaN or inf in ``field``, or an overflow of its dtype) is refused (``ValueError``,
        one check of the window: the pupil plane is read only on that error path).

    Shape:
        ``field``: ``(*B, N, N)``; output ``(*B, M, M)``, or ``(K, *B, M, M)`` for K wavelengths.
    """
    _check_options(method, transform, lens, check_sampling, grid, out)
    _check_field(field, grid)
    z = _positive(distance, "distance")
    n_med = _positive(refractive_index, "refractive_index")
    offset = _offset(offset)
    f = None if focal_length is None else _positive(focal_length, "focal_length")
    device = field.device
    if field.dtype in (torch.float16, torch.bfloat16):
        field = field.float()
    lam_m = _medium(_vacuum_wavelengths(wavelength, device), n_med, field.ndim - 2)
    extra = None if f is None else functools.partial(lens_path, focal_length=f, kind=lens)
    if check_sampling != "ignore" and not _grid_sampled(method, transform, grid, out, lam_m, z, n_med, extra):
        _check_support_sampling(field, method, transform, grid, out, lam_m, z, n_med, extra, check_sampling)
    if method == "rs":
        window, exact = _rs_window(grid, out, offset)
        u = rayleigh_sommerfeld(field, grid, window, wavelength_medium=lam_m, distance=z, extra_path=extra)
        if exact:
            return _finite_result(u, field)
        warnings.warn(
            f"method='rs' samples the retina at the pupil spacing {grid.spacing * 1e6:.4g} µm; the field was "
            f"interpolated onto the requested spacing {out.spacing * 1e6:.4g} µm. For an exact result use a pupil "
            f"grid with spacing {out.spacing * 1e6:.4g} µm (e.g. Grid(size, size * out.spacing)).",
            ResamplingWarning,
            stacklevel=2,
        )
        return _finite_result(resample_field(u, grid.spacing, out, offset=offset), field)
    fn = ochoa if method == "ochoa" else fresnel
    cache = resolve_factor_cache(factor_cache)
    block = _remembered_crop(cache, field, grid) if crop and transform == "czt" else None
    if block is not None:
        field, grid = field[..., block[0], block[0]], block[1]
    factor = dft = None
    if cache is not None:
        lam_host = wavelength.detach().cpu().reshape(-1).tolist() if isinstance(wavelength, torch.Tensor) else [float(wavelength)]
        key = factor_key(method, grid, lam_host, isinstance(wavelength, torch.Tensor) and wavelength.ndim == 1, n_med, z,
                         f, lens, complex_dtype(field), field.device)
        lam_m0 = lam_m.reshape(lam_m.shape[:1] + lam_m.shape[-2:]) if lam_m.ndim > 2 else lam_m
        factor, dft = cached_factor(cache, key, grid, out, offset, transform, lam_m0, z, extra, field.ndim - 2,
                                    complex_dtype(field), field.device)
    u = fn(field, grid, out, wavelength_medium=lam_m, distance=z, extra_path=extra, transform=transform,
           offset=offset, algorithm=algorithm, fft_size=fft_size, factor=factor, cache=dft)
    if cache is not None:
        cache.trim()
    return _finite_result(u, field)


def _remembered_crop(cache, field: torch.Tensor, grid: Grid):
    """:func:`_support_crop`, remembered in ``cache`` for the same tensor object while it is not modified
    in place (as ``Propagation.crop_cache`` does), so a held aperture is searched once."""
    if cache is None or field.requires_grad:
        return _support_crop(field, grid)
    key = ("crop", grid.size, float(grid.width).hex(), id(field))
    hit = cache.get(key)
    if hit is not None and hit[0] == field._version and hit[1]() is field:
        return hit[2]
    block = _support_crop(field, grid)
    cache.put(key, (field._version, weakref.ref(field), block))
    return block


def factor_key(method, grid: Grid, lam_host, per_wavelength: bool, refractive_index, distance, focal_length, lens, cdt,
               device) -> tuple:
    """The key of a Fourier method's pupil factor: everything :class:`Propagation` builds it from
    (``lam_host``: the vacuum wavelengths as Python floats, so that no device value is read)."""
    return (method, grid.size, float(grid.width).hex(), tuple(float(v).hex() for v in lam_host), bool(per_wavelength),
            float(refractive_index).hex(), float(distance).hex(), None if focal_length is None else float(focal_length).hex(),
            lens, str(cdt), str(torch.device(device)))


def cached_factor(cache, key, grid, out, offset, transform, lam_m0, distance, extra, batch_dims: int, cdt, device,
                  build=None):
    """``(factor, dft_memo)`` from ``cache``: the pupil factor built as :class:`Propagation` builds it
    (``lam_m0``: λ/n shaped ``(K, 1, 1)`` or ``(1, 1)``), reshaped to broadcast over ``batch_dims``
    batch axes, and the dict in which the zoom DFT keeps its matrix for this window."""
    method = key[0]
    build = build or (ochoa_pupil_factor if method == "ochoa" else fresnel_pupil_factor)
    factor = cache.get_or_build(("factor",) + key, lambda: build(grid, lam_m0, distance, extra, cdt, device))
    if lam_m0.ndim > 2 and factor.ndim > 1:
        factor = factor.reshape(factor.shape[0], *([1] * batch_dims), *factor.shape[-2:])
    elif lam_m0.ndim > 2:  # Fresnel's constant (K,)
        factor = factor.reshape(factor.shape[0], *([1] * batch_dims), 1, 1)
    dft = None
    if transform == "czt":
        dft = cache.get_or_build(("dft", out.size, float(out.width).hex(), float(offset).hex()) + key, MemoCache)
    return factor, dft



class Propagation(nn.Module):
    """Module twin of :func:`propagate`: the same settings in ``__init__``, the field in ``forward``.

    Precomputes the method's pupil factor (or the RS kernel's spectrum) once, as a non-persistent
    buffer, for a fixed grid, window and wavelength set; buffers follow ``.to(device)`` and are cast
    to the field's precision (``dtype`` and ``device`` set where they are first built).
    ``check_sampling`` as in :func:`propagate`: the whole grid is checked once here; only when it
    fails is each field's support checked in ``forward``. ``crop`` as in :func:`propagate` (the
    precomputed factor is sliced to the field's support on each call). ``factor_cache`` as in
    :func:`propagate`: the Fourier methods' factor is taken from (or put in) that cache, so modules
    of the same settings share one tensor (``False``: the module builds its own).

    Caches (:class:`~torchglare.cache.MemoCache`, dropped on pickling): ``dft_cache`` holds the
    zoom-DFT matrices; ``crop_cache`` remembers, for a held field (the same tensor, not modified in
    place since), its support block and that its support passed the sampling check.

    Shape:
        ``field``: ``(*B, N, N)``; output ``(*B, M, M)`` or ``(K, *B, M, M)``.
    """

    @module_settings(propagate, inputs=("field",))
    def __init__(self, settings, *, dtype: torch.dtype = torch.complex64, device=None) -> None:
        super().__init__()
        s = settings
        grid, out, method, transform, lens = s.grid, s.out, s.method, s.transform, s.lens
        _check_options(method, transform, lens, s.check_sampling, grid, out)
        self.offset, self.crop = _offset(s.offset), bool(s.crop)
        self.grid, self.out = grid, out
        self.distance = _positive(s.distance, "distance")
        self.refractive_index = _positive(s.refractive_index, "refractive_index")
        self.focal_length = None if s.focal_length is None else _positive(s.focal_length, "focal_length")
        self.method, self.transform, self.lens = method, transform, lens
        self.algorithm, self.fft_size, self.check_sampling = s.algorithm, s.fft_size, s.check_sampling
        self.dft_cache, self.crop_cache = MemoCache(), MemoCache()
        lam = _vacuum_wavelengths(s.wavelength, device)
        self.register_buffer("wavelength", lam, persistent=False)
        lam_m = _medium(lam, self.refractive_index, 0)
        extra = self._extra_path()
        self.grid_sampled = s.check_sampling == "ignore" or _grid_sampled(
            method, transform, grid, out, lam_m, self.distance, self.refractive_index, extra)
        if method == "rs":
            self.window, self.exact = _rs_window(grid, out, self.offset)
            factor = rs_kernel_spectrum(grid, self.window, lam_m, self.distance, dtype, device)
            lens_phase = None if extra is None else radial_phase(grid, extra, lam_m, dtype)
            self.register_buffer("lens_phase", lens_phase, persistent=False)
        else:
            build = ochoa_pupil_factor if method == "ochoa" else fresnel_pupil_factor
            cache = resolve_factor_cache(s.factor_cache)
            if cache is None:
                factor = build(grid, lam_m, self.distance, extra, dtype, device)
            else:  # modules of the same settings share one factor (and the functional form finds it)
                key = factor_key(method, grid, lam.cpu().reshape(-1).tolist(), lam.ndim == 1, self.refractive_index,
                                 self.distance, self.focal_length, lens, dtype, lam.device)
                factor = cache.get_or_build(("factor",) + key, lambda: build(grid, lam_m, self.distance, extra, dtype, device))
        self.register_buffer("factor", factor, persistent=False)

    def _extra_path(self):
        if self.focal_length is None:
            return None
        return functools.partial(lens_path, focal_length=self.focal_length, kind=self.lens)

    def forward(self, field: torch.Tensor) -> torch.Tensor:
        _check_field(field, self.grid)
        if field.dtype in (torch.float16, torch.bfloat16):
            field = field.float()
        nb = field.ndim - 2
        lam_m = _medium(self.wavelength, self.refractive_index, nb)
        if not self.grid_sampled and not self._remembered("sampling", field):
            _check_support_sampling(field, self.method, self.transform, self.grid, self.out, lam_m, self.distance,
                                    self.refractive_index, self._extra_path(), self.check_sampling)
            self._remember("sampling", field, True)
        factor = self.factor.to(complex_dtype(field))
        if self.wavelength.ndim:
            factor = factor.reshape(factor.shape[0], *([1] * nb), *factor.shape[-2:])
        if self.method == "rs":
            if self.lens_phase is not None:
                phase = self.lens_phase
                field = apply(field, phase.reshape(phase.shape[0], *([1] * nb), *phase.shape[-2:]) if self.wavelength.ndim else phase)
            u = rayleigh_sommerfeld(field, self.grid, self.window, wavelength_medium=lam_m, distance=self.distance, kernel=factor)
            return u if self.exact else resample_field(u, self.grid.spacing, self.out, offset=self.offset)
        fn = ochoa if self.method == "ochoa" else fresnel
        grid = self.grid
        block = self._crop_of(field) if self.crop and self.transform == "czt" else None
        if block is not None:
            (sl, grid) = block
            field = field[..., sl, sl]
            if factor.shape[-1] == self.grid.size:  # Fresnel's is a constant when the lens cancels it
                factor = factor[..., sl, sl]
        return fn(field, grid, self.out, wavelength_medium=lam_m, distance=self.distance, transform=self.transform,
                  offset=self.offset, algorithm=self.algorithm, fft_size=self.fft_size, factor=factor,
                  cache=self.dft_cache)

    def _remembered(self, what: str, field: torch.Tensor):
        """What ``crop_cache`` holds under ``what`` for this very tensor, unmodified since (else ``None``)."""
        hit = self.crop_cache.get(what)
        if hit is not None and hit[0] == (id(field), field._version) and hit[1]() is field:
            return hit[2]
        return None

    def _remember(self, what: str, field: torch.Tensor, value) -> None:
        if not field.requires_grad:
            self.crop_cache[what] = ((id(field), field._version), weakref.ref(field), value)

    def _crop_of(self, field: torch.Tensor):
        """:func:`_support_crop` of ``field``, remembered in ``crop_cache`` for the same tensor object
        while it is not modified in place (a held aperture is searched once, not every call)."""
        if field.requires_grad:
            return _support_crop(field, self.grid)
        hit = self.crop_cache.get("block")
        if hit is not None and hit[0] == (id(field), field._version) and hit[1]() is field:
            return hit[2]
        block = _support_crop(field, self.grid)
        self._remember("block", field, block)
        return block

    def extra_repr(self) -> str:
        return (f"method={self.method!r}, transform={self.transform!r}, grid={self.grid}, out={self.out}, "
                f"distance={self.distance}, refractive_index={self.refractive_index}, focal_length={self.focal_length}")
