"""EXR headers: a bounded pure-Python scan of the file structure, and :func:`read_exr_header`.

Every header is walked here, in Python, before any pixel is handed to the OpenEXR binding. The
scan checks what a damaged file gets wrong — the magic number and version flags, every attribute
lying inside the file, the attributes OpenEXR requires, the channel list, a sane data window of at
most ``max_pixels`` pixels, and an offset table that fits in the file — so that a damaged, truncated
or hostile file is refused with one :class:`~torchglare.errors.ExrError` that names it, before the
binding allocates the pixel arrays that a forged data window asks for.

Windows are OpenEXR's inclusive boxes ``(x_min, y_min, x_max, y_max)`` in pixel coordinates.
"""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import OpenEXR

from ..errors import ExrError
from .fd_capture import BindingOutput

__all__ = ["ExrChannel", "ExrHeader", "read_exr_header", "DEFAULT_MAX_PIXELS"]

DEFAULT_MAX_PIXELS = 1 << 28
"""Largest data window (pixels summed over the parts) read without ``max_pixels=None``: 16384²."""

_MAGIC = b"\x76\x2f\x31\x01"
_TILED, _LONG_NAMES, _NON_IMAGE, _MULTIPART = 0x200, 0x400, 0x800, 0x1000
_PIXEL_TYPES = {0: "uint", 1: "half", 2: "float"}
_STORAGE = {"scanlineimage": "scanline", "tiledimage": "tiled", "deepscanline": "deepscanline", "deeptile": "deeptile"}
# Compression names as write_exr spells them, from the binding's enum (value -> name).
COMPRESSIONS: dict[int, str] = {
    int(v.value): k.removesuffix("_COMPRESSION").lower()
    for k, v in OpenEXR.Compression.__members__.items()
    if k.endswith("_COMPRESSION")
}
# Scan lines per chunk (OpenEXR file layout); a method not listed is bounded by 256, the most any has.
_LINES_PER_CHUNK = {"no": 1, "rle": 1, "zips": 1, "zip": 16, "pxr24": 16, "piz": 32, "b44": 32, "b44a": 32,
                    "dwaa": 32, "dwab": 256}
_REQUIRED = ("channels", "compression", "dataWindow", "displayWindow", "lineOrder", "pixelAspectRatio",
             "screenWindowCenter", "screenWindowWidth")
_LINE_ORDERS = {0: "increasing_y", 1: "decreasing_y", 2: "random_y"}
_MAX_NAME = 255


@dataclass(frozen=True)
class ExrChannel:
    """One channel of an EXR part: its name, pixel type (``"half"``, ``"float"`` or ``"uint"``)
    and subsampling factors."""

    name: str
    pixel_type: str
    x_sampling: int = 1
    y_sampling: int = 1


@dataclass(frozen=True)
class ExrHeader:
    """The header of one part of an EXR file, as :func:`read_exr_header` returns it.

    Attributes:
        path: the file.
        part: index of this part in the file; ``parts`` is how many the file has.
        name: the part's name (``None`` for a single-part file without one).
        storage: ``"scanline"``, ``"tiled"``, ``"deepscanline"`` or ``"deeptile"``.
        compression: ``"no"``, ``"rle"``, ``"zips"``, ``"zip"``, ``"piz"``, ``"pxr24"``, ``"b44"``,
            ``"b44a"``, ``"dwaa"``, ``"dwab"``, ... (the binding's ``*_COMPRESSION`` names, lower case).
        data_window: ``(x_min, y_min, x_max, y_max)``, inclusive: the pixels stored in the file.
            :func:`~torchglare.io.read_exr` returns exactly these by default.
        display_window: ``(x_min, y_min, x_max, y_max)``, inclusive: the frame the image is meant
            to be seen in.
        channels: the channel list, sorted by name as OpenEXR stores it.
        chromaticities: ``(red x, red y, green x, green y, blue x, blue y, white x, white y)``
            of the RGB primaries, or ``None`` when the file does not say (then Rec. 709 / sRGB
            primaries with a D65 white are meant).
        line_order: ``"increasing_y"``, ``"decreasing_y"`` or ``"random_y"``.
        tile_size: ``(x, y)`` tile size of a tiled part, else ``None``.
        pixel_aspect_ratio: width / height of a pixel.
        attributes: every attribute of the part as the OpenEXR binding decodes it (only filled by
            :func:`read_exr_header`).
    """

    path: str
    part: int
    parts: int
    name: str | None
    storage: str
    compression: str
    data_window: tuple[int, int, int, int]
    display_window: tuple[int, int, int, int]
    channels: tuple[ExrChannel, ...]
    chromaticities: tuple[float, ...] | None
    line_order: str
    tile_size: tuple[int, int] | None
    pixel_aspect_ratio: float
    attributes: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)

    @property
    def width(self) -> int:
        """Width of the data window in pixels."""
        return self.data_window[2] - self.data_window[0] + 1

    @property
    def height(self) -> int:
        """Height of the data window in pixels."""
        return self.data_window[3] - self.data_window[1] + 1

    def channel(self, name: str) -> ExrChannel | None:
        """The channel called ``name``, or ``None``."""
        return next((c for c in self.channels if c.name == name), None)


def _fail(path: str, what: str) -> ExrError:
    return ExrError(f"cannot read EXR file '{path}': {what}")


class _Reader:
    """Bounded reads from a binary file; any short read is a truncated file."""

    def __init__(self, f, path: str, size: int):
        self.f, self.path, self.size = f, path, size

    def take(self, n: int) -> bytes:
        data = self.f.read(n)
        if len(data) != n:
            raise _fail(self.path, "the file is truncated inside its header")
        return data

    def cstr(self) -> str:
        out = bytearray()
        while True:
            b = self.take(1)
            if b == b"\0":
                return out.decode("utf-8", "replace")
            out += b
            if len(out) > _MAX_NAME:
                raise _fail(self.path, "an attribute or channel name is longer than 255 bytes")


def _chlist(path: str, data: bytes) -> tuple[ExrChannel, ...]:
    channels, i = [], 0
    while True:
        end = data.find(b"\0", i)
        if end < 0:
            raise _fail(path, "the channel list is not terminated")
        if end == i:
            break
        name = data[i:end].decode("utf-8", "replace")
        if end + 17 > len(data):
            raise _fail(path, f"the channel list entry {name!r} is truncated")
        ptype, _plinear, xs, ys = struct.unpack_from("<iB3xii", data, end + 1)
        if ptype not in _PIXEL_TYPES:
            raise _fail(path, f"channel {name!r} has an unknown pixel type {ptype}")
        if xs < 1 or ys < 1:
            raise _fail(path, f"channel {name!r} has subsampling {xs}×{ys}; factors must be at least 1")
        channels.append(ExrChannel(name, _PIXEL_TYPES[ptype], xs, ys))
        i = end + 17
    if not channels:
        raise _fail(path, "the channel list is empty")
    return tuple(channels)


def _attributes(r: _Reader) -> dict[str, tuple[str, Any]] | None:
    """One header's attributes (decoded where we need them), or ``None`` at the end of the header list."""
    attrs: dict[str, tuple[str, Any]] = {}
    while True:
        name = r.cstr()
        if not name:
            return attrs if attrs else None
        kind = r.cstr()
        (size,) = struct.unpack("<i", r.take(4))
        if size < 0 or r.f.tell() + size > r.size:
            raise _fail(r.path, f"attribute {name!r} claims {size} bytes, past the end of the file")
        fixed = {"box2i": 16, "compression": 1, "lineOrder": 1, "chromaticities": 32, "tiledesc": 9,
                 "int": 4, "float": 4}
        if kind in fixed and size != fixed[kind]:
            raise _fail(r.path, f"attribute {name!r} of type {kind} has size {size}, not {fixed[kind]}")
        if kind in ("box2i", "chlist", "compression", "lineOrder", "chromaticities", "tiledesc", "string",
                    "int", "float"):
            data = r.take(size)
            value: Any
            if kind == "box2i":
                value = struct.unpack("<4i", data)
            elif kind == "chlist":
                value = _chlist(r.path, data)
            elif kind in ("compression", "lineOrder"):
                value = data[0]
            elif kind == "chromaticities":
                value = struct.unpack("<8f", data)
            elif kind == "tiledesc":
                value = struct.unpack("<IIB", data)
            elif kind == "string":
                value = data.decode("utf-8", "replace")
            elif kind == "int":
                (value,) = struct.unpack("<i", data)
            else:
                (value,) = struct.unpack("<f", data)
            attrs[name] = (kind, value)
        else:
            r.f.seek(size, os.SEEK_CUR)
            attrs[name] = (kind, None)


def _value(path: str, attrs: dict, name: str, kind: str, part: int) -> Any:
    if name not in attrs:
        raise _fail(path, f"part {part} lacks the required attribute {name!r}")
    got, value = attrs[name]
    if got != kind:
        raise _fail(path, f"attribute {name!r} of part {part} has type {got}, not {kind}")
    return value


def _box(path: str, box: tuple[int, int, int, int], what: str) -> None:
    x0, y0, x1, y1 = box
    if x1 < x0 or y1 < y0:
        raise _fail(path, f"the {what} {box} is empty")
    if any(abs(v) > (1 << 30) for v in box):
        raise _fail(path, f"the {what} {box} has coordinates beyond ±2³⁰")


def scan_exr(path: str | os.PathLike, *, max_pixels: int | None = DEFAULT_MAX_PIXELS) -> list[ExrHeader]:
    """Headers of every part of an EXR file, after checking its structure (no pixel is read).

    Raises:
        FileNotFoundError: when ``path`` does not exist.
        ExrError: when the file is not a well-formed EXR file or its data windows hold more than
            ``max_pixels`` pixels in all.
    """
    path = os.fsdecode(path)
    if max_pixels is not None and (isinstance(max_pixels, bool) or int(max_pixels) != max_pixels or max_pixels < 1):
        raise ValueError(f"max_pixels must be a positive integer or None, got {max_pixels!r}")
    flags, headers, table_start, size = _read_headers(path)
    parts, pixels, chunks = [], 0, 0
    for i, attrs in enumerate(headers):
        header, part_chunks = _part(path, i, attrs, len(headers), flags)
        parts.append(header)
        chunks += part_chunks
        pixels += header.width * header.height
    if max_pixels is not None and pixels > max_pixels:
        raise _fail(path, f"its data windows hold {pixels} pixels, more than max_pixels={max_pixels}"
                    " (pass a larger max_pixels, or None, to read it)")
    if table_start + 8 * chunks > size:
        raise _fail(path, f"the file is truncated: its {chunks} chunk offsets alone need"
                    f" {8 * chunks} bytes past byte {table_start}, but it has {size}")
    return parts


def _read_headers(path: str) -> tuple[int, list[dict], int, int]:
    """``(version flags, attributes of each part, offset of the chunk table, file size)``, after checking the
    magic number, the version and the flags."""
    try:
        f = open(path, "rb")
    except FileNotFoundError:
        raise FileNotFoundError(2, f"no such EXR file '{path}'", path) from None
    except OSError as e:
        raise _fail(path, e.strerror or str(e)) from None
    with f:
        try:
            size = os.fstat(f.fileno()).st_size
            start = f.read(8)
        except OSError as e:  # a directory, unreadable device, ...
            raise _fail(path, e.strerror or str(e)) from None
        if len(start) < 8 or start[:4] != _MAGIC:
            raise _fail(path, "not an OpenEXR file (wrong magic number)")
        (version,) = struct.unpack("<i", start[4:])
        flags = version & ~0xFF
        if version & 0xFF != 2:
            raise _fail(path, f"unsupported EXR format version {version & 0xFF}")
        if flags & ~(_TILED | _LONG_NAMES | _NON_IMAGE | _MULTIPART):
            raise _fail(path, f"unknown version flags {flags:#x}")
        r = _Reader(f, path, size)
        headers: list[dict] = []
        while True:
            attrs = _attributes(r)
            if attrs is None:
                if not headers:
                    raise _fail(path, "the header is empty")
                break
            headers.append(attrs)
            if not flags & _MULTIPART:
                break
        return flags, headers, f.tell(), size


def _storage(path: str, attrs: dict, i: int, flags: int) -> str:
    """How part ``i`` is stored (``"scanline"``, ``"tiled"``, ``"deepscanline"``, ``"deeptile"``)."""
    if "type" in attrs:
        storage = _STORAGE.get(_value(path, attrs, "type", "string", i))
        if storage is None:
            raise _fail(path, f"part {i} has an unknown type {attrs['type'][1]!r}")
        return storage
    if flags & (_MULTIPART | _NON_IMAGE):
        raise _fail(path, f"part {i} lacks the required attribute 'type'")
    return "tiled" if flags & _TILED else "scanline"


def _part(path: str, i: int, attrs: dict, parts: int, flags: int) -> tuple[ExrHeader, int]:
    """The checked header of part ``i`` and the number of its chunks (entries of the chunk table)."""
    for name in _REQUIRED:
        if name not in attrs:
            raise _fail(path, f"part {i} lacks the required attribute {name!r}")
    channels = _value(path, attrs, "channels", "chlist", i)
    dw = _value(path, attrs, "dataWindow", "box2i", i)
    dispw = _value(path, attrs, "displayWindow", "box2i", i)
    _box(path, dw, "data window")
    _box(path, dispw, "display window")
    comp_id = _value(path, attrs, "compression", "compression", i)
    if comp_id not in COMPRESSIONS:
        raise _fail(path, f"part {i} has an unknown compression {comp_id}")
    compression = COMPRESSIONS[comp_id]
    line_order = _LINE_ORDERS.get(_value(path, attrs, "lineOrder", "lineOrder", i))
    if line_order is None:
        raise _fail(path, f"part {i} has an unknown line order")
    storage = _storage(path, attrs, i, flags)
    tiles = None
    width, height = dw[2] - dw[0] + 1, dw[3] - dw[1] + 1
    if storage in ("tiled", "deeptile"):
        tx, ty, mode = _value(path, attrs, "tiles", "tiledesc", i)
        if tx < 1 or ty < 1 or tx > (1 << 30) or ty > (1 << 30):
            raise _fail(path, f"part {i} has an invalid tile size {tx}×{ty}")
        tiles = (tx, ty)
        chunks = math.ceil(width / tx) * math.ceil(height / ty)
    else:
        chunks = math.ceil(height / _LINES_PER_CHUNK.get(compression, 256))
    for c in channels:
        if dw[0] % c.x_sampling or dw[1] % c.y_sampling or width % c.x_sampling or height % c.y_sampling:
            raise _fail(path, f"channel {c.name!r} has subsampling {c.x_sampling}×{c.y_sampling} that does"
                        f" not divide the data window {dw}")
    chroma = attrs.get("chromaticities")
    name = attrs.get("name")
    aspect = attrs["pixelAspectRatio"][1]
    header = ExrHeader(
        path=path, part=i, parts=parts, name=name[1] if name and name[0] == "string" else None,
        storage=storage, compression=compression, data_window=dw, display_window=dispw,
        channels=channels, chromaticities=chroma[1] if chroma and chroma[0] == "chromaticities" else None,
        line_order=line_order, tile_size=tiles,
        pixel_aspect_ratio=float(aspect) if aspect is not None else 1.0)
    return header, chunks


def select_part(headers: list[ExrHeader], part: int | str | None, accept) -> ExrHeader:
    """The part chosen by index or name, or the first one for which ``accept(header)`` is true."""
    path = headers[0].path
    if part is None:
        for h in headers:
            if accept(h):
                return h
        listing = "; ".join(f"part {h.part} ({h.storage}): {', '.join(c.name for c in h.channels)}" for h in headers)
        raise _fail(path, f"no part holds RGB or Y channels ({listing})")
    if isinstance(part, str):
        for h in headers:
            if h.name == part:
                return h
        raise ValueError(f"part {part!r} is not in '{path}'; its parts are {[h.name for h in headers]}")
    if isinstance(part, bool) or not isinstance(part, int) or not 0 <= part < len(headers):
        raise ValueError(f"part must be a part name or an index in [0, {len(headers) - 1}] for '{path}', got {part!r}")
    return headers[part]


def read_exr_header(path: str | os.PathLike, *, part: int | str | None = None) -> ExrHeader:
    """The header of the part of an EXR file that :func:`~torchglare.io.read_exr` would read.

    No pixel data is read. The structure of the whole file is checked as
    :func:`~torchglare.io.read_exr` checks it, without its pixel limit.

    Args:
        path: the EXR file.
        part: a part index or name; ``None`` picks the first part with R, G, B or Y channels
            (else the first part).

    Returns:
        An :class:`ExrHeader`, its ``attributes`` filled with every attribute the binding decodes.

    Raises:
        FileNotFoundError: when ``path`` does not exist.
        ExrError: when the file is damaged or not an EXR file.
    """
    from .exr_read import _rgb_like

    headers = scan_exr(path, max_pixels=None)
    try:
        chosen = select_part(headers, part, _rgb_like)
    except ExrError:
        chosen = headers[0]
    library = BindingOutput(chosen.path)  # what OpenEXR's C library writes to descriptor 2
    try:
        with library:
            attributes = dict(OpenEXR.File(chosen.path, header_only=True).header(chosen.part))
    except Exception as e:  # the binding raises RuntimeError, ValueError, UnicodeDecodeError, ...
        why = library.first or f"{type(e).__name__}: {e}"
        raise _fail(chosen.path, f"OpenEXR cannot decode its header ({why})") from None
    return replace(chosen, attributes=attributes)
