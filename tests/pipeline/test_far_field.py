"""Multi-resolution far field (issue 13, item 4): near field at full resolution, the smooth tail on a
coarser grid, against the plain full-resolution fft_convolve."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
import torch.nn.functional as F

from torchglare import optics, spectral
from torchglare.eye import Eye, Particles
from torchglare.pipeline import Glare, fft_convolve
from torchglare.pipeline import far_field as ff
from torchglare.pipeline.convolve import KernelSpectrum
from torchglare.pipeline.kernel_cache import KernelCache
from torchglare.pipeline.sources import add_glare, prepare_convolution
from torchglare.scenes import night_driving
from torchglare.spectral.tail import extend_psf


def _kernel(m: int, channels: int = 2, core: int = 10, p: float = 3.0, seed: int = 0) -> torch.Tensor:
    """``(C, m, m)`` float64 kernels: a rough random core (needles) inside ``core`` pixels, a smooth
    ``(1 + (ρ/3)²)^(−p/2)`` tail beyond, each summing to 0.9 (the rest 'outside')."""
    g = torch.Generator().manual_seed(seed)
    c = torch.arange(m, dtype=torch.float64) - m // 2
    rho = torch.sqrt(c[:, None] ** 2 + c[None, :] ** 2)
    tail = (1 + (rho / 3) ** 2) ** (-p / 2)
    rough = 1 + 0.8 * torch.rand(channels, m, m, dtype=torch.float64, generator=g)
    k = torch.where(rho <= core, tail * rough, tail.expand(channels, m, m))
    return 0.9 * k / k.sum((-2, -1), keepdim=True)


def _sources(h: int, w: int, channels: int = 2, seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    x = torch.rand(2, channels, h, w, dtype=torch.float64, generator=g) ** 8  # sparse-ish, bright tails
    x[0, :, 0, 0] = 30.0  # a corner
    x[0, :, h - 1, w // 2] = 20.0  # the bottom border
    x[1] = 0.0
    x[1, :, h // 2, w // 3] = 50.0  # a lone point source
    return x


H, W = 48, 80
SPLIT = ff.Split(24, 16, 2)


def test_tent_splat_and_interpolation_are_adjoint_and_keep_light():
    g = torch.Generator().manual_seed(0)
    for s in (2, 4, 8):
        t = ff._tent(s, torch.float64, None)
        assert torch.allclose(t[:s] + t[s:], torch.ones(s, dtype=torch.float64))  # a partition of unity
        x = torch.rand(2, 3, 4 * s, 6 * s, dtype=torch.float64, generator=g)
        y = torch.rand(2, 3, 6, 8, dtype=torch.float64, generator=g)
        nodes = ff._splat(x, t)
        assert nodes.shape == (2, 3, 6, 8)
        assert torch.allclose(nodes.sum((-2, -1)), x.sum((-2, -1)), rtol=1e-14)
        # centroid kept: Σ node position × light = Σ pixel position × light (node I at s·(I − 1) + (s − 1)/2)
        pos_nodes = s * (torch.arange(8, dtype=torch.float64) - 1) + (s - 1) / 2
        pos_pixels = torch.arange(6 * s, dtype=torch.float64)
        assert torch.allclose((nodes * pos_nodes).sum((-2, -1)), (x * pos_pixels).sum((-2, -1)), rtol=1e-12)
        assert torch.isclose((nodes * y).sum(), (x * ff._interpolate(y, t)).sum(), rtol=1e-13)
        flat = ff._interpolate(torch.full((1, 6, 8), 2.5, dtype=torch.float64), t)
        assert flat.shape == (1, 4 * s, 6 * s) and torch.allclose(flat, torch.full_like(flat, 2.5))
        # a lone pixel goes to its 4 nearest nodes with the bilinear weights
        one = torch.zeros(1, 2 * s, 2 * s, dtype=torch.float64)
        one[0, 0, s - 1] = 1.0  # row 0: above block 0's centre (node row 1); column s − 1: right of it
        w = ff._splat(one, t)[0]
        u = (s - 1) / 2 / s  # the pixel's distance from node (1, 1), in blocks, along rows and columns
        assert torch.isclose(w[1, 1], torch.tensor((1 - u) ** 2, dtype=torch.float64))
        assert torch.isclose(w[0, 2], torch.tensor(u * u, dtype=torch.float64))  # the ghost row, next column
        assert torch.isclose(w[0, 1], torch.tensor(u * (1 - u), dtype=torch.float64))
        assert torch.isclose(w.sum(), torch.tensor(1.0, dtype=torch.float64))


def test_interpolation_added_in_place_equals_interpolate_and_add():
    """The frame's path (columns on the coarse rows, then each block row added from two coarse rows)
    against ``F.interpolate``'s bilinear: a weight or node offset off by one would move the far field."""
    g = torch.Generator().manual_seed(3)
    for s in (2, 4, 8):
        for dtype in (torch.float64, torch.float32):
            y = torch.rand(2, 3, 6, 9, dtype=dtype, generator=g)
            y[0, 1, 0, 0] = y[1, 2, -1, -1] = 40.0  # ghost nodes at the corners
            base = torch.rand(2, 3, 4 * s, 7 * s, dtype=dtype, generator=g)
            ref = base + ff._interpolate(y, ff._tent(s, dtype, None))
            add = ff._interpolated_adder(y, s)
            got, same = torch.empty_like(base), base.clone()
            for idx in ((i, c) for i in range(2) for c in range(3)):
                add(idx, got[idx], base[idx])
                add(idx, same[idx], same[idx])  # in place: out is the image
            for x in (got, same):
                assert torch.allclose(x, ref, rtol=1e-6 if dtype == torch.float32 else 1e-14, atol=0)


def test_splat_matches_one_strided_convolution_with_the_2d_tent():
    """The separable splat (matrix products per axis) against an independent one: a strided ``conv2d``
    with the tents' outer product (2s × 2s taps, borders zero-padded by 3s/2, so node j's pixels start
    at s·j − 3s/2), in float64 and float32, with and without a gradient: a wrong weight, offset or
    ghost node moves light between nodes."""
    g = torch.Generator().manual_seed(5)
    for s in (2, 4, 8):
        x = torch.rand(2, 3, 5 * s, 7 * s, dtype=torch.float64, generator=g)
        x[0, 1, 0, 0] = x[1, 2, -1, -1] = 50.0  # corner pixels: their ghost nodes
        t = ff._tent(s, torch.float64, None)
        taps = (t[:, None] * t[None, :])[None, None]
        ref = F.conv2d(x.reshape(-1, 1, 5 * s, 7 * s), taps, stride=s, padding=3 * s // 2)[:, 0].reshape(2, 3, 7, 9)
        assert torch.allclose(ff._splat(x, t), ref, rtol=1e-13, atol=0)
        got = ff._splat(x.float(), ff._tent(s, torch.float32, None))
        assert got.dtype == torch.float32 and got.shape == ref.shape == (2, 3, 7, 9)
        assert torch.allclose(got.double(), ref, rtol=1e-6, atol=1e-6 * float(ref.max()))
        xg = x.clone().requires_grad_(True)
        ff._splat(xg, t).sum().backward()
        assert torch.allclose(xg.grad, torch.ones_like(x))  # every pixel's light lands on the nodes once


def test_coarse_kernel_keeps_the_light_exactly():
    k = _kernel(61)
    for s in (2, 3, 4, 8):
        kc = ff._coarse_kernel(k, s)
        assert kc.shape[-1] == 2 * (30 // s + 1) + 1
        assert torch.allclose(s * s * kc.sum((-2, -1)), k.sum((-2, -1)), rtol=1e-13)
        # where the tail is smooth, the kernel blurred by one tent (variance s²/6 per axis): relative
        # change ≈ (s²/12)·∇²K/K = (s²/12)·p²/ρ² for K ∝ ρ^(−p), p = 3
        c, cc, d = 30, kc.shape[-1] // 2, 24 // s
        rel = (kc[:, cc, cc + d] / k[:, c, c + d * s] - 1).abs()
        estimate = s * s / 12 * 9 / (d * s) ** 2
        assert float(rel.max()) < 1.5 * estimate + 1e-3


def test_on_image_fractions_against_direct_sums():
    for m in (2 * max(7, 9) - 1, 5, 31):  # as wide as can reach, narrower than the image, wider
        k = _kernel(m)
        a = ff._on_image(k, 7, 9)
        c = m // 2
        for py, px in ((0, 0), (3, 4), (6, 8), (2, 7)):
            rows = slice(max(0, c - py), max(0, min(m, c - py + 7)))
            cols = slice(max(0, c - px), max(0, min(m, c - px + 9)))
            assert torch.allclose(a[:, py, px], k[:, rows, cols].sum((-2, -1)), rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_multires_matches_the_full_resolution_convolution(dtype):
    k = _kernel(2 * W - 1)
    x = _sources(H, W)
    ref = fft_convolve(x, k)
    op = ff.FarFieldConvolution(k.to(dtype), H, W, SPLIT)
    out = op(x.to(dtype)).double()
    assert out.dtype == torch.float64 and op(x.to(dtype)).dtype == dtype
    # energy per image and channel, to round-off (float64 inside whatever the input's dtype)
    assert torch.allclose(out.sum((-2, -1)), ref.sum((-2, -1)), rtol=1e-6 if dtype == torch.float32 else 1e-12)
    # near a source the near field dominates and is exact; everywhere the far field's blur is small
    # against the result: (s·p / 2r₀)² ≈ 1.6 % of the far field at the split (plus the fade's), less beyond
    err = (out - ref).abs() / ref.abs().clamp_min(1e-30)
    assert float(err.max()) < 0.03
    point = (slice(1, 2), slice(None), slice(H // 2 - 5, H // 2 + 6), slice(W // 3 - 5, W // 3 + 6))
    assert float(err[point].max()) < 1e-5


def test_far_field_added_in_the_inverse_equals_the_padded_path():
    """Frames of whole blocks add the far field in the near field's inverse (one pass); others pad to
    whole blocks and add it afterwards: the two give the same result on the same image."""
    k = _kernel(2 * W - 1)
    x = _sources(H, W)
    whole = ff.FarFieldConvolution(k, H, W, SPLIT)(x)
    cut = ff.FarFieldConvolution(k, H - 1, W - 1, SPLIT)(x[..., : H - 1, : W - 1])  # not whole blocks: padded
    ref = fft_convolve(x[..., : H - 1, : W - 1], k)
    ref_whole = fft_convolve(x, k)
    assert float(((whole - ref_whole).abs() / ref_whole).max()) < 0.03
    assert float(((cut - ref).abs() / ref).max()) < 0.03
    with torch.no_grad():  # the hook is the path outside autograd graphs; with a graph, the padded one
        op = ff.FarFieldConvolution(k, H, W, SPLIT)
        hooked = op(x)
    plain = op.near(x).add_(op.far_field(x) * (hooked - op.near(x)).sum((-2, -1), keepdim=True)
                            / op.far_field(x).sum((-2, -1), keepdim=True))
    assert torch.allclose(hooked, plain, rtol=1e-12, atol=1e-15)


def test_a_bug_in_the_far_field_would_show():
    """The same check catches a far field shifted by one pixel (a wrong node position)."""
    k = _kernel(2 * W - 1)
    x = _sources(H, W)
    ref = fft_convolve(x, k)
    op = ff.FarFieldConvolution(k, H, W, SPLIT)
    near = op.near(x)
    shifted = near + torch.roll(op(x) - near, 1, -1)
    assert float(((shifted - ref).abs() / ref.abs()).max()) > 0.02


def test_gradcheck_through_the_multires_convolution():
    k = _kernel(2 * 16 - 1)
    op = ff.FarFieldConvolution(k, 10, 16, ff.Split(4, 4, 2))
    x = torch.rand(1, 2, 10, 16, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(op, (x,))


def test_choose_split():
    # a kernel no wider than the split's reach, or a small image: the full resolution
    assert ff.choose_split(101, 1080, 1920, smooth_from=65, slope=3.0) is None
    split = ff.choose_split(3839, 1080, 1920, smooth_from=65, slope=3.3)
    assert split is not None and split.radius >= 65 and split.fade == ff.FADE * split.factor
    # the blur's estimated relative error at the split, (s·p / 2r₀)², meets the tolerance
    assert (split.factor * 3.3 / (2 * split.radius)) ** 2 <= ff.TOLERANCE
    # a steeper tail needs a larger split radius (or a finer grid)
    steep = ff.choose_split(3839, 1080, 1920, smooth_from=65, slope=6.0)
    assert steep.radius / steep.factor > split.radius / split.factor
    assert ff.tail_slope(_kernel(201, p=3.0), 30) == pytest.approx(3.0, abs=0.15)
    # a kernel that ends where its tail would start (cropped to a tiny image): no slope, no split
    assert ff.tail_slope(_kernel(5, p=3.0), 2) == 0.0 and ff.tail_slope(_kernel(5, p=3.0), 5) == 0.0
    assert ff.tail_slope(_kernel(9, p=3.0), 3) > 0.0  # one step of it left: measured


def test_kernel_cache_by_identity_and_version():
    cache = KernelCache(size=2)
    a, b, c = (torch.rand(1, 5, 5) for _ in range(3))
    calls = []
    value = lambda t: (lambda: calls.append(t) or len(calls))  # noqa: E731
    assert cache.get((a,), "x", value(a)) == 1 and cache.get((a,), "x", value(a)) == 1
    assert (cache.hits, cache.misses) == (1, 1)
    a.mul_(2.0)  # edited in place: its version moved, a miss
    assert cache.get((a,), "x", value(a)) == 2
    cache.get((b,), "x", value(b)), cache.get((c,), "x", value(c))
    assert len(cache) == 2  # bounded: a's entries dropped
    assert cache.get((a,), "x", value(a)) == 5
    assert cache.get((a,), "y", value(a)) == 6  # another image size / dtype: another entry
    off = KernelCache(size=0)
    off.get((a,), "x", value(a)), off.get((a,), "x", value(a))
    assert len(off) == 0 and off.misses == 2


def _tailed_psf():
    eye = Eye(1.5e-3, particles=Particles(area_fraction=0.02, seed=3))
    psf = spectral.spectral_psf(eye, optics.Grid(128, 3.2e-3), out=optics.Grid(15, 15 * 6e-6), cache=False,
                                wavelengths=spectral.wavelength_samples(450e-9, 650e-9, 100e-9),
                                check_sampling="ignore", dtype=torch.float64)
    return eye, extend_psf(psf, eye, 2 * 384 - 1)


def test_glare_on_a_small_night_scene_within_one_display_step():
    """The 1/255 display criterion: Glare with the split (chosen by default for a PSF continued by the
    tail) against the same Glare at full resolution, float64, one 216×384 night scene."""
    eye, psf = _tailed_psf()
    scene = night_driving(216, 384, seed=0, dtype=torch.float64)
    plain = dataclasses.replace(psf, info={k: v for k, v in psf.info.items() if k != "tail"})
    assert isinstance(prepare_convolution(psf.kernels, 216, 384, psf.info["tail"]["computed"] // 2 + 1),
                      ff.FarFieldConvolution)
    assert isinstance(prepare_convolution(plain.kernels, 216, 384, None), KernelSpectrum)
    kw = dict(eye=eye, ref_white=30.0)
    multires = Glare(scene.field_of_view, **kw)(scene.image, psf=psf, threshold=200.0)
    full = Glare(scene.field_of_view, **kw)(scene.image, psf=plain, threshold=200.0)
    assert float((multires - full).abs().max()) <= 1 / 255
    assert float((multires - full).abs().max()) > 0  # the split was used


def test_glare_keeps_the_prepared_convolution_and_energy():
    eye, psf = _tailed_psf()
    scene = night_driving(216, 384, seed=0, dtype=torch.float64)
    g = Glare(scene.field_of_view, eye=eye, ref_white=30.0)
    first = g(scene.image, psf=psf, threshold=200.0)
    assert (g.plans.kernels.hits, g.plans.kernels.misses) == (0, 1)
    assert torch.equal(g(scene.image, psf=psf, threshold=200.0), first)
    assert g.plans.kernels.hits == 1
    stim = torch.rand(1, 4, 216, 384, dtype=torch.float64)
    w = (torch.rand(1, 1, 216, 384, dtype=torch.float64) > 0.99).double()
    out = add_glare(stim, psf, w)
    ref = fft_convolve(stim * w, psf.kernels) + stim * (1 - w)
    assert torch.allclose(out.sum((-2, -1)), ref.sum((-2, -1)), rtol=1e-12)
    assert float((out - ref).abs().max() / ref.abs().max()) < 1e-3


def test_only_a_smooth_tail_is_split():
    from types import SimpleNamespace

    from torchglare.pipeline.sources import _smooth_from

    assert _smooth_from(SimpleNamespace(info={"tail": {"size": 383, "computed": 15}})) == 8
    assert _smooth_from(SimpleNamespace(info={})) is None  # no tail: the whole kernel is computed
    # the fovea depiction continues the needles into the tail: not smooth
    assert _smooth_from(SimpleNamespace(info={"tail": {"size": 383, "computed": 15}, "depiction": {"mode": "fovea"}})) is None
    assert _smooth_from(None) is None


def test_far_field_added_when_the_near_field_falls_back_to_float64():
    """Bright pixels everywhere (level 0): the near field drops its float32 planes for the float64 path, and
    the far field is still added, once, to every channel."""
    k = _kernel(2 * W - 1)
    x = _sources(H, W)
    ref = fft_convolve(x, k)
    op = ff.FarFieldConvolution(k.float(), H, W, SPLIT)
    out = op(x.float(), torch.zeros(2, 2, 1, 1)).double()
    assert op.near.full64 is not None
    assert torch.allclose(out.sum((-2, -1)), ref.sum((-2, -1)), rtol=1e-6)
    assert float(((out - ref).abs() / ref.abs().clamp_min(1e-30)).max()) < 0.03
