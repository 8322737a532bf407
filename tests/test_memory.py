"""glibc's malloc tuned for large temporaries (torchglare.memory): it takes effect, it stands back where
the user set the thresholds, and the command line applies it."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from torchglare import memory

_FAULTS = r'''
import resource, sys, torch
from torchglare.memory import large_blocks_from_heap
applied = large_blocks_from_heap() if sys.argv[1] == "heap" else None
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    x = torch.ones(16 << 20)  # 64 MB: above glibc's mmap threshold unless raised
    del x
print(applied, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
'''


def _run(mode: str, **env) -> tuple[str, int]:
    """``(what large_blocks_from_heap returned, minor faults of the twenty temporaries)`` in a fresh process."""
    base = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_")}
    out = subprocess.run([sys.executable, "-c", _FAULTS, mode], capture_output=True, text=True, check=True,
                         env={**base, **env}).stdout.split()
    return out[0], int(out[1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_large_blocks_come_from_the_heap_and_are_reused():
    """Twenty 64 MB temporaries: with fresh mappings every one faults its 16k pages in; from the heap most
    reuse pages already in (about 8 of the 20 fault here, as glibc's heap moves)."""
    (_, plain), (applied, heap) = _run("plain"), _run("heap")
    assert applied == "True"
    assert plain > 15 * 16384  # every temporary faulted in
    assert heap < 0.6 * plain


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_the_users_own_thresholds_are_left_alone():
    applied, _ = _run("heap", MALLOC_MMAP_THRESHOLD_="131072")
    assert applied == "False"


def test_threshold_must_be_positive():
    with pytest.raises(ValueError, match="threshold"):
        memory.large_blocks_from_heap(0)


def test_the_command_line_applies_it(monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(memory, "large_blocks_from_heap", lambda *a: calls.append(a) or True)
    from torchglare.cli import main

    assert main(["render", str(tmp_path / "missing.exr"), str(tmp_path / "out.png"), "--fov", "40"]) != 0
    assert calls == [()]
