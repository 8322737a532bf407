"""``sources="points"``: each compact bright source's glare pattern placed around its centre, as the
paper places its patterns around the lights (Sec. 7.3), while the source keeps its own shape.

Convolving a source ``w`` pixels wide sums ``w²`` shifted copies of the pattern: at radius ``r`` the
needles, a few pixels apart, are averaged over an arc of about ``w`` pixels and the glare shows as a
soft glow. For a compact source (:func:`~torchglare.pipeline.components.compact_components`) with
light ``S`` (all its pixels) and total light ``P`` put on its light-weighted centroid (bilinear, four
pixels), the kernel is split by a radial blend ``b(r)`` (1 inside ``r₁``, a cos² fall to 0 at ``r₂``):

    K ⊛ S  →  K ⊛ P + (b·K) ⊛ (S − P)  =  (b·K) ⊛ S + ((1 − b)·K) ⊛ P

so inside ``r₁`` the glare is the exact convolution of the source's pixels, beyond ``r₂`` the whole
pattern of a point carrying the source's light, needles unaveraged. The sources are grouped by size
(bounding-box side up to 1, 2, 4, 8, … pixels); a group of side ``s`` has ``r₁ = ⌈s/2⌉ + 1`` and
``r₂ = 2r₁`` (:func:`blend_radii`). Each channel's total is unchanged (``Σ P = Σ S``). ``K ⊛ P`` is
made in float64 by the caller (:func:`~torchglare.pipeline.add_glare`): a few points stamped kernel by
kernel (:meth:`PointSources.stamp`), many convolved with the rest of the light; ``(b·K) ⊛ (S − P)``,
nonzero within ``r₂`` of a compact source only, in float64 on one tile per source. The components are
found on the CPU (:mod:`scipy.ndimage`): a GPU image's luminance is copied to the host once per call.

Differentiable in the light (the centroids and the labels are held fixed for a call).
"""

from __future__ import annotations

import math

import torch

from .components import compact_components
from ..optics.czt import next_fast_len

__all__ = ["PointSources", "POINT_SIZE", "blend_radii"]

POINT_SIZE = 64  # a source at most this many pixels on a side is drawn as a point


def blend_radii(side: int) -> tuple[int, int]:
    """``(r₁, r₂)`` in pixels for compact sources up to ``side`` pixels on a side."""
    r1 = math.ceil(side / 2) + 1
    return r1, 2 * r1


def _blended(kernels: torch.Tensor, r1: int, r2: int) -> torch.Tensor:
    """``b·K`` on the central ``(2r₂ + 1)²`` samples of ``kernels`` (float64; ``r₂`` at most the kernel's radius)."""
    c = kernels.shape[-1] // 2
    r2 = min(r2, c)
    core = kernels[..., c - r2 : c + r2 + 1, c - r2 : c + r2 + 1].to(torch.float64)
    axis = torch.arange(-r2, r2 + 1, dtype=torch.float64, device=kernels.device)
    r = torch.hypot(axis[:, None], axis[None, :])
    t = ((r - r1) / max(r2 - r1, 1)).clamp(0.0, 1.0)
    return core * torch.cos(0.5 * math.pi * t) ** 2


def _tile_convolve(tiles: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """``tiles ⊛ kernel`` for tiles whose light lies at least the kernel's radius ``r`` inside their
    border: the linear convolution fits the tile, so one circular FFT of the tile's size (no padding by
    the kernel) is exact.

    Shape:
        ``tiles``: ``(n, C, t, t)``; ``kernel``: ``(C, 2r + 1, 2r + 1)`` or per tile ``(n, C, 2r + 1, 2r + 1)``,
        ``2r + 1 ≤ t`` → ``(n, C, t, t)``.
    """
    t, r = tiles.shape[-1], kernel.shape[-1] // 2
    size = next_fast_len(t)
    wrapped = torch.zeros(*kernel.shape[:-2], size, size, dtype=kernel.dtype, device=kernel.device)
    wrapped[..., : 2 * r + 1, : 2 * r + 1] = kernel
    wrapped = torch.roll(wrapped, (-r, -r), dims=(-2, -1))  # the kernel's centre on sample 0
    out = torch.fft.irfft2(torch.fft.rfft2(tiles, s=(size, size)) * torch.fft.rfft2(wrapped), s=(size, size))
    return out[..., :t, :t]


class PointSources:
    """The compact sources of one call and their split (module docstring).

    Args:
        luminance: ``(B, 1, H, W)`` photopic luminance, cd/m² (sets the sources and their centroids).
        threshold: the glare sources' threshold, cd/m².
        max_size: the largest side, in pixels, of a source drawn as a point.

    ``count`` is the number of compact sources; ``reach`` the largest ``r₂`` (pixels).
    """

    def __init__(self, luminance: torch.Tensor, threshold: float, max_size: int = POINT_SIZE):
        labels = compact_components(luminance, threshold, max_size)
        b, _, h, w = luminance.shape
        self.shape = (b, h, w)
        flat = labels.reshape(-1)
        self.pixels = (flat >= 0).nonzero().squeeze(1)
        _, self.owner = torch.unique(flat[self.pixels], return_inverse=True)
        self.count = n = int(self.owner.max()) + 1 if self.pixels.numel() else 0
        self.reach = 0
        if n == 0:
            return
        dev = luminance.device
        self.batch = self.pixels // (h * w)
        self.rows, self.cols = (self.pixels % (h * w)) // w, self.pixels % w
        weight = luminance.detach().reshape(-1)[self.pixels].to(torch.float64)
        total = torch.zeros(n, dtype=torch.float64, device=dev).index_add_(0, self.owner, weight)
        cy = torch.zeros_like(total).index_add_(0, self.owner, weight * self.rows) / total
        cx = torch.zeros_like(total).index_add_(0, self.owner, weight * self.cols) / total

        def extreme(values, how):
            start = torch.full((n,), -1 if how == "amax" else h + w, dtype=torch.int64, device=dev)
            return start.scatter_reduce(0, self.owner, values, how)

        self.top, self.left = extreme(self.rows, "amin"), extreme(self.cols, "amin")
        side = torch.maximum(extreme(self.rows, "amax") - self.top, extreme(self.cols, "amax") - self.left) + 1
        self.group = torch.ceil(torch.log2(side.double())).long()  # sides up to 1, 2, 4, 8, … pixels
        self.image = extreme(self.batch, "amax")
        self.reach = blend_radii(2 ** int(self.group.max()))[1]
        y0, x0 = cy.floor(), cx.floor()
        fy, fx = cy - y0, cx - x0
        rows = torch.stack([y0, y0, y0 + 1, y0 + 1]).long().clamp_max(h - 1)
        cols = torch.stack([x0, x0 + 1, x0, x0 + 1]).long().clamp_max(w - 1)
        self.splat = (rows, cols, torch.stack([(1 - fy) * (1 - fx), (1 - fy) * fx, fy * (1 - fx), fy * fx]))

    def collapse(self, sources: torch.Tensor, kernels: torch.Tensor):
        """``(rest, share, near)``: the sources without the compact ones; each compact one's light on the
        four pixels around its centroid, ``(4, n, C)`` float64 (:meth:`with_light` and :meth:`stamp` turn it
        into ``P`` and ``K ⊛ P``); and ``(b·K) ⊛ (S − P)`` as ``(index, values)`` pairs for :meth:`add`.
        The glare is ``K ⊛ rest + K ⊛ P + near``. Without compact sources: ``(sources, None, None)``.

        Shape:
            ``sources``: ``(B, C, H, W)``; ``kernels``: ``(C, M, M)`` or per image ``(B, C, M, M)`` (their
            central ``(2·reach + 1)²`` samples are used).
        """
        if self.count == 0:
            return sources, None, None
        c = sources.shape[1]
        values = sources[self.batch, :, self.rows, self.cols]  # (K, C)
        flux = sources.new_zeros(self.count, c, dtype=torch.float64).index_add(0, self.owner, values.to(torch.float64))
        share = self.splat[2][..., None] * flux  # (4, n, C)
        last = sources.permute(0, 2, 3, 1)  # (B, H, W, C): one index per pixel, the channels along
        rest = last.index_put((self.batch, self.rows, self.cols), torch.zeros_like(values)).permute(0, 3, 1, 2)
        near = [self._near(g, values.to(torch.float64), share, kernels) for g in torch.unique(self.group).tolist()]
        return rest, share, near

    def with_light(self, rest: torch.Tensor, share: torch.Tensor) -> torch.Tensor:
        """``rest + P``: the compact sources' light put back on their centroids' four pixels, in ``rest``'s
        dtype; in place outside autograd graphs (``rest`` is :meth:`collapse`'s own), else a new tensor.

        Shape:
            ``rest``: ``(B, C, H, W)``; ``share``: ``(4, n, C)`` → ``(B, C, H, W)``.
        """
        rows, cols, _ = self.splat
        c = rest.shape[1]
        image = self.image_index().reshape(-1, 1)
        index = (image, torch.arange(c, device=rest.device), rows.reshape(-1, 1), cols.reshape(-1, 1))
        values = share.reshape(-1, c).to(rest.dtype)
        if torch.is_grad_enabled() and (rest.requires_grad or values.requires_grad):
            return rest.index_put(index, values, accumulate=True)
        return rest.index_put_(index, values, accumulate=True)

    def image_index(self) -> torch.Tensor:
        """``(4, n)``: the image of each of the four splat pixels of each source."""
        return self.image.expand(4, self.count)

    def stamp_size(self, kernel_side: int, channels: int) -> int:
        """Samples :meth:`stamp` handles at once for kernels ``kernel_side`` wide (its cost, and its memory)."""
        return 4 * self.count * channels * kernel_side**2

    def stamp(self, share: torch.Tensor, kernels: torch.Tensor) -> torch.Tensor:
        """``K ⊛ P`` by adding a kernel per splat pixel (float64, no FFT and no round-off beyond the adds;
        cheaper than a convolution for a few points): each kernel, scaled by its pixel's light, added to
        the window it covers as one slice (the part off the image dropped). ``kernels``: ``(C, M, M)`` or
        per image ``(B, C, M, M)``. A gradient to the light (not to the kernels) is the windows' dot
        products with the output's gradient (:class:`_Stamp`): recorded slice by slice, each slice's
        backward copied the whole output (RandomGlare's forward+backward took 6× its forward).

        Shape:
            ``(B, C, H, W)`` float64.
        """
        light = share.reshape(-1, kernels.shape[-3]).to(torch.float64)
        k = kernels.to(torch.float64)
        windows = self._windows(k.shape[-1])
        if torch.is_grad_enabled() and light.requires_grad and not k.requires_grad:
            return _Stamp.apply(light, k.detach(), windows, self.shape)
        return _stamp(light, k, windows, self.shape)

    def _windows(self, m: int) -> list[tuple[int, int, int, int, int, int, int]]:
        """Per splat pixel: its image and the window ``ys:ye, xs:xe`` its kernel covers on the image, and the
        kernel's first row and column there."""
        b, h, w = self.shape
        rows, cols, _ = self.splat
        r = m // 2
        out = []
        for i, y, x in zip(self.image_index().reshape(-1).tolist(), rows.reshape(-1).tolist(), cols.reshape(-1).tolist()):
            ys, ye, xs, xe = max(y - r, 0), min(y + r + 1, h), max(x - r, 0), min(x + r + 1, w)
            out.append((i, ys, ye, xs, xe, ys - (y - r), xs - (x - r)))
        return out

    @staticmethod
    def add(spread: torch.Tensor, near) -> torch.Tensor:
        """``spread + near`` (``spread``: ``(B, C, H, W)``, the caller's own, contiguous or channels-last): in
        place outside autograd graphs, per image by one ``index_add_`` along its pixels; else a new tensor."""
        b, c = spread.shape[:2]
        image = torch.cat([i for (i, _), _ in near])
        pixel = torch.cat([p for (_, p), _ in near])
        values = torch.cat([v for _, v in near]).to(spread.dtype)
        if torch.is_grad_enabled() and (spread.requires_grad or values.requires_grad):
            channels = torch.arange(c, device=spread.device)
            flat = spread.reshape(b, c, -1).index_put((image[:, None], channels, pixel[:, None]), values, accumulate=True)
            return flat.view(spread.shape)
        flat = spread.view(b, c, -1)
        for i in (range(b) if b > 1 else (0,)):
            mine = slice(None) if b == 1 else image == i
            flat[i].index_add_(1, pixel[mine], values[mine].T)
        return spread

    def _near(self, group: int, values, share, kernels):
        """``(b·K) ⊛ (S − P)`` of the sources of one size group, each by a float64 FFT on its own tile:
        ``((image, pixel), values)`` of the tiles' samples that fall on the image, values ``(K, C)``."""
        r1, r2 = blend_radii(2**group)
        blended = _blended(kernels, r1, r2)
        r2 = blended.shape[-1] // 2
        chosen = self.group == group
        if blended.ndim == 4:  # per-image kernels: each tile its image's
            blended = blended[self.image[chosen]]
        index = torch.cumsum(chosen, 0) - 1  # the sources of the group, numbered 0…
        n, c, t = int(chosen.sum()), values.shape[-1], 2**group + 1 + 2 * r2  # + 1: the splat's lower-right pixels
        top, left = self.top[chosen], self.left[chosen]
        own = chosen[self.owner]
        k = index[self.owner[own]]
        tile = values.new_zeros(n * t * t, c)
        tile.index_add_(0, (k * t + self.rows[own] - top[k] + r2) * t + self.cols[own] - left[k] + r2, values[own])
        rows, cols, _ = self.splat
        who = torch.arange(n, device=values.device)
        tile.index_add_(0, ((who * t + rows[:, chosen] - top + r2) * t + cols[:, chosen] - left + r2).reshape(-1),
                        -share[:, chosen].reshape(-1, c))
        spread = _tile_convolve(tile.view(n, t, t, c).permute(0, 3, 1, 2), blended)  # (n, C, t, t): all of it
        h, w = self.shape[1:]
        span = torch.arange(t, device=values.device) - r2
        ty = (top[:, None] + span)[:, :, None].expand(n, t, t)
        tx = (left[:, None] + span)[:, None, :].expand(n, t, t)
        inside = (ty >= 0) & (ty < h) & (tx >= 0) & (tx < w)
        img = self.image[chosen][:, None, None].expand(n, t, t)
        return (img[inside], (ty * w + tx)[inside]), spread.permute(0, 2, 3, 1)[inside]


def _stamp(light: torch.Tensor, k: torch.Tensor, windows, shape) -> torch.Tensor:
    """:meth:`PointSources.stamp`'s sum: ``light`` ``(P, C)``, ``k`` ``(C, M, M)`` or ``(B, C, M, M)``."""
    b, h, w = shape
    out = light.new_zeros(b, k.shape[-3], h, w)
    for (i, ys, ye, xs, xe, ky, kx), v in zip(windows, light.unbind(0)):
        kernel = k[i] if k.ndim == 4 else k
        out[i, :, ys:ye, xs:xe] += v[:, None, None] * kernel[:, ky : ky + ye - ys, kx : kx + xe - xs]
    return out


class _Stamp(torch.autograd.Function):
    """:func:`_stamp`, linear in the light: the gradient of a point's light in channel ``c`` is its kernel
    window's dot product with the output's gradient there (one small reduction per point)."""

    @staticmethod
    def forward(ctx, light, k, windows, shape):
        ctx.save_for_backward(k)
        ctx.windows = windows
        return _stamp(light, k, windows, shape)

    @staticmethod
    def backward(ctx, grad):
        (k,) = ctx.saved_tensors
        rows = []
        for i, ys, ye, xs, xe, ky, kx in ctx.windows:
            kernel = k[i] if k.ndim == 4 else k
            window = kernel[:, ky : ky + ye - ys, kx : kx + xe - xs]
            rows.append(torch.linalg.vecdot(grad[i, :, ys:ye, xs:xe].flatten(-2), window.flatten(-2)))
        return torch.stack(rows) if rows else grad.new_zeros(0, k.shape[-3]), None, None, None
