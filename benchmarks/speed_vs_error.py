"""Speed against error for every propagation method and transform, beside Diffractio and prysm.

    python -m benchmarks.speed_vs_error                 # the default suite (< 15 min on 2 CPU cores)
    python -m benchmarks.speed_vs_error --quick         # smoke run, tiny sizes (seconds)
    python -m benchmarks.speed_vs_error --device cuda   # the same suite on a GPU (falls back to the CPU)

Run it from the repository root with torchglare's python, alone on the machine
(``flock /tmp/torchglare-bench.lock python -m benchmarks.speed_vs_error`` on a shared one).

What one run measures (the README's "Benchmarks" section shows the results):

* **Cases** (Sec. 6.1): n = 1.4, f = d = 20 mm, a plane wave through the pupil and a thin lens;
  λ = 360 nm with pupil radius 1, 3 and 4 mm, clear and with the default particles of
  :class:`torchglare.eye.Eye`; λ = 450, 550, 650 nm, clear. The retinal window is the paper's
  ±125 µm: M = 129 samples over W_out = 250 µm (Δ = 1.938 µm), plus M = 65 and 257 over the same
  window.
* **Configurations**: ``rs`` (FFT convolution; its output spacing is the pupil spacing, so the pupil
  grid is given the spacing Δ/k and the window is read off the lattice, exactly: k = 1, 2);
  ``ochoa`` and ``fresnel`` × ``czt`` (``algorithm="auto"``) and ``fft`` (zero-padded so its
  output spacing is ≤ Δ/os, then resampled; os = 1, 2, 4) on pupil grids of spacing
  dx = 8Δ, 4Δ, 2Δ, Δ that just hold the pupil; complex64 and complex128; the functional
  ``optics.psf`` (builds the pupil factor each call) and the ``optics.PSF`` module (pupil factor
  precomputed). The paper's plane (W = 8 mm, N = 2048) is run for the peer comparison.
* **Per row**: median wall time of repeated calls (after one warm-up call), the same time as a
  multiple of one complex64 ``torch.fft.fft2`` of an N×N grid timed in the same run (the
  machine-independent ratio), the peak memory of one call (Linux peak RSS reset through
  ``/proc/self/clear_refs``; ``torch.cuda.max_memory_allocated`` on a GPU), and the error
  against the reference: (a) max |I − I_ref| / max I_ref on the window, (b) the mean absolute
  difference of the Eq. 20 log-radial profiles (``torchglare.spectral.radial_profile``), in
  decades, out to 125 µm (also with each profile's maximum shifted to 0, as in the paper's Fig. 8).
* **References**: clear pupils — Eq. 1 by direct quadrature at every distinct pixel radius
  (``benchmarks/reference_cache.py``, cached under ``.cache/bench/``); pupils with particles —
  ``rs`` in complex128 with the pupil spacing Δ/2 (Eq. 19 holds), its lattice containing the window.
* **Peers** in the same run (``benchmarks/peers/``): Diffractio's ``Scalar_field_XY.CZT``
  (``grid_fix=True``: its output grid corrected) and prysm's ``focus_fixed_sampling`` (MDFT; CZT
  with its grid fix) at N = 2048, W = 8 mm, M = 129, the same pupil mask ``.npy`` as torchglare,
  their errors against the same reference; thread counts equal (1, and the default 2 for prysm
  against torch's 2).
* **Response and pipeline**: ``GlareResponse`` forward and forward+backward on a 1080p frame
  against a torch Reinhard tone map (``benchmarks/response_throughput.py``), and ``Glare`` end to
  end on a 1080p frame with a bright source (first call: plan + spectral PSF + convolution +
  response; then with the PSF held).

Writes ``speed_vs_error.{md,csv}`` and ``pareto.png`` to ``--out`` (default
``benchmarks/results``; ``--quick`` defaults to ``.cache/bench/quick``).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import json
import math
import os
import statistics
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from benchmarks import reference_cache
from torchglare import optics
from torchglare.eye import Eye
from torchglare.spectral import radial_profile

__all__ = ["Case", "Config", "pick_device", "pareto_front", "error_metrics", "run_suite", "main"]

ROOT = Path(__file__).resolve().parents[1]
F = 20e-3
N_EYE = 1.4
W_OUT = 250e-6
M0 = 129
PROFILE_REACH = 125e-6
PAPER_PLANE = (2048, 8e-3)  # the peers' grid: N samples over W metres (Sec. 6.1's 8 mm plane)
EQUAL_ERROR = 1.01  # "equal or lower error": within 1 % of the other's max error

CSV_COLUMNS = [
    "block", "case", "wavelength_nm", "radius_mm", "particles", "method", "transform", "api", "library",
    "algorithm", "dtype", "N", "W_mm", "dx_um", "fft_len", "fft_oversampling", "rs_k", "M", "W_out_um",
    "out_dx_um", "geometry", "threads", "device", "status", "repeats", "median_s", "min_s", "warm_median_s",
    "fft2_s", "time_over_fft2", "paired_over_fft2", "peak_MB", "max_err", "profile_err_dec",
    "profile_err_shifted_dec", "peak_ratio", "decay_at_reach_dec", "ref_decay_at_reach_dec", "peak_offset_px",
    "reference", "sampling", "note",
]


# ---------------------------------------------------------------------------------------------
# cases and configurations


@dataclasses.dataclass(frozen=True)
class Case:
    """One physical case: vacuum wavelength, pupil radius, particles (the Eye's defaults) or not."""

    wavelength: float
    radius: float
    particles: bool = False

    @property
    def name(self) -> str:
        return f"{self.wavelength * 1e9:.0f} nm, a = {self.radius * 1e3:g} mm, {'particles' if self.particles else 'clear'}"

    @property
    def eye(self) -> Eye:
        return Eye(self.radius) if self.particles else Eye(self.radius, particles=None)


@dataclasses.dataclass(frozen=True)
class Config:
    """One configuration: method, transform, api, dtype, pupil grid, window, and the knobs."""

    method: str
    transform: str
    dtype: str
    size: int
    width: float
    m: int = M0
    out_width: float = W_OUT
    api: str = "psf"  # "psf" (the function) or "PSF" (the module, pupil factor precomputed)
    fft_size: int | None = None
    oversampling: float | None = None
    rs_k: int | None = None
    geometry: str = "tight"  # "tight" (grid just holds the pupil) or "plane" (the paper's 8 mm plane)
    threads: int | None = None  # None: the suite's

    @property
    def grid(self) -> optics.Grid:
        return optics.Grid(self.size, self.width)

    @property
    def out(self) -> optics.Grid:
        return optics.Grid(self.m, self.out_width)


def tight_grid(radius: float, dx: float) -> tuple[int, float]:
    """The smallest fast-FFT grid of spacing ``dx`` that holds a pupil of ``radius`` (plus 2 samples a side)."""
    n = optics.next_fast_len(math.ceil(2 * radius / dx) + 4)
    return n, n * dx


def fft_len_for(size: int, dx: float, wavelength: float, out_dx: float, oversampling: float) -> int:
    """Zero-padded FFT length whose output spacing λ_m·z/(L·dx) is at most ``out_dx / oversampling``."""
    lam_m = wavelength / N_EYE
    return max(size, optics.next_fast_len(math.ceil(oversampling * lam_m * F / (out_dx * dx))))


def fourier_configs(case: Case, dxs, dtypes, *, methods=("ochoa", "fresnel"), transforms=("czt", "fft"),
                    oversampling=(2.0,), m=M0, out_width=W_OUT, api="psf") -> list[Config]:
    out = []
    for dtype in dtypes:
        for dx in dxs:
            n, w = tight_grid(case.radius, dx)
            for method in methods:
                for transform in transforms:
                    if transform == "czt":
                        out.append(Config(method, "czt", dtype, n, w, m, out_width, api=api))
                    else:
                        seen = set()
                        for os_ in oversampling:
                            L = fft_len_for(n, dx, case.wavelength, out_width / m, os_)
                            if L in seen:
                                continue  # the grid alone already oversamples this much
                            seen.add(L)
                            out.append(Config(method, "fft", dtype, n, w, m, out_width, api=api, fft_size=L,
                                              oversampling=os_))
    return out


def rs_configs(case: Case, ks, dtypes, *, m=M0, out_width=W_OUT, api="psf", max_size=7000) -> list[Config]:
    out = []
    for dtype in dtypes:
        for k in ks:
            n, w = tight_grid(case.radius, out_width / m / k)
            if n <= max_size:
                out.append(Config("rs", "fft", dtype, n, w, m, out_width, api=api, rs_k=k))
    return out


def plane_configs(dtypes, threads, *, apis=("psf", "PSF"), size=PAPER_PLANE[0], width=PAPER_PLANE[1], m=M0,
                  out_width=W_OUT, pairs=(("ochoa", "czt"), ("fresnel", "czt"), ("ochoa", "fft"), ("fresnel", "fft"))):
    out = []
    for t in threads:
        for dtype in dtypes:
            for method, transform in pairs:
                for api in apis:
                    if api == "PSF" and transform == "fft":
                        continue
                    out.append(Config(method, transform, dtype, size, width, m, out_width, api=api,
                                      geometry="plane", threads=t))
    return out


def _unique(configs: list[Config]) -> list[Config]:
    """Drop configurations that repeat an earlier one (e.g. an ``fft`` whose padded length is already the
    grid's, reached from two oversampling targets)."""
    seen, out = set(), []
    for c in configs:
        key = dataclasses.replace(c, oversampling=None)
        if key not in seen:
            seen.add(key)
            out.append(c)
    return out


def suite(quick: bool) -> list[dict[str, Any]]:
    """The blocks of the run: ``{"block", "case", "configs", "m", "out_width"}``; each block's configs share
    one reference (its case and window)."""
    D = W_OUT / M0
    c64, both = ("complex64",), ("complex64", "complex128")
    if quick:
        qm, qw = 17, 34e-6
        qd = qw / qm
        a = Case(360e-9, 0.75e-3)
        p = Case(360e-9, 0.75e-3, particles=True)
        blocks = [
            dict(block="paper", case=a, m=qm, out_width=qw,
                 configs=rs_configs(a, (1, 2), both, m=qm, out_width=qw)
                 + fourier_configs(a, (4 * qd, 2 * qd), both, m=qm, out_width=qw, oversampling=(1.0, 2.0))
                 + fourier_configs(a, (2 * qd,), c64, transforms=("czt",), m=qm, out_width=qw, api="PSF")),
            dict(block="particles", case=p, m=qm, out_width=qw,
                 configs=rs_configs(p, (1,), c64, m=qm, out_width=qw)
                 + fourier_configs(p, (2 * qd,), c64, m=qm, out_width=qw)),
            dict(block="peers", case=a, m=qm, out_width=qw,
                 configs=plane_configs(both, (1,), size=128, width=2e-3, m=qm, out_width=qw)),
        ]
        for b in blocks:
            b["configs"] = _unique(b["configs"])
        return blocks
    blocks = []
    for a in (1e-3, 3e-3, 4e-3):
        case = Case(360e-9, a)
        cfg = (rs_configs(case, (1, 2), c64)
               + rs_configs(case, (1, 2), ("complex128",), max_size=4400)
               + fourier_configs(case, (8 * D, 4 * D, 2 * D, D), c64)
               + fourier_configs(case, (8 * D, 4 * D, 2 * D, D), ("complex128",), transforms=("czt",))
               + fourier_configs(case, (2 * D,), ("complex128",), transforms=("fft",))
               + fourier_configs(case, (2 * D,), c64, transforms=("fft",), oversampling=(1.0, 4.0))
               + fourier_configs(case, (8 * D, 4 * D, 2 * D, D), c64, transforms=("czt",), api="PSF")
               + rs_configs(case, (1,), c64, api="PSF"))
        blocks.append(dict(block="paper", case=case, m=M0, out_width=W_OUT, configs=cfg))
    for a in (1e-3, 3e-3):
        case = Case(360e-9, a)
        for m in (65, 257):
            cfg = fourier_configs(case, (2 * D,), c64, m=m) + rs_configs(case, (1,), c64, m=m, max_size=4400)
            blocks.append(dict(block="window", case=case, m=m, out_width=W_OUT, configs=cfg))
    for a in (1e-3, 3e-3):
        case = Case(360e-9, a)
        blocks.append(dict(block="peers", case=case, m=M0, out_width=W_OUT,
                           configs=plane_configs(both, (1,), apis=("psf",))
                           + plane_configs(both, (1,), apis=("PSF",), pairs=(("ochoa", "czt"), ("fresnel", "czt")))
                           + plane_configs(c64, (2,), pairs=(("ochoa", "czt"),))))
    for lam in (450e-9, 550e-9, 650e-9):
        for a in (1e-3, 3e-3, 4e-3):
            case = Case(lam, a)
            blocks.append(dict(block="visible", case=case, m=M0, out_width=W_OUT,
                               configs=rs_configs(case, (1,), c64) + fourier_configs(case, (2 * D,), c64)))
    for a in (1e-3, 3e-3, 4e-3):
        case = Case(360e-9, a, particles=True)
        blocks.append(dict(block="particles", case=case, m=M0, out_width=W_OUT,
                           configs=rs_configs(case, (1,), c64)
                           + fourier_configs(case, (4 * D, 2 * D, D), c64, transforms=("czt",))
                           + fourier_configs(case, (2 * D,), c64, transforms=("fft",))))
    for b in blocks:
        b["configs"] = _unique(b["configs"])
    return blocks


# ---------------------------------------------------------------------------------------------
# device, timing, memory


def pick_device(requested: str, log=print) -> torch.device:
    """``torch.device(requested)``, or the CPU with a message when CUDA is asked for and absent."""
    if requested.startswith("cuda"):
        if not torch.cuda.is_available():
            log(f"--device {requested}: no CUDA device is available to this torch ({torch.__version__}, "
                f"CUDA build {torch.version.cuda or 'none'}); running the suite on the CPU instead.")
            return torch.device("cpu")
        return torch.device(requested)
    if requested != "cpu":
        raise ValueError(f"--device must be 'cpu' or 'cuda[:i]', got {requested!r}")
    return torch.device("cpu")


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _status_kb(key: str) -> int | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


@contextlib.contextmanager
def peak_memory(device: torch.device):
    """Yields a dict that holds ``peak_bytes`` after the block: the rise of the peak RSS (CPU, Linux) or of
    ``torch.cuda.max_memory_allocated`` (GPU) over the value before the block."""
    box: dict[str, Any] = {"peak_bytes": None}
    if device.type == "cuda":
        torch.cuda.synchronize(device)
        torch.cuda.reset_peak_memory_stats(device)
        base = torch.cuda.memory_allocated(device)
        yield box
        torch.cuda.synchronize(device)
        box["peak_bytes"] = torch.cuda.max_memory_allocated(device) - base
        return
    ok = True
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")  # resets VmHWM to the current RSS
    except OSError:
        ok = False
    base = _status_kb("VmRSS")
    yield box
    hwm = _status_kb("VmHWM")
    if ok and base is not None and hwm is not None:
        box["peak_bytes"] = max(0, hwm - base) * 1024


def time_it(fn, device: torch.device, *, repeats: int | None = None, budget_s: float = 1.5):
    """Warm-up call (its result returned), then timed calls; returns ``(result, times, peak_bytes)``.

    ``repeats`` defaults to what fits ``budget_s`` (at least 3, at most 7; 2 past 4 s a call). The peak
    memory is that of the first timed call.
    """
    _sync(device)
    t0 = time.perf_counter()
    result = fn()
    _sync(device)
    first = time.perf_counter() - t0
    if repeats is None:
        repeats = 2 if first > 4.0 else max(3, min(7, int(budget_s / max(first, 1e-4))))
    times = []
    peak = None
    for i in range(repeats):
        if i == 0:
            with peak_memory(device) as box:
                t = time.perf_counter()
                fn()
                _sync(device)
                times.append(time.perf_counter() - t)
            peak = box["peak_bytes"]
        else:
            t = time.perf_counter()
            fn()
            _sync(device)
            times.append(time.perf_counter() - t)
    return result, times, peak


class FFTUnit:
    """Median time of one complex64 ``torch.fft.fft2`` of N×N, measured once per (block, N, threads)."""

    def __init__(self, device: torch.device):
        self.device = device
        self.memo: dict[tuple, float] = {}

    def __call__(self, n: int, key=None) -> float:
        k = (key, n, torch.get_num_threads())
        if k not in self.memo:
            g = torch.Generator(device="cpu").manual_seed(n)
            x = torch.randn(n, n, dtype=torch.complex64, generator=g).to(self.device)
            _, times, _ = time_it(lambda: torch.fft.fft2(x), self.device, repeats=7 if n <= 4096 else 3)
            self.memo[k] = statistics.median(times)
            del x
        return self.memo[k]

    def paired(self, fn, n: int, repeats: int) -> float:
        """Median over ``repeats`` of (call time / unit time), the two timed back to back."""
        g = torch.Generator(device="cpu").manual_seed(n)
        x = torch.randn(n, n, dtype=torch.complex64, generator=g).to(self.device)
        ratios = []
        for _ in range(repeats):
            _sync(self.device)
            t = time.perf_counter()
            torch.fft.fft2(x)
            _sync(self.device)
            u = time.perf_counter() - t
            t = time.perf_counter()
            fn()
            _sync(self.device)
            ratios.append((time.perf_counter() - t) / u)
        return statistics.median(ratios)


@contextlib.contextmanager
def threads(n: int | None):
    old = torch.get_num_threads()
    if n is not None and n != old:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        if torch.get_num_threads() != old:
            torch.set_num_threads(old)


# ---------------------------------------------------------------------------------------------
# references and errors


def peak_offset(intensity: np.ndarray) -> tuple[float, float]:
    """Sub-sample position of the maximum relative to the axis sample ``M//2`` (x, y), in samples: a parabola
    through the logarithms of the maximum and its two neighbours along each axis."""
    i = np.asarray(intensity, dtype=np.float64)
    m = i.shape[-1]
    y0, x0 = np.unravel_index(int(np.argmax(i)), i.shape)

    def vertex(line, k):
        if k == 0 or k == len(line) - 1 or min(line[k - 1 : k + 2]) <= 0:
            return float(k)
        a, b, c = np.log(line[k - 1 : k + 2])
        den = a - 2 * b + c
        return float(k) if den == 0 else k + float(np.clip(0.5 * (a - c) / den, -1, 1))

    return vertex(i[y0, :], x0) - m // 2, vertex(i[:, x0], y0) - m // 2


def error_metrics(intensity: np.ndarray, reference: np.ndarray, spacing: float, reach: float = PROFILE_REACH) -> dict:
    """(a) max |I − I_ref| / max I_ref; (b) mean |f − f_ref| of the Eq. 20 profiles (decades) for r ≤ reach,
    as they are and with each profile's maximum shifted to 0 (the paper's Fig. 8)."""
    i = np.asarray(intensity, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if not np.all(np.isfinite(i)):
        return dict(max_err=math.inf, profile_err_dec=math.inf, profile_err_shifted_dec=math.inf, peak_ratio=math.inf,
                    decay_at_reach_dec=None, ref_decay_at_reach_dec=None, peak_offset_px=None)
    max_err = float(np.abs(i - ref).max() / ref.max())
    r, prof = radial_profile(torch.from_numpy(np.stack([i, ref])), spacing)
    keep = (r <= reach * (1 + 1e-9)).numpy()
    f, fr = prof[0].numpy()[keep], prof[1].numpy()[keep]
    px, py = peak_offset(i)
    rx, ry = peak_offset(ref)
    last = int(np.flatnonzero(keep)[-1])  # the annulus at the reach (125 µm)
    return dict(max_err=max_err, profile_err_dec=float(np.abs(f - fr).mean()),
                profile_err_shifted_dec=float(np.abs((f - f.max()) - (fr - fr.max())).mean()),
                peak_ratio=float(i.max() / ref.max()),
                decay_at_reach_dec=float(prof[0, last] - f.max()), ref_decay_at_reach_dec=float(prof[1, last] - fr.max()),
                peak_offset_px=f"{px - rx:+.2f},{py - ry:+.2f}")


class References:
    """The reference irradiance of each (case, window), from the on-disk cache or computed once."""

    def __init__(self, device: torch.device, log=print, particle_k: int = 2):
        self.device, self.log, self.particle_k = device, log, particle_k
        self.memo: dict[tuple, tuple[np.ndarray, dict]] = {}

    def __call__(self, case: Case, m: int, out_width: float) -> tuple[np.ndarray, dict]:
        key = (case, m, out_width)
        if key not in self.memo:
            self.memo[key] = self._particles(case, m, out_width) if case.particles else self._clear(case, m, out_width)
        return self.memo[key]

    def _clear(self, case, m, out_width):
        radii, _ = reference_cache.pixel_radii(m, out_width / m)
        t = time.perf_counter()
        with tqdm(total=len(radii), desc=f"quadrature {case.name}, M={m}", unit="radius", leave=False) as bar:
            ref, meta, hit = reference_cache.clear_pupil_reference(
                m, out_width / m, radius=case.radius, wavelength=case.wavelength, refractive_index=N_EYE,
                focal_length=F, progress=bar.update)
        meta = dict(meta, kind="quadrature", cached=hit, seconds=time.perf_counter() - t)
        meta["label"] = (f"Eq. 1 quadrature at {meta['radii']} radii (convergence {meta['convergence']:.1e}, "
                         f"vs tests' rs_quadrature {meta['vs_rs_quadrature']:.1e})")
        return ref, meta

    def _particles(self, case, m, out_width):
        k = self.particle_k
        n, w = tight_grid(case.radius, out_width / m / k)
        eye = case.eye
        params = dict(eye=eye.cache_key(), n=n, w=float.hex(w), m=m, out_width=float.hex(out_width), k=k,
                      wavelength=float.hex(case.wavelength), torch=torch.__version__.split("+")[0])
        t = time.perf_counter()

        def compute():
            self.log(f"[reference] rs, complex128, pupil grid {n}² of {w / n * 1e6:.3f} µm ({case.name}) ...")
            grid = optics.Grid(n, w)
            ap = eye.aperture(grid, dtype=torch.float64, device=self.device)
            fine = optics.Grid(k * (m - 1) + 1, (k * (m - 1) + 1) * out_width / m / k)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                i = optics.psf(ap, grid, wavelength=case.wavelength, out=fine, focal_length=F,
                               refractive_index=N_EYE, method="rs")
            i = i[::k, ::k].cpu().numpy()
            return {"intensity": i}, dict(n=n, width=w, k=k)

        arrays, meta, hit = reference_cache.cached("rs-particles", params, compute)
        meta = dict(meta, kind="rs", cached=hit, seconds=time.perf_counter() - t,
                    label=f"rs, complex128, pupil spacing Δ/{k} ({n}² samples)")
        return arrays["intensity"], meta


# ---------------------------------------------------------------------------------------------
# running configurations


class Apertures:
    """Pupil masks per (case, grid), float64 on the CPU, kept for one block."""

    def __init__(self):
        self.memo: dict[tuple, torch.Tensor] = {}

    def __call__(self, case: Case, size: int, width: float) -> torch.Tensor:
        key = (case, size, width)
        if key not in self.memo:
            self.memo[key] = case.eye.aperture(optics.Grid(size, width), dtype=torch.float64)
        return self.memo[key]

    def clear(self):
        self.memo.clear()


def _call(case: Case, cfg: Config, aperture: torch.Tensor, device: torch.device):
    """The function to time, and the post-processing of its result to the (M, M) window."""
    grid = cfg.grid
    real = torch.float32 if cfg.dtype == "complex64" else torch.float64
    ap = aperture.to(device=device, dtype=real)
    k = cfg.rs_k or 1
    out = cfg.out if cfg.method != "rs" else optics.Grid(k * (cfg.m - 1) + 1, (k * (cfg.m - 1) + 1) * grid.spacing)
    kw = dict(wavelength=case.wavelength, out=out, focal_length=F, refractive_index=N_EYE, method=cfg.method,
              transform=cfg.transform if cfg.method != "rs" else "czt")
    if cfg.method != "rs" and cfg.transform == "fft":
        kw["fft_size"] = cfg.fft_size
    if cfg.api == "psf":
        def fn():
            return optics.psf(ap, grid, **kw)
    else:
        mod = optics.PSF(grid, out, wavelength=case.wavelength, aperture=ap, focal_length=F, refractive_index=N_EYE,
                         method=cfg.method, transform=kw["transform"], fft_size=kw.get("fft_size"),
                         dtype=torch.complex64 if cfg.dtype == "complex64" else torch.complex128, device=device)

        def fn():
            return mod()

    def post(i: torch.Tensor) -> np.ndarray:
        return i[::k, ::k].detach().cpu().double().numpy() if k > 1 else i.detach().cpu().double().numpy()

    return fn, post


def _sampling_note(case: Case, cfg: Config) -> str:
    """``ok``, or the start of torchglare's sampling complaint for this configuration: Eq. 19 for ``rs``; the
    field of view and the Nyquist rate of the pupil-side phase (method path + thin lens) out to the pupil's
    edge for the Fourier methods (the checks ``optics.psf`` runs with ``check_sampling="warn"``)."""
    from torchglare.errors import UndersampledError
    from torchglare.optics.fresnel import fresnel_path
    from torchglare.optics.ochoa import ochoa_path

    k = cfg.rs_k or 1
    out = cfg.out if cfg.method != "rs" else optics.Grid(k * (cfg.m - 1) + 1, (k * (cfg.m - 1) + 1) * cfg.grid.spacing)
    path = None
    if cfg.method != "rs":
        own = ochoa_path if cfg.method == "ochoa" else fresnel_path
        path = lambda s: own(s, F) + optics.lens_path(s, F)  # noqa: E731
    try:
        optics.check_sampling(method=cfg.method, transform=cfg.transform, grid=cfg.grid, out=out,
                              wavelength_medium=case.wavelength / N_EYE, distance=F, refractive_index=N_EYE,
                              path=path, support_radius=case.radius, mode="raise")
    except UndersampledError as exc:
        return "undersampled: " + str(exc).split(";")[0][:160]
    return "ok"


def run_config(case: Case, cfg: Config, block: str, ref: np.ndarray, ref_meta: dict, apertures: Apertures,
               unit: FFTUnit, device: torch.device, suite_threads: int, paired: bool = False) -> dict[str, Any]:
    row = _base_row(block, case, cfg)
    row.update(library="torchglare", device=str(device), reference=ref_meta["label"])
    ap = apertures(case, cfg.size, cfg.width)
    row["sampling"] = _sampling_note(case, cfg)
    with threads(cfg.threads or suite_threads):
        row["threads"] = torch.get_num_threads() if device.type == "cpu" else None
        fn, post = _call(case, cfg, ap, device)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                result, times, peak = time_it(fn, device)
                if paired:
                    row["paired_over_fft2"] = unit.paired(fn, cfg.size, 5)
        except (RuntimeError, MemoryError) as exc:  # out of memory on a small device
            row.update(status="error", note=str(exc).splitlines()[0][:200])
            return row
        u = unit(cfg.size, key=(block, case))
    intensity = post(result)
    del result, fn
    row.update(status="ok", repeats=len(times), median_s=statistics.median(times), min_s=min(times), fft2_s=u,
               time_over_fft2=statistics.median(times) / u,
               peak_MB=None if peak is None else peak / 2**20)
    row.update(error_metrics(intensity, ref, cfg.out_width / cfg.m))
    return row


def _base_row(block: str, case: Case, cfg: Config) -> dict[str, Any]:
    dx = cfg.width / cfg.size
    fft_len = None
    if cfg.method == "rs":
        k = cfg.rs_k or 1
        fft_len = optics.next_fast_len(cfg.size + k * (cfg.m - 1))
    elif cfg.transform == "fft":
        fft_len = cfg.fft_size or cfg.size
    algorithm = None
    if cfg.method != "rs" and cfg.transform == "czt":
        algorithm = optics.zoom_dft_algorithm(cfg.size, cfg.m)
    return {c: None for c in CSV_COLUMNS} | dict(
        block=block, case=case.name, wavelength_nm=case.wavelength * 1e9, radius_mm=case.radius * 1e3,
        particles=case.particles, method=cfg.method, transform="conv" if cfg.method == "rs" else cfg.transform,
        api=cfg.api, algorithm=algorithm, dtype=cfg.dtype, N=cfg.size, W_mm=cfg.width * 1e3, dx_um=dx * 1e6,
        fft_len=fft_len, fft_oversampling=cfg.oversampling, rs_k=cfg.rs_k, M=cfg.m, W_out_um=cfg.out_width * 1e6,
        out_dx_um=cfg.out_width / cfg.m * 1e6, geometry=cfg.geometry)


# ---------------------------------------------------------------------------------------------
# peers


PEER_RUNS = [  # (peer, method, dtype, threads, grid_fix, repeats, where): "plane" = N 2048 over 8 mm,
    # "tight" = our ladder's dx = 2Δ grid that just holds the pupil; "plane-1mm": the plane, a = 1 mm only
    ("diffractio", "czt", "complex128", 1, True, 3, "plane"),
    ("diffractio", "czt", "complex128", 1, False, 3, "plane-1mm"),
    ("prysm", "mdft", "complex64", 1, False, 5, "plane"),
    ("prysm", "mdft", "complex128", 1, False, 5, "plane"),
    ("prysm", "mdft", "complex64", 2, False, 5, "plane"),
    ("prysm", "czt", "complex64", 1, True, 5, "plane"),
    ("prysm", "czt", "complex64", 1, False, 5, "plane-1mm"),
    ("diffractio", "czt", "complex128", 1, True, 3, "tight"),
    ("prysm", "mdft", "complex64", 1, False, 5, "tight"),
]


def peers_ready() -> bool:
    from benchmarks.peers import envs

    for peer in envs.PEERS:
        marker = envs.venv_dir(peer) / "torchglare-peer.json"
        if not (marker.exists() and envs.venv_python(peer).exists()):
            return False
    return True


def run_peers(case: Case, grids: dict[str, tuple[int, float]], m: int, out_width: float, ref: np.ndarray,
              ref_meta: dict, unit: FFTUnit, work: Path, quick: bool, log=print) -> list[dict[str, Any]]:
    """The peer runs on the case (clear pupil; the same mask ``.npy`` torchglare's rows use), with their errors.

    ``grids`` maps ``"plane"`` and ``"tight"`` to ``(N, W)``.
    """
    from benchmarks.peers import protocol
    from benchmarks.peers.runner import run_peer

    rows = []
    for peer, method, dtype, nthreads, fix, repeats, where in PEER_RUNS:
        if where == "plane-1mm" and abs(case.radius - 1e-3) > 1e-12 and not quick:
            continue
        size, width = grids["tight" if where == "tight" else "plane"]
        mask_path = work / f"mask_{size}_{width:g}_{case.radius:g}.npy"
        if not mask_path.exists():
            mask = optics.circular_aperture(optics.Grid(size, width), case.radius, dtype=torch.float64).numpy()
            np.save(mask_path, mask)
        name = f"{peer}-{method}{'-gridfix' if fix else ''}-t{nthreads}_{dtype}_a{case.radius * 1e3:g}mm_N{size}"
        req = protocol.make_request(peer=peer, method=method, wavelength=case.wavelength, refractive_index=N_EYE,
                                    focal_length=F, size=size, width=width, out_size=m, out_width=out_width,
                                    pupil_mask=mask_path, dtype=dtype, repeats=1 if quick else repeats,
                                    grid_fix=fix, threads=nthreads, output=work / name)
        intensity, resp = run_peer(req, timeout_s=600)
        row = {c: None for c in CSV_COLUMNS} | dict(
            block="peers", case=case.name, wavelength_nm=case.wavelength * 1e9, radius_mm=case.radius * 1e3,
            particles=False, method=method, transform=method, api="focus_fixed_sampling" if peer == "prysm"
            else "Scalar_field_XY.CZT", library=peer + (" (grid fix)" if fix else ""), dtype=dtype, N=size,
            W_mm=width * 1e3, dx_um=width / size * 1e6, M=m, W_out_um=out_width * 1e6, out_dx_um=out_width / m * 1e6,
            geometry="tight" if where == "tight" else "plane", threads=nthreads, device="cpu", status=resp["status"],
            reference=ref_meta["label"], sampling="—", note=(resp.get("message") or "")[:200])
        if resp["status"] == "ok":
            with threads(nthreads):
                u = unit(size, key=("peers", case))
            med = resp["median_s"]
            row.update(repeats=len(resp["times_s"]), median_s=med, min_s=min(resp["times_s"]),
                       warm_median_s=resp.get("median_warm_s"), fft2_s=u, time_over_fft2=med / u,
                       peak_MB=max(v for v in (resp.get("peak_rss_bytes"), resp.get("peak_traced_bytes"), 0)
                                   if v is not None) / 2**20)
            row["note"] = ("paired × scipy.fft2 (in its venv) %.2f" % resp["paired"]["median_ratio"]
                           if resp.get("paired") else "")
            row.update(error_metrics(intensity, ref, out_width / m))
        log(f"  {row['library']:22s} {method:5s} {dtype:10s} t{nthreads} N={size}: {row['status']}"
            + (f" {row['median_s']:.3f} s, max err {row['max_err']:.2e}, peak at {row['peak_offset_px']} px"
               if row["status"] == "ok" else f" {row['note']}"))
        rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------
# response and pipeline


def run_response(quick: bool, device: torch.device) -> list[dict[str, Any]]:
    """``GlareResponse`` forward and forward+backward against Reinhard, eager, on a 1080p frame (quick: 64×96)."""
    from benchmarks import response_throughput as rt

    h, w = (64, 96) if quick else (1080, 1920)
    image32 = rt.hdr_frame(1, h, w).float().to(device)
    rows = rt.make_candidates(image32, image32.double(), compile_=False)
    reps = 2 if quick else 7
    if device.type == "cuda":
        def clock():
            torch.cuda.synchronize(device)
            return time.perf_counter()
    else:
        clock = time.perf_counter
    times = rt.run(rows, reps, 1, clock)
    base = {ps: statistics.median(t) for (_, n, ps, _, _), t in zip(rows, times) if n == "Reinhard"}
    out = []
    for (_, name, ps, _, err), t in zip(rows, times, strict=True):
        med = statistics.median(t)
        out.append(dict(operation=name, pass_=ps, frame=f"1×3×{h}×{w} float32", median_ms=med * 1e3,
                        min_ms=min(t) * 1e3, mpix_per_s=h * w / 1e6 / med, over_reinhard=med / base[ps],
                        rel_err_vs_float64=err, threads=torch.get_num_threads(), device=str(device)))
    return out


def run_pipeline(quick: bool, device: torch.device, log=print) -> list[dict[str, Any]]:
    """``Glare`` on a 1080p night frame with one bright source: the first call (plan, spectral PSF, convolution,
    response) with an empty private PSF cache, then calls with the PSF held; error against the float64 run of
    the same pipeline with the same PSF (numerical precision, not physics)."""
    from torchglare.pipeline import Glare

    h, w = (72, 128) if quick else (1080, 1920)
    g = torch.Generator().manual_seed(0)
    img = 0.5 + torch.rand(1, 3, h, w, generator=g)  # a dim night scene, 0.5–1.5 cd/m²
    s = max(2, h // 54)
    img[..., h // 2 - s : h // 2 + s, w // 2 - s : w // 2 + s] = 1e5  # a street-lamp-like source
    img = img.to(device)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-glare-") as cache:
        kw = dict(cache=cache, progress=False)
        if quick:
            kw.update(max_wavelengths=3, max_window=33, max_pupil_size=512)
        mod = Glare(math.radians(60), **kw).to(device)
        plan = mod.plan(img)
        _sync(device)
        with peak_memory(device) as box:
            t = time.perf_counter()
            out, info = mod.forward_info(img)
            _sync(device)
            cold = time.perf_counter() - t
        stages = dict(info.timings)
        _, times, peak = time_it(lambda: mod.forward_info(img), device, repeats=2 if quick else 5)
        warm_stages = dict(mod.forward_info(img)[1].timings)
        ref = mod(img.double(), psf=info.psf, threshold=info.threshold)
        err = float((out.double() - ref).abs().max() / ref.abs().max().clamp_min(1e-30))
    desc = (f"window {plan.out.size}² px of {plan.pixel_pitch * 1e6:.2f} µm, supersample {plan.supersample}, pupil "
            f"{plan.grid.size}² of {plan.grid.spacing * 1e6:.2f} µm, {plan.wavelength_count} wavelengths, "
            f"{', '.join(plan.photoreceptors)}; pupil radius {plan.eye.pupil_radius * 1e3:.2f} mm")
    if quick:
        desc += " (capped: max_wavelengths=3, max_window=33, max_pupil_size=512)"
    common = dict(frame=f"1×3×{h}×{w} float32", plan=desc, threads=torch.get_num_threads(), device=str(device),
                  rel_err_vs_float64=err)
    rows.append(dict(common, call="first call (plan + spectral PSF + convolution + response)", median_s=cold,
                     stages=json.dumps({k: round(v, 4) for k, v in stages.items()}),
                     peak_MB=None if box["peak_bytes"] is None else box["peak_bytes"] / 2**20))
    rows.append(dict(common, call="later calls (PSF held by the module)", median_s=statistics.median(times),
                     stages=json.dumps({k: round(v, 4) for k, v in warm_stages.items()}),
                     peak_MB=None if peak is None else peak / 2**20))
    log(f"  Glare {h}×{w}: first call {cold:.2f} s, then {statistics.median(times):.3f} s; {desc}")
    return rows


# ---------------------------------------------------------------------------------------------
# analysis


def pareto_front(rows: list[dict[str, Any]], *, time_key: str = "median_s", err_key: str = "max_err") -> list[dict]:
    """The rows no other row beats in both time and error: sorted by time, each with a lower error than
    every faster one (the fastest configuration at each error level)."""
    ok = [r for r in rows if r.get("status") == "ok" and r.get(time_key) is not None and r.get(err_key) is not None
          and math.isfinite(r[err_key])]
    ok.sort(key=lambda r: (r[time_key], r[err_key]))
    front, best = [], math.inf
    for r in ok:
        if r[err_key] < best:
            front.append(r)
            best = r[err_key]
    return front


def label(r: dict) -> str:
    if r.get("library") not in (None, "torchglare"):
        return f"{r['library']} {r['method']} {r['dtype']} t{r['threads']} ({r['geometry']} N={r['N']})"
    parts = [r["method"], r["transform"]]
    if r["method"] == "rs":
        parts.append(f"k={r['rs_k']}")
    elif r["transform"] == "czt" and r.get("algorithm"):
        parts.append(r["algorithm"])
    elif r["transform"] == "fft":
        parts.append(f"L={r['fft_len']}")
    parts += [r["dtype"], f"N={r['N']}", f"dx={r['dx_um']:.3g}µm"]
    if r["api"] == "PSF":
        parts.append("PSF module")
    if r.get("geometry") == "plane":
        parts.append(f"W={r['W_mm']:g}mm")
    if r.get("threads") not in (None, 1):
        parts.append(f"t{r['threads']}")
    return " ".join(parts)


def _fastest(rows, **match):
    cand = [r for r in rows if r.get("status") == "ok" and all(r.get(k) == v for k, v in match.items())]
    return min(cand, key=lambda r: r["median_s"]) if cand else None


def _fastest_below(rows, err: float, **match):
    cand = [r for r in rows if r.get("status") == "ok" and r.get("max_err") is not None and r["max_err"] <= err
            and all(r.get(k) == v for k, v in match.items())]
    return min(cand, key=lambda r: r["median_s"]) if cand else None


def _most_accurate(rows, **match):
    cand = [r for r in rows if r.get("status") == "ok" and all(r.get(k) == v for k, v in match.items())]
    return min(cand, key=lambda r: r["max_err"]) if cand else None


def _e(v, spec=".2e"):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def _ms(v):
    return "—" if v is None else (f"{v * 1e3:.1f}" if v < 10 else f"{v * 1e3:.0f}")


# ---------------------------------------------------------------------------------------------
# report


def write_report(out_dir: Path, rows, response_rows, pipeline_rows, refs_meta, env, quick, profile_text) -> str:
    """Write ``speed_vs_error.{md,csv,json}``, the response/pipeline CSVs and ``pareto.png``; returns the Markdown.

    The JSON holds everything the report is made of (``--report-from`` rebuilds the report from it)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    state = dict(rows=rows, response_rows=response_rows, pipeline_rows=pipeline_rows,
                 refs_meta=[[list(k), v] for k, v in refs_meta.items()], env=env, quick=quick, profile_text=profile_text)
    (out_dir / "speed_vs_error.json").write_text(json.dumps(state, separators=(",", ":"), default=str) + "\n")
    with open(out_dir / "speed_vs_error.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    for name, rr in (("speed_vs_error_response.csv", response_rows), ("speed_vs_error_pipeline.csv", pipeline_rows)):
        if rr:
            with open(out_dir / name, "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rr[0]))
                w.writeheader()
                w.writerows(rr)
    md = _markdown(rows, response_rows, pipeline_rows, refs_meta, env, quick, profile_text)
    (out_dir / "speed_vs_error.md").write_text(md)
    _plot(rows, out_dir / "pareto.png", env)
    return md


def _row_cells(r):
    return [label(r), r["N"], _e(r["W_mm"], ".3g"), r["M"], _ms(r["median_s"]), _e(r["time_over_fft2"], ".2f"),
            _e(r["peak_MB"], ".0f"), _e(r["max_err"]), _e(r["profile_err_dec"], ".3f"),
            _e(r["profile_err_shifted_dec"], ".3f"), r.get("peak_offset_px") or "—",
            r["sampling"] if r["sampling"] in ("ok", "—") else "under"]


_ROW_HEAD = ("| configuration | N | W mm | M | median ms | × fft2(N) | peak MB | max err / peak | profile err dec | "
             "shifted dec | peak offset px | sampling |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|")


def _table(rs):
    lines = [_ROW_HEAD]
    for r in rs:
        if r.get("status") != "ok":
            lines.append(f"| {label(r)} | {r['N']} | | {r['M']} | {r['status']}: {r.get('note') or ''} | | | | | | | |")
            continue
        lines.append("| " + " | ".join(str(c) for c in _row_cells(r)) + " |")
    return "\n".join(lines)


def _claims(rows):
    """The paper's Sec. 6.3 / 6.7 claims checked against this run (clear pupils, 360 nm, M = 129)."""
    out = ["## The paper's claims, measured", ""]
    lines = ["| claim (paper) | a | measured |", "|---|---|---|"]
    for a in sorted({r["radius_mm"] for r in rows if r["block"] == "paper"}):
        sel = [r for r in rows if r["block"] == "paper" and r["radius_mm"] == a and r["api"] == "psf"]
        if not sel:
            continue
        best = {m: _most_accurate(sel, method=m, transform="czt") for m in ("ochoa", "fresnel")}
        best["rs"] = _most_accurate(sel, method="rs")
        if not all(best.values()):
            continue
        f_ = best["fresnel"]
        lines.append(
            f"| Fresnel underestimates the pattern's extent at large pupils (Sec. 6.3, 6.5) | {a:g} mm | Fresnel's peak "
            f"{f_['peak_ratio']:.3g}× the reference's; Eq. 20 profile 125 µm from the centre, relative to its maximum: "
            f"fresnel {f_['decay_at_reach_dec']:.2f}, ochoa {best['ochoa']['decay_at_reach_dec']:.2f}, reference "
            f"{f_['ref_decay_at_reach_dec']:.2f} decades |")
        lines.append(
            f"| Ochoa close to RS, Fresnel not at 3 mm (Sec. 6.3) | {a:g} mm | max err / peak vs Eq. 1: rs "
            f"{_e(best['rs']['max_err'])} (k={best['rs']['rs_k']}), ochoa {_e(best['ochoa']['max_err'])}, fresnel "
            f"{_e(best['fresnel']['max_err'])}; Eq. 20 profile: rs {_e(best['rs']['profile_err_dec'], '.3f')}, ochoa "
            f"{_e(best['ochoa']['profile_err_dec'], '.3f')}, fresnel {_e(best['fresnel']['profile_err_dec'], '.3f')} "
            f"decades (shifted: {_e(best['fresnel']['profile_err_shifted_dec'], '.3f')}) |")
        for dt in ("complex64",):
            rs1 = [r for r in sel if r["method"] == "rs" and r["rs_k"] == 1 and r["dtype"] == dt]
            if not rs1:
                continue
            rs1 = rs1[0]
            same = {m: [r for r in sel if r["method"] == m and r["transform"] == "czt" and r["dtype"] == dt
                        and abs(r["dx_um"] - rs1["dx_um"]) < 1e-6] for m in ("ochoa", "fresnel")}
            if all(same.values()):
                o, f_ = same["ochoa"][0], same["fresnel"][0]
                lines.append(
                    f"| Ochoa ≈ 6× and Fresnel ≈ 3× faster than RS (Sec. 6.7) | {a:g} mm | same pupil grid "
                    f"(N = {rs1['N']}, dx = Δ), {dt}: t_rs / t_ochoa = {rs1['median_s'] / o['median_s']:.2f}, "
                    f"t_rs / t_fresnel = {rs1['median_s'] / f_['median_s']:.2f} (rs {_ms(rs1['median_s'])} ms, FFT "
                    f"length {rs1['fft_len']}; ochoa czt {_ms(o['median_s'])} ms; fresnel czt {_ms(f_['median_s'])} ms) |")
            mods = {m: [r for r in rows if r["block"] == "paper" and r["radius_mm"] == a and r["api"] == "PSF"
                        and r["method"] == m and r["dtype"] == dt and abs(r["dx_um"] - rs1["dx_um"]) < 1e-6]
                    for m in ("rs", "ochoa", "fresnel")}
            if all(mods.values()):
                rm, om, fm = mods["rs"][0], mods["ochoa"][0], mods["fresnel"][0]
                lines.append(
                    f"| (the same, `PSF` modules: factors precomputed) | {a:g} mm | t_rs / t_ochoa = "
                    f"{rm['median_s'] / om['median_s']:.2f}, t_rs / t_fresnel = {rm['median_s'] / fm['median_s']:.2f} "
                    f"(rs {_ms(rm['median_s'])} ms, ochoa {_ms(om['median_s'])} ms, fresnel {_ms(fm['median_s'])} ms) |")
        level = 1e-2
        fo, ff, fr = (_fastest_below(sel, level, method=m) for m in ("ochoa", "fresnel", "rs"))
        parts = []
        for name, r in (("rs", fr), ("ochoa", fo), ("fresnel", ff)):
            parts.append(f"{name} {_ms(r['median_s'])} ms ({label(r)})" if r else f"{name}: none reaches it")
        lines.append(f"| (at equal accuracy: fastest row with max err ≤ {level:g}) | {a:g} mm | " + "; ".join(parts)
                     + (f"; t_rs / t_ochoa = {fr['median_s'] / fo['median_s']:.2f}" if fr and fo else "") + " |")
    for a in sorted({r["radius_mm"] for r in rows if r["block"] == "particles"}):
        sel = [r for r in rows if r["block"] == "particles" and r["radius_mm"] == a and r.get("status") == "ok"]
        o = _most_accurate(sel, method="ochoa")
        fr = _most_accurate(sel, method="fresnel")
        if o and fr:
            lines.append(
                f"| Fig. 8: the pattern with particles falls ≈ 5 decades by 125 µm | {a:g} mm, particles | reference "
                f"{o['ref_decay_at_reach_dec']:.2f}, ochoa {o['decay_at_reach_dec']:.2f}, fresnel "
                f"{fr['decay_at_reach_dec']:.2f} decades (Eq. 20 of the irradiance at "
                f"{o['wavelength_nm']:.0f} nm, one-pixel annuli; the paper's curve is of the spectral luminance); "
                f"max err: ochoa {_e(o['max_err'])}, fresnel {_e(fr['max_err'])} |")
    out += lines
    out += ["",
            "Our `rs` is not the paper's: it evaluates the convolution only on the window (FFT length "
            "N + k(M − 1), N just holding the pupil at the window's spacing Δ/k), where the paper's RS convolves the "
            "whole 8 mm plane at the Eq. 19 spacing (N = 11555 → 16384, FFTs of 2N for a linear convolution). "
            "Our RS therefore costs a few FFTs of about the pupil's size, the same order as one zoom DFT of "
            "the same grid, so the paper's 6×/3× (measured against its full-plane RS) cannot be expected "
            "here; the ratios above are ours at the same pupil grid and at equal accuracy.", ""]
    return out


def _same_grid(r, p) -> bool:
    return r["N"] == p["N"] and abs(r["W_mm"] - p["W_mm"]) < 1e-9 and r["M"] == p["M"]


def _ours(rows, case, **match):
    return [r for r in rows if r["case"] == case and r.get("library") == "torchglare" and r.get("status") == "ok"
            and r["block"] in ("paper", "peers") and all(r.get(k) == v for k, v in match.items())]


def _ratio(peer_s, ours_s):
    return f"{peer_s / ours_s:.1f}×" if peer_s and ours_s else "—"


def _peer_section(rows):
    out = ["## Peers: torchglare against Diffractio and prysm (same run, same case, same window)", ""]
    peer_rows = [r for r in rows if r["block"] == "peers"]
    if not any(r.get("library") not in (None, "torchglare") for r in peer_rows):
        return out + ["(peers not run: `--peers off`, or their venvs are missing — `python -m benchmarks.peers.envs`)",
                      ""]
    for case in dict.fromkeys(r["case"] for r in peer_rows):
        sel = [r for r in peer_rows if r["case"] == case]
        m = sel[0]["M"]
        peers = [r for r in sel if r.get("library") not in (None, "torchglare")]
        tight = [r for r in rows if r["case"] == case and r["M"] == m and r["block"] == "paper"
                 and any(_same_grid(r, p) for p in peers if p["geometry"] == "tight")]
        geo = {p["geometry"]: p for p in peers}
        where = "; ".join(f"{g}: N = {p['N']} over W = {p['W_mm']:.4g} mm, dx = {p['dx_um']:.4g} µm"
                          for g, p in geo.items())
        out += [f"### {case}, M = {m}, W_out = {sel[0]['W_out_um']:g} µm", "",
                f"The rows of this comparison ({where}; *tight* is our ladder's grid of spacing 2Δ that just holds the "
                "pupil):", "", _table(sel + tight), ""]
        lines = ["| peer (threads, grid) | its time ms (warm) | its max err | its peak offset px | ours `optics.psf`, "
                 "same grid | ratio | ours `PSF` module, same grid | ratio (vs warm) | ours, fastest at ≤ its error "
                 "(+1 %), any grid | ratio | ours, fastest Ochoa at ≤ its error (+1 %) | ratio |",
                 "|---|---:|---:|---|---|---:|---|---:|---|---:|---|---:|"]
        for p in [r for r in peers if r.get("status") == "ok"]:
            t = p["threads"]
            cells = [f"{p['library']} {p['method']} {p['dtype']}, t{t}, {p['geometry']} N={p['N']}",
                     _ms(p["median_s"]) + (f" ({_ms(p['warm_median_s'])})" if p.get("warm_median_s") else ""),
                     _e(p["max_err"]), p.get("peak_offset_px") or "—"]
            for api in ("psf", "PSF"):
                cand = [r for r in _ours(rows, case, method="ochoa", transform="czt", api=api, dtype="complex64",
                                         threads=t) if _same_grid(r, p)]
                if cand:
                    o = cand[0]
                    warm = f" ({_ratio(p.get('warm_median_s'), o['median_s'])})" if api == "PSF" and p.get("warm_median_s") else ""
                    cells += [f"{_ms(o['median_s'])} ms, err {_e(o['max_err'])}", _ratio(p["median_s"], o["median_s"]) + warm]
                else:
                    cells += ["—", "—"]
            for extra in ({}, {"method": "ochoa"}):
                cand = [r for r in _ours(rows, case, threads=t, M=m, **extra) if r["max_err"] <= p["max_err"] * EQUAL_ERROR]
                best = min(cand, key=lambda r: r["median_s"]) if cand else None
                cells += (["none at ≤ its error", "—"] if best is None else
                          [f"{label(best)}: {_ms(best['median_s'])} ms, err {_e(best['max_err'])}",
                           _ratio(p["median_s"], best["median_s"])])
            lines.append("| " + " | ".join(cells) + " |")
        out += lines + [""]
        for p in [r for r in peers if r.get("status") == "ok" and r["threads"] == 1 and r["dtype"] in ("complex64", "complex128")
                  and (r["library"] == "diffractio (grid fix)" or (r["library"] == "prysm" and r["method"] == "mdft"
                                                                  and r["dtype"] == "complex64"))]:
            bits = []
            for api in ("psf", "PSF"):
                cand = [r for r in _ours(rows, case, method="ochoa", transform="czt", api=api, dtype="complex64", threads=1)
                        if _same_grid(r, p)]
                if cand:
                    bits.append(f"`{'optics.psf' if api == 'psf' else 'PSF'}` {_ms(cand[0]['median_s'])} ms → "
                                f"**{p['median_s'] / cand[0]['median_s']:.1f}×**"
                                + (f" (vs its warm call {p['warm_median_s'] / cand[0]['median_s']:.1f}×)"
                                   if api == "PSF" and p.get("warm_median_s") else ""))
            goal = "goal ≥ 30×" if p["library"].startswith("diffractio") else "goal ≥ 1×"
            out.append(f"* {p['library']} {p['method']} ({p['geometry']} grid N = {p['N']}, 1 thread, "
                       f"{_ms(p['median_s'])} ms, err {_e(p['max_err'])}) against Ochoa + CZT complex64 on the same grid "
                       f"(err {_e(cand[0]['max_err']) if cand else '—'}): " + "; ".join(bits) + f" ({goal}).")
        out.append("")
    out += ["Peer times: median of the peer's own repeated calls in its worker process (prysm: its basis caches "
            "cleared before each call; in brackets its *warm* calls, caches kept — the counterpart of our `PSF` "
            "module, whose pupil factor is precomputed); errors against the same reference as ours, on the same "
            "window; peak offset: sub-sample position of the maximum relative to the reference's (a grid check). "
            "Diffractio in complex128 only (it has no complex64 path); `(grid fix)`: its output grid corrected "
            "(FINDINGS.md §2), the rows without show what a user gets. `t1`/`t2`: BLAS/torch threads. Ratios: "
            "peer time / our time, both measured in this run.", ""]
    return out


def _markdown(rows, response_rows, pipeline_rows, refs_meta, env, quick, profile_text) -> str:
    L = ["# Speed against error: propagation methods, transforms, peers", ""]
    L += [f"Written by `python -m benchmarks.speed_vs_error{' --quick' if quick else ''}` on {env['cpu']} "
          f"({env['cores']} cores), torch {env['torch']}, device {env['device']}"
          f"{' (requested ' + env['requested'] + ')' if env['requested'] != env['device'] else ''}, "
          f"{env['threads']} torch thread(s) unless a row says otherwise; load average {env['load_start']} at the start, "
          f"{env['load_end']} at the end; the run took {env['wall_s'] / 60:.1f} min "
          f"({env['reference_s']:.0f} s of it computing references not yet cached).", ""]
    L += ["Times: median wall time of repeated calls after a warm-up call; `× fft2(N)`: over one complex64 "
          "`torch.fft.fft2` of N×N timed in the same run and thread count (machine-independent). Peak MB: rise of the "
          "process's peak RSS during one call. Errors against the reference of each case: max |I − I_ref| / max I_ref "
          "on the window, and the mean |Δ| of the Eq. 20 log-radial profiles out to 125 µm in decades (as is, and "
          "`shifted`: each profile's maximum moved to 0 as in Fig. 8). `sampling`: `under` where torchglare's sampling "
          "check (Eq. 19 for rs; field of view and pupil-phase Nyquist for Fourier methods) would warn. "
          "Δ = 250/129 µm is the window's pixel; dx the pupil spacing; `k`: rs at pupil spacing Δ/k; `L`: the "
          "zero-padded FFT length of the `fft` transform (output spacing ≤ Δ/os, then bicubic resampling).", ""]
    L += ["### References", "", "| case | M | reference | computed in |", "|---|---:|---|---|"]
    for (case, m), meta in refs_meta.items():
        took = "cache" if meta["cached"] else f"{meta['seconds']:.0f} s"
        L.append(f"| {case} | {m} | {meta['label']} | {took} |")
    L.append("")
    L += _claims(rows)
    L += _peer_section(rows)
    # issue 2 table
    L += ["## The four (method, transform) pairs and rs at 1 mm and 3 mm (360 nm, clear, M = 129)", ""]
    sel = [r for r in rows if r["block"] in ("paper", "peers") and r.get("library") == "torchglare" and r["api"] == "psf"
           and (r["radius_mm"] in (1.0, 3.0) or quick) and r["threads"] in (None, env["threads"])
           and (r["geometry"] == "plane" or r["method"] == "rs" or abs(r["dx_um"] - 2 * r["out_dx_um"]) < 1e-6)]
    sel.sort(key=lambda r: (r["radius_mm"], r["geometry"] != "plane", r["method"], r["transform"], r["dtype"]))
    L += [_table(sel), ""]
    # pareto fronts
    L += ["## Pareto fronts (fastest configuration at each error level, max err / peak)", ""]
    for (block, case, m) in dict.fromkeys((r["block"], r["case"], r["M"]) for r in rows):
        if block == "peers":
            continue
        grp = [r for r in rows if r["case"] == case and r["M"] == m and r["block"] in (block, "peers")]
        front = pareto_front(grp)
        L += [f"### {case}, M = {m} ({block})", "", _table(front), ""]
    # response and pipeline
    if response_rows:
        L += ["## Response stage: GlareResponse against Reinhard (eager, same run)", "",
              "| operation | pass | frame | median ms | min ms | Mpix/s | × Reinhard | rel. err vs float64 |",
              "|---|---|---|---:|---:|---:|---:|---:|"]
        for r in response_rows:
            L.append(f"| {r['operation']} | {r['pass_']} | {r['frame']} | {r['median_ms']:.1f} | {r['min_ms']:.1f} | "
                     f"{r['mpix_per_s']:.1f} | {r['over_reinhard']:.2f} | {r['rel_err_vs_float64']:.1e} |")
        L += ["", "Error: max |float32 − float64| / max |float64| of the output (forward) or of the input gradient "
              "(forward+backward), as in `benchmarks/response_throughput.py` (whose `--compile` rows this suite leaves out).", ""]
    if pipeline_rows:
        L += ["## Pipeline: `Glare` end to end", "",
              "| call | frame | time s | stages (s) | peak MB | rel. err vs float64 |", "|---|---|---:|---|---:|---:|"]
        for r in pipeline_rows:
            L.append(f"| {r['call']} | {r['frame']} | {r['median_s']:.3f} | `{r['stages']}` | {_e(r['peak_MB'], '.0f')} | "
                     f"{r['rel_err_vs_float64']:.1e} |")
        L += ["", f"Plan: {pipeline_rows[0]['plan']}. A night frame (0.5–1.5 cd/m², random) with one "
              "1e5 cd/m² source; 60° horizontal field of view; default eye (pupil from the adaptation luminance, "
              "default particles), D65 source, Ochoa + CZT. The error is that of float32 against a float64 run of "
              "the same pipeline with the same PSF (numerical precision only).", ""]
    if profile_text:
        L += ["## Where the time goes (torch.profiler, 1 thread, N = 2048, M = 129, complex64)", "", "```",
              profile_text.rstrip(), "```", ""]
    L += ["## All rows", ""]
    for block in dict.fromkeys(r["block"] for r in rows):
        L += [f"### {block}", ""]
        for case in dict.fromkeys(r["case"] for r in rows if r["block"] == block):
            for m in dict.fromkeys(r["M"] for r in rows if r["block"] == block and r["case"] == case):
                L += [f"#### {case}, M = {m}", "",
                      _table([r for r in rows if r["block"] == block and r["case"] == case and r["M"] == m]), ""]
    return "\n".join(L) + "\n"


_STYLE = {("rs", "conv"): ("k", "o"), ("ochoa", "czt"): ("C0", "s"), ("ochoa", "fft"): ("C9", "D"),
          ("fresnel", "czt"): ("C3", "^"), ("fresnel", "fft"): ("C1", "v")}


def _plot(rows, path: Path, env) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    panels = list(dict.fromkeys((r["case"], r["M"]) for r in rows if r["block"] in ("paper", "particles")
                                and r["M"] in (M0, 17)))
    if not panels:
        return
    cols = 3
    nrow = math.ceil(len(panels) / cols)
    fig, axes = plt.subplots(nrow, cols, figsize=(5.2 * cols, 4.2 * nrow), squeeze=False)
    for ax, (case, m) in zip(axes.flat, panels):
        grp = [r for r in rows if r["case"] == case and r["M"] == m and r.get("status") == "ok"
               and math.isfinite(r.get("max_err") or math.inf) and r.get("threads") in (None, env["threads"])]
        for (meth, tr), (col, mk) in _STYLE.items():
            for api, ls, fill in (("psf", "-", col), ("PSF", "--", "none")):
                pts = sorted((r["median_s"], r["max_err"]) for r in grp if r.get("library") == "torchglare"
                             and r["method"] == meth and r["transform"] == tr and r["api"] == api
                             and r["dtype"] == "complex64")
                if pts:
                    ax.plot(*zip(*pts), ls=ls, color=col, marker=mk, mfc=fill, ms=5, lw=1,
                            label=f"{meth}/{tr}" + (" (PSF module)" if api == "PSF" else ""))
                pts = sorted((r["median_s"], r["max_err"]) for r in grp if r.get("library") == "torchglare"
                             and r["method"] == meth and r["transform"] == tr and r["api"] == api
                             and r["dtype"] == "complex128")
                if pts and api == "psf":
                    ax.plot(*zip(*pts), ls=":", color=col, marker=mk, mfc="white", ms=4, lw=0.8, alpha=0.7,
                            label=f"{meth}/{tr} complex128")
        for r in grp:
            if r.get("library") not in (None, "torchglare"):
                ax.plot(r["median_s"], r["max_err"], marker="*" if r["geometry"] == "plane" else "P", ms=10, ls="none",
                        color="C4" if r["library"].startswith("diffractio") else "C2",
                        label=f"{r['library']} {r['method']} {r['dtype'][7:]} t{r['threads']} {r['geometry']}")
        front = pareto_front(grp)
        if front:
            xs = [r["median_s"] for r in front]
            ys = [r["max_err"] for r in front]
            ax.step(xs, ys, where="post", color="0.6", lw=3, alpha=0.35, zorder=0, label="Pareto front")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(base=10, numticks=12))
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_title(f"{case}, M = {m}", fontsize=9)
        ax.set_xlabel("median time per call (s)")
        ax.set_ylabel("max |I − I_ref| / max I_ref")
        ax.grid(alpha=0.3, which="both", lw=0.5)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    handles = {}
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=5, fontsize=7, frameon=False)
    fig.suptitle(f"Speed against error (complex64 solid/dashed, complex128 dotted) — {env['cpu']}, "
                 f"{env['threads']} thread(s), device {env['device']}", fontsize=9)
    fig.tight_layout(rect=(0, 0.06 + 0.02 * nrow, 1, 0.97))
    fig.savefig(path, dpi=100)
    plt.close(fig)


def profile_psf(device: torch.device, quick: bool) -> str:
    """torch.profiler tables of ``optics.psf`` and of the ``PSF`` module (Ochoa + CZT) at the peers' geometry."""
    from torch.profiler import ProfilerActivity, profile

    n, w = (128, 2e-3) if quick else PAPER_PLANE
    m, wo = (17, 34e-6) if quick else (M0, W_OUT)
    g, out = optics.Grid(n, w), optics.Grid(m, wo)
    ap = optics.circular_aperture(g, 1e-3 if not quick else 0.75e-3).to(device)
    mod = optics.PSF(g, out, wavelength=360e-9, aperture=ap, device=device)
    texts = []
    with threads(1):
        for name, fn in (("optics.psf (pupil factor built per call)", lambda: optics.psf(ap, g, wavelength=360e-9, out=out)),
                         ("optics.PSF forward (pupil factor precomputed)", mod)):
            fn()
            fn()
            acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if device.type == "cuda" else [])
            with profile(activities=acts) as prof:
                for _ in range(3):
                    fn()
                _sync(device)
            key = "self_cuda_time_total" if device.type == "cuda" else "self_cpu_time_total"
            texts.append(f"{name}, 3 calls:\n" + prof.key_averages().table(sort_by=key, row_limit=10, max_name_column_width=28))
    return "\n".join(texts)


# ---------------------------------------------------------------------------------------------
# main


def _load() -> str:
    try:
        return ", ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def run_suite(*, quick: bool, device: torch.device, threads_: int, peers: str, response: bool, log=print,
              blocks: list[str] | None = None):
    """Run the suite; returns ``(rows, response_rows, pipeline_rows, refs_meta, reference_seconds, profile_text)``."""
    refs = References(device, log)
    unit = FFTUnit(device)
    apertures = Apertures()
    rows: list[dict[str, Any]] = []
    refs_meta: dict = {}
    ref_seconds = 0.0
    plan = suite(quick)
    if blocks:
        plan = [b for b in plan if b["block"] in blocks]
    do_peers = peers == "on" or (peers == "auto" and peers_ready())
    if peers == "auto" and not do_peers:
        log("peers: their venvs are not set up (python -m benchmarks.peers.envs); peer rows skipped")
    torch.set_num_threads(threads_)
    with tempfile.TemporaryDirectory(prefix="bench-peers-") as work:
        for b in plan:
            case, m, wo = b["case"], b["m"], b["out_width"]
            ref, meta = refs(case, m, wo)
            if (case.name, m) not in refs_meta:
                refs_meta[(case.name, m)] = meta
                if not meta["cached"]:
                    ref_seconds += meta["seconds"]
            desc = f"{b['block']}: {case.name}, M={m}"
            for cfg in tqdm(b["configs"], desc=desc, unit="run", leave=False):
                rows.append(run_config(case, cfg, b["block"], ref, meta, apertures, unit, device, threads_,
                                       paired=b["block"] == "peers"))
            done = [r for r in rows if r["block"] == b["block"] and r["case"] == case.name and r["M"] == m]
            best = min((r for r in done if r.get("status") == "ok"), key=lambda r: r["max_err"], default=None)
            log(f"{desc}: {len(done)} runs" + (f"; most accurate {label(best)}: {best['max_err']:.2e}" if best else ""))
            if b["block"] == "peers" and do_peers:
                plane = (b["configs"][0].size, b["configs"][0].width)
                tight = tight_grid(case.radius, 2 * wo / m)
                rows += run_peers(case, {"plane": plane, "tight": tight}, m, wo, ref, meta, unit, Path(work), quick, log)
            apertures.clear()
    response_rows, pipeline_rows = [], []
    if response:
        log("response stage: GlareResponse vs Reinhard ...")
        response_rows = run_response(quick, device)
        log("pipeline: Glare end to end ...")
        pipeline_rows = run_pipeline(quick, device, log)
    profile_text = profile_psf(device, quick)
    return rows, response_rows, pipeline_rows, refs_meta, ref_seconds, profile_text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run with tiny sizes")
    ap.add_argument("--device", default="cpu", help="cpu or cuda[:i] (falls back to the CPU when CUDA is absent)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads for the suite (default 1: the steadiest on a shared machine; the peer "
                         "comparison also runs at 2)")
    ap.add_argument("--peers", choices=("on", "off", "auto"), default=None,
                    help="run Diffractio and prysm (on: create their venvs if needed; auto: only if they exist; "
                         "default: on, or auto with --quick)")
    ap.add_argument("--no-response", action="store_true", help="skip the response-stage and pipeline rows")
    ap.add_argument("--blocks", nargs="+", default=None,
                    choices=("paper", "window", "peers", "visible", "particles"), help="run only these blocks")
    ap.add_argument("--out", type=Path, default=None,
                    help="output folder (default benchmarks/results; with --quick .cache/bench/quick)")
    ap.add_argument("--report-from", type=Path, default=None, metavar="JSON",
                    help="rebuild the tables and the plot from a run's speed_vs_error.json (no measuring)")
    args = ap.parse_args(argv)
    if args.report_from is not None:
        st = json.loads(args.report_from.read_text())
        refs = {tuple(k): v for k, v in st["refs_meta"]}
        out_dir = args.out or args.report_from.parent
        write_report(out_dir, st["rows"], st["response_rows"], st["pipeline_rows"], refs, st["env"], st["quick"],
                     st["profile_text"])
        print(f"rebuilt {out_dir}/speed_vs_error.{{md,csv,json}} and pareto.png from {args.report_from}")
        return 0
    device = pick_device(args.device)
    peers = args.peers or ("auto" if args.quick else "on")
    out_dir = args.out or (reference_cache.cache_root() / "quick" if args.quick else ROOT / "benchmarks" / "results")
    t0 = time.perf_counter()
    from benchmarks.response_throughput import _cpu_name

    env = dict(cpu=_cpu_name() if device.type == "cpu" else torch.cuda.get_device_name(device), cores=os.cpu_count(),
               torch=torch.__version__, device=str(device), requested=args.device, threads=args.threads,
               load_start=_load())
    rows, response_rows, pipeline_rows, refs_meta, ref_s, prof = run_suite(
        quick=args.quick, device=device, threads_=args.threads, peers=peers, response=not args.no_response,
        blocks=args.blocks)
    env.update(load_end=_load(), wall_s=time.perf_counter() - t0, reference_s=ref_s)
    md = write_report(out_dir, rows, response_rows, pipeline_rows, refs_meta, env, args.quick, prof)
    print(md.split("## Pareto fronts")[0])
    print(f"wrote {out_dir}/speed_vs_error.{{md,csv}} and pareto.png in {env['wall_s'] / 60:.1f} min")
    bad = [r for r in rows if r.get("status") not in ("ok", "unsupported")]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
