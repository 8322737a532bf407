"""The functional ``optics.psf`` against Diffractio's CZT and prysm's MDFT, the pupil filling the grid (issue 13).

The goal's case: a clear pupil of radius a = 1 and 3 mm on N = 2048 samples over W = 2.2a, a window of
M = 129 samples at 0.25 µm, 360 nm, n = 1.4, f = d = 20 mm. In ONE run per radius, each row timed
after one warm-up call (median and min of ``--repeats`` calls):

* ``psf cold``: ``optics.psf(..., factor_cache=False)``: the pupil factor evaluated on every call (a block of
  rows at a time into the transform, no factor plane);
* ``psf warm``: ``optics.psf`` with its :class:`~torchglare.optics.PupilFactorCache` filled (the
  default behaviour from the second call on; the first axis by blocks of rows, ``optics/decimated_dft.py``);
* ``psf warm, dense matrix``: the same with ``algorithm="matmul"`` (the exact dense ``[cos; sin]`` matrix);
* ``PSF module``: :class:`~torchglare.optics.PSF`, factor built in ``__init__``;
* ``fft2 N²``: one complex64 ``torch.fft.fft2`` of N × N (the unit);
* Diffractio 1.0.0 ``Scalar_field_XY.CZT`` (complex128 only, numpy single-threaded, its output grid
  fixed: ``grid_fix=True``, FINDINGS.md §2) and prysm 0.21.1 ``focus_fixed_sampling`` MDFT (complex64 and
  complex128, OpenBLAS at 1 and 2 threads; caches cleared before each call), each in its own venv
  (``benchmarks/peers``), fed the same float64 mask as torchglare's float32 aperture.

torchglare runs in complex64 at ``--threads`` torch threads (default 2). Every row's error is
max |I − I_ref| / max I_ref against Eq. 1 by direct quadrature on the window
(``benchmarks/reference_cache.clear_pupil_reference``, float64, independent of torchglare); the
torchglare rows also carry their distance from the same call in complex128 with the dense matrix. The torchglare rows
are timed before and after the peers; the table keeps the faster pass (both are in the CSV). Ratios:
peer median / torchglare median, same run.

    python -m benchmarks.psf_vs_peers [--quick] [--threads 2] [--repeats 7] [--out benchmarks/results]

Needs the peer venvs (``python -m benchmarks.peers.envs``). Writes ``psf_vs_peers.{md,csv,png}``
(``psf_vs_peers_t{T}.*`` for ``--threads T`` other than 2).
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from benchmarks import reference_cache
from torchglare import optics

WAVELENGTH, N_EYE, F = 360e-9, 1.4, 20e-3
PITCH = 0.25e-6
PEER_RUNS = [  # (peer, method, dtype, threads, grid_fix, repeats)
    ("diffractio", "czt", "complex128", 1, True, 3),
    ("prysm", "mdft", "complex64", 1, False, 5),
    ("prysm", "mdft", "complex64", 2, False, 5),
    ("prysm", "mdft", "complex128", 1, False, 5),
]


def _times(fn, repeats: int) -> list[float]:
    fn()  # warm-up (and the cache fill for the warm row)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _max_err(i: np.ndarray, ref: np.ndarray) -> float:
    i, ref = np.asarray(i, dtype=np.float64), np.asarray(ref, dtype=np.float64)
    return float(np.abs(i - ref).max() / np.abs(ref).max())


def _torch_rows(grid, out, ap32, ap64, ref, repeats, tag) -> list[dict]:
    kw = dict(wavelength=WAVELENGTH, refractive_index=N_EYE, focal_length=F)
    exact = optics.psf(ap64, grid, out, factor_cache=False, algorithm="matmul", **kw).numpy()
    cache, dense_cache = optics.PupilFactorCache(), optics.PupilFactorCache()
    module = optics.PSF(grid, out, dtype=torch.complex64, factor_cache=False, **kw)
    x = torch.randn(grid.size, grid.size, dtype=torch.complex64)
    cases = [
        ("psf cold (factor_cache=False)", lambda: optics.psf(ap32, grid, out, factor_cache=False, **kw)),
        ("psf warm (factor cache filled)", lambda: optics.psf(ap32, grid, out, factor_cache=cache, **kw)),
        ("psf warm, dense matrix (algorithm='matmul')",
         lambda: optics.psf(ap32, grid, out, factor_cache=dense_cache, algorithm="matmul", **kw)),
        ("PSF module", lambda: module(ap32)),
        ("fft2 N² (unit)", lambda: torch.fft.fft2(x)),
    ]
    rows = []
    for name, fn in cases:
        load = os.getloadavg()[0]
        ts = _times(fn, repeats)
        row = dict(library="torchglare", case=name, dtype="complex64", threads=torch.get_num_threads(), pass_=tag,
                   median_s=statistics.median(ts), min_s=min(ts), load=load)
        if not name.startswith("fft2"):
            i = fn().numpy()
            row.update(err_ref=_max_err(i, ref), err_c128=_max_err(i, exact))
        rows.append(row)
    return rows


def _peer_rows(grid, out, mask_path, ref, work: Path, quick: bool) -> list[dict]:
    from benchmarks.peers import protocol
    from benchmarks.peers.runner import run_peer

    rows = []
    for peer, method, dtype, nthreads, fix, repeats in PEER_RUNS:
        load = os.getloadavg()[0]
        req = protocol.make_request(peer=peer, method=method, wavelength=WAVELENGTH, refractive_index=N_EYE,
                                    focal_length=F, size=grid.size, width=grid.width, out_size=out.size,
                                    out_width=out.width, pupil_mask=mask_path, dtype=dtype,
                                    repeats=1 if quick else repeats, grid_fix=fix, threads=nthreads,
                                    unit_fft=False, measure_memory=False,
                                    output=work / f"{peer}-{method}-t{nthreads}-{dtype}")
        intensity, resp = run_peer(req, timeout_s=600)
        row = dict(library=f"{peer} {resp.get('versions', {}).get(peer, '')}".strip(),
                   case=f"{method}{' (grid fix)' if fix else ''}", dtype=dtype, threads=nthreads, pass_="peer",
                   status=resp["status"], load=load)
        if resp["status"] == "ok":
            row.update(median_s=resp["median_s"], min_s=min(resp["times_s"]), err_ref=_max_err(intensity, ref))
        else:
            row["note"] = (resp.get("message") or "")[:160]
        rows.append(row)
        print(f"  {row['library']} {row['case']} {dtype} t{nthreads}: {row['status']} "
              + (f"{row['median_s'] * 1e3:.0f} ms, err {row['err_ref']:.2e}" if "median_s" in row else row.get("note", "")))
    return rows


def run_radius(radius: float, n: int, m: int, repeats: int, quick: bool) -> list[dict]:
    grid, out = optics.Grid(n, 2.2 * radius), optics.Grid(m, m * PITCH)
    ap64 = optics.circular_aperture(grid, radius, dtype=torch.float64)
    ap32 = ap64.float()
    ref, meta, _ = reference_cache.clear_pupil_reference(m, PITCH, radius=radius, wavelength=WAVELENGTH,
                                                         refractive_index=N_EYE, focal_length=F)
    with tempfile.TemporaryDirectory(prefix="psf_vs_peers_") as tmp:
        work = Path(tmp)
        mask_path = work / "mask.npy"
        np.save(mask_path, ap64.numpy())
        before = _torch_rows(grid, out, ap32, ap64, ref, repeats, "before")
        peers = _peer_rows(grid, out, mask_path, ref, work, quick)
        after = _torch_rows(grid, out, ap32, ap64, ref, repeats, "after")
    rows = before + after + peers
    for r in rows:
        r.update(a_mm=radius * 1e3, N=n, W_mm=grid.width * 1e3, M=m, ref_convergence=meta["convergence"])
    return rows


def best_torch(rows, case, a):
    cand = [r for r in rows if r["library"] == "torchglare" and r["case"] == case and r["a_mm"] == a]
    return min(cand, key=lambda r: r["median_s"])


def ratios(rows) -> list[dict]:
    """Per radius and torchglare row: peer median / torchglare median for Diffractio and the fastest prysm MDFT."""
    out = []
    for a in sorted({r["a_mm"] for r in rows}):
        peers = [r for r in rows if r["a_mm"] == a and r["pass_"] == "peer" and "median_s" in r]
        dif = [r for r in peers if r["library"].startswith("diffractio")]
        pry = [r for r in peers if r["library"].startswith("prysm")]
        for case in ("psf cold (factor_cache=False)", "psf warm (factor cache filled)", "PSF module"):
            t = best_torch(rows, case, a)
            slow = max((r for r in rows if r["library"] == "torchglare" and r["case"] == case and r["a_mm"] == a),
                       key=lambda r: r["median_s"])["median_s"]
            row = dict(a_mm=a, case=case, median_s=t["median_s"], slow_s=slow, err_ref=t["err_ref"])
            if dif:
                d = min(dif, key=lambda r: r["median_s"])
                row.update(x_diffractio=d["median_s"] / t["median_s"], x_diffractio_slow=d["median_s"] / slow,
                           diffractio_err=d["err_ref"])
            if pry:
                p = min(pry, key=lambda r: r["median_s"])
                row.update(x_prysm=p["median_s"] / t["median_s"], x_prysm_slow=p["median_s"] / slow,
                           prysm_err=p["err_ref"], prysm_row=f"{p['dtype']} t{p['threads']}")
            out.append(row)
    return out


COLS = ["a_mm", "N", "W_mm", "M", "library", "case", "dtype", "threads", "pass_", "status", "median_s", "min_s",
        "err_ref", "err_c128", "ref_convergence", "load", "note"]


def read_csv(path: Path) -> list[dict]:
    """The rows of a CSV written by :func:`write`, numbers parsed, empty cells dropped."""
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            row = {}
            for k, v in r.items():
                if v == "":
                    continue
                if k in ("N", "M", "threads"):
                    row[k] = int(v)
                elif k in ("a_mm", "W_mm", "median_s", "min_s", "err_ref", "err_c128", "ref_convergence", "load"):
                    row[k] = float(v)
                else:
                    row[k] = v
            rows.append(row)
    return rows


def write(rows, out_dir: Path, threads: int) -> str:
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = "psf_vs_peers" if threads == 2 else f"psf_vs_peers_t{threads}"
    with open(out_dir / f"{stem}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in COLS})
    rat = ratios(rows)
    lines = ["# Functional PSF vs Diffractio and prysm (pupil filling the grid)\n",
             f"{platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__} at {threads} threads (complex64); "
             f"N = {rows[0]['N']}, W = 2.2a, M = {rows[0]['M']} at 0.25 µm, 360 nm, n = 1.4, f = d = 20 mm. "
             "err: max |I − I_ref| / max I_ref against Eq. 1 by direct quadrature (float64). "
             "Times: median (min) of repeated calls after a warm-up; torchglare: the faster of the passes before and "
             "after the peers. Load: 1-minute load average at the row's start.\n",
             "| a (mm) | library | case | dtype | threads | median ms | min ms | err vs Eq. 1 | load |",
             "|---|---|---|---|---|---|---|---|---|"]
    for a in sorted({r["a_mm"] for r in rows}):
        sel = [best_torch(rows, c, a) for c in dict.fromkeys(r["case"] for r in rows if r["library"] == "torchglare")]
        sel += [r for r in rows if r["a_mm"] == a and r["pass_"] == "peer"]
        for r in sel:
            if "median_s" not in r:
                lines.append(f"| {a:g} | {r['library']} | {r['case']} | {r['dtype']} | {r['threads']} | {r.get('status')} "
                             f"| | | {r['load']:.1f} |")
                continue
            err = f"{r['err_ref']:.2e}" if "err_ref" in r else "—"
            lines.append(f"| {a:g} | {r['library']} | {r['case']} | {r['dtype']} | {r['threads']} | "
                         f"{r['median_s'] * 1e3:.1f} | {r['min_s'] * 1e3:.1f} | {err} | {r['load']:.1f} |")
    lines += ["", "Ratios (peer median / torchglare median, same run; prysm: its fastest MDFT row; in brackets: against "
              "torchglare's slower pass). Goal (issue 13): ≥ 30× Diffractio and ≥ 3× prysm at lower error. Errors "
              "to 6 digits: the CSV.\n",
              "| a (mm) | torchglare | ms (slower pass) | err | × Diffractio | Diffractio err | × prysm | prysm row | prysm err |",
              "|---|---|---|---|---|---|---|---|---|"]
    nan = float("nan")
    for r in rat:
        lines.append(f"| {r['a_mm']:g} | {r['case']} | {r['median_s'] * 1e3:.1f} ({r['slow_s'] * 1e3:.1f}) | "
                     f"{r['err_ref']:.5e} | {r.get('x_diffractio', nan):.1f} ({r.get('x_diffractio_slow', nan):.1f}) | "
                     f"{r.get('diffractio_err', nan):.5e} | {r.get('x_prysm', nan):.2f} ({r.get('x_prysm_slow', nan):.2f}) | "
                     f"{r.get('prysm_row', '')} | {r.get('prysm_err', nan):.2e} |")
    text = "\n".join(lines) + "\n"
    (out_dir / f"{stem}.md").write_text(text)
    _plot(rows, out_dir / f"{stem}.png")
    return text


def _plot(rows, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 5), sharey=True)
    for ax, a in zip(axes, sorted({r["a_mm"] for r in rows})):
        sel = [best_torch(rows, c, a) for c in dict.fromkeys(r["case"] for r in rows if r["library"] == "torchglare")
               if not c.startswith("fft2")]
        sel += [r for r in rows if r["a_mm"] == a and r["pass_"] == "peer" and "median_s" in r]
        for r in sel:
            mark = "o" if r["library"] == "torchglare" else ("s" if r["library"].startswith("diffractio") else "^")
            ax.scatter(r["median_s"] * 1e3, r["err_ref"], marker=mark, s=40,
                       label=f"{r['library'].split()[0]} {r['case'].split(' (')[0]}, {r['dtype']}, {r['threads']} thr")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())  # a range under a decade labels every minor tick
        ax.set_xlabel("median time per call (ms)")
        ax.set_title(f"a = {a:g} mm, N = {rows[0]['N']}, W = 2.2a")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("max |I − I_ref| / max I_ref (Eq. 1 quadrature)")
    handles, labels = axes[0].get_legend_handles_labels()  # one legend under both panels: it hides no point
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=3, frameon=False)
    fig.tight_layout(rect=(0, 0.16, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="N = 256, M = 33, a = 1 mm (a smoke run)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--out", default=None)
    p.add_argument("--render", metavar="CSV", help="rewrite the .md and .png from a CSV this script wrote (no timing)")
    args = p.parse_args(argv)
    if args.render:
        path = Path(args.render)
        print(write(read_csv(path), path.parent, args.threads))
        return
    torch.set_num_threads(args.threads)
    n, m, radii = (256, 33, (1e-3,)) if args.quick else (2048, 129, (1e-3, 3e-3))
    out = Path(args.out) if args.out else Path(__file__).parent / ("results" if not args.quick else "../.cache/bench/quick")
    rows = []
    for a in radii:
        print(f"a = {a * 1e3:g} mm")
        rows += run_radius(a, n, m, 2 if args.quick else args.repeats, args.quick)
    print(write(rows, out, args.threads))


if __name__ == "__main__":
    main()
