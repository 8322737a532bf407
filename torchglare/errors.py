"""Exceptions and warnings raised by torchglare: one type per kind of mistake.

* :class:`ParameterError` — a setting of the wrong kind or outside its valid range;
* :class:`ShapeError` — a tensor of the wrong shape or dtype;
* :class:`UndersampledError` — a grid too coarse for the requested propagation;
* :class:`ExrError` — an image file that cannot be read or written;
* :class:`PngError` — a PNG file that cannot be written.

``ParameterError`` and ``ShapeError`` are also ``ValueError`` and ``TypeError``, so code written
against the built-in types keeps working. See ``docs/conventions.md#errors``.
"""

__all__ = [
    "TorchglareError",
    "ParameterError",
    "ShapeError",
    "ExrError",
    "PngError",
    "UndersampledError",
    "SamplingWarning",
    "ResamplingWarning",
]


class TorchglareError(Exception):
    """Base class of torchglare's own errors; the command line prints them as one line."""


class ParameterError(TorchglareError, ValueError, TypeError):
    """A parameter is of the wrong kind or outside its valid range; the message names both."""


class ShapeError(TorchglareError, ValueError, TypeError):
    """A tensor argument has the wrong shape or dtype; the message names the expected one."""


class ExrError(TorchglareError, OSError):
    """An EXR file could not be read or written: damaged, truncated, unsupported or not an EXR file."""


class PngError(TorchglareError, OSError):
    """A display image could not be written as a PNG file (the cause is in the message)."""


class UndersampledError(TorchglareError, ValueError):
    """A grid is too coarse for the requested propagation; the message says the size needed."""


class SamplingWarning(UserWarning):
    """A grid is coarser than the propagation needs; the message says the size needed."""


class ResamplingWarning(UserWarning):
    """A result was interpolated onto the requested window instead of being computed on it."""
