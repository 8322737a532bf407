"""The ``torchglare`` command: ``demo`` (built-in scenes), ``render`` (an EXR file), ``psf`` (just the kernels),
``view`` (the interactive viewer).

It parses, calls the library (:mod:`torchglare.render`, :func:`torchglare.spectral.psf_kernel`)
and prints. Exit status: 2 for a user mistake (a bad argument, or a setting the library refuses:
:class:`~torchglare.errors.ParameterError`), printed as one line that says what to change; 1 for a
file that cannot be read or written (one line), and 1 with a short report for an internal error.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings

from .cli_options import (add_batch_arguments, add_eye_options, add_glare_options, count, kernel_channels, number,
                          one_line, size, spectrum)

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (status 2) that point at ``--help``."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see '{self.prog} --help')\n")


# ---- parser ------------------------------------------------------------------------------------------

_COMMANDS = {"demo": "render the built-in night and day scenes (EXR + PNG)", "render": "add glare to HDR images (EXR in, "
             "PNG out)", "psf": "write the spectral PSF kernels as an EXR file",
             "view": "an interactive glare viewer in the browser (local web page)"}


def _parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser. Only ``command`` (a key of ``_COMMANDS``; ``None``: all) is built in full, the others get
    their help line: building an option list imports the library, and ``torchglare --help`` should not."""
    from . import __version__, commands

    p = _Parser(prog="torchglare", description="Physically based eye glare (Sun & Baranoski, Glare Pattern Depiction, "
                                                "ACM TOG 2025).")
    p.add_argument("--version", action="version", version=f"torchglare {__version__}")
    sub = p.add_subparsers(dest="command", metavar="{demo,render,psf,view}", parser_class=_Parser)
    sub.required = True
    for name, build in (("demo", _demo), ("render", _render), ("psf", _psf), ("view", _view)):
        if command is None or command == name:
            build(sub, commands)
        else:
            sub.add_parser(name, help=_COMMANDS[name])
    return p


def _demo(sub, commands) -> None:
    d = sub.add_parser("demo", help=_COMMANDS["demo"],
                       description="Render the built-in procedural scenes — a night road with street lights and "
                                   "oncoming headlights (3 mm pupil), a sunny street with sun glints on a car (1 mm "
                                   "pupil) — with glare, write EXR and PNG files, and say what was done and how long "
                                   "each stage took. The spectral PSFs are cached on disk: a second run is fast.")
    q, f = commands.DEMO_QUICK, commands.DEMO_DEFAULT
    d.add_argument("--out", default="torchglare-demo", metavar="DIR", help="output folder (default: ./torchglare-demo)")
    d.add_argument("--size", type=size, default=None, metavar="WxH",
                   help=f"image size (default {f[0][0]}x{f[0][1]}; {q[0][0]}x{q[0][1]} with --quick)")
    d.add_argument("--quick", action="store_true",
                   help="a small, coarse smoke run (a few seconds): smaller image, fewer wavelengths, smaller PSF")
    d.add_argument("--scene", nargs="+", choices=("night", "day"), default=["night", "day"], help="which scenes")
    d.add_argument("--seed", type=int, default=0, help="seed of the scenes' random details (default 0)")
    add_glare_options(d, caps={"wavelengths": f"{f[1]}, {q[1]} with --quick", "window": f"{f[2]}, {q[2]} with --quick",
                                "pupil": f"{f[3]}, {q[3]} with --quick"})
    d.set_defaults(run=commands.demo)


def _render(sub, commands) -> None:
    r = sub.add_parser("render", help=_COMMANDS["render"],
                       description="Add physically based glare to a linear HDR image and write the display image "
                                   "(render IN.exr OUT.png), or to many (render INPUT... --output-dir DIR; under "
                                   "torchrun the files are shared among the processes). The image's values times "
                                   "--exposure must be luminances in cd/m².")
    add_batch_arguments(r)
    r.add_argument("--fov", type=number("angle in degrees", below=180.0), metavar="DEG",
                   help="the image's horizontal field of view, degrees (required unless --settings gives it)")
    r.add_argument("--settings", metavar="FILE", help="settings JSON from 'torchglare view' (its values win)")
    eye = r.add_mutually_exclusive_group()
    eye.add_argument("--pupil-radius", type=number("length in metres"), metavar="M",
                     help="pupil radius in metres (0.75e-3 to 4e-3); default: adapted to the image's luminance")
    eye.add_argument("--night", action="store_true", help="the paper's night pupil, 3 mm radius (Sec. 7.3)")
    eye.add_argument("--day", action="store_true", help="the paper's day pupil, 1 mm radius (Sec. 7.3)")
    r.add_argument("--exposure", type=number("factor"), default=1.0, metavar="X",
                   help="factor turning the file's values into cd/m² (default 1)")
    r.add_argument("--exr", metavar="OUT.exr", help="also write the HDR image with glare (linear sRGB, cd/m²)")
    r.add_argument("--quiet", action="store_true", help="print nothing but errors")
    add_glare_options(r, caps={"wavelengths": "none", "window": "none", "pupil": "8192"})
    r.set_defaults(run=commands.render)


def _psf(sub, commands) -> None:
    s = sub.add_parser("psf", help=_COMMANDS["psf"],
                       description="Compute the eye's glare PSF for one source and write its energy-normalised "
                                   "kernels (the fraction of the light per retinal pixel) as a float EXR file.")
    length = number("length in metres")
    s.add_argument("output", metavar="OUT.exr", help="the EXR file to write")
    s.add_argument("--pupil-radius", type=length, default=1.5e-3, metavar="M", help="pupil radius in metres (default 1.5e-3)")
    s.add_argument("--method", choices=("ochoa", "rs", "fresnel"), default="ochoa", help="propagation method")
    s.add_argument("--size", type=length, default=300e-6, metavar="M", help="width of the retinal window, metres (default 300e-6)")
    s.add_argument("--pitch", type=length, default=2e-6, metavar="M", help="retinal pixel pitch, metres (default 2e-6)")
    s.add_argument("--spectrum", type=spectrum, default="D65", help="source spectrum (default D65; see 'render --help')")
    s.add_argument("--wavelengths", type=count, default=41, metavar="N", help="number of wavelengths over 380–780 nm (default 41)")
    s.add_argument("--wavelength", type=number("wavelength in metres"), action="append", metavar="M",
                   help="an explicit wavelength in metres, e.g. 360e-9 (repeat for several); overrides --wavelengths")
    s.add_argument("--channels", choices=kernel_channels(), default="rgb",
                   help="what to write: linear sRGB of the cone kernels (default), L/M/S as R/G/B, the rod or luminance "
                        "kernel (one Y channel), or the irradiance averaged over the wavelengths (monochromatic PSFs)")
    s.add_argument("--supersample", type=count, default=None, metavar="S",
                   help="sub-samples per pixel side (default: ⌊pitch·2a/(λ_min f/n)⌋ + 1, at most 16, which "
                        "integrates the band-limited irradiance exactly)")
    s.add_argument("--pupil-size", type=count, default=4096, metavar="N", help="largest pupil grid, samples per side (default 4096)")
    add_eye_options(s, clear=" (Airy disk)")
    s.add_argument("--png", metavar="OUT.png", help="also write a log-scaled picture of the kernel")
    s.add_argument("--decades", type=number("number of decades"), default=6.0, help="range of the PNG (default 6)")
    s.add_argument("--quiet", action="store_true", help="print nothing but errors")
    s.set_defaults(run=commands.psf)


def _view(sub, commands) -> None:
    from .viewer.options import add_view_parser

    add_view_parser(sub, commands.view, number, size)


def _warning(message, category, filename, lineno, file=None, line=None):  # one line per warning
    print(f"torchglare: warning: {one_line(message)}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    """Run the ``torchglare`` command with ``argv`` (default ``sys.argv[1:]``); returns the exit status."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = _parser(argv[0] if argv and argv[0] in _COMMANDS else "")
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version and argument errors
        return int(e.code or 0) if not isinstance(e.code, str) else 2
    from .errors import ParameterError, ShapeError, UndersampledError

    from .memory import large_blocks_from_heap

    large_blocks_from_heap()  # the process is ours: big FFT temporaries from the heap, not fresh mappings
    previous = warnings.showwarning
    warnings.showwarning = _warning
    name = f"torchglare {args.command}"
    try:
        if getattr(args, "threads", None):
            import torch

            torch.set_num_threads(args.threads)
        return args.run(args)
    except (ParameterError, ShapeError, UndersampledError) as e:  # a setting the parser could not judge alone
        print(f"{name}: error: {one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:  # unreadable or damaged input (ExrError), unwritable output
        print(f"{name}: error: {one_line(e)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("torchglare: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a bug: say so briefly, with where it happened
        tb = e.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        where = f" at {os.path.basename(tb.tb_frame.f_code.co_filename)}:{tb.tb_lineno}" if tb is not None else ""
        print(f"{name}: internal error: {type(e).__name__}: {one_line(e)}{where} (torchglare {_version()}; "
              f"please report it with the command line)", file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = previous


def _version() -> str:
    from . import __version__

    return __version__


if __name__ == "__main__":
    sys.exit(main())
