"""Continued needles against needles computed on the larger window (issue 10 item 2).

    python -m benchmarks.needle_continuation          # 1 mm and 3 mm pupils, about 2 minutes

For each pupil, one spectral PSF (400–700 nm every 5 nm, Ochoa + Chirp-Z) is propagated onto a
301-pixel window at the fovea's pitch, and the same propagations give its central 61 pixels
(``spectral_psf(also=...)``). The 61-pixel texture is continued to 301 pixels
(:func:`~torchglare.spectral.depiction.continue_texture` with the eye's
:func:`~torchglare.spectral.depiction.needle_contrast`) and compared, annulus by annulus, with the
texture computed on the 301-pixel window: needle contrast, radial coherence and width across
(:func:`~torchglare.analysis.needle_measure`). Goal: contrast within 30 %.

Writes ``needle_continuation.{md,csv,png}`` to ``--out`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import time
from pathlib import Path

import torch

from torchglare import optics, spectral
from torchglare.analysis import needle_measure
from torchglare.eye import Eye
from torchglare.spectral.depiction import continue_texture, foveal_pitch, needle_contrast, needle_texture, ring_means

BIG, SMALL = 301, 61
ANNULI = ((32, 60), (60, 100), (100, 145))


def kernels(a: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Luminance kernels ``(301, 301)`` and ``(61, 61)`` at the foveal pitch for pupil radius ``a``."""
    p = foveal_pitch()
    width = BIG * p
    dx = 400e-9 / 1.4 * 20e-3 / (2.2 * width)  # the Chirp-Z field of view holds 2.2× the window
    n = int(math.ceil(2.2 * a / dx / 2)) * 2
    big, small = spectral.spectral_psf(Eye(a), optics.Grid(n, n * dx), out=optics.Grid(BIG, width),
                                       wavelengths=spectral.wavelength_samples(400e-9, 700e-9, 5e-9), supersample=2,
                                       check_sampling="ignore", progress=False,
                                       also=((optics.Grid(SMALL, SMALL * p), 2),))
    return big.luminance[0].double(), small.luminance.double()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    args = p.parse_args()
    load0 = os.getloadavg()
    rows, pictures = [], []
    for a in (1e-3, 3e-3):
        t0 = time.perf_counter()
        big, small = kernels(a)
        seconds = time.perf_counter() - t0
        t_big = needle_texture(big)
        cont = continue_texture(needle_texture(small), BIG, needle_contrast(Eye(a), foveal_pitch()))[0]
        for lo, hi in ANNULI:
            g, r = needle_measure(cont, lo, hi), needle_measure(t_big, lo, hi)
            rows.append(dict(pupil_mm=a * 1e3, annulus_px=f"{lo}–{hi}", contrast=float(g.mean_contrast),
                             contrast_computed=float(r.mean_contrast),
                             contrast_ratio=float(g.mean_contrast / r.mean_contrast),
                             coherence=float(g.mean_coherence), coherence_computed=float(r.mean_coherence),
                             width_px=float(g.mean_width), width_computed_px=float(r.mean_width)))
        pictures.append((a, big, ring_means(big[None])[0] * cont))
        print(f"{a * 1e3:g} mm: done ({seconds:.0f} s, the PSF cache on disk included)", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    fields = list(rows[0])
    with open(args.out / "needle_continuation.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    fmt = lambda v: f"{v:.3g}" if isinstance(v, float) else str(v)  # noqa: E731
    table = "| " + " | ".join(fields) + " |\n|" + "---|" * len(fields) + "\n" + "".join(
        "| " + " | ".join(fmt(r[k]) for k in fields) + " |\n" for r in rows)
    md = (f"# Continued needles against needles computed on the larger window\n\n{platform.machine()}, "
          f"{os.cpu_count()} cores, torch {torch.__version__}; load average {load0[0]:.2f} at the start. Command: "
          "`python -m benchmarks.needle_continuation`.\n\nThe 61-pixel foveal texture continued to 301 pixels against "
          "the texture computed on 301 pixels (fovea pitch, 400–700 nm every 5 nm); contrast, coherence and width "
          "across are the needle measure's annulus means (widths in pixels). Goal: contrast within 30 %.\n\n"
          + table + "\n![continued against computed](needle_continuation.png)\n")
    (args.out / "needle_continuation.md").write_text(md)
    _plot(pictures, args.out / "needle_continuation.png")
    print(md)


def _plot(pictures, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(pictures), 2, figsize=(10, 5 * len(pictures)), squeeze=False)
    for row, (a, big, cont) in zip(axes, pictures):
        top = float(torch.log10(big.max()))
        for ax, img, title in ((row[0], big, "computed on 301²"), (row[1], cont, f"{SMALL}² continued")):
            ax.imshow(torch.log10(img.clamp_min(1e-30)).numpy(), cmap="gray", vmin=top - 5, vmax=top)
            ax.set_title(f"{a * 1e3:g} mm pupil: {title} (log, 5 decades)", fontsize=9)
            ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    main()
