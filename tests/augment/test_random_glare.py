import math

import pytest
import torch
from kornia.augmentation import AugmentationSequential, RandomAffine, RandomHorizontalFlip

from torchglare.augment import RandomGlare, apply_glare
from torchglare.colorimetry import lms_to_rgb_matrix
from torchglare.response import stimulus_matrix


def _ldr_scene(b=2, h=32, w=32, dtype=torch.float32, level=0.3):
    """Grey LDR images with one clipped 3×3 highlight per image (a different place per image)."""
    x = torch.full((b, 3, h, w), level, dtype=dtype)
    for i in range(b):
        r, c = 6 + (5 * i) % (h - 12), 8 + (3 * i) % (w - 16)
        x[i, :, r - 1 : r + 2, c - 1 : c + 2] = 1.0
    return x


# --- probability gate -------------------------------------------------------------------------
def test_p0_is_the_identity_bitwise(tiny_bank):
    x = torch.rand(3, 3, 24, 20)
    x[:, :, 5, 5] = 1.0
    out = RandomGlare(tiny_bank, p=0.0)(x)
    assert torch.equal(out, x)


def test_p1_changes_every_image_and_keeps_shape_dtype_device(tiny_bank):
    for dtype in (torch.float32, torch.float64):
        x = _ldr_scene(dtype=dtype)
        out = RandomGlare(tiny_bank, p=1.0)(x)
        assert out.shape == x.shape and out.dtype == dtype and out.device == x.device
        changed = (out - x).abs().flatten(1).amax(1)
        assert bool((changed > 1e-2).all())
        assert float(out.min()) >= 0.0 and float(out.max()) <= 1.0


def test_p_half_transforms_the_drawn_samples_only(tiny_bank):
    torch.manual_seed(3)
    x = _ldr_scene(b=8)
    aug = RandomGlare(tiny_bank, p=0.5)
    out = aug(x)
    gate = aug._params["batch_prob"] > 0.5
    assert 0 < int(gate.sum()) < 8  # seed 3 mixes applied and skipped samples
    for i in range(8):
        if gate[i]:
            assert float((out[i] - x[i]).abs().max()) > 1e-2
        else:
            assert torch.equal(out[i], x[i])
    assert torch.equal(aug(x, params=aug._params), out)


# --- parameters -------------------------------------------------------------------------------
def test_same_on_batch_draws_one_set_of_parameters(tiny_bank):
    aug = RandomGlare(tiny_bank, p=1.0, same_on_batch=True, white_luminance=(50.0, 500.0))
    x = _ldr_scene(b=1).expand(5, -1, -1, -1).contiguous()
    out = aug(x)
    for name, value in aug._params.items():
        if name != "forward_input_shape":
            assert bool((value == value[0]).all()), name
    assert torch.equal(out, out[:1].expand_as(out))


def test_parameters_stay_in_their_ranges(tiny_bank):
    aug = RandomGlare(tiny_bank, p=1.0, pupil_radius=(1.5e-3, 2.5e-3), source_gain=(5.0, 50.0), source_threshold=(0.6, 0.7),
                      k_cone=(0.5, 2.0), white_luminance=80.0)
    params = aug.forward_parameters((400, 3, 8, 8))
    radii = torch.tensor([tiny_bank.entries[i][0] for i in params["psf_index"].tolist()])
    assert bool((radii == 2e-3).all())  # only the 2 mm entries (both seeds) are eligible
    assert set(params["psf_index"].tolist()) == {1, 3}
    for name, (lo, hi) in {"source_gain": (5, 50), "source_threshold": (0.6, 0.7), "k_cone": (0.5, 2.0)}.items():
        v = params[name]
        assert float(v.min()) >= lo * (1 - 1e-6) and float(v.max()) <= hi * (1 + 1e-6), name
        assert float(v.max() - v.min()) > 0.5 * (hi - lo) * 0.5, name  # actually spread over the range
    assert bool((params["white_luminance"] == 80.0).all())
    # log-uniform: the median of the gain is near the geometric mean sqrt(5·50) ≈ 15.8
    assert 12.0 < float(params["source_gain"].median()) < 21.0


def test_replay_with_params_gives_the_same_output(tiny_bank):
    aug = RandomGlare(tiny_bank, p=1.0, source_gain=(10.0, 1000.0), source_threshold=(0.5, 0.9))
    x = _ldr_scene(b=4)
    out = aug(x)
    params = {k: v.clone() for k, v in aug._params.items()}
    aug(torch.rand_like(x))  # another draw in between
    assert torch.equal(aug(x, params=params), out)


def test_seeding_makes_draws_reproducible(tiny_bank):
    x = _ldr_scene(b=4)
    aug = RandomGlare(tiny_bank, p=0.5, source_gain=(10.0, 1000.0))
    torch.manual_seed(11)
    a = aug(x)
    torch.manual_seed(11)
    b = aug(x)
    torch.manual_seed(12)
    c = aug(x)
    assert torch.equal(a, b) and not torch.equal(a, c)


# --- kornia containers ------------------------------------------------------------------------
def test_inside_augmentation_sequential_with_geometric_augmentations(tiny_bank):
    x = _ldr_scene(b=3)
    mask = torch.zeros(3, 1, 32, 32)
    mask[..., 4:10, 4:10] = 1.0
    seq = AugmentationSequential(RandomAffine(degrees=20.0, translate=(0.1, 0.1), p=1.0),
                                 RandomGlare(tiny_bank, p=1.0), RandomHorizontalFlip(p=0.5),
                                 data_keys=["input", "mask"])
    out, out_mask = seq(x, mask)
    assert out.shape == x.shape and out_mask.shape == mask.shape
    rep, rep_mask = seq(x, mask, params=seq._params)
    assert torch.equal(rep, out) and torch.equal(rep_mask, out_mask)

    # the glare is the only intensity change: the same geometry without it differs from out
    geo = AugmentationSequential(RandomAffine(degrees=20.0, translate=(0.1, 0.1), p=1.0), RandomGlare(tiny_bank, p=0.0),
                                 RandomHorizontalFlip(p=0.5), data_keys=["input", "mask"])
    plain, plain_mask = geo(x, mask, params=[seq._params[0], seq._params[1]._replace(data={**seq._params[1].data,
                                                                                             "batch_prob": torch.zeros(3)}),
                                             seq._params[2]])
    assert torch.equal(plain_mask, out_mask)
    assert float((plain - out).abs().max()) > 1e-2

    # inverse undoes the geometry and passes the glare (an intensity augmentation) through
    back = seq.inverse(out, out_mask, data_keys=["input", "mask"])
    assert back[0].shape == x.shape and back[1].shape == mask.shape


def test_p0_inside_sequential_equals_the_geometry_alone(tiny_bank):
    x = _ldr_scene(b=2)
    affine = RandomAffine(degrees=30.0, p=1.0)
    seq = AugmentationSequential(affine, RandomGlare(tiny_bank, p=0.0))
    out = seq(x)
    assert torch.equal(out, affine(x, params=seq._params[0].data))


# --- shapes -----------------------------------------------------------------------------------
def test_chw_input_and_keepdim(tiny_bank):
    x = _ldr_scene(b=1)[0]
    out = RandomGlare(tiny_bank, p=1.0, keepdim=True)(x)
    assert out.shape == (3, 32, 32)
    out = RandomGlare(tiny_bank, p=1.0)(x)
    assert out.shape == (1, 3, 32, 32)


def test_batch_of_one_and_half_precision(tiny_bank):
    x = _ldr_scene(b=1)
    assert RandomGlare(tiny_bank, p=1.0)(x).shape == (1, 3, 32, 32)
    half = RandomGlare(tiny_bank, p=1.0)(x.to(torch.bfloat16))
    assert half.dtype == torch.bfloat16 and bool(torch.isfinite(half.float()).all())


def test_empty_batch_and_images_smaller_than_the_kernel(tiny_bank):
    assert RandomGlare(tiny_bank, p=1.0)(torch.rand(0, 3, 8, 8)).shape == (0, 3, 8, 8)
    x = torch.full((2, 3, 3, 5), 0.2)
    x[..., 1, 2] = 1.0
    out = RandomGlare(tiny_bank, p=1.0)(x)
    assert out.shape == x.shape and float((out - x)[..., 0, 0].min()) > 0  # glare reaches the corner


def test_non_rgb_input_is_refused(tiny_bank):
    with pytest.raises(ValueError, match="RGB"):
        RandomGlare(tiny_bank, p=1.0)(torch.rand(2, 1, 16, 16))


# --- what the glare does ----------------------------------------------------------------------
def test_ldr_without_highlights_comes_back_unchanged(tiny_bank):
    x = torch.rand(2, 3, 20, 24) * 0.8  # nothing reaches the threshold (≥ 0.85)
    out = RandomGlare(tiny_bank, p=1.0)(x)
    assert torch.allclose(out, x, atol=2e-5)


def test_ldr_glare_surrounds_a_clipped_highlight_and_leaves_the_rest(tiny_bank):
    x = torch.full((1, 3, 33, 33), 0.2)
    x[..., 16, 16] = 1.0
    out = RandomGlare(tiny_bank, p=1.0, source_gain=2.0, source_threshold=0.9)(x)  # a gain small enough not to clip
    diff = (out - x)[0, 1]
    assert float(diff[16, 17]) > 0.05 and float(diff[15, 16]) > 0.05  # next to the source
    assert float(diff[16, 19]) > 1e-3  # three pixels out
    far = diff.clone()
    far[16 - 4 : 16 + 5, 16 - 4 : 16 + 5] = 0.0  # beyond the 9-pixel kernel nothing changes (not even FFT noise)
    assert float(far.abs().max()) < 2e-6
    assert float(diff[16, 17]) > float(diff[16, 19])  # falls off with distance


def test_hdr_output_conserves_each_channel_minus_outside(tiny_bank):
    # HDR in cd/m², response off: total L, M, S = background + gain · source · (1 − outside)
    x = torch.full((2, 3, 31, 31), 2.0, dtype=torch.float64)
    x[:, :, 15, 15] = torch.tensor([5e3, 4e3, 3e3], dtype=torch.float64)
    aug = RandomGlare(tiny_bank, p=1.0, mode="hdr", output="hdr", exposure=0.5, source_gain=(3.0, 30.0),
                      source_threshold=10.0)
    out = aug(x)
    m = stimulus_matrix()[:3]
    to_lms = lambda rgb: torch.einsum("ij,bjhw->bihw", m, rgb * 0.5)  # noqa: E731
    lms_in, lms_out = to_lms(x), to_lms(out)
    gain = aug._params["source_gain"].double()
    outside = tiny_bank.outside[aug._params["psf_index"], :3].double()
    # the source's weight: max_c = 2500 cd/m² against the threshold 10 × 100 cd/m², inside the ramp (1000 … 4000)
    w = _smoothstep(math.log(2500.0 / 1000.0) / math.log(4.0))
    source = w * lms_in[:, :, 15, 15]
    expected = lms_in.sum((-2, -1)) - source + gain[:, None] * source * (1 - outside)
    assert torch.allclose(lms_out.sum((-2, -1)), expected, rtol=1e-6)
    assert bool((outside > 1e-3).all())  # the test can tell outside from nothing
    whole = x.clone()
    whole[:, :, 15, 15] *= 1.7  # 4250 cd/m²: a whole source
    out = RandomGlare(tiny_bank, p=1.0, mode="hdr", output="hdr", exposure=0.5, source_gain=(3.0, 30.0),
                      source_threshold=10.0)(whole, params=aug._params)
    lms_in = to_lms(whole)
    source = lms_in[:, :, 15, 15]
    expected = lms_in.sum((-2, -1)) - source + gain[:, None] * source * (1 - outside)
    assert torch.allclose(to_lms(out).sum((-2, -1)), expected, rtol=1e-6)


def _smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3 - 2 * s)


def test_hdr_display_output(tiny_bank):
    x = torch.full((2, 3, 24, 24), 30.0)
    x[:, :, 12, 12] = 1e5
    for response in ("brightness", "linear"):
        out = RandomGlare(tiny_bank, p=1.0, mode="hdr", response=response, white_luminance=100.0)(x)
        assert float(out.min()) >= 0 and float(out.max()) <= 1
        assert float(out[0, 1, 12, 14]) > float(out[0, 1, 0, 0]) + 1e-3
    # the paper's response shows a background of 30 cd/m² against a 100 cd/m² white brighter than linearly
    bright = RandomGlare(tiny_bank, p=1.0, mode="hdr", response="brightness", encoding="linear")(x)
    assert float(bright[0, 1, 0, 0]) > 0.5


def test_ldr_brightness_response_uses_the_sensitivities(tiny_bank):
    x = _ldr_scene(b=1, level=0.1)
    a = RandomGlare(tiny_bank, p=1.0, response="brightness", k_cone=1.0, white_luminance=1.0)(x)
    b = RandomGlare(tiny_bank, p=1.0, response="brightness", k_cone=4.0, white_luminance=1.0)(x)
    assert a.shape == x.shape and float((a - b).abs().max()) > 1e-3


def test_gradients_flow_to_the_image(tiny_bank):
    x = _ldr_scene(b=2).requires_grad_()
    RandomGlare(tiny_bank, p=1.0)(x).sum().backward()
    assert bool(torch.isfinite(x.grad).all()) and float(x.grad.abs().sum()) > 0


@pytest.mark.parametrize("output, response", [("display", "brightness"), ("display", "linear"), ("hdr", None)])
def test_apply_glare_gradcheck_hdr(output, response):
    torch.manual_seed(0)
    k = torch.rand(1, 4, 3, 3, dtype=torch.float64)
    k = k / k.sum((-2, -1), keepdim=True) * 0.97
    x = torch.rand(1, 3, 4, 4, dtype=torch.float64) * 20 + 5
    x[..., 1, 2] = 400.0  # a source well above the threshold of 100 cd/m² (the selection is held fixed)
    matrices = (stimulus_matrix(), torch.from_numpy(lms_to_rgb_matrix()))
    f = lambda img: apply_glare(img, k, mode="hdr", output=output, response=response, white_luminance=2000.0,  # noqa: E731
                                source_threshold=0.05, source_gain=3.0, encoding="srgb", matrices=matrices)
    assert torch.autograd.gradcheck(f, (x.clone().requires_grad_(),), eps=1e-6, atol=1e-6)


# --- arguments --------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    (dict(pupil_radius=(3e-3, 4e-3)), "no bank entry"),
    (dict(mode="raw"), "mode"),
    (dict(output="png"), "output"),
    (dict(response="reinhard"), "response"),
    (dict(source_threshold=1.0), "source_threshold"),
    (dict(source_gain=(10.0, 1.0)), "source_gain"),
    (dict(source_gain=0.0), "source_gain"),
    (dict(ref_black_scale=1.0), "ref_black_scale"),
    (dict(exposure=-1.0), "exposure"),
])
def test_bad_arguments_raise(tiny_bank, kwargs, match):
    with pytest.raises(ValueError, match=match):
        RandomGlare(tiny_bank, **kwargs)


def test_support_holds_every_reachable_pixel_and_little_more():
    import torch.nn.functional as F

    from torchglare.pipeline.sources import source_support as _support

    def dilate(w, d):  # exact square dilation by d pixels
        m = (w > 0).double()
        m = F.max_pool2d(m, (1, 2 * d + 1), stride=1, padding=(0, d))
        return F.max_pool2d(m, (2 * d + 1, 1), stride=1, padding=(d, 0))

    g = torch.Generator().manual_seed(0)
    for shape, size in [((2, 1, 80, 70), 65), ((1, 1, 7, 5), 9), ((3, 1, 40, 33), 21), ((1, 1, 1, 1), 3)]:
        w = (torch.rand(shape, generator=g, dtype=torch.float64) > 0.995).double()
        w.view(-1)[0] = 1.0
        s = _support(w, size)
        b = -(-(size // 2) // 4)
        assert s.shape == w.shape
        assert bool((s >= dilate(w, size // 2)).all())  # every pixel a kernel reaches
        assert bool((s <= dilate(w, 5 * b - 1)).all())  # and none beyond (steps + 1)·b − 1


def test_hdr_source_threshold_zero_makes_every_lit_pixel_a_whole_source(tiny_bank):
    x = torch.full((1, 3, 24, 24), 2.0, dtype=torch.float64)
    x[:, :, 12, 12] = 1e4
    kw = dict(p=1.0, mode="hdr", output="hdr", source_gain=1.0)
    zero = RandomGlare(tiny_bank, source_threshold=0.0, **kw)
    out = zero(x)
    tiny = RandomGlare(tiny_bank, source_threshold=1e-9, **kw)(x, params=zero._params)
    assert torch.isfinite(out).all() and torch.allclose(out, tiny, rtol=1e-12, atol=0)
    assert not torch.allclose(out[..., 0, 0], x[..., 0, 0])  # the background pixels are spread too
