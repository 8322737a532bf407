"""A bank of spectral glare PSFs computed once, so that a batch of augmentations costs convolutions only.

The bank holds one :class:`~torchglare.spectral.SpectralPSF` (its L, M, S and rod kernels and the
fractions outside the window) per combination of pupil radius × particle seed × particle density,
all on the same kernel window: ``kernel_size`` pixels of the pitch ``(f/n)·tan(field_of_view /
image_width)`` (docs/conventions.md#units), i.e. kernels for images of ``image_width`` pixels across
``field_of_view``. Applied to images of another width, the same kernels stand for another field of
view (the glare keeps its size in pixels).

Cost and sampling (per entry; our choice, documented in the README):

* pupil grid: spacing ``Δx`` such that the Chirp-Z field of view ``λ_min f/(n Δx)`` is 2.2 × the
  kernel window (the rule of :func:`~torchglare.spectral.plan_glare`, without its halo fold-back
  refinement, which depends on the source luminance), and at least ``min_pupil_samples`` samples
  across the pupil. The particles (radii 0.5–5 µm) are not resolved by this grid when the window
  is wide; :func:`~torchglare.optics.draw_disks` keeps their area, so the light they take from the
  core and the halo within the window are right to first order.
* pixel integration: ``supersample = ⌊p·2a/(λ_min f/n)⌋ + 1`` sub-samples per pixel side (the
  irradiance is band-limited to ``2a n/(λ f)``), capped at ``max_supersample``.
* wavelengths: ``wavelengths`` samples (default 12) from 380 to 780 nm. Each kernel pixel averages
  many speckles (a pixel of 29 µm holds ≈ 30² speckles of a 3 mm pupil), so coarse spectral
  sampling leaves little visible error in the pixel-averaged kernels.

Kernels reach ``kernel_size // 2`` pixels from a source, but only the central ``window`` pixels are
propagated: beyond, the physical kernel is the smooth ensemble-mean tail
(:func:`~torchglare.spectral.tail.extend_psf`) and, with ``depiction="fovea"``, the needles are the
foveal kernel's continued outward (:func:`~torchglare.spectral.depiction.continue_texture`), so a
bright highlight's starburst is not cut at the computed window. The foveal kernel takes its
wavelengths from :func:`~torchglare.spectral.needle_wavelengths` (streaks, not dots, to its edge).
The kernels are brought smoothly to zero towards their edge (``taper``), and the light so removed
is counted in ``outside`` with the light that fell beyond the window.

The cost of an entry grows as ``(a·M·p)²`` (pupil radius × window width); see the README for the
default bank's time and size. The bank is cached on disk (:mod:`torchglare.cache`, atomic writes)
under a key of every setting; each entry's spectral PSF is cached too, so an interrupted build
resumes. Nothing is computed before the kernels are first needed (:meth:`PSFBank.build` to do it
on purpose, e.g. before spawning DataLoader workers or on rank 0 before a DDP barrier).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm.auto import tqdm

from .. import cache as _cache
from ..eye import Eye, Particles
from ..eye.pupil import check_pupil_radius
from ..optics.czt import next_fast_len
from ..optics.grid import Grid
from ..spectral import spectral_psf
from ..spectral.depiction import depict_psf, foveal_pitch
from ..spectral.tail import extend_psf
from ..spectral.wavelength_step import needle_wavelengths

__all__ = ["PSFBank", "bank_sampling", "radial_taper"]

_VERSION = 5  # 2: depiction; 3: window + tail, foveal needle wavelengths; 4: needles continued by radial scaling; 5: tail continuous at the seam
_WINDOW = 65  # default propagated window, pixels
_FOVEAL_MAX_STEP = 20e-9  # the foveal kernel's coarsest wavelength step (finer where its needles need it)
_LAMBDA_RANGE = (380e-9, 780e-9)


def bank_sampling(
    pupil_radius: float,
    pixel_pitch: float,
    kernel_size: int,
    *,
    shortest_wavelength: float = _LAMBDA_RANGE[0],
    focal_length: float = 20e-3,
    refractive_index: float = 1.4,
    max_supersample: int = 64,
    min_pupil_samples: int = 64,
) -> tuple[Grid, int]:
    """The pupil grid and supersampling of one bank entry (see the module docstring).

    Returns:
        ``(grid, supersample)``.
    """
    lam_m = shortest_wavelength / refractive_index
    window = kernel_size * pixel_pitch
    dx = min(lam_m * focal_length / (2.2 * window), 2 * pupil_radius / min_pupil_samples)
    size = next_fast_len(math.ceil(2 * pupil_radius * 1.002 / dx) + 4)
    supersample = min(math.floor(pixel_pitch * 2 * pupil_radius / (lam_m * focal_length)) + 1, max_supersample)
    return Grid(size, size * dx), max(1, supersample)


def radial_taper(size: int, taper: float) -> torch.Tensor:
    """``(size, size)`` float64 window: 1 out to ``(1 − taper)·R``, a cos² fall to 0 at ``R = size // 2``
    pixels from the centre pixel, 0 beyond (the square's corners). ``taper = 0``: all ones."""
    if taper <= 0:
        return torch.ones(size, size, dtype=torch.float64)
    i = torch.arange(size, dtype=torch.float64) - size // 2
    r = torch.sqrt(i[:, None] ** 2 + i[None, :] ** 2) / (size // 2)
    u = ((r - (1.0 - taper)) / taper).clamp(0.0, 1.0)
    return torch.where(u < 1.0, torch.cos(0.5 * torch.pi * u) ** 2, 0.0)


def _tuple(values, name: str, check) -> tuple:
    if isinstance(values, (numbers.Real, numbers.Integral)) and not isinstance(values, bool):
        values = (values,)
    try:
        values = tuple(values)
    except TypeError:
        raise ValueError(f"{name} must be a number or a sequence of numbers, got {values!r}") from None
    out = tuple(check(v) for v in values)  # its own message (a ParameterError is also a TypeError)
    if not out:
        raise ValueError(f"{name} must hold at least one value")
    if len(set(out)) != len(out):
        raise ValueError(f"{name} must not repeat values, got {values!r}")
    return out


def _seed(s) -> int:
    if isinstance(s, bool) or not isinstance(s, numbers.Integral) or s < 0:
        raise ValueError(f"seeds must be non-negative integers, got {s!r}")
    return int(s)


def _fraction(x) -> float:
    if isinstance(x, bool) or not isinstance(x, numbers.Real) or not (0.0 <= float(x) < 1.0):
        raise ValueError(f"area_fractions must lie in [0, 1), got {x!r}")
    return float(x)


@dataclass(frozen=True)
class PSFBank:
    """Energy-normalised glare kernels for a grid of pupil radii × particle seeds × particle densities.

    Entry ``i`` is the :func:`~torchglare.spectral.spectral_psf` of the eye :meth:`eye` ``(i)`` —
    ``Eye(pupil_radius, particles=replace(particles, seed=s, area_fraction=φ))`` — on a
    ``kernel_size``² window of the pitch :attr:`pixel_pitch`. Entries run over the radii first, then
    seeds, then densities (:attr:`entries`). Frozen and hashable; the tensors are loaded (or
    computed and stored) on first use and are not part of the bank's identity. Picklable: with an
    on-disk cache the tensors are left out of the pickle and each process reads them back (the
    cache is only read once built); without one they travel with it.

    Args:
        pupil_radii: pupil radii, metres, each in 0.75–4 mm.
        seeds: particle placement seeds.
        area_fractions: particle projected-area fractions (0 for a clear pupil; default the
            :class:`~torchglare.eye.Particles` default, 0.03).
        particles: template for the particles' other settings (sizes, transmission).
        field_of_view: the horizontal field of view, radians, of images ``image_width`` pixels wide.
        image_width: pixels across ``field_of_view``; with it, sets the pixel pitch.
        kernel_size: odd kernel side, pixels (the glare reaches ``kernel_size // 2`` pixels from a source).
        window: odd side of the propagated part, pixels (default ``min(65, kernel_size)``; the tail and the
            continued needles beyond). The cost of an entry grows with ``window``², that of a batch
            with the padded ``image + kernel_size``.
        wavelengths: a count of wavelengths spread evenly over 380–780 nm, or the wavelengths (m).
        spectrum: the sources' spectrum (see :func:`torchglare.spectral.spectral_power`).
        method, transform, lens: propagation settings (see :func:`torchglare.optics.psf`).
        focal_length, refractive_index: of the eye.
        max_supersample, min_pupil_samples: sampling caps (see :func:`bank_sampling`).
        taper: the outer fraction of the kernel's radius over which it is brought smoothly to 0
            (:func:`radial_taper`), so that bright sources do not show the square window; the light
            taken away counts in :attr:`outside`. 0 keeps the whole square.
        depiction: ``"fovea"`` (default: the needles the fovea resolves, with the physical light per
            ring, :mod:`torchglare.spectral.depiction`; starbursts at augmentation scale) or
            ``"physical"`` (the retinal image at the kernel's pitch, where each pixel averages needles).
        cache: on-disk cache (``True``: the default folder; a folder; ``False``: in memory only).
        progress: tqdm bar over the entries while building (default: on a terminal).

    Example:
        >>> bank = PSFBank(pupil_radii=(1e-3, 2e-3), kernel_size=33)
        >>> len(bank), bank.kernel_size
        (2, 33)
    """

    pupil_radii: tuple = (0.75e-3, 1.5e-3, 2.5e-3, 4e-3)
    seeds: tuple = (0,)
    area_fractions: tuple = (0.03,)
    particles: Particles = field(default_factory=Particles)
    field_of_view: float = math.radians(60.0)
    image_width: int = 512
    kernel_size: int = 161
    window: int | None = None
    wavelengths: int | tuple = 12
    spectrum: str = "D65"
    method: str = "ochoa"
    transform: str = "czt"
    lens: str = "thin"
    focal_length: float = 20e-3
    refractive_index: float = 1.4
    max_supersample: int = 64
    min_pupil_samples: int = 64
    taper: float = 0.25
    depiction: str = "fovea"
    cache: object = field(default=True, compare=False)
    progress: bool | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        set_("pupil_radii", _tuple(self.pupil_radii, "pupil_radii", lambda r: check_pupil_radius(r, "pupil_radii")))
        set_("seeds", _tuple(self.seeds, "seeds", _seed))
        set_("area_fractions", _tuple(self.area_fractions, "area_fractions", _fraction))
        if not isinstance(self.particles, Particles):
            raise ValueError(f"particles must be a torchglare.eye.Particles template, got {type(self.particles).__name__}")
        fov = self.field_of_view
        if isinstance(fov, bool) or not isinstance(fov, numbers.Real) or not (0 < fov < math.pi):
            raise ValueError(f"field_of_view must be an angle in radians in (0, π), got {fov!r}")
        set_("field_of_view", float(fov))
        for name, low in (("image_width", 1), ("max_supersample", 1), ("min_pupil_samples", 8)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
            set_(name, int(v))
        m = self.kernel_size
        if isinstance(m, bool) or not isinstance(m, numbers.Integral) or m < 3 or m % 2 == 0:
            raise ValueError(f"kernel_size must be an odd integer >= 3 (pixels), got {m!r}")
        set_("kernel_size", int(m))
        w = min(_WINDOW, m) if self.window is None else self.window
        if isinstance(w, bool) or not isinstance(w, numbers.Integral) or w < 3 or w % 2 == 0 or w > m:
            raise ValueError(f"window must be an odd integer in [3, kernel_size = {m}] (pixels), got {w!r}")
        set_("window", int(w))
        wl = self.wavelengths
        if isinstance(wl, numbers.Integral) and not isinstance(wl, bool):
            if wl < 2:
                raise ValueError(f"wavelengths must be a count >= 2 or a sequence of wavelengths in metres, got {wl!r}")
            wl = tuple(float(x) for x in np.linspace(*_LAMBDA_RANGE, int(wl)))
        else:
            wl = _tuple(wl, "wavelengths", float)
            if any(not (1e-7 < x < 1e-5) for x in wl):
                raise ValueError(f"wavelengths must be vacuum wavelengths in metres (e.g. 555e-9), got {wl!r}")
        set_("wavelengths", tuple(sorted(wl)))
        if self.depiction not in ("fovea", "physical"):
            raise ValueError(f"depiction must be 'fovea' or 'physical', got {self.depiction!r}")
        t = self.taper
        if isinstance(t, bool) or not isinstance(t, numbers.Real) or not (0.0 <= t <= 1.0):
            raise ValueError(f"taper must be a fraction of the kernel radius in [0, 1], got {t!r}")
        set_("taper", float(t))
        if not isinstance(self.spectrum, str):
            raise ValueError(f"spectrum must be a name (e.g. 'D65'), got {type(self.spectrum).__name__}")
        for name in ("focal_length", "refractive_index"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive, finite number, got {v!r}")
            set_(name, float(v))

    # --- geometry ------------------------------------------------------------------------------
    @property
    def pixel_pitch(self) -> float:
        """Retinal size of one image pixel, metres: ``(f/n)·tan(field_of_view / image_width)``."""
        return self.focal_length / self.refractive_index * math.tan(self.field_of_view / self.image_width)

    @property
    def out(self) -> Grid:
        """The kernels' retinal window."""
        return Grid(self.kernel_size, self.kernel_size * self.pixel_pitch)

    @property
    def entries(self) -> tuple[tuple[float, int, float], ...]:
        """``(pupil_radius, seed, area_fraction)`` of each entry, radii varying fastest."""
        return tuple((r, s, a) for a in self.area_fractions for s in self.seeds for r in self.pupil_radii)

    def __len__(self) -> int:
        return len(self.pupil_radii) * len(self.seeds) * len(self.area_fractions)

    def eye(self, index: int) -> Eye:
        """The eye of entry ``index``."""
        r, s, a = self.entries[index]
        particles = dataclasses.replace(self.particles, seed=s, area_fraction=a, number_density=None)
        return Eye(r, particles=particles, focal_length=self.focal_length, refractive_index=self.refractive_index)

    def sampling(self, index: int) -> tuple[Grid, int]:
        """``(pupil grid, supersample)`` of entry ``index`` (:func:`bank_sampling`)."""
        return bank_sampling(self.entries[index][0], self.pixel_pitch, self.window,
                             shortest_wavelength=self.wavelengths[0], focal_length=self.focal_length,
                             refractive_index=self.refractive_index, max_supersample=self.max_supersample,
                             min_pupil_samples=self.min_pupil_samples)

    @property
    def key(self) -> str:
        """Cache key: a digest of every setting that changes the kernels."""
        settings = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.compare}
        settings["particles"] = self.particles.to_dict()
        return _cache.cache_key("psf_bank", version=_VERSION, **settings)

    # --- tensors -------------------------------------------------------------------------------
    def _data(self) -> dict:
        data = self.__dict__.get("_loaded")
        if data is None:
            folder = _cache.cache_dir(self.cache)
            data = _cache.load(folder, self.key)
            if data is None or not _valid(data, len(self), self.kernel_size):
                data = self._compute(folder)
                _cache.store(folder, self.key, data)
            object.__setattr__(self, "_loaded", data)
        return data

    def _compute(self, folder) -> dict:
        t0 = time.perf_counter()
        kernels, outside = [], []
        disable = None if self.progress is None else not self.progress  # None: only on a terminal
        for i in tqdm(range(len(self)), desc="PSF bank", unit="PSF", disable=disable):
            grid, s = self.sampling(i)
            kw = dict(wavelengths=list(self.wavelengths), spectrum=self.spectrum, method=self.method, transform=self.transform,
                      lens=self.lens, cache=folder if folder is not None else False, progress=False, check_sampling="ignore")
            eye = self.eye(i)
            psf = spectral_psf(eye, grid, out=Grid(self.window, self.window * self.pixel_pitch), supersample=s, **kw)
            psf = extend_psf(psf, eye, self.kernel_size)
            fovea = foveal_pitch(self.focal_length, self.refractive_index)
            if self.depiction == "fovea" and self.pixel_pitch > 1.05 * fovea:
                # the same pixel count at the fovea's pitch (a smaller window: the entry's grid samples it)
                s_f = bank_sampling(eye.pupil_radius, fovea, self.window, focal_length=self.focal_length,
                                    refractive_index=self.refractive_index, max_supersample=self.max_supersample)[1]
                kw["wavelengths"] = list(needle_wavelengths(
                    self.window // 2 * fovea, eye.pupil_radius, pitch=fovea, focal_length=self.focal_length,
                    refractive_index=self.refractive_index, max_step=_FOVEAL_MAX_STEP))
                foveal = spectral_psf(eye, grid, out=Grid(self.window, self.window * fovea), supersample=s_f, **kw)
                psf = depict_psf(psf, foveal, eye)
            k = psf.kernels.to(torch.float64) * radial_taper(self.kernel_size, self.taper)
            kernels.append(k.to(torch.float32))
            outside.append((1.0 - k.sum(dim=(-2, -1))).to(torch.float32))
        r, s, a = zip(*self.entries)
        return {
            "kernels": torch.stack(kernels), "outside": torch.stack(outside),
            "pupil_radius": torch.tensor(r, dtype=torch.float64), "seed": torch.tensor(s, dtype=torch.int64),
            "area_fraction": torch.tensor(a, dtype=torch.float64), "pixel_pitch": self.pixel_pitch,
            "wavelengths": list(self.wavelengths), "build_seconds": time.perf_counter() - t0,
        }

    def build(self) -> PSFBank:
        """Load the kernels from the cache, or compute and store them; returns the bank."""
        self._data()
        return self

    @property
    def is_loaded(self) -> bool:
        """Whether the tensors are in memory."""
        return self.__dict__.get("_loaded") is not None

    @property
    def kernels(self) -> torch.Tensor:
        """``(N, 4, M, M)`` float32 L, M, S and rod kernels (CPU); each kernel sums to ``1 − outside``."""
        return self._data()["kernels"]

    @property
    def outside(self) -> torch.Tensor:
        """``(N, 4)`` fractions of each channel's light beyond the window."""
        return self._data()["outside"]

    @property
    def build_seconds(self) -> float:
        """How long computing the bank took (when it was computed, in whichever process did it)."""
        return float(self._data()["build_seconds"])

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        if _cache.cache_dir(self.cache) is not None:
            state.pop("_loaded", None)  # read back from the on-disk cache in the receiving process
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)


def _valid(data: dict, n: int, m: int) -> bool:
    k = data.get("kernels")
    return isinstance(k, torch.Tensor) and tuple(k.shape) == (n, 4, m, m) and bool(torch.isfinite(k).all())
