"""The float32 fast paths of the response stage: the chord table of B^p / B^s (``brightness_table.py``)
and the one-pass frame (``one_pass.py``), against the float64 fit and the exact float32 path."""

import math

import kornia
import pytest
import torch

from torchglare.colorimetry import lms_to_rgb_matrix
from torchglare.response import BRIGHTNESS_FITS, GlareResponse, brightness, combined_brightness, glare_response, rgb_to_stimulus
from torchglare.response.brightness import _CHUNK, _slope, _value_of_ratio, _value_plain
from torchglare.response.brightness_table import TABLE_BITS, table_brightness_
from torchglare.response.one_pass import BLOCK_PIXELS, one_pass_response

BOUND = {"cone": 7e-5, "rod": 2e-5}  # levels, the module docstring's, for luminances up to LIMIT
LIMIT = 1e12
SHIFT = 32 - TABLE_BITS


def _segments(fit, midpoint: bool) -> torch.Tensor:
    """Every segment's first float32 r (or its midpoint) up to LIMIT cd/m²."""
    i = torch.arange(0x7F800000 >> SHIFT, dtype=torch.int64)
    r = ((i << SHIFT) | ((1 << (SHIFT - 1)) if midpoint else 0)).to(torch.int32).view(torch.float32)
    return r[r <= LIMIT / fit.level_one]


@pytest.mark.parametrize("name", ["cone", "rod"])
def test_chord_table_is_within_its_bound_at_every_node_and_midpoint(name):
    fit = BRIGHTNESS_FITS[name]
    for midpoint in (False, True):
        r = _segments(fit, midpoint)
        exact = _value_of_ratio(r.double(), fit)  # the float64 fit
        err = (table_brightness_(r.clone(), fit, 0.0).double() - exact).abs()
        assert err.max() <= BOUND[name], (midpoint, float(err.max()))
        linear = r.double() < 1.0  # below level 1 B is linear: the chord is B itself
        assert (err[linear] <= 1e-7 * exact[linear].clamp_min(1e-30) + 1e-37).all()
        if midpoint:  # where the chord is farthest from a curved B: the bound is not a loose one
            assert err.max() >= BOUND[name] / 4


@pytest.mark.parametrize("name", ["cone", "rod"])
def test_brightness_of_a_large_float32_tensor_is_within_the_bound_of_the_fit(name):
    fit = BRIGHTNESS_FITS[name]
    g = torch.Generator().manual_seed(5)
    x = (10 ** (torch.rand(3 * _CHUNK + 777, generator=g, dtype=torch.float64) * 24 - 12)).float()
    x[::101] = 0.0
    got = brightness(x, name)
    ref = _value_plain(x.double(), fit)
    assert (got.double() - ref).abs().max() <= BOUND[name]
    exact = brightness(x.clone().requires_grad_(), name).detach()  # the exact float32 path
    assert not torch.equal(got, exact)  # the table was used (it is not the exact function)
    assert (exact.double() - ref).abs().max() <= 1e-6 * ref.abs().max()


def test_table_takes_zero_negative_tiny_huge_and_non_finite_values_as_the_exact_path_does():
    n = 4 * _CHUNK
    x = torch.full((n,), 3.0)
    special = torch.tensor([0.0, -0.0, -1.0, -1e30, 1e-45, 1e-40, 1e-30, 1e-3, 1.0, math.inf])
    x[:10] = special
    x[2 * _CHUNK] = -math.inf  # blocks of their own: NaN and −inf send a block to the exact function
    x[3 * _CHUNK] = math.nan
    for name, fit in BRIGHTNESS_FITS.items():
        x[8] = 1e38 * fit.level_one  # r = 1e38, near float32's largest
        got = brightness(x, name, check_finite=False)
        exact = brightness(x.clone().requires_grad_(), name, check_finite=False).detach()
        assert not torch.equal(got, exact)  # the table's blocks
        assert (got[:4] == 0).all() and got[9] == math.inf  # negatives, −0 and 0 give 0; inf gives inf
        assert got[2 * _CHUNK] == 0 and torch.isnan(got[3 * _CHUNK])
        # tiny (subnormal r), small and huge (r near float32's largest): the exact path's r, the table's value
        assert torch.allclose(got[4:9].double(), exact[4:9].double(), rtol=1e-6, atol=BOUND[name]), name
        assert 200 < got[8] < math.inf


def test_the_table_is_used_only_for_float32_on_the_cpu_without_gradient():
    fit = BRIGHTNESS_FITS["cone"]
    x = (10 ** (torch.rand(3 * _CHUNK) * 12 - 4)).float()
    ref = _value_plain(x.double(), fit)
    table = brightness(x)
    x_ = x.clone().requires_grad_()
    y = brightness(x_)  # a gradient to keep: the exact function and its derivative
    (g,) = torch.autograd.grad(y.sum(), x_)
    torch.testing.assert_close(g, _slope(x, fit))
    assert (y.detach().double() - ref).abs().max() <= 1e-6 * ref.abs().max()
    assert not torch.equal(table, y.detach())
    with torch.no_grad():  # autograd off: nothing to keep, the table again
        assert torch.equal(brightness(x.clone().requires_grad_()), table)
    torch.testing.assert_close(brightness(x.double()), ref, rtol=1e-12, atol=1e-12)  # float64: exact
    small = x[: 2 * _CHUNK]  # one block or less: exact, so small results (the docstrings') are the fit's
    assert torch.equal(brightness(small), brightness(small.clone().requires_grad_()).detach())


# --- the one-pass frame ------------------------------------------------------------------------------


def _frame(batch=2, height=130, width=170, seed=0):
    g = torch.Generator().manual_seed(seed)
    lum = 10 ** (torch.rand(batch, 1, height, width, generator=g, dtype=torch.float64) * 10 - 4)
    return (lum * (0.3 + 1.4 * torch.rand(batch, 3, height, width, generator=g, dtype=torch.float64))).float()


SETTINGS = [
    dict(),
    dict(background=0.5),
    dict(background=0.02, background_rod=0.3, ref_black=0.05, ref_white=40.0),
    dict(k_cone=0.3, k_rod=2.0, rod_saturation=3.0, ref_black=0.01, ref_white=500.0),
    dict(ref_white=torch.tensor(800.0), k_cone=torch.tensor(1.5), encoding="srgb"),
]


@pytest.mark.parametrize("settings", SETTINGS)
@pytest.mark.parametrize("joint", [True, False])
def test_one_pass_frame_equals_the_exact_path_within_the_tables_bound(settings, joint):
    """GlareResponse on a float32 frame without gradient takes the one pass; it agrees with the float64
    result to the tables' bound carried through Eq. 17–18 (plus float32 rounding), as closely as the
    exact float32 path does, which it is otherwise the same as."""
    lms, rod = rgb_to_stimulus(_frame())  # views of one (B, 4, H, W) tensor, as the pipeline's
    if not joint:
        lms, rod = lms.clone(), rod.clone()
    assert lms.shape[-1] * lms.shape[-2] % BLOCK_PIXELS  # a partial last block
    forward = dict(background=settings.get("background"), background_rod=settings.get("background_rod"))
    module = GlareResponse(**{k: v for k, v in settings.items() if k not in forward}, check_finite=False)
    got = module(lms, rod, **forward)
    exact32 = module(lms.clone().requires_grad_(), rod, **forward).detach()
    ref = module.double()(lms.double(), rod.double(), **forward)
    assert got.dtype == torch.float32 and got.is_contiguous()
    black, white = (float(settings.get(k, d)) for k, d in (("ref_black", 0.0), ("ref_white", 100.0)))
    sens = [float(settings.get(k, d)) for k, d in (("k_cone", 1.0), ("k_rod", 1.0), ("rod_saturation", 10.0))]
    span = float(combined_brightness(torch.tensor(white, dtype=torch.float64), torch.tensor(white, dtype=torch.float64), *sens)
                 - combined_brightness(torch.tensor(black, dtype=torch.float64), torch.tensor(black, dtype=torch.float64), *sens))
    per_channel = torch.from_numpy(abs(lms_to_rgb_matrix("sRGB")).sum(1)) * BOUND["cone"] + BOUND["rod"]
    slope = 1.0 if settings.get("encoding") != "srgb" else 12.92  # the sRGB curve's steepest slope
    tol = slope * per_channel.view(3, 1, 1) / span + 2e-6 * ref.abs().clamp_min(1.0)
    assert ((got.double() - ref).abs() <= tol).all()
    assert ((exact32.double() - ref).abs() <= tol).all()
    assert not torch.equal(got, exact32)  # the one pass was taken


def test_one_pass_takes_settings_per_image_as_each_image_alone():
    """Settings of shape (B, 1, 1, 1) (RandomGlare's per-sample references and sensitivities): each
    image as if it were rendered alone with its numbers, and as the exact path within the bound."""
    lms, rod = rgb_to_stimulus(_frame(batch=2))
    per_image = dict(ref_black=torch.tensor([0.0, 0.05]), ref_white=torch.tensor([300.0, 40.0]),
                     k_cone=torch.tensor([1.0, 0.5]), k_rod=torch.tensor([2.0, 1.0]))
    settings = {k: v.view(2, 1, 1, 1) for k, v in per_image.items()}
    got = glare_response(lms, rod, **settings, rod_saturation=5.0, check_finite=False)
    for i in range(2):
        alone = glare_response(lms[i : i + 1], rod[i : i + 1], **{k: float(v[i]) for k, v in per_image.items()},
                               rod_saturation=5.0)
        assert torch.equal(got[i : i + 1], alone)
    exact = glare_response(lms.clone().requires_grad_(), rod, **settings, rod_saturation=5.0, check_finite=False).detach()
    assert not torch.equal(got, exact)
    torch.testing.assert_close(got, exact, rtol=2e-5, atol=4e-5)


def test_one_pass_srgb_is_kornias_curve_on_its_linear_values():
    lms, rod = rgb_to_stimulus(_frame(batch=1))
    linear = glare_response(lms, rod, ref_white=300.0, encoding="linear")
    srgb = glare_response(lms, rod, ref_white=300.0, encoding="srgb")
    # the curve by its chord table: within 1e-6·max(1, x^(1/2.4)) of kornia's (torchglare.response.srgb_table)
    ref = kornia.color.linear_rgb_to_rgb(linear.double())
    bound = 1e-6 * torch.maximum(torch.ones_like(ref), linear.double().abs() ** (1 / 2.4))
    assert ((srgb.double() - ref).abs() <= bound).all()
    assert not torch.equal(srgb, linear)


def test_one_pass_takes_non_finite_stimulus_as_the_exact_path_does():
    lms, rod = rgb_to_stimulus(_frame(batch=1))
    lms, rod = lms.clone(), rod.clone()
    lms[0, 0, 3, 4], lms[0, 1, 50, 60], lms[0, 2, 120, 8] = math.nan, -math.inf, math.inf
    rod[0, 0, 100, 7] = math.inf  # held at the bleaching ceiling: finite
    lms[0, :, 9, 9] = -1.0  # negative stimulus counts as 0
    got = glare_response(lms, rod, check_finite=False)
    exact = glare_response(lms.clone().requires_grad_(), rod, check_finite=False).detach()
    assert torch.equal(torch.isnan(got), torch.isnan(exact)) and torch.equal(torch.isinf(got), torch.isinf(exact))
    finite = torch.isfinite(exact)
    assert finite.sum() == exact.numel() - 6 and torch.isfinite(got[0, :, 100, 7]).all()  # NaN and +inf: 3 channels each
    assert torch.allclose(got[finite], exact[finite], rtol=1e-5, atol=1e-5)


def test_one_pass_applies_only_where_documented_and_is_the_same_with_one_thread():
    image = _frame(batch=2)
    lms, rod = rgb_to_stimulus(image)
    matrix = torch.from_numpy(lms_to_rgb_matrix("sRGB"))
    settings = dict(ref_black=0.0, ref_white=100.0, background=0.0, background_rod=None, k_cone=1.0, k_rod=1.0,
                    rod_saturation=10.0)
    assert one_pass_response(lms, rod, matrix, "linear", **settings) is not None
    refused = [
        (lms.double(), rod.double(), {}),  # float64: exact
        (lms[..., :60, :60], rod[..., :60, :60], {}),  # 3600 pixels: exact
        (lms, rod[:1], {}),  # rods broadcast over the batch
        (lms.clone().requires_grad_(), rod, {}),  # a gradient to keep
        (lms, rod, dict(ref_white=torch.tensor([100.0, 200.0, 300.0]).view(3, 1, 1))),  # per channel
        (lms, rod, dict(background=torch.rand(2, 3, 1, 1))),
    ]
    for l, r, change in refused:
        assert one_pass_response(l, r, matrix, "linear", **{**settings, **change}) is None
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        one = glare_response(lms, rod)
    finally:
        torch.set_num_threads(threads)
    assert torch.equal(one, glare_response(lms, rod))
    assert torch.equal(GlareResponse().forward_rgb(image), glare_response(lms, rod))
