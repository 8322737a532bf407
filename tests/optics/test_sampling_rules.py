"""The sampling rules' one home (optics/sampling.py), and the planner, bank and kernel code that call it."""

from __future__ import annotations

import math

import pytest
import torch

from torchglare import augment, optics, spectral
from torchglare.eye import Eye


@pytest.mark.parametrize("lam, z, width, margin", [(380e-9 / 1.4, 20e-3, 300e-6, 2.2), (700e-9, 17e-3, 1e-3, 1.0)])
def test_fov_spacing_makes_the_field_of_view_margin_times_the_window(lam, z, width, margin):
    dx = optics.fov_spacing(lam, z, width, margin)
    assert lam * z / dx == pytest.approx(margin * width, rel=1e-14)
    # the grid it gives passes the Fourier field-of-view check for a window of half that width
    n = 64
    grid = optics.Grid(n, n * dx)
    out = optics.Grid(33, width / margin)
    optics.check_sampling(method="fresnel", transform="czt", grid=grid, out=out, wavelength_medium=lam, distance=z,
                          refractive_index=1.0, mode="raise")


def test_pupil_grid_size_covers_the_pupil_with_spare_samples():
    for a, dx, margin, spare in [(1e-3, 1e-6, 1.02, 2), (3e-3, 7.3e-6, 1.0, 4), (0.75e-3, 0.4e-6, 1.002, 4)]:
        n = optics.pupil_grid_size(a, dx, margin=margin, spare=spare)
        assert (n - spare) * dx >= 2 * a * margin
        assert n == optics.next_fast_len(n)  # FFT-friendly
        assert n < optics.next_fast_len(math.ceil(2 * a * margin / dx) + spare) + 1


def test_band_limited_supersample_is_the_first_count_beyond_the_band():
    for p, a, lam, f in [(2e-6, 1e-3, 380e-9 / 1.4, 20e-3), (29e-6, 3e-3, 555e-9 / 1.4, 20e-3), (0.5e-6, 1e-3, 5e-7, 0.02)]:
        s = optics.band_limited_supersample(p, a, lam, f)
        band = 2 * a / (lam * f)
        assert s > p * band >= s - 1


def test_bank_and_kernel_sampling_agree_with_the_rules():
    """The bank keeps a copy of the rules (not ours to edit): it must give the same numbers."""
    grid, s = augment.bank_sampling(1.5e-3, 10e-6, 41)
    lam_m = 380e-9 / 1.4
    assert s == optics.band_limited_supersample(10e-6, 1.5e-3, lam_m, 20e-3)
    dx = min(optics.fov_spacing(lam_m, 20e-3, 41 * 10e-6, 2.2), 2 * 1.5e-3 / 64)
    assert grid.size == optics.pupil_grid_size(1.5e-3, dx, margin=1.002)
    eye = Eye(1e-3, particles=None)
    out = optics.Grid(21, 42e-6)
    kgrid, ks = spectral.kernel_sampling(eye, out, 380e-9)
    assert ks == min(16, optics.band_limited_supersample(out.spacing, 1e-3, 380e-9 / 1.4, 20e-3))
    assert kgrid.spacing <= 1e-6 * (1 + 1e-12) and kgrid.width >= 2 * 1e-3 * 1.02


def test_kernel_sampling_says_when_it_caps_the_band_limited_rule():
    import warnings

    from torchglare.errors import SamplingWarning

    eye = Eye(3e-3, particles=None)
    coarse = optics.Grid(21, 21 * 30e-6)  # 30 µm pixels: the rule asks for more than 16² sub-samples
    need = optics.band_limited_supersample(30e-6, 3e-3, 380e-9 / eye.refractive_index, eye.focal_length)
    assert need > 16
    with pytest.warns(SamplingWarning, match=f"need {need}² sub-samples.*capped at max_supersample = 16"):
        _, s = spectral.kernel_sampling(eye, coarse, 380e-9)
    assert s == 16
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert spectral.kernel_sampling(eye, coarse, 380e-9, supersample=need)[1] == need  # asked for: no warning
        assert spectral.kernel_sampling(eye, coarse, 380e-9, max_supersample=need)[1] == need
        spectral.kernel_sampling(eye, optics.Grid(21, 42e-6 * 21 / 21), 380e-9)  # within the cap: silent


def test_rs_kernel_sampling_refuses_a_cap_it_cannot_take():
    from torchglare.errors import ParameterError

    with pytest.raises(ParameterError, match="rs method needs a"):
        spectral.kernel_sampling(Eye(1e-3, particles=None), optics.Grid(21, 42e-6), 555e-9, method="rs",
                                 max_pupil_size=256)


def test_irradiance_kernel_of_a_clear_pupil_holds_the_airy_encircled_energy():
    """Independent reference: the light of an Airy pattern inside radius r is 1 − J0(v)² − J1(v)²,
    v = k a r / f; a square window holds more than its inscribed disk and less than its circumscribed one."""
    from scipy.special import j0, j1

    eye = Eye(1e-3, particles=None)
    out = optics.Grid(21, 42e-6)
    k = spectral.psf_kernel(eye, out, [555e-9], channels="irradiance")
    assert k.kernel.shape == (1, 21, 21) and int(k.kernel.argmax()) == 10 * 21 + 10
    total = float(k.kernel.sum())
    assert total + k.outside == pytest.approx(1.0, abs=1e-12)
    kk = 2 * math.pi * 1.4 / 555e-9

    def inside(r):
        v = kk * 1e-3 * r / 20e-3
        return 1 - j0(v) ** 2 - j1(v) ** 2

    half = 21 * 2e-6 / 2
    assert inside(half) < total < inside(half * math.sqrt(2))
    assert torch.all(k.kernel >= 0)


def test_modules_check_sampling_as_the_functions_do():
    from torchglare.errors import SamplingWarning, UndersampledError

    g, out = optics.Grid(128, 8e-3), optics.Grid(65, 600e-6)  # field of view 329 µm at 360 nm < ±300 µm window
    ap = optics.circular_aperture(g, 3e-3)
    with pytest.raises(UndersampledError, match="field of view") as fn_err:
        optics.psf(ap, g, out, wavelength=360e-9, check_sampling="raise")
    m = optics.PSF(g, out, wavelength=360e-9, check_sampling="raise")
    for _ in range(2):  # every call, not only the first
        with pytest.raises(UndersampledError, match="field of view") as mod_err:
            m(ap)
    assert str(mod_err.value) == str(fn_err.value)
    with pytest.warns(SamplingWarning, match="field of view"):
        optics.Propagation(g, out, wavelength=360e-9, distance=20e-3)(ap)
    # a field whose support is small enough passes, as in the function
    small = optics.circular_aperture(g, 0.3e-3)
    m_fine = optics.Propagation(g, optics.Grid(33, 60e-6), wavelength=360e-9, distance=20e-3, focal_length=20e-3,
                                check_sampling="raise")
    assert not m_fine.grid_sampled  # the whole grid fails the pupil-phase Nyquist test ...
    m_fine(small)  # ... a small pupil on it passes, every call
    m_fine(small)
    with pytest.raises(UndersampledError, match="turns between samples"):
        m_fine(torch.ones(128, 128))  # ... and a field out to the corners does not
    optics.propagate(small, g, optics.Grid(33, 60e-6), wavelength=360e-9, distance=20e-3, focal_length=20e-3,
                     check_sampling="raise")
