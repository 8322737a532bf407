"""Parseval: the power on a window that holds the pattern is the power through the pupil."""

import math

import pytest
import torch

from torchglare import optics


@pytest.mark.parametrize("method", ["rs", "ochoa", "fresnel"])
def test_power_on_window_matches_power_through_pupil(method):
    a, lam = 0.5e-3, 550e-9
    spacing = 2e-6  # the intensity's Nyquist spacing is λz/(4a) = 3.9 µm
    out = optics.Grid(321, 321 * spacing)  # ±320 µm: encircled energy of the Airy pattern > 99.5 %
    grid = optics.Grid(601, 601 * spacing)
    ap = optics.circular_aperture(grid, a, dtype=torch.float64)
    I = optics.psf(ap, grid, wavelength=lam, out=out, method=method)
    power_in = float((ap**2).sum()) * grid.spacing**2
    power_out = float(I.sum()) * out.spacing**2
    # the square window misses the Airy tail beyond ±320 µm (≈ 2/(πv), v = 2πaρ/λz at ρ = 320 µm)
    v = 2 * math.pi * a * 320e-6 / (lam / 1.4 * 20e-3)
    assert abs(power_out / power_in - 1) < 0.01, (power_out / power_in, 2 / (math.pi * v))
    assert power_out <= power_in * (1 + 1e-6)


def test_supersampled_pixels_conserve_power_of_an_undersampled_pattern():
    """Point samples of a pattern finer than the pixels misestimate the power; pixel means do not."""
    a, lam = 1e-3, 550e-9
    grid = optics.Grid(512, 2.1e-3)
    out = optics.Grid(41, 41 * 8e-6)  # 8 µm pixels, the Airy core is 4.8 µm in radius
    ap = optics.circular_aperture(grid, a, dtype=torch.float64)
    power_in = float((ap**2).sum()) * grid.spacing**2
    fine = optics.psf(ap, grid, wavelength=lam, out=optics.Grid(41 * 16, out.width), method="fresnel")
    binned = optics.psf(ap, grid, wavelength=lam, out=out, method="fresnel", supersample=16)
    point = optics.psf(ap, grid, wavelength=lam, out=out, method="fresnel")
    assert binned.shape == (41, 41)
    frac = lambda I, g: float(I.sum()) * g.spacing**2 / power_in  # noqa: E731
    # the same sub-sampling density, shifted by half a sub-sample: both are Riemann sums of the power
    assert abs(frac(binned, out) - frac(fine, optics.Grid(41 * 16, out.width))) < 1e-5
    assert abs(frac(binned, out) - 1) < 0.02
    assert abs(frac(point, out) - 1) > 0.1  # the centre sample alone overweights the core


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.complex64])
def test_retinal_power_is_the_parseval_sum_and_leaves_its_input(dtype):
    """The sums in blocks of rows against the whole-plane formula written out here (Σ|P|²(z/r_n)⁴(1 +
    1/(k r_n)²)Δx² for Ochoa, Σ|P|²Δx² for RS and Fresnel), for a batch of pupils and several wavelengths
    over more rows than one block; the aperture itself is not changed (a float64 one was once squared in place)."""
    from torchglare.optics.power import _ROWS

    n = 2 * _ROWS + 37
    g = optics.Grid(n, 3.3e-3)
    x, y = g.meshgrid()
    ap = (x**2 + y**2 <= (1.5e-3) ** 2).to(torch.float64)
    ap = torch.stack([ap, 0.5 * ap * torch.cos(x / 1e-4)])
    if dtype.is_complex:
        ap = ap * torch.exp(1j * x / 3e-4)
    ap = ap.to(dtype)
    before = ap.clone()
    lam = torch.tensor([400e-9, 550e-9, 700e-9], dtype=torch.float64)
    z, nr = 20e-3, 1.4
    p2 = ap.abs().double() ** 2
    rn2 = x**2 + y**2 + z * z
    k2 = (2 * math.pi / (lam / nr)) ** 2
    want = (p2 * (z * z / rn2) ** 2 * (1 + 1 / (k2[:, None, None, None] * rn2))).sum((-2, -1)) * g.spacing**2
    got = optics.retinal_power(ap, g, wavelength=lam, distance=z, refractive_index=nr, method="ochoa")
    assert got.shape == (3, 2) and torch.allclose(got, want, rtol=1e-12, atol=0)
    plain = optics.retinal_power(ap, g, wavelength=lam, distance=z, refractive_index=nr, method="rs")
    assert torch.allclose(plain, (p2.sum((-2, -1)) * g.spacing**2).expand(3, 2), rtol=1e-12, atol=0)
    assert torch.equal(ap, before)
