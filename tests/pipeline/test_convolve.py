import torch

from torchglare.pipeline import fft_convolve


def test_delta_kernel_is_identity_and_energy_is_conserved_inside():
    img = torch.rand(2, 4, 40, 52, dtype=torch.float64)
    delta = torch.zeros(4, 9, 9, dtype=torch.float64)
    delta[:, 4, 4] = 1
    assert torch.allclose(fft_convolve(img, delta), img, atol=1e-12)
    k = torch.rand(4, 9, 9, dtype=torch.float64)
    k /= k.sum(dim=(-2, -1), keepdim=True)
    src = torch.zeros(1, 4, 40, 52, dtype=torch.float64)
    src[..., 20, 26] = 3.0
    out = fft_convolve(src, k)
    assert torch.allclose(out.sum(dim=(-2, -1)), torch.full((1, 4), 3.0, dtype=torch.float64), atol=1e-10)
    assert torch.allclose(out[0, :, 16:25, 22:31], 3.0 * k, atol=1e-12)


def test_no_wrap_around_from_an_edge_source():
    src = torch.zeros(1, 1, 32, 32, dtype=torch.float64)
    src[..., 0, 0] = 1.0
    k = torch.ones(1, 15, 15, dtype=torch.float64) / 225
    out = fft_convolve(src, k)
    assert float(out[..., 8:, :].abs().max()) < 1e-15 and float(out[..., :, 8:].abs().max()) < 1e-15
    assert abs(float(out.sum()) - 64 / 225) < 1e-12  # the 8×8 quarter of the kernel that lies inside


def test_matches_direct_convolution():
    img = torch.rand(1, 2, 12, 10, dtype=torch.float64)
    k = torch.rand(2, 5, 5, dtype=torch.float64)
    ref = torch.nn.functional.conv2d(torch.nn.functional.pad(img, (2, 2, 2, 2)), k.flip(-1, -2)[:, None], groups=2)
    assert torch.allclose(fft_convolve(img, k), ref, atol=1e-12)


def test_gradcheck():
    img = torch.rand(1, 2, 6, 7, dtype=torch.float64, requires_grad=True)
    k = torch.rand(2, 3, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(fft_convolve, (img, k))


def test_kernel_wider_than_the_image_matches_direct_convolution():
    img = torch.rand(1, 2, 6, 9, dtype=torch.float64)
    k = torch.rand(2, 25, 25, dtype=torch.float64)  # wider than 2H − 1 and 2W − 1: cropped inside
    ref = torch.nn.functional.conv2d(torch.nn.functional.pad(img, (12, 12, 12, 12)), k.flip(-1, -2)[:, None], groups=2)
    assert torch.allclose(fft_convolve(img, k), ref, atol=1e-12)


def _direct(img: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """Zero-padded linear convolution by conv2d (no FFT), the same size as ``img``."""
    r = k.shape[-1] // 2
    c = img.shape[-3]
    return torch.nn.functional.conv2d(torch.nn.functional.pad(img, (r, r, r, r)), k.flip(-1, -2)[:, None], groups=c)


def test_fft_size_is_image_plus_radius_and_nothing_folds_back():
    """The FFT is only H + r long (not H + 2r): sources on every border and corner, kernels whose radius
    reaches past the image's far side and lopsided (a flipped or shifted kernel shows), against conv2d."""
    from torchglare.optics.czt import next_fast_len
    from torchglare.pipeline.convolve import KernelSpectrum

    g = torch.Generator().manual_seed(7)
    for (h, w), m in (((17, 23), 9), ((17, 23), 31), ((8, 40), 21), ((31, 12), 61)):
        img = 0.02 * torch.rand(2, 2, h, w, dtype=torch.float64, generator=g)
        img[0, :, 0, 0] = img[0, :, -1, -1] = img[1, :, 0, -1] = img[1, :, -1, 0] = 1e5  # the corners
        img[1, 0, h // 2, 0] = img[1, 1, 0, w // 2] = 3e4  # the left and top borders
        k = torch.rand(2, m, m, dtype=torch.float64, generator=g)
        k[:, : m // 2] *= 3.0  # lopsided: rows above the centre heavier
        op = KernelSpectrum(k, h, w)
        ry, rx = min(m // 2, h - 1), min(m // 2, w - 1)
        assert op.padded == (next_fast_len(h + ry), next_fast_len(w + rx))
        ref = _direct(img, k)
        assert torch.allclose(op(img), ref, rtol=1e-11, atol=1e-11 * float(ref.max()))


def test_padded_rfft2_and_inverse_on_image_match_torch():
    from torchglare.pipeline.convolve import inverse_on_image, padded_rfft2

    x = torch.rand(3, 2, 11, 14, dtype=torch.float64)
    spec = padded_rfft2(x, (16, 20))
    assert torch.equal(spec, torch.fft.rfft2(x, s=(16, 20)))
    full = torch.fft.irfft2(spec, s=(16, 20))
    assert torch.allclose(inverse_on_image([(spec.clone(), None)], (16, 20), 11, 14), full[..., :11, :14], atol=1e-14)
    one = inverse_on_image([(spec[0, 0].clone(), None)], (16, 20), 11, 14)  # no leading axes
    assert one.shape == (11, 14) and torch.allclose(one, full[0, 0, :11, :14], atol=1e-14)
    # products of broadcasting terms: a per-channel kernel and a per-image one
    k1, k2 = torch.rand(2, 16, 11, dtype=torch.complex128), torch.rand(3, 1, 16, 11, dtype=torch.complex128)
    other = torch.rand(3, 2, 16, 11, dtype=torch.complex128)
    want = torch.fft.irfft2(spec * k1 + other * k2, s=(16, 20))[..., :11, :14]
    assert torch.allclose(inverse_on_image([(spec.clone(), k1), (other, k2)], (16, 20), 11, 14), want, atol=1e-14)


def test_equal_images_of_a_batch_give_bitwise_equal_results():
    """A batched complex product rounds differently where its vector blocks start: the channels are
    multiplied one at a time, so equal images come back equal (RandomGlare's same_on_batch)."""
    from torchglare.pipeline.convolve import KernelSpectrum

    x = torch.rand(1, 4, 135, 240, generator=torch.Generator().manual_seed(0)).expand(5, -1, -1, -1).contiguous()
    out = KernelSpectrum(torch.rand(4, 31, 31), 135, 240)(x)
    assert all(torch.equal(out[i], out[0]) for i in range(5))


def test_reused_buffers_keep_later_calls_exact():
    """A KernelSpectrum lends itself its padded input and spectrum on later calls: a second, different
    image (sources at the border, where a dirty margin would fold in) is exact too, and a graph lends none."""
    from torchglare.pipeline.convolve import KernelSpectrum

    g = torch.Generator().manual_seed(2)
    k = torch.rand(2, 15, 15, dtype=torch.float64, generator=g)
    op = KernelSpectrum(k, 20, 26)
    a, b = torch.rand(2, 2, 2, 20, 26, dtype=torch.float64, generator=g)
    b[..., -1, :] = 1e3
    first = op(a)
    assert op.work.nbytes > 0
    assert torch.allclose(op(b), _direct(b, k), rtol=1e-11, atol=1e-9)
    assert torch.equal(op(a), first)
    held = op.work.nbytes
    x = a.clone().requires_grad_(True)
    op(x).sum().backward()
    assert op.work.nbytes == held and x.grad is not None
