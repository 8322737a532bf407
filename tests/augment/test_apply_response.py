"""apply_glare's response="brightness" is the response stage of Eq. 16–18 (issue 11 item 3): checked
against the functional Eq. 17 and Eq. 18 on a delta kernel (the stimulus itself), every setting per sample."""

from __future__ import annotations

import kornia
import pytest
import torch

from torchglare.augment import apply_glare
from torchglare.colorimetry import lms_to_rgb_matrix
from torchglare.response import DEFAULT_ENCODING, display, rgb_to_stimulus


@pytest.mark.parametrize("encoding", ["srgb", "linear"])
def test_brightness_response_is_eq_17_and_18(encoding):
    torch.manual_seed(0)
    hdr = torch.rand(2, 3, 6, 6, dtype=torch.float64) * 300.0
    delta = torch.zeros(4, 3, 3, dtype=torch.float64)
    delta[:, 1, 1] = 1.0  # glared = stimulus: only the response is left to compare
    k_cone, k_rod = torch.tensor([0.7, 1.6]), torch.tensor([2.0, 0.5])
    white = torch.tensor([100.0, 250.0])
    got = apply_glare(hdr, delta, mode="hdr", response="brightness", encoding=encoding, source_gain=1.0,
                      white_luminance=white, ref_white_scale=1.2, ref_black_scale=0.01, k_cone=k_cone, k_rod=k_rod,
                      rod_saturation=8.0)
    lms, rod = rgb_to_stimulus(hdr)
    per = lambda v: v.double().view(-1, 1, 1, 1)  # noqa: E731
    c = display(lms, rod, ref_black=0.01 * per(white), ref_white=1.2 * per(white), k_cone=per(k_cone), k_rod=per(k_rod),
                rod_saturation=8.0)
    rgb = torch.einsum("rc,bchw->brhw", torch.from_numpy(lms_to_rgb_matrix()), c).clamp(0, 1)
    expected = kornia.color.linear_rgb_to_rgb(rgb) if encoding == "srgb" else rgb
    torch.testing.assert_close(got, expected, rtol=1e-12, atol=1e-12)
    if encoding == DEFAULT_ENCODING:
        kw = dict(mode="hdr", response="brightness", source_gain=1.0, white_luminance=white, ref_white_scale=1.2,
                  ref_black_scale=0.01, k_cone=k_cone, k_rod=k_rod, rod_saturation=8.0)
        torch.testing.assert_close(apply_glare(hdr, delta, **kw), got, rtol=0, atol=0)
