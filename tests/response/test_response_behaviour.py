"""The behaviours of Sec. 7.1 (Figs. 11–12) and Sec. 7.2 (Fig. 13), as assertions.

A glare pattern is modelled as a fixed retinal stimulus: a radial profile (201 samples across the
window) falling off exponentially from the source, slightly wider at long wavelengths (L > M > S,
as diffraction scales with λ) and exactly zero beyond 80 % of the window, so that some pixels
hold background only. Its rod stimulus is that of a white source (scotopic/photopic 2.46 for D65).
"""


import pytest
import torch

from torchglare.response import GlareResponse, combined_brightness, display

DTYPES = [torch.float32, torch.float64]
S_OVER_P = 2.46


def pattern(peak: float, dtype=torch.float64) -> tuple[torch.Tensor, torch.Tensor]:
    r = torch.linspace(0, 1, 201, dtype=torch.float64)
    widths = torch.tensor([0.10, 0.09, 0.07], dtype=torch.float64)[:, None]
    lms = peak * torch.exp(-r / widths) * (r <= 0.8)
    rod = S_OVER_P * peak * torch.exp(-r / 0.085) * (r <= 0.8)
    return lms[:, None, :].to(dtype), rod[None, None, :].to(dtype)  # (3, 1, N), (1, 1, N)


BACKGROUNDS = [1e-3, 1e-1, 10.0, 1e3]


@pytest.mark.parametrize("dtype", DTYPES)
def test_pattern_fades_as_background_rises(dtype):
    """Fig. 11: with fixed references, the pattern's contrast against the background falls."""
    lms, rod = pattern(1e4, dtype)
    contrast, visible = [], []
    for b in BACKGROUNDS:
        kw = dict(ref_black=0.0, ref_white=1e5)
        shown = display(lms, rod, background=b, **kw)
        bare = display(torch.zeros_like(lms), torch.zeros_like(rod), background=b, **kw)
        contrast.append(shown - bare)
        levels = combined_brightness(lms + b, rod + b) - combined_brightness(torch.tensor(b, dtype=dtype), torch.tensor(b, dtype=dtype))
        visible.append(int((levels >= 1).sum()))  # samples at least one just-noticeable step above
    tol = 1e-6 if dtype == torch.float32 else 1e-12
    for lo, hi in zip(contrast, contrast[1:]):
        assert (hi <= lo + tol).all()  # no sample gains contrast
        assert hi.sum() < lo.sum()  # and the pattern as a whole loses it
    assert visible == sorted(visible, reverse=True) and visible[-1] < 0.6 * visible[0]  # it shrinks


@pytest.mark.parametrize("dtype", DTYPES)
def test_reference_black_at_background_isolates_pattern(dtype):
    """Fig. 12: ref_black = background leaves the pure pattern on black."""
    lms, rod = pattern(1e4, dtype)
    only_background = (lms == 0).all(dim=0, keepdim=True).expand_as(lms)
    assert only_background.any()
    response = GlareResponse(ref_white=1e5).to(dtype)
    for b in BACKGROUNDS:
        response.ref_black.fill_(b)
        rgb = response(lms[None], rod[None], b)[0]
        assert (rgb[only_background] == 0).all()  # exactly black where there is no pattern
        c = display(lms, rod, ref_black=b, ref_white=1e5, background=b)
        assert (c[~only_background] > 0).all()  # the pattern itself survives
        # and it is the pattern's contrast of Fig. 11, rescaled: nothing else is left in it.
        t = lambda v: torch.tensor(v, dtype=dtype)
        lift = combined_brightness(lms + b, rod + b) - combined_brightness(t(b), t(b))
        span = combined_brightness(t(1e5), t(1e5)) - combined_brightness(t(b), t(b))
        torch.testing.assert_close(c, lift / span)


def _saturation(rgb: torch.Tensor, mask: torch.Tensor) -> float:
    """Mean HSV-style saturation (max − min) / max over the masked pixels of a (3, …) image."""
    hi, lo = rgb.amax(dim=0), rgb.amin(dim=0)
    return float(((hi - lo) / hi)[mask].mean())


def test_rod_dominated_scene_is_far_less_saturated():
    """Fig. 13a vs 13b: the same pattern is colourful by day (cones) and achromatic at night (rods)."""
    sat = {}
    for case, peak, bg in (("cone", 1e5, 1e3), ("rod", 1e-2, 1e-4)):
        lms, rod = pattern(peak)
        response = GlareResponse(ref_black=0.0, ref_white=peak + bg, encoding="linear").double()
        rgb = response(lms[None], rod[None], bg)[0]
        sat[case] = _saturation(rgb, lms[1] > 1e-2 * peak)
    assert sat["cone"] > 0.1  # visibly coloured
    assert sat["rod"] < 0.05 * sat["cone"]


def test_sudden_source_with_bleached_rods_and_insensitive_cones():
    """Fig. 13d against the adapted eye: the pattern shows less contrast and a smaller extent.

    Expected direction: with the rods saturated (k_rod·L^s ≥ 10 at every pixel) the rod term of
    Eq. 16 is the constant B^s(10), so the rods add nothing to any spatial difference; with a low
    cone sensitivity the cone stimulus moves down the TVI curve, where a given luminance ratio
    spans fewer levels (L·dB/dL never falls with L). Both effects lower the pattern's contrast
    against the background, pixel by pixel, relative to the adapted case (k_cone = k_rod = 1).
    """
    lms, rod = pattern(30.0)  # a headlight seen at night
    b = 0.01
    zeros = (torch.zeros_like(lms), torch.zeros_like(rod))
    out = {}
    for case, k_cone, k_rod in (("adapted", 1.0, 1.0), ("13d", 0.1, 1e4)):
        kw = dict(ref_black=0.0, ref_white=100.0, background=b, k_cone=k_cone, k_rod=k_rod)
        out[case] = display(lms, rod, **kw) - display(*zeros, **kw)
        if case == "13d":
            # every rod stimulus is at the ceiling: the rods contribute a constant only
            assert float(k_rod * b * S_OVER_P) >= 10
            cone_only = display(lms, torch.zeros_like(rod), **{**kw, "k_rod": 0.0}) - display(*zeros, **{**kw, "k_rod": 0.0})
            span = lambda k_r: combined_brightness(torch.tensor(100.0), torch.tensor(100.0), k_cone, k_r) - combined_brightness(torch.tensor(0.0), torch.tensor(0.0), k_cone, k_r)
            torch.testing.assert_close(out[case], cone_only * float(span(0.0) / span(k_rod)))
    assert (out["13d"] <= out["adapted"] + 1e-12).all()
    assert out["13d"].sum() < 0.7 * out["adapted"].sum()
    # visible extent: samples at least one level above the background, in the L channel
    t = lambda v: torch.tensor(v, dtype=torch.float64)
    jnd = {
        case: int(((combined_brightness(lms + b, rod + b, kc, kr) - combined_brightness(t(b), t(b), kc, kr)) >= 1).sum())
        for case, kc, kr in (("adapted", 1.0, 1.0), ("13d", 0.1, 1e4))
    }
    assert jnd["13d"] < jnd["adapted"]
