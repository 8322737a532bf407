"""Glare on real HDR photographs: OpenEXR's Desk.exr and CandleGlass.exr (when they are present).

The files are relative HDR; ``exposure`` scales them to cd/m² (the stained-glass window of Desk
to about 10⁴ cd/m², CandleGlass's flame to about 10⁴ cd/m², a dim room around it). The eye adapts to
each image (its pupil from the geometric-mean luminance); the PSF is capped as in
``torchglare demo``. Each PNG shows the photograph through the same response without glare (left)
and with it (right). The photographs are read from ``../shared/data/openexr-images/`` (or
``$TORCHGLARE_SHARED/data/openexr-images``) and never copied; the script skips a missing file.

    python examples/photographs.py            # about a minute on 2 CPU cores (PSFs cached after)
    python examples/photographs.py --quick

Each photograph is rendered at the figure's size (its light area-averaged first), so the needles are
drawn at the figure's pixels. For CandleGlass, ``photo_candleglass_flame.png`` also shows the flame at
the photograph's full resolution, 1:1: its glare with every source pixel convolved (``sources="pixels"``,
left: the needles average over the flame's width) and with the flame drawn as a point
(``sources="points"``, the CLI's default, right).

Writes ``examples/figures/photo_desk.png``, ``photo_candleglass.png`` and ``photo_candleglass_flame.png``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import torch

from torchglare import Glare
from torchglare.io import read_exr, write_png
from torchglare.response import GlareResponse

from _common import arguments, HERE, side_by_side

SHARED = Path(os.environ.get("TORCHGLARE_SHARED", HERE.parents[1] / "shared"))
PHOTOS = (  # file, exposure (× → cd/m²), horizontal field of view (degrees), output name, full-size crop
    ("Desk.exr", 50.0, 45.0, "photo_desk", False),
    ("CandleGlass.exr", 50.0, 40.0, "photo_candleglass", True),
)
CROP = 280  # pixels of the 1:1 crop around the brightest pixel
CAPS = dict(max_wavelengths=64, max_window=257, max_pupil_size=8192)  # as torchglare demo
QUICK = dict(max_wavelengths=4, max_window=21, max_pupil_size=512)


def main() -> None:
    args = arguments(__doc__)
    folder = SHARED / "data" / "openexr-images"
    for name, exposure, fov, out, crop in PHOTOS:
        path = folder / name
        if not path.is_file():
            print(f"skipping {name}: {path} is absent")
            continue
        image = read_exr(path).double().clamp_min(0)[None]  # a few slightly negative pixels in the file
        if crop and not args.quick:
            write_png(args.out / f"{out}_flame.png", _flame(image, exposure, fov))
        width = 300 if image.shape[-1] < image.shape[-2] else 400
        if args.quick:
            width //= 4
        # rendered at the figure's size (the light per pixel area-averaged): the needles are drawn at its
        # pixels; a rendering at full size shrunk afterwards would average them away
        size = (round(image.shape[-2] * width / image.shape[-1]), width)
        image = torch.nn.functional.interpolate(image, size=size, mode="area")
        # the automatic white, the fovea depiction and the lights as points, as the CLI uses them; the plain image reuses that white
        g = Glare(math.radians(fov), exposure=exposure, depiction="fovea", sources="points", progress=True,
                  **(QUICK if args.quick else CAPS))
        with torch.no_grad():
            glared, info = g.forward_info(image)
            glared, white = glared[0], info.ref_white
            plain = GlareResponse(ref_white=white, encoding=g.response.encoding).forward_rgb(image * exposure)[0].clamp(0, 1)
        eye = info.plan.eye if info.plan is not None else None
        print(f"{name}: {image.shape[-1]}×{image.shape[-2]}, exposure ×{exposure:g}, adaptation {info.adaptation:.3g} cd/m², "
              f"pupil {eye.pupil_radius * 1e3 if eye else float('nan'):.2f} mm, {info.source_pixels} source pixels, "
              f"white {white:.3g} cd/m², time {sum(info.timings.values()):.1f} s")
        write_png(args.out / f"{out}.png", side_by_side(plain, glared))


def _flame(image: torch.Tensor, exposure: float, fov: float) -> torch.Tensor:
    """The full-resolution picture around the brightest pixel, 1:1: sources as pixels (left) and points (right)."""
    row, col = divmod(int(image.sum(-3).flatten().argmax()), image.shape[-1])
    top = min(max(row - CROP // 2, 0), image.shape[-2] - CROP)
    left = min(max(col - CROP // 2, 0), image.shape[-1] - CROP)
    crops = []
    for sources in ("pixels", "points"):
        g = Glare(math.radians(fov), exposure=exposure, depiction="fovea", sources=sources, progress=True, **CAPS)
        with torch.no_grad():
            out, info = g.forward_info(image)
        print(f"  full size, sources={sources}: {info.points} compact lights as points, white {info.ref_white:.3g} cd/m²")
        crops.append(out[0, :, top : top + CROP, left : left + CROP])
    return side_by_side(*crops)


if __name__ == "__main__":
    main()
