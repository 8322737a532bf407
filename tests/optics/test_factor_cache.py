"""The functional psf's pupil-factor cache: same numbers as without it and as the PSF module, bounded, keyed right."""

import copy
import pickle

import pytest
import torch

from torchglare import optics
from torchglare.errors import ParameterError
from torchglare.optics import PupilFactorCache
from torchglare.optics.sweep import PSFSweep

G = optics.Grid(128, 2.4e-3)
OUT = optics.Grid(17, 17e-6)


def _ap(radius=1e-3):
    return optics.circular_aperture(G, radius, dtype=torch.float64)


@pytest.mark.parametrize("method", ["ochoa", "fresnel"])
def test_cached_psf_equals_uncached_and_the_module(method):
    cache = PupilFactorCache()
    ap = _ap()
    lam = torch.tensor([450e-9, 600e-9], dtype=torch.float64)
    ref = optics.psf(ap, G, OUT, wavelength=lam, method=method, factor_cache=False)
    first = optics.psf(ap, G, OUT, wavelength=lam, method=method, factor_cache=cache)
    second = optics.psf(ap, G, OUT, wavelength=lam, method=method, factor_cache=cache)
    module = optics.PSF(G, OUT, wavelength=lam, method=method, dtype=torch.complex128)(ap)
    assert cache.hits >= 2 and len(cache) >= 2  # factor and DFT memo found on the second call
    torch.testing.assert_close(first, ref, rtol=1e-12, atol=0)
    torch.testing.assert_close(second, ref, rtol=1e-12, atol=0)
    torch.testing.assert_close(module, ref, rtol=1e-9, atol=1e-12 * float(ref.max()))


def test_keys_separate_wavelength_distance_dtype_and_index():
    cache = PupilFactorCache()
    ap = _ap()
    a = optics.psf(ap, G, OUT, wavelength=500e-9, factor_cache=cache)
    b = optics.psf(ap, G, OUT, wavelength=550e-9, factor_cache=cache)  # a new key, not a's factor
    c = optics.psf(ap, G, OUT, wavelength=500e-9, refractive_index=1.33, factor_cache=cache)
    d = optics.psf(ap.float(), G, OUT, wavelength=500e-9, factor_cache=cache)
    assert cache.hits == 0 and cache.misses == 8
    for got, kw in ((b, dict(wavelength=550e-9)), (c, dict(wavelength=500e-9, refractive_index=1.33))):
        torch.testing.assert_close(got, optics.psf(ap, G, OUT, factor_cache=False, **kw), rtol=1e-12, atol=0)
    assert d.dtype == torch.float32 and not torch.equal(a, b)
    assert {k[0] for k, _ in cache.entries()} == {"factor", "dft", "crop"}


def test_in_place_change_of_the_aperture_is_seen():
    cache = PupilFactorCache()
    ap = _ap(1e-3)
    optics.psf(ap, G, OUT, wavelength=500e-9, factor_cache=cache)
    ap.mul_(optics.circular_aperture(G, 0.5e-3, dtype=torch.float64))  # smaller support, same tensor
    got = optics.psf(ap, G, OUT, wavelength=500e-9, factor_cache=cache)
    ref = optics.psf(ap.clone(), G, OUT, wavelength=500e-9, factor_cache=False)
    torch.testing.assert_close(got, ref, rtol=1e-12, atol=0)


def test_bounds_hold_and_large_entries_are_not_kept():
    one = 128 * 128 * 16  # a complex128 factor of the full grid
    cache = PupilFactorCache(max_bytes=3 * one, max_entries=100)
    ap = torch.ones(128, 128, dtype=torch.float64)  # fills the grid: no crop
    for lam in (450e-9, 500e-9, 550e-9, 600e-9, 650e-9):
        optics.psf(ap, G, OUT, wavelength=lam, factor_cache=cache, check_sampling="ignore")
        assert cache.nbytes <= cache.max_bytes
    assert sum(1 for k, _ in cache.entries() if k[0] == "factor") <= 3
    # the oldest went first: the last wavelength is still there
    assert any(k[0] == "factor" and k[4] == (float(650e-9).hex(),) for k, _ in cache.entries())
    tiny = PupilFactorCache(max_bytes=1000)
    optics.psf(ap, G, OUT, wavelength=500e-9, factor_cache=tiny, check_sampling="ignore")
    assert tiny.nbytes <= 1000
    few = PupilFactorCache(max_entries=2)
    optics.psf(ap, G, OUT, wavelength=500e-9, factor_cache=few, check_sampling="ignore")
    assert len(few) <= 2


def test_clear_pickle_copy_and_bad_arguments():
    cache = PupilFactorCache(max_bytes=2**24)
    optics.psf(_ap(), G, OUT, wavelength=500e-9, factor_cache=cache)
    assert len(cache) and "entries" in repr(cache)
    for twin in (pickle.loads(pickle.dumps(cache)), copy.deepcopy(cache)):
        assert len(twin) == 0 and twin.max_bytes == 2**24
    cache.clear()
    assert len(cache) == 0 and cache.nbytes == 0
    with pytest.raises(ParameterError, match="factor_cache"):
        optics.psf(_ap(), G, OUT, wavelength=500e-9, factor_cache="yes")
    with pytest.raises(ParameterError, match="max_bytes"):
        PupilFactorCache(max_bytes=-1)


def test_default_is_the_shared_bounded_cache():
    optics.pupil_factors.clear()
    optics.psf(_ap(), G, OUT, wavelength=510e-9)
    assert optics.pupil_factors.misses >= 1 and len(optics.pupil_factors) >= 1
    optics.pupil_factors.clear()


@pytest.mark.parametrize("method,supersample", [("ochoa", 1), ("ochoa", 2), ("fresnel", 1), ("rs", 1)])
def test_sweep_equals_psf_per_chunk(method, supersample):
    ap = _ap()
    wl = [420e-9, 480e-9, 560e-9, 700e-9]
    out = OUT if method != "rs" else optics.Grid(17, 17 * G.spacing)
    sweep = PSFSweep(ap, G, out, wl, method=method, supersample=supersample, check_sampling="ignore")
    got = torch.cat([sweep(0, 3), sweep(3, 4)])
    ref = optics.psf(ap, G, out, wavelength=torch.tensor(wl, dtype=torch.float64), method=method,
                     supersample=supersample, check_sampling="ignore", factor_cache=False)
    torch.testing.assert_close(got, ref, rtol=1e-10, atol=1e-14 * float(ref.max()))
    with pytest.raises(ParameterError, match="wavelength range"):
        sweep(2, 9)


@pytest.mark.parametrize("method", ["ochoa", "fresnel"])
def test_uncached_psf_forms_no_factor_plane_and_equals_the_map_path(method, monkeypatch):
    """factor_cache=False: a single aperture without gradient takes the row-block product (no N² factor
    map); one with a gradient, a batch of apertures or another distance still forms the map — all equal."""
    import torchglare.optics.sweep as sweep

    calls = []
    product = sweep.factor_product_intensity
    monkeypatch.setattr(sweep, "factor_product_intensity", lambda *a, **k: calls.append(1) or product(*a, **k))
    ap = _ap()
    lam = torch.tensor([450e-9, 600e-9], dtype=torch.float64)
    cached = optics.psf(ap, G, OUT, wavelength=lam, method=method, supersample=2, factor_cache=PupilFactorCache())
    rows = optics.psf(ap, G, OUT, wavelength=lam, method=method, supersample=2, factor_cache=False)
    one = optics.psf(ap, G, OUT, wavelength=600e-9, method=method, supersample=2, factor_cache=False)
    # Fresnel's factor at the focal length is a constant (the lens cancels its phase): no rows to form
    expected = 2 if method == "ochoa" else 0
    assert len(calls) == expected and rows.shape == (2, 17, 17) and one.shape == (17, 17)
    torch.testing.assert_close(rows, cached, rtol=1e-12, atol=1e-14 * float(cached.max()))
    torch.testing.assert_close(one, rows[1], rtol=1e-12, atol=0)
    grad = optics.psf(ap.clone().requires_grad_(), G, OUT, wavelength=lam, method=method, supersample=2, factor_cache=False)
    batch = optics.psf(torch.stack([ap, ap]), G, OUT, wavelength=lam, method=method, supersample=2, factor_cache=False)
    assert len(calls) == expected and grad.requires_grad  # the map path
    torch.testing.assert_close(grad.detach(), cached, rtol=1e-12, atol=1e-14 * float(cached.max()))
    torch.testing.assert_close(batch[:, 0], cached, rtol=1e-12, atol=1e-14 * float(cached.max()))
