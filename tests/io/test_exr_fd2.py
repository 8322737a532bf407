"""Damaged files print nothing: OpenEXR's C library output on file descriptor 2 is captured.

These tests look at the file descriptors themselves (``capfd``, or a child process's real stderr),
not only at the Python exception: the C library writes below ``sys.stderr``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch

from torchglare.errors import ExrError
from torchglare.io import read_exr, read_exr_header, write_exr
from torchglare.io.fd_capture import BindingOutput

# Files of the damaged folder known to make the C library write to fd 2 (when not captured).
_LOUD = "poc-4d912f49ddc13ff49f95543880d47c85a8918e563fb723c340264f1719057613.mini"


def _outcome(path) -> str:
    try:
        read_exr(path)
        return "read"
    except ExrError as e:
        message = str(e)
        assert "\n" not in message and str(path) in message, message
        return message


def test_every_damaged_file_prints_nothing(shared_data, capfd):
    files = sorted((shared_data / "openexr-damaged").iterdir())
    assert len(files) > 50
    folded = {}
    for f in files:
        folded[f.name] = _outcome(f)
        try:
            read_exr_header(f)
        except ExrError as e:
            assert "\n" not in str(e)
    out, err = capfd.readouterr()
    assert err == "" and out == ""
    # The library's first message is in our error, without its copy of the path.
    assert "(EXR_ERR_BAD_CHUNK_LEADER) Invalid chunk size" in folded[_LOUD]
    assert folded[_LOUD].count(_LOUD) == 1
    assert sum("(EXR_ERR_" in m for m in folded.values()) >= 5


def _variants(data: bytes, rng: np.random.Generator):
    for frac in np.linspace(0.02, 0.999, 10):
        yield "cut", data[: int(len(data) * frac)]
    for _ in range(10):
        d = bytearray(data)
        for _ in range(8):
            d[int(rng.integers(len(d) // 50, len(d)))] ^= 0xFF
        yield "flip", bytes(d)


def test_damaged_photographs_print_nothing(shared_data, tmp_path, capfd):
    """Truncations and byte flips of the real photographs (PIZ, B44, tiled): one line or a tensor."""
    rng = np.random.default_rng(20251214)
    counts = {"read": 0, "error": 0, "library": 0}
    for photo in sorted((shared_data / "openexr-images").glob("*.exr")):
        for kind, data in _variants(photo.read_bytes(), rng):
            p = tmp_path / f"{photo.stem}_{kind}.exr"
            p.write_bytes(data)
            outcome = _outcome(p)
            counts["read" if outcome == "read" else "error"] += 1
            counts["library"] += "(EXR_ERR_" in outcome
            if kind == "cut":
                assert outcome != "read"
    out, err = capfd.readouterr()
    assert err == "" and out == ""
    # Uncaptured, these inputs make the library write dozens of lines (87 when this was written).
    assert counts["library"] >= 10 and counts["read"] > 0


def test_other_output_is_passed_on(tmp_path, capfd):
    path = str(tmp_path / "x.exr")
    with BindingOutput(path) as out:
        os.write(2, f"{path}: (EXR_ERR_CORRUPT_CHUNK) first\n".encode())
        os.write(2, b"not the library\n")
        os.write(2, f"{path}: (EXR_ERR_CORRUPT_CHUNK) second\n".encode())
        print("python stderr", file=sys.stderr)
    assert out.messages == ["(EXR_ERR_CORRUPT_CHUNK) first", "(EXR_ERR_CORRUPT_CHUNK) second"]
    assert out.first == "(EXR_ERR_CORRUPT_CHUNK) first"
    _, err = capfd.readouterr()
    assert sorted(err.splitlines()) == ["not the library", "python stderr"]
    os.write(2, b"after\n")  # descriptor 2 is back
    assert capfd.readouterr().err == "after\n"


def test_descriptor_restored_when_the_block_raises(tmp_path, capfd):
    with pytest.raises(RuntimeError):
        with BindingOutput(tmp_path / "y.exr"):
            raise RuntimeError("binding failed")
    os.write(2, b"visible\n")
    assert capfd.readouterr().err == "visible\n"
    with BindingOutput(tmp_path / "y.exr") as out:  # the lock was released
        pass
    assert out.messages == []


def test_write_still_works_and_is_quiet(tmp_path, capfd):
    p = tmp_path / "w.exr"
    write_exr(p, torch.rand(3, 8, 8))
    assert read_exr(p).shape == (3, 8, 8)
    assert capfd.readouterr() == ("", "")


_THREADS = textwrap.dedent("""
    import os, sys, threading, multiprocessing as mp
    from pathlib import Path
    from torchglare.io import read_exr
    from torchglare.errors import ExrError

    files = sorted(Path(sys.argv[1]).iterdir())

    def read_all():
        for f in files:
            try:
                read_exr(f)
            except ExrError:
                pass

    def child(_):
        read_all()
        return 0

    threads = [threading.Thread(target=read_all) for _ in range(3)]
    for t in threads:
        t.start()
    for i in range(40):  # the main thread writes to fd 2 (below Python) and to sys.stderr meanwhile
        os.write(2, f"marker {i}\\n".encode())
        sys.stderr.write(f"python {i}\\n")  # one write per line: print() writes the text and its newline apart
        sys.stderr.flush()
    with mp.get_context("fork").Pool(2) as pool:  # forked while the threads' captures run
        pool.map(child, range(2))
    for t in threads:
        t.join()
    os.write(2, b"end\\n")
""")


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")
def test_threads_and_processes(shared_data):
    """In a real process: threads and forked workers read damaged files while other output flows;
    the process's stderr holds exactly the other output, each line once, nothing of the library."""
    r = subprocess.run([sys.executable, "-W", "ignore::DeprecationWarning", "-c", _THREADS, str(shared_data / "openexr-damaged")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stderr.splitlines()
    expected = [f"marker {i}" for i in range(40)] + [f"python {i}" for i in range(40)] + ["end"]
    assert sorted(lines) == sorted(expected), [line for line in lines if line not in expected][:5]
    assert [line for line in lines if line.startswith("marker")] == expected[:40]  # order kept
    assert lines[-1] == "end"


_RACE = textwrap.dedent("""
    import os, sys, threading
    from torchglare.io.fd_capture import BindingOutput

    sys.setswitchinterval(1e-6)  # the writer runs in every gap the capture's reads leave

    def writer():
        for i in range(20000):
            os.write(2, f"w {i}\\n".encode())

    t = threading.Thread(target=writer)
    t.start()
    while t.is_alive():  # captures back to back while the other thread writes
        with BindingOutput("lib.exr") as out:
            os.write(2, b"lib.exr: (EXR_ERR_CORRUPT_CHUNK) damaged\\n")
        assert out.messages == ["(EXR_ERR_CORRUPT_CHUNK) damaged"], out.messages
    t.join()
""")


def test_output_written_while_the_capture_is_read_is_not_lost():
    """Another thread's writes move the capture file's shared offset to its end (O_APPEND): a capture
    read by seek(0) + read() lost what came before such a write (about one run in five of the
    threads test); read at explicit offsets, every line arrives, once, and in order but for what
    lands between the capture's last read and the return of descriptor 2."""
    r = subprocess.run([sys.executable, "-c", _RACE], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stderr.splitlines()
    assert sorted(lines) == sorted(f"w {i}" for i in range(20000))
    late = sum(int(a.split()[1]) > int(b.split()[1]) for a, b in zip(lines, lines[1:]))
    assert late <= 20  # in order but for the moments between a capture's last read and its end
