"""The near field in float32 with the bright sources' core in float64 on tiles (issue 13, item 4):
against the plain float64 fft_convolve, on sources with a 1e5 : 0.02 dynamic range."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import torch.nn.functional as F

from torchglare.pipeline import Glare, fft_convolve
from torchglare.pipeline import far_field as ff
from torchglare.pipeline.convolve import KernelSpectrum
from torchglare.pipeline.near_field import NearField, bright_level
from torchglare.scenes import night_driving

from .test_far_field import _kernel, _tailed_psf

H, W = 60, 88


def _scene(seed: int = 0) -> torch.Tensor:
    """``(2, 2, H, W)`` float64: a 0.02 cd/m² background with ±50 % noise, lamps of 1e5 at a corner, on
    the bottom border, inside, and a 3×3 headlight; image 1 a lone point source."""
    g = torch.Generator().manual_seed(seed)
    x = 0.02 * (1 + 0.5 * torch.rand(2, 2, H, W, dtype=torch.float64, generator=g))
    x[0, :, 0, 0] = 1e5
    x[0, :, H - 1, 37] = 3e4
    x[0, :, 22:25, 46:49] = 1e5  # across four tiles of 12 pixels
    x[1, :, 31, W - 1] = 1e5
    return x


def test_split_is_exact_in_float64():
    """The three terms (dim ⊛ K, bright ⊛ ring, bright ⊛ core on tiles) add up to K ⊛ S: run in float64,
    any misplaced tile, wrong crop or lost piece shows far above round-off."""
    k = _kernel(2 * 41 + 1, channels=2)
    x = _scene()
    ref = fft_convolve(x, k)
    op = NearField(k, H, W, torch.float64, core_radius=6, split=True)  # the decomposition in float64 throughout
    level = torch.full((2, 2, 1, 1), 1.0, dtype=torch.float64)
    tiles = op._tiles((x > level).double())
    assert tiles.shape[0] == 7  # the corner, the border, the headlight (4), the lone lamp (at the right edge)
    out = op.split(x, level)
    assert torch.allclose(out, ref, rtol=1e-10, atol=1e-12 * float(ref.max()))


def test_float32_keeps_dark_pixels_where_a_plain_float32_fft_does_not():
    k = _kernel(2 * 41 + 1, channels=2, p=6.0)
    x = _scene()
    ref = fft_convolve(x, k)
    far_from_lamps = ref < 1.0  # the dark pixels: background and faint glare only
    x32 = x.float()
    plain = KernelSpectrum(k.float(), H, W)(x32).double()
    ours = NearField(k, H, W, torch.float32, core_radius=6)(x32, bright_level(x32)).double()
    rel = lambda y: float(((y - ref).abs() / ref)[far_from_lamps].max())  # noqa: E731
    # the plain float32 FFT's round-off of the 1e5 lamps shows on the 0.02 background; what remains of
    # ours is the ring's (its L2 norm 0.8 % of the kernel's here, 0.4 % on the demo's PSF)
    assert rel(plain) > 5e-3
    assert rel(ours) < 1e-3 and rel(ours) < rel(plain) / 10
    assert torch.allclose(ours.sum((-2, -1)), ref.sum((-2, -1)), rtol=1e-6)  # energy per image and channel
    assert float(((ours - ref).abs() / ref).max()) < 1e-3  # next to the lamps too


def test_float64_and_the_fallback_are_plain_float64_convolutions():
    k = _kernel(2 * 21 + 1, channels=2)
    x = _scene()
    ref = fft_convolve(x, k)
    assert torch.allclose(NearField(k, H, W, torch.float64)(x), ref, rtol=1e-12, atol=1e-12)
    op = NearField(k, H, W, torch.float32, core_radius=4)
    everywhere = torch.zeros_like(x[:, :, :1, :1])  # every pixel bright: the tiles would cost more than the FFT
    out = op(x.float(), everywhere.float())
    assert op.full64 is not None and out.dtype == torch.float32
    assert torch.allclose(out.double(), ref, rtol=1e-6, atol=1e-6 * float(ref.max()))


def test_per_image_kernels_pick_each_tiles_own_core():
    k = torch.stack([_kernel(2 * 21 + 1, seed=1), _kernel(2 * 21 + 1, seed=2, p=4.0)])  # (2, C, M, M)
    x = _scene()
    ref = fft_convolve(x, k)
    op = NearField(k, H, W, torch.float64, core_radius=5, split=True)
    out = op(x, torch.full((2, 2, 1, 1), 1.0, dtype=torch.float64))
    assert op.full64 is None  # the tiles ran
    assert torch.allclose(out, ref, rtol=1e-10, atol=1e-12 * float(ref.max()))


def test_bright_level_is_the_scaled_geometric_mean():
    x = torch.full((1, 2, 8, 8), 0.02, dtype=torch.float64)
    x[0, 1] = 3.0
    x[0, :, 1, 1] = 1e6  # off the every-4th-pixel sample
    assert torch.allclose(bright_level(x, factor=10.0).flatten(), torch.tensor([0.2, 30.0], dtype=torch.float64))
    assert torch.allclose(bright_level(torch.zeros(1, 1, 4, 4), factor=1.0), torch.tensor(1e-6))


@pytest.mark.parametrize("batch, channels", [(1, 1), (2, 2)])
def test_gradcheck_through_the_split(batch, channels):
    """Through the planes' unbinding and the tiles' own backward (neighbouring tiles' windows overlap)."""
    k = _kernel(2 * 9 + 1, channels=channels)
    op = NearField(k, 12, 16, torch.float64, core_radius=3, split=True)
    x = (torch.rand(batch, channels, 12, 16, dtype=torch.float64) * 0.1)
    x[0, :, 2, 3] = x[0, :, 11, 15] = x[-1, :, 6, 5] = x[-1, :, 6, 6] = 5.0
    x.requires_grad_(True)
    level = torch.tensor(1.0, dtype=torch.float64).reshape(1, 1, 1, 1)
    assert op._tiles(x.detach() - 1.0 > 0).shape[0] >= 3
    assert torch.autograd.gradcheck(lambda s: op.split(s, level), (x,))
    torch.testing.assert_close(op.split(x, level), op.split(x.detach(), level), rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("size", [(216, 384)])
def test_float32_glare_on_a_small_night_scene_within_one_display_step(size):
    """The 1/255 criterion in float32: Glare with the split (its near field in float32, the lamps' core in
    float64) against Glare at full resolution in float64, a night scene with 1e6 cd/m² low beams."""
    eye, psf = _tailed_psf()
    scene = night_driving(*size, seed=0, dtype=torch.float64)
    plain = dataclasses.replace(psf, info={k: v for k, v in psf.info.items() if k != "tail"})
    kw = dict(eye=eye, ref_white=30.0)
    g32 = Glare(scene.field_of_view, **kw)
    ours = g32(scene.image.float(), psf=psf.to(dtype=torch.float32), threshold=200.0).double()
    conv = next(iter(g32.plans.kernels.entries.values()))[1]
    assert isinstance(conv, ff.FarFieldConvolution) and conv.near.full64 is None  # the float32 near field ran
    truth = Glare(scene.field_of_view, **kw)(scene.image, psf=plain, threshold=200.0)
    assert float((ours - truth).abs().max()) <= 1 / 255


def test_reused_buffers_give_the_same_result_and_stay_out_of_graphs():
    """The padded parts and spectra come from the near field's workspace on later calls: the margins stay
    zero (a second, different frame is exact too) and a call inside an autograd graph lends nothing."""
    k = _kernel(2 * 21 + 1, channels=2)
    x = _scene()
    op = NearField(k, H, W, torch.float32, core_radius=4)
    level = bright_level(x.float())
    first = op(x.float(), level)
    assert op.work.nbytes > 0  # the buffers came back
    other = x.flip(-1).contiguous()
    ref = fft_convolve(other, k)
    again = op(other.float(), level)
    assert torch.allclose(again.double(), ref, rtol=1e-3, atol=1e-6 * float(ref.max()))
    assert torch.equal(op(x.float(), level), first)
    held = op.work.nbytes
    g = x.float().requires_grad_(True)
    out = op(g, level)
    out.sum().backward()
    assert op.work.nbytes == held and g.grad is not None and torch.isfinite(g.grad).all()


def test_block_maxima_equal_max_pooling():
    from torchglare.pipeline.near_field import _block_max

    g = torch.Generator().manual_seed(4)
    for h, w, b in ((64, 96, 32), (70, 101, 32), (5, 7, 8), (33, 32, 32)):
        x = torch.rand(h, w, generator=g)
        ref = F.max_pool2d(x[None, None], b, stride=b, ceil_mode=True)[0, 0]
        assert torch.equal(_block_max(x, b), ref)


def test_planes_in_inference_mode_and_under_no_grad():
    """The near field and the plain spectrum write each channel plane into a result made in the call: the
    float64 reference in inference mode and under no_grad."""
    k = _kernel(2 * 21 + 1, channels=2)
    x = _scene()
    ref = fft_convolve(x, k)
    for mode in (torch.inference_mode, torch.no_grad):
        with mode():
            near = NearField(k, H, W, torch.float64, core_radius=5, split=True)(x, torch.full((2, 2, 1, 1), 1.0,
                                                                                              dtype=torch.float64))
            plain = KernelSpectrum(k, H, W)(x)
        for got in (near, plain):
            assert torch.allclose(got, ref, rtol=1e-10, atol=1e-12 * float(ref.max()))


def test_full_resolution_float32_glare_keeps_dark_pixels():
    """A kernel without a smooth far field (the fovea depiction's case) is convolved at full resolution:
    in float32 by the bright/dim split, not by one plain float32 FFT whose round-off of the 1e5 lamps
    lands on the 0.02 background. Channel 1 of image 1 holds no light above the level (its bright
    part's transform is skipped); many points go into the same float32 split."""
    from torchglare.pipeline.point_sources import PointSources
    from torchglare.pipeline.sources import add_glare, prepare_convolution

    k = _kernel(2 * 41 + 1, channels=2, p=6.0)
    x = _scene()
    x[1, 1] = 0.02 * (1 + 0.5 * torch.rand(H, W, dtype=torch.float64, generator=torch.Generator().manual_seed(4)))
    weight = torch.ones(2, 1, H, W, dtype=torch.float64)
    ref = fft_convolve(x, k)
    dark = ref < 1.0
    assert isinstance(prepare_convolution(k.float(), H, W), NearField)
    assert isinstance(prepare_convolution(k, H, W), KernelSpectrum)  # float64: one FFT is exact enough
    rel = lambda y: float(((y.double() - ref).abs() / ref)[dark].max())  # noqa: E731
    plain = KernelSpectrum(k.float(), H, W)(x.float())
    ours = add_glare(x.float(), k.float(), weight.float())
    assert rel(plain) > 5e-3
    assert rel(ours) < 1e-3
    assert torch.allclose(ours.double().sum((-2, -1)), ref.sum((-2, -1)), rtol=1e-6)
    # the same lamps as points (each its own compact source), more than are stamped one by one
    y = x[:, :1]
    points = PointSources(y.float(), 1e3, max_size=4)
    assert points.count == 4
    from torchglare.pipeline import sources as module
    old = module.STAMP_SAMPLES
    try:
        module.STAMP_SAMPLES = 0  # every point convolved with the rest of the light
        got = add_glare(x.float(), k.float(), weight.float(), points=points)
    finally:
        module.STAMP_SAMPLES = old
    assert got.dtype == torch.float32
    ref_points = add_glare(x, k, weight, points=PointSources(y, 1e3, max_size=4))
    far = ref_points < 1.0
    assert float(((got.double() - ref_points).abs() / ref_points)[far].max()) < 1e-3
