"""Capture what OpenEXR's C library writes to file descriptor 2 during a binding call.

OpenEXR's core library reports a damaged chunk by writing ``"<file>: (EXR_ERR_…) message"``
straight to the process's standard error (file descriptor 2, below Python's ``sys.stderr``), often
several lines per file, before the binding raises or returns a partial image. :class:`BindingOutput`
redirects descriptor 2 to a temporary file for the length of a ``with`` block, keeps the library's
lines (:attr:`BindingOutput.messages`, to be folded into an :class:`~torchglare.errors.ExrError`) and
writes every other line (another thread's output during the block) back to the real descriptor 2.

Thread safety: descriptor 2 is shared by the whole process, so captures are serialised by one lock;
output of other threads during a capture is delayed to its end, never lost, and passed on in order
(what another thread writes in the microseconds between the capture's last read and the return of
descriptor 2 arrives after what it writes next). A line another thread
writes in two pieces (``print`` writes its text and its newline as two writes) can be split by a
capture that starts between them: both pieces arrive, the second at the capture's end. Process safety: each
process has its own descriptor table (a DataLoader worker's capture does not touch its parent's); a
fork waits (up to 5 s) for a capture in another thread to end, so the child never inherits a
stderr buffer locked by a flush in progress, and a child forked during one anyway gets its
descriptor 2 back at once.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import time

__all__ = ["BindingOutput"]

_MARK = "(EXR_ERR_"


class _Capture:
    """The process's capture state: one lock, and the saved descriptor 2 while a capture runs."""

    def __init__(self):
        self.lock = threading.Lock()
        self.saved: int | None = None

        self.held_for_fork = False

    def before_fork(self) -> None:
        # wait (briefly) for a capture in another thread to end: a fork in the middle of one would copy
        # a sys.stderr whose buffer lock that thread holds while it flushes, and the child would hang on
        # its first write to stderr
        self.held_for_fork = self.lock.acquire(timeout=_FORK_WAIT)

    def after_fork_in_parent(self) -> None:
        if self.held_for_fork:
            self.held_for_fork = False
            self.lock.release()

    def after_fork_in_child(self) -> None:
        if self.saved is not None:  # forked in the middle of another thread's capture (the wait timed out)
            os.dup2(self.saved, 2)
            os.close(self.saved)
            self.saved = None
        self.held_for_fork = False
        self.lock = threading.Lock()


_FORK_WAIT = 5.0  # seconds a fork waits for a running capture to end
_PASSES = 8  # reads of the capture file before descriptor 2 is given back
_IN_FLIGHT = 1e-3  # seconds given to writes under way when descriptor 2 is given back


def _append_only(fd: int) -> None:
    """Writes through ``fd`` (and descriptor 2, which shares its file description) go to the end
    whatever the file's offset: a write during the capture cannot overwrite what came before it
    (the file is read at explicit offsets, :meth:`BindingOutput._read`)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: a write racing the first read may land at its start (not tested there)
        return
    fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) | os.O_APPEND)
_CAPTURE = _Capture()
if hasattr(os, "register_at_fork"):
    os.register_at_fork(before=_CAPTURE.before_fork, after_in_parent=_CAPTURE.after_fork_in_parent,
                        after_in_child=_CAPTURE.after_fork_in_child)


class BindingOutput:
    """``with BindingOutput(path) as out: <binding calls>``; then ``out.messages``, ``out.first``.

    Args:
        path: the file the binding is given; the library prefixes its lines with it (removed in
            :attr:`messages`).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = os.fspath(path)
        self.messages: list[str] = []
        self._tmp = None

    @property
    def first(self) -> str | None:
        """The library's first message (``"(EXR_ERR_…) …"``), or ``None`` when it wrote nothing."""
        return self.messages[0] if self.messages else None

    def _is_library(self, line: str) -> bool:
        return line.startswith(f"{self.path}: ") or _MARK in line

    def __enter__(self) -> BindingOutput:
        _CAPTURE.lock.acquire()
        try:
            try:
                sys.stderr.flush()  # Python's own pending output goes out before the redirect
            except (AttributeError, ValueError, OSError):
                pass
            self._tmp = tempfile.TemporaryFile()
            _append_only(self._tmp.fileno())
            _CAPTURE.saved = os.dup(2)
            os.dup2(self._tmp.fileno(), 2)
        except BaseException:
            self._release()
            raise
        return self

    def __exit__(self, *exc) -> bool:
        try:
            try:
                sys.stderr.flush()  # lines other threads wrote through Python during the block
            except (AttributeError, ValueError, OSError):
                pass
            # pass the other output on to the real descriptor before giving it back, so it keeps its
            # place before what other threads write next; then what came in meanwhile
            end = 0
            for _ in range(_PASSES):  # whole lines, until the file stops growing (a writer may never stop)
                data, _ = self._read(end)
                cut = data.rfind(b"\n") + 1
                if not cut:
                    break
                self._forward(data[:cut], _CAPTURE.saved)
                end += cut
            os.dup2(_CAPTURE.saved, 2)
            data, end = self._read(end)
            time.sleep(_IN_FLIGHT)  # a write that found descriptor 2 still redirected lands in the file
            self._forward(data + self._read(end)[0], 2)
        finally:
            self._release()
        return False

    def _read(self, start: int) -> tuple[bytes, int]:
        """The capture file from byte ``start`` to its end, and where that end is. Read at explicit
        offsets (``pread``): the file's own offset is shared with descriptor 2, and every append
        through it moves that offset to the end — a ``seek(0)`` then ``read()`` raced by another
        thread's write read nothing, and that output was lost."""
        fd = self._tmp.fileno()
        if not hasattr(os, "pread"):  # not POSIX: no O_APPEND either (see _append_only)
            self._tmp.seek(start)
            data = self._tmp.read()
            return data, start + len(data)
        chunks, pos = [], start
        while chunk := os.pread(fd, 1 << 16, pos):
            chunks.append(chunk)
            pos += len(chunk)
        return b"".join(chunks), pos

    def _forward(self, data: bytes, fd: int) -> None:
        """Keep the library's lines of ``data`` in :attr:`messages`, write the others to ``fd``."""
        others = []
        for line in data.decode("utf-8", errors="replace").splitlines(keepends=True):
            if self._is_library(line):
                message = line.strip()
                if message.startswith(f"{self.path}: "):
                    message = message[len(self.path) + 2:]
                self.messages.append(message)
            else:
                others.append(line)
        if others:  # not ours: pass it on
            os.write(fd, "".join(others).encode("utf-8", errors="replace"))

    def _release(self) -> None:
        if _CAPTURE.saved is not None:
            os.close(_CAPTURE.saved)
            _CAPTURE.saved = None
        if self._tmp is not None:
            self._tmp.close()
            self._tmp = None
        _CAPTURE.lock.release()
