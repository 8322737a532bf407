"""Particles drawn group by group into one log buffer (``add_disk_logs``, one ``exp``) equal the product
of each group's own ``draw_disks`` mask, as the particle mask was formed before."""

import torch

from torchglare import optics
from torchglare.eye import particles as pmod
from torchglare.optics.aperture import add_disk_logs, draw_disks


def _particles(monkeypatch, seed: int, count: int, stencil: int):
    """A 256² grid, ``count`` random disks, and groups of at most ``stencil`` pixels (many groups)."""
    gen = torch.Generator().manual_seed(seed)
    centres = (torch.rand(count, 2, generator=gen, dtype=torch.float64) - 0.5) * 2.0e-3
    radii = 5e-6 + 40e-6 * torch.rand(count, generator=gen, dtype=torch.float64)
    monkeypatch.setattr(pmod, "_MAX_STENCIL_ELEMENTS", stencil)
    return optics.Grid(256, 2.2e-3), centres, radii, pmod.ParticleSet(centres, radii)


def test_groups_into_one_buffer_equal_the_product_of_masks(monkeypatch):
    g, centres, radii, ps = _particles(monkeypatch, 3, 300, 2000)
    groups = pmod._chunks(g, ps)
    assert len(groups) > 5
    for tau in (0.0, 0.3):
        want = torch.ones(256, 256, dtype=torch.float64)
        for c in groups:
            want *= draw_disks(g, c.centres, c.radii, tau, dtype=torch.float64)
        got = pmod._real_mask(g, ps, tau)
        assert got.shape == (256, 256) and got.dtype == torch.float64
        assert float((got - want).abs().max()) < 1e-12
        assert float(got.min()) < 0.5 if tau == 0.0 else float(got.min()) >= 0.0  # particles are drawn
    empty = torch.zeros(256 * 256, dtype=torch.float64)
    assert add_disk_logs(empty, g, centres[:0], radii[:0]) is empty and not empty.any()


def test_layered_mask_one_buffer_per_layer_equals_per_group_factors(monkeypatch):
    """Layers drawn into one buffer (one exp per layer) = the product of ``1 − w·(1 − m)`` per group."""
    g, _, _, ps = _particles(monkeypatch, 5, 200, 3000)
    layers = pmod._layers(g, ps)
    assert len(layers) > 1 and any(len(pmod._chunks(g, layer)) > 1 for layer in layers)
    for w in (2.0, 1 - complex(0.6, 0.5)):  # transmission −1 (phase π) and a complex one
        want = torch.ones(256, 256, dtype=torch.complex128 if isinstance(w, complex) else torch.float64)
        for layer in layers:
            for c in pmod._chunks(g, layer):
                want *= 1 - w * (1 - draw_disks(g, c.centres, c.radii, 0.0, dtype=torch.float64))
        got = pmod._layered_mask(g, ps, w)
        assert got.dtype == want.dtype and float((got - want).abs().max()) < 1e-12
        assert float((got - 1).abs().max()) > 0.5  # particles are drawn


def test_groups_hold_disks_of_similar_size_within_the_stencil_bound(monkeypatch):
    """Each particle in exactly one group; a group's stencils (its largest disk's) are at most twice its
    smallest disk's own, and hold at most ``_MAX_STENCIL_ELEMENTS`` pixels (unless one disk alone needs more)."""
    g, _, radii, ps = _particles(monkeypatch, 7, 400, 4000)
    groups = pmod._chunks(g, ps)
    side = lambda r: 2 * (int(torch.ceil(r / g.spacing)) + 1) + 1  # noqa: E731
    seen = torch.cat([c.radii for c in groups])
    assert torch.equal(seen.sort().values, radii.sort().values)
    for c in groups:
        big, small = side(c.radii.max()), side(c.radii.min())
        assert big**2 <= 2 * small**2
        assert len(c) == 1 or len(c) * big**2 <= 4000
    total = sum(len(c) * side(c.radii.max()) ** 2 for c in groups)
    one_size = len(radii) * side(radii.max()) ** 2  # every stencil as large as the largest disk's
    assert total < 0.6 * one_size
