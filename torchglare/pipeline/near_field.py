"""The near field of the multi-resolution split in float32, with the bright sources' round-off kept off
dark pixels.

A float32 FFT convolution's round-off, about 1e-7 of its largest values, lands on every pixel within
the padded frame: next to 1e5–1e6 cd/m² lamps it swamps a 0.02 cd/m² road (4.5–9.5/255 of display white on
the demo's night scene). Its size follows the peak of the transformed signal, so the light is split
exactly, ``S = S_dim + S_bright`` (``S_dim = min(S, L)``, ``L`` a level set from the scene's dark
pixels, :func:`bright_level`), and the near kernel ``K = K_core + K_ring`` (``K_core`` its central
``(2r_c + 1)²`` square, ``K_ring`` the rest):

    K ⊛ S = K ⊛ S_dim + K_ring ⊛ S_bright + K_core ⊛ S_bright

* the first two in the working dtype at full resolution, their spectra added before the one inverse
  FFT: ``S_dim`` is bounded by ``L``, and ``K_ring`` holds no peak (its L2 norm is 0.4 % of ``K``'s on
  the demo's kernel), so neither term's round-off reaches the dark pixels' level;
* the third, which holds the bright light's peaks, in float64 on the ``b × b`` tiles (``b = 2r_c``) that
  contain a bright pixel, each by an FFT of ``(b + 2r_c)²``, added back at its place.

Where the tiles would cost more than a quarter of the full-resolution FFT (a scene whose bright
pixels are everywhere), or the working dtype is float64, the near field is convolved in float64 at full
resolution instead; a channel with no light above ``L`` skips its bright part's transform, and a call
with none at all is one plain FFT per plane. The same
split serves a whole float32 convolution whose kernel has no smooth far field (the ``fovea`` depiction's
needles reach its edge): without it the demo's night frame came out up to 25/255 of display white off
the float64 result on 7 400 dark pixels. ``benchmarks/pipeline_cost.py`` measures the display error against the float64
full-resolution convolution.
"""

from __future__ import annotations

import itertools

import torch

from ..broadcast import broadcast_shapes
from ..optics.czt import next_fast_len
from .convolve import KernelSpectrum, image_of_spectrum, inverse_on_image, padded_buffer, wrapped_spectrum
from .workspace import Workspace

__all__ = ["BRIGHT_FACTOR", "CORE_RADIUS", "NearField", "bright_level"]

CORE_RADIUS = 16  # r_c: the bright light's core (the Airy core and first rings) convolved in float64
BRIGHT_FACTOR = 1e4  # L = BRIGHT_FACTOR × the geometric mean of the scene's stimulus, per channel
MAX_TILE_FRACTION = 0.25  # beyond this share of the full-resolution FFT's samples, the float64 near field


def bright_level(stimulus: torch.Tensor, factor: float = BRIGHT_FACTOR, floor: float = 1e-6) -> torch.Tensor:
    """``L``: ``factor`` times the geometric mean of ``stimulus`` (values below ``floor`` taken as ``floor``)
    per image and channel, from every 4th row and column. Light above ``L`` is convolved as bright.

    Shape:
        ``(*B, C, H, W)`` → ``(*B, C, 1, 1)``, no gradient.
    """
    with torch.no_grad():
        sample = stimulus[..., ::4, ::4].clamp_min(floor)
        return sample.log().mean((-2, -1), keepdim=True).exp().mul_(factor).to(stimulus.dtype)


def _block_max(plane: torch.Tensor, b: int) -> torch.Tensor:
    """The maximum of each ``b × b`` block of ``plane`` (the last row and column of blocks cut short): each
    band of ``b`` rows reduced over its rows (a strided reduction, one pass), then over the columns of its
    blocks on the ``1/b`` as large result.

    Shape:
        ``(H, W)`` → ``(⌈H/b⌉, ⌈W/b⌉)``.
    """
    h, w = plane.shape
    full = h // b * b
    bands = [plane[:full].unflatten(0, (h // b, b)).amax(1)] if full else []
    if full < h:
        bands.append(plane[full:].amax(0, keepdim=True))
    rows = torch.cat(bands) if len(bands) > 1 else bands[0]
    cols = w // b * b
    out = [rows[:, :cols].unflatten(1, (w // b, b)).amax(2)] if cols else []
    if cols < w:
        out.append(rows[:, cols:].amax(1, keepdim=True))
    return torch.cat(out, dim=1) if len(out) > 1 else out[0]


class NearField:
    """``near ⊛ sources`` for ``height × width`` images, the working dtype ``dtype``; the near kernel given
    in float64 or in ``dtype`` (its spectra prepared once: full and ring in ``dtype``, core in float64 at
    the tile size). The near field of :class:`~torchglare.pipeline.far_field.FarFieldConvolution`, and the
    whole float32 convolution where the kernel has no smooth far field to split off.
    ``split``: the bright/dim split (default: unless ``dtype`` is float64, where one float64 FFT is exact enough).

    Shape:
        ``near``: ``(*, C, M_y, M_x)`` float64, odd sides; call with ``(*B, C, H, W)`` → ``(*B, C, H, W)``.
    """

    def __init__(self, near: torch.Tensor, height: int, width: int, dtype: torch.dtype,
                 core_radius: int = CORE_RADIUS, split: bool | None = None):
        self.height, self.width, self.dtype = int(height), int(width), dtype
        self.full64 = None
        if not (dtype != torch.float64 if split is None else split):
            self.full64 = KernelSpectrum(near.to(torch.float64), self.height, self.width)
            return
        cy, cx = near.shape[-2] // 2, near.shape[-1] // 2
        r = self.core_radius = min(int(core_radius), cy, cx)
        self.full = KernelSpectrum(near.to(dtype), self.height, self.width)
        core = near[..., cy - r : cy + r + 1, cx - r : cx + r + 1].to(torch.float64)
        ring = near[..., cy - self.full.ry : cy + self.full.ry + 1, cx - self.full.rx : cx + self.full.rx + 1].to(dtype, copy=True)
        ry, rx = self.full.ry, self.full.rx
        ring[..., ry - r : ry + r + 1, rx - r : rx + r + 1] = 0
        self.ring = wrapped_spectrum(ring, self.full.padded)
        del ring
        self.tile = 2 * r
        self.tile_fft = next_fast_len(self.tile + 2 * r)
        self.core = torch.fft.rfft2(core, s=(self.tile_fft, self.tile_fft))
        self._near = near  # for the float64 fallback (in its own dtype: a full kernel is not copied), prepared when needed
        self.work = Workspace()  # the padded planes of the parts, reused between calls

    @property
    def nbytes(self) -> int:
        if self.full64 is not None:
            return self.full64.nbytes
        return (self.full.nbytes + sum(t.numel() * t.element_size() for t in (self.ring, self.core, self._near))
                + self.work.nbytes)

    def __call__(self, sources: torch.Tensor, level: torch.Tensor | None = None, add=None) -> torch.Tensor:
        """``level``: ``L`` (:func:`bright_level`, ``(*B, C, 1, 1)``); ``None``: from ``sources`` themselves.
        ``add``: :func:`~torchglare.pipeline.convolve.inverse_on_image`'s hook (outside autograd graphs),
        applied to every channel of the result."""
        if self.full64 is None:
            level = bright_level(sources) if level is None else level
            limit = MAX_TILE_FRACTION * self.full.padded[0] * self.full.padded[1] / self.tile_fft**2
            if torch.is_grad_enabled() and (sources.requires_grad or level.requires_grad):
                parts = self._parts(sources, level)
                tiles = self._tiles(parts[1])
                if tiles.shape[0] <= limit:
                    return self.split(sources, level, tiles, parts, add)
            elif add is None and not bool(torch.gt(sources, level).any()):
                return self.full(sources)  # no light above the level: one plain FFT per plane is exact enough
            else:
                out, tiles = self._by_plane(sources, level, add)
                if tiles.shape[0] <= limit:
                    return self._add_core(out, sources, level, tiles)
                # bright pixels nearly everywhere: this call's float32 result is dropped, float64 from now on
            self.full64 = KernelSpectrum(self._near.to(torch.float64), self.height, self.width)
        out = self.full64(sources.to(torch.float64)).to(sources.dtype)
        if add is not None:
            flat = out.view(-1, *out.shape[-2:])
            for i, idx in enumerate(itertools.product(*(range(n) for n in out.shape[:-2]))):
                add(idx, flat[i], flat[i])
        return out

    def _parts(self, sources: torch.Tensor, level: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(S_dim, S_bright)`` in the FFT's zero-padded inputs (``(*B, C, P_y, P_x)``; their ``H × W``
        corners are the parts): the batched path of :meth:`split` (autograd graphs)."""
        (dim_buf, dim), (bright_buf, bright) = (padded_buffer(sources, self.full.padded) for _ in range(2))
        d = torch.minimum(sources, level)
        dim.copy_(d)
        bright.copy_(sources - d)
        return dim_buf, bright_buf

    def _by_plane(self, sources: torch.Tensor, level: torch.Tensor, add=None) -> tuple[torch.Tensor, torch.Tensor]:
        """``S_dim ⊛ K + S_bright ⊛ K_ring`` outside autograd graphs, one channel at a time from its parts to
        its place in the result: each plane's two padded parts (two buffers of :attr:`work`, their margins
        zero), their spectra, product and inverse (:func:`~torchglare.pipeline.convolve.inverse_on_image`'s
        steps). Per plane the temporaries (11 MB for 1080p) are below glibc's mmap threshold, so they are
        reused from the heap without page faults or copies; batched, they were 44 MB mappings. The tiles
        that hold a bright pixel are found on each plane's bright part while it is at hand.

        Shape:
            ``sources`` ``(*B, C, H, W)``, ``level`` ``(*B, C, 1, 1)`` → ``((*B, C, H, W), tiles (T, 3))``
            (:meth:`_tiles`).
        """
        h, w = self.height, self.width
        full = self.full
        lead = broadcast_shapes(sources.shape[:-2], full.spectrum.shape[:-2])
        kernel, ring = (torch.broadcast_to(t, (*lead, *t.shape[-2:])) for t in (full.spectrum, self.ring))
        src = torch.broadcast_to(sources, (*lead, h, w))
        lev = torch.broadcast_to(level, (*lead, 1, 1))
        first = sources.reshape(-1, h, w)[0]
        keys = [(name, full.padded, sources.dtype, sources.device) for name in ("dim plane", "bright plane")]
        dim_buf, bright_buf = (self.work.take(k, lambda: padded_buffer(first, full.padded)[0]) for k in keys)
        dim, bright = dim_buf[:h, :w], bright_buf[:h, :w]
        out = torch.empty(*lead, h, w, dtype=sources.dtype, device=sources.device)
        b = self.tile
        peaks = torch.empty(*lead, -(-h // b), -(-w // b), dtype=torch.bool, device=sources.device)
        # planes in order, each op over all threads: on the idle 2-core machine 15-25 % faster than planes side
        # by side on single-threaded workers (which win by 25-45 % when the other core is busy)
        for idx in itertools.product(*(range(n) for n in lead)):
            torch.minimum(src[idx], lev[idx], out=dim)
            torch.sub(src[idx], dim, out=bright)
            peaks[idx] = _block_max(bright, b) > 0
            spec = torch.fft.rfft2(dim_buf).mul_(kernel[idx])
            if bool(peaks[idx].any()):  # no light above the level: its transform is zero, not taken
                spec.addcmul_(torch.fft.rfft2(bright_buf), ring[idx])
            image = image_of_spectrum(spec, full.padded, h, w)
            del spec
            if add is None:
                out[idx].copy_(image)
            else:
                add(idx, out[idx], image)
        for k, buf in zip(keys, (dim_buf, bright_buf)):
            self.work.give(k, buf)
        return out, peaks.reshape(-1, *peaks.shape[-3:]).any(-3).nonzero()

    def _add_core(self, out: torch.Tensor, sources: torch.Tensor, level: torch.Tensor, tiles: torch.Tensor) -> torch.Tensor:
        """``out + S_bright ⊛ K_core`` in float64 on ``tiles`` (``S_bright = max(S − L, 0)`` read on the tiles)."""
        if tiles.shape[0] == 0:
            return out
        lead = out.shape[:-3]
        flat_out = out.reshape(-1, *out.shape[-3:])
        src = torch.broadcast_to(sources, out.shape).reshape(-1, *out.shape[-3:])
        lev = torch.broadcast_to(level, (*out.shape[:-2], 1, 1)).reshape(-1, out.shape[-3], 1, 1)
        blocks = self._gather(src, tiles, 0, self.tile)
        blocks = (blocks.to(torch.float64) - lev[tiles[:, 0]].to(torch.float64)).clamp_min_(0.0)
        return self._spread_tiles(flat_out, blocks, tiles).reshape(*lead, *out.shape[-3:])

    def _window(self, tiles: torch.Tensor, start: int, size: int):
        """Rows and columns ``(T, size)`` of each tile's window from ``start`` pixels after its corner, and
        ``(T, size, size)`` where the window lies on the image."""
        b, dev = self.tile, tiles.device
        step = torch.arange(size, device=dev) + start
        rows, cols = tiles[:, 1:2] * b + step, tiles[:, 2:3] * b + step
        inside = ((rows >= 0) & (rows < self.height))[:, :, None] & ((cols >= 0) & (cols < self.width))[:, None, :]
        return rows.clamp(0, self.height - 1), cols.clamp(0, self.width - 1), inside

    def _gather(self, flat: torch.Tensor, tiles: torch.Tensor, start: int, size: int) -> torch.Tensor:
        """``(T, C, size, size)``: each tile's window of ``flat`` ``(N, C, H, W)`` (zero off the image), in one gather."""
        rows, cols, inside = self._window(tiles, start, size)
        got = flat[tiles[:, 0, None, None], :, rows[:, :, None], cols[:, None, :]]  # (T, size, size, C)
        return (got * inside[..., None]).movedim(-1, 1)

    def _spread_tiles(self, flat_out: torch.Tensor, blocks: torch.Tensor, tiles: torch.Tensor) -> torch.Tensor:
        """``flat_out`` ``(N, C, H, W)`` plus the float64 ``blocks`` ``(T, C, b, b)`` convolved with the core,
        each added at its tile's place (the tile's output starts ``r`` pixels before it), in one scatter."""
        b, r, n = self.tile, self.core_radius, self.tile_fft
        core = self.core.reshape(-1, *self.core.shape[-3:])
        if core.shape[0] > 1:  # per-image kernels: each tile's own
            core = core[tiles[:, 0]]
        size = b + 2 * r
        spread = torch.fft.irfft2(torch.fft.rfft2(blocks, s=(n, n)) * core, s=(n, n))[..., :size, :size]
        spread = spread.to(flat_out.dtype)
        windows = _tile_windows(tiles.tolist(), b, r, size, self.height, self.width)
        if torch.is_grad_enabled() and (spread.requires_grad or flat_out.requires_grad):
            # recorded slice by slice, each window's add copied the whole output in backward (O(T) frames)
            return flat_out + _PlacedTiles.apply(spread, windows, tuple(flat_out.shape))
        return _place_tiles(flat_out, spread, windows)

    def _tiles(self, bright: torch.Tensor) -> torch.Tensor:
        """``(T, 3)``: (flat batch index, tile row, tile column) of the tiles where ``bright`` (the light above
        the level, or a mask of it; its ``H × W`` corner if larger) is not zero."""
        bright = bright[..., : self.height, : self.width].detach()
        any_channel = bright.reshape(-1, *bright.shape[-3:]).amax(-3)
        return torch.stack([_block_max(plane, self.tile) for plane in any_channel]).gt(0).nonzero()

    def split(self, sources: torch.Tensor, level: torch.Tensor, tiles: torch.Tensor | None = None,
              parts: tuple[torch.Tensor, torch.Tensor] | None = None, add=None) -> torch.Tensor:
        """``S_dim ⊛ K + S_bright ⊛ K_ring`` in the sources' dtype plus ``S_bright ⊛ K_core`` in float64 on
        ``tiles`` (all that hold a light above ``level`` where ``None``); ``parts``: :meth:`_parts`' padded
        ``(S_dim, S_bright)`` if known; ``add``: see :meth:`__call__`."""
        dim, bright = parts if parts is not None else self._parts(sources, level)
        if tiles is None:
            tiles = self._tiles(bright)
        h, w = self.height, self.width
        full = self.full
        terms = [(torch.fft.rfft2(dim), full.spectrum), (torch.fft.rfft2(bright), self.ring)]
        out = inverse_on_image(terms, full.padded, h, w, add)
        if tiles.shape[0] == 0:
            return out
        bright = bright[..., :h, :w]
        lead = out.shape[:-3]
        flat_out, flat_bright = out.reshape(-1, *out.shape[-3:]), bright.reshape(-1, *bright.shape[-3:])
        blocks = self._gather(flat_bright, tiles, 0, self.tile).to(torch.float64)
        return self._spread_tiles(flat_out, blocks, tiles).reshape(*lead, *out.shape[-3:])


def _tile_windows(tiles: list, b: int, r: int, size: int, h: int, w: int) -> list[tuple[int, ...]]:
    """Per tile ``(i, ty, tx)``: its image and the window ``ys:ye, xs:xe`` its ``size²`` output covers on the
    image (it starts ``r`` pixels before the tile), and where that window starts in the output."""
    out = []
    for i, ty, tx in tiles:
        y0, x0 = ty * b - r, tx * b - r
        ys, xs, ye, xe = max(y0, 0), max(x0, 0), min(y0 + size, h), min(x0 + size, w)
        out.append((i, ys, ye, xs, xe, ys - y0, xs - x0))
    return out


def _place_tiles(flat_out: torch.Tensor, spread: torch.Tensor, windows) -> torch.Tensor:
    """``flat_out`` plus each tile's ``spread`` at its window, in place."""
    # the windows overlap: added one by one (an accumulating index_put_ of them all is 4× slower on the CPU)
    for k, (i, ys, ye, xs, xe, oy, ox) in enumerate(windows):
        flat_out[i, :, ys:ye, xs:xe] += spread[k, :, oy : oy + ye - ys, ox : ox + xe - xs]
    return flat_out


class _PlacedTiles(torch.autograd.Function):
    """The tiles' ``spread`` placed on a zero image of ``shape``; its gradient is the output gradient's
    windows (one small copy per tile), whatever the number of tiles."""

    @staticmethod
    def forward(ctx, spread, windows, shape):
        ctx.windows, ctx.size = windows, spread.shape[-2:]
        return _place_tiles(spread.new_zeros(shape), spread, windows)

    @staticmethod
    def backward(ctx, grad):
        out = grad.new_zeros(len(ctx.windows), grad.shape[1], *ctx.size)
        for k, (i, ys, ye, xs, xe, oy, ox) in enumerate(ctx.windows):
            out[k, :, oy : oy + ye - ys, ox : ox + xe - xs] = grad[i, :, ys:ye, xs:xe]
        return out, None, None
