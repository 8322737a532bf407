"""The ``torchglare`` command: ``demo`` (built-in scenes), ``render`` (an EXR file), ``psf`` (just the kernels),
``view`` (the interactive viewer).

It parses, calls the library (:mod:`torchglare.render`, :func:`torchglare.spectral.psf_kernel`)
and prints. Exit status: 2 for a user mistake (a bad argument, or a setting the library refuses:
:class:`~torchglare.errors.ParameterError`), printed as one line that says what to change; 1 for a
file that cannot be read or written (one line), and 1 with a short report for an internal error.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import warnings

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (status 2) that point at ``--help``."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {_one_line(message)} (see '{self.prog} --help')\n")


def _one_line(text) -> str:
    return " ".join(str(text).split())


# ---- argument types ------------------------------------------------------------------------------

def _size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[x×X]\s*(\d+)\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 960x540, got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (16 <= w <= 16384 and 16 <= h <= 16384):
        raise argparse.ArgumentTypeError(f"width and height must lie in 16–16384 pixels, got {text!r}")
    return w, h


def _number(kind: str, *, zero: bool = False, below: float = math.inf, auto: bool = False):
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


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {text!r}")
    return v


def _white(text: str):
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
    return _number("luminance in cd/m², 'auto' or a percentile such as p99")(text)


def _spectrum(text: str) -> str:
    """A spectrum the library knows (checked here, so that a typo is a user mistake)."""
    import numpy as np

    from .spectral import spectral_power

    try:
        spectral_power(text, np.array([555e-9]))
    except (ValueError, KeyError) as e:
        raise argparse.ArgumentTypeError(_one_line(e)) from None
    return text


# ---- options -------------------------------------------------------------------------------------

def _add_eye_options(p, clear: str = "") -> None:
    p.add_argument("--particle-seed", type=int, default=0, help="seed of the eye's particles (default 0)")
    p.add_argument("--particle-density", type=_number("area fraction", zero=True, below=1.0), default=None, metavar="F",
                   help=f"projected area fraction of the particles (default 0.03); 0 for a clear pupil{clear}")
    p.add_argument("--particle-radius", type=_number("length in metres"), metavar="M", help="median particle radius (10e-6)")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the on-disk PSF cache")


def _add_glare_options(p: argparse.ArgumentParser, *, caps: dict[str, str]) -> None:
    """The options shared by ``demo`` and ``render``; ``caps`` gives the help text of each cap's default."""
    from .response import DEFAULT_ENCODING
    g = p.add_argument_group("glare")
    g.add_argument("--method", choices=("ochoa", "rs", "fresnel"), default="ochoa",
                   help="propagation method (default: ochoa, the paper's choice in Sec. 7)")
    g.add_argument("--spectrum", type=_spectrum, default="D65",
                   help="the light sources' spectrum: a colour-science illuminant or light source "
                        "('D65', 'A', 'HPS', 'LED-B3', ...) or 'blackbody:T' (default: D65)")
    g.add_argument("--ref-white", type=_white, default="auto", metavar="L", help="luminance shown as white: 'auto' (default: "
                   "the brightest source's glare saturates only at its core), cd/m², or a percentile such as p99")
    g.add_argument("--depiction", choices=("fovea", "physical"), default="fovea", help="'fovea' (default): the needles "
                   "the fovea resolves, with the physical light per ring; 'physical': the retinal image at display pitch")
    g.add_argument("--ref-black", type=_number("luminance in cd/m² or 'auto'", zero=True, auto=True), default="auto", metavar="L", help="luminance shown as black: 'auto' "
                   "(default: 0, raised for dark scenes until their background shows dark) or cd/m²")
    g.add_argument("--k-cone", type=_number("sensitivity"), default=1.0, help="cone sensitivity (Eq. 16, default 1)")
    g.add_argument("--k-rod", type=_number("sensitivity"), default=1.0, help="rod sensitivity (Eq. 16, default 1)")
    g.add_argument("--encoding", choices=("auto", "linear", "srgb"), default=DEFAULT_ENCODING,
                   help=f"display encoding (default {DEFAULT_ENCODING}: Eq. 17-18's brightness values as they are, "
                        "the paper's); 'srgb' applies the sRGB curve on top")
    for name, what in (("wavelengths", "the wavelengths of the spectral PSF"), ("window", "the PSF window, pixels; "
                       "glare beyond it is the smooth tail"), ("pupil-size", "the pupil grid, samples per side")):
        g.add_argument(f"--max-{name}", type=_count, default=None, metavar="N",
                       help=f"cap on {what} (default: {caps[name.split('-')[0]]})")
    _add_eye_options(g)
    g.add_argument("--precision", choices=("float32", "float64"), default="float64",
                   help="image precision (default float64: a float32 FFT convolution leaves an error of "
                        "about 1e-7 of the sources' light everywhere, which dark night skies show)")
    g.add_argument("--threads", type=_count, default=None, help="CPU threads for torch (default: torch's)")


def _workers(text: str) -> int:
    v = int(text) if text.strip().isdigit() else -1
    if not 0 <= v <= 256:
        raise argparse.ArgumentTypeError(f"expected 0–256 worker processes, got {text!r}")
    return v


def _add_batch_arguments(r) -> None:
    """``render IN.exr OUT.png`` or ``render INPUT... --output-dir DIR`` (many files, workers, resume, torchrun)."""
    r.add_argument("paths", nargs="+", metavar="PATH", help="IN.exr OUT.png (one file), or with --output-dir: input "
                   "files, folders (their *.exr) and globs such as 'shots/**/*.exr'")
    b = r.add_argument_group("many files")
    b.add_argument("--output-dir", metavar="DIR", help="render every input to DIR/<stem>.png (created if needed)")
    b.add_argument("--workers", type=_workers, default=0, metavar="N", help="processes that read the files (and threads "
                   "that write the PNGs) while the main process renders (default 0: all in the main process)")
    b.add_argument("--overwrite", action="store_true", help="render inputs whose output exists (default: skip them)")
    b.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="where to render with --output-dir (cuda: one GPU "
                   "per torchrun local rank)")


# ---- parser ------------------------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    from . import __version__, commands
    from .viewer.options import add_view_parser

    p = _Parser(prog="torchglare", description="Physically based eye glare (Sun & Baranoski, Glare Pattern Depiction, "
                                                "ACM TOG 2025).")
    p.add_argument("--version", action="version", version=f"torchglare {__version__}")
    sub = p.add_subparsers(dest="command", metavar="{demo,render,psf,view}", parser_class=_Parser)
    sub.required = True

    d = sub.add_parser("demo", help="render the built-in night and day scenes (EXR + PNG)",
                       description="Render the built-in procedural scenes — a night road with street lights and "
                                   "oncoming headlights (3 mm pupil), a sunny street with sun glints on a car (1 mm "
                                   "pupil) — with glare, write EXR and PNG files, and say what was done and how long "
                                   "each stage took. The spectral PSFs are cached on disk: a second run is fast.")
    q, f = commands.DEMO_QUICK, commands.DEMO_DEFAULT
    d.add_argument("--out", default="torchglare-demo", metavar="DIR", help="output folder (default: ./torchglare-demo)")
    d.add_argument("--size", type=_size, default=None, metavar="WxH",
                   help=f"image size (default {f[0][0]}x{f[0][1]}; {q[0][0]}x{q[0][1]} with --quick)")
    d.add_argument("--quick", action="store_true",
                   help="a small, coarse smoke run (a few seconds): smaller image, fewer wavelengths, smaller PSF")
    d.add_argument("--scene", nargs="+", choices=("night", "day"), default=["night", "day"], help="which scenes")
    d.add_argument("--seed", type=int, default=0, help="seed of the scenes' random details (default 0)")
    _add_glare_options(d, caps={"wavelengths": f"{f[1]}, {q[1]} with --quick", "window": f"{f[2]}, {q[2]} with --quick",
                                "pupil": f"{f[3]}, {q[3]} with --quick"})
    d.set_defaults(run=commands.demo)

    r = sub.add_parser("render", help="add glare to HDR images (EXR in, PNG out)",
                       description="Add physically based glare to a linear HDR image and write the display image "
                                   "(render IN.exr OUT.png), or to many (render INPUT... --output-dir DIR; under "
                                   "torchrun the files are shared among the processes). The image's values times "
                                   "--exposure must be luminances in cd/m².")
    _add_batch_arguments(r)
    r.add_argument("--fov", type=_number("angle in degrees", below=180.0), metavar="DEG",
                   help="the image's horizontal field of view, degrees (required unless --settings gives it)")
    r.add_argument("--settings", metavar="FILE", help="settings JSON from 'torchglare view' (its values win)")
    eye = r.add_mutually_exclusive_group()
    eye.add_argument("--pupil-radius", type=_number("length in metres"), metavar="M",
                     help="pupil radius in metres (0.75e-3 to 4e-3); default: adapted to the image's luminance")
    eye.add_argument("--night", action="store_true", help="the paper's night pupil, 3 mm radius (Sec. 7.3)")
    eye.add_argument("--day", action="store_true", help="the paper's day pupil, 1 mm radius (Sec. 7.3)")
    r.add_argument("--exposure", type=_number("factor"), default=1.0, metavar="X",
                   help="factor turning the file's values into cd/m² (default 1)")
    r.add_argument("--exr", metavar="OUT.exr", help="also write the HDR image with glare (linear sRGB, cd/m²)")
    r.add_argument("--quiet", action="store_true", help="print nothing but errors")
    _add_glare_options(r, caps={"wavelengths": "none", "window": "none", "pupil": "8192"})
    r.set_defaults(run=commands.render)

    s = sub.add_parser("psf", help="write the spectral PSF kernels as an EXR file",
                       description="Compute the eye's glare PSF for one source and write its energy-normalised "
                                   "kernels (the fraction of the light per retinal pixel) as a float EXR file.")
    length = _number("length in metres")
    s.add_argument("output", metavar="OUT.exr", help="the EXR file to write")
    s.add_argument("--pupil-radius", type=length, default=1.5e-3, metavar="M", help="pupil radius in metres (default 1.5e-3)")
    s.add_argument("--method", choices=("ochoa", "rs", "fresnel"), default="ochoa", help="propagation method")
    s.add_argument("--size", type=length, default=300e-6, metavar="M", help="width of the retinal window, metres (default 300e-6)")
    s.add_argument("--pitch", type=length, default=2e-6, metavar="M", help="retinal pixel pitch, metres (default 2e-6)")
    s.add_argument("--spectrum", type=_spectrum, default="D65", help="source spectrum (default D65; see 'render --help')")
    s.add_argument("--wavelengths", type=_count, default=41, metavar="N", help="number of wavelengths over 380–780 nm (default 41)")
    s.add_argument("--wavelength", type=_number("wavelength in metres"), action="append", metavar="M",
                   help="an explicit wavelength in metres, e.g. 360e-9 (repeat for several); overrides --wavelengths")
    s.add_argument("--channels", choices=_kernel_channels(), default="rgb",
                   help="what to write: linear sRGB of the cone kernels (default), L/M/S as R/G/B, the rod or luminance "
                        "kernel (one Y channel), or the irradiance averaged over the wavelengths (monochromatic PSFs)")
    s.add_argument("--supersample", type=_count, default=None, metavar="S",
                   help="sub-samples per pixel side (default: ⌊pitch·2a/(λ_min f/n)⌋ + 1, at most 16, which "
                        "integrates the band-limited irradiance exactly)")
    s.add_argument("--pupil-size", type=_count, default=4096, metavar="N", help="largest pupil grid, samples per side (default 4096)")
    _add_eye_options(s, clear=" (Airy disk)")
    s.add_argument("--png", metavar="OUT.png", help="also write a log-scaled picture of the kernel")
    s.add_argument("--decades", type=_number("number of decades"), default=6.0, help="range of the PNG (default 6)")
    s.add_argument("--quiet", action="store_true", help="print nothing but errors")
    s.set_defaults(run=commands.psf)
    add_view_parser(sub, commands.view, _number, _size)
    return p


def _kernel_channels() -> tuple[str, ...]:
    from .spectral import KERNEL_CHANNELS

    return KERNEL_CHANNELS


def _warning(message, category, filename, lineno, file=None, line=None):  # one line per warning
    print(f"torchglare: warning: {_one_line(message)}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the ``torchglare`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    parser = _parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version and argument errors
        return int(e.code or 0) if not isinstance(e.code, str) else 2
    from .errors import ParameterError, ShapeError, UndersampledError

    previous = warnings.showwarning
    warnings.showwarning = _warning
    name = f"torchglare {args.command}"
    try:
        if getattr(args, "threads", None):
            import torch

            torch.set_num_threads(args.threads)
        return args.run(args)
    except (ParameterError, ShapeError, UndersampledError) as e:  # a setting the parser could not judge alone
        print(f"{name}: error: {_one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:  # unreadable or damaged input (ExrError), unwritable output
        print(f"{name}: error: {_one_line(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("torchglare: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a bug: say so briefly, with where it happened
        tb = e.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        where = f" at {os.path.basename(tb.tb_frame.f_code.co_filename)}:{tb.tb_lineno}" if tb is not None else ""
        print(f"{name}: internal error: {type(e).__name__}: {_one_line(e)}{where} (torchglare {_version()}; "
              f"please report it with the command line)", file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = previous


def _version() -> str:
    from . import __version__

    return __version__


if __name__ == "__main__":
    sys.exit(main())
