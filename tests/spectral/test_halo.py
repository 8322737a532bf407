"""The planner's ensemble-mean PSF model against real PSFs of eyes with particles."""

import math

import torch

from torchglare import optics
from torchglare.eye import Eye, Particles
from torchglare.spectral.halo import halo_fraction_beyond, mean_profile
from torchglare.spectral.profile import radial_profile


def test_mean_profile_of_a_clear_pupil_is_airy_and_integrates_to_one():
    eye = Eye(1e-3, particles=None)
    rho = torch.linspace(0, 2e-3, 20001, dtype=torch.float64)
    k = mean_profile(eye, rho, 555e-9)
    total = float(torch.trapezoid(k * 2 * math.pi * rho, rho))
    assert abs(total - 1) < 0.01, total  # the ring average shifts a little energy outwards
    lam = 555e-9 / 1.4
    assert math.isclose(float(k[0]), math.pi * 1e-6 / (lam * 20e-3) ** 2, rel_tol=1e-9)
    # far out: the ring-averaged Airy envelope 4/(πv³) of the peak
    v = 2 * math.pi / lam * 1e-3 * float(rho[5000]) / 20e-3
    assert math.isclose(float(k[5000]) / float(k[0]), 4 / (math.pi * v**3), rel_tol=0.1)


def test_mean_profile_follows_the_radial_mean_of_real_psfs():
    eye = Eye(1.5e-3, particles=Particles(area_fraction=0.03, seed=11))
    grid = optics.Grid(1024, 3.2e-3)
    out = optics.Grid(201, 201 * 2e-6)
    ap = eye.aperture(grid, dtype=torch.float64)
    power = float((ap.abs() ** 2).sum()) * grid.spacing**2
    ratios = []
    for lam in (500e-9, 600e-9):
        irr = optics.psf(ap, grid, wavelength=lam, out=out, check_sampling="ignore") / power  # 1/m²
        r, mean = radial_profile(irr, out.spacing, bin_width=10e-6, log=False)
        model = mean_profile(eye, r, lam)
        sel = (r > 30e-6) & (r < 190e-6)  # beyond the pupil's Airy core, inside the window
        ratios.append((mean[sel] / model[sel]))
    ratio = torch.cat(ratios)
    # speckle makes single annuli fluctuate; the model must be right to within a factor of 2
    assert float(ratio.median()) > 0.7 and float(ratio.median()) < 1.4, ratio
    assert float(ratio.min()) > 0.4 and float(ratio.max()) < 2.5, ratio


def test_halo_fraction_beyond_decreases_with_radius():
    eye = Eye(2e-3, particles=Particles(area_fraction=0.01, transmission=0.0, phase=0.0, seed=1))
    f = [halo_fraction_beyond(eye, r, 555e-9) for r in (1e-5, 1e-4, 1e-3, 1e-2)]
    assert f == sorted(f, reverse=True) and f[0] < 0.01 * 1.01 and f[-1] < f[0] / 20


def test_mean_profile_in_blocks_of_radii_equals_one_pass(monkeypatch):
    """The halos' sum evaluated a block of radii at a time (small temporaries) is the one-pass sum."""
    from torchglare.spectral import halo

    eye = Eye(2e-3)
    rho = torch.linspace(0.0, 400e-6, 301, dtype=torch.float64).reshape(7, 43)
    monkeypatch.setattr(halo, "_BLOCK", 1 << 40)
    whole = halo.mean_profile(eye, rho, 550e-9)
    monkeypatch.setattr(halo, "_BLOCK", 1)  # one radius per block
    blocks = halo.mean_profile(eye, rho, 550e-9)
    assert blocks.shape == rho.shape
    assert torch.allclose(blocks, whole, rtol=1e-14, atol=0)
