"""What a user waits for: ``torchglare render`` and ``torchglare demo`` run as commands, with a fresh cache.

Each case runs the command line in a subprocess (wall clock including start-up, and the children's user
and system CPU time), first with an empty cache folder (``TORCHGLARE_CACHE``, see :mod:`torchglare.cache`),
then again on the cache it filled. The default (spectral scaling, ``spectral_psf(anchor_waves=...)``) is
compared with the exact path (one propagation per wavelength), run the same way in the same session with
spectral_psf's default switched off before the command line starts:

* ``png Δ``: largest difference of the PNGs in 1/255 of display white; ``hdr L1``: Σ|Δ|/Σ of the ``--exr``
  HDR outputs (renders only);
* ``kernel L1``: the largest Σ|k − k_exact|/Σk_exact over the L, M, S, rod channels of the PSFs each run
  stored in its cache (matched by window).

Cases: ``torchglare --help`` (start-up: the parser imports the viewer's options, hence torch); a 1000×1000 photograph (CandleGlass from ``/work/shared/data/openexr-images``, centre crop, resized;
skipped if absent) at ``--fov 40``; a 3×3-pixel source of 1e5 cd/m² on 0.05 cd/m², 768², ``--fov 20``;
``torchglare demo`` (first run); ``wide``: the same source on a 512² image at ``--fov 60`` (an augmentation-sized
picture: coarse pixels, whose band-limited rule asks for 36 sub-samples).

    python -m benchmarks.render_cost [--no-exact] [--cases help photo src3 demo wide demo-quick src3-capped] [--name NAME]

``demo-quick`` (``demo --quick``) and ``src3-capped`` (the 3×3 source with ``--max-pupil-size 1024
--max-window 101``) are small enough to run the exact path beside the default on a loaded machine.

Writes ``benchmarks/results/render_cost.{md,csv}``.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

RESULTS = Path(__file__).resolve().parent / "results"
PHOTO = Path("/work/shared/data/openexr-images/CandleGlass.exr")
EXACT = ("import sys, torchglare.spectral.psf as m; m.spectral_psf.__kwdefaults__['anchor_waves'] = None; "
         "from torchglare.cli import main; sys.exit(main(sys.argv[1:]))")
FAST = "import sys; from torchglare.cli import main; sys.exit(main(sys.argv[1:]))"
DEFAULT_CASES = ["help", "photo", "src3", "demo", "wide"]


def make_inputs(folder: Path, cases) -> dict:
    """The input files of each case (written once, read by every run)."""
    from torchglare.io import read_exr, write_exr

    made = {}
    if "src3" in cases:
        im = torch.full((3, 768, 768), 0.05)
        im[:, 383:386, 383:386] = 1e5
        write_exr(folder / "src3.exr", im, pixel_type="float")
        made["src3"] = ["src3.exr", "--fov", "20"]
    if "photo" in cases and PHOTO.is_file():
        im = read_exr(PHOTO)
        h, w = im.shape[-2:]
        side = min(h, w)
        crop = im[:, (h - side) // 2:(h - side) // 2 + side, (w - side) // 2:(w - side) // 2 + side]
        im = torch.nn.functional.interpolate(crop[None].float(), size=(1000, 1000), mode="bilinear", antialias=True,
                                             align_corners=False)[0].clamp_min(0)
        write_exr(folder / "photo.exr", im, pixel_type="float")
        made["photo"] = ["photo.exr", "--fov", "40"]
    if "help" in cases:
        made["help"] = []
    if "demo" in cases:
        made["demo"] = []
    if "demo-quick" in cases:
        made["demo-quick"] = ["--quick"]
    if "wide" in cases:
        im = torch.full((3, 512, 512), 0.05)
        im[:, 255:258, 255:258] = 1e5
        write_exr(folder / "wide.exr", im, pixel_type="float")
        made["wide"] = ["wide.exr", "--fov", "60"]
    if "src3-capped" in cases:
        if "src3" not in made:
            im = torch.full((3, 768, 768), 0.05)
            im[:, 383:386, 383:386] = 1e5
            write_exr(folder / "src3.exr", im, pixel_type="float")
        made["src3-capped"] = ["src3.exr", "--fov", "20", "--max-pupil-size", "1024", "--max-window", "101"]
    return made


def run_cli(code: str, args: list[str], cwd: Path, cache: Path) -> dict:
    env = dict(os.environ, TORCHGLARE_CACHE=str(cache))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{args} failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    return dict(wall=wall, user=after.ru_utime - before.ru_utime, sys=after.ru_stime - before.ru_stime)


def command(case: str, args: list[str], tag: str) -> tuple[list[str], list[str]]:
    """The command line of a run and the output files it writes (relative to the work folder)."""
    if case == "help":
        return ["--help"], []
    if case.startswith("demo"):
        return ["demo", "--out", f"{case}-{tag}", *args], [f"{case}-{tag}"]
    return ["render", args[0], f"{case}-{tag}.png", *args[1:], "--exr", f"{case}-{tag}-hdr.exr", "--quiet"], \
        [f"{case}-{tag}.png", f"{case}-{tag}-hdr.exr"]


def _pngs(path: Path) -> dict:
    from PIL import Image

    if not path.is_dir():  # one render: its PNG, whatever the run named it
        return {"image": np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)}
    return {f.name: np.asarray(Image.open(f).convert("RGB"), dtype=np.int16) for f in sorted(path.glob("*.png"))}


def _kernels(cache: Path) -> dict:
    found = {}
    for f in cache.glob("*.pt"):
        e = torch.load(f, map_location="cpu", weights_only=True)
        if isinstance(e, dict) and "lms" in e and "out" in e:
            found[tuple(e["out"])] = torch.cat([e["lms"], e["rod"]]).double()
    return found


def _png_delta(work: Path, a: list[str], b: list[str]):
    """Largest difference (1/255) between the PNGs of two runs of one command (0 when the cache changes nothing)."""
    if not a:
        return 0
    x, y = _pngs(work / a[0]), _pngs(work / b[0])
    return max(int(np.abs(x[k] - y[k]).max()) for k in x if k in y) if x else float("nan")


def errors(work: Path, fast_out: list[str], exact_out: list[str], fast_cache: Path, exact_cache: Path) -> dict:
    from torchglare.io import read_exr

    a, b = _pngs(work / fast_out[0]), _pngs(work / exact_out[0])
    png = max(int(np.abs(a[k] - b[k]).max()) for k in a if k in b) if a else float("nan")
    row = {"png Δ (1/255)": png}
    if len(fast_out) > 1:
        x, y = read_exr(work / fast_out[1]).double(), read_exr(work / exact_out[1]).double()
        row["hdr L1"] = float((x - y).abs().sum() / y.abs().sum())
    ka, kb = _kernels(fast_cache), _kernels(exact_cache)
    common = [k for k in ka if k in kb]
    row["kernel L1"] = max(float(((ka[k] - kb[k]).abs().sum((-2, -1)) / kb[k].sum((-2, -1))).max()) for k in common) \
        if common else float("nan")
    row["kernels compared"] = len(common)
    return row


def run(cases, exact: bool, save=None) -> list[dict]:
    rows = []
    with tempfile.TemporaryDirectory(prefix="render_cost-") as tmp:
        work = Path(tmp)
        inputs = make_inputs(work, cases)
        for case, args in inputs.items():
            outs = {}
            for tag, code in [("fast", FAST)] + ([("exact", EXACT)] if exact else []):
                cache = work / f"cache-{case}-{tag}"
                cmd, outs[tag] = command(case, args, tag)
                again, outs_again = command(case, args, f"{tag}-cached")
                load0 = os.getloadavg()[0]
                first = run_cli(code, cmd, work, cache)
                second = run_cli(code, again, work, cache)
                rows.append(dict(case=case, path=tag, command="torchglare " + " ".join(cmd), uncached_s=first["wall"],
                                 user_s=first["user"], sys_s=first["sys"], sys_over_user=first["sys"] / max(first["user"], 1e-9),
                                 cached_s=second["wall"], cached_cpu_s=second["user"] + second["sys"],
                                 **{"cached png Δ (1/255)": _png_delta(work, outs[tag], outs_again)}, load_start=load0,
                                 load_end=os.getloadavg()[0]))
                print(rows[-1], flush=True)
                if save is not None:
                    save(rows)
            if exact and outs["fast"]:
                err = errors(work, outs["fast"], outs["exact"], work / f"cache-{case}-fast", work / f"cache-{case}-exact")
                ref = rows[-1]["uncached_s"]
                for r in rows[-2:]:
                    r.update({"speed-up": ref / r["uncached_s"]})
                    r.update(err if r["path"] == "fast" else {k: 0 for k in err})
                print(err, flush=True)
                if save is not None:
                    save(rows)
    return rows


def write(rows: list[dict], header: str, name: str = "render_cost") -> None:
    RESULTS.mkdir(exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(RESULTS / f"{name}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    fmt = lambda v: f"{v:.3g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = [header, "", "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(fmt(r.get(k, "")) for k in keys) + " |" for r in rows]
    (RESULTS / f"{name}.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--no-exact", action="store_true", help="skip the exact path (and the error columns)")
    p.add_argument("--cases", nargs="+", default=DEFAULT_CASES,
                   choices=[*DEFAULT_CASES, "demo-quick", "src3-capped"])
    p.add_argument("--name", default="render_cost", help="results file name (benchmarks/results/NAME.{md,csv})")
    args = p.parse_args()
    start = os.getloadavg()
    t0 = time.perf_counter()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    rows = run(args.cases, not args.no_exact, save=lambda rows: write(rows, "# render_cost: partial results (run still going)", args.name))
    header = (f"# What a user waits for: the command line with a fresh cache\n\n{platform.processor() or platform.machine()}, "
              f"{os.cpu_count()} cores, torch {torch.__version__}, commit {commit}. Load average (1/5/15 min) "
              f"{'/'.join(f'{x:.2f}' for x in start)} at the start, {'/'.join(f'{x:.2f}' for x in os.getloadavg())} at "
              f"the end; {time.perf_counter() - t0:.0f} s in all. Command: `python -m benchmarks.render_cost"
              f"{' --no-exact' if args.no_exact else ''}{' --cases ' + ' '.join(args.cases) if args.cases != DEFAULT_CASES else ''}"
              f"{' --name ' + args.name if args.name != 'render_cost' else ''}`. uncached/cached: wall clock of the command (start-up "
              f"included) with an empty cache, then on the cache it filled; user/sys: its CPU time (uncached run); cached_cpu: user + sys of the cached run; cached png Δ: its PNGs against the uncached run's, in 1/255 (the cache must change nothing). "
              f"fast: the default (spectral scaling); exact: one propagation per wavelength (spectral_psf's "
              f"anchor_waves=None), same session. Errors of fast against exact: png Δ, the largest PNG difference in "
              f"1/255; hdr L1, Σ|Δ|/Σ of the --exr output; kernel L1, the largest channel's Σ|Δk|/Σk of the cached PSFs.")
    write(rows, header, args.name)


if __name__ == "__main__":
    main()
