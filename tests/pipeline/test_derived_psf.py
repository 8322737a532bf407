"""The derived kernels (tail, fovea depiction) on disk: what extend_psf and depict_psf return, a miss for any
changed setting or code, at most KEEP entries, and what Glare convolves with on its second run."""

import numpy as np
import pytest
import torch

from torchglare import Glare, cache, optics
from torchglare.eye import Eye, Particles
from torchglare.pipeline import derived_psf as dp
from torchglare.spectral import spectral_psf
from torchglare.spectral.depiction import depict_psf
from torchglare.spectral.tail import extend_psf

EYE = Eye(1.5e-3, particles=Particles(seed=1))
GRID = optics.Grid(128, 3.3e-3)


def _raw(folder, eye=EYE):
    out, fovea = optics.Grid(9, 9 * 6e-6), optics.Grid(9, 9 * 2e-6)
    return spectral_psf(eye, GRID, out=out, wavelengths=np.linspace(450e-9, 650e-9, 5), supersample=4, cache=folder,
                        check_sampling="ignore", also=((fovea, 2),), progress=False)


def _derived(folder):
    return sorted(p.name for p in folder.glob(f"{dp.PREFIX}*.pt"))


def _same(a, b):
    for x, y in ((a.lms, b.lms), (a.rod, b.rod), (a.luminance, b.luminance), (a.outside, b.outside)):
        assert x.dtype == y.dtype and torch.equal(x, y)
    assert a.out == b.out and a.info == b.info


@pytest.fixture()
def raw(tmp_path):
    return tmp_path, *_raw(tmp_path)


def test_derived_kernels_are_extend_then_depict_and_come_back_from_disk(raw, monkeypatch):
    folder, psf, fovea = raw
    ref = depict_psf(extend_psf(psf, EYE, 31), fovea, EYE)
    got = dp.derived_psf(psf, EYE, tail=31, foveal=fovea, cache=folder)
    _same(got, ref)
    assert len(_derived(folder)) == 1 and got.info["depiction"]["mode"] == "fovea" and got.info["tail"]["size"] == 31

    def refuse(*a, **k):
        raise AssertionError("derived again")

    monkeypatch.setattr(dp, "extend_psf", refuse)
    monkeypatch.setattr(dp, "depict_psf", refuse)
    _same(dp.derived_psf(psf, EYE, tail=31, foveal=fovea, cache=folder), ref)  # read, not derived
    monkeypatch.setattr(dp, "extend_psf", extend_psf)
    _same(dp.derived_psf(psf, EYE, tail=31, cache=folder), extend_psf(psf, EYE, 31))  # no depiction: another entry


@pytest.mark.parametrize("change", ["tail", "eye", "code", "fovea"])
def test_a_changed_setting_misses(raw, monkeypatch, change):
    folder, psf, fovea = raw
    dp.derived_psf(psf, EYE, tail=31, foveal=fovea, cache=folder)
    eye, tail, foveal = EYE, 31, fovea
    if change == "tail":
        tail = 33
    elif change == "eye":  # another eye's raw PSFs: another raw key, and another eye key
        eye = Eye(1.5e-3, particles=Particles(seed=2))
        psf, foveal = _raw(folder, eye)
    elif change == "code":
        monkeypatch.setattr(cache, "code_version", lambda *parts: "edited")
    else:
        foveal = None
    calls = []
    monkeypatch.setattr(dp, "extend_psf", lambda *a: calls.append(1) or extend_psf(*a))
    got = dp.derived_psf(psf, eye, tail=tail, foveal=foveal, cache=folder)
    assert calls == [1] and len(_derived(folder)) == 2
    ref = extend_psf(psf, eye, tail)
    _same(got, depict_psf(ref, foveal, eye) if foveal is not None else ref)


def test_code_version_follows_the_source(tmp_path):
    assert cache.code_version("spectral") == cache.code_version("spectral")
    assert cache.code_version("spectral") != cache.code_version("spectral", "cache.py")
    assert len(cache.code_version("pipeline/derived_psf.py")) == 16


def test_at_most_keep_entries_the_least_recently_used_go(raw, monkeypatch):
    folder, psf, fovea = raw
    monkeypatch.setattr(dp, "KEEP", 2)
    dp.derived_psf(psf, EYE, tail=31, foveal=fovea, cache=folder)
    first = _derived(folder)
    dp.derived_psf(psf, EYE, tail=33, foveal=fovea, cache=folder)
    import os
    import time

    old = time.time() - 100
    for name in _derived(folder):
        os.utime(folder / name, (old, old))
    dp.derived_psf(psf, EYE, tail=31, foveal=fovea, cache=folder)  # a hit renews the first entry
    dp.derived_psf(psf, EYE, tail=35, foveal=fovea, cache=folder)
    names = _derived(folder)
    assert len(names) == 2 and first[0] in names
    assert len(list(folder.glob("*.pt"))) == 2 + 2  # the raw PSFs are left alone


def test_nothing_is_stored_without_a_cache(raw):
    folder, psf, fovea = raw
    off = dp.derived_psf(psf, EYE, tail=31, foveal=fovea, cache=False)
    _same(off, depict_psf(extend_psf(psf, EYE, 31), fovea, EYE))
    assert _derived(folder) == []
    assert dp.derived_psf(psf, EYE, cache=folder) is psf


def test_glare_reads_its_derived_kernels_on_a_second_run(tmp_path, monkeypatch):
    image = torch.full((3, 64, 64), 0.05, dtype=torch.float64)
    image[:, 31:34, 31:34] = 1e4
    kw = dict(eye=Eye(1e-3), cache=tmp_path, max_wavelengths=4, max_window=15, max_pupil_size=512, progress=False)
    first = Glare(0.35, **kw)(image)
    assert len(_derived(tmp_path)) == 1

    def refuse(*a, **k):
        raise AssertionError("derived again")

    monkeypatch.setattr(dp, "extend_psf", refuse)
    monkeypatch.setattr(dp, "depict_psf", refuse)
    assert torch.equal(Glare(0.35, **kw)(image), first)


def test_prune_keeps_the_newest_within_count_and_bytes(tmp_path):
    import os

    for i, size in enumerate([100, 200, 300, 400]):  # entry 3 the newest
        path = tmp_path / f"k-{i}.pt"
        path.write_bytes(b"x" * size)
        os.utime(path, (1000 + i, 1000 + i))
    (tmp_path / "other.pt").write_bytes(b"x" * 1000)  # another kind: never pruned here
    assert cache.prune(tmp_path, "k-", keep=3, max_bytes=750) == 2  # 400 + 300 fit, + 200 would not
    assert sorted(p.name for p in tmp_path.glob("*.pt")) == ["k-2.pt", "k-3.pt", "other.pt"]
    assert cache.prune(tmp_path, "k-", keep=1) == 1 and (tmp_path / "k-3.pt").is_file()


def test_a_kernel_larger_than_the_budget_is_not_stored(raw, monkeypatch):
    folder, psf, fovea = raw
    monkeypatch.setattr(dp, "MAX_BYTES", 1000)
    got = dp.derived_psf(psf, EYE, tail=31, foveal=fovea, cache=folder)
    _same(got, depict_psf(extend_psf(psf, EYE, 31), fovea, EYE))
    assert _derived(folder) == []
