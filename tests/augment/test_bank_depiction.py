"""The bank's fovea depiction: starbursts at augmentation scale, the physical light per ring."""

import math

import pytest
import torch

from torchglare.analysis import needle_measure
from torchglare.augment import PSFBank
from torchglare.spectral.depiction import ring_means


def test_fovea_bank_has_needles_and_the_physical_ring_means():
    kw = dict(pupil_radii=(1e-3,), kernel_size=41, image_width=256, field_of_view=math.radians(30), wavelengths=12,
              taper=0.0, cache=False, progress=False)
    fovea, physical = PSFBank(**kw).kernels[0], PSFBank(depiction="physical", **kw).kernels[0]
    assert torch.allclose(ring_means(fovea.double()), ring_means(physical.double()), rtol=1e-5, atol=1e-12)
    lum_f = fovea[:2].double().mean(0)  # (L + M)/2
    lum_p = physical[:2].double().mean(0)
    cf, cp = needle_measure(lum_f, 5, 19), needle_measure(lum_p, 5, 19)
    assert float(cf.mean_contrast) > 0.2 and float(cf.mean_contrast) > 2 * float(cp.mean_contrast)
    assert float(cf.mean_coherence) > 0.5


def test_the_starburst_reaches_past_the_propagated_window():
    """Only the central ``window`` pixels are propagated; beyond, the physical light is the
    ensemble-mean tail (it carries light, the kernel plus outside still sums to 1) and the needles
    are the foveal kernel's continued (contrast there, not a smooth ring)."""
    kw = dict(pupil_radii=(1e-3,), kernel_size=61, window=25, image_width=256, field_of_view=math.radians(30),
              wavelengths=12, taper=0.0, cache=False, progress=False)
    bank = PSFBank(**kw)
    k, outside = bank.kernels[0].double(), bank.outside[0].double()
    assert k.shape[-1] == 61
    assert torch.allclose(k.sum((-2, -1)) + outside, torch.ones(4, dtype=torch.float64), atol=1e-5)
    r = torch.arange(61, dtype=torch.float64) - 30
    beyond = torch.sqrt(r[:, None] ** 2 + r[None, :] ** 2) > 14
    assert float(k[1][beyond].sum()) > 1e-3 * float(k[1].sum())  # light beyond the computed window
    # the same bank propagated out to its edge: the continued needles' contrast within 30 % of its
    # (the ρ^(-1/2) rule alone gave 0.12 against 0.38), the tail's light per ring within 5 %
    full = PSFBank(**{**kw, "window": 61}).kernels[0].double()
    outer, truth = needle_measure(k[:2].mean(0), 15, 25), needle_measure(full[:2].mean(0), 15, 25)
    assert float(outer.mean_contrast) == pytest.approx(float(truth.mean_contrast), rel=0.3)
    assert float(outer.mean_coherence) > 0.5
    ring = beyond & (torch.sqrt(r[:, None] ** 2 + r[None, :] ** 2) < 25)
    assert float(k[1][ring].sum()) == pytest.approx(float(full[1][ring].sum()), rel=0.05)
