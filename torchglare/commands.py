"""The subcommands of the ``torchglare`` command (:mod:`torchglare.cli` parses): each calls the library
(:mod:`torchglare.render`, :func:`torchglare.spectral.psf_kernel`), writes the files and prints."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

__all__ = ["demo", "render", "render_one", "render_many", "psf", "view"]

# demo presets: (size, max wavelengths, max window pixels, max pupil grid). The default's pupil grid keeps the
# night scene's folded particle halos below 1 JND (0.29; 18 at 2048), its window and wavelengths draw fine,
# long needles without chromatic speckle: a first run of about 20 s on 2 cores
DEMO_DEFAULT = ((960, 540), 64, 257, 8192)
DEMO_QUICK = ((192, 108), 4, 21, 512)
VIEW_CAPS = (16, 129, 2048)  # the viewer's scenes: a change of eye or scene recomputes in a few seconds
_PAPER_PUPIL = {"day": 1e-3, "night": 3e-3}  # Sec. 7.3


def _eye(args, pupil_radius: float | None):
    from .eye import Eye, Particles

    if pupil_radius is None:
        return None  # adapted to the image
    if args.particle_density == 0:
        return Eye(pupil_radius, particles=None)
    kw = {} if args.particle_density is None else {"area_fraction": args.particle_density}
    radius = getattr(args, "particle_radius", None)
    if radius is not None:
        kw.update(median_radius=radius, max_radius=max(40e-6, 4 * radius))
    return Eye(pupil_radius, particles=Particles(seed=args.particle_seed, **kw))


def _glare(args, fov: float, image, *, eye, exposure: float = 1.0):
    from . import Glare
    from .render import reference_white

    white, why = reference_white(args.ref_white, image, exposure)
    black = None if args.ref_black == "auto" else args.ref_black
    return Glare(fov, exposure=exposure, eye=eye, spectrum=args.spectrum, method=args.method, ref_black=black,
                 ref_white=white, k_cone=args.k_cone, k_rod=args.k_rod, encoding=args.encoding,
                 **({"rod_saturation": args.rod_saturation} if hasattr(args, "rod_saturation") else {}),
                 max_wavelengths=args.max_wavelengths, max_window=args.max_window, max_pupil_size=args.max_pupil_size,
                 depiction=getattr(args, "depiction", "physical"), sources=getattr(args, "sources", "pixels"),
                 point_size=getattr(args, "point_size", 64), cache=not args.no_cache, progress=True), why


def _check_output(path: Path, suffix: str, name: str) -> None:
    """Before any work: ``path`` ends in ``suffix`` and its folder exists (a render should not end in a
    write that could not succeed)."""
    from .errors import ParameterError

    if path.suffix.lower() != suffix:
        raise ParameterError(f"{name} must be a {suffix} file, got '{path}'")
    if not path.parent.is_dir():
        raise FileNotFoundError(2, f"no folder '{path.parent}' to write {name} into", str(path))


def _write(png: Path | None, display, exr: Path | None, hdr) -> None:
    from .io import write_exr, write_png

    if exr is not None:
        write_exr(exr, hdr.float(), pixel_type="float")
    if png is not None:
        write_png(png, display.float())


def demo(args) -> int:
    import torch

    from . import cache
    from .eye import Eye
    from .render import describe_run, run_glare
    from .scenes import SCENES

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    preset = DEMO_QUICK if args.quick else DEMO_DEFAULT
    width, height = args.size or preset[0]
    for name, default in zip(("max_wavelengths", "max_window", "max_pupil_size"), preset[1:]):
        if getattr(args, name) is None:
            setattr(args, name, default)
    dtype = torch.float64 if args.precision == "float64" else torch.float32
    folder = None if args.no_cache else cache.cache_dir(True)
    print(f"torchglare demo: {width}×{height}, scenes: {', '.join(args.scene)}; PSF cache: {folder or 'off'}", flush=True)
    total = time.perf_counter()
    listing = lambda: set(os.listdir(folder)) if folder is not None and folder.is_dir() else set()  # noqa: E731
    for name in args.scene:
        t0 = time.perf_counter()
        scene = SCENES[name](height, width, seed=args.seed, dtype=dtype)
        t_scene = time.perf_counter() - t0
        print(f"\n{name}: {scene.description} ({math.degrees(scene.field_of_view):.0f}° field of view)", flush=True)
        g, why = _glare(args, scene.field_of_view, scene.image, eye=_eye(args, scene.pupil_radius))
        before = listing()
        run = run_glare(g, scene.image)
        computed = bool(listing() - before)
        t1 = time.perf_counter()
        png, exr, src = out / f"{name}.png", out / f"{name}_glare.exr", out / f"{name}_scene.exr"
        _write(png, run.display, exr, run.hdr)
        _write(None, None, src, scene.image)
        lines = describe_run(g, run, why, {"scene": t_scene, **run.timings, "write": time.perf_counter() - t1})
        adapted = Eye.adapted(run.info.adaptation).pupil_radius
        lines.insert(1, f"  (pupil from the paper's Sec. 7.3 for a {name} scene; the eye adapted to this image "
                        f"would have {adapted * 1e3:.2f} mm)")
        if run.info.plan is not None and folder is not None:
            lines.append("  PSF " + ("computed and cached" if computed else "read from the cache"))
        print("\n".join(lines))
        print(f"  wrote {png} (display), {exr} (HDR with glare, linear sRGB, cd/m²), {src} (the scene, cd/m²)", flush=True)
    print(f"\ndone in {time.perf_counter() - total:.1f} s; try: torchglare render {out / 'night_scene.exr'} night.png "
          f"--fov 40 --night", flush=True)
    return 0


def render(args) -> int:
    if args.output_dir is not None:
        return render_many(args)
    if len(args.paths) != 2:
        from .errors import ParameterError

        raise ParameterError(f"render takes IN.exr OUT.png, or INPUT... --output-dir DIR; got {len(args.paths)} "
                             f"path(s) and no --output-dir")
    args.input, args.output = args.paths
    return render_one(args)


def render_many(args) -> int:
    """``render INPUT... --output-dir DIR``: files, folders and globs, one PNG each (see :mod:`torchglare.batch`)."""
    from .distributed import render_files
    from .errors import ParameterError

    if args.exr:
        raise ParameterError("--exr names one file: use it with the one-file form 'render IN.exr OUT.png'")
    if args.settings:
        from .viewer import apply_settings, read_settings

        apply_settings(args, read_settings(args.settings))
    if args.fov is None:
        raise ParameterError("render needs --fov DEG (the images' horizontal field of view) or a --settings file with it")
    if (args.particle_density is not None or args.particle_seed) and not (args.pupil_radius or args.night or args.day):
        raise ParameterError("--particle-seed/--particle-density need an explicit eye: add --pupil-radius, --night or --day")
    args.max_pupil_size = args.max_pupil_size or 8192
    return render_files(args)


def render_one(args) -> int:
    import torch

    from .errors import ParameterError
    from .io import read_exr
    from .render import describe_run, run_glare

    if args.settings:
        from .viewer import apply_settings, read_settings

        apply_settings(args, read_settings(args.settings))
    if args.fov is None:
        raise ParameterError("render needs --fov DEG (the image's horizontal field of view) or a --settings file with it "
                             "(see 'torchglare render --help')")
    _check_output(Path(args.output), ".png", "OUT")
    if args.exr is not None:
        _check_output(Path(args.exr), ".exr", "--exr")
    t0 = time.perf_counter()
    image = read_exr(args.input).to(torch.float64 if args.precision == "float64" else torch.float32)
    t_read = time.perf_counter() - t0
    radius = args.pupil_radius if args.pupil_radius is not None else (
        _PAPER_PUPIL["night" if args.night else "day"] if (args.night or args.day) else None)
    if radius is None and (args.particle_density is not None or args.particle_seed or getattr(args, "particle_radius", None)):
        raise ParameterError("--particle-seed/--particle-density/--particle-radius need an explicit eye: add --pupil-radius, "
                             "--night or --day")
    args.max_pupil_size = args.max_pupil_size or 8192
    g, why = _glare(args, math.radians(args.fov), image, eye=_eye(args, radius), exposure=args.exposure)
    run = run_glare(g, image)
    t1 = time.perf_counter()
    _write(Path(args.output), run.display, None if args.exr is None else Path(args.exr), run.hdr)
    if not args.quiet:
        h, w = image.shape[-2:]
        print(f"{args.input}: {w}×{h}, {args.fov:g}° field of view, exposure ×{args.exposure:g}")
        print("\n".join(describe_run(g, run, why, {"read": t_read, **run.timings, "write": time.perf_counter() - t1})))
        print(f"  wrote {args.output}" + (f" and {args.exr}" if args.exr else ""))
    return 0


def psf(args) -> int:
    import numpy as np
    import torch

    from . import optics, spectral
    from .colorimetry import luminous_weights
    from .errors import ParameterError
    from .io import write_exr, write_png

    _check_output(Path(args.output), ".exr", "OUT")
    if args.png:
        _check_output(Path(args.png), ".png", "--png")
    eye = _eye(args, args.pupil_radius)
    m = max(3, round(args.size / args.pitch)) | 1  # odd: the centre on a pixel
    out = optics.Grid(m, m * args.pitch)
    if args.wavelength:
        wl = np.array(sorted(args.wavelength), dtype=np.float64)
        if np.any(wl < 200e-9) or np.any(wl > 1100e-9):
            raise ParameterError(f"--wavelength takes metres, e.g. 555e-9 (got {args.wavelength})")
    else:
        wl = np.linspace(380e-9, 780e-9, args.wavelengths) if args.wavelengths > 1 else np.array([555e-9])
    if args.channels != "irradiance":
        weights = luminous_weights(wl) @ (spectral.spectral_power(args.spectrum, wl) * spectral.quadrature_weights(wl))
        if not bool(np.all(weights > 0)):
            raise ParameterError("the L, M, S or rod sensitivity (or the spectrum) vanishes at these wavelengths "
                                 "(e.g. 360 nm, the paper's Sec. 6): use --channels irradiance")
    t0 = time.perf_counter()
    k = spectral.psf_kernel(eye, out, wl, channels=args.channels, spectrum=args.spectrum, method=args.method,
                            supersample=args.supersample, max_pupil_size=args.pupil_size, cache=not args.no_cache)
    elapsed = time.perf_counter() - t0
    write_exr(args.output, k.kernel.float(), pixel_type="float")
    if args.png:
        y = k.kernel.clamp_min(0).amax(0, keepdim=True) if k.kernel.shape[0] == 3 else k.kernel
        top = float(y.max())
        scaled = (torch.log10(k.kernel.clamp_min(top * 10.0**-args.decades) / top) / args.decades + 1).clamp(0, 1)
        write_png(args.png, scaled.expand(3, -1, -1) if scaled.shape[0] == 1 else scaled)
    if not args.quiet:
        print(f"PSF: pupil radius {eye.pupil_radius * 1e3:g} mm, {args.method}, {len(wl)} wavelength(s) "
              f"{wl.min() * 1e9:.0f}–{wl.max() * 1e9:.0f} nm, window {m}² pixels of {args.pitch * 1e6:.3g} µm, "
              f"supersample {k.supersample}, pupil grid {k.grid.size}² (Δx = {k.grid.spacing * 1e6:.3g} µm), {elapsed:.1f} s")
        print(f"  channels: {args.channels}; fraction of the light outside the window ≤ {k.outside:.3g}")
        print(f"  wrote {args.output}" + (f" and {args.png} (log scale, {args.decades:g} decades)" if args.png else ""))
    return 0


def view(args) -> int:
    """``torchglare view``: serve the interactive viewer (:mod:`torchglare.viewer`) until Ctrl-C."""
    import torch

    from .errors import ParameterError
    from .io import read_exr
    from .scenes import SCENES
    from .viewer import ViewerState, make_server, read_settings, serve

    settings = read_settings(args.settings) if args.settings else {}
    settings.pop("source", None)
    if args.image:
        image, source = read_exr(args.image).to(torch.float64), args.image
    else:
        w, h = args.size
        scene = SCENES[args.scene](h, w, seed=0, dtype=torch.float64)
        image, source = scene.image, f"scene:{args.scene}"
        settings = {"fov": math.degrees(scene.field_of_view), "pupil_radius": scene.pupil_radius,
                    **dict(zip(("max_wavelengths", "max_window", "max_pupil_size"), VIEW_CAPS)), **settings}
    if args.fov is not None:
        settings["fov"] = args.fov
    if "fov" not in settings:
        raise ParameterError("view needs --fov DEG (the image's horizontal field of view) with IMAGE, or --settings with it")
    print(f"torchglare view: {source}, computing the stimulus with glare …", flush=True)
    state = ViewerState(image, source, settings, cache=not args.no_cache)
    state.stimulus()
    server = make_server(state, args.host or "127.0.0.1", args.port, allow_remote=args.host is not None)
    serve(server, open_browser=not args.no_browser)
    return 0
