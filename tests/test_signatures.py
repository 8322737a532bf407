"""Twins have one signature: for every public functional/Module pair, the function's parameters are
the module's ``forward`` inputs followed by its ``__init__`` settings (kornia's ``gaussian_blur2d`` /
``GaussianBlur2d`` rule, ``docs/conventions.md#api-shape``); and one display-encoding default."""

from __future__ import annotations

import inspect

import pytest
import torch
from torch import nn

import torchglare
from torchglare import augment, optics, pipeline, response

P = inspect.Parameter

PAIRS = [
    (optics.psf, optics.PSF),
    (optics.propagate, optics.Propagation),
    (response.glare_response, response.GlareResponse),
    (response.rgb_to_stimulus, response.RgbToStimulus),
    (pipeline.glare, pipeline.Glare),
    (pipeline.stamp_glare, pipeline.GlareStamp),
]
MODULE_ONLY = {"dtype", "device", "learnable"}  # where a module builds its tensors, which it learns
HELD_INPUT = {optics.PSF: "aperture"}  # a module may hold its input (``forward(aperture=None)``)


def _params(fn, skip=()):
    return [p for p in inspect.signature(fn).parameters.values() if p.name != "self" and p.name not in skip]


def _expected(cls) -> list[inspect.Parameter]:
    held = {HELD_INPUT.get(cls)} - {None}
    init, fwd = _params(cls.__init__, MODULE_ONLY | held), _params(cls.forward)
    positional = [p for p in fwd + init if p.kind in (P.POSITIONAL_ONLY, P.POSITIONAL_OR_KEYWORD)]
    keyword = [p for p in fwd + init if p.kind == P.KEYWORD_ONLY]
    return positional + keyword


def _mismatches(fn, cls) -> list[str]:
    got, want = _params(fn), _expected(cls)
    if [p.name for p in got] != [p.name for p in want]:
        return [f"names: {[p.name for p in got]} != {[p.name for p in want]}"]
    inputs = {p.name for p in _params(cls.forward)}
    out = []
    for g, w in zip(got, want):
        if g.kind != w.kind:
            out.append(f"{g.name}: kind {g.kind} != {w.kind}")
        if g.name in HELD_INPUT.values() and g.name in inputs:
            continue  # a held input defaults to None in forward, is required in the function
        if g.default is not w.default and g.default != w.default:
            out.append(f"{g.name}: default {g.default!r} != {w.default!r}")
    return out


@pytest.mark.parametrize("fn, cls", PAIRS, ids=[c.__name__ for _, c in PAIRS])
def test_function_signature_is_forward_then_init(fn, cls):
    assert _mismatches(fn, cls) == []


def test_every_public_module_is_accounted_for():
    """A new public module gets a functional twin (and a line in PAIRS) or a reason to lack one."""
    # kornia augmentation parts: RandomGlare (its functional form is apply_glare), GlareGenerator (draws settings)
    without_twin = {augment.RandomGlare, augment.GlareGenerator}
    listed = {cls for _, cls in PAIRS} | without_twin
    public = set()
    for package in (optics, response, pipeline, augment, torchglare):
        for name in getattr(package, "__all__", []):
            obj = getattr(package, name)
            if isinstance(obj, type) and issubclass(obj, nn.Module):
                public.add(obj)
    assert public - listed == set()


def test_the_mismatch_finder_sees_a_difference():
    """The comparison itself can fail: a twin with a renamed or re-defaulted setting is caught."""

    def renamed(aperture, grid, out, *, wavelengths, **kw):  # noqa: ARG001
        return None

    assert _mismatches(renamed, optics.PSF)

    def redefaulted(lms, rod, background=None, ref_black=0.0, ref_white=100.0, *, background_rod=None, k_cone=2.0,
                    k_rod=1.0, rod_saturation=10.0, colourspace="sRGB", encoding="auto", check_finite=True):
        return None

    assert _mismatches(redefaulted, response.GlareResponse) == ["k_cone: default 2.0 != 1.0"]


# one display-encoding default, stated in torchglare.response.DEFAULT_ENCODING
ENCODING_ENTRIES = [response.GlareResponse, response.glare_response, pipeline.Glare, pipeline.glare,
                    augment.RandomGlare, augment.apply_glare]


@pytest.mark.parametrize("entry", ENCODING_ENTRIES, ids=lambda e: e.__name__)
def test_encoding_default_is_stated_once(entry):
    assert inspect.signature(entry).parameters["encoding"].default == response.DEFAULT_ENCODING


def test_encodings_are_defined_once():
    from torchglare.augment import apply
    from torchglare.response import ENCODINGS

    assert response.DEFAULT_ENCODING in ENCODINGS and set(ENCODINGS) == {"auto", "linear", "srgb"}
    assert apply.ENCODINGS is ENCODINGS


def test_the_cli_default_is_the_library_default():
    from torchglare.cli import _parser

    args = _parser().parse_args(["render", "in.exr", "out.png", "--fov", "40"])
    assert args.encoding == response.DEFAULT_ENCODING


# the Module's __init__ is derived from the function (torchglare.twins): its settings must reach the module,
# and a call is bound against the full list
def test_a_wrong_or_missing_setting_is_a_type_error_that_names_it():
    g, w = optics.Grid(64, 2e-3), optics.Grid(9, 9e-6)
    with pytest.raises(TypeError, match=r"PSF\(\): got an unexpected keyword argument 'methd'"):
        optics.PSF(g, w, wavelength=5e-7, methd="rs")
    with pytest.raises(TypeError, match=r"Propagation\(\): missing a required argument: 'distance'"):
        optics.Propagation(g, w, wavelength=5e-7)
    with pytest.raises(TypeError, match="positional"):
        optics.Propagation(g, w, 5e-7, distance=0.02)  # wavelength is keyword-only, as in propagate
    with pytest.raises(TypeError, match=r"Glare\(\): got an unexpected keyword argument 'ref_whit'"):
        pipeline.Glare(0.5, ref_whit=3.0)


def test_settings_given_to_a_derived_init_reach_the_module():
    g, w = optics.Grid(64, 2e-3), optics.Grid(9, 9e-6)
    m = optics.PSF(g, w, wavelength=5e-7, focal_length=18e-3, method="fresnel", supersample=2, check_sampling="ignore",
                   distance=19e-3, lens="spherical", crop=False, dtype=torch.complex128)
    p = m.propagation
    assert (p.method, p.lens, p.crop, p.distance, p.focal_length, p.check_sampling) == ("fresnel", "spherical", False, 19e-3,
                                                                                     18e-3, "ignore")
    assert m.supersample == 2 and p.out.size == 18 and p.factor.dtype == torch.complex128
    assert optics.PSF(g, w, wavelength=5e-7).propagation.distance == 20e-3  # distance defaults to the focal length
    r = pipeline.Glare(0.5, k_cone=2.0, encoding="linear", pupil_step=0.0, learnable=("k_rod",), max_window=31)
    assert (float(r.response.k_cone), r.response.encoding, r.pupil_step, r.max_window) == (2.0, "linear", 0.0, 31)
    assert isinstance(r.response.k_rod, nn.Parameter)


def test_module_settings_builds_the_signature_and_refuses_a_clash():
    from torchglare.twins import module_settings

    def op(x, size: int, *, scale=2.0):
        return x

    class Op(nn.Module):
        @module_settings(op, inputs=("x",))
        def __init__(self, settings, *, device=None):
            super().__init__()
            self.settings, self.device = settings, device

    assert [(p.name, p.kind, p.default) for p in inspect.signature(Op).parameters.values()] == [
        ("size", P.POSITIONAL_OR_KEYWORD, P.empty), ("scale", P.KEYWORD_ONLY, 2.0), ("device", P.KEYWORD_ONLY, None)]
    m = Op(3, device="cpu")
    assert (m.settings.size, m.settings.scale, m.device) == (3, 2.0, "cpu")
    with pytest.raises(TypeError, match="declares"):
        class Clash(nn.Module):  # noqa: F841  a module-only keyword may not shadow a setting
            @module_settings(op, inputs=("x",))
            def __init__(self, settings, *, scale=1.0):
                super().__init__()
