"""End-to-end cost of ``torchglare.Glare`` on a 1920×1080 HDR frame, by stage, in units of one FFT.

A procedural night frame (linear sRGB, cd/m²): a textured background around 1 cd/m² (0.3–3) with
a few small white sources of 1e4–1e5 cd/m² (headlights, street lights, highlights). It goes
through ``Glare(field_of_view=60°)`` (default eye adapted to the frame, D65 sources, Ochoa + CZT,
planner defaults) in three modes:

* ``uncached``: a fresh module and an empty on-disk cache (``TORCHGLARE_CACHE`` → a new temporary
  folder): plan, spectral PSF, convolution, response;
* ``disk cache``: a fresh module, the PSF read from the cache folder the uncached run filled;
* ``in memory``: the same module called again (the PSF held by the module).

Each stage (``Glare.forward_info(...)[1].timings``: plan, psf, convolve, response) is given in seconds and as a
ratio to one ``torch.fft.rfft2`` of one channel of the frame zero-padded to the size
``fft_convolve`` pads to (``next_fast_len(H + M − 1) × next_fast_len(W + M − 1)``, M the kernel
size), timed in the same round (median of 7). Rounds interleave the modes. Memory: the peak RSS
(``VmHWM`` after ``echo 5 > /proc/self/clear_refs``) during the call, absolute and above the RSS
before it. Errors: each mode's output against the uncached one (should be 0: the cache is exact)
and against a float64 evaluation of the same pipeline with the same PSF; the header gives the
energy balance of the convolution.

    python -m benchmarks.pipeline_cost [--quick] [--rounds R] [--out DIR]

Writes ``pipeline_cost.{md,csv}`` to ``--out`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import csv
import gc
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

import torch
from tqdm.auto import tqdm

from torchglare import Glare
from torchglare.optics.czt import next_fast_len
from torchglare.pipeline import fft_convolve
from torchglare.response import rgb_to_stimulus

from .spectral_cost import RESULTS, machine, measure

FOV = math.radians(60.0)
SOURCES = (  # (row, column, half size in px, luminance cd/m²), at 1920×1080
    (610, 820, 1, 1e5), (610, 900, 1, 1e5),  # a pair of headlights
    (300, 240, 1, 3e4), (330, 700, 1, 3e4), (345, 1150, 1, 2e4), (360, 1600, 1, 2e4),  # street lights
    (760, 1400, 0, 1e4), (880, 420, 0, 1e4),  # specular highlights
)
MODES = ("uncached", "disk cache", "in memory")


def frame(height: int = 1080, width: int = 1920, seed: int = 0) -> torch.Tensor:
    """``(1, 3, H, W)`` float32 linear sRGB in cd/m²: background 0.3–3 cd/m², white sources 1e4–1e5."""
    g = torch.Generator().manual_seed(seed)
    noise = torch.randn(1, 1, height // 8 + 1, width // 8 + 1, generator=g, dtype=torch.float64)
    noise = torch.nn.functional.interpolate(noise, size=(height, width), mode="bilinear", align_corners=False)
    ramp = torch.linspace(0.3, -0.3, height, dtype=torch.float64)[:, None]  # brighter towards the top
    lum = torch.exp((0.35 * noise + ramp).clamp(-1.2, 1.1))
    tint = torch.tensor([1.0, 0.95, 0.85], dtype=torch.float64)[:, None, None]
    img = lum * tint
    sy, sx = height / 1080, width / 1920
    for r, c, h, level in SOURCES:
        r, c = int(r * sy), int(c * sx)
        img[..., r - h : r + h + 1, c - h : c + h + 1] = level
    return img.to(torch.float32)


def fft_unit(h: int, w: int, m: int, repeats: int = 7) -> tuple[float, float, tuple[int, int]]:
    """Median seconds of one rfft2 of a padded ``H × W`` plane, and of the 4-channel stimulus stack."""
    ph, pw = next_fast_len(h + m - 1), next_fast_len(w + m - 1)
    plane = torch.rand(h, w)
    stack4 = torch.rand(1, 4, h, w)
    torch.fft.rfft2(plane, s=(ph, pw)), torch.fft.rfft2(stack4, s=(ph, pw))  # plans and first-touch pages
    one, four = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        torch.fft.rfft2(plane, s=(ph, pw))
        one.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        torch.fft.rfft2(stack4, s=(ph, pw))
        four.append(time.perf_counter() - t0)
    return statistics.median(one), statistics.median(four), (ph, pw)


def energy_balance(image: torch.Tensor, module: Glare, info) -> float:
    """max over channels of |Σ glared − (Σ stimulus − outside·Σ sources)| / Σ stimulus, float64."""
    stim = torch.cat(rgb_to_stimulus(image.double()), dim=-3)
    y = module.adapt(image)[0]
    mask = (y >= info.threshold).double()
    src = stim * mask
    glared = fft_convolve(src, info.psf.kernels.double()) + (stim - src)
    expect = stim.sum(dim=(-2, -1)) - info.psf.outside.double() * src.sum(dim=(-2, -1))
    return float(((glared.sum(dim=(-2, -1)) - expect).abs() / stim.sum(dim=(-2, -1))).max())


def run(quick: bool, rounds: int) -> tuple[list[dict], dict]:
    h, w = (270, 480) if quick else (1080, 1920)
    kwargs = dict(max_wavelengths=3, max_pupil_size=128, max_window=15) if quick else {}
    img = frame(h, w)
    tmp = Path(tempfile.mkdtemp(prefix="torchglare-pipeline-cost-"))
    old_env = os.environ.get("TORCHGLARE_CACHE")
    rows, meta = [], {}
    try:
        # warm-up: imports, colour-science tables, FFT plans (its own cache folder)
        os.environ["TORCHGLARE_CACHE"] = str(tmp / "warmup")
        Glare(FOV, max_wavelengths=3, max_pupil_size=128, progress=False)(frame(h // 4, w // 4))
        gc.freeze()  # the long-lived objects of the imports: measure()'s gc.collect() then skips them
        outputs = {}
        with tqdm(total=rounds * len(MODES), unit="call") as bar:
            for rnd in range(rounds):
                folder = tmp / f"round{rnd}"
                os.environ["TORCHGLARE_CACHE"] = str(folder)
                module = Glare(FOV, progress=False, **kwargs)
                for mode in MODES:
                    bar.set_description(f"round {rnd + 1}: {mode}")
                    if mode == "disk cache":
                        module = Glare(FOV, progress=False, **kwargs)
                    (out, info), dt, peak, base, load = measure(lambda: module.forward_info(img))
                    m = info.psf.out.size
                    unit1, unit4, padded = fft_unit(h, w, m)
                    ref = outputs.setdefault("uncached", out) if mode == "uncached" and rnd == 0 else outputs["uncached"]
                    row = dict(round=rnd + 1, mode=mode, total_s=dt, **{f"{k}_s": v for k, v in info.timings.items()},
                               rfft2_ms=unit1 * 1e3, rfft2_4ch_ms=unit4 * 1e3, peak_mb=peak, peak_over_base_mb=peak - base,
                               diff_vs_uncached=float((out - ref).abs().max()), load1=load)
                    for k in ("total", "plan", "psf", "convolve", "response"):
                        row[f"{k}_x_fft"] = row[f"{k}_s"] / unit1
                    rows.append(row)
                    bar.update(1)
                if rnd == 0:
                    plan, psf = info.plan, info.psf
                    bar.set_description("float64 reference")
                    # the same PSF and the same reference white (the automatic one depends on the plan)
                    same = dict(kwargs, ref_white=info.ref_white)
                    ref64 = Glare(FOV, progress=False, **same).double()(img.double(), psf=psf)
                    err64 = float((outputs["uncached"].double() - ref64).abs().max())
                    meta = dict(shape=tuple(img.shape), padded=padded, kernel=m, plan=plan.summary(),
                                sources=int(info.source_pixels), adaptation=info.adaptation,
                                threshold=info.threshold, pupil_mm=plan.eye.pupil_radius * 1e3,
                                err64=err64, energy=energy_balance(img, module, info), wavelengths=plan.wavelength_count,
                                grid=plan.grid.size, supersample=plan.supersample, computed=plan.out.size)
        for r in rows:
            r["err_vs_float64"] = meta["err64"]
    finally:
        if old_env is None:
            os.environ.pop("TORCHGLARE_CACHE", None)
        else:
            os.environ["TORCHGLARE_CACHE"] = old_env
    return rows, meta


COLS = ("round", "mode", "total_s", "plan_s", "psf_s", "convolve_s", "response_s", "rfft2_ms", "rfft2_4ch_ms", "total_x_fft",
        "plan_x_fft", "psf_x_fft", "convolve_x_fft", "response_x_fft", "peak_mb", "peak_over_base_mb", "diff_vs_uncached",
        "err_vs_float64", "load1")


def write(out_dir: Path, rows: list[dict], meta: dict, header: str) -> str:
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "pipeline_cost.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=COLS, extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows)
    b, _, hh, ww = meta["shape"]
    lines = ["# Glare on a frame: end-to-end cost by stage", "", header, "",
             f"Frame {b}×3×{hh}×{ww} float32 (procedural night scene: background 0.3–3 cd/m², {len(SOURCES)} white sources "
             f"1e4–1e5 cd/m²; {meta['sources']} source pixels above the threshold {meta['threshold']:.3g} cd/m², adaptation "
             f"{meta['adaptation']:.3g} cd/m², pupil radius {meta['pupil_mm']:.3g} mm). `Glare(field_of_view=60°)`, defaults. "
             f"Kernel {meta['kernel']}² px ({meta['computed']}² computed" +
             (", the smooth ensemble-mean tail beyond" if meta['kernel'] > meta['computed'] else "") +
             f"; N = {meta['grid']}, K = {meta['wavelengths']}, s = {meta['supersample']}); the "
             f"convolution pads to {meta['padded'][0]}×{meta['padded'][1]}. Unit: one `torch.fft.rfft2` of one channel at "
             "that size, median of 7, timed in the same round right after the call (its 4-channel stimulus stack: the "
             "rfft2 4ch column).", "",
             f"Errors: each output against the round's-first uncached output ('Δ uncached', the cache is exact when 0) "
             f"and against a float64 run of the same pipeline with the same PSF: max |Δ display| = {meta['err64']:.2g} "
             f"(display values in [0, 1]; {meta['err64'] * 255:.2g} of an 8-bit step). Energy balance of the "
             f"convolution (float64): max over L, M, S, rod of |Σ out − (Σ in − outside·Σ sources)| / Σ in = "
             f"{meta['energy']:.2g}.", "",
             "Each round runs uncached, disk cache, in memory. On this shared 2-core machine a 2-thread op stalls "
             "whenever another process holds a core, so one call can take several times another; the best of the "
             "rounds (each stage and the FFT unit taken at their fastest, ratios of those) is the reproducible figure, "
             "the median shows what a loaded machine gives.", ""]
    for label, pick in (("Best of the rounds", min), ("Median of the rounds", statistics.median)):
        lines += [f"{label}:", "",
                  "| mode | total s | plan s | psf s | convolve s | response s | rfft2 ms | total ×fft | plan ×fft "
                  "| psf ×fft | convolve ×fft | response ×fft | peak MiB | +MiB |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for mode in MODES:
            sel = [r for r in rows if r["mode"] == mode]
            v = {k: pick([r[k] for r in sel]) for k in COLS if k not in ("round", "mode")}
            if pick is min:  # ratios of the fastest stage to the fastest unit
                for k in ("total", "plan", "psf", "convolve", "response"):
                    v[f"{k}_x_fft"] = v[f"{k}_s"] / (v["rfft2_ms"] * 1e-3)
            lines.append(f"| {mode} | " + " | ".join(f"{v[k]:.3g}" for k in (
                "total_s", "plan_s", "psf_s", "convolve_s", "response_s", "rfft2_ms", "total_x_fft", "plan_x_fft",
                "psf_x_fft", "convolve_x_fft", "response_x_fft", "peak_mb", "peak_over_base_mb")) + " |")
        lines.append("")
    lines += ["Every call:", "", "| round | mode | total s | plan s | psf s | convolve s | response s | rfft2 ms "
              "| rfft2 4ch ms | total ×fft | peak MiB | +MiB | Δ uncached | Δ float64 | load |",
              "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['round']} | {r['mode']} | " + " | ".join(f"{r[k]:.3g}" for k in (
            "total_s", "plan_s", "psf_s", "convolve_s", "response_s", "rfft2_ms", "rfft2_4ch_ms", "total_x_fft", "peak_mb",
            "peak_over_base_mb", "diff_vs_uncached", "err_vs_float64", "load1")) + " |")
    lines += ["", "The plan of the frame's brightest source:", "", "```", meta["plan"], "```"]
    text = "\n".join(lines) + "\n"
    (out_dir / "pipeline_cost.md").write_text(text)
    return text


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a 480×270 frame and a capped plan, one round (smoke run)")
    ap.add_argument("--rounds", type=int, default=None, help="rounds of the three modes (default 5, --quick 1)")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    rounds = args.rounds or (1 if args.quick else 5)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    rows, meta = run(args.quick, rounds)
    load1 = os.getloadavg()
    header = (f"{machine()}. Wall clock{' (--quick: small frame, capped plan, not meaningful)' if args.quick else ''}; load "
              f"average (1/5/15 min) {load0[0]:.2f}/{load0[1]:.2f}/{load0[2]:.2f} at the start, "
              f"{load1[0]:.2f}/{load1[1]:.2f}/{load1[2]:.2f} at the end; the run took {time.perf_counter() - t0:.0f} s. "
              "Command: `python -m benchmarks.pipeline_cost" + (" --quick" if args.quick else "") + "`.")
    print(write(args.out, rows, meta, header))


if __name__ == "__main__":
    main()
