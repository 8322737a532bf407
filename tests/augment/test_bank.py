import math
import multiprocessing
import os
import pickle

import pytest
import torch

from torchglare import cache
from torchglare.augment import PSFBank, bank
from torchglare.eye import Eye, Particles
from torchglare.optics import Grid
from torchglare.spectral import spectral_psf

from .conftest import TINY


def test_entries_run_over_radii_then_seeds_then_densities():
    b = PSFBank(pupil_radii=(1e-3, 2e-3), seeds=(0, 5), area_fractions=(0.005, 0.02), cache=False)
    assert len(b) == 8
    assert b.entries[:3] == ((1e-3, 0, 0.005), (2e-3, 0, 0.005), (1e-3, 5, 0.005))
    assert b.entries[-1] == (2e-3, 5, 0.02)
    eye = b.eye(7)
    assert eye == Eye(2e-3, particles=Particles(area_fraction=0.02, seed=5))
    assert not b.is_loaded  # nothing computed yet


def test_pixel_pitch_follows_the_field_of_view():
    b = PSFBank(field_of_view=math.radians(40), image_width=1000, cache=False)
    assert b.pixel_pitch == pytest.approx(20e-3 / 1.4 * math.tan(math.radians(40) / 1000), rel=1e-12)
    assert b.out.size == 161 and b.window == 65 and b.out.spacing == pytest.approx(b.pixel_pitch, rel=1e-12)


def test_sampling_holds_the_window_and_integrates_the_pixels():
    p, m, a = 29e-6, 65, 3e-3
    grid, s = bank.bank_sampling(a, p, m)
    lam_m = 380e-9 / 1.4
    assert lam_m * 20e-3 / grid.spacing >= 2.2 * m * p * (1 - 1e-9)  # the CZT field of view holds 2.2 windows
    assert grid.width >= 2 * a  # and the pupil
    assert s == math.floor(p * 2 * a / (lam_m * 20e-3)) + 1  # band limit 2a/(λ_m f) resolved in each pixel


def test_kernels_and_outside_add_up_to_one(tiny_bank):
    k, out = tiny_bank.kernels, tiny_bank.outside
    assert k.shape == (4, 4, 9, 9) and k.dtype == torch.float32 and out.shape == (4, 4)
    assert torch.allclose(k.sum((-2, -1)) + out, torch.ones(4, 4), atol=1e-5)
    assert bool((k >= 0).all()) and bool((out > 0).all())
    assert bool((k.flatten(-2).argmax(-1) == 40).all())  # centred on pixel (M//2, M//2)
    assert float(out.max()) < 0.15  # a 9-pixel window and its taper keep most of the light (the particles scatter ~6 %)
    assert not torch.equal(k[0], k[2])  # another particle seed, another speckle


def test_entry_equals_spectral_psf_of_its_eye(tiny_bank):
    i = 3
    grid, s = tiny_bank.sampling(i)
    direct = spectral_psf(tiny_bank.eye(i), grid, out=Grid(9, 9 * tiny_bank.pixel_pitch), wavelengths=list(tiny_bank.wavelengths),
                          supersample=s, cache=False, check_sampling="ignore")
    window = bank.radial_taper(9, tiny_bank.taper)
    assert torch.equal(tiny_bank.kernels[i], (direct.kernels.double() * window).float())
    removed = (direct.kernels.double() * (1 - window)).sum((-2, -1))
    assert torch.allclose(tiny_bank.outside[i].double(), direct.outside.double() + removed, atol=1e-6)
    assert bool((removed > 0).all())  # the taper takes light away, and it is counted


def test_untapered_bank_holds_the_spectral_psf_itself(tmp_path):
    b = PSFBank(**{**TINY, "pupil_radii": (1e-3,), "seeds": (0,)}, taper=0.0, cache=tmp_path)
    grid, s = b.sampling(0)
    direct = spectral_psf(b.eye(0), grid, out=b.out, wavelengths=list(b.wavelengths), supersample=s, cache=False,
                          check_sampling="ignore")
    assert torch.equal(b.kernels[0], direct.kernels.float())
    assert torch.allclose(b.outside[0], direct.outside.float(), atol=1e-7)


def test_radial_taper():
    w = bank.radial_taper(65, 0.5)
    assert w[32, 32] == 1.0 and w[32, 32 + 16] == 1.0  # flat inside half the radius
    assert w[32, 0] == 0.0 and w[0, 0] == 0.0 and w[32, 64] == 0.0  # zero at the edge and in the corners
    assert w[32, 32 + 24] == pytest.approx(0.5, abs=1e-12)  # cos² half-way through the fall
    row = w[32, 32:]
    assert bool((row[1:] <= row[:-1]).all())
    assert torch.equal(w, w.flip(0)) and torch.equal(w, w.T)
    assert torch.equal(bank.radial_taper(9, 0.0), torch.ones(9, 9, dtype=torch.float64))


def test_bank_is_stored_once_and_loaded_without_computing(tmp_path, monkeypatch):
    b = PSFBank(**TINY, cache=tmp_path)
    assert not (tmp_path / f"{b.key}.pt").exists()
    b.build()
    assert (tmp_path / f"{b.key}.pt").is_file()

    def boom(*args, **kwargs):
        raise AssertionError("the bank was recomputed")

    monkeypatch.setattr(bank, "spectral_psf", boom)
    again = PSFBank(**TINY, cache=tmp_path)
    assert again == b and not again.is_loaded
    assert torch.equal(again.kernels, b.kernels) and again.is_loaded


def test_key_depends_on_every_setting():
    base = PSFBank(**TINY, cache=False)
    keys = {base.key}
    for change in (dict(kernel_size=11), dict(image_width=2048), dict(seeds=(0, 2)), dict(wavelengths=5),
                   dict(particles=Particles(transmission=0.5)), dict(method="fresnel"), dict(area_fractions=(0.01,)),
                   dict(taper=0.1), dict(window=5)):
        keys.add(PSFBank(**{**TINY, **change}, cache=False).key)
    assert len(keys) == 10
    assert PSFBank(**TINY, cache="/somewhere/else").key == base.key  # where it is cached is not part of it


def test_pickle_leaves_tensors_to_the_cache_or_carries_them(tiny_bank):
    blob = pickle.dumps(tiny_bank)
    assert len(blob) < 4096  # the kernels are read back from disk in the receiving process
    copy = pickle.loads(blob)
    assert copy == tiny_bank and not copy.is_loaded
    assert torch.equal(copy.kernels, tiny_bank.kernels)

    memory = PSFBank(**TINY, cache=False)
    memory.build()
    copy = pickle.loads(pickle.dumps(memory))
    assert copy.is_loaded and torch.equal(copy.kernels, tiny_bank.kernels)


@pytest.mark.parametrize("kwargs, match", [
    (dict(pupil_radii=(5e-3,)), "pupil_radii"),
    (dict(pupil_radii=()), "at least one"),
    (dict(seeds=(-1,)), "seeds"),
    (dict(seeds=(1, 1)), "repeat"),
    (dict(area_fractions=(1.0,)), "area_fractions"),
    (dict(kernel_size=8), "kernel_size"),
    (dict(field_of_view=4.0), "field_of_view"),
    (dict(wavelengths=1), "wavelengths"),
    (dict(wavelengths=(555.0,)), "wavelengths"),
    (dict(image_width=0), "image_width"),
    (dict(taper=1.5), "taper"),
])
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PSFBank(**kwargs)


# --- two processes, one key -------------------------------------------------------------------
def _build(folder, barrier, queue):
    torch.set_num_threads(1)  # a forked child must not reuse the parent's OpenMP pool (as DataLoader workers do)
    barrier.wait()
    b = PSFBank(**TINY, cache=folder).build()
    queue.put((b.kernels.sum().item(), b.build_seconds))


def test_two_processes_building_the_same_bank_at_once(tmp_path, tiny_bank):
    ctx = multiprocessing.get_context("fork")
    barrier, queue = ctx.Barrier(2), ctx.Queue()
    procs = [ctx.Process(target=_build, args=(tmp_path, barrier, queue)) for _ in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    assert [p.exitcode for p in procs] == [0, 0]
    sums = [queue.get(timeout=5)[0] for _ in procs]
    assert sums[0] == sums[1] == tiny_bank.kernels.sum().item()
    assert [f for f in os.listdir(tmp_path) if f.endswith(".tmp")] == []  # no temporary file left behind
    entry = torch.load(tmp_path / f"{tiny_bank.key}.pt", weights_only=True)
    assert torch.equal(entry["kernels"], tiny_bank.kernels)


def _writer(folder, key, ident, rounds, barrier):
    barrier.wait()
    for r in range(rounds):
        value = torch.full((64, 64), float(ident * 1000 + r))
        cache.store(folder, key, {"data": value, "ident": ident, "round": r})


def test_concurrent_writes_of_one_key_are_never_seen_half_written(tmp_path):
    ctx = multiprocessing.get_context("fork")
    key, rounds = "same-key", 60
    barrier = ctx.Barrier(3)
    procs = [ctx.Process(target=_writer, args=(tmp_path, key, i, rounds, barrier)) for i in (1, 2)]
    for p in procs:
        p.start()
    barrier.wait()
    path, seen = tmp_path / f"{key}.pt", 0
    while any(p.is_alive() for p in procs):
        if path.exists():
            entry = torch.load(path, weights_only=True)  # raises on a partial file
            expected = float(entry["ident"] * 1000 + entry["round"])
            assert bool((entry["data"] == expected).all())
            seen += 1
    for p in procs:
        p.join()
    assert [p.exitcode for p in procs] == [0, 0] and seen > 0
    final = torch.load(path, weights_only=True)
    assert final["round"] == rounds - 1
    assert [f for f in os.listdir(tmp_path) if f.endswith(".tmp")] == []
