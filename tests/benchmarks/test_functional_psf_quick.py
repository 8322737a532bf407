"""benchmarks/functional_psf.py --quick runs end to end and writes its table (no timings asserted)."""

import csv
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_functional_psf_quick(tmp_path):
    out = tmp_path / "results"
    env = dict(os.environ, TORCHGLARE_CACHE=str(tmp_path / "cache"), PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "benchmarks.functional_psf", "--quick", "--malloc", "--out", str(out)], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name in ("functional_psf.md", "functional_psf.csv", "functional_psf.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    with open(out / "functional_psf.csv") as f:
        rows = list(csv.DictReader(f))
    psf = [r for r in rows if r["part"] == "psf"]
    assert [r["case"] for r in psf] == ["psf, factor_cache=False", "psf, cached", "psf, cached, dense matrix",
                                        "PSF module", "fft2 N²"]
    for r in psf:  # every row has its error against complex128: small (complex64 rounding), not zero
        assert 0 < float(r["error"]) < 1e-4, r
    assert float(psf[-1]["x_fft2"]) == 1.0
    spectral = [r for r in rows if r["part"] == "spectral"]
    assert len(spectral) == 2 and "MALLOC_TRIM_THRESHOLD_" in spectral[1]["case"]  # --malloc: the second
    for r in spectral:
        assert float(r["user_s"]) > 0 and float(r["system_s"]) >= 0
    assert "| case | a (mm) |" in proc.stdout and "system / user" in proc.stdout
