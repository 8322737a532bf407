"""Cost of a cached 1920×1080 frame of ``torchglare.Glare``, by stage, in units of one FFT, and the
error of the multi-resolution far field against the full-resolution convolution.

Two scenes (linear sRGB, cd/m²):

* ``night (demo)``: the night-driving scene of ``torchglare demo`` (:func:`torchglare.scenes.night_driving`,
  seed 0) at 1920×1080, ``Eye(3 mm)`` (the paper's night pupil), ``max_wavelengths=24``,
  ``max_window=129``, ``max_pupil_size=2048`` (the setting of issue 13): its lit road makes about
  640 000 pixels sources, so the kernel is continued by the smooth tail to ``2·max(H, W) − 1``;
* ``procedural``: a textured background around 1 cd/m² with 8 small sources of 1e4–1e5 cd/m², the
  default adapted eye and planner defaults (the easy case: a 449² kernel).

Each scene: one uncached call (a fresh on-disk cache folder: plan, spectral PSF, convolution,
response), then ``R`` rounds of the cached frame (the same module called again: the PSF, the plan
and the kernels' spectra in memory), each stage (the call's ``GlareInfo.timings``) in seconds and as a
ratio to the unit, timed in the same round right after the call:

* **unit**: one ``torch.fft.rfft2`` of one float32 channel of 1440×2250 (the unit of issue 13's goal,
  282 units at filing), median of 7;
* ``rfft2 padded ms``: one rfft2 of one channel at the padded size of the full-resolution
  convolution of the frame (:func:`~torchglare.pipeline.convolve.padded_size`,
  ``next_fast_len(H + r_y) × next_fast_len(W + r_x)``, the kernel cropped to ``2H − 1 × 2W − 1``), for scale.

The convolution stage is also timed, in the same round, without the multi-resolution split
(``add_glare(stim, psf.kernels, mask)``: full resolution, kernel spectra recomputed per call; in float32
by the near field's bright/dim split over the whole kernel, :class:`~torchglare.pipeline.near_field.NearField`).

Errors (once per scene, display values in [0, 1]): the output of the cached frame's convolution
(the multi-resolution split where the planner's tail allows it) against the full-resolution float32
convolution (the bright/dim split at full resolution) and against the full-resolution float64
convolution (the truth both approximate), the same PSF, source threshold and reference white; pixels
more than 1/255 off; energy per channel of the convolution against the full-resolution float64 one.

    python -m benchmarks.pipeline_cost [--quick] [--rounds R] [--out DIR]

Writes ``pipeline_cost.{md,csv}`` to ``--out`` (default ``benchmarks/results``).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import gc
import math
import os
import statistics
import tempfile
import time
from pathlib import Path

import torch

from torchglare import Glare
from torchglare.eye import Eye
from torchglare.pipeline.convolve import padded_size
import torchglare.pipeline.strided_sample as sampling
from torchglare.pipeline.far_field import FarFieldConvolution
from torchglare.pipeline.near_field import NearField
from torchglare.pipeline.sources import add_glare
from torchglare.response.colour import mix_channels
from torchglare.scenes import night_driving

from .spectral_cost import RESULTS, machine, measure

FOV = math.radians(60.0)
SOURCES = (  # (row, column, half size in px, luminance cd/m²), at 1920×1080
    (610, 820, 1, 1e5), (610, 900, 1, 1e5),  # a pair of headlights
    (300, 240, 1, 3e4), (330, 700, 1, 3e4), (345, 1150, 1, 2e4), (360, 1600, 1, 2e4),  # street lights
    (760, 1400, 0, 1e4), (880, 420, 0, 1e4),  # specular highlights
)
UNIT = (1440, 2250)
STAGES = ("total", "plan", "psf", "convolve", "response")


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


def scenes(quick: bool) -> list[tuple[str, torch.Tensor, float, dict]]:
    h, w = (270, 480) if quick else (1080, 1920)
    capped = dict(max_wavelengths=3, max_pupil_size=128, max_window=15) if quick else {}
    night = night_driving(h, w, seed=0)
    demo = dict(eye=Eye(3e-3), max_wavelengths=3 if quick else 24, max_window=15 if quick else 129,
                max_pupil_size=128 if quick else 2048)
    return [("night (demo)", night.image[None], night.field_of_view, demo), ("procedural", frame(h, w), FOV, capped)]


def call(module: Glare, img: torch.Tensor, **kw):
    """``(display, info)`` of one call: ``forward_info`` where the module has it, else ``last_info``."""
    if hasattr(type(module), "forward_info"):
        return module.forward_info(img, **kw)
    out = module(img, **kw)
    return out, module.last_info


def _median_time(fn, repeats: int = 7) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def units(h: int, w: int, m: int) -> tuple[float, float, tuple[int, int]]:
    """Median seconds of one rfft2 of the goal's 1440×2250 plane and of one frame channel padded for ``m``."""
    ry, rx = min(m // 2, h - 1), min(m // 2, w - 1)
    padded = padded_size(h, w, ry, rx)
    unit_plane, frame_plane = torch.rand(*UNIT), torch.rand(h, w)
    unit = _median_time(lambda: torch.fft.rfft2(unit_plane))
    pad = _median_time(lambda: torch.fft.rfft2(frame_plane, s=padded), repeats=3)
    return unit, pad, padded


def fft_floor(module: Glare, channels: int) -> tuple[float, str]:
    """Median seconds of the transforms alone of the module's prepared convolution, one plane at a time as it runs
    them, and what they are: the near field's two forward and one inverse ``rfft2`` per channel (one forward
    where it fell back to float64, or for a full-resolution :class:`KernelSpectrum`; its bright part's is
    skipped in a channel with no light above the level, counted here), plus the far field's coarse pair."""
    conv = next(iter(module.plans.kernels.entries.values()))[1]

    def near_field(near: NearField) -> tuple:
        return (near.full64.padded, 1) if near.full64 is not None else (near.full.padded, 2)

    pairs = []  # (padded size, forward transforms per channel)
    if isinstance(conv, FarFieldConvolution):
        pairs += [near_field(conv.near), (conv.coarse.padded, 1)]
    elif isinstance(conv, NearField):
        pairs.append(near_field(conv))
    else:
        pairs.append((conv.padded, 1))
    planes = [(torch.rand(*p), n) for p, n in pairs]
    specs = [torch.fft.rfft2(x) for x, _ in planes]

    def transforms():
        for (x, n), sp in zip(planes, specs):
            for _ in range(channels):
                for _ in range(n):
                    torch.fft.rfft2(x)
                torch.fft.irfft2(sp, s=x.shape)

    what = " + ".join(f"{channels}×({n} rfft2 + 1 irfft2) at {x.shape[0]}×{x.shape[1]}" for x, n in planes)
    return _median_time(transforms, repeats=3), what


def _inputs(module: Glare, img: torch.Tensor, info):
    """The convolution's inputs of the call ``info`` tells of: stimulus ``(1, 4, H, W)`` and source mask."""
    stim = mix_channels(module.response.rgb_to_stimulus.to(torch.float32), img * module.exposure)
    mask = (module.adapt(img)[0] >= info.threshold).to(stim.dtype)
    return stim, mask


def errors(module: Glare, info, img: torch.Tensor, fov: float, kwargs: dict) -> dict:
    """Display and energy errors of the cached frame's convolution against the full-resolution ones."""
    psf = info.psf
    plain = dataclasses.replace(psf, info={k: v for k, v in psf.info.items() if k != "tail"})  # no split
    same = dict(kwargs, ref_white=info.ref_white, progress=False)

    def display(p, dtype):
        g = Glare(fov, **same).to(dtype)
        return call(g, img.to(dtype), psf=p.to(dtype=dtype), threshold=info.threshold)[0].double()

    split, full32, full64 = display(psf, torch.float32), display(plain, torch.float32), display(plain, torch.float64)
    # the cached frame as the module gives it (its automatic white from a strided subsample) against the float64
    # full-resolution convolution with the white that every pixel gives (strided_sample off)
    frame_out = call(module, img)[0].double()
    whole = sampling.SAMPLE_PIXELS
    sampling.SAMPLE_PIXELS = 1 << 62
    try:
        white_all = call(module, img)[1].ref_white
    finally:
        sampling.SAMPLE_PIXELS = whole
    same["ref_white"] = white_all
    truth_all = display(plain, torch.float64)
    stim, mask = _inputs(module, img, info)
    ours = add_glare(stim, psf, mask).double().sum((-2, -1))
    truth = add_glare(stim.double(), plain.to(dtype=torch.float64), mask.double()).sum((-2, -1))
    src = (stim * mask).double().sum((-2, -1))
    conv = module.plans.kernels.entries
    used = next(iter(conv.values()))[1] if conv else None
    near = "float32, the bright light's core in float64 on tiles"
    if isinstance(used, FarFieldConvolution) and used.near.full64 is not None:
        near = "float64"
    full = "none (full resolution" + (", float32 with the bright light's core in float64 on tiles)"
                                      if isinstance(used, NearField) and used.full64 is None else ")")
    out = {"split": f"{used.split}, near field {near}" if isinstance(used, FarFieldConvolution) else full,
           "energy": float(((ours - truth).abs() / src).max())}
    out["white"], out["white_all"] = float(info.ref_white), float(white_all)
    for name, x, ref in (("vs_full32", split, full32), ("vs_full64", split, full64), ("full32_vs_full64", full32, full64),
                         ("auto_vs_full64", frame_out, truth_all)):
        d = (x - ref).abs().amax(-3)
        out[f"max_{name}"] = float(d.max()) * 255
        out[f"over_{name}"] = int((d > 1 / 255).sum())
    return out


def run(quick: bool, rounds: int) -> tuple[list[dict], list[dict]]:
    tmp = Path(tempfile.mkdtemp(prefix="torchglare-pipeline-cost-"))
    old_env = os.environ.get("TORCHGLARE_CACHE")
    rows, metas = [], []
    try:
        os.environ["TORCHGLARE_CACHE"] = str(tmp / "warmup")
        Glare(FOV, max_wavelengths=3, max_pupil_size=256, progress=False)(frame(135, 240))
        gc.freeze()
        for name, img, fov, kwargs in scenes(quick):
            os.environ["TORCHGLARE_CACHE"] = str(tmp / name.split()[0])
            module = Glare(fov, progress=False, **kwargs)
            (_, info), dt, peak, base, load = measure(lambda: call(module, img))
            m = info.psf.out.size
            print(f"{name}: uncached {dt:.1f} s ({info.timings})", flush=True)
            rows.append(dict(scene=name, mode="uncached", total_s=dt, **{f"{k}_s": v for k, v in info.timings.items()},
                             peak_mb=peak, load1=load))
            stim, mask = _inputs(module, img, info)
            for rnd in range(rounds):
                (_, cached), dt, peak, base, load = measure(lambda: call(module, img))
                row = dict(scene=name, mode="cached", round=rnd + 1, total_s=dt,
                           **{f"{k}_s": v for k, v in cached.timings.items()}, peak_mb=peak, load1=load)
                t0 = time.perf_counter()
                add_glare(stim, info.psf.kernels, mask)  # today's: full resolution, spectrum per call
                row["convolve_full_s"] = time.perf_counter() - t0
                unit, pad, padded = units(*img.shape[-2:], m)
                floor, floor_what = fft_floor(module, stim.shape[-3])
                row.update(unit_ms=unit * 1e3, padded_ms=pad * 1e3, ffts_s=floor)
                for k in STAGES + ("convolve_full", "ffts"):
                    row[f"{k}_x"] = row[f"{k}_s"] / unit
                rows.append(row)
                print(f"  round {rnd + 1}: {dt:.3f} s, {row['total_x']:.1f} units; convolve {row['convolve_s']:.3f} s "
                      f"(full resolution {row['convolve_full_s']:.3f} s), unit {unit * 1e3:.1f} ms, load {load:.2f}", flush=True)
            meta = dict(scene=name, ffts=floor_what, shape=tuple(img.shape), kernel=m, computed=info.plan.out.size, padded=padded,
                        sources=int(info.source_pixels), threshold=info.threshold, adaptation=info.adaptation,
                        pupil_mm=info.plan.eye.pupil_radius * 1e3, grid=info.plan.grid.size,
                        wavelengths=info.plan.wavelength_count, supersample=info.plan.supersample)
            meta.update(errors(module, cached, img, fov, kwargs))
            print(f"  errors: {meta}", flush=True)
            metas.append(meta)
            del module
            gc.collect()
    finally:
        if old_env is None:
            os.environ.pop("TORCHGLARE_CACHE", None)
        else:
            os.environ["TORCHGLARE_CACHE"] = old_env
    return rows, metas


COLS = ("scene", "mode", "round", "total_s", "plan_s", "psf_s", "convolve_s", "response_s", "convolve_full_s", "ffts_s",
        "unit_ms", "padded_ms", "total_x", "plan_x", "convolve_x", "response_x", "convolve_full_x", "ffts_x", "peak_mb",
        "load1")


def write(out_dir: Path, rows: list[dict], metas: list[dict], header: str) -> str:
    out_dir.mkdir(parents=True, exist_ok=True)
    with open(out_dir / "pipeline_cost.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=COLS, extrasaction="ignore")
        wr.writeheader()
        wr.writerows(rows)
    lines = ["# Glare on a 1080p frame: cost of a cached frame by stage, and the far field's error", "", header, "",
             f"Unit: one `torch.fft.rfft2` of a float32 {UNIT[0]}×{UNIT[1]} plane (issue 13's unit), median of 7, timed in "
             "each round right after the call; 'rfft2 padded' is one channel of the frame at the padded size of the "
             "full-resolution convolution. 'convolve (full res.)' is the convolution without the multi-resolution split (full resolution, FFT size H + r, float32 by the near field's bright/dim split, the kernel spectra computed per call), timed in "
             "the same round. 'FFTs alone' are the transforms of the prepared convolution by themselves, one plane at a "
             "time (what they are is under each table): the part of the convolution that no rearrangement removes. On this shared 2-core machine one call can take several times another: the best of the rounds "
             "(each column at its fastest, ratios of those) is the reproducible figure, the median what a loaded machine "
             "gives.", ""]
    for meta in metas:
        sel = [r for r in rows if r["scene"] == meta["scene"] and r["mode"] == "cached"]
        first = next(r for r in rows if r["scene"] == meta["scene"] and r["mode"] == "uncached")
        lines += [f"## {meta['scene']}", "",
                  f"Frame {meta['shape'][-1]}×{meta['shape'][-2]}: {meta['sources']} source pixels above "
                  f"{meta['threshold']:.3g} cd/m², adaptation {meta['adaptation']:.3g} cd/m², pupil radius "
                  f"{meta['pupil_mm']:.3g} mm; kernel {meta['kernel']}² ({meta['computed']}² computed from a "
                  f"{meta['grid']}² pupil grid, K = {meta['wavelengths']}, s = {meta['supersample']}); full-resolution "
                  f"convolution padded to {meta['padded'][0]}×{meta['padded'][1]}. Split: {meta['split']}. Uncached "
                  f"call {first['total_s']:.1f} s (PSF {first['psf_s']:.1f} s).", "",
                  "| cached frame | total s | plan s | convolve s | response s | convolve (full res.) s | FFTs alone s | unit ms "
                  "| rfft2 padded ms | total ×unit | plan ×unit | convolve ×unit | response ×unit | convolve (full res.) ×unit "
                  "| FFTs alone ×unit | peak MiB | load |",
                  "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for label, pick in (("best", min), ("median", statistics.median)):
            v = {k: pick([r[k] for r in sel]) for k in COLS[3:]}
            if pick is min:
                for k in ("total", "plan", "convolve", "response", "convolve_full", "ffts"):
                    v[f"{k}_x"] = v[f"{k}_s"] / (v["unit_ms"] * 1e-3)
            lines.append(f"| {label} of {len(sel)} | " + " | ".join(f"{v[k]:.3g}" for k in (
                "total_s", "plan_s", "convolve_s", "response_s", "convolve_full_s", "ffts_s", "unit_ms", "padded_ms",
                "total_x", "plan_x", "convolve_x", "response_x", "convolve_full_x", "ffts_x", "peak_mb", "load1")) + " |")
        lines += ["", f"FFTs alone: {meta['ffts']}."]
        lines += ["", "Errors of the cached frame's output (max over pixels and RGB of |Δ display|, in 1/255 of display "
                  "white; pixels more than 1/255 off):", "",
                  "| against | max Δ ×255 | pixels > 1/255 |", "|---|---:|---:|",
                  f"| full resolution, float32 | {meta['max_vs_full32']:.3g} | {meta['over_vs_full32']} |",
                  f"| full resolution, float64 | {meta['max_vs_full64']:.3g} | {meta['over_vs_full64']} |",
                  f"| (full resolution: float32 against float64) | {meta['max_full32_vs_full64']:.3g} | {meta['over_full32_vs_full64']} |",
                  f"| full resolution, float64, reference white from every pixel ({meta['white_all']:.4g} cd/m²; the "
                  f"cached frame's from a strided subsample: {meta['white']:.4g}) | {meta['max_auto_vs_full64']:.3g} | "
                  f"{meta['over_auto_vs_full64']} |",
                  "", f"Energy of the convolution per channel against the full-resolution float64 one: max |Δ Σ| / Σ sources "
                  f"= {meta['energy']:.2g}.", ""]
    text = "\n".join(lines) + "\n"
    (out_dir / "pipeline_cost.md").write_text(text)
    return text


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="480×270 frames and capped plans, one round (smoke run)")
    ap.add_argument("--rounds", type=int, default=None, help="cached rounds per scene (default 5, --quick 1)")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    rounds = args.rounds or (1 if args.quick else 5)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    rows, metas = run(args.quick, rounds)
    load1 = os.getloadavg()
    header = (f"{machine()}. Wall clock{' (--quick: small frames, capped plans, not meaningful)' if args.quick else ''}; "
              f"load average (1/5/15 min) {load0[0]:.2f}/{load0[1]:.2f}/{load0[2]:.2f} at the start, "
              f"{load1[0]:.2f}/{load1[1]:.2f}/{load1[2]:.2f} at the end; the run took {time.perf_counter() - t0:.0f} s. "
              "Command: `python -m benchmarks.pipeline_cost" + (" --quick" if args.quick else "") + "`.")
    print(write(args.out, rows, metas, header))


if __name__ == "__main__":
    main()
