"""The cost benchmarks' --quick modes run end to end and write their tables (no timings asserted)."""

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[2]


def run_quick(module: str, out: Path, tmp_path: Path) -> str:
    env = dict(os.environ, TORCHGLARE_CACHE=str(tmp_path / "cache"), PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", module, "--quick", "--out", str(out)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def read_csv(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


def test_spectral_cost_quick(tmp_path):
    out = tmp_path / "results"
    stdout = run_quick("benchmarks.spectral_cost", out, tmp_path)
    for name in ("spectral_cost.md", "spectral_cost.csv", "spectral_cost.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    rows = read_csv(out / "spectral_cost.csv")
    sweep = [r for r in rows if r["part"] == "sweep"]
    plan = [r for r in rows if r["part"] == "planner"]
    assert sweep and plan
    for col in ("N", "M", "K", "time_s", "peak_mb", "err_Y", "err_L", "err_M", "err_S", "err_rod", "prof_dec"):
        assert all(r[col] != "" for r in sweep), col
    ref = [r for r in sweep if r["case"] == "reference"]
    assert len(ref) == 1 and float(ref[0]["err_Y"]) == 0.0  # the reference against itself
    others = [float(r["err_Y"]) for r in sweep if r["case"] != "reference"]
    assert all(0 < e < 1 for e in others)  # every row differs from the reference, and not wildly
    assert {"planner", "dense default"} <= {r["case"] for r in plan}
    assert all(r["case"] in ("planner", "dense default") or r["case"].startswith("planner, K=") for r in plan)
    for col in ("jnd_max", "jnd_p99", "time_s", "peak_mb", "err_Y"):
        assert all(np.isfinite(float(r[col])) and float(r[col]) >= 0 for r in plan), col
    md = (out / "spectral_cost.md").read_text()
    assert "Reference checks" in md and "Where the time goes" in md and "load average" in md
    assert "| N | M | K |" in stdout


def test_pipeline_cost_quick(tmp_path):
    out = tmp_path / "results"
    run_quick("benchmarks.pipeline_cost", out, tmp_path)
    for name in ("pipeline_cost.md", "pipeline_cost.csv"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    rows = read_csv(out / "pipeline_cost.csv")
    assert [(r["scene"], r["mode"]) for r in rows] == [("night (demo)", "uncached"), ("night (demo)", "cached"),
                                                       ("procedural", "uncached"), ("procedural", "cached")]
    for col in ("total_s", "plan_s", "convolve_s", "response_s", "convolve_full_s", "unit_ms", "total_x", "peak_mb"):
        assert all(np.isfinite(float(r[col])) for r in rows if r["mode"] == "cached"), col
    text = (out / "pipeline_cost.md").read_text()
    assert "Split(radius=" in text  # the demo's night scene takes the multi-resolution far field
    assert "| full resolution, float64 |" in text and "Energy of the convolution" in text


def test_dense_reference_is_the_trapezoid_on_the_union():
    """The planner part's reference (dense run + midpoints) equals spectral_psf on the union of the wavelengths."""
    sys.path.insert(0, str(ROOT))
    from benchmarks.spectral_cost import dense_reference, stack
    from torchglare import optics
    from torchglare.eye import Eye
    from torchglare.spectral import spectral_psf

    eye = Eye(1e-3)
    grid, out = optics.Grid(96, 2.2e-3), optics.Grid(11, 11 * 4e-6)
    kw = dict(out=out, supersample=2, cache=False, progress=False, check_sampling="ignore")
    dense = spectral_psf(eye, grid, wavelengths=np.linspace(400e-9, 700e-9, 5), **kw)
    union = spectral_psf(eye, grid, wavelengths=np.linspace(400e-9, 700e-9, 9), **kw)
    ref, _ = dense_reference(dense, eye, grid, "D65")
    torch.testing.assert_close(ref, stack(union), rtol=1e-5, atol=1e-6 * float(stack(union).max()))
    assert float((stack(dense) - stack(union)).abs().max()) > 1e-4 * float(stack(union).max())  # the refinement matters


@pytest.mark.parametrize("m", [5, 9])
def test_embed_and_crop_keep_the_centre(m):
    sys.path.insert(0, str(ROOT))
    from benchmarks.spectral_cost import crop, embed

    k = torch.zeros(1, 7, 7)
    k[0, 3, 3] = 1.0
    e = embed(k, m)
    assert e.shape[-1] == m and e[0, m // 2, m // 2] == 1.0 and e.sum() == 1.0
    assert torch.equal(crop(embed(k, 9), 7), k)
