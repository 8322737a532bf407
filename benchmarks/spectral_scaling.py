"""Spectral scaling (``spectral_psf(anchor_waves=...)``) against the exact path: error and cost.

For each case (an eye, a pupil grid, a window at the display's or the fovea's pitch, 1 nm steps) the
exact spectral PSF (one propagation per wavelength, ``anchor_waves=None``) is the reference; each
tolerance is compared with it on the same window:

* ``L1 <c>``: ``Σ|k − k_ref| / Σ k_ref`` per channel (L, M, S, rod) and for the luminance (Y);
* ``ring``: the largest relative difference of the ring means (Eq. 20's profile, ``log=False``) out to
  the inscribed radius;
* ``contrast``, ``coherence``: :func:`torchglare.analysis.needle_measure` of the luminance kernel on
  5 px – 0.9·M/2, relative difference of the mean contrast and absolute difference of the mean coherence.

    python -m benchmarks.spectral_scaling [--quick]

Writes ``benchmarks/results/spectral_scaling.{csv,md,png}``.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np
import torch

from torchglare import optics
from torchglare.analysis import needle_measure, radial_profile
from torchglare.eye import Eye
from torchglare.spectral import spectral_psf

RESULTS = Path(__file__).resolve().parent / "results"
CHANNELS = ("L", "M", "S", "rod", "Y")


def _kernels(psf) -> torch.Tensor:
    return torch.cat([psf.kernels, psf.luminance]).double()


def compare(got, ref) -> dict:
    """Every error measure of ``got`` against ``ref`` (two SpectralPSF on one window)."""
    g, r = _kernels(got), _kernels(ref)
    row = {f"L1 {c}": float((g[i] - r[i]).abs().sum() / r[i].sum()) for i, c in enumerate(CHANNELS)}
    m = r.shape[-1]
    _, pg = radial_profile(g[4], log=False, full_circles=True)
    _, pr = radial_profile(r[4], log=False, full_circles=True)
    row["ring"] = float(((pg - pr).abs() / pr.clamp_min(1e-300)).max())
    ng, nr = needle_measure(g[4], 5.0, 0.9 * (m // 2)), needle_measure(r[4], 5.0, 0.9 * (m // 2))
    row["contrast ref"] = float(nr.mean_contrast)
    row["contrast"] = float((ng.mean_contrast - nr.mean_contrast).abs() / nr.mean_contrast)
    row["coherence ref"] = float(nr.mean_coherence)
    row["coherence"] = float((ng.mean_coherence - nr.mean_coherence).abs())
    return row


def run(quick: bool) -> list[dict]:
    k = 101 if quick else 401
    wl = np.linspace(380e-9, 780e-9, k)
    cases = [  # (pupil radius, pupil grid N, window M, pitch, supersample, what)
        (3e-3, 512 if quick else 1536, 41 if quick else 101, 6.49e-6, 8, "display 6.49 µm"),
        (3e-3, 512 if quick else 1536, 41 if quick else 101, 2.08e-6, 3, "fovea 2.08 µm"),
    ]
    if not quick:
        cases.append((1.5e-3, 1024, 101, 6.49e-6, 4, "display 6.49 µm"))
    tolerances = [0.02, 0.05, 0.1, 0.2]
    rows = []
    for a, n, m, pitch, s, what in cases:
        eye = Eye(a)
        grid, out = optics.Grid(n, 2.2 * a), optics.Grid(m, m * pitch)
        kw = dict(out=out, wavelengths=wl, supersample=s, cache=False, check_sampling="ignore", progress=False)
        t0 = time.perf_counter()
        ref = spectral_psf(eye, grid, anchor_waves=None, **kw)
        t_ref = time.perf_counter() - t0
        base = dict(case=what, a_mm=a * 1e3, N=n, M=m, s=s, K=k)
        rows.append(dict(base, anchor_waves="exact", propagations=k, time_s=t_ref, speedup=1.0, load=os.getloadavg()[0],
                         **{key: 0.0 for key in compare(ref, ref)}))
        for tol in tolerances:
            t0 = time.perf_counter()
            got = spectral_psf(eye, grid, anchor_waves=tol, **kw)
            t = time.perf_counter() - t0
            rows.append(dict(base, anchor_waves=tol, propagations=got.info["propagations"], time_s=t, speedup=t_ref / t,
                             load=os.getloadavg()[0], **compare(got, ref)))
            print({key: (f"{v:.4g}" if isinstance(v, float) else v) for key, v in rows[-1].items()}, flush=True)
    return rows


def write(rows: list[dict], header: str) -> None:
    RESULTS.mkdir(exist_ok=True)
    plot(rows)
    keys = list(rows[0])
    with open(RESULTS / "spectral_scaling.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    fmt = lambda v: f"{v:.3g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = [header, "", "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(fmt(r[k]) for k in keys) + " |" for r in rows]
    (RESULTS / "spectral_scaling.md").write_text("\n".join(lines) + "\n")


def plot(rows: list[dict]) -> None:
    """Error and speed-up against the tolerance (rows as written, or as read back from the csv)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    for case in dict.fromkeys((r["case"], r["a_mm"]) for r in rows):
        sel = [r for r in rows if (r["case"], r["a_mm"]) == case and r["anchor_waves"] != "exact"]
        tol = [float(r["anchor_waves"]) for r in sel]
        ax[0].loglog(tol, [float(r["L1 Y"]) for r in sel], "o-", label=f"{case[0]}, a = {float(case[1]):g} mm")
        ax[1].semilogx(tol, [int(r["propagations"]) for r in sel], "o-", label=f"{case[0]}, a = {float(case[1]):g} mm")
    ax[0].set(xlabel="anchor_waves (tolerance, waves)", ylabel="kernel L1 (Y) against the exact path")
    ax[1].set(xlabel="anchor_waves (tolerance, waves)", ylabel=f"propagations (exact path: {rows[0]['K']})")
    for x in ax:
        x.set_xticks([0.02, 0.05, 0.1, 0.2], ["0.02", "0.05", "0.1", "0.2"])
        x.minorticks_off()
        x.grid(True, which="both", alpha=0.3)
        x.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(RESULTS / "spectral_scaling.png", dpi=110)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--replot", action="store_true", help="only redraw the plot from the csv")
    args = p.parse_args()
    if args.replot:
        with open(RESULTS / "spectral_scaling.csv") as fh:
            plot(list(csv.DictReader(fh)))
        return
    start = os.getloadavg()
    t0 = time.perf_counter()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    rows = run(args.quick)
    header = (f"# Spectral scaling against the exact path\n\n{platform.processor() or platform.machine()}, "
              f"{os.cpu_count()} cores, {torch.get_num_threads()} torch threads, torch {torch.__version__}, commit {commit}. "
              f"Eye(a), default particles, Ochoa + CZT, thin lens, D65, 380–780 nm at 1 nm; pupil grid 2.2a. "
              f"Load average (1 min) {start[0]:.2f} at the start, {os.getloadavg()[0]:.2f} at the end; "
              f"{time.perf_counter() - t0:.0f} s in all. Command: `python -m benchmarks.spectral_scaling`. "
              f"L1: Σ|k − k_ref|/Σk_ref; ring: largest relative difference of the ring means; contrast: relative "
              f"difference of the mean needle contrast; coherence: absolute difference of the mean radial coherence.")
    write(rows, header)


if __name__ == "__main__":
    main()
