"""Spectral scaling (spectral_psf's anchor_waves): anchors, grouping, and the kernels against the exact path."""

import math

import numpy as np
import pytest
import torch

from torchglare import optics
from torchglare.eye import Eye
from torchglare.spectral import anchors, spectral_psf

from .test_no_host_sync import NoHostReads


def _l1(got, ref):
    g, r = got.kernels.double(), ref.kernels.double()
    return ((g - r).abs().sum(dim=(-2, -1)) / r.sum(dim=(-2, -1))).max().item()


@pytest.fixture(scope="module")
def case():
    """A 3 mm eye at the display's pitch, supersampled by the band-limited rule (8 at 380 nm)."""
    eye = Eye(3e-3)
    grid, out = optics.Grid(384, 6.6e-3), optics.Grid(25, 25 * 6.49e-6)
    kw = dict(out=out, wavelengths=np.linspace(380e-9, 780e-9, 41), supersample=8, cache=False,
              check_sampling="ignore", progress=False)
    return eye, grid, kw


def test_residual_path_is_the_lens_left_over():
    grid = optics.Grid(64, 6e-3)
    f = 20e-3
    assert anchors.residual_path("fresnel", grid, f, "thin") == 0.0  # the thin lens cancels Fresnel's chirp
    s = (3e-3) ** 2
    # Ochoa's r − z = √(s + f²) − f against −s/(2f): ≈ −s²/(8f³), largest at the grid's half-width
    exact = s / (math.sqrt(s + f * f) + f) - s / (2 * f)
    assert anchors.residual_path("ochoa", grid, f, "thin") == pytest.approx(abs(exact), rel=1e-9)
    assert abs(exact) == pytest.approx(s**2 / (8 * f**3), rel=0.02)


def test_groups_cover_every_wavelength_once_within_tolerance():
    wl = np.random.default_rng(0).permutation(np.linspace(380e-9, 780e-9, 161))  # any order
    residual, n, tol = 1.3e-6, 1.4, 0.05
    groups = anchors.anchor_groups(wl, residual, n, tol)
    members = np.concatenate([g for g, _ in groups])
    assert sorted(members.tolist()) == list(range(len(wl)))
    for g, a in groups:
        assert a in g
        waves = residual * n / wl
        assert np.all(np.abs(waves[g] - waves[a]) <= tol + 1e-12)
        assert np.all(np.abs(wl[a] / wl[g] - 1) <= anchors.MAX_SCALE + 1e-12)
    # a finer tolerance needs more anchors; no residual leaves only the scale bound
    assert len(anchors.anchor_groups(wl, residual, n, tol / 4)) > len(groups)
    free = anchors.anchor_groups(wl, 0.0, n, tol)
    assert 5 <= len(free) <= 10  # ln(780/380) over steps of up to 2·ln(1.05)


def test_one_wavelength_per_anchor_is_the_exact_path(case):
    eye, grid, kw = case
    ref = spectral_psf(eye, grid, anchor_waves=None, **kw)
    got = spectral_psf(eye, grid, anchor_waves=1e-12, **kw)
    assert got.info["propagations"] == 41 and ref.info["propagations"] == 41
    torch.testing.assert_close(got.kernels, ref.kernels, rtol=1e-5, atol=1e-9)
    torch.testing.assert_close(got.outside, ref.outside, rtol=0, atol=1e-6)


def test_fresnel_scales_exactly_so_only_the_resampling_differs(case):
    eye, grid, kw = case
    ref = spectral_psf(eye, grid, method="fresnel", anchor_waves=None, **kw)
    got = spectral_psf(eye, grid, method="fresnel", **kw)
    assert got.info["propagations"] <= 10  # only the ±5 % scale bound splits the groups
    assert _l1(got, ref) < 0.01
    torch.testing.assert_close(got.outside, ref.outside, rtol=0, atol=2e-3)


@pytest.mark.parametrize("tol,bound", [(anchors.ANCHOR_WAVES, 0.004), (0.2, 0.015)])
def test_ochoa_scaled_kernels_match_the_exact_path(case, tol, bound):
    eye, grid, kw = case
    ref = spectral_psf(eye, grid, anchor_waves=None, **kw)
    got = spectral_psf(eye, grid, anchor_waves=tol, **kw)
    assert got.info["propagations"] < 41
    assert _l1(got, ref) < bound
    # every wavelength's light is its own: the kernels sum with `outside` to 1, and `outside` is the exact one
    torch.testing.assert_close(got.kernels.double().sum(dim=(-2, -1)) + got.outside.double(),
                               torch.ones(4, dtype=torch.float64), rtol=0, atol=1e-5)
    torch.testing.assert_close(got.outside, ref.outside, rtol=0, atol=2e-3)


@pytest.mark.parametrize("pair", [(540e-9, 565e-9), (565e-9, 540e-9)])
def test_one_rescaled_wavelength_is_its_exact_psf(pair, monkeypatch):
    """A wavelength served by another's anchor (weights on it alone) against its own propagation (Fresnel at
    the focus: exact scaling), and the same with the scale inverted (λ/λa), which the comparison must catch.
    Sub-samples at twice the band-limited rule (3 here) resolve one wavelength's pattern; at the rule itself a
    single wavelength is off by a few per cent and only the sum over the spectrum converges (tests above)."""
    eye = Eye(3e-3)
    grid, out = optics.Grid(384, 6.6e-3), optics.Grid(41, 41 * 2.08e-6)
    mask = eye.aperture(grid)
    wl = np.sort(np.array(pair))
    served = int(np.argmin(np.abs(wl - pair[1])))
    w = torch.zeros(1, 2, dtype=torch.float64)
    w[0, served] = 1.0
    total = torch.ones(2, dtype=torch.float64)
    kw = dict(supersample=8, tolerance=1.0, focal_length=20e-3, refractive_index=1.4, method="fresnel", check_sampling="ignore")
    monkeypatch.setattr(anchors, "anchor_groups", lambda *a, **k: [(np.array([0, 1]), 1 - served)])
    (got,), count = anchors.scaled_accumulate(mask, grid, out, wl, w, total, **kw)
    assert count == 1
    sweep = optics.PSFSweep(mask, grid, out, wl, supersample=8, method="fresnel", check_sampling="ignore")
    ref = sweep(served, served + 1)[0].double()
    err = ((got[0] - ref).abs().sum() / ref.sum()).item()
    assert err < 0.01
    inner = anchors._edge_indices
    monkeypatch.setattr(anchors, "_edge_indices", lambda sigma, *a: inner(1.0 / sigma, *a))
    (wrong,), _ = anchors.scaled_accumulate(mask, grid, out, wl, w, total, **kw)
    assert ((wrong[0] - ref).abs().sum() / ref.sum()).item() > 5 * err


def test_scaled_loop_reads_nothing_back(case, monkeypatch):
    eye, grid, kw = case
    calls = []
    inner = anchors._scaled_loop

    def guarded(*args, **kwargs):
        with NoHostReads():
            inner(*args, **kwargs)
        calls.append(1)

    monkeypatch.setattr(anchors, "_scaled_loop", guarded)
    spectral_psf(eye, grid, **kw)
    assert calls == [1]


def test_rs_and_fft_fall_back_to_the_exact_path():
    grid, out = optics.Grid(64, 3e-3), optics.Grid(9, 20e-6)
    mask = optics.circular_aperture(grid, 1e-3)
    got = spectral_psf(mask, grid, out=out, wavelengths=[500e-9, 510e-9], transform="fft", cache=False,
                       check_sampling="ignore")
    assert got.info["propagations"] == 2 and got.info["anchor_waves"] == 0.0


def test_a_second_window_shares_the_anchors_and_matches_its_own_exact_psf(case):
    """The fovea's finer window read from the display window's anchors against its own exact propagation."""
    eye, grid, kw = case
    fovea = optics.Grid(41, 41 * 2.08e-6)
    display, shared = spectral_psf(eye, grid, also=((fovea, 3),), **kw)
    alone = spectral_psf(eye, grid, **kw)
    torch.testing.assert_close(display.kernels, alone.kernels, rtol=1e-4, atol=1e-7)  # the padding changes nothing
    assert shared.out == fovea and shared.info["propagations"] == display.info["propagations"]
    exact = spectral_psf(eye, grid, **dict(kw, out=fovea, supersample=3), anchor_waves=None)
    assert _l1(shared, exact) < 0.01
    torch.testing.assert_close(shared.outside, exact.outside, rtol=0, atol=2e-3)
    # without spectral scaling each window is propagated with its own supersampling: the exact kernels
    _, own = spectral_psf(eye, grid, also=((fovea, 3),), **kw, anchor_waves=None)
    torch.testing.assert_close(own.kernels, exact.kernels, rtol=1e-5, atol=1e-9)


def test_shared_windows_come_back_from_the_cache(tmp_path):
    grid, out, fovea = optics.Grid(128, 3.3e-3), optics.Grid(9, 9 * 6e-6), optics.Grid(9, 9 * 2e-6)
    eye = Eye(1.5e-3)
    kw = dict(out=out, wavelengths=np.linspace(450e-9, 650e-9, 9), supersample=4, cache=tmp_path, check_sampling="ignore",
              also=((fovea, 2),))
    first = spectral_psf(eye, grid, **kw)
    assert len(list(tmp_path.glob("*.pt"))) == 2
    again = spectral_psf(eye, grid, **kw)
    for a, b in zip(first, again):
        assert a.out == b.out
        torch.testing.assert_close(a.kernels, b.kernels)
    # the shared window's entry is not the one a window propagated alone would find
    alone = spectral_psf(eye, grid, **dict(kw, out=fovea, supersample=2, also=()))
    assert alone.info["cache_key"] != again[1].info["cache_key"]


def test_sub_samples_below_the_band_limited_rule_are_scaled_too(case):
    """Coarser sub-samples than the band-limited rule are point samples of the pixel on the exact path as on the
    scaled one. Scaled from anchors, the kernels stay within twice the exact path's own error against a resolved
    reference (here, at half the rule's sub-samples: 2.0 % against 1.05 %; at 16 of the 36 that a 29 µm pixel
    needs, 0.51 % against 0.48 %), from a third of the propagations."""
    eye, grid, kw = case
    coarse = dict(kw, supersample=4)  # the rule asks for 8 at 6.49 µm, 380 nm, 3 mm
    got = spectral_psf(eye, grid, **coarse)
    exact = spectral_psf(eye, grid, anchor_waves=None, **coarse)
    ref = spectral_psf(eye, grid, anchor_waves=None, **kw)  # 8 sub-samples: resolved
    assert got.info["propagations"] < 41 // 2 and got.info["anchor_waves"] > 0 and got.info["supersample"] == 4
    assert _l1(got, exact) < 0.02
    assert _l1(got, ref) < 2.2 * _l1(exact, ref)


def test_coarse_sub_samples_scale_each_window_from_its_own_anchors(case):
    """A second window (the fovea's) that the first window's coarse sub-samples cannot hold is scaled from
    anchors at its own sub-samples: as close to its exact PSF as a window alone."""
    eye, grid, kw = case
    fovea = optics.Grid(31, 31 * 2.08e-6)
    coarse = dict(kw, supersample=4, also=((fovea, 3),))
    display, foveal = spectral_psf(eye, grid, **coarse)
    alone = spectral_psf(eye, grid, **dict(kw, out=fovea, supersample=3))
    exact = spectral_psf(eye, grid, anchor_waves=None, **dict(kw, out=fovea, supersample=3))
    assert foveal.out == fovea and foveal.info["supersample"] == 3 and display.info["supersample"] == 4
    torch.testing.assert_close(foveal.kernels, alone.kernels)
    assert _l1(foveal, exact) < 0.005


def test_tap_rows_read_the_table_as_four_weighted_gathers_on_each_axis():
    """The sparse tap matrix (one pass over the table's rows, then over those rows' columns) equals the cubic
    convolution's four clipped gathers and weighted sums per axis (taps beyond the table repeat its ends), for
    a window reading a block in the table's middle, one whose taps reach past both ends, and a table shorter
    than four entries; each edge's taps are distinct and ascending (a canonical sparse row)."""
    torch.manual_seed(3)
    for side, sigma, m, padded, s, pitch in [(57, np.array([0.7, 1.0, 1.04]), 9, 7, 8, 1.0),
                                             (57, np.array([0.98, 1.03]), 5, 7, 8, 0.5), (3, np.array([1.0, 1.02]), 1, 1, 2, 1.0)]:
        table = torch.rand(side, side, dtype=torch.float64)
        taps, weights, block = anchors._edge_indices(sigma, m, padded, s, "cpu", pitch)
        sub = table[block, block]
        assert (taps.diff(dim=1) == 1).all()
        if pitch == 0.5:
            assert block.start > 0 and block.stop < side
        # the reference: the cubic weights of each edge at its four clipped taps, by plain gathers
        last = padded * s
        e = np.arange(m + 1) - m // 2 - 0.5
        x = np.clip((sigma[:, None] * e[None, :] * pitch + padded // 2 + 0.5) * s, 0.0, last)
        lo = np.minimum(np.floor(x), last - 1)
        t = torch.as_tensor(x - lo)
        w4 = torch.stack([((-0.5 * t + 1.0) * t - 0.5) * t, (1.5 * t - 2.5) * t * t + 1.0,
                          ((-1.5 * t + 2.0) * t + 0.5) * t, (0.5 * t - 0.5) * t * t], dim=1)
        t4 = torch.as_tensor(np.clip(lo[:, None, :] + np.arange(-1, 3)[None, :, None], 0, last), dtype=torch.int64)
        if side == 57 and pitch == 1.0:  # taps repeated at both ends: merged into the end entries
            assert (t4 == 0).sum() > 4 and (t4 == last).sum() > 4
        for k in range(len(sigma)):
            rows = sum(w4[k, d][:, None] * table[t4[k, d]] for d in range(4))
            ref = sum(w4[k, d][None, :] * rows[:, t4[k, d]] for d in range(4))
            tap = anchors._tap_rows(taps[k], weights[k], sub.shape[0])
            got = torch.mm(tap @ sub, tap.t())
            assert torch.allclose(got, ref, rtol=0, atol=1e-13)
        assert side == 57 or taps.shape[1] == 3


def test_summed_area_table_is_the_two_cumulative_sums_bitwise():
    torch.manual_seed(4)
    plane = torch.rand(37, 29, dtype=torch.float64)
    want = plane.cumsum(-1).cumsum(-2)
    got = anchors._summed_area_(plane.clone())
    assert torch.equal(got, want)


def test_a_window_finer_than_twice_the_anchors_sub_samples_gets_its_own(case):
    """Resolved sub-samples are shared with a window whose pixels are at least two of them wide; a finer
    window (here 1.2 µm pixels against 0.81 µm sub-samples: read from the shared table it came out 35–50 %
    off in kernel L1 on the demo's day scene) is scaled from anchors at its own sub-samples."""
    eye, grid, kw = case  # 6.49 µm pixels, 8 sub-samples: 0.81 µm
    wide, fine = optics.Grid(21, 21 * 2.08e-6), optics.Grid(21, 21 * 1.2e-6)
    _, shared, own = spectral_psf(eye, grid, **dict(kw, also=((wide, 3), (fine, 5))))
    assert shared.info["supersample"] == 8 and own.info["supersample"] == 5
    alone = spectral_psf(eye, grid, **dict(kw, out=fine, supersample=5))
    torch.testing.assert_close(own.kernels, alone.kernels)
    exact = spectral_psf(eye, grid, anchor_waves=None, **dict(kw, out=fine, supersample=5))
    assert _l1(own, exact) < 0.005
