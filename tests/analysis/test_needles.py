"""The needle measure on synthetic patterns whose answer is known, and Eq. 20's profile."""

import math

import pytest
import torch

from torchglare.analysis import needle_measure, radial_profile


def _polar(n=301):
    c = torch.arange(n, dtype=torch.float64) - n // 2
    y, x = torch.meshgrid(c, c, indexing="ij")
    return torch.sqrt(x**2 + y**2), torch.atan2(y, x)


def test_rings_have_no_contrast():
    r, _ = _polar()
    rings = 1.5 + torch.cos(r / 2.3) * torch.exp(-r / 80)
    m = needle_measure(rings, 30, 120)
    assert float(m.contrast.max()) < 0.01


def test_random_radial_streaks_are_coherent_and_contrasted():
    g = torch.Generator().manual_seed(0)
    r, t = _polar()
    # 180 random streak amplitudes, smooth in angle: a function of angle only, times a radial fall-off
    k = 180
    amp = torch.rand(k, generator=g, dtype=torch.float64) ** 4
    idx = ((t + math.pi) / (2 * math.pi) * k).floor().long() % k
    streaks = (0.05 + amp[idx]) * r.clamp_min(1) ** -3
    m = needle_measure(streaks, 30, 120)
    assert float(m.mean_coherence) > 0.9
    assert float(m.mean_contrast) > 0.5


def test_width_is_the_arc_length_of_a_streak():
    g = torch.Generator().manual_seed(2)
    r, t = _polar()
    k = 90  # streaks of random amplitude, each 2π/k wide in angle: 2πr/k of arc at radius r
    amp = torch.rand(k, generator=g, dtype=torch.float64)
    streaks = 0.1 + amp[((t + math.pi) / (2 * math.pi) * k).floor().long() % k]
    m = needle_measure(streaks, 30, 120)
    # a random step sequence's autocorrelation is the triangle 1 − |lag|/step: 1/2 at half a step
    assert torch.allclose(m.width, 2 * math.pi * m.radii / k, rtol=0.15)
    rings = 1.5 + torch.cos(r / 2.3)
    assert float(needle_measure(rings + 1e-3 * streaks, 30, 120).mean_width) > 0  # defined for weak texture too


def test_isotropic_speckle_has_low_coherence():
    g = torch.Generator().manual_seed(1)
    n = 301
    field = torch.complex(torch.randn(n, n, generator=g, dtype=torch.float64), torch.randn(n, n, generator=g, dtype=torch.float64))
    # low-pass to a grain of about 1.5 px, then |.|² : fully developed speckle
    f = torch.fft.fftfreq(n, dtype=torch.float64)
    mask = ((f[:, None] ** 2 + f[None, :] ** 2) < 0.3**2).to(torch.complex128)
    speckle = torch.fft.ifft2(torch.fft.fft2(field) * mask).abs() ** 2
    m = needle_measure(speckle, 50, 140)
    assert 0.6 < float(m.mean_contrast) < 1.3  # fully developed speckle: std/mean near 1
    assert float(m.mean_coherence) < 0.3


def test_centre_and_batch():
    r, t = _polar(201)
    pattern = 1 + 0.5 * torch.cos(12 * t)  # 12 radial spokes: contrast 0.5/√2, coherence 1
    shifted = torch.roll(pattern, shifts=(7, -5), dims=(0, 1))
    m = needle_measure(torch.stack([pattern, shifted]), 20, 80, centre=None)
    ms = needle_measure(shifted, 20, 80, centre=(100 + 7, 100 - 5))
    assert float(m.mean_contrast[0]) == pytest.approx(0.5 / math.sqrt(2), rel=0.02)
    assert float(ms.mean_contrast) == pytest.approx(0.5 / math.sqrt(2), rel=0.02)
    assert float(ms.mean_coherence) > 0.99
    assert float(m.mean_contrast[1]) < 0.45  # off-centre spokes measured about the wrong centre


def test_bad_annulus_is_refused():
    img = torch.ones(64, 64)
    with pytest.raises(ValueError, match="r_max"):
        needle_measure(img, 10, 40)
    with pytest.raises(ValueError, match="r_min < r_max"):
        needle_measure(img, 20, 10)
    with pytest.raises(ValueError, match="ratio"):
        needle_measure(img, 5, 20, ratio=1.0)


def test_radial_profile_relative_and_centre():
    r, _ = _polar(101)
    img = 10.0 ** (-r / 10)  # one decade per 10 px
    radii, prof = radial_profile(img, 1.0, relative=True, full_circles=True)
    assert float(prof.max()) == 0.0
    assert float(radii.max()) <= 50.5
    assert float(prof[radii == 30]) == pytest.approx(-3.0, abs=0.02)
    moved = torch.roll(img, shifts=(10, 0), dims=(0, 1))
    radii2, prof2 = radial_profile(moved, 1.0, centre=(60, 50), relative=True, full_circles=True)
    assert float(prof2[radii2 == 20]) == pytest.approx(-2.0, abs=0.02)


def test_plots_are_written(tmp_path):
    pytest.importorskip("matplotlib")
    from torchglare.analysis import plot_needles, plot_radial_profile

    r, t = _polar(121)
    img = (1 + 0.5 * torch.cos(12 * t)) * 10.0 ** (-r / 20)
    p1 = plot_needles(img, 10, 50, tmp_path / "needles.png")
    p2 = plot_radial_profile({"spokes": img, "rings": 10.0 ** (-r / 20)}, tmp_path / "profile.png")
    for p in (p1, p2):
        assert p.exists() and p.stat().st_size > 5000 and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
