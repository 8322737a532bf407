import math

import pytest
import torch

from torchglare.response import BRIGHTNESS_FITS, TVI_CURVES, brightness, brightness_levels
from torchglare.response.brightness import _fit

from _response_reference import levels, special_luminances

DTYPES = [torch.float32, torch.float64]
# Ranges of the level test: cones over 0…1e8 (the paper's photopic range) and on to 1e12; rods
# over their whole range (Eq. 16 clamps rod stimulus at 10 cd/m²) and beyond.
RANGES = [("cone", 1e8), ("cone", 1e12), ("rod", 10.0), ("rod", 1e8)]


@pytest.fixture(scope="module")
def reference_levels():
    return {key: torch.tensor(levels(*key), dtype=torch.float64) for key in RANGES}


@pytest.mark.parametrize("key", RANGES)
@pytest.mark.parametrize("dtype", DTYPES)
def test_brightness_returns_every_level_of_eq15(reference_levels, key, dtype):
    photoreceptor, _ = key
    lum = reference_levels[key]
    index = torch.arange(len(lum), dtype=torch.float64)
    err = (brightness(lum.to(dtype), photoreceptor).double() - index).abs()
    fit = BRIGHTNESS_FITS[photoreceptor]
    slack = 0.0 if dtype == torch.float64 else 2e-3
    assert err.max() <= fit.max_error + slack  # the documented worst case
    assert err.max() <= 0.25  # the requirement
    if dtype == torch.float64:
        # Above the fitted span the closed form is exact to rounding.
        assert err[fit.weber_level :].max() < 1e-9
        assert err[:2].max() < 1e-12  # levels 0 and 1 exactly


def test_documented_worst_case_is_attained(reference_levels):
    """max_error is the measured value, not a loose bound."""
    for photoreceptor, up_to in (("cone", 1e8), ("rod", 10.0)):
        lum = reference_levels[(photoreceptor, up_to)]
        err = (brightness(lum, photoreceptor) - torch.arange(len(lum), dtype=torch.float64)).abs().max()
        assert BRIGHTNESS_FITS[photoreceptor].max_error - 1e-4 < err <= BRIGHTNESS_FITS[photoreceptor].max_error


@pytest.mark.parametrize("photoreceptor", ["cone", "rod"])
def test_brightness_levels_function_matches_direct_iteration(photoreceptor):
    lib = brightness_levels(photoreceptor, 1e8)
    ref = torch.tensor(levels(photoreceptor, 1e30), dtype=torch.float64)[: len(lib)]
    torch.testing.assert_close(lib, ref, rtol=1e-12, atol=0)
    assert lib[-1] >= 1e8 > lib[-2]


@pytest.mark.parametrize("photoreceptor", ["cone", "rod"])
def test_pieces_closed_forms(photoreceptor):
    fit = BRIGHTNESS_FITS[photoreceptor]
    low = torch.linspace(0, fit.level_one, 101, dtype=torch.float64)
    assert brightness(torch.zeros(()), photoreceptor) == 0
    torch.testing.assert_close(brightness(low, photoreceptor), low / fit.level_one, rtol=1e-14, atol=0)
    w = TVI_CURVES[photoreceptor].weber_fraction
    high = fit.weber_luminance * torch.logspace(0, 12, 50, dtype=torch.float64)
    exact = fit.weber_level + torch.log(high / fit.weber_luminance) / math.log1p(w)
    torch.testing.assert_close(brightness(high, photoreceptor), exact, rtol=1e-13, atol=1e-11)


@pytest.mark.parametrize("photoreceptor", ["cone", "rod"])
def test_monotone_concave_and_c1(photoreceptor):
    fit = BRIGHTNESS_FITS[photoreceptor]
    lum = torch.cat([torch.tensor([0.0]), torch.logspace(-8, 12, 40001)]).double().requires_grad_()
    b = brightness(lum, photoreceptor)
    (slope,) = torch.autograd.grad(b.sum(), lum)
    assert (b.diff() > 0).all()  # strictly increasing
    assert (slope > 0).all()
    assert (slope.diff() <= 1e-12 * slope[:-1]).all()  # concave: dB/dL never rises
    gain = (lum * slope)[1:]  # dB/dlnL, the levels per e-fold of luminance
    assert (gain.diff() >= -1e-9 * gain[:-1]).all()  # never falls: used by the Fig. 13d test
    for joint in (fit.level_one, fit.weber_luminance):
        x = torch.tensor([joint * (1 - 1e-9), joint * (1 + 1e-9)], dtype=torch.float64, requires_grad=True)
        y = brightness(x, photoreceptor)
        (g,) = torch.autograd.grad(y.sum(), x)
        assert abs(float((y[1] - y[0]).detach())) < 1e-6
        assert abs(float(g[1] / g[0]) - 1) < 1e-6  # C¹ at both joints


@pytest.mark.parametrize("photoreceptor", ["cone", "rod"])
def test_gradient_exactly_at_joints(photoreceptor):
    """At L = 0, L₁ and L_W exactly the derivative is the one-sided limit, not a sum of both sides."""
    fit = BRIGHTNESS_FITS[photoreceptor]
    lum = torch.tensor([0.0, fit.level_one, fit.weber_luminance], dtype=torch.float64, requires_grad=True)
    (g,) = torch.autograd.grad(brightness(lum, photoreceptor).sum(), lum)
    expected = torch.tensor([1 / fit.level_one, 1 / fit.level_one, fit.slope / fit.weber_luminance], dtype=torch.float64)
    torch.testing.assert_close(g, expected, rtol=1e-12, atol=0)


@pytest.mark.parametrize("photoreceptor", ["cone", "rod"])
@pytest.mark.parametrize("dtype", DTYPES)
def test_backward_with_and_without_graph_agree(photoreceptor, dtype):
    """The derivative has a fast in-place form (plain backward) and a differentiable one
    (create_graph=True); they must agree."""
    lum = torch.cat([torch.tensor([-2.0, 0.0]), torch.logspace(-8, 12, 2001)]).to(dtype).requires_grad_()
    (fast,) = torch.autograd.grad(brightness(lum, photoreceptor).sum(), lum)
    (graph,) = torch.autograd.grad(brightness(lum, photoreceptor).sum(), lum, create_graph=True)
    # the fast form takes the linear and Weber pieces' slopes from the fitted piece's expression at its
    # ends, which the fit's C¹ constraints make 1/L₁ and w/L to 2e-15 relative
    torch.testing.assert_close(fast, graph.detach(), rtol=4 * torch.finfo(dtype).eps + 2e-15, atol=0)
    assert fast[0] == 0  # a negative luminance: B = 0


@pytest.mark.parametrize("photoreceptor", ["cone", "rod"])
@pytest.mark.parametrize("dtype", DTYPES)
def test_blockwise_backward_shortcuts(photoreceptor, dtype):
    """A frame of cache-sized blocks: one all below L₁, one all on the Weber branch, one mixed with
    negatives and one NaN. Each block's shortcut gives the differentiable form's slope; the NaN stays NaN."""
    from torchglare.response.brightness import _CHUNK, _slope

    fit = BRIGHTNESS_FITS[photoreceptor]
    g = torch.Generator().manual_seed(5)
    low = torch.rand(_CHUNK, generator=g, dtype=torch.float64) * fit.level_one
    weber = fit.weber_luminance * torch.exp(torch.rand(_CHUNK, generator=g, dtype=torch.float64) * 20)
    mixed = torch.exp(torch.empty(_CHUNK, dtype=torch.float64).uniform_(-12, 12, generator=g))
    mixed[::7] *= -1
    mixed[3] = math.nan
    lum = torch.cat([low, weber, mixed]).to(dtype).requires_grad_()
    (fast,) = torch.autograd.grad(brightness(lum, photoreceptor, check_finite=False).sum(), lum)
    ref = _slope(lum.detach(), fit)
    assert torch.equal(fast[:_CHUNK], torch.full_like(low, 1 / fit.level_one, dtype=dtype))
    finite = ~torch.isnan(lum.detach())
    torch.testing.assert_close(fast[finite], ref[finite], rtol=8 * torch.finfo(dtype).eps + 2e-15, atol=0)
    assert bool(torch.isnan(fast[2 * _CHUNK + 3])) and bool((fast[2 * _CHUNK::7] == 0).all())


def test_recursion_is_not_the_ode():
    """In the Weber range the recursion gives 1/ln(1+w) levels per e-fold, the ODE 1/w (DESIGN §5)."""
    w = TVI_CURVES["cone"].weber_fraction
    lum = torch.tensor([1e3, 1e6], dtype=torch.float64)
    per_efold = float(brightness(lum).diff() / math.log(1e3))
    assert per_efold == pytest.approx(1 / math.log1p(w), rel=1e-12)
    assert per_efold / (1 / w) - 1 > 0.025


@pytest.mark.parametrize("photoreceptor,degree", [("cone", 8), ("rod", 4)])
def test_stored_fit_is_reproducible(photoreceptor, degree):
    fresh = _fit(photoreceptor, degree)
    stored = BRIGHTNESS_FITS[photoreceptor]
    assert fresh.weber_level == stored.weber_level
    assert fresh.level_one == pytest.approx(stored.level_one, rel=1e-14)
    assert fresh.weber_luminance == pytest.approx(stored.weber_luminance, rel=1e-13)
    assert fresh.slope == pytest.approx(stored.slope, rel=1e-14)
    torch.testing.assert_close(torch.tensor(fresh.poly), torch.tensor(stored.poly), rtol=1e-7, atol=1e-9)
    assert fresh.max_error <= stored.max_error


@pytest.mark.parametrize("photoreceptor", ["cone", "rod"])
def test_float32_agrees_with_float64(photoreceptor):
    lum = torch.logspace(-6, 8, 4001, dtype=torch.float64)
    b64 = brightness(lum, photoreceptor)
    b32 = brightness(lum.float(), photoreceptor).double()
    assert ((b32 - b64).abs() / b64).max() < 1e-4


@pytest.mark.parametrize("photoreceptor", ["cone", "rod"])
def test_brightness_gradcheck(photoreceptor):
    fit = BRIGHTNESS_FITS[photoreceptor]
    l1, lw = fit.level_one, fit.weber_luminance
    pts = [0.3 * l1, 0.8 * l1, 1.7 * l1, (l1 * lw) ** 0.5, 0.7 * lw, 2 * lw, 30 * lw]
    lum = torch.tensor(pts, dtype=torch.float64, requires_grad=True)
    f = lambda v: brightness(v, photoreceptor)
    assert torch.autograd.gradcheck(f, (lum,), eps=1e-7 * l1)
    assert torch.autograd.gradgradcheck(f, (lum,), eps=1e-7 * l1, atol=1e-5)


@pytest.mark.parametrize("photoreceptor", ["cone", "rod"])
@pytest.mark.parametrize("dtype", DTYPES)
def test_brightness_finite_everywhere(photoreceptor, dtype):
    fit = BRIGHTNESS_FITS[photoreceptor]
    rel = 1e-6 if dtype == torch.float64 else 1e-3
    pts = special_luminances(rel)
    for joint in (fit.level_one, fit.weber_luminance):
        pts += [joint, joint * (1 - rel), joint * (1 + rel)]
    lum = torch.tensor(pts, dtype=dtype, requires_grad=True)
    b = brightness(lum, photoreceptor)
    (g,) = torch.autograd.grad(b.sum(), lum, create_graph=True)
    (gg,) = torch.autograd.grad(g.sum(), lum)
    assert torch.isfinite(b).all() and torch.isfinite(g).all() and torch.isfinite(gg).all()
    assert (b >= 0).all() and (g >= 0).all()


def test_negative_luminance_is_clamped_to_zero():
    lum = torch.tensor([-1e3, -1e-3, -0.0], dtype=torch.float64, requires_grad=True)
    b = brightness(lum, "cone")
    (g,) = torch.autograd.grad(b.sum(), lum)
    assert (b == 0).all()
    assert torch.isfinite(g).all() and (g[:2] == 0).all()


def test_brightness_bad_input():
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="luminance contains NaN or inf"):
            brightness(torch.tensor([1.0, bad]), "rod")
    with pytest.raises(ValueError, match="photoreceptor"):
        brightness(torch.ones(1), "photopic")
    with pytest.raises(TypeError, match="floating-point"):
        brightness(torch.ones(2, dtype=torch.int64))
    # The documented opt-out skips the check; NaN then propagates (it is not hidden).
    out = brightness(torch.tensor([1.0, math.nan]), check_finite=False)
    assert torch.isnan(out[1]) and torch.isfinite(out[0])


@pytest.mark.parametrize("shape", [(), (5,), (2, 3, 8, 9)])
def test_brightness_shapes_and_devices(shape):
    lum = torch.rand(shape) * 1e3
    out = brightness(lum)
    assert out.shape == lum.shape and out.dtype == lum.dtype
    meta = brightness(torch.empty(shape, device="meta"), check_finite=False)
    assert meta.shape == lum.shape and meta.device.type == "meta"  # no host-side constants


def test_blockwise_cpu_path_matches_the_plain_formula_and_its_gradient():
    from torchglare.response.brightness import _CHUNK, _slope, _value_plain

    x = torch.exp(torch.empty(2 * _CHUNK + 12345, dtype=torch.float64).uniform_(-30, 30, generator=torch.Generator().manual_seed(1)))
    x[::997] = 0.0
    for name, fit in BRIGHTNESS_FITS.items():
        x_ = x.clone().requires_grad_(True)
        y = brightness(x_, name)
        assert torch.allclose(y, _value_plain(x, fit), rtol=1e-12, atol=1e-12), name
        (g,) = torch.autograd.grad(y.sum(), x_)
        assert torch.allclose(g, _slope(x, fit), rtol=1e-12, atol=1e-15), name


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_blocks_on_one_piece_take_its_shortcut_with_the_same_values(dtype):
    """Blocks wholly below level 1 or wholly on the Weber branch are evaluated by that piece alone: sorted
    luminances make such blocks (and mixed ones at the joints); every value as the plain float64 formula's
    (in float32 the mixed blocks by the chord table, within its bound: test_response_table.py)."""
    from torchglare.response.brightness import _CHUNK, _value_plain

    g = torch.Generator().manual_seed(3)
    x = torch.exp(torch.empty(6 * _CHUNK + 777, dtype=torch.float64).uniform_(-12, 20, generator=g)).sort().values
    x[:5] = 0.0
    for name, fit in BRIGHTNESS_FITS.items():
        below, weber = x <= fit.level_one, x >= fit.weber_luminance
        assert below[: 2 * _CHUNK].all() or weber[-2 * _CHUNK :].all()  # whole blocks on one piece exist
        y = brightness(x.to(dtype), name).double()
        ref = _value_plain(x, fit)
        tol = 1e-6 if dtype == torch.float32 else 1e-12
        blocks = torch.arange(len(x)) // _CHUNK
        one_piece = torch.zeros(len(x), dtype=torch.bool)
        for b in range(int(blocks.max()) + 1):  # the blocks wholly on one piece: their shortcut, exact
            part = blocks == b
            one_piece[part] = bool(below[part].all() or weber[part].all())
        assert one_piece.any() and not one_piece.all()
        assert torch.allclose(y[one_piece], ref[one_piece], rtol=tol, atol=tol), name
        table = 7e-5 if dtype == torch.float32 else tol
        assert torch.allclose(y, ref, rtol=tol, atol=table), name
        assert bool((y[1:] >= y[:-1]).all()), name  # still monotone across the blocks' seams
