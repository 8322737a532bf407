import math
import pickle

import pytest
import torch

import torchglare
from torchglare import optics, spectral
from torchglare.eye import Eye, Particles
from torchglare.pipeline import Glare, fft_convolve, luminance_of
from torchglare.response import rgb_to_stimulus

FOV = math.radians(10)
EYE = Eye(1.5e-3, particles=Particles(area_fraction=0.02, seed=3))


def _scene(h=48, w=64, source=2e4, background=1.0, at=(24, 32), dtype=torch.float64):
    img = torch.full((1, 3, h, w), background, dtype=dtype)
    img[..., at[0], at[1]] = source
    return img


def _small_psf(m=9):
    g = optics.Grid(128, 3.2e-3)
    return spectral.spectral_psf(EYE, g, out=optics.Grid(m, m * 4e-6), wavelengths=spectral.wavelength_samples(450e-9, 650e-9, 50e-9),
                                 check_sampling="ignore", cache=False, dtype=torch.float64)


def test_glare_spreads_the_source_and_keeps_the_background():
    g = Glare(FOV, eye=EYE, max_wavelengths=15, max_window=41, ref_white=20.0)
    img = _scene()
    out, info = g.forward_info(img)
    assert out.shape == img.shape and info.source_pixels == 1 and info.plan is not None
    assert info.plan.out.size <= 41
    far = out[..., :4, :4]
    assert torch.allclose(far, far[..., :1, :1].expand_as(far), atol=1e-6)  # untouched background
    ring = out[0, 1, 24, 32 + 3]
    assert float(ring) > float(far[0, 1, 0, 0]) + 0.01  # glare next to the source


def test_energy_is_conserved_minus_outside():
    psf = _small_psf()
    g = Glare(FOV, eye=EYE)
    img = _scene()
    lms, rod = rgb_to_stimulus(img)
    stim = torch.cat([lms, rod], 1)
    y, _, _, threshold = g.adapt(img)
    mask = (y >= threshold).double()
    assert int(mask.sum()) == 1
    conv = fft_convolve(stim * mask, psf.kernels) + stim * (1 - mask)
    src = (stim * mask).sum(dim=(-2, -1))[0]
    expected = stim.sum(dim=(-2, -1))[0] - src * psf.outside.double()
    assert torch.allclose(conv.sum(dim=(-2, -1))[0], expected, rtol=1e-9)


@pytest.mark.parametrize("h, w, at", [(2, 3, (0, 0)), (1, 2, (0, 1)), (3, 1, (1, 0)), (5, 4, (2, 2))])
def test_tiny_images_glare_with_a_kernel_cropped_to_them(h, w, at):
    """A frame of a few pixels crops the continued kernel below the computed window (it was a crash in the
    far field's slope of a tail that the crop had cut away): the light spreads, none is gained, shape kept."""
    img = _scene(h, w, source=1e5, background=0.1, at=at, dtype=torch.float32)
    g = Glare(math.radians(5), max_wavelengths=4, max_window=33, max_pupil_size=4096, ref_white=50.0, cache=False,
              progress=False)
    out, info = g.forward_info(img)
    assert out.shape == img.shape and bool(torch.isfinite(out).all()) and info.source_pixels == 1
    stim = info.stimulus[0].double()
    lms, rod = rgb_to_stimulus(img.double())
    before = torch.cat([lms, rod], 1)[0]
    assert bool((stim.sum((-2, -1)) <= before.sum((-2, -1)) * (1 + 1e-5)).all())  # light lost off the image, never gained
    others = torch.ones(h, w, dtype=torch.bool)
    others[at] = False
    neighbours = others & (torch.arange(h)[:, None] - at[0]).abs().le(1) & (torch.arange(w)[None] - at[1]).abs().le(1)
    if neighbours.any():  # the source's light reached the pixels beside it
        assert float(stim[1][neighbours].min()) > float(before[1][neighbours].max()) * 1.5


def test_no_wrap_around_from_a_source_at_the_edge():
    psf = _small_psf(m=15)
    g = Glare(FOV, eye=EYE, ref_white=1.0, clamp=False)
    img = _scene(source=1e6, background=0.0, at=(0, 0))
    out = g(img, psf=psf)
    assert float(out[..., -8:, :].abs().max()) < 1e-6 and float(out[..., :, -8:].abs().max()) < 1e-6
    assert float(out[..., :7, :7].max()) > 0.5


def test_gradcheck_image_and_response():
    psf = _small_psf(m=5)
    g = Glare(FOV, eye=EYE, ref_white=2.0, clamp=False)
    g.response.double()
    img = (torch.rand(1, 3, 8, 8, dtype=torch.float64) + 0.5).requires_grad_(True)
    img.data[..., 4, 4] = 5e4
    assert torch.autograd.gradcheck(lambda x: g(x, psf=psf, threshold=1e3), (img,), eps=1e-6, atol=1e-5)


def test_gradcheck_through_the_source_weights_ramp():
    """Pixels between the threshold and 4× it are part sources: their weight's derivative is in the
    gradient (held fixed, as the step's mask was, the gradient would miss it and gradcheck would fail)."""
    psf = _small_psf(m=5)
    g = Glare(FOV, eye=EYE, ref_white=2.0, clamp=False, progress=False)
    g.response.double()
    img = (torch.rand(1, 3, 8, 8, dtype=torch.float64, generator=torch.Generator().manual_seed(2)) + 0.5)
    img[..., 4, 4] = 2e3  # 2× the threshold: halfway up the ramp in ln L
    img[..., 2, 5] = 3.3e3
    img.requires_grad_(True)
    f = lambda x: g(x, psf=psf, threshold=1e3)  # noqa: E731
    assert torch.autograd.gradcheck(f, (img,), eps=1e-6, atol=1e-5)
    with torch.no_grad():
        base = f(img)
    # the step would treat the ramp's pixels as whole sources: a different image
    assert not torch.allclose(base, Glare(FOV, eye=EYE, ref_white=2.0, clamp=False, progress=False, source_ramp=None)
                              .double()(img.detach(), psf=psf, threshold=1e3), atol=1e-3)


def test_batched_equals_single():
    g = Glare(FOV, eye=EYE, ref_white=5.0)
    psf = _small_psf()
    a, b = _scene(source=2e4), _scene(source=5e4, at=(10, 12))
    both = g(torch.cat([a, b]), psf=psf)
    assert torch.allclose(both[:1], g(a, psf=psf), atol=1e-10) and torch.allclose(both[1:], g(b, psf=psf), atol=1e-10)


def test_dim_scene_has_no_glare_and_bad_input_raises():
    g = Glare(FOV, eye=EYE, ref_white=1.0)
    out, info = g.forward_info(_scene(source=1.0))
    assert info.plan is None and info.source_pixels == 0
    assert torch.allclose(out[..., 0, 0], out[..., 24, 32])
    with pytest.raises(ValueError, match="NaN"):
        g(_scene(source=float("nan")))
    for bad in (float("inf"), -float("inf")):  # one pass of aminmax finds both ends
        with pytest.raises(ValueError, match="inf"):
            g(_scene(source=bad))
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        g(torch.ones(4, 8, 8))
    with pytest.raises(ValueError, match="field_of_view"):
        Glare(0.0)


def test_picklable_and_functional_twin():
    g = Glare(FOV, eye=EYE, ref_white=3.0)
    g2 = pickle.loads(pickle.dumps(g))
    img = _scene()
    psf = _small_psf()
    assert torch.allclose(g(img, psf=psf), g2(img, psf=psf))
    assert torch.allclose(torchglare.glare(img, FOV, eye=EYE, max_wavelengths=9, max_window=21, ref_white=3.0),
                          Glare(FOV, eye=EYE, max_wavelengths=9, max_window=21, ref_white=3.0)(img))


def test_luminance_of_grey():
    img = torch.full((1, 3, 2, 2), 7.0, dtype=torch.float64)
    assert torch.allclose(luminance_of(img), torch.full((1, 1, 2, 2), 7.0, dtype=torch.float64), atol=1e-9)


def _pixel_noise(x: torch.Tensor) -> torch.Tensor:
    """Each pixel's deviation from the mean of its 5×5 neighbourhood, relative to that mean: ``(H−4, W−4)``."""
    local = torch.nn.functional.avg_pool2d(x[None, None], 5, stride=1)[0, 0]
    return x[2:-2, 2:-2] / local - 1


@pytest.mark.parametrize("ramp", [True, False])
def test_a_noisy_gradient_through_the_threshold_keeps_its_noise(ramp):
    """A smooth sky with 2 % noise whose luminance crosses the glare threshold (a photograph's
    relative values read as cd/m², MtTamWest.exr): with a hard split every pixel just above the
    threshold kept its kernel's centre share of its light (0.57 here, 0.22 in that photograph) and
    its neighbour below kept all of it, a band of white and dark single pixels (here the output's
    pixel noise 3.2× the input's on the band t/1.5 … 1.5t). The source weight's ramp (t … 4t) carries
    the noise over at most at its own size (0.89× there, 0.65× on t/1.5 … 5t)."""
    g = Glare(math.radians(20), eye=Eye(3e-3), max_wavelengths=4, max_window=15, max_pupil_size=512, ref_white=20.0,
              progress=False, **({} if ramp else dict(source_ramp=None)))  # None: the step this test would catch
    gen = torch.Generator().manual_seed(1)
    h, w = 64, 192
    sky = torch.logspace(-1.5, 2.0, w, dtype=torch.float64).expand(h, w)
    img = (sky * (1 + 0.02 * torch.randn(h, w, generator=gen, dtype=torch.float64)))[None, None].expand(1, 3, h, w)
    out, info = g.forward_info(img.contiguous())
    t = info.threshold
    noise_in, noise_out = _pixel_noise(rgb_to_stimulus(img)[0][0, 1]), _pixel_noise(info.stimulus[0, 1])
    ratios = []
    for lo, hi in ((1 / 1.5, 1.5), (1 / 1.5, 5.0)):
        cols = ((sky[0] > t * lo) & (sky[0] < t * hi))[2:-2]
        assert int(cols.sum()) > 15, "the threshold and the ramp must fall inside the gradient"
        ratios.append(float(noise_out[:, cols].std() / noise_in[:, cols].std()))
    if ramp:
        assert all(0.3 < r < 1.2 for r in ratios), ratios
    else:
        assert ratios[0] > 2, ratios
