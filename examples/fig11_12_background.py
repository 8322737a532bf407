"""Figs. 11 and 12 of the paper (Sec. 7.1): the same glare pattern on backgrounds of rising luminance.

One source (D65, 10⁶ cd/m² over a disc of 4 µm radius on the retina, about 1 arcmin) is stamped (Sec. 7.3 mode,
:func:`torchglare.pipeline.stamp_glare`) onto a uniform background L_env of 0.01, 1, 100 and
3000 cd/m², and the response (Eq. 16–18) maps it to the display with the same reference white
(10⁴ cd/m²) in every panel. Fig. 11 uses reference black 0: as the background rises, the pattern
dissolves into it. Fig. 12 sets the reference black to the background, which isolates the pure
pattern — it shrinks as the background rises, because the threshold of Eq. 8–9 grows with it.
The background enters as Eq. 17's L_env (added to the cone and rod stimulus, as printed), so a
background pixel is exactly black in Fig. 12.

    python examples/fig11_12_background.py            # about 30 s on 2 CPU cores (PSF cached after)
    python examples/fig11_12_background.py --quick

Writes ``examples/figures/fig11_background.png`` and ``examples/figures/fig12_pure_glare.png``.
"""

from __future__ import annotations


import torch

from torchglare.pipeline import stamp_glare
from torchglare.response import GlareResponse

from _common import arguments, panels, stamp_psf

BACKGROUNDS = (0.01, 1.0, 100.0, 3000.0)
WHITE = 1e4
SOURCE, RADIUS = 1e6, 4e-6  # cd/m², and the source disc's radius on the retina (m): about 1 arcmin


def render(psf, size: int, ref_black_is_background: bool):
    centre = torch.tensor([[(size - 1) / 2, (size - 1) / 2]], dtype=torch.float64)
    area = 3.14159265 * RADIUS**2 / psf.out.spacing**2  # pixels
    stim = stamp_glare(torch.zeros(1, 4, size, size, dtype=torch.float64), centre, torch.tensor([SOURCE]), psf,
                       area=area)
    out = []
    for bg in BACKGROUNDS:
        response = GlareResponse(ref_black=bg if ref_black_is_background else 0.0, ref_white=WHITE, encoding="linear")
        out.append(response(stim[:, :3], stim[:, 3:], background=bg)[0].clamp(0, 1))
    return out


def main() -> None:
    args = arguments(__doc__)
    psf = stamp_psf(args.quick)
    size = 241 if not args.quick else 41
    pitch = psf.out.spacing * 1e6
    titles = [f"L_env = {bg:g} cd/m²" for bg in BACKGROUNDS]
    fig11 = render(psf, size, False)
    fig12 = render(psf, size, True)
    panels(fig11, titles, args.out / "fig11_background.png",
           f"Fig. 11: one source on rising backgrounds (reference black 0, white {WHITE:g} cd/m²); µm on the retina",
           4, pitch_um=pitch)
    panels(fig12, titles, args.out / "fig12_pure_glare.png",
           "Fig. 12: the same with reference black = background (the pure pattern)", 4, pitch_um=pitch)
    for bg, img in zip(BACKGROUNDS, fig12):
        lit = img.amax(0) > 1 / 255  # pixels the pattern lifts above black
        print(f"L_env = {bg:g} cd/m²: pure pattern covers {int(lit.sum())} pixels "
              f"(radius ≈ {(float(lit.sum()) / 3.14159) ** 0.5 * pitch:.0f} µm)")


if __name__ == "__main__":
    main()
