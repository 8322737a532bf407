"""RandomGlare's device copy of the bank's kernels is an explicit cache (issue 11 item 4)."""

from __future__ import annotations

import pickle

import torch

from torchglare.augment import RandomGlare


def test_kernel_copy_is_held_per_dtype_and_dropped_when_pickled(tiny_bank):
    aug = RandomGlare(tiny_bank, p=1.0)
    x = torch.rand(2, 3, 16, 16)
    torch.manual_seed(0)
    first = aug(x)
    assert list(aug.kernel_copies) == [("cpu", torch.float32)]
    held = aug.kernel_copies[("cpu", torch.float32)]
    assert torch.equal(aug(x, params=aug._params), first) and aug.kernel_copies[("cpu", torch.float32)] is held
    aug(x.double(), params=aug._params)
    assert list(aug.kernel_copies) == [("cpu", torch.float64)]  # one copy: the latest dtype's
    clone = pickle.loads(pickle.dumps(aug))
    assert len(clone.kernel_copies) == 0
    torch.testing.assert_close(clone(x, params=aug._params), first, rtol=0, atol=0)
