"""``torchglare render INPUT... --output-dir DIR``: many files, damaged ones skipped, resume, workers, torchrun."""

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import importlib

import pytest
import torch

from torchglare.cli import main
from torchglare.io import write_exr

glare_module = importlib.import_module("torchglare.pipeline.glare")  # the package exports a function of this name
ROOT = Path(__file__).resolve().parents[2]
SHARED_DAMAGED = Path("/work/shared/data/openexr-damaged")
FAST = ["--fov", "5", "--night", "--particle-density", "0", "--max-wavelengths", "3", "--max-window", "15", "--max-pupil-size", "256"]


def _scene(i: int) -> torch.Tensor:
    img = torch.full((3, 32, 32), 0.5)
    img[:, 8 + i % 16, 10 + i % 12] = 5e4  # one bright source, placed differently per file
    return img


def _folder(base: Path, good: int, damaged: int) -> tuple[list[Path], list[Path]]:
    base.mkdir(parents=True, exist_ok=True)
    files = []
    for i in range(good):
        write_exr(base / f"img{i:02d}.exr", _scene(i), pixel_type="float")
        files.append(base / f"img{i:02d}.exr")
    whole = files[0].read_bytes()
    bad = []
    for j in range(damaged):  # truncated copies of a good file, and one that is not an EXR at all
        p = base / f"bad{j}.exr"
        p.write_bytes(whole[: len(whole) // 3] if j % 2 == 0 else b"this is not an EXR file")
        bad.append(p)
    return files, bad


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("psf-cache")


@pytest.fixture
def env(cache_dir, monkeypatch):
    monkeypatch.setenv("TORCHGLARE_CACHE", str(cache_dir))


def test_folder_with_damaged_files_then_resume(tmp_path, env, capfd, monkeypatch):
    good, bad = _folder(tmp_path / "in", 18, 2)  # the 20 files, 2 of them damaged
    out = tmp_path / "out"
    calls = []
    real = glare_module.spectral_psf
    monkeypatch.setattr(glare_module, "spectral_psf", lambda *a, **k: calls.append(1) or real(*a, **k))
    rc = main(["render", str(tmp_path / "in"), "--output-dir", str(out), "--workers", "2", "--no-cache", *FAST])
    o, e = capfd.readouterr()
    assert rc == 1  # two files failed
    assert sorted(p.name for p in out.iterdir()) == [f"img{i:02d}.png" for i in range(18)]
    lines = _errors(e)
    assert len(lines) == 2 and "Traceback" not in e, e
    for p in bad:
        assert sum(str(p) in line for line in lines) == 1
    assert all(line.startswith("torchglare render: error:") for line in lines)
    assert "rendered 18," in o and "failed 2" in o
    # one distinct plan: its spectral PSFs (the physical one and, for the default depiction, the foveal one,
    # read from the same anchor propagations in one spectral_psf call) computed once for the 18 images, even
    # without the disk cache
    assert len(calls) == 1
    for p in out.iterdir():
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    stamps = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    rc = main(["render", str(tmp_path / "in"), "--output-dir", str(out), "--quiet", *FAST])
    o, e = capfd.readouterr()
    assert rc == 1 and "rendered 0" in o and "skipped 18" in o and len(_errors(e)) == 2
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == stamps  # nothing rewritten

    for p in bad:
        p.unlink()
    (out / "img03.png").unlink()  # as if the first run had crashed before this one
    rc = main(["render", str(tmp_path / "in"), "--output-dir", str(out), "--quiet", *FAST])
    o, e = capfd.readouterr()
    assert rc == 0 and "rendered 1," in o and "skipped 17" in o and e.strip() == ""


def test_batch_output_equals_the_one_file_form_and_workers_change_nothing(tmp_path, env, capfd):
    good, _ = _folder(tmp_path / "in", 2, 0)
    single = tmp_path / "single.png"
    assert main(["render", str(good[1]), str(single), "--quiet", *FAST]) == 0
    out = tmp_path / "out"
    assert main(["render", str(tmp_path / "in" / "*.exr"), "--output-dir", str(out), "--quiet", *FAST]) == 0
    assert (out / "img01.png").read_bytes() == single.read_bytes()
    first = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in out.iterdir()}
    # --overwrite renders them again, here with 2 reading processes and 2 writing threads: the same bytes
    assert main(["render", str(tmp_path / "in"), "--output-dir", str(out), "--workers", "2", "--overwrite", *FAST]) == 0
    assert "rendered 2," in capfd.readouterr().out
    for p in out.iterdir():
        assert p.read_bytes() == first[p.name][0] and p.stat().st_mtime_ns != first[p.name][1]


def test_inputs_and_mistakes(tmp_path, env, capfd):
    good, _ = _folder(tmp_path / "a", 2, 0)
    missing = tmp_path / "nope.exr"
    rc = main(["render", str(good[0]), str(missing), str(tmp_path / "a" / "zz*.exr"), "--output-dir",
               str(tmp_path / "out"), "--quiet", *FAST])
    o, e = capfd.readouterr()
    assert rc == 1 and "rendered 1," in o and "failed 2" in o
    lines = _errors(e)
    assert len(lines) == 2 and "no such file" in lines[0] + lines[1] and "no file matches" in lines[0] + lines[1]
    (tmp_path / "b").mkdir()
    shutil.copy(good[0], tmp_path / "b" / good[0].name)
    # two inputs that would write the same output
    assert main(["render", str(tmp_path / "a"), str(tmp_path / "b"), "--output-dir", str(tmp_path / "o2"), *FAST]) == 2
    assert "both be written" in capfd.readouterr().err
    assert main(["render", str(good[0]), str(good[1]), str(tmp_path / "x.png"), *FAST]) == 2
    assert "--output-dir" in capfd.readouterr().err
    assert main(["render", str(good[0]), "--output-dir", str(tmp_path / "o3"), "--exr", "x.exr", *FAST]) == 2
    assert main(["render", str(good[0]), "--output-dir", str(tmp_path / "o3"), "--workers", "-1", *FAST]) == 2


@pytest.mark.skipif(not SHARED_DAMAGED.is_dir(), reason="needs /work/shared/data/openexr-damaged")
def test_damaged_files_from_the_fuzzing_corpus_are_one_line_each(tmp_path, env, capfd):
    _folder(tmp_path / "in", 1, 0)
    damaged = sorted(p for p in SHARED_DAMAGED.iterdir() if p.is_file())[:6]
    rc = main(["render", str(tmp_path / "in"), *map(str, damaged), "--output-dir", str(tmp_path / "out"),
               "--workers", "1", "--quiet", *FAST])
    o, e = capfd.readouterr()
    assert rc == 1 and len(list((tmp_path / "out").iterdir())) == 1
    lines = _errors(e)
    assert len(lines) == len(damaged), e  # the OpenEXR library's own messages are held back
    assert all(line.startswith("torchglare render: error: ") for line in lines)


def test_torchrun_two_cpu_processes_render_each_file_once(tmp_path, cache_dir):
    script = Path(sys.executable).parent / "torchglare"
    if not script.exists():
        pytest.skip("the torchglare console script is not installed beside this Python")
    good, bad = _folder(tmp_path / "in", 4, 1)
    out = tmp_path / "out"
    env = dict(os.environ, TORCHGLARE_CACHE=str(cache_dir), OMP_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
                           "--no-python", str(script), "render", str(tmp_path / "in"), "--output-dir", str(out),
                           "--threads", "1", *FAST], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0  # one file is damaged
    done = re.findall(r"^\[rank (\d)/2\] (\S+) -> ", proc.stdout, flags=re.M)
    assert sorted(f for _, f in done) == sorted(map(str, good)), proc.stdout + proc.stderr  # each once
    assert {r for r, _ in done} == {"0", "1"}
    assert sorted(p.name for p in out.iterdir()) == sorted(p.stem + ".png" for p in good)
    ours = [line for line in proc.stderr.splitlines() if line.startswith("torchglare render: error:")]
    assert len(ours) == 1 and str(bad[0]) in ours[0]
    assert "rendered 4," in proc.stdout and "failed 1 over 2 processes" in proc.stdout
