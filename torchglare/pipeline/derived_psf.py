"""The kernels :class:`~torchglare.pipeline.Glare` convolves with, derived from the spectral PSF — continued
by the smooth tail (:func:`~torchglare.spectral.tail.extend_psf`) and drawn with the fovea's needles
(:func:`~torchglare.spectral.depiction.depict_psf`) — kept on disk beside the raw PSFs they come from.

Deriving them takes about 2 s for a 1000² photograph (the tail's mean profiles, the needle texture), each
run; read back, 0.1 s. An entry's key holds the raw PSFs' own keys (everything the propagation depended
on), the eye, the tail's size, and the version of the code that derives them (:func:`~torchglare.cache.
code_version` of the spectral, optics and eye packages): an edit of that code is a miss, never a stale
kernel. At most :data:`KEEP` such entries, :data:`MAX_BYTES` together, are kept, the least recently used
deleted first.
"""

from __future__ import annotations

import dataclasses
import json

from .. import cache as _cache
from ..spectral import SpectralPSF
from ..spectral.depiction import depict_psf
from ..spectral.tail import extend_psf

__all__ = ["KEEP", "MAX_BYTES", "derived_psf"]

KEEP = 16
"""Derived kernels kept on disk (a 1000² photograph's, with a 953² tail, take 18 MB)."""
MAX_BYTES = 2**30
"""Their total size on disk; a kernel larger than this alone (a tail of ~7000² pixels) is not stored."""
PREFIX = "derived-"
_CODE = ("spectral", "optics", "eye", "colorimetry.py", "cache.py", "pipeline/derived_psf.py")


def _derive(psf: SpectralPSF, eye, tail: int | None, foveal: SpectralPSF | None) -> SpectralPSF:
    if tail is not None:
        psf = extend_psf(psf, eye, tail)
    if foveal is not None:
        psf = depict_psf(psf, foveal, eye)
    return psf


def derived_psf(psf: SpectralPSF, eye, *, tail: int | None = None, foveal: SpectralPSF | None = None,
                cache=True) -> SpectralPSF:
    """``psf`` continued by its tail out to ``tail × tail`` pixels and, given ``foveal`` (the kernel at the
    fovea's pitch), drawn with its needles: what ``extend_psf`` then ``depict_psf`` return, read from the
    cache folder of ``cache`` (:func:`~torchglare.cache.cache_dir`) when it was derived before.

    Nothing is cached for PSFs that were not (no cache key in their ``info``).

    Shape:
        like ``extend_psf``: kernels ``(3, T, T)``, ``(1, T, T)`` with ``T = tail`` (else ``psf``'s size).
    """
    if tail is None and foveal is None:
        return psf
    folder = _cache.cache_dir(cache)
    raw = [p.info.get("cache_key", "") for p in (psf, foveal) if p is not None]
    if folder is None or not all(raw):
        return _derive(psf, eye, tail, foveal)
    key = PREFIX + _cache.cache_key("derived_psf", raw=raw, eye=eye.cache_key(), tail=tail, fovea=foveal is not None,
                                    code=_cache.code_version(*_CODE))
    hit = _cache.load(folder, key, touch=True)
    if hit is not None and "info_json" in hit:
        got = SpectralPSF._from_entry(hit, psf.lms.device)
        return dataclasses.replace(got, info=json.loads(hit["info_json"]))
    out = _derive(psf, eye, tail, foveal)
    try:
        entry = dict(out._entry(), info_json=json.dumps(out.info))
    except TypeError:  # an info value JSON cannot hold: keep the result, cache nothing
        return out
    if sum(t.numel() * t.element_size() for t in entry.values() if hasattr(t, "numel")) <= MAX_BYTES:
        _cache.store(folder, key, entry)
        _cache.prune(folder, PREFIX, KEEP, MAX_BYTES)
    return out
