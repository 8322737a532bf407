"""Before/after equivalence of a refactor: ``record`` pickles the outputs of a fixed set of public calls,
``compare`` recomputes them and reports the largest relative difference per call (goal: ≤ 1e-6).

    python benchmarks/equivalence.py record /tmp/before.pt     # on the old tree
    python benchmarks/equivalence.py compare /tmp/before.pt [REPORT.md [BEFORE-COMMIT]]   # on the new tree

The calls cover the image pipeline (``Glare``, ``glare``, encodings, learnable and fixed settings, a given
PSF and threshold), stamping, ``apply_glare`` / ``RandomGlare`` (LDR/HDR, both responses, display/HDR
output), the scenes and the pupil formulas. Everything runs on the CPU in float64 where the API allows,
with ``cache=False`` (no on-disk state is read).
"""

from __future__ import annotations

import math
import sys
import tempfile

import torch

import torchglare
from torchglare import augment, eye as eyes, optics, pipeline, scenes, spectral
from torchglare.eye import Eye, Particles

FOV = math.radians(10)
EYE = Eye(1.5e-3, particles=Particles(area_fraction=0.02, seed=3))


def _scene(h=48, w=64, source=2e4, background=1.0, dtype=torch.float64):
    img = torch.full((1, 3, h, w), background, dtype=dtype)
    img[..., 24, 32] = source
    img[..., 10, 12] = source / 3
    return img


def _psf():
    g = optics.Grid(128, 3.2e-3)
    return spectral.spectral_psf(EYE, g, out=optics.Grid(9, 9 * 4e-6), wavelengths=spectral.wavelength_samples(450e-9, 650e-9, 50e-9),
                                 check_sampling="ignore", cache=False, dtype=torch.float64)


def _glare_calls(out: dict) -> None:
    img = _scene()
    # the encoding is given everywhere: its default changed from "linear" to "srgb" (stated once, DEFAULT_ENCODING)
    small = dict(max_wavelengths=6, max_window=21, max_pupil_size=1024, cache=False, encoding="linear")
    out["Glare fixed eye, white"] = pipeline.Glare(FOV, eye=EYE, ref_white=20.0, **small)(img)
    out["Glare adapted, auto white"] = pipeline.Glare(FOV, **small)(img)
    out["Glare srgb, no clamp"] = pipeline.Glare(FOV, eye=EYE, ref_white=20.0, **{**small, "encoding": "srgb"}, clamp=False)(img)
    out["Glare linear"] = pipeline.Glare(FOV, eye=EYE, ref_white=20.0, clamp=False, **small)(img)
    out["Glare learnable"] = pipeline.Glare(FOV, eye=EYE, ref_white=30.0, k_cone=2.0, learnable=True, **small)(img)
    psf = _psf()
    g = pipeline.Glare(FOV, eye=EYE, **small)
    out["Glare given psf, threshold"] = g(img, psf=psf, threshold=500.0)
    out["Glare given psf, threshold (2nd call)"] = g(img, psf=psf, threshold=500.0)
    out["glare() functional"] = pipeline.glare(img, FOV, eye=EYE, ref_white=20.0, **{**small, "encoding": "srgb"})
    out["Glare float32 3-dim"] = pipeline.Glare(FOV, eye=EYE, ref_white=20.0, **small)(img[0].float())


def _stamp_calls(out: dict) -> None:
    bg = torch.full((2, 3, 32, 40), 0.5, dtype=torch.float64)
    pos = torch.tensor([[10.3, 12.6], [30.0, 5.0]], dtype=torch.float64)
    lum = torch.tensor([1e5, 3e4], dtype=torch.float64)
    psf = _psf()
    out["stamp_glare"] = pipeline.stamp_glare(bg, pos, lum, psf, area=2.0)
    out["GlareStamp"] = pipeline.GlareStamp(psf)(bg, pos, lum, area=2.0)


def _augment_calls(out: dict) -> None:
    torch.manual_seed(0)
    x = torch.rand(2, 3, 24, 24, dtype=torch.float64)
    x[:, :, 12, 12] = 1.0
    k = torch.rand(2, 4, 7, 7, dtype=torch.float64)
    k = k / k.sum(dim=(-2, -1), keepdim=True) * 0.9
    for response in ("linear", "brightness"):
        for encoding in ("srgb", "linear"):
            out[f"apply_glare ldr {response} {encoding}"] = augment.apply_glare(x, k, response=response, encoding=encoding)
    hdr = x * 50.0
    hdr[:, :, 12, 12] = 5e4
    out["apply_glare hdr brightness"] = augment.apply_glare(hdr, k, mode="hdr", encoding="srgb", k_cone=torch.tensor([1.0, 2.0]))
    out["apply_glare hdr output"] = augment.apply_glare(hdr, k, mode="hdr", output="hdr", gamut="desaturate")
    out["apply_glare ldr default"] = augment.apply_glare(x, k, encoding="srgb")
    folder = tempfile.mkdtemp()
    bank = augment.PSFBank(pupil_radii=(1e-3, 2e-3), seeds=(0,), kernel_size=9, image_width=4096,
                           field_of_view=math.radians(60), wavelengths=3, depiction="physical", cache=folder).build()
    for kw in (dict(), dict(response="brightness"), dict(mode="hdr", exposure=100.0)):
        aug = augment.RandomGlare(bank, p=1.0, encoding="srgb", **kw)
        torch.manual_seed(1)
        y = aug(x.float() if "mode" not in kw else x.float() * 3)
        out[f"RandomGlare {kw}"] = y


def _other_calls(out: dict) -> None:
    out["night_driving"] = scenes.night_driving(54, 96).image
    out["daytime"] = scenes.daytime(54, 96).image
    lum = torch.logspace(-3, 4, 9, dtype=torch.float64)
    out["pupil_diameter"] = eyes.pupil_diameter(lum, model="barten")
    out["pupil_radius"] = eyes.pupil_radius(lum, age=50.0, eyes=1)
    g = optics.Grid(256, 4e-3)
    ap = optics.circular_aperture(g, 1e-3).to(torch.complex128)
    w = optics.Grid(33, 33 * 2e-6)
    for method in ("ochoa", "fresnel", "rs"):
        out[f"propagate {method}"] = optics.propagate(ap, g, w, wavelength=550e-9, distance=20e-3, focal_length=20e-3,
                                                      method=method, check_sampling="ignore", factor_cache=False)
        out[f"PSF {method}"] = optics.PSF(g, w, wavelength=550e-9, focal_length=20e-3, method=method,
                                          check_sampling="ignore", dtype=torch.complex128)(ap)
    for method in ("ochoa", "fresnel"):  # no lens: Fresnel's quadratic phase does not cancel
        out[f"propagate {method} no lens"] = optics.propagate(ap, g, w, wavelength=torch.tensor([450e-9, 600e-9]),
                                                              distance=20e-3, method=method, check_sampling="ignore",
                                                              factor_cache=False)
        out[f"propagate {method} fft, float32"] = optics.propagate(ap.to(torch.complex64), g, w, wavelength=500e-9,
                                                                   distance=20e-3, focal_length=22e-3, method=method,
                                                                   transform="fft", check_sampling="ignore")


def _spectral_calls(out: dict) -> None:
    g = optics.Grid(128, 3.2e-3)
    wl = spectral.wavelength_samples(450e-9, 650e-9, 25e-9)
    fovea = ((optics.Grid(7, 7 * 2e-6), 2),)
    for waves in (None, 0.1):  # the exact path and spectral scaling, each with a second window
        psf, extra = spectral.spectral_psf(EYE, g, out=optics.Grid(9, 9 * 4e-6), wavelengths=wl, supersample=2,
                                           anchor_waves=waves, also=fovea, check_sampling="ignore", cache=False,
                                           dtype=torch.float64)
        out[f"spectral_psf anchor_waves={waves}"] = psf.kernels
        out[f"spectral_psf anchor_waves={waves} also"] = extra.kernels
    ap = optics.circular_aperture(g, 1e-3).to(torch.complex128)
    w = optics.Grid(17, 17 * 3e-6)
    for lens in ("thin", "spherical"):  # a spherical lens at z = f cancels Ochoa's path exactly
        for method in ("ochoa", "fresnel"):
            out[f"propagate {method} {lens} lens"] = optics.propagate(
                ap, g, w, wavelength=torch.tensor([450e-9, 600e-9]), distance=20e-3, focal_length=20e-3, lens=lens,
                method=method, check_sampling="ignore", factor_cache=False)
            out[f"Propagation {method} {lens} lens"] = optics.Propagation(
                g, w, wavelength=500e-9, distance=21e-3, focal_length=20e-3, lens=lens, method=method,
                check_sampling="ignore", dtype=torch.complex128)(ap)
    out["psf supersample 3"] = optics.psf(ap, g, w, wavelength=520e-9, supersample=3, check_sampling="ignore")
    out["PSF supersample 3"] = optics.PSF(g, w, wavelength=520e-9, supersample=3, check_sampling="ignore",
                                          dtype=torch.complex128)(ap)


def outputs() -> dict:
    out: dict = {}
    for part in (_glare_calls, _stamp_calls, _augment_calls, _other_calls, _spectral_calls):
        part(out)
    return {k: v.detach().clone() for k, v in out.items()}


def _relative(a: torch.Tensor, b: torch.Tensor) -> float:
    if a.shape != b.shape:
        return math.inf
    wide = torch.complex128 if a.is_complex() else torch.float64
    a, b = a.to(wide), b.to(wide)
    scale = float(a.abs().max())
    return float((a - b).abs().max()) / scale if scale > 0 else float((a - b).abs().max())


def main(argv) -> int:
    mode, path = argv[1], argv[2]
    got = outputs()
    if mode == "record":
        torch.save(got, path)
        print(f"recorded {len(got)} outputs to {path}")
        return 0
    before = torch.load(path)
    worst = 0.0
    lines = ["| call | max abs difference / max abs before |", "|---|---|"]
    for name, value in before.items():
        err = _relative(value, got[name]) if name in got else math.inf
        worst = max(worst, err)
        lines.append(f"| {name} | {err:.2e} |")
    missing = set(got) - set(before)
    lines.append("")
    lines.append(f"worst {worst:.2e} over {len(before)} calls (goal 1e-6)"
                 + (f"; new calls not compared: {sorted(missing)}" if missing else ""))
    print("\n".join(lines))
    if len(argv) > 3:  # a report file: the table with the command and the machine load
        import os
        from pathlib import Path

        head = (f"# Before/after equivalence\n\n`python benchmarks/equivalence.py compare {path} {argv[3]}` "
                f"(load average {os.getloadavg()[0]:.2f}; before: {argv[4] if len(argv) > 4 else 'the recorded tree'})\n\n")
        Path(argv[3]).write_text(head + "\n".join(lines) + "\n", encoding="utf-8")
    return 0 if worst <= 1e-6 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
