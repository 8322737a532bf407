"""On-disk cache of computed tensors (PSF spectra, PSF banks), keyed by every parameter that matters.

Entries are written atomically (a temporary file in the same folder, flushed, then renamed), so two
processes computing the same key at once (DataLoader workers, DDP ranks) never see a half-written
file: the last rename wins and both are complete. Nothing is kept in memory between calls.

Location: ``$TORCHGLARE_CACHE`` if set, else ``$XDG_CACHE_HOME/torchglare``, else
``~/.cache/torchglare``. ``TORCHGLARE_CACHE=off`` disables caching.

In memory, modules keep what they may reuse between calls in a :class:`MemoCache`: an explicit
object, made in ``__init__``, reachable as an attribute, emptied by ``clear()`` and dropped (not
copied) when its owner is pickled or deep-copied.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from pathlib import Path

import torch

__all__ = ["MemoCache", "cache_dir", "cache_key", "code_version", "load", "prune", "store", "tensor_digest"]

_SCHEMA = 1


class MemoCache(dict):
    """An in-memory cache a module owns: a ``dict`` (keys say everything the value depends on) that
    pickles and deep-copies as an empty cache, so a copied or unpickled module recomputes instead of
    carrying tensors (and devices) of its past.

    Example:
        >>> memo = MemoCache()
        >>> memo.setdefault(("n", 3), 9)
        9
        >>> import pickle; len(pickle.loads(pickle.dumps(memo)))
        0
    """

    def __reduce_ex__(self, protocol):
        return (type(self), ())

    def __deepcopy__(self, memo):
        return type(self)()

    def __repr__(self) -> str:
        return f"MemoCache({len(self)} entries)"


def cache_dir(cache: bool | str | os.PathLike | None = True) -> Path | None:
    """The cache folder for a ``cache`` argument: ``True`` (default location), a path, or ``False``/``None`` (off)."""
    if cache is False or cache is None:
        return None
    if cache is True:
        env = os.environ.get("TORCHGLARE_CACHE")
        if env is not None:
            if env.strip().lower() in ("", "0", "off", "false", "no"):
                return None
            return Path(env).expanduser()
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        return Path(base) / "torchglare"
    return Path(cache).expanduser()


def _canonical(value):
    if isinstance(value, float):
        if not math.isfinite(value):
            return repr(value)
        return float.hex(value)  # exact: 0.1 and 0.1000000000000001 differ
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if isinstance(value, torch.Tensor):
        return tensor_digest(value)
    if hasattr(value, "__dataclass_fields__"):
        return {type(value).__name__: _canonical({k: getattr(value, k) for k in value.__dataclass_fields__})}
    if value is None or isinstance(value, (str, int, bool)):
        return value
    return repr(value)


def tensor_digest(t: torch.Tensor) -> str:
    """SHA-256 of a tensor's dtype, shape and bytes (on the CPU)."""
    h = hashlib.sha256()
    c = t.detach().to("cpu").contiguous()
    h.update(f"{c.dtype}{tuple(c.shape)}".encode())
    h.update(c.view(torch.uint8).numpy().tobytes() if c.numel() else b"")
    return h.hexdigest()


def cache_key(kind: str, **params) -> str:
    """A stable hex key for ``params`` (floats hashed exactly, tensors by content)."""
    text = json.dumps({"kind": kind, "schema": _SCHEMA, "params": _canonical(params)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:40]


def code_version(*parts: str) -> str:
    """SHA-256 (hex, 16 digits) of the source files of torchglare's ``parts`` (``"spectral"``, a package,
    or ``"cache.py"``, a module), for keys of entries derived by code that may change between versions:
    any edit of those files is a cache miss."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for part in parts:
        path = root / part
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for f in files:
            h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def prune(folder: Path | None, prefix: str, keep: int, max_bytes: float = math.inf) -> int:
    """Keep the most recently used entries whose keys start with ``prefix`` — at most ``keep`` of them and
    at most ``max_bytes`` together — and delete the others (recency: the modification time, which
    :func:`load` with ``touch=True`` renews); returns how many were deleted."""
    if folder is None or not folder.is_dir():
        return 0

    def stat(path: Path) -> tuple[float, int]:
        try:
            st = path.stat()
            return st.st_mtime, st.st_size
        except FileNotFoundError:  # deleted by another process meanwhile
            return -math.inf, 0

    entries = sorted(((stat(p), p) for p in folder.glob(f"{prefix}*.pt")), key=lambda e: e[0][0], reverse=True)
    deleted, total = 0, 0
    for i, ((_, size), path) in enumerate(entries):
        total += size
        if i < int(keep) and total <= max_bytes:
            continue
        try:
            path.unlink()
            deleted += 1
        except FileNotFoundError:
            pass
    return deleted


def load(folder: Path | None, key: str, *, touch: bool = False) -> dict | None:
    """The entry stored under ``key``, or ``None`` (also for an unreadable entry, which is then recomputed).
    ``touch``: mark a found entry as just used (for :func:`prune`)."""
    if folder is None:
        return None
    path = folder / f"{key}.pt"
    if not path.is_file():
        return None
    try:
        entry = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # a damaged entry is a cache miss, never an error
        return None
    if touch:
        try:
            os.utime(path)
        except OSError:  # read-only cache folder: the entry is still good
            pass
    return entry


def store(folder: Path | None, key: str, entry: dict) -> Path | None:
    """Write ``entry`` (a dict of tensors and plain values) under ``key`` atomically."""
    if folder is None:
        return None
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{key}.pt"
    fd, tmp = tempfile.mkstemp(prefix=f".{key}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(entry, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path
