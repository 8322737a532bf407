import math

import numpy as np
import pytest
import scipy.integrate
import scipy.stats
import torch

from torchglare.eye import Particles, ParticleSet, particle_mask, sample_particles
from torchglare.eye.particles import _layered_mask, _layers, _real_mask
from torchglare.optics import Grid

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
UNIFORM = dict(size="uniform", min_radius=2e-6, max_radius=5e-6)


# --- the spec -------------------------------------------------------------------------------------
class TestSpec:
    def test_default_is_area_fraction(self):
        p = Particles()
        assert p.area_fraction == 0.03 and p.number_density is None
        assert p.projected_area_fraction == 0.03
        assert math.isclose(p.density * p.mean_area, 0.03, rel_tol=1e-12)

    def test_number_density_and_area_fraction_agree(self):
        a = Particles(area_fraction=0.02, **UNIFORM)
        b = Particles(number_density=a.density, **UNIFORM)
        assert math.isclose(b.projected_area_fraction, 0.02, rel_tol=1e-12)
        assert torch.equal(a.sample().radii, b.sample().radii)

    @pytest.mark.parametrize("n", [1, 2, 4])
    def test_lognormal_moments_against_quadrature(self, n):
        p = Particles(median_radius=1.7e-6, sigma=0.6, min_radius=0.6e-6, max_radius=4e-6)
        dist = scipy.stats.lognorm(s=0.6, scale=1.7e-6)
        norm = dist.cdf(4e-6) - dist.cdf(0.6e-6)
        ref = scipy.integrate.quad(lambda r: r**n * dist.pdf(r), 0.6e-6, 4e-6, epsabs=0, epsrel=1e-12)[0] / norm
        assert p.radius_moment(n) == pytest.approx(ref, rel=1e-9)

    def test_uniform_moments(self):
        p = Particles(**UNIFORM)
        assert p.radius_moment(2) == pytest.approx((4 + 10 + 25) / 3 * 1e-12, rel=1e-12)
        assert Particles(size="uniform", min_radius=3e-6, max_radius=3e-6).radius_moment(4) == pytest.approx(81e-24)

    def test_with_expected_count(self):
        p = Particles.with_expected_count(500, 1.5e-3, seed=4)
        assert p.expected_count(1.5e-3) == pytest.approx(500)
        assert p.seed == 4

    def test_hashable_and_dict_round_trip(self):
        p = Particles(number_density=3e8, size="uniform", transmission=0.4, phase=0.3, seed=9)
        assert hash(p) == hash(Particles.from_dict(p.to_dict()))
        assert Particles.from_dict(p.to_dict()) == p
        assert "median_radius" not in p.to_dict()  # irrelevant for uniform sizes

    @pytest.mark.parametrize(
        "kwargs, name",
        [
            (dict(area_fraction=-0.1), "area_fraction"),
            (dict(area_fraction=1.0), "area_fraction"),
            (dict(number_density=-1.0), "number_density"),
            (dict(number_density=math.inf), "number_density"),
            (dict(area_fraction=0.1, number_density=1e8), "number_density"),
            (dict(size="gaussian"), "size"),
            (dict(min_radius=0.0), "min_radius"),
            (dict(max_radius=-1e-6), "max_radius"),
            (dict(min_radius=6e-6, max_radius=5e-6), "min_radius"),
            (dict(max_radius=5e-3), "max_radius"),
            (dict(sigma=0.0), "sigma"),
            (dict(median_radius=math.nan), "median_radius"),
            (dict(transmission=1.5), "transmission"),
            (dict(transmission=-0.1), "transmission"),
            (dict(phase=math.inf), "phase"),
            (dict(seed=-1), "seed"),
            (dict(seed=1.5), "seed"),
        ],
    )
    def test_bad_parameters_raise_naming_them(self, kwargs, name):
        with pytest.raises(ValueError, match=name):
            Particles(**kwargs)


# --- sampling -------------------------------------------------------------------------------------
class TestSampling:
    def test_same_seed_identical_list(self):
        a, b = sample_particles(Particles(seed=5)), sample_particles(Particles(seed=5))
        assert a.centres.dtype == a.radii.dtype == torch.float64 and a.centres.device.type == "cpu"
        assert torch.equal(a.centres, b.centres) and torch.equal(a.radii, b.radii)

    def test_different_seeds_differ(self):
        a, b = sample_particles(Particles(seed=1)), sample_particles(Particles(seed=2))
        n = min(len(a), len(b))
        assert not torch.equal(a.centres[:n], b.centres[:n])

    def test_global_rng_state_untouched(self):
        t0, n0 = torch.get_rng_state(), np.random.get_state()
        sample_particles(Particles(seed=3))
        n1 = np.random.get_state()
        assert torch.equal(t0, torch.get_rng_state())
        assert n0[0] == n1[0] and np.array_equal(n0[1], n1[1]) and n0[2:] == n1[2:]

    def test_inside_generation_square_and_radius_bounds(self):
        p = Particles(seed=0)
        s = p.sample()
        half = p.generation_half_width
        assert bool((s.centres.abs() <= half).all())
        assert bool((s.radii >= p.min_radius).all() and (s.radii <= p.max_radius).all())

    def test_denser_spec_contains_sparser(self):
        sparse = sample_particles(Particles(area_fraction=0.002, seed=7))
        dense = sample_particles(Particles(area_fraction=0.005, seed=7))
        assert len(sparse) < len(dense)
        assert torch.equal(dense.centres[: len(sparse)], sparse.centres)
        assert torch.equal(dense.radii[: len(sparse)], sparse.radii)

    @pytest.mark.parametrize("seed", [0, 1, 2])
    def test_count_and_projected_area_match_density(self, seed):
        # Compound Poisson process over the square S = (2R)²: the count K ~ Poisson(ρS), so
        # |K − ρS| <= 4·sqrt(ρS); the realised projected area fraction Σπr²/S has mean φ and
        # variance ρ·E[(πr²)²]/S = ρ·π²·E[r⁴]/S, so |φ̂ − φ| <= 4·sqrt(ρ·π²·E[r⁴]/S).
        p = Particles(area_fraction=0.01, seed=seed)
        s = p.sample()
        area = (2 * p.generation_half_width) ** 2
        lam = p.density * area
        assert abs(len(s) - lam) <= 4 * math.sqrt(lam)
        phi_hat = float((math.pi * s.radii**2).sum()) / area
        sigma = math.sqrt(p.density * math.pi**2 * p.radius_moment(4) / area)
        assert abs(phi_hat - 0.01) <= 4 * sigma
        assert sigma < 1e-3 * 0.01 * 50  # the test is sharp: a 2 % error in φ would fail it

    def test_positions_uniform(self):
        p = Particles(seed=11)
        s = p.sample()
        half = p.generation_half_width
        for axis in range(2):
            res = scipy.stats.kstest(s.centres[:, axis].numpy(), scipy.stats.uniform(loc=-half, scale=2 * half).cdf)
            assert res.pvalue > 1e-3

    def test_lognormal_sizes_ks(self):
        p = Particles(area_fraction=0.01, seed=2)
        r = p.sample().radii.numpy()
        mu, s = math.log(p.median_radius), p.sigma
        a, b = (math.log(p.min_radius) - mu) / s, (math.log(p.max_radius) - mu) / s
        res = scipy.stats.kstest(np.log(r), scipy.stats.truncnorm(a, b, loc=mu, scale=s).cdf)
        assert res.pvalue > 1e-3
        # and the statistic would see a wrong median (2.2 µm instead of 2 µm)
        mu_bad = math.log(2.2e-6)
        bad = scipy.stats.truncnorm((math.log(p.min_radius) - mu_bad) / s, (math.log(p.max_radius) - mu_bad) / s, loc=mu_bad, scale=s)
        assert scipy.stats.kstest(np.log(r), bad.cdf).pvalue < 1e-6

    def test_uniform_sizes_ks(self):
        r = Particles(area_fraction=0.01, seed=4, **UNIFORM).sample().radii.numpy()
        assert scipy.stats.kstest(r, scipy.stats.uniform(loc=2e-6, scale=3e-6).cdf).pvalue > 1e-3

    def test_radii_rounded_to_picometres(self):
        r = Particles(seed=1).sample().radii
        q = r / 1e-12
        assert torch.allclose(q, torch.round(q), rtol=0, atol=1e-3)

    def test_zero_density_gives_no_particles(self):
        assert len(Particles(area_fraction=0.0).sample()) == 0


# --- masks ----------------------------------------------------------------------------------------
def _grid():
    return Grid(256, 0.256e-3)  # 1 µm pixels


class TestMask:
    def test_same_seed_bitwise_identical_mask(self):
        g = _grid()
        a = particle_mask(g, Particles(seed=3, area_fraction=0.05))
        b = particle_mask(g, Particles(seed=3, area_fraction=0.05))
        assert torch.equal(a, b)
        c = particle_mask(g, Particles(seed=4, area_fraction=0.05))
        assert not torch.equal(a, c)

    @pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
    def test_dtype_and_range(self, dtype):
        m = particle_mask(_grid(), Particles(seed=3, area_fraction=0.05, transmission=0.0, phase=0.0), dtype=dtype)
        assert m.dtype == dtype and m.shape == (256, 256)
        # opaque particles: fully covered pixels transmit exactly nothing
        assert float(m.min()) >= 0 and float(m.max()) <= 1 and float(m.min()) == 0.0

    def test_single_particle_blocks_its_area(self):
        g = _grid()
        r = 3.3e-6
        ps = ParticleSet(torch.tensor([[1.23e-6, -2.71e-6]], dtype=torch.float64), torch.tensor([r], dtype=torch.float64))
        for tau in (0.0, 0.3):
            m = particle_mask(g, ps, transmission=tau, dtype=torch.float64)
            assert float((1 - m).sum()) * g.spacing**2 == pytest.approx((1 - tau) * math.pi * r**2, rel=1e-9)

    def test_single_phase_particle_blocks_its_area(self):
        g = _grid()
        r = 3.3e-6
        ps = ParticleSet(torch.tensor([[1.23e-6, -2.71e-6]], dtype=torch.float64), torch.tensor([r], dtype=torch.float64))
        tau, phase = 0.7, 2.0
        m = particle_mask(g, ps, transmission=tau, phase=phase, dtype=torch.float64)
        assert m.dtype == torch.complex128
        t = tau * complex(math.cos(phase), math.sin(phase))
        got = complex((1 - m).sum()) * g.spacing**2
        assert abs(got - (1 - t) * math.pi * r**2) <= 1e-9 * math.pi * r**2
        assert particle_mask(g, ps, transmission=tau, phase=phase).dtype == torch.complex64

    @pytest.mark.parametrize("seed, tau", [(0, 0.0), (1, 0.0), (2, 0.5), (3, 0.5)])
    def test_mean_transmission_matches_density(self, seed, tau):
        # Poisson (Boolean) model: E[mask] = exp(−φ·(1 − τ)) (Campbell's theorem). The mean over a
        # window of area S has variance ≈ μ²·ρ·(1 − τ)²·E[(πr²)²]/S · exp(φ(1 − τ)²) at most
        # (set covariance of the disks), hence the 4σ tolerance below.
        phi = 0.05
        p = Particles(area_fraction=phi, transmission=tau, phase=0.0, seed=seed, **UNIFORM)
        g = Grid(512, 0.512e-3)
        m = particle_mask(g, p, dtype=torch.float64)
        mu = math.exp(-phi * (1 - tau))
        area = g.width**2
        sigma = mu * (1 - tau) * math.sqrt(p.density * math.pi**2 * p.radius_moment(4) / area * math.exp(phi * (1 - tau) ** 2))
        assert abs(float(m.mean()) - mu) <= 4 * sigma
        if tau:  # an intensity (τ²) reading of the transmission would be far off
            assert abs(math.exp(-phi * (1 - tau**2)) - mu) > 7 * sigma

    def test_complex_layers_equal_real_product(self):
        # Dense, heavily overlapping particles: the layered complex path with a real w = 1 − τ must
        # reproduce draw_disks' own compounding; it would not if two particles of one layer shared a pixel.
        g = Grid(128, 0.256e-3)
        ps = Particles(area_fraction=0.4, seed=1, size="uniform", min_radius=1e-6, max_radius=6e-6).sample().inside_grid(g)
        layers = _layers(g, ps)
        assert len(layers) > 4 and sum(len(l) for l in layers) == len(ps)
        real = _real_mask(g, ps, 0.35)
        cplx = _layered_mask(g, ps, complex(0.65, 0.0))
        assert torch.allclose(cplx.real, real, rtol=0, atol=1e-12) and float(cplx.imag.abs().max()) == 0.0
        assert torch.allclose(_layered_mask(g, ps, 0.65), real, rtol=0, atol=1e-12)  # the real path of the same layers

    def test_phase_pi_is_a_real_signed_mask(self):
        # transparent phase-π particles (the default): a real mask, −1 on isolated particles, 1 − 2·(overlap) compounded
        g = Grid(128, 0.256e-3)
        p = Particles(area_fraction=0.4, seed=1, size="uniform", min_radius=1e-6, max_radius=6e-6, transmission=1.0, phase=math.pi)
        m = particle_mask(g, p, dtype=torch.float64)
        ps = p.sample().inside_grid(g)
        prod = torch.ones(g.size, g.size, dtype=torch.complex128)
        from torchglare.optics import draw_disks

        for layer in _layers(g, ps):
            prod *= 1 - 2 * (1 - draw_disks(g, layer.centres, layer.radii, 0.0, dtype=torch.float64))
        assert m.dtype == torch.float64 and not p.is_complex
        assert float(m.min()) < -0.99 and float(m.max()) <= 1.0 + 1e-12
        assert torch.allclose(m, prod.real, rtol=0, atol=1e-12)

    def test_pupil_radius_only_drops_hidden_particles(self):
        g = Grid(512, 2.1e-3)
        p = Particles(area_fraction=0.05, seed=2)
        from torchglare.optics import circular_aperture

        pupil = circular_aperture(g, 1e-3, dtype=torch.float64)
        full = particle_mask(g, p, dtype=torch.float64) * pupil
        clipped = particle_mask(g, p, pupil_radius=1e-3, dtype=torch.float64) * pupil
        assert torch.allclose(full, clipped, rtol=0, atol=1e-15)

    def test_same_physical_particles_on_grids_of_different_size(self):
        # The particles live in metres: on a 3x finer grid of the same width, 3x3 block averages
        # reproduce the coarse mask, and the blocked area agrees.
        p = Particles(area_fraction=0.02, seed=6, size="uniform", min_radius=2.5e-6, max_radius=5e-6)
        coarse_g, fine_g = Grid(100, 0.3e-3), Grid(300, 0.3e-3)  # 3 µm and 1 µm pixels, aligned centres
        coarse = particle_mask(coarse_g, p, dtype=torch.float64)
        fine = particle_mask(fine_g, p, dtype=torch.float64)
        # coarse pixel i (centre (i − 50)·3 µm) spans fine pixels 3i−1 … 3i+1
        blocked = torch.nn.functional.avg_pool2d(fine[None, None, 2:296, 2:296], 3)[0, 0]
        ref = coarse[1:99, 1:99]
        assert blocked.shape == ref.shape
        area_c = float((1 - ref).sum()) * coarse_g.spacing**2
        area_f = float((1 - blocked).sum()) * coarse_g.spacing**2
        assert area_f == pytest.approx(area_c, rel=2e-3)
        assert float((blocked - ref).abs().mean()) < 2e-3
        # a different seed would not agree
        other = particle_mask(coarse_g, Particles(area_fraction=0.02, seed=7, size="uniform", min_radius=2.5e-6, max_radius=5e-6), dtype=torch.float64)
        assert float((blocked - other[1:99, 1:99]).abs().mean()) > 10 * float((blocked - ref).abs().mean())

    @pytest.mark.parametrize("device", DEVICES)
    def test_devices_agree(self, device):
        g = _grid()
        p = Particles(area_fraction=0.05, seed=8, transmission=0.2)
        ref = particle_mask(g, p, dtype=torch.float64)
        got = particle_mask(g, p, dtype=torch.float64, device=device)
        assert got.device.type == device
        assert torch.allclose(got.cpu(), ref, rtol=0, atol=1e-12)

    def test_bad_arguments(self):
        g = _grid()
        with pytest.raises(ValueError, match="transmission"):
            particle_mask(g, Particles(), transmission=2.0)
        with pytest.raises(ValueError, match="particles"):
            particle_mask(g, [1, 2, 3])
        with pytest.raises(ValueError, match="dtype"):
            particle_mask(g, Particles(), dtype=torch.int32)


@pytest.mark.parametrize("tau, phase", [(1.0, math.pi), (0.5, 1.0), (0.0, 2.0)])
def test_layered_mask_is_the_product_of_every_particles_factor(tau, phase):
    """The layers multiply only the pixels their disks cover: against the plain product over the particles
    of 1 − (1 − t)·c_k, each c_k drawn on the whole plane by draw_disks, for overlapping particles."""
    from torchglare.optics import draw_disks

    g = Grid(96, 0.096e-3)  # 1 µm pixels
    gen = torch.Generator().manual_seed(7)
    centres = (torch.rand(60, 2, generator=gen, dtype=torch.float64) - 0.5) * 60e-6
    radii = 2e-6 + 4e-6 * torch.rand(60, generator=gen, dtype=torch.float64)
    ps = ParticleSet(centres, radii)
    assert len(_layers(g, ps)) > 3  # the particles overlap: several layers
    t = tau * complex(math.cos(phase), math.sin(phase))
    want = torch.ones(96, 96, dtype=torch.complex128)
    for c, r in zip(centres, radii):
        cov = 1 - draw_disks(g, c[None], r[None], 0.0, dtype=torch.float64)  # its coverage of each pixel
        want *= 1 - (1 - t) * cov
    w = 1 - t if abs(t.imag) > 1e-12 else 1 - t.real
    got = _layered_mask(g, ps, w)
    assert torch.allclose(got.to(torch.complex128), want, rtol=0, atol=1e-12)
