"""The CZT sum over the field's support only (``crop=True``) equals the sum over the whole grid."""

import pytest
import torch

from torchglare import optics
from torchglare.optics.propagate import _support_crop

GRID = optics.Grid(256, 4e-3)
OUT = optics.Grid(33, 120e-6)
KW = dict(out=OUT, focal_length=20e-3, refractive_index=1.4, check_sampling="ignore")


def _pupils(dtype=torch.float64):
    a = optics.circular_aperture(GRID, 0.6e-3, dtype=dtype)
    b = optics.draw_disks(GRID, torch.tensor([[0.4e-3, -0.7e-3]]), torch.tensor([0.3e-3]), dtype=dtype)  # off-centre
    return torch.stack([a, 1 - b])  # an off-centre disk of light


@pytest.mark.parametrize("method", ["ochoa", "fresnel"])
def test_crop_equals_the_full_sum(method):
    ap = _pupils()
    wl = torch.tensor([450e-9, 600e-9], dtype=torch.float64)
    full = optics.psf(ap, GRID, wavelength=wl, method=method, crop=False, **KW)
    crop = optics.psf(ap, GRID, wavelength=wl, method=method, crop=True, **KW)
    assert full.shape == crop.shape == (2, 2, 33, 33)
    assert float((full - crop).abs().max() / full.max()) < 1e-12


def test_block_holds_every_nonzero_sample_and_keeps_coordinates():
    ap = _pupils()
    sl, sub = _support_crop(ap, GRID)
    assert sub.spacing == pytest.approx(GRID.spacing, rel=1e-12) and sub.size < GRID.size
    assert float(ap[..., sl, sl].abs().sum()) == pytest.approx(float(ap.abs().sum()), rel=1e-15)
    x_full, x_sub = GRID.coords(torch.float64), sub.coords(torch.float64)
    assert torch.allclose(x_full[sl], x_sub, atol=1e-15)
    assert _support_crop(torch.ones(GRID.size, GRID.size), GRID) is None  # nothing to gain
    sl0, sub0 = _support_crop(torch.zeros(GRID.size, GRID.size), GRID)
    assert sub0.size == 1


def test_all_zero_field_gives_zero():
    u = optics.propagate(torch.zeros(GRID.size, GRID.size, dtype=torch.complex128), GRID, wavelength=555e-9, distance=20e-3,
                         out=OUT, focal_length=20e-3, check_sampling="ignore")
    assert u.shape == (33, 33) and float(u.abs().max()) == 0.0


def test_module_crops_a_buffer_but_not_a_parameter():
    ap = _pupils(torch.float32)[0]
    m_full = optics.PSF(GRID, OUT, wavelength=500e-9, aperture=ap, crop=False)
    m_crop = optics.PSF(GRID, OUT, wavelength=500e-9, aperture=ap)
    i_full, i_crop = m_full(), m_crop()
    assert float((i_full - i_crop).abs().max() / i_full.max()) < 1e-5
    # a learnable aperture: the zero samples outside the pupil have gradients, so no crop
    p = torch.nn.Parameter(ap.double().clone())
    m = optics.PSF(GRID, OUT, wavelength=500e-9, aperture=p, dtype=torch.complex128)
    m().sum().backward()
    ref = ap.double().clone().requires_grad_(True)
    optics.psf(ref, GRID, wavelength=500e-9, crop=False, **KW).sum().backward()
    outside = ap == 0
    assert float(p.grad[outside].abs().max()) > 0
    assert torch.allclose(p.grad, ref.grad, rtol=1e-9, atol=1e-12 * float(ref.grad.abs().max()))


@pytest.mark.parametrize("sign", [-1.0, 1j])
def test_negative_and_complex_fields_keep_their_support(sign):
    ap = _pupils()[1] * sign  # an off-centre disk of negative or imaginary amplitude
    sl, sub = _support_crop(ap, GRID)
    assert sub.size < GRID.size and float(ap[sl, sl].abs().sum()) == pytest.approx(float(ap.abs().sum()), rel=1e-15)
    full = optics.psf(ap, GRID, wavelength=550e-9, crop=False, **KW)
    crop = optics.psf(ap, GRID, wavelength=550e-9, **KW)
    assert float((full - crop).abs().max() / full.max()) < 1e-12


def test_module_remembers_the_support_of_a_held_aperture_until_it_changes():
    ap = optics.circular_aperture(GRID, 0.4e-3, dtype=torch.float64)
    m = optics.PSF(GRID, OUT, wavelength=500e-9, aperture=ap, dtype=torch.complex128)
    first = m()
    assert m.propagation.crop_cache["block"][2][1].size < GRID.size
    m.aperture.copy_(optics.circular_aperture(GRID, 0.9e-3, dtype=torch.float64))  # in place: a new support
    wider = m()
    ref = optics.psf(m.aperture, GRID, wavelength=500e-9, crop=False, **KW)
    assert torch.allclose(wider, ref, rtol=1e-10, atol=1e-12 * float(ref.max()))
    assert float(wider.max()) > 2 * float(first.max())
    def matrices(c):
        return [k for k in c if k[0] == "centred"]

    assert len(matrices(m.propagation.dft_cache)) == 2  # one DFT matrix per support size, reused after
    assert torch.equal(m(), wider)
    import copy
    import pickle

    clone = pickle.loads(pickle.dumps(m))
    assert torch.allclose(clone(), wider)
    assert copy.deepcopy(m)().shape == wider.shape
    assert len(matrices(clone.propagation.dft_cache)) <= 1 and len(copy.deepcopy(m).propagation.crop_cache) == 0  # caches are not copied
