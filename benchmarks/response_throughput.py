"""Throughput of the response stage (GlareResponse) against a Reinhard tone map, same frame, same run.

    python benchmarks/response_throughput.py                 # 1920×1080 float32, eager + torch.compile
    python benchmarks/response_throughput.py --threads 1 --clock cpu     # robust on a shared machine
    python benchmarks/response_throughput.py --no-compile --repeats 10

Every candidate runs once per round, the rounds interleaved, so that a load change on the machine
hits all of them alike; the table quotes the fastest round (and the median) and each row's ratio to
the Reinhard row of the same mode (eager or compiled; forward or forward+backward). Every row also
carries its error against a float64 evaluation of the same operation (for forward+backward rows,
the error of the gradient), and the table's header gives the brightness fit's worst-case error at
the exact levels of Eq. 15 (``brightness_levels``, float64).

Eagerly on the CPU, ``GlareResponse.forward`` of float32 stimulus without gradient takes the one-pass
frame (``torchglare/response/one_pass.py``: cache-sized pixel blocks, the brightness functions by a chord
table); the row "exact path" times the same call with an input that requires grad (forward only), which
takes the exact brightness functions and full-frame passes, as every call did before the one pass. The
frame's luminances are independent per pixel (log-uniform), the worst case for the table's gathers.

The reference tone map is Reinhard et al.'s global photographic operator (2002, Eqs. 1–4): luminance
Y from Rec. 709 weights, log-average luminance, key 0.18, L_white = the frame's brightest scaled
luminance, colour kept by the ratio out/Y; linear output, like GlareResponse's.

Writes ``<name>.{md,csv,png}`` to ``--out`` (defaults: ``response_throughput``, ``benchmarks/results``).
On a machine shared with other work, ``--threads 1 --clock cpu`` measures the process's own CPU
time, which the other load does not inflate.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

from torchglare.response import GlareResponse, brightness, brightness_levels, rgb_to_stimulus

REC709 = (0.2126, 0.7152, 0.0722)


def reinhard(rgb: torch.Tensor, key: float = 0.18, eps: float = 1e-6) -> torch.Tensor:
    """Reinhard et al. (2002) global operator on linear RGB ``(*, 3, H, W)``."""
    w = torch.tensor(REC709, dtype=rgb.dtype, device=rgb.device).view(3, 1, 1)
    lum = (rgb * w).sum(dim=-3, keepdim=True)
    log_avg = torch.exp(torch.log(lum.clamp_min(0) + eps).mean(dim=(-2, -1), keepdim=True))
    scaled = (key / log_avg) * lum
    white2 = scaled.amax(dim=(-2, -1), keepdim=True).square()
    mapped = scaled * (1 + scaled / white2) / (1 + scaled)
    return rgb * (mapped / lum.clamp_min(eps))


def hdr_frame(batch: int, height: int, width: int, seed: int = 0) -> torch.Tensor:
    """Linear sRGB in cd/m²: luminance log-uniform over 10⁻⁴…10⁶ per pixel, so that every piece of
    Eq. 8/9 and of the brightness fits is exercised, and each channel that luminance times a
    factor uniform in [0.3, 1.7] (colours as in a real scene, no channel 10 decades from another)."""
    g = torch.Generator().manual_seed(seed)
    lum = 10 ** (torch.rand(batch, 1, height, width, generator=g, dtype=torch.float64) * 10 - 4)
    return lum * (0.3 + 1.4 * torch.rand(batch, 3, height, width, generator=g, dtype=torch.float64))


def level_errors() -> dict[str, float]:
    out = {}
    for photoreceptor, up_to in (("cone", 1e8), ("rod", 10.0)):
        lum = brightness_levels(photoreceptor, up_to)[:-1]
        idx = torch.arange(len(lum), dtype=torch.float64)
        out[photoreceptor] = float((brightness(lum, photoreceptor) - idx).abs().max())
    return out


def make_candidates(image32: torch.Tensor, image64: torch.Tensor, compile_: bool):
    """(mode, name, pass, callable, error) rows; callables take no argument."""
    dev = image32.device  # the modules follow the frame (CPU or GPU)
    response = GlareResponse(ref_black=0.0, ref_white=1e3, check_finite=False).to(dev)
    checked = GlareResponse(ref_black=0.0, ref_white=1e3, check_finite=True).to(dev)
    response64 = GlareResponse(ref_black=0.0, ref_white=1e3, check_finite=False).double().to(dev)
    lms32, rod32 = (t.contiguous() for t in rgb_to_stimulus(image32))
    lms64, rod64 = lms32.double(), rod32.double()  # the same inputs, so that the error is the op's
    lms_grad = lms32.clone().requires_grad_()  # a gradient to keep: the exact path (brightness functions, full-frame passes)
    joint = torch.cat([lms32, rod32], -3)  # as the pipeline hands the stimulus over: views of one (B, 4, H, W) tensor
    ops = {
        "Reinhard": (reinhard, reinhard, (image32,), (image64,)),
        "GlareResponse.forward (exact path: input requires grad)": (
            lambda lms, rod: response(lms, rod).detach(), response64, (lms_grad, rod32), (lms64, rod64)),
        "GlareResponse.forward (stimulus as one 4-channel tensor)": (
            lambda s: response(s[..., :3, :, :], s[..., 3:, :, :]), lambda s: response64(s[..., :3, :, :], s[..., 3:, :, :]),
            (joint,), (joint.double(),)),
        "GlareResponse.forward": (response, response64, (lms32, rod32), (lms64, rod64)),
        "GlareResponse.forward (check_finite)": (checked, response64, (lms32, rod32), (lms64, rod64)),
        "GlareResponse.forward_rgb": (response.forward_rgb, response64.forward_rgb, (image32,), (image64,)),
    }
    rows = []
    modes = [("eager", lambda f: f)]
    if compile_:
        modes.append(("compiled", lambda f: torch.compile(f, fullgraph=True)))
    for mode, wrap in modes:
        for name, (f32, f64, args32, args64) in ops.items():
            if mode == "compiled" and ("check_finite" in name or "(" in name):
                continue  # the check is a host synchronisation (a graph break); the eager variants are eager's
            fn = wrap(f32)
            ref = f64(*args64)
            out = fn(*args32)
            err = float((out.double() - ref).abs().max() / ref.abs().max())
            rows.append((mode, name, "forward", lambda fn=fn, a=args32: fn(*a), err))
            if "(" in name:
                continue
            grad_args32 = tuple(a.detach().clone().requires_grad_() for a in args32)
            grad_args64 = tuple(a.detach().clone().requires_grad_() for a in args64)
            g64 = torch.autograd.grad(f64(*grad_args64).sum(), grad_args64)
            g32 = torch.autograd.grad(fn(*grad_args32).sum(), grad_args32)
            gerr = max(float((a.double() - b).abs().max() / b.abs().max()) for a, b in zip(g32, g64))

            def fwd_bwd(fn=fn, a=grad_args32):
                for t in a:
                    t.grad = None
                fn(*a).sum().backward()

            rows.append((mode, name, "forward+backward", fwd_bwd, gerr))
    return rows


def run(rows, repeats: int, warmup: int, clock=time.perf_counter):
    for _, _, _, fn, _ in rows:
        for _ in range(warmup):
            fn()
    times = [[] for _ in rows]
    for r in range(repeats):
        order = list(range(len(rows)))
        order = order[r % len(order) :] + order[: r % len(order)]  # rotate, so no row is always first
        for i in order:
            t0 = clock()
            rows[i][3]()
            times[i].append(clock() - t0)
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--height", type=int, default=1080)
    p.add_argument("--width", type=int, default=1920)
    p.add_argument("--batch", type=int, default=1)
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's)")
    p.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="wall: time.perf_counter; cpu: time.process_time, the CPU time of this process, which a "
        "shared machine's other load does not inflate (meaningful with --threads 1)",
    )
    p.add_argument("--no-compile", action="store_true")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    p.add_argument("--name", default="response_throughput", help="stem of the files written to --out")
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    load_start = os.getloadavg()
    image32 = hdr_frame(args.batch, args.height, args.width).float()
    image64 = image32.double()
    rows = make_candidates(image32, image64, not args.no_compile)
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    times = run(rows, args.repeats, args.warmup, clock)
    load_end = os.getloadavg()
    fits = level_errors()

    base = {(m, ps): min(t) for (m, n, ps, _, _), t in zip(rows, times) if n == "Reinhard"}
    mpix = args.batch * args.height * args.width / 1e6
    table = []
    for (mode, name, ps, _, err), t in zip(rows, times):
        best = min(t)
        table.append(
            dict(
                mode=mode,
                operation=name,
                pass_=ps,
                best_ms=best * 1e3,
                median_ms=statistics.median(t) * 1e3,
                mpix_per_s=mpix / best,
                ratio_to_reinhard=best / base[(mode, ps)],
                rel_error_vs_float64=err,
            )
        )
    eager_reinhard = base[("eager", "forward")]
    args.out.mkdir(parents=True, exist_ok=True)
    stem = args.out / args.name
    with open(stem.with_suffix(".csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    cpu = _cpu_name()
    lines = [
        "# Response stage throughput",
        "",
        f"Frame {args.batch}×3×{args.height}×{args.width} float32 (linear sRGB, cd/m²: luminance log-uniform 1e-4…1e6, "
        "channels × U(0.3, 1.7)), "
        f"{cpu}, {torch.get_num_threads()} threads, {args.clock}-clock time, torch {torch.__version__}. "
        f"Best of {args.repeats} interleaved rounds (median beside it). Ratio: to the Reinhard row of the same "
        "mode and pass. Error: max |float32 − float64| / max |float64| of the output (forward) or of the "
        "input gradient (forward+backward). Load average (1/5/15 min) "
        f"{'/'.join(f'{v:.2f}' for v in load_start)} at the start, {'/'.join(f'{v:.2f}' for v in load_end)} at the end. "
        f"Command: `python -m benchmarks.response_throughput {' '.join(sys.argv[1:])}`.",
        "",
        f"Brightness fit, worst-case error at the exact levels of Eq. 15: cones {fits['cone']:.4f} levels "
        f"(0…1e8 cd/m²), rods {fits['rod']:.4f} levels (0…10 cd/m²).",
        "",
        "| mode | operation | pass | best ms | median ms | Mpix/s | × Reinhard | rel. error vs float64 |",
        "|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in table:
        lines.append(
            f"| {r['mode']} | {r['operation']} | {r['pass_']} | {r['best_ms']:.1f} | {r['median_ms']:.1f} | "
            f"{r['mpix_per_s']:.1f} | {r['ratio_to_reinhard']:.2f} | {r['rel_error_vs_float64']:.1e} |"
        )
    compiled = [r for r in table if r["mode"] == "compiled" and r["operation"] == "GlareResponse.forward_rgb"]
    if compiled:
        lines += [
            "",
            f"Compiled GlareResponse.forward_rgb against eager Reinhard (forward): "
            f"{compiled[0]['best_ms'] / (eager_reinhard * 1e3):.2f}×.",
        ]
    text = "\n".join(lines) + "\n"
    stem.with_suffix(".md").write_text(text)
    print(text)
    _plot(table, stem.with_suffix(".png"), f"{args.batch}×{args.height}×{args.width} float32, {cpu}, {torch.get_num_threads()} threads, {args.clock} clock")


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _plot(table, path: Path, subtitle: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"{r['mode']}: {r['operation']} [{r['pass_']}]" for r in table]
    values = [r["best_ms"] for r in table]
    colours = ["tab:grey" if r["operation"] == "Reinhard" else ("tab:blue" if r["mode"] == "eager" else "tab:orange") for r in table]
    fig, ax = plt.subplots(figsize=(10, 0.42 * len(table) + 1.5))
    y = range(len(table))[::-1]
    ax.barh(list(y), values, color=colours)
    for yi, r in zip(y, table):
        ax.text(r["best_ms"], yi, f"  {r['best_ms']:.1f} ms ({r['ratio_to_reinhard']:.2f}× Reinhard)", va="center", fontsize=8)
    ax.set_yticks(list(y), labels, fontsize=8)
    ax.set_xscale("log")
    ax.set_xlabel("best time per frame (ms, log scale)")
    ax.set_title(f"Response stage vs Reinhard\n{subtitle}", fontsize=9)
    ax.set_xlim(right=max(values) * 8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
