"""``torchglare.broadcast.broadcast_shapes`` against ``torch.broadcast_shapes``, and the import it saves."""

import os
import random
import subprocess
import sys

import pytest
import torch

from torchglare.broadcast import broadcast_shapes


def test_broadcast_shapes_equals_torch_on_random_shapes():
    rng = random.Random(0)
    compatible = incompatible = 0
    for _ in range(2000):
        shapes = [tuple(rng.choice([0, 1, 1, 2, 3]) for _ in range(rng.randint(0, 4))) for _ in range(rng.randint(1, 4))]
        try:
            ref = torch.broadcast_shapes(*shapes)
        except RuntimeError:
            with pytest.raises(RuntimeError, match="do not broadcast"):
                broadcast_shapes(*shapes)
            incompatible += 1
            continue
        assert broadcast_shapes(*shapes) == ref
        compatible += 1
    assert compatible > 300 and incompatible > 300
    assert broadcast_shapes(3, (2, 1)) == torch.broadcast_shapes(3, (2, 1)) == (2, 3)
    assert broadcast_shapes() == torch.Size([])


def test_a_glare_call_does_not_import_sympy(tmp_path):
    """torch.broadcast_shapes imports torch._refs and sympy on its first call (0.3–0.5 s of every process's
    first PSF or convolution); the library's own broadcast keeps a whole Glare call clear of it."""
    code = (
        "import math, sys, torch\n"
        "from torchglare import Glare\n"
        "im = torch.full((1, 3, 45, 80), 0.5); im[..., 20, 30] = 1e4\n"
        "Glare(math.radians(60), max_wavelengths=3, max_pupil_size=640, progress=False)(im)\n"
        "print('sympy' in sys.modules)\n"
    )
    env = dict(os.environ, TORCHGLARE_CACHE=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == "False"
