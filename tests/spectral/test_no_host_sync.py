"""The per-wavelength loop of spectral_psf reads no device value (no host synchronisation on a GPU).

Checked on the CPU: a TorchFunctionMode fails on every call that copies a tensor's value to the host
(``item``, ``bool``, ``int``, ``float``, ``tolist``, ``numpy``, ``nonzero``) while the loop runs (a
copy to the CPU cannot be told from a no-op here; no GPU was lent to this work). The first test shows that the mode does catch such a read.
"""

import pytest
import torch
from torch.overrides import TorchFunctionMode

from torchglare import optics
from torchglare.eye import Eye
from torchglare.spectral import psf as spectral_module
from torchglare.spectral import spectral_psf

_READS = {torch.Tensor.item, torch.Tensor.__bool__, torch.Tensor.__int__, torch.Tensor.__float__, torch.Tensor.__index__,
          torch.Tensor.tolist, torch.Tensor.numpy, torch.nonzero, torch.Tensor.nonzero,
          }


class NoHostReads(TorchFunctionMode):
    def __torch_function__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in _READS:
            raise AssertionError(f"host read inside the wavelength loop: {getattr(func, '__name__', func)}")
        return func(*args, **kwargs)


def test_the_mode_catches_a_host_read():
    t = torch.arange(4)
    with pytest.raises(AssertionError, match="host read"):
        with NoHostReads():
            int(t.max())
    with pytest.raises(AssertionError, match="host read"):
        with NoHostReads():
            optics.grid.radial_map(t, t, 1.0, lambda s: s)  # reach not given: reads the largest index back


@pytest.mark.parametrize("method,supersample", [("ochoa", 1), ("ochoa", 2), ("fresnel", 1)])
def test_spectral_psf_loop_reads_nothing_back(monkeypatch, method, supersample):
    calls = []
    inner = spectral_module._accumulate

    def guarded(*args, **kwargs):
        with NoHostReads():
            out = inner(*args, **kwargs)
        calls.append(out)
        return out

    monkeypatch.setattr(spectral_module, "_accumulate", guarded)
    grid, out = optics.Grid(128, 3.0e-3), optics.Grid(15, 30e-6)
    eye = Eye(1e-3)
    got = spectral_psf(eye, grid, out=out, wavelengths=[450e-9, 550e-9, 650e-9], chunk_size=2, method=method,
                       supersample=supersample, cache=False, check_sampling="ignore", anchor_waves=None)
    assert len(calls) == 1
    # and it is the same kernel as one plain psf call per wavelength gives
    monkeypatch.setattr(spectral_module, "_accumulate", inner)
    ref = spectral_psf(eye, grid, out=out, wavelengths=[450e-9, 550e-9, 650e-9], chunk_size=1, method=method,
                       supersample=supersample, cache=False, check_sampling="ignore", anchor_waves=None)
    torch.testing.assert_close(got.lms, ref.lms, rtol=1e-6, atol=1e-9)
