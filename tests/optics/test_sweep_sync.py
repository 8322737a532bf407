"""The per-wavelength loop reads no device value back (issue 13, item 5): every way a tensor reaches the
host (``item``, ``float``/``int``/``bool``, ``tolist``, ``cpu``, ``numpy``, ``nonzero``) is made to raise
while :class:`PSFSweep` calls run, so a synchronisation added to the loop fails here even on the CPU."""

import pytest
import torch

from torchglare import optics
from torchglare.optics.sweep import PSFSweep

_HOST_READS = ("item", "__float__", "__int__", "__bool__", "__index__", "tolist", "cpu", "numpy", "nonzero")


def _refuse_host_reads(mp) -> None:
    def refuse(name):
        def method(self, *a, **k):
            raise AssertionError(f"host read Tensor.{name} inside the per-wavelength loop")
        return method

    for name in _HOST_READS:
        mp.setattr(torch.Tensor, name, refuse(name))


@pytest.mark.parametrize("method", ["ochoa", "fresnel"])
@pytest.mark.parametrize("factor_cache", [False, True])
@pytest.mark.parametrize("supersample", [1, 2])
def test_sweep_calls_read_nothing_back(monkeypatch, method, factor_cache, supersample):
    g = optics.Grid(512, 2.2e-3)
    ap = optics.circular_aperture(g, 1e-3)
    out = optics.Grid(33, 33 * 0.5e-6)
    wl = [420e-9, 500e-9, 560e-9, 650e-9]
    cache = optics.PupilFactorCache() if factor_cache else False
    sweep = PSFSweep(ap, g, out, wl, method=method, supersample=supersample, factor_cache=cache, check_sampling="ignore")
    ref = [optics.psf(ap, g, out, wavelength=w, method=method, supersample=supersample, factor_cache=False,
                      check_sampling="ignore") for w in wl]
    with monkeypatch.context() as mp:
        _refuse_host_reads(mp)
        got = [sweep(0, 2), sweep(2, 4), sweep(0, 2)]
        with pytest.raises(AssertionError, match="host read"):
            float(got[0].sum())  # the guard is armed
    assert torch.equal(got[0], got[2])
    for i, r in enumerate(ref):
        assert float((torch.cat(got[:2])[i] - r).abs().max()) <= 2e-6 * float(r.max())
