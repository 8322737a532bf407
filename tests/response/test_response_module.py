import math

import kornia
import numpy as np
import pytest
import torch

from torchglare import colorimetry
from torchglare.response import (
    GlareResponse,
    RgbToStimulus,
    display,
    lms_to_rgb,
    rgb_to_stimulus,
    stimulus_matrix,
)

DTYPES = [torch.float32, torch.float64]


# --- stimulus (RGB → LMS, rod) and Eq. 18 ------------------------------------------------------


def test_stimulus_matrix_comes_from_colorimetry():
    m = stimulus_matrix("sRGB").numpy()
    np.testing.assert_array_equal(m[:3], colorimetry.rgb_to_lms_matrix("sRGB"))
    np.testing.assert_array_equal(m[3], colorimetry.rgb_to_scotopic_weights("sRGB"))


@pytest.mark.parametrize("dtype", DTYPES)
def test_rgb_to_stimulus(dtype):
    image = torch.rand(2, 3, 5, 7, dtype=dtype) * 100
    lms, rod = rgb_to_stimulus(image)
    assert lms.shape == (2, 3, 5, 7) and rod.shape == (2, 1, 5, 7) and lms.dtype == rod.dtype == dtype
    m = stimulus_matrix().to(dtype)
    torch.testing.assert_close(lms, torch.einsum("ij,bjhw->bihw", m[:3], image))
    torch.testing.assert_close(rod, torch.einsum("j,bjhw->bhw", m[3], image)[:, None])
    # A grey of Y cd/m² has L = M = S = Y.
    grey = torch.full((3, 2, 2), 42.0, dtype=torch.float64)
    lms, rod = rgb_to_stimulus(grey)
    torch.testing.assert_close(lms, torch.full_like(lms, 42.0), rtol=1e-12, atol=0)
    torch.testing.assert_close(rod, torch.full_like(rod, 42.0 * float(m[3].sum())))
    module = RgbToStimulus()
    for a, b in zip(module(image), rgb_to_stimulus(image)):
        torch.testing.assert_close(a, b)
    with pytest.raises(ValueError, match=r"\(\*, 3, H, W\)"):
        rgb_to_stimulus(torch.ones(4, 5, 5))
    with pytest.raises(ValueError, match="colourspace"):
        rgb_to_stimulus(image, "not-a-colourspace")


def test_lms_to_rgb_equal_lms_gives_equal_rgb_and_inverts_stimulus():
    c = torch.full((3, 1, 4), 0.37, dtype=torch.float64)
    torch.testing.assert_close(lms_to_rgb(c), c, rtol=1e-12, atol=1e-14)
    image = torch.rand(3, 4, 4, dtype=torch.float64)
    lms, _ = rgb_to_stimulus(image)
    torch.testing.assert_close(lms_to_rgb(lms), image, rtol=1e-10, atol=1e-12)


# --- GlareResponse ------------------------------------------------------------------------------


def _stimulus(dtype=torch.float64, shape=(2, 3, 6, 5)):
    g = torch.Generator().manual_seed(1)
    lms = (10 ** (torch.rand(shape, generator=g, dtype=torch.float64) * 8 - 4)).to(dtype)
    rod = (10 ** (torch.rand(shape[:-3] + (1,) + shape[-2:], generator=g, dtype=torch.float64) * 6 - 5)).to(dtype)
    return lms, rod


@pytest.mark.parametrize("dtype", DTYPES)
def test_module_equals_functions(dtype):
    lms, rod = _stimulus(dtype)
    bg = torch.tensor([0.2, 0.3, 0.1], dtype=dtype).view(3, 1, 1)
    module = GlareResponse(ref_black=0.01, ref_white=300.0, k_cone=0.7, k_rod=2.0, rod_saturation=8.0,
                           encoding="linear").to(dtype)
    expected = lms_to_rgb(
        display(lms, rod, ref_black=0.01, ref_white=300.0, background=bg, background_rod=0.05, k_cone=0.7, k_rod=2.0, rod_saturation=8.0)
    )
    got = module(lms, rod, bg, background_rod=0.05)
    assert got.shape == lms.shape and got.dtype == dtype
    tol = dict(rtol=1e-12, atol=1e-12) if dtype == torch.float64 else dict(rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(got, expected, **tol)
    srgb = GlareResponse(ref_black=0.01, ref_white=300.0, k_cone=0.7, k_rod=2.0, rod_saturation=8.0, encoding="srgb").to(dtype)
    torch.testing.assert_close(srgb(lms, rod, bg, background_rod=0.05), kornia.color.linear_rgb_to_rgb(got), **tol)


def test_forward_rgb_builds_on_rgb_to_stimulus():
    module = GlareResponse(ref_black=0.0, ref_white=500.0).double()
    image = torch.rand(2, 3, 4, 4, dtype=torch.float64) * 1e3
    torch.testing.assert_close(module.forward_rgb(image), module(*rgb_to_stimulus(image)))
    # An RGB background is converted like the image: its scotopic luminance is its own.
    bg = torch.tensor([0.5, 0.2, 0.1], dtype=torch.float64).view(3, 1, 1)
    bg_lms, bg_rod = rgb_to_stimulus(bg)
    torch.testing.assert_close(
        module.forward_rgb(image, bg), module(*rgb_to_stimulus(image), bg_lms, background_rod=bg_rod)
    )
    # A number is a grey.
    w = float(stimulus_matrix()[3].sum())
    torch.testing.assert_close(module.forward_rgb(image, 2.0), module(*rgb_to_stimulus(image), 2.0, background_rod=2.0 * w))
    # Grey in, grey out (equal LMS → equal RGB, Eq. 18).
    grey = module.forward_rgb(torch.full((1, 3, 2, 2), 37.0, dtype=torch.float64))
    torch.testing.assert_close(grey, grey[:, :1].expand_as(grey), rtol=1e-12, atol=1e-12)


def test_module_buffers_parameters_and_state():
    default = GlareResponse()
    assert list(default.parameters()) == []
    assert set(default.state_dict()) == {"k_cone", "k_rod", "rod_saturation", "ref_black", "ref_white"}
    learn = GlareResponse(learnable=("k_cone", "ref_white"))
    assert {n for n, _ in learn.named_parameters()} == {"k_cone", "ref_white"}
    every = GlareResponse(learnable=True)
    assert len(list(every.parameters())) == 5
    lms, rod = _stimulus(torch.float32)
    every(lms, rod).sum().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in every.parameters())
    assert every.k_cone.grad != 0 and every.ref_white.grad != 0
    per_channel = GlareResponse(ref_white=torch.tensor([100.0, 200.0, 300.0]).view(3, 1, 1))
    assert per_channel(lms, rod).shape == lms.shape
    double = GlareResponse().double()
    assert double.lms_to_rgb.dtype == torch.float64 and double(*_stimulus()).dtype == torch.float64
    with pytest.raises(ValueError, match="learnable"):
        GlareResponse(learnable=("k_cones",))
    with pytest.raises(ValueError, match="encoding"):
        GlareResponse(encoding="gamma")
    with pytest.raises(ValueError, match="rod_saturation"):
        GlareResponse(rod_saturation=-1.0)
    with pytest.raises(ValueError, match="ref_white"):
        GlareResponse(ref_white=math.nan)


def test_module_gradcheck_stimulus_and_parameters():
    module = GlareResponse(ref_black=0.02, ref_white=150.0, k_cone=0.9, k_rod=1.1, learnable=True).double()
    lms, rod = _stimulus(torch.float64, (1, 3, 2, 2))
    lms.requires_grad_()
    rod.requires_grad_()
    names = ["k_cone", "k_rod", "ref_black", "ref_white"]
    params = [getattr(module, n).detach().clone().requires_grad_() for n in names]

    def f(lms, rod, *values):
        overrides = dict(zip(names, values))
        return torch.func.functional_call(module, overrides, (lms, rod), {"background": 0.01})

    args = (lms, rod, *params)
    assert torch.autograd.gradcheck(f, args, eps=1e-8)
    assert torch.autograd.gradgradcheck(f, args, eps=1e-8, atol=1e-5)


def test_module_bad_input():
    module = GlareResponse()
    lms, rod = _stimulus(torch.float32)
    with pytest.raises(ValueError, match=r"lms must have shape \(\*, 3, H, W\)"):
        module(lms[:, :2], rod)
    with pytest.raises(ValueError, match=r"rod must have shape \(\*, 1, H, W\)"):
        module(lms, lms)
    bad = lms.clone()
    bad[0, 1, 2, 3] = math.nan
    with pytest.raises(ValueError, match="lms contains NaN"):
        module(bad, rod)
    bad_rod = rod.clone()
    bad_rod[..., 0, 0] = math.inf
    with pytest.raises(ValueError, match="rod contains NaN"):
        module(lms, bad_rod)
    with pytest.raises(ValueError, match="background"):
        module(lms, rod, torch.tensor(math.nan))
    # finite but beyond what float32 brightness holds: was a silent NaN (L/L₁ overflowed, inf − inf in Eq. 18)
    huge = lms.clone()
    huge[0, 0, 1, 1] = 1e38
    with pytest.raises(ValueError, match=r"lms reaches 1e\+38 cd/m²; torch.float32 luminance must be at most 3.4e\+30"):
        module(huge, rod)
    edge = lms.clone()
    edge[0, :, 1, 1] = 3e30
    assert torch.isfinite(module(edge, rod.clone().fill_(3e30))).all()
    assert torch.isfinite(module(huge.double(), rod.double())).all()  # float64 holds it
    with pytest.raises(ValueError, match="image contains NaN"):
        module.forward_rgb(bad)
    swapped = GlareResponse(ref_black=100.0, ref_white=1.0)
    with pytest.raises(ValueError, match="ref_white"):
        swapped(lms, rod)
    with pytest.raises(ValueError, match="ref_white"):
        swapped.forward_rgb(lms)
    fast = GlareResponse(check_finite=False)
    out = fast(bad, rod)
    assert torch.isnan(out[0, :, 2, 3]).any() and torch.isfinite(out[1]).all()


def test_real_hdr_photograph_with_negative_pixels(shared_data):
    """Desk.exr holds ~10⁴ slightly negative pixels; the response stays finite, with finite gradients."""
    OpenEXR = pytest.importorskip("OpenEXR")
    with OpenEXR.File(str(shared_data / "openexr-images" / "Desk.exr")) as f:
        rgba = np.asarray(f.channels()["RGBA"].pixels, dtype=np.float32)
    image = torch.from_numpy(rgba[::4, ::4, :3].copy()).permute(2, 0, 1)[None] * 100  # cd/m²
    assert (image < 0).any()
    image.requires_grad_()
    out = GlareResponse(ref_black=0.0, ref_white=1e3, encoding="srgb").forward_rgb(image)
    (g,) = torch.autograd.grad(out.sum(), image)
    assert torch.isfinite(out).all() and torch.isfinite(g).all()


def test_module_traces_into_one_graph():
    """torch.compile sees the whole stage (both entry points, forward and backward) without a
    graph break when check_finite=False (dynamo tracing only; benchmarks time the compiled code)."""
    module = GlareResponse(check_finite=False, encoding="srgb", learnable=("k_cone",))
    image = torch.rand(1, 3, 4, 4) * 100
    lms, rod = rgb_to_stimulus(image)
    for fn, args in ((module, (lms, rod, 0.5)), (module.forward_rgb, (image,))):
        torch._dynamo.reset()
        explanation = torch._dynamo.explain(fn)(*args)
        assert explanation.graph_break_count == 0 and explanation.graph_count == 1


def test_per_channel_path_for_compile_equals_eager_path():
    """The per-channel path ``_fused`` (what torch.compile traces) computes the same as the batched path,
    with per-channel references, backgrounds and sensitivities."""
    ref_white = torch.tensor([100.0, 200.0, 300.0], dtype=torch.float64).view(3, 1, 1)
    k_cone = torch.tensor([0.5, 2.0], dtype=torch.float64).view(2, 1, 1, 1)
    module = GlareResponse(ref_black=0.01, ref_white=ref_white, k_cone=k_cone, encoding="linear").double()
    lms, rod = _stimulus(torch.float64)
    for background, background_rod in ((None, None), (0.3, None), (torch.tensor([0.1, 0.2, 0.3], dtype=torch.float64).view(3, 1, 1), 0.05)):
        eager = module(lms, rod, background, background_rod=background_rod)
        from torchglare.response.module import SETTINGS, _display_args, _fused

        args = _display_args(lms, background, background_rod, {name: getattr(module, name) for name in SETTINGS})
        torch.testing.assert_close(_fused(lms, rod, args, module.lms_to_rgb), eager, rtol=1e-12, atol=1e-12)


def test_no_host_round_trips_on_another_device():
    """On the meta device (no data, any host access would fail) the whole stage runs, forward and
    backward, so constants are built on the input's device and nothing moves to the CPU."""
    module = GlareResponse(check_finite=False, learnable=("ref_white",), encoding="srgb").to("meta")
    lms = torch.empty(2, 3, 4, 5, device="meta", requires_grad=True)
    rod = torch.empty(2, 1, 4, 5, device="meta")
    out = module(lms, rod, 0.5, background_rod=torch.empty(3, 1, 1, device="meta"))
    out.sum().backward()
    assert out.shape == (2, 3, 4, 5) and lms.grad.device.type == "meta"
    assert module.forward_rgb(torch.empty(1, 3, 4, 5, device="meta"), 0.2).device.type == "meta"


def test_functional_twin_makes_no_host_round_trips_either():
    """glare_response on the meta device: its matrix is built on the input's device, and with
    check_finite=False no setting tensor is read back."""
    from torchglare.response import glare_response

    lms = torch.empty(2, 3, 4, 5, device="meta", requires_grad=True)
    rod = torch.empty(2, 1, 4, 5, device="meta")
    white = torch.empty(3, 1, 1, device="meta")
    out = glare_response(lms, rod, 0.5, 0.0, white, rod_saturation=torch.empty((), device="meta"), encoding="srgb",
                         check_finite=False)
    out.sum().backward()
    assert out.shape == (2, 3, 4, 5) and lms.grad.device.type == "meta"
