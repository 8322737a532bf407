"""Gradients of the glare augmentation match finite differences, highlights included (issue 14, item 3).

LDR sources weigh ``smoothstep((r − t)/(1 − t))`` with the weight in the graph, so the derivative is
right at the threshold, inside the ramp, at 1.0 (one-sided: the input's domain ends there) and above
(clamped: zero). HDR sources are a step: gradients are exact off the threshold.
"""

from __future__ import annotations

import pytest
import torch

from torchglare.augment import RandomGlare, apply_glare
from torchglare.augment.apply import source_weight
from torchglare.colorimetry import lms_to_rgb_matrix
from torchglare.response import stimulus_matrix

MATRICES = (stimulus_matrix(), torch.from_numpy(lms_to_rgb_matrix()))


def _kernels(c=4, m=5):
    g = torch.Generator().manual_seed(1)
    k = torch.rand(1, c, m, m, dtype=torch.float64, generator=g)
    return k / k.sum((-2, -1), keepdim=True) * 0.95


def _ldr(highlight, h=5, w=6):
    g = torch.Generator().manual_seed(2)
    x = 0.2 + 0.5 * torch.rand(1, 3, h, w, dtype=torch.float64, generator=g)
    x[0, :, 2, 3] = torch.as_tensor(highlight, dtype=torch.float64)
    return x


def _f(**kw):
    settings = dict(mode="ldr", source_threshold=0.9, source_gain=50.0, white_luminance=100.0, matrices=MATRICES)
    settings.update(kw)
    return lambda img: apply_glare(img, _kernels(), **settings)


# channels differ (a tie of max_c has no derivative per channel, only along (1, 1, 1))
HIGHLIGHTS = {
    "threshold": (0.9, 0.8, 0.7),
    "ramp": (0.97, 0.93, 0.91),
    "ramp_low": (0.905, 0.85, 0.6),
    "above": (1.004, 1.006, 1.002),  # within LDR_TOLERANCE: clamped, zero gradient
}


@pytest.mark.parametrize("where", sorted(HIGHLIGHTS))
@pytest.mark.parametrize("output, response, encoding", [
    ("display", "linear", "srgb"), ("display", "brightness", "linear"), ("hdr", None, "srgb")])
def test_ldr_gradcheck_at_highlights(where, output, response, encoding):
    # gain 50 on a 0.95 kernel saturates the display; a lower white keeps the linear display in range
    gain = 2.0 if output == "display" or where == "threshold" else 50.0
    f = _f(output=output, response=response, encoding=encoding, source_gain=gain)
    x = _ldr(HIGHLIGHTS[where]).requires_grad_()
    # At the threshold the output is C¹ but not C² (smoothstep'' jumps from 0 to 6/(1 − t)²), so the
    # central difference errs by O(eps), not O(eps²): a smaller step there.
    eps = 1e-9 if where == "threshold" else 1e-7
    assert torch.autograd.gradcheck(f, (x,), eps=eps, atol=1e-6, rtol=1e-4, fast_mode=True)


def test_ldr_gradient_at_one_is_the_derivative_from_inside():
    """At 1.0 (a clipped highlight) the input's domain ends: the analytic gradient equals the
    one-sided difference from below, for every channel and for the grey direction (1, 1, 1)."""
    f = _f(output="hdr")
    x = _ldr((1.0, 1.0, 1.0)).requires_grad_()
    f(x).sum().backward()
    h = 1e-6
    for direction in ([1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [1.0, 1.0, 1.0]):
        d = torch.zeros_like(x)
        d[0, :, 2, 3] = torch.tensor(direction, dtype=x.dtype)
        with torch.no_grad():
            f0, f1, f2 = (f(x - k * h * d).sum() for k in (0, 1, 2))
        one_sided = float((3 * f0 - 4 * f1 + f2) / (2 * h))  # second order
        analytic = float((x.grad * d).sum())
        assert analytic == pytest.approx(one_sided, rel=1e-5, abs=1e-6), direction
    assert float(x.grad[0, :, 2, 3].abs().sum()) > 0


@pytest.mark.parametrize("level", [0.97, 0.999])
def test_grey_highlight_in_the_ramp_matches_finite_differences(level):
    """The case of the issue: d(sum)/d(pixel) of a grey pixel in the ramp (was 44.1 vs 5.4 at 0.97)."""
    f = _f(output="hdr", source_gain=100.0)
    x = _ldr((level,) * 3).requires_grad_()
    f(x).sum().backward()
    analytic = float(x.grad[0, :, 2, 3].sum())
    h = 1e-7
    d = torch.zeros_like(x)
    d[0, :, 2, 3] = 1.0
    with torch.no_grad():
        fd = float((f(x + h * d).sum() - f(x - h * d).sum()) / (2 * h))
    assert analytic == pytest.approx(fd, rel=1e-5)
    held = _f(output="hdr", source_gain=100.0, source_gradient=False)
    y = x.detach().clone().requires_grad_()
    held(y).sum().backward()
    assert abs(float(y.grad[0, :, 2, 3].sum()) - fd) > (0.5 if level == 0.97 else 0.1) * abs(fd)  # held w: off


def test_source_weight_is_smooth_at_both_ends():
    t = 0.9
    r = torch.tensor([0.5, 0.9, 0.9 + 1e-9, 0.95, 1.0 - 1e-9, 1.0], dtype=torch.float64, requires_grad=True)
    w = source_weight(r, torch.tensor(t, dtype=torch.float64))
    (g,) = torch.autograd.grad(w.sum(), r)
    w = w.detach()
    assert w.tolist()[:2] == [0.0, 0.0] and float(w[-1]) == 1.0 and float(w[3]) == pytest.approx(0.5)
    assert g[0] == 0 and g[1] == 0 and g[-1] == 0 and abs(float(g[2])) < 1e-6 and abs(float(g[4])) < 1e-6
    assert float(g[3]) == pytest.approx(1.5 / (1 - t))  # smoothstep'(1/2) = 3/2


@pytest.mark.parametrize("output, response", [("display", "brightness"), ("display", "linear"), ("hdr", None)])
def test_hdr_gradcheck_with_sources_near_the_threshold(output, response):
    """HDR: a source just above the threshold, one halfway up the source weight's ramp (t … 4t), a pixel
    just below it: gradients exact, through the weight too."""
    x = 5 + 20 * torch.rand(1, 3, 6, 6, dtype=torch.float64)
    x[0, :, 1, 2] = torch.tensor([101.0, 90.0, 80.0], dtype=torch.float64)  # max 101 ≥ 100 = t · white
    x[0, :, 3, 1] = torch.tensor([200.0, 180.0, 150.0], dtype=torch.float64)  # 2t: weight 1/2
    x[0, :, 4, 4] = torch.tensor([99.0, 95.0, 90.0], dtype=torch.float64)
    f = lambda img: apply_glare(img, _kernels(), mode="hdr", output=output, response=response,  # noqa: E731
                                white_luminance=2000.0, source_threshold=0.05, source_gain=3.0, matrices=MATRICES)
    assert torch.autograd.gradcheck(f, (x.requires_grad_(),), eps=1e-6, atol=1e-6, fast_mode=True)


@pytest.mark.parametrize("mode", ["ldr", "hdr"])
def test_random_glare_gradcheck(tiny_bank, mode):
    """Through the kornia augmentation, float64, parameters replayed, highlights in the LDR ramp."""
    aug = RandomGlare(tiny_bank, p=1.0, mode=mode, output="hdr", source_gain=3.0,
                      source_threshold=0.9 if mode == "ldr" else 0.5)
    if mode == "ldr":
        x = _ldr((0.96, 0.93, 0.92), h=8, w=8)
        x[0, :, 6, 6] = torch.tensor([0.92, 0.91, 0.5], dtype=torch.float64)
    else:
        x = 5 + 20 * torch.rand(1, 3, 8, 8, dtype=torch.float64)
        x[0, :, 4, 5] = torch.tensor([300.0, 200.0, 100.0], dtype=torch.float64)
    aug(x)
    params = aug._params
    eps = 1e-7 if mode == "ldr" else 1e-6  # HDR values are hundreds: a larger step against round-off
    assert torch.autograd.gradcheck(lambda img: aug(img, params=params), (x.requires_grad_(),), eps=eps,
                                    atol=1e-6, rtol=1e-4, fast_mode=mode == "hdr")
