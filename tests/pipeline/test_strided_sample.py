"""The automatic references' percentiles on a strided subsample (issue 13, item 4)."""

from __future__ import annotations

import torch

from torchglare.pipeline import Glare
from torchglare.pipeline.strided_sample import SAMPLE_PIXELS, sample_stride, strided_sample


def test_stride_is_the_smallest_that_fits():
    assert sample_stride(1080, 1920) == 2  # 540 × 960 = 518 400 ≤ 2¹⁹
    assert sample_stride(512, 1024) == 1 and sample_stride(513, 1024) == 2
    for h, w, n in ((2160, 3840, SAMPLE_PIXELS), (1000, 7, 50), (37, 41, 1)):
        s = sample_stride(h, w, n)
        assert -(-h // s) * -(-w // s) <= n
        assert s == 1 or -(-h // (s - 1)) * -(-w // (s - 1)) > n
    x = torch.rand(2, 4, 30, 20)
    assert strided_sample(x, 600) is x
    assert torch.equal(strided_sample(x, 150), x[..., ::2, ::2])


def _whole_white(y, mask, adaptation):
    background = y[mask < 0.5].reshape(-1).double()
    return max(5.0 * adaptation, float(background.kthvalue(max(1, int(round(0.99 * background.numel())))).values))


def test_auto_white_is_exact_on_small_frames_and_close_on_large_ones():
    g = torch.Generator().manual_seed(0)
    small = torch.exp(torch.randn(1, 1, 300, 400, generator=g))
    mask = (small > 8.0).float()
    assert Glare.auto_white(small, mask, 0.01) == _whole_white(small, mask, 0.01)
    # a 1080p frame: a smooth lognormal background with noise, sources masked out
    big = torch.exp(torch.nn.functional.interpolate(torch.randn(1, 1, 68, 120, generator=g), size=(1080, 1920),
                                                    mode="bilinear") + 0.3 * torch.randn(1, 1, 1080, 1920, generator=g))
    mask = (big > 20.0).float()
    whole, sampled = _whole_white(big, mask, 0.01), Glare.auto_white(big, mask, 0.01)
    assert sampled != whole and abs(sampled / whole - 1) < 0.01


def test_auto_white_selects_the_background_of_a_batch_exactly():
    """The sources are ranked below every pixel, not gathered out: the same value as the background's own
    selection, also for a batch, many sources, ties at the sources' level and a frame of sources only."""
    g = torch.Generator().manual_seed(1)
    y = torch.exp(2 * torch.randn(2, 1, 90, 70, generator=g))
    mask = (y > 3.0).float()
    y[0, 0, :5, :5] = float("-inf")  # background values below the sources' rank are still the background's
    assert float(mask.mean()) > 0.2
    assert Glare.auto_white(y, mask, 1e-3) == _whole_white(y, mask, 1e-3)
    assert Glare.auto_white(y, torch.ones_like(y), 0.2) == 1.0  # no background: 5 × the adaptation
