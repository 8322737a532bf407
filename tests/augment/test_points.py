"""RandomGlare / apply_glare with ``sources="points"``: a clipped highlight gets a point's starburst,
with the light of the plain convolution, per-sample kernels each on its own image."""

import torch

from torchglare.augment import apply_glare

M = 61


def _needles(spokes: int) -> torch.Tensor:
    axis = torch.arange(M, dtype=torch.float64) - M // 2
    y, x = torch.meshgrid(axis, axis, indexing="ij")
    k = (1 + 0.9 * torch.cos(spokes * torch.atan2(y, x))) / torch.hypot(x, y).clamp_min(0.5) ** 2
    return (k / k.sum()).expand(4, M, M)


def _contrast(img, r0, r1):
    axis = torch.arange(img.shape[-1], dtype=torch.float64) - img.shape[-1] // 2
    r = torch.hypot(axis[:, None], axis[None, :])
    ring = img[(r >= r0) & (r < r1)]
    return float(ring.std() / ring.mean())


def test_highlight_gets_each_samples_starburst_and_keeps_the_light():
    x = torch.full((2, 3, 121, 121), 0.02, dtype=torch.float64)
    x[..., 58:63, 58:63] = 1.0  # a clipped 5×5 highlight
    kernels = torch.stack([_needles(40), _needles(24)])  # a different kernel per sample
    kw = dict(mode="ldr", output="hdr", source_gain=1e3, source_threshold=0.9)
    pixels = apply_glare(x, kernels, sources="pixels", **kw)
    points = apply_glare(x, kernels, sources="points", **kw)
    assert torch.allclose(points.sum((-2, -1)), pixels.sum((-2, -1)), rtol=1e-9)
    for i in range(2):
        own = _contrast(kernels[i, 0], 12, 30)  # the kernel's own needles beyond the blend (r₂ = 8 for side 5)
        got = _contrast(points[i, 1], 12, 30)
        assert got > 0.95 * own, (got, own)
        assert _contrast(pixels[i, 1], 12, 30) < got  # the convolved highlight averages its needles
    swapped = apply_glare(x, kernels.flip(0), sources="points", **kw)  # each tile used its own sample's kernel
    assert torch.allclose(swapped, points.flip(0), rtol=1e-9)
