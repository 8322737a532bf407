"""The options of the ``torchglare`` command (:mod:`torchglare.cli` assembles the parser): argument types
that check their values, and the option groups the subcommands share. Nothing heavy is imported here, so
that ``torchglare --help`` starts at once."""

from __future__ import annotations

import argparse
import math
import re

__all__ = ["add_batch_arguments", "add_eye_options", "add_glare_options", "count", "kernel_channels", "number",
           "one_line", "size", "spectrum", "white", "workers"]


def one_line(text) -> str:
    return " ".join(str(text).split())


# ---- argument types ------------------------------------------------------------------------------

def size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[x×X]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 960x540, got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (16 <= w <= 16384 and 16 <= h <= 16384):
        raise argparse.ArgumentTypeError(f"width and height must lie in 16–16384 pixels, got {text!r}")
    return w, h


def number(kind: str, *, zero: bool = False, below: float = math.inf, auto: bool = False):
    """An argparse type: a finite number > 0 (≥ 0 with ``zero``) and < ``below``, named ``kind``
    (or ``'auto'`` with ``auto``)."""

    def parse(text: str) -> float | str:
        if auto and text.strip().lower() == "auto":
            return "auto"
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
        if not (math.isfinite(v) and (v >= 0 if zero else v > 0)):
            raise argparse.ArgumentTypeError(f"expected a {'non-negative' if zero else 'positive'} {kind}, got {text!r}")
        if not v < below:
            raise argparse.ArgumentTypeError(f"expected {kind} below {below:g}, got {text!r}")
        return v

    return parse


def count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {text!r}")
    return v


def white(text: str):
    """``auto`` (the library's rule), ``pNN`` (a percentile of the image luminance) or cd/m²."""
    t = text.strip().lower()
    if t == "auto":
        return "auto"
    if t.startswith("p"):
        try:
            q = float(t[1:])
        except ValueError:
            q = -1.0
        if not (0 < q <= 100):
            raise argparse.ArgumentTypeError(f"expected a percentile such as p99 (0 < p ≤ 100), got {text!r}")
        return ("percentile", q)
    return number("luminance in cd/m², 'auto' or a percentile such as p99")(text)


def spectrum(text: str) -> str:
    """A spectrum the library knows (checked here, so that a typo is a user mistake)."""
    import numpy as np

    from .spectral import spectral_power

    try:
        spectral_power(text, np.array([555e-9]))
    except (ValueError, KeyError) as e:
        raise argparse.ArgumentTypeError(one_line(e)) from None
    return text


# ---- options -------------------------------------------------------------------------------------

def add_eye_options(p, clear: str = "") -> None:
    p.add_argument("--particle-seed", type=int, default=0, help="seed of the eye's particles (default 0)")
    p.add_argument("--particle-density", type=number("area fraction", zero=True, below=1.0), default=None, metavar="F",
                   help=f"projected area fraction of the particles (default 0.03); 0 for a clear pupil{clear}")
    p.add_argument("--particle-radius", type=number("length in metres"), metavar="M", help="median particle radius (10e-6)")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the on-disk PSF cache")


def add_glare_options(p: argparse.ArgumentParser, *, caps: dict[str, str]) -> None:
    """The options shared by ``demo`` and ``render``; ``caps`` gives the help text of each cap's default."""
    from .response import DEFAULT_ENCODING
    g = p.add_argument_group("glare")
    g.add_argument("--method", choices=("ochoa", "rs", "fresnel"), default="ochoa",
                   help="propagation method (default: ochoa, the paper's choice in Sec. 7)")
    g.add_argument("--spectrum", type=spectrum, default="D65",
                   help="the light sources' spectrum: a colour-science illuminant or light source "
                        "('D65', 'A', 'HPS', 'LED-B3', ...) or 'blackbody:T' (default: D65)")
    g.add_argument("--ref-white", type=white, default="auto", metavar="L", help="luminance shown as white: 'auto' (default: "
                   "the brightest source's glare saturates only at its core), cd/m², or a percentile such as p99")
    g.add_argument("--depiction", choices=("fovea", "physical"), default="fovea", help="'fovea' (default): the needles "
                   "the fovea resolves, with the physical light per ring; 'physical': the retinal image at display pitch")
    g.add_argument("--sources", choices=("points", "pixels"), default="points", help="'points' (default): each "
                   "compact light (at most --point-size pixels on a side) keeps its shape and gets the whole pattern of a "
                   "point carrying its light, as the paper places its patterns around the lights (Sec. 7.3): needles not "
                   "averaged over the light's width; 'pixels': every source pixel convolved (the retinal image)")
    g.add_argument("--point-size", type=count, default=64, metavar="N",
                   help="the largest side, in pixels, of a light drawn as a point (default 64)")
    g.add_argument("--ref-black", type=number("luminance in cd/m² or 'auto'", zero=True, auto=True), default="auto", metavar="L", help="luminance shown as black: 'auto' "
                   "(default: 0, raised for dark scenes until their background shows dark) or cd/m²")
    g.add_argument("--k-cone", type=number("sensitivity"), default=1.0, help="cone sensitivity (Eq. 16, default 1)")
    g.add_argument("--k-rod", type=number("sensitivity"), default=1.0, help="rod sensitivity (Eq. 16, default 1)")
    g.add_argument("--encoding", choices=("auto", "linear", "srgb"), default=DEFAULT_ENCODING,
                   help=f"display encoding (default {DEFAULT_ENCODING}: Eq. 17-18's brightness values as they are, "
                        "the paper's); 'srgb' applies the sRGB curve on top")
    for name, what in (("wavelengths", "the wavelengths of the spectral PSF"), ("window", "the PSF window, pixels; "
                       "glare beyond it is the smooth tail"), ("pupil-size", "the pupil grid, samples per side")):
        g.add_argument(f"--max-{name}", type=count, default=None, metavar="N",
                       help=f"cap on {what} (default: {caps[name.split('-')[0]]})")
    add_eye_options(g)
    g.add_argument("--precision", choices=("float32", "float64"), default="float64",
                   help="image precision (default float64: a float32 FFT convolution leaves an error of "
                        "about 1e-7 of the sources' light everywhere, which dark night skies show)")
    g.add_argument("--threads", type=count, default=None, help="CPU threads for torch (default: torch's)")


def workers(text: str) -> int:
    v = int(text) if text.strip().isdigit() else -1
    if not 0 <= v <= 256:
        raise argparse.ArgumentTypeError(f"expected 0–256 worker processes, got {text!r}")
    return v


def add_batch_arguments(r) -> None:
    """``render IN.exr OUT.png`` or ``render INPUT... --output-dir DIR`` (many files, workers, resume, torchrun)."""
    r.add_argument("paths", nargs="+", metavar="PATH", help="IN.exr OUT.png (one file), or with --output-dir: input "
                   "files, folders (their *.exr) and globs such as 'shots/**/*.exr'")
    b = r.add_argument_group("many files")
    b.add_argument("--output-dir", metavar="DIR", help="render every input to DIR/<stem>.png (created if needed)")
    b.add_argument("--workers", type=workers, default=0, metavar="N", help="processes that read the files (and threads "
                   "that write the PNGs) while the main process renders (default 0: all in the main process)")
    b.add_argument("--overwrite", action="store_true", help="render inputs whose output exists (default: skip them)")
    b.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="where to render with --output-dir (cuda: one GPU "
                   "per torchrun local rank)")


def kernel_channels() -> tuple[str, ...]:
    from .spectral import KERNEL_CHANNELS

    return KERNEL_CHANNELS
