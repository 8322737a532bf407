"""Glare keeps no hidden state (issue 11 item 4): ``forward`` changes nothing a second call sees but the
documented caches; what a call did comes back from ``forward_info``; the response is
:func:`~torchglare.response.glare_response` with the call's reference white."""

from __future__ import annotations

import copy
import math
import pickle

import pytest
import torch

import torchglare
from torchglare.colorimetry import lms_to_rgb_matrix
from torchglare.pipeline import Glare
from torchglare.response import display, rgb_to_stimulus

from .test_glare_training import EYE, small_psf  # noqa: F401  (the fixture: a 5-pixel kernel of EYE)

FOV = math.radians(2)


def _scene(n=12, source=2e3, background=20.0):
    x = torch.full((1, 3, n, n), background, dtype=torch.float64)
    x[..., n // 2, n // 2] = source
    return x


def _state(module: Glare) -> dict:
    """Everything of the module a later call could read, but the documented caches."""
    caches = {"plans", "eyes", "_psf", "_psf_key"}
    plain = {k: copy.copy(v) for k, v in vars(module).items() if k not in caches and not k.startswith("_")}
    tensors = {k: v.detach().clone() for k, v in module.state_dict(keep_vars=True).items()}
    return {"attributes": plain, "tensors": tensors}


@pytest.mark.parametrize("ref_white", [None, 30.0])
def test_forward_changes_no_state_but_the_caches(small_psf, ref_white):
    g = Glare(FOV, eye=None if ref_white is None else EYE, ref_white=ref_white, progress=False)
    before = _state(g)
    first = g(_scene(), psf=small_psf)
    after = _state(g)
    assert before["attributes"].keys() == after["attributes"].keys()
    for name, tensor in before["tensors"].items():
        assert torch.equal(tensor, after["tensors"][name]), name  # the automatic white is not written into the response
    with pytest.raises(AttributeError, match="forward_info"):
        g.last_info  # noqa: B018  (removed, with a pointer to what replaces it)
    dimmer = _scene(background=2.0)
    g(dimmer, psf=small_psf)  # another image in between changes nothing the first one sees
    assert torch.equal(g(_scene(), psf=small_psf), first)


def test_forward_info_returns_what_the_response_saw(small_psf):
    g = Glare(FOV, eye=EYE, progress=False, encoding="linear", clamp=False)
    x = _scene()
    out, info = g.forward_info(x, psf=small_psf, threshold=500.0)
    assert torch.equal(out, g(x, psf=small_psf, threshold=500.0))
    assert info.stimulus.shape == (1, 4, 12, 12) and info.source_pixels == 1 and info.plan is None
    # the stimulus: the image's L, M, S, rod stimulus with the source spread by the kernels (energy kept but outside)
    lms, rod = rgb_to_stimulus(x)
    plain = torch.cat([lms, rod], 1)
    kept = plain.sum(dim=(-2, -1)) - info.outside.double() * (plain[..., 6, 6])
    torch.testing.assert_close(info.stimulus.sum(dim=(-2, -1)), kept, rtol=1e-9, atol=0)
    # Eq. 17 by the functional display and Eq. 18's matrix, with the white the call reports
    c = display(info.stimulus[:, :3], info.stimulus[:, 3:], ref_black=0.0, ref_white=info.ref_white)
    expected = torch.einsum("rc,bchw->brhw", torch.from_numpy(lms_to_rgb_matrix()), c)
    torch.testing.assert_close(out, expected, rtol=1e-12, atol=1e-12)


def test_the_adapted_eye_is_an_explicit_cache(small_psf):
    g = Glare(FOV, progress=False, ref_white=30.0)
    g(_scene(), psf=small_psf)
    (radius, eye), = g.eyes.items()
    assert eye.pupil_radius == radius
    g(_scene(), psf=small_psf)
    assert next(iter(g.eyes.values())) is eye  # the same level: the same eye (its apertures drawn once)
    g(_scene(background=2000.0), psf=small_psf)
    assert len(g.eyes) == 1 and next(iter(g.eyes)) < radius  # brighter: a smaller pupil, the old one dropped
    assert len(pickle.loads(pickle.dumps(g)).eyes) == 0


def test_functional_twin_takes_the_module_settings(small_psf):
    x = _scene()
    kw = dict(eye=EYE, ref_white=25.0, k_cone=1.5, encoding="linear", progress=False)
    torch.testing.assert_close(torchglare.glare(x, FOV, psf=small_psf, **kw), Glare(FOV, **kw)(x, psf=small_psf))
    with pytest.raises(TypeError):
        torchglare.glare(x, FOV, psf=small_psf, k_cones=1.0)  # a misspelt setting is refused, not swallowed


def test_default_encoding_keeps_the_brightness_values_and_srgb_is_one_argument_away(small_psf):
    import kornia

    x = _scene()
    linear = Glare(FOV, eye=EYE, ref_white=30.0, encoding="linear", progress=False)(x, psf=small_psf)
    default = Glare(FOV, eye=EYE, ref_white=30.0, progress=False)(x, psf=small_psf)
    srgb = Glare(FOV, eye=EYE, ref_white=30.0, encoding="srgb", progress=False)(x, psf=small_psf)
    torch.testing.assert_close(default, linear, rtol=0, atol=0)  # "auto": Eq. 17-18 as they are
    torch.testing.assert_close(srgb, kornia.color.linear_rgb_to_rgb(linear), rtol=1e-12, atol=1e-12)


def test_reports_read_the_returned_info_not_the_module():
    """The command line and the viewer take stimulus, plan and timings from ``forward_info`` (no hooks on
    the response, no attribute written by ``forward``)."""
    import inspect

    from torchglare import render
    from torchglare.viewer import state

    for module in (render, state):
        source = inspect.getsource(module)
        assert "forward_info" in source and "register_forward_pre_hook" not in source and "last_info" not in source
