"""The fovea depiction: physical ring means, the foveal kernel's needles, and the continued texture."""

import math

import pytest
import torch

from torchglare import optics, spectral
from torchglare.analysis import needle_measure
from torchglare.eye import Eye
from torchglare.spectral.depiction import continue_texture, depict_psf, foveal_pitch, needle_texture, ring_means

EYE = Eye(1e-3)
GRID = optics.Grid(1024, 2.2e-3)
WL = spectral.wavelength_samples(400e-9, 700e-9, 5e-9)


def _psf(m, pitch):
    return spectral.spectral_psf(EYE, GRID, out=optics.Grid(m, m * pitch), wavelengths=WL, supersample=2,
                                 check_sampling="ignore", progress=False)


@pytest.fixture(scope="module")
def kernels():
    p_f = foveal_pitch()
    return {"fovea": _psf(61, p_f), "fovea_big": _psf(121, p_f), "display": _psf(61, 8e-6)}


def test_foveal_pitch_is_half_an_arcminute():
    assert foveal_pitch() == pytest.approx(20e-3 / 1.4 * math.tan(math.radians(0.5 / 60)))
    assert 2.0e-6 < foveal_pitch() < 2.2e-6


def test_ring_means_and_texture():
    g = torch.Generator().manual_seed(0)
    k = torch.rand(2, 31, 31, generator=g, dtype=torch.float64)
    t = needle_texture(k)
    assert torch.allclose(ring_means(t), torch.ones_like(t))
    assert torch.allclose(ring_means(k) * t, k)


def test_depiction_keeps_the_physical_ring_means_and_shows_needles(kernels):
    phys, fov = kernels["display"], kernels["fovea"]
    dep = depict_psf(phys, fov)
    for a, b in ((dep.kernels, phys.kernels), (dep.luminance, phys.luminance)):
        assert torch.allclose(ring_means(a.double()), ring_means(b.double()), rtol=1e-6, atol=0)
        assert torch.allclose(a.double().sum((-2, -1)), b.double().sum((-2, -1)), rtol=1e-6)
    assert torch.equal(dep.outside, phys.outside)
    m_phys = needle_measure(phys.luminance[0].double(), 8, 27)
    m_dep = needle_measure(dep.luminance[0].double(), 8, 27)
    # 8 µm pixels average the 1 mm pupil's 4 µm needles; the foveal texture keeps them
    assert float(m_dep.mean_contrast) > max(0.25, 1.5 * float(m_phys.mean_contrast))
    assert float(m_dep.mean_coherence) > 0.6
    assert dep.info["depiction"]["magnification"] == pytest.approx(8e-6 / foveal_pitch())


def test_continued_texture_carries_the_needles_statistics(kernels):
    small, big = kernels["fovea"], kernels["fovea_big"]
    t_small = needle_texture(small.luminance.double())
    t_big = needle_texture(big.luminance.double())
    cont = continue_texture(t_small, 121)
    # inside the copied radius the continuation is the texture itself
    lo = 60 - 30
    inner = (torch.arange(61) - 30).double()
    r = torch.sqrt(inner[:, None] ** 2 + inner[None, :] ** 2)
    assert torch.allclose(cont[0, lo:lo + 61, lo:lo + 61][r <= 26], t_small[0][r <= 26], rtol=1e-6)
    # beyond it, needle contrast within 30 % of the texture computed on the larger window
    got = needle_measure(cont[0], 32, 58)
    ref = needle_measure(t_big[0], 32, 58)
    assert float(got.mean_contrast) == pytest.approx(float(ref.mean_contrast), rel=0.3)
    assert float(got.mean_coherence) > 0.6
    # and as wide across as computed needles: a copy stretched around the ring (the angle kept, not the
    # arc length) was 2-6× wider at these radii while its contrast and coherence still passed
    assert float(got.mean_width) == pytest.approx(float(ref.mean_width), rel=0.3)
    assert torch.allclose(ring_means(cont), torch.ones_like(cont))
