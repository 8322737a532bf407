"""Connected components and the compact bright sources (``pipeline/components.py``), against a plain
breadth-first flood fill written here."""

from collections import deque

import pytest
import torch

from torchglare.errors import ParameterError, ShapeError
from torchglare.pipeline.components import compact_components, label_components


def _flood(mask: torch.Tensor) -> list[set]:
    """The 8-connected components of a 2-D bool mask, as sets of (row, col)."""
    h, w = mask.shape
    seen, parts = set(), []
    for r in range(h):
        for c in range(w):
            if not mask[r, c] or (r, c) in seen:
                continue
            part, todo = set(), deque([(r, c)])
            seen.add((r, c))
            while todo:
                y, x = todo.popleft()
                part.add((y, x))
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        q = (y + dy, x + dx)
                        if 0 <= q[0] < h and 0 <= q[1] < w and mask[q] and q not in seen:
                            seen.add(q)
                            todo.append(q)
            parts.append(part)
    return parts


def _partition(labels: torch.Tensor) -> list[set]:
    groups = {}
    for (r, c), v in zip(torch.nonzero(labels >= 0).tolist(), labels[labels >= 0].tolist()):
        groups.setdefault(v, set()).add((r, c))
    return list(groups.values())


@pytest.mark.parametrize("density", [0.2, 0.45, 0.6])
def test_labels_are_the_flood_fills_components(density):
    g = torch.Generator().manual_seed(int(density * 100))
    mask = torch.rand(2, 23, 31, generator=g) < density
    labels = label_components(mask)
    assert bool(((labels >= 0) == mask).all())
    ids = [set(labels[i][labels[i] >= 0].tolist()) for i in range(2)]
    assert not ids[0] & ids[1]  # no component spans two images
    for i in range(2):
        got = sorted(map(sorted, _partition(labels[i])))
        assert got == sorted(map(sorted, _flood(mask[i])))


def test_diagonal_neighbours_join_and_shapes_are_checked():
    mask = torch.zeros(1, 5, 5, dtype=torch.bool)
    mask[0, 0, 0] = mask[0, 1, 1] = mask[0, 2, 2] = True  # a diagonal: one component (8-connected)
    mask[0, 4, 0] = True
    labels = label_components(mask)
    assert len(set(labels[labels >= 0].tolist())) == 2
    with pytest.raises(ShapeError, match="mask"):
        label_components(mask.float())


def test_compact_sources_and_cores_of_large_ones():
    y = torch.full((1, 1, 80, 120), 0.01, dtype=torch.float64)
    y[..., 5:8, 5:8] = 100.0  # a 3×3 lamp: compact at the threshold
    y[..., 30:70, 20:100] = 5.0  # a large lit wall (40×80)...
    y[..., 45:50, 60:64] = 500.0  # ...with a bright bulb on it: compact above 10× the wall's level
    y[..., 0:2, 110:120] = 3.0  # a 2×10 strip: compact (side 10)
    labels = compact_components(y, threshold=1.0, max_size=16)
    lamp, bulb, strip = labels[0, 6, 6], labels[0, 47, 62], labels[0, 1, 115]
    assert int(lamp) >= 0 and int(bulb) >= 0 and int(strip) >= 0
    assert len({int(lamp), int(bulb), int(strip)}) == 3
    assert bool((labels[0, 5:8, 5:8] == lamp).all()) and bool((labels[0, 45:50, 60:64] == bulb).all())
    wall = torch.zeros(80, 120, dtype=torch.bool)
    wall[30:70, 20:100] = True
    wall[45:50, 60:64] = False
    assert bool((labels[0][wall] == -1).all())  # the wall stays an ordinary (convolved) source
    assert int((labels >= 0).sum()) == 9 + 20 + 20
    # a wall whose brightest part is itself too large: nothing compact in it
    flat = y.clone()
    flat[..., 45:50, 60:64] = 5.0
    assert int((compact_components(flat, 1.0, 16)[0][wall] >= 0).sum()) == 0
    with pytest.raises(ParameterError, match="max_size"):
        compact_components(y, 1.0, 0)
    with pytest.raises(ParameterError, match="threshold"):
        compact_components(y, 0.0, 16)


def _compact_reference(y: torch.Tensor, threshold: float, max_size: int, step: float = 10.0) -> list[set]:
    """compact_components' definition by flood fills of the whole image, level by level: a component
    whose bounding box fits ``max_size`` is a source; a larger one is searched again above ``step ×``
    the level, among its own pixels."""
    found, todo = [], [(set(zip(*torch.nonzero(y >= threshold).T.tolist())), threshold)]
    while todo:
        pixels, level = todo.pop()
        mask = torch.zeros_like(y, dtype=torch.bool)
        for p in pixels:
            mask[p] = bool(y[p] >= level)
        for part in _flood(mask):
            rows, cols = [p[0] for p in part], [p[1] for p in part]
            if max(max(rows) - min(rows), max(cols) - min(cols)) + 1 <= max_size:
                found.append(part)
            else:
                todo.append((part, level * step))
    return found


@pytest.mark.parametrize("max_size", [1, 3, 6])
def test_compact_components_equal_level_by_level_flood_fills(max_size):
    """Each large component is searched again within its bounding box only: the sources must be those of
    flood fills over the whole image at every level (nested lamps, neighbouring ones, image borders)."""
    g = torch.Generator().manual_seed(max_size)
    y = torch.rand(2, 1, 21, 27, generator=g, dtype=torch.float64) ** 6 * 3e3
    y[0, 0, 2:12, 3:20] += 20.0  # a large lit area whose cores sit at several levels
    y[0, 0, 4:6, 5:7] += 2e3
    labels = compact_components(y, 1.0, max_size)
    for i in range(2):
        got = sorted(map(sorted, _partition(labels[i])))
        assert got == sorted(map(sorted, _compact_reference(y[i, 0], 1.0, max_size)))
    assert len(set(labels[0][labels[0] >= 0].tolist()) & set(labels[1][labels[1] >= 0].tolist())) == 0
