"""Particles in the cornea, lens and vitreous: the obstacles behind the ciliary corona (Sec. 3.1, 6.4).

Model (ours; the paper leaves it to its supplementary code):

* **Placement.** The eye holds "many evenly distributed particles" (van den Berg et al. 2005, as cited
  in the paper's Sec. 3.1): a homogeneous Poisson process of ``number_density`` particles per m² of
  the pupil plane, all depths projected onto that plane (Eq. 11 multiplies one mask ``P``). The
  process is realised once per seed over the square ``[-R, R]²`` with
  ``R = MAX_PUPIL_RADIUS + max_radius``, i.e. over the largest pupil, independently of the pupil and
  of any grid: a smaller pupil sees the subset of the same particles, and every grid samples the same
  physical particles (positions and radii in metres).
* **Density.** Either ``number_density`` (particles per m²) or ``area_fraction``, the expected
  *projected* area per unit area, ``φ = ρ·E[π r²]`` (overlaps counted twice, so the fraction of the
  plane covered by at least one particle is ``1 − exp(−φ)``). For particles of amplitude
  transmission ``τ`` the expected mask value is ``exp(−φ·(1 − τ))`` (Campbell's theorem; it holds
  for the anti-aliased masks too, since :func:`torchglare.optics.draw_disks` conserves each disk's
  area).
* **Sizes.** Radii i.i.d., log-normal (median ``median_radius``, log-standard deviation ``sigma``) or
  uniform, truncated to ``[min_radius, max_radius]``. Defaults: median 10 µm, σ = 0.5, 1–40 µm.
  Why so large: a particle of radius ``r`` sends its light into a halo of angular radius
  ``≈ 0.61·λ/r`` (visual angle; the medium's index cancels), and per unit pupil area the halos
  hold ``φ·E[r⁴]/(E[r²]·a²)`` of the pupil's peak irradiance. Needles show only where that exceeds
  the pupil's own Airy wing ``≈ 4/(πv³)``: inside the paper's ±125 µm window (±0.5°) that needs
  particles of ≈ 10 µm or more at a few per cent of the area. The ≈ 1–5 µm particles that
  explain the eye's wide-angle straylight (van den Berg et al. 2005: "a circular diffraction
  pattern on the retina of tens of degrees"; Simpson 1953: "less than 10 µm", paper Sec. 8) make
  needles degrees out, beyond that window, and at the window's scale only 1–3 decades below the
  pupil's rings (:data:`PREVIOUS_DEFAULT`; measured in ``benchmarks/needle_study.py``). The lower
  bound keeps the particles above the wavelength in the eye (λ/n ≈ 0.26–0.56 µm), below which
  scalar diffraction of a disk is not meaningful (Sec. 3.2, 8).
  Default density ``area_fraction = 0.03`` (≈ 60 particles per mm²; ≈ 1700 in a 3 mm pupil,
  ≈ 190 in a 1 mm one): with phase-π particles 5–6 % of the light is scattered beyond ±125 µm, the
  order of a young eye's straylight beyond 1° (about 7 % for a straylight parameter s ≈ 8 deg²/sr).
* **Transmission.** Amplitude transmission ``transmission`` in [0, 1] (0 = opaque) and an optional
  ``phase`` delay in radians: each particle multiplies the field by ``τ·exp(jφ)`` over its area, and
  overlapping particles compound. Default: transparent (τ = 1) with a phase delay of π — lens
  inclusions are refractive-index fluctuations, not absorbers (a 10 µm inclusion with Δn ≈ 0.014
  delays 550 nm light by π); such a particle scatters |1 − e^{jπ}|² = 4 times the light of an opaque
  one of the same area and absorbs none.

Reproducibility. The only random numbers are uniforms ``numpy.random.Generator(PCG64(seed)).random()``
(53-bit, drawn on the CPU, no global state): one for the Poisson count (by inversion of its CDF), then
one row ``(x, y, size)`` per particle. Positions are affine maps of these uniforms (one correctly
rounded product each); radii use ``exp``/``ndtri`` in float64 on the CPU and are then rounded to
1 pm, so that last-bit differences between math libraries do not reach them (short of a value
within an ulp of a rounding boundary). Masks are drawn from this CPU list on any device. Because the
count uses a monotone inversion and particle ``k`` always uses row ``k``, a denser spec (same seed and
sizes) contains the sparser one's particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from ..errors import ParameterError, ShapeError
from ..validation import integer, is_real
from ..optics.aperture import add_disk_logs, disk_logs, draw_disks
from ..optics.grid import Grid
from .pupil import MAX_PUPIL_RADIUS, check_pupil_radius

__all__ = ["Particles", "ParticleSet", "sample_particles", "particle_mask", "PREVIOUS_DEFAULT"]

SIZE_DISTRIBUTIONS = ("lognormal", "uniform")
RADIUS_QUANTUM = 1e-12
"""Radii are rounded to this many metres (1 pm) so that the particle list is bitwise portable."""
_GENERATOR_VERSION = 1  # bump when the sampling algorithm changes (invalidates cache keys)
_MAX_STENCIL_ELEMENTS = 1 << 22  # pixels handed to one draw_disks call (bounds its memory)

_DEFAULT_AREA_FRACTION = 0.03


@dataclass(frozen=True)
class Particles:
    """Specification of the eye's particles (see the module docstring for the model).

    Give at most one of ``area_fraction`` and ``number_density``; with neither, ``area_fraction``
    is 0.03. The defaults (transparent phase-π inclusions, log-normal radii with a 10 µm median,
    3 % projected area) make the needles of the ciliary corona dominate the pupil's own diffraction
    inside the paper's ±125 µm window (``benchmarks/needle_study.py``); :data:`PREVIOUS_DEFAULT`
    is the earlier model (small opaque dust, 0.5 %), whose speckle stays below the pupil's rings there.

    Args:
        area_fraction: expected projected particle area per unit pupil-plane area, ``ρ·E[π r²]``,
            in [0, 1).
        number_density: expected particles per m² of the pupil plane, ``>= 0``.
        size: ``"lognormal"`` or ``"uniform"`` (in radius).
        median_radius: median of the un-truncated log-normal, metres (log-normal only).
        sigma: standard deviation of ``ln r`` (log-normal only), ``> 0``.
        min_radius, max_radius: truncation of the radii, metres, ``0 < min_radius <= max_radius``.
        transmission: amplitude transmission of each particle in [0, 1]; 0 is opaque.
        phase: phase delay of each particle in radians (0: a purely absorbing particle).
        seed: non-negative integer seed of the placement.

    Example:
        >>> p = Particles(area_fraction=0.01, median_radius=2e-6, min_radius=0.5e-6, max_radius=5e-6, seed=3)
        >>> round(p.expected_count(1e-3))  # particles expected in a 1 mm pupil
        1833
    """

    area_fraction: float | None = None
    number_density: float | None = None
    size: str = "lognormal"
    median_radius: float = 10e-6
    sigma: float = 0.5
    min_radius: float = 1e-6
    max_radius: float = 40e-6
    transmission: float = 1.0
    phase: float = math.pi
    seed: int = 0

    def __post_init__(self) -> None:
        if self.area_fraction is not None and self.number_density is not None:
            raise ParameterError("give either area_fraction or number_density, not both")
        if self.area_fraction is None and self.number_density is None:
            object.__setattr__(self, "area_fraction", _DEFAULT_AREA_FRACTION)
        if self.size not in SIZE_DISTRIBUTIONS:
            raise ParameterError(f"size must be one of {SIZE_DISTRIBUTIONS}, got {self.size!r}")
        for name in ("median_radius", "min_radius", "max_radius", "sigma"):
            value = _real(getattr(self, name), name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"{name} must be positive and finite, got {value!r}")
            object.__setattr__(self, name, value)
        if self.min_radius > self.max_radius:
            raise ParameterError(f"min_radius ({self.min_radius:g} m) must not exceed max_radius ({self.max_radius:g} m)")
        if self.max_radius > MAX_PUPIL_RADIUS:
            raise ParameterError(f"max_radius must not exceed the largest pupil radius {MAX_PUPIL_RADIUS:g} m, got {self.max_radius:g}")
        tau = _real(self.transmission, "transmission")
        if not 0.0 <= tau <= 1.0:
            raise ParameterError(f"transmission must lie in [0, 1] (amplitude transmission), got {tau!r}")
        object.__setattr__(self, "transmission", tau)
        phase = _real(self.phase, "phase")
        if not math.isfinite(phase):
            raise ParameterError(f"phase must be a finite angle in radians, got {phase!r}")
        object.__setattr__(self, "phase", phase)
        object.__setattr__(self, "seed", integer(self.seed, "seed", minimum=0))
        if self.area_fraction is not None:
            phi = _real(self.area_fraction, "area_fraction")
            if not 0.0 <= phi < 1.0:
                raise ParameterError(f"area_fraction must lie in [0, 1), got {phi!r}")
            object.__setattr__(self, "area_fraction", phi)
        else:
            rho = _real(self.number_density, "number_density")
            if not (math.isfinite(rho) and rho >= 0):
                raise ParameterError(f"number_density must be a finite number of particles per m², >= 0, got {rho!r}")
            object.__setattr__(self, "number_density", rho)

    # --- derived statistics -------------------------------------------------------------------
    def radius_moment(self, n: int) -> float:
        """``E[r**n]`` of the truncated size distribution, metres**n."""
        a, b = self.min_radius, self.max_radius
        if self.size == "uniform":
            if a == b:
                return a**n
            return (b ** (n + 1) - a ** (n + 1)) / ((n + 1) * (b - a))
        mu, s = math.log(self.median_radius), self.sigma
        alpha, beta = (math.log(a) - mu) / s, (math.log(b) - mu) / s
        z = _ndtr(beta) - _ndtr(alpha)
        if z <= 0:
            raise ParameterError("the truncation [min_radius, max_radius] holds no probability of the log-normal")
        return math.exp(n * mu + 0.5 * (n * s) ** 2) * (_ndtr(beta - n * s) - _ndtr(alpha - n * s)) / z

    @property
    def mean_area(self) -> float:
        """Expected projected area of one particle, ``E[π r²]``, m²."""
        return math.pi * self.radius_moment(2)

    @property
    def density(self) -> float:
        """Expected number of particles per m² (``number_density``, or ``area_fraction / E[π r²]``)."""
        if self.number_density is not None:
            return self.number_density
        return self.area_fraction / self.mean_area

    @property
    def projected_area_fraction(self) -> float:
        """Expected projected area per unit area, ``ρ·E[π r²]`` (``area_fraction``)."""
        if self.area_fraction is not None:
            return self.area_fraction
        return self.number_density * self.mean_area

    def expected_count(self, pupil_radius: float) -> float:
        """Expected number of particle centres inside a pupil of ``pupil_radius`` metres."""
        return self.density * math.pi * float(pupil_radius) ** 2

    @property
    def generation_half_width(self) -> float:
        """Half-side ``R`` of the square ``[-R, R]²`` over which the particles are realised, metres."""
        return MAX_PUPIL_RADIUS + self.max_radius

    @property
    def complex_transmission(self) -> complex:
        """``transmission·exp(j·phase)``."""
        return _complex_transmission(self.transmission, self.phase)

    @property
    def is_complex(self) -> bool:
        """Whether the particles' transmission is not a real number in [0, 1] (complex masks)."""
        return _needs_complex(self.complex_transmission)

    @classmethod
    def with_expected_count(cls, count: float, pupil_radius: float, **kwargs) -> Particles:
        """The spec whose density gives ``count`` expected particle centres in a pupil of ``pupil_radius``."""
        check_pupil_radius(pupil_radius)
        count = _real(count, "count")
        if not (math.isfinite(count) and count >= 0):
            raise ParameterError(f"count must be a finite number >= 0, got {count!r}")
        return cls(number_density=count / (math.pi * pupil_radius**2), **kwargs)

    def to_dict(self) -> dict:
        """Every parameter that changes the particles or their mask (irrelevant size parameters dropped)."""
        d = {
            "generator": _GENERATOR_VERSION,
            "size": self.size,
            "min_radius": self.min_radius,
            "max_radius": self.max_radius,
            "transmission": self.transmission,
            "phase": self.phase,
            "seed": self.seed,
        }
        if self.area_fraction is not None:
            d["area_fraction"] = self.area_fraction
        else:
            d["number_density"] = self.number_density
        if self.size == "lognormal":
            d["median_radius"] = self.median_radius
            d["sigma"] = self.sigma
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Particles:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        version = d.pop("generator", _GENERATOR_VERSION)
        if version != _GENERATOR_VERSION:
            raise ParameterError(f"particles were generated by generator version {version}; this is version {_GENERATOR_VERSION}")
        return cls(**d)

    def sample(self) -> ParticleSet:
        """Shorthand for :func:`sample_particles`."""
        return sample_particles(self)


class ParticleSet:
    """One realisation of :class:`Particles`: centres ``(K, 2)`` ``(x, y)`` and radii ``(K,)``, metres.

    Always float64 on the CPU (move with :meth:`to` only to draw).
    """

    __slots__ = ("centres", "radii")

    def __init__(self, centres: torch.Tensor, radii: torch.Tensor) -> None:
        if centres.ndim != 2 or centres.shape[-1] != 2 or radii.shape != centres.shape[:1]:
            raise ShapeError(f"centres must be (K, 2) and radii (K,), got {tuple(centres.shape)} and {tuple(radii.shape)}")
        self.centres = centres
        self.radii = radii

    def __len__(self) -> int:
        return self.radii.shape[0]

    def __repr__(self) -> str:
        return f"ParticleSet({len(self)} particles)"

    def select(self, keep: torch.Tensor) -> ParticleSet:
        """The particles where the boolean ``keep`` is true."""
        return ParticleSet(self.centres[keep], self.radii[keep])

    def touching(self, radius: float) -> ParticleSet:
        """The particles whose disk overlaps the centred disk of ``radius`` metres (e.g. the pupil)."""
        d = torch.linalg.vector_norm(self.centres, dim=-1)
        return self.select(d < radius + self.radii)

    def inside_grid(self, grid: Grid) -> ParticleSet:
        """The particles that reach at least one pixel of ``grid``."""
        lo, hi = grid.extent
        m = self.radii[:, None] + grid.spacing
        c = self.centres
        keep = ((c > lo - m) & (c < hi + m)).all(dim=-1)
        return self.select(keep)

    def to(self, device) -> ParticleSet:
        """A copy with both tensors on ``device`` (float64 kept)."""
        return ParticleSet(self.centres.to(device), self.radii.to(device))


def sample_particles(spec: Particles) -> ParticleSet:
    """Realise ``spec`` over the square ``[-R, R]²`` (``R = spec.generation_half_width``).

    Deterministic in ``spec`` alone: the same spec gives a bitwise identical list on every machine
    (see the module docstring). No global random state is read or changed.

    Returns:
        A :class:`ParticleSet` (float64, CPU).
    """
    rng = np.random.Generator(np.random.PCG64(spec.seed))
    half = spec.generation_half_width
    mean_count = spec.density * (2 * half) ** 2
    count = _poisson_quantile(float(rng.random()), mean_count)
    u = torch.from_numpy(rng.random((count, 3)))
    centres = half * (2 * u[:, :2] - 1)
    radii = _radii_from_uniform(spec, u[:, 2])
    return ParticleSet(centres.contiguous(), radii)


def particle_mask(
    grid: Grid,
    particles: ParticleSet | Particles,
    *,
    transmission: float | None = None,
    phase: float | None = None,
    pupil_radius: float | None = None,
    dtype: torch.dtype = torch.float32,
    device=None,
) -> torch.Tensor:
    """Pupil-plane transmission of the particles, drawn anti-aliased with :func:`draw_disks`.

    Each particle multiplies the field over its area by ``t = transmission·exp(j·phase)``; a pixel
    it partly covers (fraction ``c``) by ``1 − (1 − t)·c``; overlapping particles compound.

    Args:
        grid: the pupil-plane grid.
        particles: a :class:`ParticleSet`, or a :class:`Particles` spec (sampled, and its
            ``transmission`` and ``phase`` used unless given here).
        transmission: amplitude transmission in [0, 1]; default 0 (opaque) for a ``ParticleSet``.
        phase: phase delay in radians; default 0.
        pupil_radius: if given, only particles that reach a pixel the pupil of this radius touches
            are drawn (the rest are hidden by the iris once the pupil is applied); the pupil itself
            is *not* applied.
        dtype: real dtype of the result, or a complex dtype. With a phase that is not a multiple of
            2π the result is complex (the complex counterpart of a real ``dtype``).
        device: where to draw; default CPU.

    Shape:
        Output ``(grid.size, grid.size)``.
    """
    if isinstance(particles, Particles):
        transmission = particles.transmission if transmission is None else transmission
        phase = particles.phase if phase is None else phase
        particles = sample_particles(particles)
    elif not isinstance(particles, ParticleSet):
        raise ParameterError(f"particles must be a Particles spec or a ParticleSet, got {type(particles).__name__}")
    tau = 0.0 if transmission is None else _real(transmission, "transmission")
    if not 0.0 <= tau <= 1.0:
        raise ParameterError(f"transmission must lie in [0, 1], got {tau!r}")
    phase = 0.0 if phase is None else _real(phase, "phase")
    if not math.isfinite(phase):
        raise ParameterError(f"phase must be finite, got {phase!r}")
    t = _complex_transmission(tau, phase)
    out_complex = _needs_complex(t)
    if dtype.is_complex:
        real_dtype = torch.float32 if dtype == torch.complex64 else torch.float64
        complex_dtype = dtype
    elif dtype.is_floating_point:
        real_dtype = dtype
        complex_dtype = torch.complex64 if dtype in (torch.float16, torch.bfloat16, torch.float32) else torch.complex128
    else:
        raise ParameterError(f"dtype must be a floating or complex dtype, got {dtype}")

    if pupil_radius is not None:
        particles = particles.touching(float(pupil_radius) + 2 * grid.spacing)
    particles = particles.inside_grid(grid).to(device)

    if out_complex:
        mask = _layered_mask(grid, particles, 1 - t)
        return mask.to(complex_dtype)
    # a negative real transmission (phase π) cannot be compounded through logs: draw it layer by layer
    mask = _real_mask(grid, particles, t.real) if t.real >= 0 else _layered_mask(grid, particles, 1 - t.real)
    return mask.to(complex_dtype if dtype.is_complex else real_dtype)


# --- drawing -------------------------------------------------------------------------------------
def _chunks(grid: Grid, particles: ParticleSet):
    """Groups for one draw_disks call each: by increasing radius, so that a group's stencils (as large as its
    largest disk) stay within twice its smallest one's area, and at most ``_MAX_STENCIL_ELEMENTS`` pixels."""
    k = len(particles)
    if k == 0:
        return []
    order = torch.argsort(particles.radii, stable=True)
    sides = (2 * (torch.ceil(particles.radii[order] / grid.spacing).to(torch.int64) + 1) + 1).tolist()
    groups, i = [], 0
    while i < k:
        j = i + 1
        while j < k and sides[j] ** 2 <= 2 * sides[i] ** 2 and (j - i + 1) * sides[j] ** 2 <= _MAX_STENCIL_ELEMENTS:
            j += 1
        idx = order[i:j]
        groups.append(ParticleSet(particles.centres[idx], particles.radii[idx]))
        i = j
    return groups


def _real_mask(grid: Grid, particles: ParticleSet, tau: float) -> torch.Tensor:
    """Product of ``1 − (1 − τ)·c_k`` over the particles, float64."""
    device = particles.centres.device
    # every group's logs into one buffer, one exp: no full-size temporaries per group (their pages,
    # faulted in afresh each time glibc returned them, were most of spectral_psf's system time)
    log_mask = torch.zeros(grid.size * grid.size, dtype=torch.float64, device=device)
    for chunk in _chunks(grid, particles):
        add_disk_logs(log_mask, grid, chunk.centres, chunk.radii, tau)
    return log_mask.exp_().reshape(grid.size, grid.size)


def _layered_mask(grid: Grid, particles: ParticleSet, w: complex | float) -> torch.Tensor:
    """Product of ``1 − w·c_k`` over the particles: complex128 for a complex ``w``, else float64.

    draw_disks compounds transmissions in [0, 1] only. The particles are split into layers in which no
    two stencils share a pixel; within a layer the opaque mask ``m`` is ``1 − c_k`` on particle
    ``k``'s pixels, so the layer's factor is exactly ``1 − w·(1 − m)``.
    """
    device = particles.centres.device
    dtype = torch.complex128 if isinstance(w, complex) else torch.float64
    n = grid.size
    mask = torch.ones(n, n, dtype=dtype, device=device)
    flat = mask.view(-1)
    for layer in _layers(grid, particles):
        # only the pixels a disk covers change (its factor elsewhere is exactly 1), and within a layer no
        # two disks cover the same pixel: each layer multiplies its covered pixels, not the whole plane
        for chunk in _chunks(grid, layer):
            index, logs = disk_logs(grid, chunk.centres, chunk.radii, 0.0)
            covered = logs != 0
            index, m = index[covered], logs[covered].exp().sub_(1.0)  # m − 1 of the opaque mask m
            if isinstance(w, complex):
                flat[index] *= torch.complex(m * w.real + 1.0, m * w.imag)
            else:
                flat[index] *= m.mul_(w).add_(1.0)
    return mask


def _layers(grid: Grid, particles: ParticleSet) -> list[ParticleSet]:
    """Partition the particles into layers in which no two disks touch a common pixel.

    Cells of side ``L >= 2·r_max + 2√2·Δ`` (a disk touches pixels whose centres lie within
    ``r + Δ/√2`` of its centre); two particles in cells of equal index parity (mod 2 in x and y) but
    different cells are at least ``L`` apart. Layer = (parity class, rank within the cell).
    """
    k = len(particles)
    if k == 0:
        return []
    cell = 2 * float(particles.radii.max()) + 2 * math.sqrt(2) * grid.spacing
    ij = torch.floor(particles.centres / cell).to(torch.int64)
    ij = ij - ij.min(dim=0).values
    ncol = int(ij[:, 0].max()) + 1
    cell_id = ij[:, 1] * ncol + ij[:, 0]
    order = torch.sort(cell_id, stable=True).indices
    sorted_id = cell_id[order]
    first = torch.searchsorted(sorted_id, sorted_id, right=False)
    rank = torch.empty_like(order)
    rank[order] = torch.arange(k, device=order.device) - first
    layer = (ij[:, 0] % 2) + 2 * (ij[:, 1] % 2) + 4 * rank
    return [particles.select(layer == i) for i in torch.unique(layer).tolist()]


# --- sampling helpers ----------------------------------------------------------------------------
def _radii_from_uniform(spec: Particles, u: torch.Tensor) -> torch.Tensor:
    a, b = spec.min_radius, spec.max_radius
    if spec.size == "uniform":
        r = a + (b - a) * u
    else:
        mu, s = math.log(spec.median_radius), spec.sigma
        pa, pb = _ndtr((math.log(a) - mu) / s), _ndtr((math.log(b) - mu) / s)
        z = torch.special.ndtri(pa + (pb - pa) * u)
        r = torch.exp(mu + s * z)
    r = torch.round(r / RADIUS_QUANTUM) * RADIUS_QUANTUM
    return r.clamp(a, b)


def _poisson_quantile(u: float, mean: float) -> int:
    """Smallest ``k`` with ``P(K <= k) >= u`` for ``K ~ Poisson(mean)`` (monotone in ``mean``)."""
    if mean <= 0:
        return 0
    if mean > 1e9:
        raise ParameterError(f"the particle density asks for about {mean:.3g} particles; at most 1e9 are supported")
    lam = torch.tensor(mean, dtype=torch.float64)

    def cdf(k: int) -> float:
        return float(torch.special.gammaincc(torch.tensor(k + 1.0, dtype=torch.float64), lam))

    lo, hi = -1, int(mean + 10 * math.sqrt(mean) + 20)
    while cdf(hi) < u:
        lo, hi = hi, 2 * hi
    while hi - lo > 1:  # invariant: cdf(lo) < u <= cdf(hi), with cdf(-1) = 0
        mid = (lo + hi) // 2
        if cdf(mid) >= u:
            hi = mid
        else:
            lo = mid
    return hi


def _complex_transmission(tau: float, phase: float) -> complex:
    if phase == 0.0:
        return complex(tau, 0.0)
    re, im = math.cos(phase), math.sin(phase)
    # a phase of π (or 2π, …) is a real transmission: keep the mask real, not complex with a 1e-16 part
    return complex(tau * re, 0.0 if abs(im) < 1e-15 else tau * im)


def _needs_complex(t: complex) -> bool:
    return t.imag != 0.0


def _ndtr(x: float) -> float:
    return 0.5 * math.erfc(-x / math.sqrt(2))


def _real(value, name: str) -> float:
    if not is_real(value):
        raise ParameterError(f"{name} must be a real number, got {value!r}")
    return float(value)


PREVIOUS_DEFAULT = Particles(area_fraction=0.005, median_radius=2e-6, sigma=0.5, min_radius=0.5e-6, max_radius=5e-6,
                             transmission=0.0, phase=0.0)
"""The default before the needle study: opaque dust, 0.5 % area, log-normal radii 0.5–5 µm (median 2 µm)."""
