"""Sources near the glare threshold: a step against the source weight's ramp, on OpenEXR's MtTamWest.exr.

The file's values are relative (the sky about 0.1–5); read as cd/m², as ``torchglare render
MtTamWest.exr out.png --fov 40`` reads them, the eye adapts to 0.05 cd/m² and the glare threshold,
0.5 cd/m², falls inside the sky's noisy gradient. With a step (``source_ramp=None``), each sky pixel
just above the threshold kept only its kernel's centre share of its light (0.22 at this 3.3 mm pupil)
and its neighbour below kept all of it: a band of single white and dark pixels across the sky. With
the ramp (the default, :mod:`torchglare.pipeline.source_weight`) the sky stays smooth. Both at the
CLI's settings (fovea depiction, lights as points, automatic white and black), the top right of the
picture at 2× (nearest neighbour). Skips when the file is absent; never copies it.

    python examples/threshold_band.py          # a few seconds (its PSF is small)

Writes ``examples/figures/threshold_band.png``.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import torch

from torchglare import Glare
from torchglare.io import read_exr, write_png

from _common import arguments, HERE, side_by_side

SHARED = Path(os.environ.get("TORCHGLARE_SHARED", HERE.parents[1] / "shared"))
FILE = SHARED / "data" / "openexr-images" / "MtTamWest.exr"
CROP = (slice(0, 260), slice(850, 1214))  # rows, columns of the sky's top right


def main() -> None:
    args = arguments(__doc__)
    if not FILE.exists():
        print(f"skipped: {FILE} is absent")
        return
    image = read_exr(FILE)
    panels = []
    for ramp in (None, "default"):
        kw = {} if ramp == "default" else dict(source_ramp=None)
        g = Glare(math.radians(40), depiction="fovea", sources="points", ref_white=None, ref_black=None,
                  progress=False, **kw)
        out, info = g.forward_info(image[None])
        crop = out[0][:, CROP[0], CROP[1]]
        panels.append(torch.nn.functional.interpolate(crop[None], scale_factor=2, mode="nearest")[0])
        print(f"source_ramp={g.source_ramp}: adaptation {info.adaptation:.3g} cd/m², threshold {info.threshold:.3g} cd/m²")
    write_png(args.out / "threshold_band.png", side_by_side(*panels, gap=8))
    print(f"wrote {args.out / 'threshold_band.png'}")


if __name__ == "__main__":
    main()
