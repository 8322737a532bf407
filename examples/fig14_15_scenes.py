"""Figs. 14–15 style: the built-in daytime (1 mm pupil) and night (3 mm pupil) scenes with glare.

Each figure has two rows, both with the same spectral PSF and response:

* top — :class:`torchglare.Glare` as the CLI and demo run it: the sources are found in the image
  (pixels whose glare exceeds the threshold of the adapted background); the compact ones keep their
  shape and get the whole pattern of a point around them (``sources="points"``), the rest are
  convolved with the PSF;
* bottom — the paper's own mode (Sec. 7.3, :func:`torchglare.pipeline.stamp_glare`): the pattern is
  placed around the scene's listed light sources (headlights, street lights, sun glints) on the
  scene without them, then the response is applied.

The PSF is the one :class:`~torchglare.Glare` plans for the scene, capped as in ``torchglare demo``
(64 wavelengths, a 257-pixel window, an 8192² pupil grid: the night scene's folded particle halos stay
below 1 JND), at the demo's 960×540 so that the top row is the demo's picture; under a minute on two CPU
cores. Reference white and black are the library's automatic ones, as the demo's.

    python examples/fig14_15_scenes.py            # under a minute on 2 CPU cores (PSFs cached after)
    python examples/fig14_15_scenes.py --quick

Writes ``examples/figures/fig14_day.png`` and ``examples/figures/fig15_night.png``.
"""

from __future__ import annotations


import torch

from torchglare import Glare
from torchglare.eye import Eye
from torchglare.io import write_png
from torchglare.pipeline import stamp_glare
from torchglare.response import glare_response
from torchglare.scenes import daytime, night_driving

from _common import arguments, downscale

CAPS = dict(max_wavelengths=64, max_window=257, max_pupil_size=8192)  # as torchglare demo
QUICK = dict(max_wavelengths=4, max_window=21, max_pupil_size=512)


def render(scene, caps: dict, width: int) -> torch.Tensor:
    image = scene.image[None].double()
    # the automatic white (the brightest source's fall-off, at most 1 % saturated), the automatic black (dark
    # scenes shown dark), the fovea depiction and the lights as points, as the CLI and demo use them; the stamped
    # version reuses the references
    g = Glare(scene.field_of_view, eye=Eye(scene.pupil_radius), depiction="fovea", sources="points", ref_black=None,
              encoding="linear", progress=True, **caps)
    with torch.no_grad():
        found, info = g.forward_info(image)
        found, white, black = found[0], info.ref_white, info.ref_black
        stim = stamp_glare(scene.background[None].double(), scene.positions, scene.luminance, info.psf, area=scene.area)
        stamped = glare_response(stim[:, :3], stim[:, 3:], ref_black=black, ref_white=white, encoding=g.response.encoding)[0].clamp(0, 1)
    print(f"{scene.name}: {info.source_pixels} source pixels found (threshold {info.threshold:.3g} cd/m²), "
          f"{len(scene.luminance)} sources listed; white {white:.3g}, black {black:.3g} cd/m²; plan: window {info.plan.out.size}², "
          f"{info.plan.wavelength_count} wavelengths; time {sum(info.timings.values()):.1f} s")
    sep = torch.ones(3, 4, width, dtype=found.dtype)
    return torch.cat([downscale(found, width), sep, downscale(stamped, width)], dim=-2)


def main() -> None:
    args = arguments(__doc__)
    h, w = (108, 192) if args.quick else (540, 960)  # rendered at the figure's size: the needles at its pixels
    caps = QUICK if args.quick else CAPS
    for scene, name in ((daytime(h, w, dtype=torch.float64), "fig14_day"), (night_driving(h, w, dtype=torch.float64),
                                                                          "fig15_night")):
        write_png(args.out / f"{name}.png", render(scene, caps, w))


if __name__ == "__main__":
    main()
