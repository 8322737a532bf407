"""The centred zoom DFT against the complex-GEMM matrix DFT it replaces on a centred window (issue 13).

The goal case's sum: a real float32 aperture (a = 1 or 3 mm on N = 2048 over W = 2.2a) times Ochoa's
complex64 pupil factor, onto M = 129 samples at 0.25 µm, 360 nm. Rows, interleaved call by call:

* ``complex GEMM``: ``zoom_dft2(apply(aperture, factor), ...)`` (the complex cast, the product, the
  complex ``M × N`` matrix from both sides; what ``psf`` did before);
* ``centred``: ``centred_zoom_dft2(aperture, ..., factor=factor)``;
* ``fft2 N²``: one complex64 ``torch.fft.fft2`` (the unit).

Per row: median wall time and median process CPU time per call (CPU time counts both threads; at
one thread it is the work, independent of how long the process waited for a core), and the error
max |X − X_ref| / max |X_ref| against the same sum in complex128 by the complex-GEMM path.

    python -m benchmarks.centred_dft [--threads 1] [--calls 15] [--out benchmarks/results]

Writes ``centred_dft.{md,csv}``; the 1-minute load average is recorded.
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import time
from pathlib import Path

import torch

from torchglare import optics
from torchglare.optics.centred_dft import centred_zoom_dft2
from torchglare.optics.czt import zoom_dft2
from torchglare.optics.phase import apply


def run(radius: float, calls: int, n: int = 2048, m: int = 129) -> list[dict]:
    grid, out = optics.Grid(n, 2.2 * radius), optics.Grid(m, m * 0.25e-6)
    ap = optics.circular_aperture(grid, radius, dtype=torch.float32)
    factor = optics.PSF(grid, out, wavelength=360e-9, factor_cache=False).propagation.factor
    step = out.spacing * grid.spacing / (360e-9 / 1.4 * 20e-3)
    ref = zoom_dft2(apply(ap.double(), factor.to(torch.complex128)), m, step, -(m // 2) * step, algorithm="matmul")
    memo_old, memo_new = {}, {}
    x = torch.randn(n, n, dtype=torch.complex64)
    fns = {
        "complex GEMM": lambda: zoom_dft2(apply(ap, factor), m, step, -(m // 2) * step, algorithm="matmul", cache=memo_old),
        "centred": lambda: centred_zoom_dft2(ap, m, step, factor=factor, cache=memo_new),
        "fft2 N²": lambda: torch.fft.fft2(x),
    }
    wall = {k: [] for k in fns}
    cpu = {k: [] for k in fns}
    for f in fns.values():
        f()  # warm-up: the matrices are built here
    load = os.getloadavg()[0]
    for _ in range(calls):
        for k, f in fns.items():
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            wall[k].append(time.perf_counter() - t0)
            cpu[k].append(time.process_time() - c0)
    unit = statistics.median(wall["fft2 N²"]), statistics.median(cpu["fft2 N²"])
    rows = []
    for k, f in fns.items():
        err = ""
        if k != "fft2 N²":
            err = float((f().to(torch.complex128) - ref).abs().max() / ref.abs().max())
        w, c = statistics.median(wall[k]), statistics.median(cpu[k])
        rows.append(dict(a_mm=radius * 1e3, N=n, M=m, case=k, threads=torch.get_num_threads(), wall_ms=w * 1e3,
                         cpu_ms=c * 1e3, wall_x_fft2=w / unit[0], cpu_x_fft2=c / unit[1], error=err, load=load))
    return rows


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--calls", type=int, default=15)
    p.add_argument("--out", default=str(Path(__file__).parent / "results"))
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    rows = [r for a in (1e-3, 3e-3) for r in run(a, args.calls)]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "centred_dft.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["# Centred zoom DFT vs the complex-GEMM matrix DFT (N = 2048, W = 2.2a, M = 129 at 0.25 µm)\n",
             f"torch {torch.__version__}, {args.threads} thread(s), {args.calls} interleaved calls per row, medians; "
             "error: max |X − X_ref| / max |X_ref| against complex128.\n",
             "| a (mm) | case | wall ms | CPU ms | wall × fft2 | CPU × fft2 | error | load |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        err = f"{r['error']:.2e}" if r["error"] != "" else "—"
        lines.append(f"| {r['a_mm']:g} | {r['case']} | {r['wall_ms']:.1f} | {r['cpu_ms']:.1f} | {r['wall_x_fft2']:.2f} | "
                     f"{r['cpu_x_fft2']:.2f} | {err} | {r['load']:.1f} |")
    text = "\n".join(lines) + "\n"
    (out / "centred_dft.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
