"""torchglare: physically-based eye glare in PyTorch.

Implements Sun & Baranoski, "Glare Pattern Depiction" (ACM TOG 44(6), 2025): a propagation stage
(``torchglare.optics``: Rayleigh–Sommerfeld, Ochoa and Fresnel PSFs by FFT or Chirp-Z) and a
response stage (``torchglare.response``: TVI → brightness → display).

The subpackages are imported when first used (``torchglare.optics``, ``from torchglare import Glare``),
so that ``import torchglare`` and ``torchglare --help`` do not pay for torch, kornia and colour-science.
"""

import importlib as _importlib

__version__ = "0.1.0"

_SUBMODULES = ("augment", "cache", "colorimetry", "errors", "eye", "io", "optics", "response", "spectral")
_FROM_PIPELINE = ("Glare", "glare")
_OTHERS = ("analysis", "batch", "cli", "commands", "distributed", "pipeline", "render", "scenes", "validation", "viewer")

__all__ = [*_SUBMODULES, *_FROM_PIPELINE, "__version__"]


def __getattr__(name: str):
    if name in _SUBMODULES or name in _OTHERS:
        return _importlib.import_module(f"{__name__}.{name}")
    if name in _FROM_PIPELINE:
        value = getattr(_importlib.import_module(f"{__name__}.pipeline"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
