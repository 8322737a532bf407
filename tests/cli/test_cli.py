"""The ``torchglare`` command: demo on a fresh install, render, psf, one-line errors and exit codes."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from torchglare.cli import main
from torchglare.io import read_exr, read_exr_header, write_exr

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """``torchglare demo --quick`` run as a fresh process with an empty private cache."""
    base = tmp_path_factory.mktemp("demo")
    env = dict(os.environ, TORCHGLARE_CACHE=str(base / "cache"), PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "torchglare.cli", "demo", "--quick", "--out", str(base / "out")],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    return base, proc


def _one_line_error(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def test_demo_quick_writes_its_files_and_exits_0(demo):
    base, proc = demo
    assert proc.returncode == 0, proc.stderr
    out = base / "out"
    for name in ("night", "day"):
        png = (out / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
        hdr = read_exr(out / f"{name}_glare.exr")
        scene = read_exr(out / f"{name}_scene.exr")
        assert hdr.shape == scene.shape == (3, 108, 192) and bool(torch.isfinite(hdr).all())
        assert read_exr_header(out / f"{name}_glare.exr").channels[0].pixel_type in ("float", "FLOAT", 2)
        # glare moves light from the sources into their surroundings
        assert float(hdr.max()) < float(scene.max())
    text = proc.stdout
    for needle in ("adaptation luminance", "pupil radius 3.00 mm", "pupil radius 1.00 mm", "sources:", "plan: window",
                   "wavelengths", "photoreceptors", "capped:", "time: scene", "psf", "convolve", "response",
                   "PSF computed and cached", "sources as points:", "compact light(s)"):
        assert needle in text, needle
    assert any(f.suffix == ".pt" for f in (base / "cache").iterdir())  # the PSFs are on disk


def test_demo_second_run_reads_the_cache(demo, tmp_path, monkeypatch, capsys):
    base, proc = demo
    assert proc.returncode == 0
    monkeypatch.setenv("TORCHGLARE_CACHE", str(base / "cache"))
    assert main(["demo", "--quick", "--out", str(tmp_path), "--scene", "day"]) == 0
    assert "PSF read from the cache" in capsys.readouterr().out


def test_render_an_exr(demo, tmp_path, monkeypatch, capsys):
    base, _ = demo
    monkeypatch.setenv("TORCHGLARE_CACHE", str(tmp_path / "cache"))
    src = base / "out" / "night_scene.exr"
    png, exr = tmp_path / "night.png", tmp_path / "night.exr"
    code = main(["render", str(src), str(png), "--fov", "40", "--night", "--max-wavelengths", "3", "--max-window", "15",
                 "--max-pupil-size", "512", "--ref-white", "5", "--exr", str(exr)])
    assert code == 0, capsys.readouterr().err
    text = capsys.readouterr().out
    assert "pupil radius 3.00 mm" in text and "reference white 5 cd/m² (given)" in text
    assert png.stat().st_size > 1000 and read_exr(exr).shape == (3, 108, 192)
    assert "sources as points:" in text  # the CLI's default
    plain = tmp_path / "plain.exr"
    assert main(["render", str(src), str(tmp_path / "plain.png"), "--fov", "40", "--night", "--max-wavelengths", "3",
                 "--max-window", "15", "--max-pupil-size", "512", "--ref-white", "5", "--exr", str(plain),
                 "--sources", "pixels"]) == 0
    assert "sources as points" not in capsys.readouterr().out
    a, b = read_exr(exr).double(), read_exr(plain).double()
    assert not torch.equal(a, b)  # the headlights' glare is drawn differently...
    assert torch.allclose(a.sum((-2, -1)), b.sum((-2, -1)), rtol=2e-3)  # ...with the same light


def test_render_quiet_with_an_adapted_eye_and_exposure(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("TORCHGLARE_CACHE", str(tmp_path / "cache"))
    img = torch.full((3, 32, 48), 0.01)
    img[:, 16, 24] = 1000.0  # × 100 = 1e5 cd/m² on a 1 cd/m² background
    write_exr(tmp_path / "in.exr", img, pixel_type="float")
    code = main(["render", str(tmp_path / "in.exr"), str(tmp_path / "out.png"), "--fov", "10", "--exposure", "100",
                 "--max-wavelengths", "3", "--max-window", "9", "--max-pupil-size", "512", "--quiet"])
    assert code == 0 and capsys.readouterr().out == ""
    assert (tmp_path / "out.png").stat().st_size > 100


def test_render_notes_relative_values_of_a_dim_image(tmp_path, monkeypatch, capsys):
    """A relative HDR file (a sky of 0.1-5, MtTamWest.exr) read as cd/m² is a night scene: the CLI says
    so and names --exposure; with the exposure, or for a real night scene with bright lamps, it does not."""
    monkeypatch.setenv("TORCHGLARE_CACHE", str(tmp_path / "cache"))
    img = torch.full((3, 32, 48), 0.05)
    img[:, 16, 24] = 5.0
    write_exr(tmp_path / "in.exr", img, pixel_type="float")
    common = [str(tmp_path / "in.exr"), str(tmp_path / "out.png"), "--fov", "10", "--max-wavelengths", "3",
              "--max-window", "9", "--max-pupil-size", "512"]
    assert main(["render", *common]) == 0
    text = capsys.readouterr().out
    assert "note: the brightest pixel is 5 cd/m²" in text and "--exposure X scales them" in text
    assert "whole sources from" in text
    assert main(["render", *common, "--exposure", "1000"]) == 0
    assert "note:" not in capsys.readouterr().out
    img[:, 16, 24] = 1e5  # a lamp on a dark road: cd/m² already
    write_exr(tmp_path / "in.exr", img, pixel_type="float")
    assert main(["render", *common]) == 0
    assert "note:" not in capsys.readouterr().out


@pytest.mark.parametrize("argv,needle", [
    (["demo", "--size", "abc"], "WIDTHxHEIGHT"),
    (["demo", "--size", "8x8"], "16–16384"),
    (["demo", "--scene", "dusk"], "invalid choice"),
    (["demo", "--max-window", "0"], "≥ 1"),
    (["demo", "--ref-white", "p120"], "percentile"),
    (["render", "in.exr", "out.png"], "--fov"),
    (["render", "in.exr", "out.png", "--fov", "-3"], "positive"),
    (["render", "in.exr", "out.png", "--fov", "40", "--night", "--day"], "not allowed with"),
    (["psf", "out.exr", "--method", "huygens"], "invalid choice"),
    (["twirl"], "invalid choice"),
    ([], "required"),
])
def test_bad_arguments_exit_2_with_one_line(argv, needle, capsys):
    assert main(argv) == 2
    line = _one_line_error(capsys.readouterr().err)
    assert needle in line and "error:" in line and "--help" in line


def test_bad_value_found_after_parsing_exits_2(tmp_path, capsys):
    assert main(["psf", str(tmp_path / "k.exr"), "--pupil-radius", "0.01"]) == 2  # 10 mm: outside 0.75–4 mm
    line = _one_line_error(capsys.readouterr().err)
    assert "pupil_radius" in line and "0.00075" in line
    assert not (tmp_path / "k.exr").exists()


def test_damaged_input_exits_nonzero_with_the_clear_error(tmp_path, capsys):
    good = tmp_path / "good.exr"
    write_exr(good, torch.rand(3, 40, 30), compression="piz")
    cut = tmp_path / "truncated.exr"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    text = tmp_path / "notes.exr"
    text.write_text("not an image\n")
    for bad in (cut, text, tmp_path / "missing.exr"):
        assert main(["render", str(bad), str(tmp_path / "o.png"), "--fov", "40"]) == 1
        line = _one_line_error(capsys.readouterr().err)
        assert str(bad) in line and line.startswith("torchglare render: error:")
    assert not (tmp_path / "o.png").exists()


def test_shared_damaged_files_exit_nonzero(shared_data, tmp_path, capsys):
    files = sorted((shared_data / "openexr-damaged").iterdir())[:12]
    for bad in files:
        code = main(["render", str(bad), str(tmp_path / "o.png"), "--fov", "40"])
        err = capsys.readouterr().err
        assert code == 1, (bad.name, err)
        assert str(bad) in err and "Traceback" not in err


def test_unwritable_output_exits_1(tmp_path, capsys):
    img = tmp_path / "in.exr"
    write_exr(img, torch.full((3, 16, 16), 0.5))
    img_lit = tmp_path / "lit.exr"
    lit = torch.full((3, 16, 16), 0.5)
    lit[:, 8, 8] = 1e5
    write_exr(img_lit, lit, pixel_type="float")
    (tmp_path / "taken.png").mkdir()  # found only when the PNG is written: after the render
    for source, out, words in ((img, tmp_path / "no" / "such" / "dir" / "o.png", "no folder"),
                               (img_lit, tmp_path / "taken.png", "cannot write PNG file")):
        assert main(["render", str(source), str(out), "--fov", "30", "--max-wavelengths", "2"]) == 1
        line = _one_line_error(capsys.readouterr().err.split("\r")[-1])  # after the PSF's progress bar
        # a file-system problem, not "internal error: ... please report it"
        assert line.startswith("torchglare render: error:") and out.name in line and words in line, line


def test_render_checks_its_outputs_before_the_work(tmp_path, capsys, monkeypatch):
    import torchglare.render

    img = tmp_path / "in.exr"
    write_exr(img, torch.full((3, 16, 16), 0.5))
    monkeypatch.setattr(torchglare.render, "run_glare", lambda *a, **k: pytest.fail("rendered before the check"))
    assert main(["render", str(img), str(tmp_path / "o.jpg"), "--fov", "30"]) == 2  # PNG bytes under .jpg before
    assert "OUT must be a .png file" in _one_line_error(capsys.readouterr().err)
    assert main(["render", str(img), str(tmp_path / "o.png"), "--exr", str(tmp_path / "h.png"), "--fov", "30"]) == 2
    assert "--exr must be a .exr file" in _one_line_error(capsys.readouterr().err)
    assert not list(tmp_path.glob("o.*"))
    assert main(["psf", str(tmp_path / "k.png"), "--pupil-radius", "1e-3"]) == 2  # the kernel is an EXR
    assert "OUT must be a .exr file" in _one_line_error(capsys.readouterr().err)
    assert main(["psf", str(tmp_path / "k.exr"), "--png", str(tmp_path / "none" / "k.png")]) == 1
    assert "no folder" in _one_line_error(capsys.readouterr().err) and not (tmp_path / "k.exr").exists()


@pytest.mark.parametrize("argv", [["--help"], ["demo", "--help"], ["render", "--help"], ["psf", "--help"], ["--version"]])
def test_help_of_each_subcommand(argv, capsys):
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert ("usage: torchglare" in out) or out.startswith("torchglare ")
    if argv[0] in ("demo", "render", "psf"):
        assert f"torchglare {argv[0]}" in out


def test_psf_writes_energy_normalised_kernels(tmp_path, capsys):
    out, png = tmp_path / "k.exr", tmp_path / "k.png"
    argv = ["psf", str(out), "--pupil-radius", "1e-3", "--size", "60e-6", "--pitch", "3e-6", "--wavelengths", "3",
            "--supersample", "2", "--channels", "luminance", "--png", str(png), "--no-cache"]
    assert main(argv) == 0, capsys.readouterr().err
    k = read_exr(out)
    assert k.shape == (3, 21, 21) and torch.equal(k[0], k[1])  # one Y channel, read back as grey
    assert 0.8 < float(k[0].sum()) <= 1.0 + 1e-6 and int(k[0].argmax()) == 10 * 21 + 10  # centred, ≤ all the light
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert "fraction of the light outside the window" in capsys.readouterr().out


def test_psf_monochromatic_360nm_needs_irradiance(tmp_path, capsys):
    out = tmp_path / "airy.exr"
    base = ["psf", str(out), "--pupil-radius", "1e-3", "--size", "40e-6", "--pitch", "2e-6", "--wavelength", "360e-9",
            "--particle-density", "0", "--no-cache"]
    assert main(base) == 2
    assert "--channels irradiance" in _one_line_error(capsys.readouterr().err)
    assert main([*base, "--channels", "irradiance"]) == 0
    k = read_exr(out)[0]
    # the Airy disk of a clear 1 mm pupil: first dark ring at 1.22 λ f / (2 a n) = 3.1 µm, inside ~2 pixels
    assert int(k.argmax()) == 10 * 21 + 10 and float(k[10, 10]) > 5 * float(k[10, 12])
