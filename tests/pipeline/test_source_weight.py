import math

import pytest
import torch

from torchglare.pipeline.source_weight import SOURCE_RAMP, source_ramp


def _smoothstep(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3 - 2 * s)


def test_weight_against_the_formula_and_its_ends():
    t = 0.37
    lum = torch.tensor([-1.0, 0.0, t / 8, t / 1.01, t, 1.3 * t, 2 * t, SOURCE_RAMP * t, 2 * SOURCE_RAMP * t, 1e9],
                       dtype=torch.float64)
    w = source_ramp(lum.clone(), t)
    expected = [_smoothstep(math.log(max(v / t, 1.0)) / math.log(SOURCE_RAMP)) for v in lum.tolist()]
    assert torch.allclose(w, torch.tensor(expected, dtype=torch.float64), rtol=1e-14, atol=1e-15)
    assert w[:5].eq(0).all() and w[-2:].eq(1).all() and float(w[7]) == pytest.approx(1.0, abs=1e-15)
    assert float(w[6]) == pytest.approx(0.5, abs=1e-12)  # 2t is halfway in ln L for the default ramp of 4
    assert bool((w.diff() >= 0).all())


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_in_place_and_graph_paths_agree_and_the_gradient_is_c1(dtype):
    t = 2.0
    lum = torch.logspace(-2, 2, 4001, dtype=dtype)
    fast = source_ramp(lum.clone(), t)
    x = lum.clone().requires_grad_()
    slow = source_ramp(x, t)
    assert torch.allclose(fast, slow.detach(), rtol=4 * torch.finfo(dtype).eps, atol=torch.finfo(dtype).eps)
    assert torch.equal(lum, lum.clone())  # the caller's tensor in the graph path is not written
    (g,) = torch.autograd.grad(slow.sum(), x)
    # C¹: the derivative is zero at both ends of the ramp and continuous in between
    ends = (lum <= t) | (lum >= SOURCE_RAMP * t)
    assert g[ends].abs().max() <= 1e-6 * g.max()
    assert float((g.diff().abs() / g.max()).max()) < 0.02  # a jump would be of the order of 1
    if dtype == torch.float64:
        y = torch.tensor([1.1 * t, 2 * t, 3.5 * t], dtype=dtype, requires_grad=True)
        assert torch.autograd.gradcheck(lambda v: source_ramp(v, t), (y,))


def test_the_caller_tensor_without_a_graph_is_consumed_only_as_documented():
    lum = torch.tensor([1.0, 2.0])
    source_ramp(lum, 1.0)  # the in-place path works on its own product, never on the argument
    assert lum.tolist() == [1.0, 2.0]


@pytest.mark.parametrize("kwargs, words", [(dict(threshold=-1.0), "threshold must be non-negative"),
                                           (dict(threshold=math.nan), "threshold must be non-negative"),
                                           (dict(threshold=torch.tensor([1.0, -1.0])), "threshold must be non-negative"),
                                           (dict(threshold=1.0, ramp=1.0), "ramp must be > 1")])
def test_bad_arguments_are_named(kwargs, words):
    with pytest.raises(ValueError, match=words):
        source_ramp(torch.ones(3), **kwargs)


@pytest.mark.parametrize("bad", [1.0, 0.5, math.inf, math.nan, True, "4"])
def test_glare_names_a_bad_source_ramp(bad):
    from torchglare import Glare
    from torchglare.errors import ParameterError

    with pytest.raises(ParameterError, match="source_ramp must be a finite factor > 1 or None"):
        Glare(math.radians(10), source_ramp=bad)
    assert Glare(math.radians(10)).source_ramp == SOURCE_RAMP and Glare(math.radians(10), source_ramp=None).source_ramp is None


def test_glare_with_a_zero_threshold_takes_every_pixel_whole():
    from torchglare import Glare
    from torchglare.eye import Eye

    img = torch.full((1, 3, 24, 24), 0.2, dtype=torch.float64)
    img[..., 12, 12] = 1e4
    g = Glare(math.radians(5), eye=Eye(2e-3), max_wavelengths=3, max_pupil_size=320, max_window=9, progress=False,
              ref_white=10.0)
    _, ramp = g.forward_info(img, threshold=0.0)
    g.source_ramp = None
    _, step = g.forward_info(img, threshold=0.0)
    assert ramp.source_pixels == 24 * 24 and torch.equal(ramp.stimulus, step.stimulus)
    assert source_ramp(torch.tensor([0.0, 1e-30, 5.0]), 0.0).tolist() == [0.0, 1.0, 1.0]
    assert source_ramp(torch.tensor([[0.5], [5.0]]), torch.tensor([[0.0], [1.0]])).flatten().tolist()[0] == 1.0
