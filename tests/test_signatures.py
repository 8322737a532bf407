"""Twins have one signature: for every public functional/Module pair, the function's parameters are
the module's ``forward`` inputs followed by its ``__init__`` settings (kornia's ``gaussian_blur2d`` /
``GaussianBlur2d`` rule, ``docs/conventions.md#api-shape``); and one display-encoding default."""

from __future__ import annotations

import inspect

import pytest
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
