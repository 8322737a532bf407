"""What the pictures show: issue 10's depiction goals measured on display values.

    python -m benchmarks.depiction_goals            # all three cases (minutes with a warm PSF cache)
    python -m benchmarks.depiction_goals --only single

Cases, each measured with :func:`torchglare.analysis.starburst_measure` (saturated radius, fade
radius, needle contrast and coherence on the annulus 1.5× saturated … 0.8× fade):

* ``single``: a 3×3-pixel source of 1e5 cd/m² on a uniform 0.05 cd/m² background, 768², rendered by
  ``torchglare render --fov 20`` with the CLI's defaults (fovea depiction, automatic white and black),
  and with the previous defaults (``--ref-black 0``) for comparison.
* ``random_glare``: ``RandomGlare`` (default bank) on a dark 512² LDR image (0.05) with one clipped 5×5
  highlight, per bank entry (source gain 1000); and the per-batch cost against the previous default
  bank (65² kernels, taper 0.5), interleaved in one run.
* ``demo``: ``torchglare demo --scene night``: median display value and the fraction of saturated pixels.

Writes ``depiction_goals.{md,csv,png}`` to ``--out`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from torchglare.analysis import starburst_measure
from torchglare.augment import PSFBank, RandomGlare
from torchglare.io import write_exr

GOALS = "needle contrast ≥ 0.12, coherence ≥ 0.6, saturated radius ≤ 0.3 × fade radius"


def _png(path) -> torch.Tensor:
    from PIL import Image

    return torch.from_numpy(np.asarray(Image.open(path).convert("RGB")).astype(np.float64) / 255.0).permute(2, 0, 1)


def _row(case: str, setting: str, display: torch.Tensor, centre, seconds: float | None = None) -> dict:
    m = starburst_measure(display, centre)
    return dict(case=case, setting=setting, background=m.background, saturated_radius=m.saturated_radius,
                fade_radius=m.fade_radius, saturated_fraction=m.saturated_fraction, contrast=m.contrast,
                coherence=m.coherence, glare_contrast=m.glare_contrast, seconds=seconds)


def single(tmp: Path) -> tuple[list[dict], dict]:
    im = torch.full((3, 768, 768), 0.05)
    im[:, 383:386, 383:386] = 1e5
    src = tmp / "single.exr"
    write_exr(src, im, pixel_type="float")
    rows, pictures = [], {}
    for setting, extra in (("CLI defaults", []), ("--ref-black 0 (previous)", ["--ref-black", "0"]),
                           ("--depiction physical", ["--depiction", "physical"])):
        out = tmp / f"single_{len(rows)}.png"
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "torchglare.cli", "render", str(src), str(out), "--fov", "20", "--quiet",
                        *extra], check=True)
        d = _png(out)
        rows.append(_row("single 3×3 source", setting, d, (384, 384), time.perf_counter() - t0))
        pictures[f"3×3 source: {setting}"] = d[:, 384 - 200:384 + 200, 384 - 200:384 + 200]
    return rows, pictures


def random_glare(repeats: int) -> tuple[list[dict], dict]:
    x = torch.full((1, 3, 512, 512), 0.05)
    x[..., 254:259, 254:259] = 1.0
    bank = PSFBank().build()
    rows, pictures = [], {}
    for i, (radius, _, _) in enumerate(bank.entries):
        aug = RandomGlare(bank, p=1.0, source_gain=1000.0, pupil_radius=radius)
        out = aug(x)[0]
        rows.append(_row("RandomGlare 5×5 highlight", f"pupil {radius * 1e3:g} mm", out, (256, 256)))
        pictures[f"RandomGlare, pupil {radius * 1e3:g} mm"] = out[:, 256 - 100:256 + 100, 256 - 100:256 + 100]
    # per-batch cost, new default bank against the previous default (65² kernels), interleaved
    old = PSFBank(kernel_size=65, taper=0.5).build()
    batch = torch.rand(8, 3, 512, 512) * 0.3
    batch[..., 100:105, 100:105] = 1.0
    augs = {"default bank (161² kernels)": RandomGlare(bank, p=1.0), "previous bank (65² kernels)": RandomGlare(old, p=1.0)}
    times = {k: [] for k in augs}
    for k, a in augs.items():
        a(batch)
    for _ in range(repeats):
        for k, a in augs.items():
            t0 = time.perf_counter()
            a(batch)
            times[k].append(time.perf_counter() - t0)
    for k, t in times.items():
        rows.append(dict(case="RandomGlare 8×3×512² batch", setting=k, seconds=min(t), median_seconds=statistics.median(t)))
    return rows, pictures


def demo(tmp: Path) -> tuple[list[dict], dict]:
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "torchglare.cli", "demo", "--scene", "night", "--out", str(tmp / "demo")],
                   check=True, stdout=subprocess.DEVNULL)
    d = _png(tmp / "demo" / "night.png")
    grey = d.mean(0)
    row = dict(case="demo night", setting="CLI defaults", background=float(grey.median()),
               saturated_fraction=float((d.min(0).values >= 254.5 / 255).double().mean()), seconds=time.perf_counter() - t0)
    return [row], {"demo night": d}


def _plot(pictures: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(pictures)
    cols = min(4, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    for ax in axes.flat:
        ax.axis("off")
    for ax, (title, img) in zip(axes.flat, pictures.items()):
        ax.imshow(img.permute(1, 2, 0).clamp(0, 1).numpy(), interpolation="nearest")
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(v) -> str:
    if v is None or v == "":
        return ""
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", choices=("single", "random_glare", "demo"), nargs="*")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = p.parse_args()
    cases = args.only or ["single", "random_glare", "demo"]
    load0 = os.getloadavg()
    rows, pictures = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            r, pics = {"single": lambda: single(Path(tmp)), "random_glare": lambda: random_glare(args.repeats),
                       "demo": lambda: demo(Path(tmp))}[case]()
            rows += r
            pictures.update(pics)
            print(f"{case}: done", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    fields = ["case", "setting", "background", "saturated_radius", "fade_radius", "saturated_fraction", "contrast",
              "coherence", "glare_contrast", "seconds", "median_seconds"]
    with open(args.out / "depiction_goals.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    head = "| " + " | ".join(fields) + " |\n|" + "---|" * len(fields) + "\n"
    table = head + "".join("| " + " | ".join(_fmt(r.get(k)) for k in fields) + " |\n" for r in rows)
    md = (f"# Depiction goals (issue 10), measured on display values\n\n{platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, torch {torch.__version__}; load average {load0[0]:.2f} at the start, "
          f"{os.getloadavg()[0]:.2f} at the end. Command: `python -m benchmarks.depiction_goals`.\n\n"
          f"Goals (single source and RandomGlare): {GOALS}; demo night: median ≤ 0.35, ≤ 3 % saturated. "
          "Radii in display pixels; `background` is the median display value (demo: of the picture); "
          "`glare_contrast` the needle contrast of the display values minus the background. "
          "Seconds: the CLI call with a warm PSF cache (single, demo), or the best of the interleaved rounds "
          "(RandomGlare batch).\n\n" + table + "\n![pictures](depiction_goals.png)\n")
    (args.out / "depiction_goals.md").write_text(md)
    _plot(pictures, args.out / "depiction_goals.png")
    print(md)


if __name__ == "__main__":
    main()
