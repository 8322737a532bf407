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
* ``budget``: where the single source's needle contrast goes, stage by stage, on the display annulus
  (in process, ``Glare`` with the CLI's defaults, float64): the kernel's own contrast (luminance
  channel), :func:`~torchglare.spectral.depiction.needle_contrast`'s physical prediction at the
  texture's retinal radii, the stimulus with glare (the 3×3 source convolved, and the same light
  stamped at one pixel), and the display values of both.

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
    augs = {"default bank (161² kernels, sources as points)": RandomGlare(bank, p=1.0),
            "previous bank (65² kernels, sources as pixels)": RandomGlare(old, p=1.0, sources="pixels")}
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


def budget() -> tuple[list[dict], dict]:
    import math

    from torchglare import Glare
    from torchglare.analysis import needle_measure
    from torchglare.response import glare_response
    from torchglare.spectral.depiction import foveal_pitch, needle_contrast

    im = torch.full((3, 768, 768), 0.05, dtype=torch.float64)
    im[:, 383:386, 383:386] = 1e5
    g = Glare(math.radians(20.0), ref_black=None, ref_white=None, depiction="fovea", progress=False)
    display, info = g.forward_info(im)
    c = (384, 384)
    m = starburst_measure(display, c)
    lo, hi = m.annulus
    stim = info.stimulus[0].to(torch.float64)
    psf = info.psf
    kern = torch.cat([psf.lms, psf.rod]).to(torch.float64)
    size = kern.shape[-1]
    bg = stim[:, :40, :40].mean(dim=(-2, -1))
    light = (stim - bg[:, None, None]).sum(dim=(-2, -1))
    off = size // 2 - c[0]
    stamped = bg[:, None, None] + light[:, None, None] * kern[:, off:off + 768, off:off + 768] / kern.sum(dim=(-2, -1))[:, None, None]
    eye = info.plan.eye
    pitch = foveal_pitch(eye.focal_length, eye.refractive_index)
    radii = torch.linspace(lo, hi, 64, dtype=torch.float64)
    predicted = float(needle_contrast(eye, pitch)(radii).mean())

    def contrast(img, centre=c):
        return float(needle_measure(img, lo, min(hi, img.shape[-1] // 2 - 2) if centre is None else hi,
                                    centre=centre).mean_contrast)

    def shown(s):
        d = glare_response(s[None, :3], s[None, 3:], ref_black=info.ref_black, ref_white=info.ref_white,
                           encoding="linear", check_finite=False).clamp(0, 1)[0]
        return float(needle_measure(d.mean(0), lo, hi, centre=c).mean_contrast)

    y = lambda s: 0.5 * (s[0] + s[1])  # noqa: E731
    k_y = psf.luminance[0].to(torch.float64)
    setting = f"pupil {eye.pupil_radius * 1e3:.2f} mm, annulus {lo:.0f}–{hi:.0f} px"
    stages = [("kernel (luminance)", contrast(k_y, None)), ("physical model c(r) at the texture's radii", predicted),
              ("stimulus Y, 3×3 source convolved", contrast(y(stim))),
              ("stimulus Y, the same light stamped at one pixel", contrast(y(stamped))),
              ("display, convolved", shown(stim)), ("display, stamped", shown(stamped))]
    rows = [dict(case="contrast budget", setting=f"{name} ({setting})", contrast=v) for name, v in stages]
    ratio = stages[4][1] / stages[0][1]
    rows.append(dict(case="contrast budget", setting="kernel contrast the display goal 0.12 would need (convolved)",
                     contrast=0.12 / ratio))
    return rows, {}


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
    p.add_argument("--only", choices=("single", "random_glare", "demo", "budget"), nargs="*")
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = p.parse_args()
    cases = args.only or ["single", "random_glare", "demo", "budget"]
    load0 = os.getloadavg()
    rows, pictures = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for case in cases:
            r, pics = {"single": lambda: single(Path(tmp)), "random_glare": lambda: random_glare(args.repeats),
                       "demo": lambda: demo(Path(tmp)), "budget": budget}[case]()
            rows += r
            pictures.update(pics)
            print(f"{case}: done", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = "depiction_goals" if args.only is None else "depiction_goals_" + "_".join(cases)  # a subset keeps the full table
    fields = ["case", "setting", "background", "saturated_radius", "fade_radius", "saturated_fraction", "contrast",
              "coherence", "glare_contrast", "seconds", "median_seconds"]
    with open(args.out / f"{stem}.csv", "w", newline="") as f:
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
          "(RandomGlare batch).\n\n" + table + (f"\n![pictures]({stem}.png)\n" if pictures else ""))
    (args.out / f"{stem}.md").write_text(md)
    if pictures:
        _plot(pictures, args.out / f"{stem}.png")
    print(md)


if __name__ == "__main__":
    main()
