"""Grid.radial (quadrant in row blocks, mirrored by flips) equals a direct evaluation of fn(x² + y²)."""

import pytest
import torch

from torchglare import optics


@pytest.mark.parametrize("n", [1, 2, 5, 8, 9, 64, 65])
@pytest.mark.parametrize("rows, work", [(None, None), (1, {}), (3, {})])
def test_radial_equals_direct_evaluation(n, rows, work):
    g = optics.Grid(n, n * 1e-5)
    fn = lambda s: torch.stack([torch.cos(s * 1e9), s * 2 + 1] * 2)  # noqa: E731 - leading axes, any values
    direct = fn(g.radius2())  # (4, n, n), every sample evaluated
    got = g.radial(fn, rows=rows, work=work)
    assert torch.equal(got, direct)
    if work is not None:  # the buffers are reused by the next call of the same shape
        again = g.radial(lambda s: fn(s) * 3, rows=rows, work=work)
        assert again.data_ptr() == got.data_ptr() and torch.allclose(again, 3 * direct)


@pytest.mark.parametrize("n", [1, 2, 5, 8, 9, 64, 65])
def test_radial_rows_are_the_rows_of_the_radial_map(n):
    g = optics.Grid(n, n * 1e-5)
    fn = lambda s: torch.stack([torch.cos(s * 1e9), s * 2 + 1])  # noqa: E731
    direct = fn(g.radius2())
    c = g.centre
    for first, stop in [(0, 1), (0, c + 1), (1, c + 1), (c // 2, c + 1)]:
        if first >= stop:
            continue
        got = g.radial_rows(fn, first, stop)
        assert got.shape == (2, stop - first, n)
        below = [c + i for i in range(first, stop) if c + i < n]  # offsets +i
        assert torch.equal(got[:, : len(below)], direct[:, below])
        above = [c - i for i in range(first, stop)]  # offsets −i share the rows
        assert torch.equal(got, direct[:, above])
