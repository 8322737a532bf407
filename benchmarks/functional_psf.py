"""The functional ``optics.psf`` against the ``PSF`` module and one plain FFT, with the pupil filling the grid.

Part 1. For a clear pupil of radius a = 1 and 3 mm on N = 2048 samples over W = 2.2a (the pupil fills
the grid, so the support crop saves nothing), a 129 px window at 0.25 µm, 360 nm, Ochoa + CZT,
float32 aperture (complex64), the time per call of

* ``psf, factor_cache=False``: the functional form evaluating its pupil factor on every call, a block of
  rows at a time into the transform (no factor plane: :mod:`~torchglare.optics.factor_product`);
* ``psf, cached``: the functional form with the pupil factor in a :class:`~torchglare.optics.PupilFactorCache`
  (the default), a second call with the same grid and wavelength;
* ``PSF module``: :class:`~torchglare.optics.PSF`, its factor built in ``__init__``;
* ``fft2 N²``: one ``torch.fft.fft2`` of an N × N complex64 tensor (the unit of cost).

Each row carries its error against a complex128 reference (the same call on a float64 aperture):
``max |I − I_ref| / max I_ref``; the ``fft2`` row, that of the complex64 FFT against the complex128 one.

Part 2. ``spectral_psf`` of ``Eye(a)`` (default particles) on N² with K wavelengths, no disk cache:
wall, user and system CPU time of the call (``resource.getrusage``), each case in a fresh process
(``--spectral N K``, repeatable; default 2048 16). ``--malloc`` adds the same cases with glibc told to
keep freed memory (``MALLOC_TRIM_THRESHOLD_``, ``MALLOC_MMAP_THRESHOLD_`` = 1 GiB): if the system time
drops there, it is pages returned to the OS and faulted in again. The issue's goal: system time at
most 20 % of user time.

    python -m benchmarks.functional_psf [--quick] [--threads T] [--spectral N K]... [--malloc] [--out DIR]

Writes ``functional_psf.{md,csv,png}`` to ``--out`` (default ``benchmarks/results``); each row has the
1-minute load average at its start (the machine is shared).
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import resource
import time
from pathlib import Path

import torch

from torchglare import optics
from torchglare.eye import Eye
from torchglare.spectral import spectral_psf

WAVELENGTH = 360e-9
PITCH = 0.25e-6


def _best(fn, repeats: int) -> float:
    fn()  # warm-up (and, for the cached row, the cache fill)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def _rel(x: torch.Tensor, ref: torch.Tensor) -> float:
    wide = torch.complex128 if ref.is_complex() else torch.float64
    return float((x.to(wide) - ref.to(wide)).abs().max() / ref.to(wide).abs().max())


def psf_rows(n: int, m: int, radius: float, repeats: int) -> list[dict]:
    grid, out = optics.Grid(n, 2.2 * radius), optics.Grid(m, m * PITCH)
    ap32 = optics.circular_aperture(grid, radius, dtype=torch.float32)
    ap64 = ap32.double()
    kw = dict(wavelength=WAVELENGTH)
    ref = optics.psf(ap64, grid, out, factor_cache=False, algorithm="matmul", **kw)
    cache, dense = optics.PupilFactorCache(), optics.PupilFactorCache()
    module = optics.PSF(grid, out, dtype=torch.complex64, **kw)
    x = torch.randn(n, n, dtype=torch.complex128)
    x64 = x.to(torch.complex64)
    cases = [
        ("psf, factor_cache=False", lambda: optics.psf(ap32, grid, out, factor_cache=False, **kw)),
        ("psf, cached", lambda: optics.psf(ap32, grid, out, factor_cache=cache, **kw)),
        ("psf, cached, dense matrix", lambda: optics.psf(ap32, grid, out, factor_cache=dense, algorithm="matmul", **kw)),
        ("PSF module", lambda: module(ap32)),
        ("fft2 N²", lambda: torch.fft.fft2(x64)),
    ]
    rows = []
    fft_ref = torch.fft.fft2(x)
    for name, fn in cases:
        load = os.getloadavg()[0]
        t = _best(fn, repeats)
        err = _rel(fn(), fft_ref) if name.startswith("fft2") else _rel(fn(), ref)
        rows.append(dict(part="psf", case=name, a_mm=radius * 1e3, N=n, M=m, K=1, time_ms=t * 1e3, error=err,
                         load=load))
    unit = rows[-1]["time_ms"]
    for r in rows:
        r["x_fft2"] = r["time_ms"] / unit
    return rows


def spectral_row(n: int, k: int, radius: float) -> dict:
    eye = Eye(radius)
    grid, out = optics.Grid(n, 2.2 * radius), optics.Grid(65, 65 * 1e-6)
    wl = torch.linspace(400e-9, 700e-9, k, dtype=torch.float64)
    load = os.getloadavg()[0]
    eye.aperture(grid)  # the eye memoises its particle set; the mask itself is drawn again inside the call
    r0, t0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    spectral_psf(eye, grid, out=out, wavelengths=wl, cache=False, progress=False, check_sampling="ignore")
    wall, r1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_SELF)
    user, system = r1.ru_utime - r0.ru_utime, r1.ru_stime - r0.ru_stime
    return dict(part="spectral", case=f"spectral_psf Eye({radius * 1e3:g} mm)", a_mm=radius * 1e3, N=n, M=out.size, K=k,
                time_ms=wall * 1e3, user_s=user, system_s=system, system_over_user=system / max(user, 1e-9), load=load)


_MALLOC_KEEP = {"MALLOC_TRIM_THRESHOLD_": str(2**30), "MALLOC_MMAP_THRESHOLD_": str(2**30)}


def spectral_subprocess(n: int, k: int, threads: int, env_extra: dict | None = None) -> dict:
    """:func:`spectral_row` in a fresh process (its own page-fault history), optionally with extra environment."""
    import json
    import subprocess
    import sys

    env = dict(os.environ, **(env_extra or {}))
    code = ("import json, torch; from benchmarks.functional_psf import spectral_row; "
            f"torch.set_num_threads({threads}); print(json.dumps(spectral_row({n}, {k}, 1.5e-3)))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    row = json.loads(out.stdout.strip().splitlines()[-1])
    if env_extra:
        row["case"] += " " + " ".join(f"{a}={b}" for a, b in env_extra.items())
    return row


def write(rows: list[dict], out: Path, threads: int) -> str:
    out.mkdir(parents=True, exist_ok=True)
    cols = ["part", "case", "a_mm", "N", "M", "K", "time_ms", "x_fft2", "error", "user_s", "system_s",
            "system_over_user", "load"]
    with open(out / "functional_psf.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in cols})
    lines = [f"# Functional PSF vs the PSF module (pupil filling the grid)\n",
             f"{platform.processor() or platform.machine()}, torch {torch.__version__}, {threads} threads; "
             f"360 nm, Ochoa + CZT, complex64; error: max |I − I_ref| / max I_ref against complex128; "
             f"load average = 1-minute load at the row's start.\n",
             "| case | a (mm) | N | M | time (ms) | × fft2 N² | error | load average |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["part"] == "psf":
            lines.append(f"| {r['case']} | {r['a_mm']:g} | {r['N']} | {r['M']} | {r['time_ms']:.1f} | {r['x_fft2']:.2f} | "
                         f"{r['error']:.2e} | {r['load']:.1f} |")
    lines += ["", "## Spectral PSF: user vs system time\n", "| case | N | K | wall (s) | user (s) | system (s) | system / user | load average |",
              "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["part"] == "spectral":
            lines.append(f"| {r['case']} | {r['N']} | {r['K']} | {r['time_ms'] / 1e3:.2f} | {r['user_s']:.2f} | "
                         f"{r['system_s']:.2f} | {r['system_over_user']:.1%} | {r['load']:.1f} |")
    text = "\n".join(lines) + "\n"
    (out / "functional_psf.md").write_text(text)
    _plot([r for r in rows if r["part"] == "psf"], out / "functional_psf.png")
    return text


def _plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    radii = sorted({r["a_mm"] for r in rows})
    cases = list(dict.fromkeys(r["case"] for r in rows))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    width = 0.8 / len(radii)
    for j, a in enumerate(radii):
        t = [next(r["time_ms"] for r in rows if r["case"] == c and r["a_mm"] == a) for c in cases]
        ax.bar([i + j * width for i in range(len(cases))], t, width, label=f"a = {a:g} mm")
    ax.set_xticks([i + width * (len(radii) - 1) / 2 for i in range(len(cases))], cases, fontsize=8)
    ax.set_ylabel("time per call (ms)")
    ax.set_title(f"N = {rows[0]['N']}, W = 2.2a, M = {rows[0]['M']} at 0.25 µm, 360 nm")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def spectral_only(argv=None) -> None:
    """``python -c 'from benchmarks.functional_psf import spectral_only; spectral_only()' N K``: part 2 alone
    (to compare two checkouts of the library on the same machine)."""
    import sys

    n, k = (int(v) for v in (argv or sys.argv[1:3]))
    torch.set_num_threads(2)
    r = spectral_row(n, k, 1.5e-3)
    print(f"N={n} K={k}: wall {r['time_ms'] / 1e3:.2f} s, user {r['user_s']:.2f} s, system {r['system_s']:.2f} s "
          f"({r['system_over_user']:.1%})")


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="N = 256, one radius, a small spectral PSF (a smoke run)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--spectral", type=int, nargs=2, action="append", metavar=("N", "K"),
                   help="a spectral_psf case (repeatable; default 2048 16)")
    p.add_argument("--malloc", action="store_true", help="each spectral case again with glibc keeping freed memory")
    p.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    n, radii, repeats = (256, (1e-3,), 2) if args.quick else (2048, (1e-3, 3e-3), 5)
    rows = [row for a in radii for row in psf_rows(n, 129, a, repeats)]
    for sn, sk in args.spectral or ([(128, 3)] if args.quick else [(2048, 16)]):
        rows.append(spectral_subprocess(sn, sk, args.threads))
        if args.malloc:
            rows.append(spectral_subprocess(sn, sk, args.threads, _MALLOC_KEEP))
    print(write(rows, Path(args.out), args.threads))


if __name__ == "__main__":
    main()
