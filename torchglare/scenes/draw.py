"""A small anti-aliased canvas for procedural scenes, in luminance units (linear RGB, cd/m²).

Coordinates are resolution independent: ``x`` and ``y`` are measured in image heights from the
top-left corner (``x`` in ``[0, W/H]``, ``y`` in ``[0, 1]``, ``y`` pointing down), so a scene drawn
at 960×540 and at 1920×1080 holds the same shapes. Pixel ``(row i, column j)`` has its centre at
``x = (j + ½)/H``, ``y = (i + ½)/H``. Shapes are painted with their area coverage (from a signed
distance, one pixel wide) over a bounding box, so drawing cost scales with the shape's size.
Everything is computed in float64 on the CPU (bitwise reproducible); the caller casts at the end.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from ..validation import integer

__all__ = ["Canvas", "rgb_of", "luminance_row"]


def luminance_row(colourspace: str = "sRGB") -> torch.Tensor:
    """The ``(3,)`` float64 weights of linear RGB → photopic luminance Y (colour-science's matrix)."""
    from ..colorimetry import colour  # colour-science without its plotting stack

    return torch.as_tensor(colour.RGB_COLOURSPACES[colourspace].matrix_RGB_to_XYZ[1], dtype=torch.float64)


def rgb_of(luminance: float, chroma=(1.0, 1.0, 1.0), weights: torch.Tensor | None = None) -> torch.Tensor:
    """Linear sRGB ``(3,)`` with the hue of ``chroma`` (any positive RGB triple) and luminance ``luminance`` cd/m².

    ``weights``: the RGB → Y row (default :func:`luminance_row`), to skip its look-up in loops.
    """
    w = luminance_row() if weights is None else weights
    c = torch.as_tensor(chroma, dtype=torch.float64)
    return c * (float(luminance) / float(w @ c))


class Canvas:
    """An RGB image being painted: ``(3, H, W)`` float64 linear RGB in cd/m², on the CPU.

    Args:
        height, width: pixels (≥ 8 each).
    """

    def __init__(self, height: int, width: int) -> None:
        for name, v in (("height", height), ("width", width)):
            integer(v, name, minimum=8, what="an integer of at least 8 pixels")
        self.height, self.width = int(height), int(width)
        self.aspect = self.width / self.height
        self.pixel = 1.0 / self.height
        self.image = torch.zeros(3, self.height, self.width, dtype=torch.float64)

    # ---- coordinates -------------------------------------------------------------------------
    def to_pixels(self, x: float, y: float) -> tuple[float, float]:
        """``(column, row)`` pixel coordinates of the point ``(x, y)`` (pixel centres at integers)."""
        return x * self.height - 0.5, y * self.height - 0.5

    def box(self, x0: float, y0: float, x1: float, y1: float):
        """Row and column slices covering ``[x0, x1] × [y0, y1]`` plus one pixel, and their centres."""
        h = self.height
        c0, c1 = max(0, math.floor(x0 * h) - 1), min(self.width, math.ceil(x1 * h) + 1)
        r0, r1 = max(0, math.floor(y0 * h) - 1), min(self.height, math.ceil(y1 * h) + 1)
        if c0 >= c1 or r0 >= r1:
            return None
        xs = (torch.arange(c0, c1, dtype=torch.float64) + 0.5) / h
        ys = (torch.arange(r0, r1, dtype=torch.float64) + 0.5) / h
        return (slice(r0, r1), slice(c0, c1)), xs[None, :], ys[:, None]

    def _coverage(self, distance: torch.Tensor) -> torch.Tensor:
        """Area coverage of a pixel whose centre is ``distance`` (image heights, < 0 inside) from an edge."""
        return (0.5 - distance / self.pixel).clamp(0.0, 1.0)

    # ---- painting ----------------------------------------------------------------------------
    def paint(self, where, coverage: torch.Tensor, colour) -> None:
        """Composite ``colour`` (``(3,)`` or ``(3, h, w)``) over the pixels ``where`` with ``coverage``."""
        colour = torch.as_tensor(colour, dtype=torch.float64)
        if colour.ndim == 1:
            colour = colour[:, None, None]
        region = self.image[(slice(None), *where)]
        region.mul_(1.0 - coverage).add_(colour * coverage)

    def fill(self, colour_of_y) -> None:
        """Fill the whole image with ``colour_of_y(y)``: a function of the row coordinate ``(H, 1)`` → ``(3, H, 1)``."""
        ys = (torch.arange(self.height, dtype=torch.float64) + 0.5) / self.height
        self.image[:] = colour_of_y(ys[:, None]).expand(3, self.height, self.width)

    def disc(self, cx: float, cy: float, radius: float, colour, *, exact_area: bool = False) -> float:
        """Paint a disc; returns its area in pixels.

        With ``exact_area`` the coverage is rescaled so that it sums to ``π r²`` pixels (for light
        sources, whose glare is proportional to their area, also when they are smaller than a pixel).
        """
        box = self.box(cx - radius, cy - radius, cx + radius, cy + radius)
        area = math.pi * (radius * self.height) ** 2
        if box is None:
            return 0.0
        where, xs, ys = box
        if exact_area and radius * self.height < 0.75:
            # smaller than a pixel: its area split over the four nearest pixels (bilinear weights)
            px, py = self.to_pixels(cx, cy)
            fx, fy = px - math.floor(px), py - math.floor(py)
            cols = (xs[0] * self.height - 0.5 - math.floor(px)).round()
            rows = (ys[:, 0] * self.height - 0.5 - math.floor(py)).round()
            wx = (cols == 0).double() * (1 - fx) + (cols == 1).double() * fx
            wy = (rows == 0).double() * (1 - fy) + (rows == 1).double() * fy
            cov = wy[:, None] * wx[None, :] * area
        else:
            d = torch.sqrt((xs - cx) ** 2 + (ys - cy) ** 2) - radius
            cov = self._coverage(d)
            if exact_area and float(cov.sum()) > 0:
                cov = (cov * (area / float(cov.sum()))).clamp(max=1.0)
        self.paint(where, cov, colour)
        return area

    def ellipse(self, cx: float, cy: float, rx: float, ry: float, colour) -> None:
        """Paint an axis-aligned ellipse (approximate one-pixel anti-aliasing)."""
        box = self.box(cx - rx, cy - ry, cx + rx, cy + ry)
        if box is None:
            return
        where, xs, ys = box
        q = torch.sqrt(((xs - cx) / rx) ** 2 + ((ys - cy) / ry) ** 2)
        self.paint(where, self._coverage((q - 1.0) * min(rx, ry)), colour)

    def polygon(self, points, colour) -> None:
        """Paint a convex polygon given by its corners ``[(x, y), ...]`` in either winding order."""
        pts = [(float(x), float(y)) for x, y in points]
        box = self.box(min(p[0] for p in pts), min(p[1] for p in pts), max(p[0] for p in pts), max(p[1] for p in pts))
        if box is None:
            return
        where, xs, ys = box
        sign = 1.0 if _signed_area(pts) > 0 else -1.0
        d = torch.full((ys.shape[0], xs.shape[1]), -math.inf, dtype=torch.float64)
        for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1]):
            nx, ny = (y1 - y0), -(x1 - x0)
            norm = math.hypot(nx, ny)
            if norm == 0:
                continue
            nx, ny = sign * nx / norm, sign * ny / norm  # outward normal
            d = torch.maximum(d, (xs - x0) * nx + (ys - y0) * ny, out=d)
        self.paint(where, self._coverage(d), colour)

    def rect(self, x0: float, y0: float, x1: float, y1: float, colour) -> None:
        """Paint an axis-aligned rectangle."""
        self.polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], colour)

    def glow(self, cx: float, cy: float, sigma_x: float, sigma_y: float, colour, *, extent: float = 3.0) -> None:
        """Add (not composite) a Gaussian patch of peak ``colour`` (e.g. a pool of light on the road)."""
        box = self.box(cx - extent * sigma_x, cy - extent * sigma_y, cx + extent * sigma_x, cy + extent * sigma_y)
        if box is None:
            return
        where, xs, ys = box
        g = torch.exp(-0.5 * (((xs - cx) / sigma_x) ** 2 + ((ys - cy) / sigma_y) ** 2))
        colour = torch.as_tensor(colour, dtype=torch.float64)[:, None, None]
        self.image[(slice(None), *where)].add_(colour * g)

    def multiply(self, factor: torch.Tensor, where=None) -> None:
        """Multiply the pixels ``where`` (default all) by ``factor`` (broadcasting ``(h, w)``)."""
        region = self.image if where is None else self.image[(slice(None), *where)]
        region.mul_(factor)

    def noise(self, rng: np.random.Generator, cells: int, amplitude: float) -> torch.Tensor:
        """Smooth value noise ``1 + amplitude·n`` of ``cells`` cells per image height, ``(H, W)``.

        Drawn on a grid fixed in image heights, so it looks the same at any resolution.
        """
        gw = math.ceil(cells * self.aspect) + 2
        grid = torch.from_numpy(rng.uniform(-1.0, 1.0, size=(1, 1, cells + 2, gw)))
        out = torch.nn.functional.interpolate(grid, size=(self.height, round(self.height * gw / (cells + 2))),
                                              mode="bicubic", align_corners=False)[0, 0, :, : self.width]
        if out.shape[1] < self.width:  # rounding of the width; pad with the last column
            out = torch.cat([out, out[:, -1:].expand(-1, self.width - out.shape[1])], dim=1)
        return 1.0 + amplitude * out


def _signed_area(pts: list[tuple[float, float]]) -> float:
    return 0.5 * sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1]))

