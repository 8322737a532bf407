"""``sources="points"`` (``pipeline/point_sources.py``): compact lights keep their shape and get the whole,
unaveraged pattern of a point; the same light per channel; differentiable."""

from __future__ import annotations

import math

import pytest
import torch

from torchglare import optics, spectral
from torchglare.eye import Eye, Particles
from torchglare.pipeline import Glare, fft_convolve
from torchglare.pipeline.point_sources import PointSources, _blended, blend_radii
from torchglare.pipeline.sources import add_glare

H, W, M = 72, 90, 61


def _needle_kernel(channels=2, spokes=40) -> torch.Tensor:
    """``r⁻² (1 + 0.9 cos(40 θ))``: needles 0.16 rad apart, normalised, a peak at the centre."""
    axis = torch.arange(M, dtype=torch.float64) - M // 2
    y, x = torch.meshgrid(axis, axis, indexing="ij")
    r = torch.hypot(x, y).clamp_min(0.5)
    k = (1 + 0.9 * torch.cos(spokes * torch.atan2(y, x))) / r**2
    k = torch.stack([k * (1 + 0.1 * c) for c in range(channels)])
    return k / k.sum((-2, -1), keepdim=True)


def _scene():
    y = torch.full((1, 1, H, W), 0.01, dtype=torch.float64)
    y[..., 30:39, 40:49] = 1e3  # a 9×9 lamp
    y[..., 10, 12] = 400.0  # a one-pixel star
    y[..., 60:62, 70:73] = 50.0  # a 2×3 light
    y[..., 8:11, 84:89] = 80.0  # a light at the border
    return y


def _reference(stim, y, threshold, kernel):
    """Each compact source convolved on its own: (b·K) ⊛ S_n + ((1 − b)·K) ⊛ P_n, P_n its light on its
    light-weighted centroid (bilinear), b the blend of its size group."""
    mask = (y >= threshold).double()
    sources = stim * mask
    points = PointSources(y, threshold, 16)
    out = torch.zeros_like(stim)
    c = M // 2
    for n in range(points.count):
        own = points.owner == n
        s_n = torch.zeros_like(stim)
        rr, cc = points.rows[own], points.cols[own]
        s_n[0, :, rr, cc] = sources[0, :, rr, cc]
        wy = y[0, 0, rr, cc]
        cy, cx = float((wy * rr).sum() / wy.sum()), float((wy * cc).sum() / wy.sum())
        p_n = torch.zeros_like(stim)
        y0, x0 = math.floor(cy), math.floor(cx)
        fy, fx = cy - y0, cx - x0
        for dy, dx, share in ((0, 0, (1 - fy) * (1 - fx)), (0, 1, (1 - fy) * fx), (1, 0, fy * (1 - fx)), (1, 1, fy * fx)):
            if share > 0:
                p_n[0, :, y0 + dy, x0 + dx] += share * s_n[0].sum((-2, -1))
        side = max(int(rr.max() - rr.min()) + 1, int(cc.max() - cc.min()) + 1)
        r1, r2 = blend_radii(2 ** math.ceil(math.log2(side)))
        b = torch.zeros_like(kernel)
        b[:, c - r2 : c + r2 + 1, c - r2 : c + r2 + 1] = _blended(kernel, r1, r2)
        out += fft_convolve(s_n, b) + fft_convolve(p_n, kernel - b)
    return out, points


def test_split_is_each_source_on_its_own_and_keeps_the_light():
    g = torch.Generator().manual_seed(1)
    y = _scene()
    stim = y.expand(1, 2, H, W) * (1 + 0.2 * torch.rand(1, 2, H, W, dtype=torch.float64, generator=g))
    kernel = _needle_kernel()
    expected, points = _reference(stim, y, 10.0, kernel)
    assert points.count == 4
    mask = (y >= 10.0).double()
    got = add_glare(stim, kernel, mask, points=points) - stim * (1 - mask)
    assert torch.allclose(got, expected, rtol=1e-10, atol=1e-12 * float(expected.max()))
    # the light per channel: what the plain convolution puts on the image, but for the points' own share
    # near the border (a point's pattern is shifted by at most half the source's side)
    plain = fft_convolve(stim * mask, kernel)
    assert torch.allclose(got.sum((-2, -1)), plain.sum((-2, -1)), rtol=2e-3)
    inner = stim.clone()  # the lamp alone, its pattern inside the frame: the same light to round-off
    inner[..., :20, :] = inner[..., 50:, :] = 0.01
    mi = (inner[:, :1] >= 10.0).double()
    pts = PointSources(inner[:, :1], 10.0, 16)
    assert torch.allclose(add_glare(inner, kernel, mi, points=pts).sum((-2, -1)),
                          add_glare(inner, kernel, mi).sum((-2, -1)), rtol=1e-12)


def _ring_contrast(image, centre, r0, r1):
    axis_y = torch.arange(image.shape[-2], dtype=torch.float64) - centre[0]
    axis_x = torch.arange(image.shape[-1], dtype=torch.float64) - centre[1]
    r = torch.hypot(axis_y[:, None], axis_x[None, :])
    ring = image[(r >= r0) & (r < r1)]
    return float(ring.std() / ring.mean())


def test_a_lamp_keeps_its_needles_beyond_its_blend_and_its_shape_inside():
    y = torch.full((1, 1, 121, 121), 1e-3, dtype=torch.float64)
    y[..., 56:65, 56:65] = 1e3  # 9×9: convolved, its needles average away
    kernel = _needle_kernel(channels=1)
    mask = (y >= 1.0).double()
    pts = PointSources(y, 1.0, 16)
    r1, r2 = blend_radii(16)
    pixels, points = add_glare(y, kernel, mask), add_glare(y, kernel, mask, points=pts)
    soft, sharp = _ring_contrast(pixels[0, 0], (60, 60), r2 + 1, 30), _ring_contrast(points[0, 0], (60, 60), r2 + 1, 30)
    point_pattern = _ring_contrast(kernel[0], (M // 2, M // 2), r2 + 1, 30)
    assert soft < 0.5 * point_pattern  # the softer glow of a convolved lamp
    assert sharp > 0.95 * point_pattern  # a point's needles
    assert torch.allclose(points[0, 0, 56:65, 56:65], pixels[0, 0, 56:65, 56:65], rtol=0.05)  # the lamp itself
    assert float(points.min()) > 0


def test_gradients_flow_to_the_light():
    g = torch.Generator().manual_seed(2)
    y = torch.full((1, 1, 14, 16), 0.01, dtype=torch.float64)
    y[..., 4:6, 5:8] = 30.0
    y[..., 11, 3] = 20.0
    pts = PointSources(y, 1.0, 8)
    kernel = torch.rand(2, 11, 11, dtype=torch.float64, generator=g)
    mask = (y >= 1.0).double()
    stim = (y.expand(1, 2, 14, 16) * (1 + 0.1 * torch.rand(1, 2, 14, 16, dtype=torch.float64, generator=g))).requires_grad_()
    assert torch.autograd.gradcheck(lambda s: add_glare(s, kernel, mask, points=pts), (stim,), eps=1e-6, atol=1e-6)


@pytest.mark.parametrize("per_image", [False, True])
def test_the_stamps_gradient_is_the_slice_by_slice_one(per_image):
    """The stamp's own backward (windows' dot products) against autograd through the slice-by-slice sum and
    gradcheck; points at the border (windows cut off) and per-image kernels; a gradient to the kernels too."""
    from torchglare.pipeline.point_sources import _stamp

    g = torch.Generator().manual_seed(5)
    y = torch.full((2, 1, 12, 15), 0.01, dtype=torch.float64)
    y[0, :, 0:2, 13:15] = 40.0  # at the corner: its kernel windows are cut off
    y[1, :, 6, 7] = 25.0
    pts = PointSources(y, 1.0, 8)
    kernels = torch.rand(*((2,) if per_image else ()), 3, 9, 9, dtype=torch.float64, generator=g)
    share = torch.rand(4, pts.count, 3, dtype=torch.float64, generator=g).requires_grad_()
    assert torch.autograd.gradcheck(lambda sh: pts.stamp(sh, kernels), (share,), eps=1e-6, atol=1e-8)
    weights = torch.rand(2, 3, 12, 15, dtype=torch.float64, generator=g)
    (pts.stamp(share, kernels) * weights).sum().backward()
    ours, share.grad = share.grad, None
    windows = pts._windows(9)
    (_stamp(share.reshape(-1, 3), kernels, windows, pts.shape) * weights).sum().backward()  # slice by slice
    torch.testing.assert_close(ours, share.grad, rtol=1e-12, atol=1e-14)
    learnt = kernels.clone().requires_grad_()
    (pts.stamp(share.detach(), learnt) * weights).sum().backward()  # kernels with a gradient: the slice-by-slice sum
    assert learnt.grad is not None and float(learnt.grad.abs().sum()) > 0


def test_no_compact_source_is_the_plain_convolution():
    y = torch.full((1, 1, 30, 30), 5.0, dtype=torch.float64)  # one source filling the frame: too large
    pts = PointSources(y, 1.0, 8)
    assert pts.count == 0
    k = _needle_kernel(1)[:, 20:41, 20:41]
    mask = torch.ones_like(y)
    assert torch.equal(add_glare(y, k, mask, points=pts), add_glare(y, k, mask))


@pytest.fixture(scope="module")
def small_psf():
    eye = Eye(1.5e-3, particles=Particles(area_fraction=0.02, seed=3))
    psf = spectral.spectral_psf(eye, optics.Grid(192, 3.3e-3), out=optics.Grid(41, 41 * 6e-6), cache=False,
                                wavelengths=spectral.wavelength_samples(450e-9, 650e-9, 100e-9),
                                check_sampling="ignore", dtype=torch.float64, progress=False)
    return eye, psf


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_glare_points_mode_keeps_the_light_and_stays_positive(small_psf, dtype):
    """A 1e6 cd/m² lamp over a 0.02 cd/m² road: points in float32 must not leave FFT round-off on the road."""
    eye, psf = small_psf
    x = torch.full((1, 3, 64, 96), 0.02, dtype=dtype)
    x[..., 20:25, 30:35] = 1e6
    x[..., 50, 80] = 3e4
    g_pix = Glare(math.radians(4), eye=eye, ref_white=50.0)
    g_pts = Glare(math.radians(4), eye=eye, ref_white=50.0, sources="points")
    _, a = g_pix.forward_info(x, psf=psf, threshold=10.0)
    _, b = g_pts.forward_info(x, psf=psf, threshold=10.0)
    assert b.points == 2 and a.points == 0
    assert torch.allclose(b.stimulus.double().sum((-2, -1)), a.stimulus.double().sum((-2, -1)), rtol=1e-5)
    assert float(b.stimulus.min()) > 0.0
    road = torch.zeros(64, 96, dtype=torch.bool)
    road[:, 60:75] = True  # between the lights: stimulus near the lamp's pattern, but no source
    exact = Glare(math.radians(4), eye=eye, ref_white=50.0, sources="points").forward_info(
        x.double(), psf=psf, threshold=10.0)[1].stimulus
    assert torch.allclose(b.stimulus.double()[..., road], exact[..., road], rtol=1e-4)


def test_settings_are_checked():
    with pytest.raises(Exception, match="sources"):
        Glare(0.5, sources="blobs")
    with pytest.raises(Exception, match="point_size"):
        Glare(0.5, sources="points", point_size=0)


def test_stamped_and_convolved_points_agree(monkeypatch):
    """A few points are stamped kernel by kernel, many go into one float64 convolution: the same glare."""
    import torchglare.pipeline.sources as sources

    g = torch.Generator().manual_seed(4)
    y = _scene()
    y[..., 60:70, 5:9] = 30.0  # a source that stays a pixel source (the rest convolved beside the stamps)
    stim = (y.expand(1, 2, H, W) * (1 + 0.2 * torch.rand(1, 2, H, W, dtype=torch.float64, generator=g))).float()
    kernel = _needle_kernel()
    mask = (y >= 10.0).float()
    points = PointSources(y, 10.0, 8)
    assert points.count == 3 and points.stamp_size(M, 2) <= sources.STAMP_SAMPLES  # the 9×9 lamp and the 10×4 stay pixels
    runs = {}
    for budget in (sources.STAMP_SAMPLES, 0):
        monkeypatch.setattr(sources, "STAMP_SAMPLES", budget)
        runs[budget] = (add_glare(stim, kernel.float(), mask, points=points),
                        add_glare(stim.double(), kernel, mask.double(), points=points))
    (stamped32, stamped64), (convolved32, convolved64) = runs.values()
    assert torch.allclose(stamped64, convolved64, rtol=1e-10, atol=1e-12)  # float64: the same glare
    assert stamped32.dtype == convolved32.dtype == torch.float32
    # float32: the rest's convolution's round-off only (the points' light is float64 on both paths)
    scale = 1e-7 * float((stim.double() * mask).sum())
    for got in (stamped32, convolved32):
        assert float((got.double() - stamped64).abs().max()) < scale


def test_a_batch_is_each_image_on_its_own():
    y1 = _scene()
    y2 = torch.full((1, 1, H, W), 0.01, dtype=torch.float64)
    y2[..., 5:7, 60:66] = 300.0
    y2[..., 40, 20] = 2e3
    kernel = _needle_kernel(1)
    alone = [add_glare(y, kernel, (y >= 10).double(), points=PointSources(y, 10.0, 16)) for y in (y1, y2)]
    both = torch.cat([y1, y2])
    together = add_glare(both, kernel, (both >= 10).double(), points=PointSources(both, 10.0, 16))
    assert torch.allclose(together, torch.cat(alone), rtol=1e-12, atol=1e-12)


def test_all_light_in_stamped_points_is_added_in_any_layout():
    """Every source compact and stamped (nothing left to convolve): the near parts are added to the
    stamps' channels-last result; the light per channel equals the plain convolution's (all of it stays
    on the image), float32 equals float64."""
    from torchglare.pipeline.sources import add_glare

    g = torch.Generator().manual_seed(0)
    k = torch.rand(3, 31, 31, generator=g, dtype=torch.float64)
    k /= k.sum((-2, -1), keepdim=True)
    x = torch.zeros(2, 3, 48, 56, dtype=torch.float64)
    x[0, :, 20:23, 20:23] = 100.0
    x[1, :, 24, 30] = 50.0
    x[1, :, 18:20, 22:24] = 80.0
    w = (x[:, :1] > 1).double()
    got = add_glare(x, k, w, points=PointSources(x[:, :1], 1.0, 8))
    assert torch.allclose(got.sum((-2, -1)), add_glare(x, k, w).sum((-2, -1)), rtol=1e-12)
    got32 = add_glare(x.float(), k.float(), w.float(), points=PointSources(x[:, :1].float(), 1.0, 8))
    assert torch.allclose(got32.double(), got, atol=1e-5 * float(got.max()))
