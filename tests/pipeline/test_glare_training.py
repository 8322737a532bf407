"""Glare in training loops (issue 14, items 1 and 5): no re-planning for tiny changes, learnable
settings, no scalar warnings, low-precision and odd-shaped batches."""

from __future__ import annotations

import importlib
import math
import pickle
import warnings

import pytest
import torch

from torchglare import optics, spectral
from torchglare.eye import Eye, Particles
from torchglare.eye.pupil import MAX_PUPIL_RADIUS, MIN_PUPIL_RADIUS, pupil_radius
from torchglare.pipeline import Glare
from torchglare.pipeline.glare import PUPIL_STEP, quantised_pupil_radius
from torchglare.pipeline.plan_memo import PlanMemo, level

glare_module = importlib.import_module("torchglare.pipeline.glare")  # the attribute is the function glare
FOV = math.radians(2)
EYE = Eye(1.5e-3, particles=Particles(area_fraction=0.02, seed=3))


def _scene(n=8, source=2e3, background=20.0, dtype=torch.float64):
    x = torch.full((1, 3, n, n), background, dtype=dtype)
    x[..., n // 2, n // 2] = source
    return x


@pytest.fixture(scope="module")
def small_psf():
    g = optics.Grid(128, 3.2e-3)
    return spectral.spectral_psf(EYE, g, out=optics.Grid(5, 5 * 4e-6), check_sampling="ignore", cache=False,
                                 wavelengths=spectral.wavelength_samples(450e-9, 650e-9, 100e-9), dtype=torch.float64)


class _Counter:
    def __init__(self, monkeypatch):
        self.calls = 0
        real = glare_module.spectral_psf

        def counted(*args, **kwargs):
            self.calls += 1
            return real(*args, **kwargs)

        monkeypatch.setattr(glare_module, "spectral_psf", counted)


# --- item 1: rounding ---------------------------------------------------------------------------
def test_quantised_pupil_radius_levels():
    luminances = torch.logspace(-3, 4, 400, dtype=torch.float64).tolist()
    radii = [quantised_pupil_radius(v) for v in luminances]
    exact = [float(pupil_radius(v)) for v in luminances]
    for q, r in zip(radii, exact):
        assert MIN_PUPIL_RADIUS <= q <= MAX_PUPIL_RADIUS
        assert abs(q / r - 1) <= PUPIL_STEP / 2 * (1 + 1e-9)
        k = math.log(q / MIN_PUPIL_RADIUS) / math.log1p(PUPIL_STEP)
        assert abs(k - round(k)) < 1e-6 or q == MAX_PUPIL_RADIUS  # on a level
    assert all(a >= b for a, b in zip(radii, radii[1:]))  # brighter: smaller pupil, never larger
    assert quantised_pupil_radius(3.0, step=0) == float(pupil_radius(3.0))
    assert len(set(radii)) < len(set(exact))


def test_level():
    assert level(1.0) == 1.0 and level(0.0) == 0.0 and level(math.inf) == math.inf
    for v in (1e-4, 0.37, 5.0, 2e5):
        assert abs(level(v) / v - 1) <= 0.005 * (1 + 1e-9)
        assert level(v * (1 + 1e-9)) == level(v) or abs(level(v * (1 + 1e-9)) / level(v) - 1.01) < 1e-9
    memo = PlanMemo(size=2)
    assert memo.get("a", lambda: 1) == 1 and memo.get("a", lambda: 2) == 1
    memo.get("b", lambda: 3), memo.get("c", lambda: 4)
    assert "a" not in memo.entries and len(memo) == 2 and (memo.hits, memo.misses) == (1, 3)


def test_a_tiny_change_plans_and_computes_one_psf(monkeypatch):
    counter = _Counter(monkeypatch)
    g = Glare(FOV, max_wavelengths=3, progress=False, cache=False, ref_white=50.0)
    x = _scene()
    y = x.clone()
    y[0, 1, 0, 0] += 1e-6
    first = g.forward_info(x)[1].plan
    assert counter.calls == 1 and g.forward_info(y)[1].plan == first
    assert g.plans.misses == 2 and g.plans.hits == 2  # one threshold and one plan, each planned once
    # without rounding the pupil follows the 1e-6 change: a second PSF (what the rounding saves)
    unrounded = Glare(FOV, max_wavelengths=3, progress=False, cache=False, ref_white=50.0, pupil_step=0.0)
    unrounded(x)
    unrounded(y * (1 + 1e-4))
    assert counter.calls == 3


def test_gradcheck_with_the_default_eye_plans_once(monkeypatch):
    counter = _Counter(monkeypatch)
    g = Glare(FOV, max_wavelengths=3, progress=False, cache=False, ref_white=50.0, clamp=False)
    g.response.double()
    x = _scene(source=5e3) * (1 + 0.1 * torch.rand(1, 3, 8, 8, dtype=torch.float64))
    assert torch.autograd.gradcheck(g, (x.requires_grad_(),), eps=1e-6, atol=1e-5, fast_mode=True)
    assert counter.calls == 1 and len(g.plans) == 2


# --- item 5: training ---------------------------------------------------------------------------
def test_learnable_settings_get_gradients_and_no_scalar_warning(small_psf):
    g = Glare(FOV, eye=EYE, ref_white=30.0, k_cone=1.0, learnable=("k_cone", "ref_white"), progress=False)
    names = {n for n, _ in g.named_parameters()}
    assert names == {"response.k_cone", "response.ref_white"}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = g(_scene())  # plans with the learnt k_cone: no "Converting a tensor ... to a scalar"
        out.mean().backward()
    assert float(g.response.k_cone.grad.abs()) > 0 and float(g.response.ref_white.grad.abs()) > 0
    with torch.no_grad():
        g.response.ref_white.fill_(42.0)
    _, info = g.forward_info(_scene())
    assert float(g.response.ref_white.detach()) == 42.0  # a learnt white is never overwritten
    assert info.ref_white == 42.0


def test_automatic_white_only_where_asked(small_psf):
    auto = Glare(FOV, eye=EYE, progress=False)
    _, info = auto.forward_info(_scene(), psf=small_psf)
    assert info.ref_white == pytest.approx(max(5 * info.adaptation, 20.0), rel=1e-6)
    with pytest.raises(ValueError, match="learnable ref_white needs a starting value"):
        Glare(FOV, learnable=True)
    with pytest.raises(ValueError, match="pupil_step"):
        Glare(FOV, pupil_step=0.5)


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_low_precision_is_computed_in_float32(small_psf, dtype):
    g = Glare(FOV, eye=EYE, ref_white=30.0, progress=False)
    x = _scene(dtype=torch.float32)
    ref = g(x.to(dtype).float(), psf=small_psf)
    out = g(x.to(dtype), psf=small_psf)
    assert out.dtype == dtype
    assert torch.allclose(out.float(), ref, atol=1e-2)


def test_empty_batch_single_image_and_channels_last(small_psf):
    g = Glare(FOV, eye=EYE, ref_white=30.0, progress=False)
    empty = torch.zeros(0, 3, 8, 8)
    out = g(empty)
    assert out.shape == (0, 3, 8, 8) and out.dtype == empty.dtype
    x = _scene()
    single = g(x[0], psf=small_psf)
    assert single.shape == (3, 8, 8) and torch.equal(single, g(x, psf=small_psf)[0])
    cl = x.contiguous(memory_format=torch.channels_last)
    out = g(cl, psf=small_psf)
    assert out.is_contiguous(memory_format=torch.channels_last) and torch.equal(out, g(x, psf=small_psf))
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\) or \(3, H, W\)"):
        g(torch.ones(2, 8, 8))


def test_pickled_module_starts_with_an_empty_memo(small_psf):
    g = Glare(FOV, eye=EYE, ref_white=30.0, progress=False)
    g(_scene())
    assert len(g.plans) > 0
    g2 = pickle.loads(pickle.dumps(g))
    assert len(g2.plans) == 0 and torch.allclose(g2(_scene(), psf=small_psf), g(_scene(), psf=small_psf))


def test_a_learnt_sensitivity_moving_a_little_replans_nothing(small_psf):
    g = Glare(FOV, eye=EYE, ref_white=30.0, learnable=("k_cone",), progress=False)
    g(_scene(), psf=small_psf)
    misses = g.plans.misses
    with torch.no_grad():
        g.response.k_cone.mul_(1.0001)
    g(_scene(), psf=small_psf)
    assert g.plans.misses == misses
