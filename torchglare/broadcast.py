"""Broadcasting of tensor shapes without importing ``torch._refs``.

``torch.broadcast_shapes`` imports ``torch._refs`` (and with it sympy) on its first call: 0.3–0.5 s
of every process's first PSF or convolution, the command line's start-up included. The rule is
NumPy's: shapes are aligned at their last axis, and each axis is 1 or the common size.
"""

from __future__ import annotations

import torch

__all__ = ["broadcast_shapes"]


def broadcast_shapes(*shapes) -> torch.Size:
    """The shape that ``shapes`` broadcast to, as ``torch.broadcast_shapes`` gives it.

    Raises:
        RuntimeError: shapes that do not broadcast (as ``torch.broadcast_shapes`` does).
    """
    out: list[int] = []
    for shape in shapes:
        shape = (shape,) if isinstance(shape, int) else tuple(shape)
        if len(shape) > len(out):
            out = [1] * (len(shape) - len(out)) + out
        for i, n in enumerate(shape, start=len(out) - len(shape)):
            if n < 0:
                raise RuntimeError(f"broadcast_shapes: negative size {n} in shape {shape}")
            if n != 1 and out[i] != n:
                if out[i] != 1:
                    raise RuntimeError(f"shapes {[tuple((s,) if isinstance(s, int) else s) for s in shapes]} do not "
                                       f"broadcast: size {n} against {out[i]} at dimension {i - len(out)}")
                out[i] = n
    return torch.Size(out)
