"""The viewer's HTTP server: the standard library's ``ThreadingHTTPServer`` on 127.0.0.1.

Routes (nothing else is served; a path outside them is 404):

* ``GET /`` and ``GET /static/NAME``: the page, its script and shader (package data; only the
  files of :data:`ASSETS`, by exact name);
* ``GET /api/constants``: :func:`~torchglare.response.response_constants` (the shader's numbers);
* ``GET /api/state``: the current settings (render's options; ``render --settings`` reads it);
  ``POST /api/state`` with a JSON object changes settings (a scene setting recomputes);
* ``GET /api/progress``: whether a stimulus is being computed, and the library's tqdm bars;
* ``GET /api/stimulus``: the stimulus, float32 ``(H, W, 4)`` L, M, S, rod (``X-Width``, ``X-Height``;
  ``X-Pupil-Aliasing``: the plan's bound on the particle halos folded back by the pupil grid, JND,
  empty without a plan — a capped grid that folds back visibly tints the glare blue-green);
* ``GET /api/export.png`` / ``GET /api/export.exr``: the view (``write_png``) and the HDR with glare
  (``write_exr``);
* ``POST /api/upload``: an EXR file as the body; a damaged file is a 400 with the library's
  one-line error, and nothing changes;
* ``GET /api/source?x=X&y=Y``: the Eq. 20 radial profile and needle measure around a pixel.
"""

from __future__ import annotations

import ipaddress
import json
import os
import sys
import tempfile
import threading
import warnings
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import parse_qs, unquote, urlsplit

from ..errors import ParameterError

__all__ = ["make_server", "serve", "ASSETS", "is_loopback"]

ASSETS = {"index.html": "text/html; charset=utf-8", "viewer.js": "text/javascript; charset=utf-8",
          "response.frag": "text/plain; charset=utf-8"}
"""The files the server sends (package data under ``torchglare/viewer/static``) and their types."""
MAX_UPLOAD = 1 << 30


def _one_line(text) -> str:
    return " ".join(str(text).split())


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def progress_bars() -> list[dict]:
    """The tqdm bars running in this process (the library's own, e.g. the spectral PSF's), as
    ``{"desc", "n", "total"}``."""
    from tqdm import tqdm

    bars = []
    for bar in list(getattr(tqdm, "_instances", ())):
        bars.append({"desc": str(bar.desc or ""), "n": int(bar.n), "total": None if bar.total is None else int(bar.total)})
    return bars


def _asset(name: str) -> bytes:
    return resources.files("torchglare.viewer").joinpath("static", name).read_bytes()


class _Handler(BaseHTTPRequestHandler):
    server_version = "torchglare-viewer"
    protocol_version = "HTTP/1.0"  # one request per connection: no handler thread idles on a kept-alive socket

    def log_message(self, format, *args):  # noqa: A002 - the base class's name
        if self.server.verbose:
            super().log_message(format, *args)

    # ---- replies ----
    def _send(self, status: int, body: bytes, ctype: str, headers: dict | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, value, status: int = 200) -> None:
        self._send(status, json.dumps(value).encode(), "application/json")

    def _error(self, status: int, message: str) -> None:
        self._json({"error": _one_line(message)}, status)

    def _body(self) -> bytes:
        n = int(self.headers.get("Content-Length") or 0)
        if n < 0 or n > MAX_UPLOAD:
            raise ParameterError(f"the request body must be 0–{MAX_UPLOAD} bytes, got {n}")
        return self.rfile.read(n)

    # ---- routes ----
    def do_GET(self):  # noqa: N802 - http.server's name
        self._route("GET")

    def do_HEAD(self):  # noqa: N802
        self._route("GET")

    def do_POST(self):  # noqa: N802
        self._route("POST")

    def _route(self, method: str) -> None:
        url = urlsplit(self.path)
        path = unquote(url.path)
        state = self.server.state
        try:
            if method == "GET" and path in ("/", "/index.html"):
                return self._send(200, _asset("index.html"), ASSETS["index.html"])
            if method == "GET" and path.startswith("/static/"):
                name = path[len("/static/"):]
                if name not in ASSETS:  # exact names only: no '..', no other file of the package
                    return self._error(404, f"no such asset: {path}")
                return self._send(200, _asset(name), ASSETS[name])
            if method == "GET" and path == "/api/constants":
                from ..response import response_constants

                return self._json(response_constants())
            if path == "/api/state":
                if method == "POST":
                    values = json.loads(self._body() or b"{}")
                    recompute = state.update(values)
                    return self._json({"state": state.settings(), "recomputed": recompute})
                return self._json(state.settings())
            if method == "GET" and path == "/api/progress":  # never waits for the lock of a computation
                return self._json({"busy": state.busy, "bars": progress_bars()})
            if method == "GET" and path == "/api/stimulus":
                with state.lock:
                    data = state.texture()
                    h, w = state.image.shape[-2:]
                    plan = state.stimulus().info.plan
                aliasing = "" if plan is None else f"{plan.bounds.get('pupil_aliasing', float('nan')):.3g}"
                return self._send(200, data, "application/octet-stream",
                                  {"X-Width": str(w), "X-Height": str(h), "X-Pupil-Aliasing": aliasing})
            if method == "GET" and path in ("/api/export.png", "/api/export.exr"):
                return self._export(path.rsplit(".", 1)[1])
            if method == "POST" and path == "/api/upload":
                return self._upload(parse_qs(url.query).get("name", ["upload.exr"])[0])
            if method == "GET" and path == "/api/source":
                q = parse_qs(url.query)
                from .source import describe_source

                try:
                    x, y = int(q["x"][0]), int(q["y"][0])
                except (KeyError, ValueError):
                    raise ParameterError(f"/api/source takes the pixel as whole numbers ?x=…&y=…, got {url.query!r}") from None
                return self._json(describe_source(state, x, y))
            return self._error(404, f"no such path: {path}")
        except (ParameterError, ValueError, KeyError) as e:  # a bad request: say what to change
            return self._error(400, str(e))
        except Exception as e:  # noqa: BLE001 - the server keeps serving; the page shows the message
            return self._error(500, f"{type(e).__name__}: {e}")

    def _export(self, kind: str) -> None:
        from ..io import write_exr, write_png

        state = self.server.state
        with tempfile.TemporaryDirectory() as folder:
            out = os.path.join(folder, f"view.{kind}")
            with state.lock:
                if kind == "png":
                    write_png(out, state.display().float())
                else:
                    write_exr(out, state.hdr().float(), pixel_type="float")
            with open(out, "rb") as f:
                data = f.read()
        ctype = "image/png" if kind == "png" else "image/x-exr"
        self._send(200, data, ctype, {"Content-Disposition": f'attachment; filename="torchglare-view.{kind}"'})

    def _upload(self, name: str) -> None:
        import torch

        from ..io import read_exr

        data = self._body()
        with tempfile.TemporaryDirectory() as folder:
            path = os.path.join(folder, "upload.exr")
            with open(path, "wb") as f:
                f.write(data)
            try:
                image = read_exr(path)
            except OSError as e:  # ExrError: the library's one-line message
                return self._error(400, _one_line(e).replace(path, os.path.basename(name)))
        state = self.server.state
        state.replace_image(image.to(torch.float64), os.path.basename(name))
        return self._json({"state": state.settings()})


def make_server(state, host: str = "127.0.0.1", port: int = 0, *, allow_remote: bool = False,
                verbose: bool = False) -> ThreadingHTTPServer:
    """A server for ``state`` (a :class:`~torchglare.viewer.ViewerState`) bound to ``host:port``
    (port 0: any free one). A non-loopback ``host`` needs ``allow_remote`` (the ``--host`` option)
    and warns: the viewer has no authentication."""
    if not is_loopback(host):
        if not allow_remote:
            raise ParameterError(f"the viewer binds to 127.0.0.1 only; binding to {host!r} needs --host {host}")
        warnings.warn(f"the viewer listens on {host}: anyone who can reach it can read the image and its files' "
                      "exports (no authentication)", stacklevel=2)
    server = ThreadingHTTPServer((host, port), _Handler)
    server.daemon_threads = True
    server.state, server.verbose = state, verbose
    return server


def serve(server: ThreadingHTTPServer, *, open_browser: bool = True, out=None) -> None:
    """Print ``serving on http://HOST:PORT/``, open a browser, and serve until Ctrl-C."""
    out = out or sys.stdout
    host, port = server.server_address[:2]
    url = f"http://{host if ':' not in host else f'[{host}]'}:{port}/"
    print(f"serving on {url}", file=out, flush=True)
    if open_browser:
        import webbrowser

        threading.Thread(target=webbrowser.open, args=(url,), daemon=True).start()
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("torchglare view: stopped", file=out, flush=True)
    finally:
        server.server_close()
