"""The cached 1080p night frame of ``benchmarks/pipeline_cost`` timed for two source trees in alternating
processes on the same machine: a before/after comparison that the load cannot skew one way.

Each round runs, for each tree in turn, a fresh Python process with that tree first on ``sys.path``
(``PYTHONPATH``): the demo's night scene (:func:`torchglare.scenes.night_driving`, seed 0, 1920×1080,
``Eye(3 mm)``, ``max_wavelengths=24``, ``max_window=129``, ``max_pupil_size=2048``), one warm-up call
(the PSF from the shared on-disk cache), then ``--calls`` cached calls, each followed by the unit (median
of 7 ``rfft2`` of a float32 1440×2250 plane). Per stage (``GlareInfo.timings``) the best call in seconds
and its ratio to the fastest unit (each column at its best, ratios of those); the display of the last call is compared against the first tree's
(max |Δ| in 1/255 of display white).

    python -m benchmarks.frame_ab BEFORE_TREE AFTER_TREE [--rounds 2] [--calls 5] [--out DIR]

Writes ``frame_ab.{md,csv}`` to ``--out`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .spectral_cost import RESULTS, machine

CHILD = r'''
import json, os, sys, time
import torch
torch.set_num_threads(2)
from torchglare import Glare
from torchglare.eye import Eye
from torchglare.scenes import night_driving
night = night_driving(1080, 1920, seed=0)
img = night.image[None]
m = Glare(night.field_of_view, eye=Eye(3e-3), max_wavelengths=24, max_window=129, max_pupil_size=2048, progress=False)
m.forward_info(img)
u = torch.rand(1440, 2250)
def unit():
    ts = []
    for _ in range(7):
        t0 = time.perf_counter(); torch.fft.rfft2(u); ts.append(time.perf_counter() - t0)
    return sorted(ts)[3]
best = {}
for _ in range(int(sys.argv[1])):
    t0 = time.perf_counter(); out, info = m.forward_info(img); total = time.perf_counter() - t0
    un = unit()
    for k, v in dict(total=total, **{k: v for k, v in info.timings.items() if k != "psf"}).items():
        best[k + "_s"] = min(best.get(k + "_s", 1e9), v)
    best["unit_ms"] = min(best.get("unit_ms", 1e9), un * 1e3)
# ratios of the bests (the best of each ratio picked the call whose unit ran slowest: 29 units for a 0.169 s
# call when the fastest unit was 3.45 ms)
for k in [k[:-2] for k in best if k.endswith("_s")]:
    best[k + "_x"] = best[k + "_s"] / (best["unit_ms"] * 1e-3)
torch.save(out, sys.argv[2])
print(json.dumps(dict(best, torchglare=os.path.dirname(__import__("torchglare").__file__))))
'''
STAGES = ("total", "plan", "convolve", "response")


def run_tree(tree: Path, calls: int, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    res = subprocess.run([sys.executable, "-c", CHILD, str(calls), str(out)], env=env, cwd=tempfile.gettempdir(),
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("trees", nargs=2, type=Path, help="the two source trees (before, after)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--calls", type=int, default=5)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    import torch

    load0, t0 = os.getloadavg(), time.perf_counter()
    rows, tmp = [], Path(tempfile.mkdtemp(prefix="torchglare-frame-ab-"))
    for rnd in range(args.rounds):
        for i, tree in enumerate(args.trees):
            r = run_tree(tree.resolve(), args.calls, tmp / f"{i}.pt")
            r.update(round=rnd + 1, tree=str(tree), load1=os.getloadavg()[0])
            first, last = torch.load(tmp / "0.pt"), torch.load(tmp / f"{i}.pt")
            r["max_diff_255"] = float((last.double() - first.double()).abs().max()) * 255
            rows.append(r)
            print(f"round {rnd + 1} {tree}: " + ", ".join(f"{k} {r[k + '_x']:.1f}" for k in STAGES) + " units", flush=True)
    load1 = os.getloadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    cols = ["round", "tree", *(f"{k}_s" for k in STAGES), *(f"{k}_x" for k in STAGES), "unit_ms", "max_diff_255", "load1"]
    with open(args.out / "frame_ab.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    lines = ["# The cached 1080p night frame: two source trees in alternating processes", "",
             f"{machine()}. Load average (1/5/15 min) {load0[0]:.2f}/{load0[1]:.2f}/{load0[2]:.2f} at the start, "
             f"{load1[0]:.2f}/{load1[1]:.2f}/{load1[2]:.2f} at the end; {time.perf_counter() - t0:.0f} s. Command: "
             f"`python -m benchmarks.frame_ab {' '.join(str(t) for t in args.trees)} --rounds {args.rounds} --calls "
             f"{args.calls}`. Best of {args.calls} cached calls per process (seconds, and their ratio to the fastest unit, "
             "one float32 1440×2250 rfft2, timed after each call); Δ: the last display against the first tree's, in "
             "1/255 of display white.", "",
             "| round | tree | total s | plan s | convolve s | response s | total ×unit | plan ×unit | convolve ×unit "
             "| response ×unit | unit ms | Δ ×255 | load |", "|---:|---|" + "---:|" * 11]
    for r in rows:
        lines.append(f"| {r['round']} | {r['tree']} | " + " | ".join(f"{r[k]:.3g}" for k in cols[2:]) + " |")
    text = "\n".join(lines) + "\n"
    (args.out / "frame_ab.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
