"""Glare on real HDR photographs: OpenEXR's Desk.exr and CandleGlass.exr (when they are present).

The files are relative HDR; ``exposure`` scales them to cd/m² (the stained-glass window of Desk
to about 10⁴ cd/m², CandleGlass's flame to about 10⁴ cd/m², a dim room around it). The eye adapts to
each image (its pupil from the geometric-mean luminance); the PSF is capped as in
``torchglare demo``. Each PNG shows the photograph through the same response without glare (left)
and with it (right). The photographs are read from ``../shared/data/openexr-images/`` (or
``$TORCHGLARE_SHARED/data/openexr-images``) and never copied; the script skips a missing file.

    python examples/photographs.py            # about a minute on 2 CPU cores (PSFs cached after)
    python examples/photographs.py --quick

Writes ``examples/figures/photo_desk.png`` and ``examples/figures/photo_candleglass.png``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import torch

from torchglare import Glare
from torchglare.io import read_exr, write_png
from torchglare.response import GlareResponse

from _common import arguments, HERE, downscale, side_by_side

SHARED = Path(os.environ.get("TORCHGLARE_SHARED", HERE.parents[1] / "shared"))
PHOTOS = (  # file, exposure (× → cd/m²), horizontal field of view (degrees), output name
    ("Desk.exr", 50.0, 45.0, "photo_desk"),
    ("CandleGlass.exr", 50.0, 40.0, "photo_candleglass"),
)
CAPS = dict(max_wavelengths=16, max_window=129, max_pupil_size=2048)
QUICK = dict(max_wavelengths=4, max_window=21, max_pupil_size=512)


def main() -> None:
    args = arguments(__doc__)
    folder = SHARED / "data" / "openexr-images"
    for name, exposure, fov, out in PHOTOS:
        path = folder / name
        if not path.is_file():
            print(f"skipping {name}: {path} is absent")
            continue
        image = read_exr(path).double().clamp_min(0)[None]  # a few slightly negative pixels in the file
        if args.quick:
            image = torch.nn.functional.interpolate(image, scale_factor=0.25, mode="area")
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
        width = 300 if image.shape[-1] < image.shape[-2] else 400
        write_png(args.out / f"{out}.png", side_by_side(downscale(plain, width), downscale(glared, width)))


if __name__ == "__main__":
    main()
