"""Multi-resolution convolution: the detailed near field at full resolution, the smooth far field on a
grid ``s`` times coarser.

A kernel continued by the ensemble-mean tail (:func:`~torchglare.spectral.tail.extend_psf`) reaches
``2·max(H, W) − 1`` pixels, but beyond its computed window it is a smooth radial profile. It is split
exactly, ``K = K_near + K_far`` with ``K_near = w·K`` (``w = 1`` out to the split radius ``r₀``, a raised
cosine to 0 at ``r₁ = r₀ + F``) and ``K_far = K − K_near``, so no light is lost or counted twice:

* ``K_near`` (``(2r₁ + 1)²`` pixels) is convolved at full resolution (:class:`KernelSpectrum`);
* the sources are splatted onto nodes at the centres of ``s × s`` blocks with bilinear (tent) weights
  (each pixel's light shared among its 4 nearest nodes, their centroid kept), convolved with
  ``K_far`` tent-filtered and sampled every ``s`` pixels (its sum kept exactly), and interpolated
  back bilinearly (the adjoint of the splat), so the far field is ``K_far`` blurred by three tents
  (variance ``s²/2`` per axis) and shifted by nothing;
* the near field (:class:`~torchglare.pipeline.near_field.NearField`) is convolved in the kernels'
  dtype with the bright sources' core in float64 on tiles: a plain float32 FFT's round-off, about 1e-7
  of the brightest source's light at every pixel within reach, shows on dark pixels next to headlights
  (4.5–9.5/255 of display white on the demo's night scene with the full-resolution float32 convolution,
  ``benchmarks/pipeline_cost.py``); the far kernel holds no peak, and its coarse FFT's round-off stays
  far below that in float32;
* the far field is then scaled, per image and channel, to the light that the full-resolution
  ``K_far`` puts on the image (``Σ_p S(p)·A(p)``, ``A`` from the kernel's summed-area table), so
  each channel's total is that of :func:`fft_convolve` to round-off.

The blur's relative error on a profile ``ρ^(−p)`` is about ``(s·p / 2ρ)²`` (second-order term of the
blur, ``∇²ρ^(−p) = p² ρ^(−p−2)``); :func:`choose_split` picks ``r₀`` for a target of it, the fade
``F = 8s`` and the factor with the fewest FFT samples. ``benchmarks/pipeline_cost.py`` measures the
display error against the full-resolution convolution on the demo's night scene.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..optics.czt import next_fast_len
from .convolve import KernelSpectrum
from .near_field import NearField

__all__ = ["Split", "choose_split", "FarFieldConvolution", "tail_slope"]

TOLERANCE = 2e-3  # target relative error of the far field's blur at the split radius
FACTORS = (2, 4, 8, 16)
FADE = 8  # the near weight fades out over FADE·s pixels: the far kernel's cut-out is then as smooth as its tail


@dataclass(frozen=True)
class Split:
    """Near field out to ``radius`` (fully) and ``radius + fade`` (faded); far field ``factor`` times coarser."""

    radius: int
    fade: int
    factor: int

    @property
    def outer(self) -> int:
        return self.radius + self.fade


def tail_slope(kernels: torch.Tensor, start: int) -> float:
    """The steepest log–log slope ``p`` (``K ∝ ρ^(−p)``) of the kernels along their row through the
    centre, from ``start`` pixels out to half the kernel's radius (where the tail's own taper begins
    to matter less than its fall-off; at most to its edge), over the channels; 0 where the kernel ends
    at ``start`` (a kernel cropped to a tiny image).

    Shape:
        ``kernels``: ``(*, C, M, M)``.
    """
    m = kernels.shape[-1]
    c = m // 2
    end = min(max(start + 2, c // 2), c)
    if end <= start:  # the kernel ends where its tail would start: no slope to measure (nothing to split off)
        return 0.0
    row = kernels[..., c, c + start : c + end + 1].detach().double().reshape(-1, end - start + 1).clamp_min(1e-300)
    r = torch.arange(start, end + 1, dtype=torch.float64)
    slope = -(row[:, 1:].log() - row[:, :-1].log()) / (r[1:].log() - r[:-1].log())
    return float(slope.max().clamp_min(0.0))


def choose_split(size: int, height: int, width: int, smooth_from: int, slope: float,
                 tolerance: float | None = None) -> Split | None:
    """The split of a ``size``-pixel kernel for ``height × width`` images that costs the fewest FFT
    samples, or ``None`` when convolving at full resolution is cheaper.

    For each factor ``s``: ``r₀ = max(smooth_from, ⌈s·p / (2√tolerance)⌉)`` (the blur's relative error
    ``(s·p / 2r₀)²`` at most ``tolerance``; ``smooth_from``: where the kernel is the smooth tail),
    fade ``F = 8s``; cost ``(H + 2r₁)(W + 2r₁)`` at full resolution plus the coarse grid's padded size.
    """
    tolerance = TOLERANCE if tolerance is None else tolerance
    half = size // 2
    ry, rx = min(half, height - 1), min(half, width - 1)
    full = next_fast_len(height + 2 * ry) * next_fast_len(width + 2 * rx)
    best, best_cost = None, full
    for s in FACTORS:
        r0 = max(int(smooth_from), math.ceil(s * max(slope, 1.0) / (2 * math.sqrt(tolerance))))
        split = Split(r0, FADE * s, s)
        if split.outer >= half:
            continue
        r1 = min(split.outer, height - 1, width - 1)
        hc, wc = -(-height // s) + 2, -(-width // s) + 2
        rc = half // s + 1
        cost = (next_fast_len(height + 2 * r1) * next_fast_len(width + 2 * r1)
                + next_fast_len(hc + 2 * min(rc, hc - 1)) * next_fast_len(wc + 2 * min(rc, wc - 1)))
        if cost < 0.8 * best_cost:
            best, best_cost = split, cost
    return best


def _tent(s: int, dtype, device) -> torch.Tensor:
    """``(2s,)`` bilinear (tent) weights ``1 − |u|/s`` of the pixels at offsets ``u = ±½, ±3/2, …`` from a
    node at the centre of an ``s × s`` block (``s`` even): the weights of the 2s pixels it shares."""
    u = torch.arange(2 * s, dtype=torch.float64) - (2 * s - 1) / 2
    return (1 - u.abs() / s).to(dtype=dtype, device=device)


def _splat_weights(s: int, dtype, device) -> torch.Tensor:
    """``(3, s)``: the tent's weights of pixel ``k`` of a block (``d = |k + ½ − s/2|/s`` from its node) on
    the lower neighbour node (``d`` for the lower half), its own (``1 − d``) and the upper one (``d`` for
    the upper half)."""
    k = torch.arange(s, dtype=torch.float64)
    d = (k + 0.5 - s / 2).abs() / s
    return torch.stack([torch.where(2 * k < s, d, 0.0), 1 - d, torch.where(2 * k >= s, d, 0.0)]).to(dtype=dtype, device=device)


def _splat_axis(x: torch.Tensor, t: torch.Tensor, dim: int) -> torch.Tensor:
    """:func:`_splat` along one axis ``dim`` (−1 or −2) of ``n·s`` pixels onto ``n + 2`` nodes (``s`` from the
    tent ``t``): each block's ``s`` pixels give :func:`_splat_weights` to its node and the two beside it.
    Along the columns (``dim = −2``) one batched ``(3, s) @ (s, W)`` product per block of rows reads the
    rows where they lie (a single pass, 3× faster on 1080p than a strided ``conv2d`` of the 2-D tent);
    along the rows one ``(…, s) @ (s, 3)`` product.

    Shape:
        ``(*, n·s)`` (``dim = −1``) or ``(*, n·s, W)`` (``dim = −2``) → the same with ``n + 2`` at ``dim``.
    """
    s = t.numel() // 2
    weights = _splat_weights(s, x.dtype, x.device)
    n = x.shape[dim] // s
    if dim == -1:
        low, own, high = (x.unflatten(-1, (n, s)) @ weights.T).unbind(-1)  # each (*, n)
    else:
        low, own, high = (weights @ x.unflatten(-2, (n, s))).unbind(-2)  # each (*, n, W)
    shape = list(own.shape)
    shape[dim] = n + 2
    out = own.new_zeros(shape)
    out.narrow(dim, 1, n).copy_(own)
    out.narrow(dim, 0, n).add_(low)
    out.narrow(dim, 2, n).add_(high)
    return out


def _splat(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Bilinear splat of ``x`` (``(*, H, W)``, sides multiples of s) onto the ``(H/s + 2) × (W/s + 2)``
    nodes at the blocks' centres (a ghost row and column of nodes beyond each border), separably: the
    columns first (:func:`_splat_axis`), which leaves ``1/s`` of the frame for the rows.

    Shape:
        ``(*, H, W)`` → ``(*, H/s + 2, W/s + 2)``.
    """
    return _splat_axis(_splat_axis(x, t, -2), t, -1)


def _interpolate(y: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Bilinear interpolation from the nodes to the pixels: the adjoint of :func:`_splat`
    (``F.interpolate``'s half-pixel bilinear on the nodes with their ghosts, the ghosts' blocks cut off).

    Shape:
        ``(*, n + 2, m + 2)`` → ``(*, s·n, s·m)``.
    """
    s = t.numel() // 2
    lead, (hn, wn) = y.shape[:-2], y.shape[-2:]
    x = F.interpolate(y.reshape(-1, 1, hn, wn), scale_factor=s, mode="bilinear", align_corners=False)
    return x[:, 0, s : s * (hn - 1), s : s * (wn - 1)].unflatten(0, lead)  # a view: nothing copied


def _interpolation_weights(s: int) -> list[tuple[int, float, float]]:
    """Per pixel ``k`` of a block of ``s``: ``(j, a, b)``, its value ``a·y[j] + b·y[j + 1]`` from the nodes
    ``j, j + 1`` counted from the block's lower neighbour (0: the lower and the block's own node, 1: its
    own and the upper one) — :func:`_interpolate`'s weights, from ``F.interpolate``'s half-pixel mapping."""
    out = []
    for k in range(s):
        frac = (k + 0.5) / s + (0.5 if 2 * k < s else -0.5)
        out.append((0 if 2 * k < s else 1, 1.0 - frac, frac))
    return out


def _interpolated_adder(y: torch.Tensor, s: int):
    """``add(idx, out, image)``: ``out = image + _interpolate(y)[idx]`` for images of exactly ``s·n × s·m``
    pixels (:func:`~torchglare.pipeline.convolve.inverse_on_image`'s hook; ``out`` may be ``image``): the
    channel's columns interpolated on the coarse rows first (a small temporary), then each of the ``s``
    pixel rows of a block from two coarse rows, whole image rows at a time, added to the image's in the
    pass that writes them (``F.interpolate`` and an add: 2.8× slower on one core, and a full-size temporary).

    Shape:
        ``y``: ``(*, n + 2, m + 2)``; ``out``, ``image``: ``(s·n, s·m)``.
    """
    n, m = y.shape[-2] - 2, y.shape[-1] - 2
    weights = _interpolation_weights(s)

    def add(idx, out: torch.Tensor, image: torch.Tensor) -> None:
        yc = y[idx]
        cols = yc.new_empty(n + 2, m, s)
        for k, (j, a, b) in enumerate(weights):
            torch.lerp(yc[:, j : j + m], yc[:, j + 1 : j + 1 + m], b, out=cols[..., k])
        cols = cols.view(n + 2, m * s)
        rows, src = out.view(n, s, m * s), image.view(n, s, m * s) if image.is_contiguous() else image.unflatten(0, (n, s))
        for k, (j, a, b) in enumerate(weights):
            far = torch.lerp(cols[j : j + n], cols[j + 1 : j + 1 + n], b)  # a·y_j + b·y_(j+1), a = 1 − b: (n, s·m)
            torch.add(src[:, k], far, out=rows[:, k])

    return add


def _coarse_kernel(far: torch.Tensor, s: int) -> torch.Tensor:
    """``K_c[D] = Σ_d t(d)·K(s·D + d) / s²`` (tent ``t`` of half-width s), ``D ∈ [−R_y, R_y] × [−R_x, R_x]``,
    ``R = c//s + 1`` per axis (``c`` the kernel's centre): ``s²·Σ K_c = Σ K`` exactly (the tents are a
    partition of unity).

    Shape:
        ``(*, M_y, M_x)`` (odd sides) → ``(*, 2R_y + 1, 2R_x + 1)``.
    """
    my, mx = far.shape[-2:]
    cy, cx = my // 2, mx // 2
    r_y, r_x = cy // s + 1, cx // s + 1
    pad_y, pad_x = r_y * s + s - 1 - cy, r_x * s + s - 1 - cx
    lead = far.shape[:-2]
    x = F.pad(far.reshape(-1, 1, my, mx), (pad_x, pad_x, pad_y, pad_y))
    t = (1 - torch.arange(-(s - 1), s, dtype=far.dtype, device=far.device).abs() / s) / s
    x = F.conv2d(x, t.reshape(1, 1, -1, 1), stride=(s, 1))
    x = F.conv2d(x, t.reshape(1, 1, 1, -1), stride=(1, s))
    return x.reshape(*lead, 2 * r_y + 1, 2 * r_x + 1)


def _on_image(far: torch.Tensor, height: int, width: int) -> torch.Tensor:
    """``A(p) = Σ_{q in the image} K(q − p)``: the fraction of a source's light at pixel ``p`` that ``K``
    puts on the image (float64): the kernel's row sums over each pixel's column range (a cumulative
    sum along the rows), then their sums over its row range.

    Shape:
        ``far``: ``(*, M_y, M_x)`` (odd sides) → ``(*, H, W)``.
    """
    cy, cx = far.shape[-2] // 2, far.shape[-1] // 2
    py, px = max(0, height - 1 - cy), max(0, width - 1 - cx)  # zeros out to the offsets an image can have
    k = F.pad(far.double(), (px, px, py, py))
    cy, cx = cy + py, cx + px
    cs = F.pad(k.cumsum(-1), (1, 0))  # cs[..., j] = Σ_{b<j} K[..., b]
    rows = (cs[..., cx + 1 : cx + width + 1] - cs[..., cx - width + 1 : cx + 1]).flip(-1)  # (*, M_y, W)
    cr = F.pad(rows.cumsum(-2), (0, 0, 1, 0))
    return (cr[..., cy + 1 : cy + height + 1, :] - cr[..., cy - height + 1 : cy + 1, :]).flip(-2)


class FarFieldConvolution:
    """``sources ⊛ kernels`` for ``height × width`` images by the multi-resolution ``split``: the near
    kernel's spectrum, the coarse far kernel's spectrum and the far field's on-image fractions, prepared once.

    ``nbytes`` is the memory it holds (for :class:`~torchglare.pipeline.kernel_cache.KernelCache`).

    Shape:
        ``kernels``: ``(C, M, M)`` or ``(*B, C, M, M)``; call with ``(*B, C, H, W)`` → ``(*B, C, H, W)``.
    """

    def __init__(self, kernels: torch.Tensor, height: int, width: int, split: Split):
        m = kernels.shape[-1]
        c = m // 2
        self.height, self.width, self.split = int(height), int(width), split
        s = split.factor
        if s % 2:
            raise ValueError(f"the far field's factor must be even, got {s}")
        r1 = split.outer
        # offsets beyond H − 1 + 2s rows (W − 1 + 2s columns) reach the image from no source, not even
        # through the coarse grid's ghost nodes: cropped first (the preparation's cost and memory)
        ry, rx = (min(c, max(n - 1 + 2 * s, r1)) for n in (self.height, self.width))
        k64 = kernels.detach()[..., c - ry : c + ry + 1, c - rx : c + rx + 1].double()
        y = torch.arange(-ry, ry + 1, dtype=torch.float64, device=kernels.device)
        x = torch.arange(-rx, rx + 1, dtype=torch.float64, device=kernels.device)
        rho = torch.sqrt(y[:, None] ** 2 + x[None, :] ** 2)
        keep = 0.5 + 0.5 * torch.cos(math.pi * ((rho - split.radius) / split.fade).clamp(0.0, 1.0))
        near = (k64[..., ry - r1 : ry + r1 + 1, rx - r1 : rx + r1 + 1] * keep[ry - r1 : ry + r1 + 1, rx - r1 : rx + r1 + 1])
        far = k64 * (1 - keep)  # K − K_near: the two parts sum to K exactly
        self.near = NearField(near, self.height, self.width, kernels.dtype)
        self.rows, self.cols = -(-self.height // s) * s, -(-self.width // s) * s  # padded to whole blocks
        self.coarse = KernelSpectrum(_coarse_kernel(far, s).to(kernels.dtype), self.rows // s + 2, self.cols // s + 2)
        self.on_image = _on_image(far, self.height, self.width).to(kernels.dtype)
        self.tent = _tent(s, kernels.dtype, kernels.device)
        # each node's weights on the image's pixels, per axis (its share of the far field's light on the image)
        self.node_rows, self.node_cols = (
            _splat_axis((torch.arange(n, dtype=torch.float64, device=kernels.device) < m).double()[None], self.tent.double(), -1)[0]
            for n, m in ((self.rows, self.height), (self.cols, self.width)))

    @property
    def nbytes(self) -> int:
        return self.near.nbytes + self.coarse.nbytes + self.on_image.numel() * self.on_image.element_size()

    def _coarse_field(self, sources: torch.Tensor) -> torch.Tensor:
        """The far field on the nodes (in the sources' dtype): the sources splatted and convolved with the coarse kernel."""
        h, w = self.height, self.width
        padded = sources if (self.rows, self.cols) == (h, w) else F.pad(sources, (0, self.cols - w, 0, self.rows - h))
        nodes = _splat(padded, self.tent.to(sources.dtype))
        return self.coarse(nodes.to(self.coarse.dtype)).to(sources.dtype)

    def far_field(self, sources: torch.Tensor) -> torch.Tensor:
        """The far field alone (in the kernels' dtype), before its light is scaled to the full-resolution one's."""
        return _interpolate(self._coarse_field(sources), self.tent.to(sources.dtype))[..., : self.height, : self.width]

    def __call__(self, sources: torch.Tensor, level: torch.Tensor | None = None) -> torch.Tensor:
        """``level``: the near field's bright level (:func:`~torchglare.pipeline.near_field.bright_level` of the
        scene's stimulus, ``(*B, C, 1, 1)``); ``None``: from the sources."""
        if sources.shape[-2:] != (self.height, self.width):
            raise ValueError(f"prepared for {self.height}×{self.width} images, got {tuple(sources.shape[-2:])}")
        coarse = self._coarse_field(sources)
        # the light the interpolated far field puts on the image, on the nodes: Σ_m y_m · (its pixels' weights)
        got = torch.einsum("...yx,y,x->...", coarse.double(), self.node_rows, self.node_cols)[..., None, None]
        # Σ_p S(p)·A(p) per image and channel, one pass (a batched dot product, no full-size temporary; its
        # summation is pairwise: a BLAS torch.dot per plane, 2.7× faster, was 1.2e-5 relative off on 1080p float32)
        target = torch.linalg.vecdot(sources.flatten(-2), self.on_image.to(sources.dtype).flatten(-2))[..., None, None].double()
        scale = torch.where(got != 0, target / torch.where(got != 0, got, torch.ones_like(got)), torch.ones_like(got))
        coarse = coarse * scale.to(sources.dtype)
        if (self.rows, self.cols) == (self.height, self.width) and not (
                torch.is_grad_enabled() and (sources.requires_grad or coarse.requires_grad)):
            return self.near(sources, level, _interpolated_adder(coarse, self.split.factor))
        far = _interpolate(coarse, self.tent.to(sources.dtype))[..., : self.height, : self.width]
        return self.near(sources, level).add_(far)
