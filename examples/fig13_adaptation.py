"""Fig. 13 of the paper (Sec. 7.2): one glare pattern under four illumination and adaptation states.

The PSF of :func:`_common.stamp_psf` (D65 source, 1.5 mm pupil, default particles) is stamped
(:func:`torchglare.pipeline.stamp_glare`) and mapped through the response of Eq. 16–18 with
reference black 0 and reference white 100× the background:

(a) cone-dominated: bright source (10⁸ cd/m²) on a bright background (100 cd/m²); the rods are
    saturated (Eq. 16's clamp), the cones see the pattern's colour (its L, M, S kernels differ);
(b) rod-dominated: dim source (10³ cd/m²) on a dark background (10⁻³ cd/m²): the rods carry the
    pattern, which comes out achromatic;
(c) mixed: 10⁵ cd/m² on 0.1 cd/m², both photoreceptors contribute;
(d) a source appearing suddenly to a dark-adapted eye: 10⁶ cd/m² on 0.1 cd/m², rods saturated
    (k_rod = 100, so k_rod·L ≥ 10 cd/m²) and cones at low sensitivity (k_cone = 0.05).

    python examples/fig13_adaptation.py            # about 30 s on 2 CPU cores (PSF cached after)
    python examples/fig13_adaptation.py --quick

Writes ``examples/figures/fig13_adaptation.png`` and prints each panel's colourfulness (the mean
chroma max−min of RGB over the pattern).
"""

from __future__ import annotations


import torch

from torchglare.pipeline import stamp_glare
from torchglare.response import GlareResponse

from _common import arguments, panels, stamp_psf

RADIUS = 4e-6  # source disc radius on the retina, m
CASES = (  # label, source cd/m², background cd/m², k_cone, k_rod
    ("(a) cone-dominated", 1e8, 100.0, 1.0, 1.0),
    ("(b) rod-dominated", 1e3, 1e-3, 1.0, 1.0),
    ("(c) mixed", 1e5, 0.1, 1.0, 1.0),
    ("(d) rods saturated, cones less sensitive", 1e6, 0.1, 0.05, 100.0),
)


def main() -> None:
    args = arguments(__doc__)
    psf = stamp_psf(args.quick)
    size = 241 if not args.quick else 41
    centre = torch.tensor([[(size - 1) / 2, (size - 1) / 2]], dtype=torch.float64)
    area = 3.14159265 * RADIUS**2 / psf.out.spacing**2
    images, titles = [], []
    for label, source, bg, k_cone, k_rod in CASES:
        stim = stamp_glare(torch.zeros(1, 4, size, size, dtype=torch.float64), centre, torch.tensor([source]), psf,
                           area=area)
        response = GlareResponse(ref_black=0.0, ref_white=100 * bg, k_cone=k_cone, k_rod=k_rod, encoding="linear")
        img = response(stim[:, :3], stim[:, 3:], background=bg)[0].clamp(0, 1)
        chroma = (img.amax(0) - img.amin(0))[img.amax(0) > img.amax(0).amin() + 0.02]
        print(f"{label}: source {source:g} cd/m², background {bg:g} cd/m², k_cone {k_cone:g}, k_rod {k_rod:g}: "
              f"mean chroma over the pattern {float(chroma.mean()) if chroma.numel() else 0.0:.3f}")
        images.append(img)
        titles.append(f"{label}\nsource {source:g}, background {bg:g} cd/m²")
    panels(images, titles, args.out / "fig13_adaptation.png",
           "Fig. 13: illumination and adaptation (reference white 100× the background); µm on the retina", 4,
           pitch_um=psf.out.spacing * 1e6)


if __name__ == "__main__":
    main()
