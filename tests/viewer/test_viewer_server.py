"""The viewer's server without a browser: loopback only, its own assets only, bad requests answered
with one line while it goes on serving, settings checked, and the exported constants."""

import http.client
import json
import math
import warnings

import kornia
import numpy as np
import pytest
import torch

from torchglare.errors import ParameterError
from torchglare.response import SRGB_CURVE, brightness, response_constants
from torchglare.viewer import ViewerState, is_loopback, make_server
from torchglare.viewer.state import check_settings

from .conftest import SETTINGS, tiny_image


def request(url: str, method: str, path: str, body: bytes | None = None):
    host, port = url.split("//")[1].rstrip("/").split(":")
    c = http.client.HTTPConnection(host, int(port), timeout=60)
    c.putrequest(method, path, skip_accept_encoding=True)  # the path goes out as written: no normalisation
    c.putheader("Content-Length", str(len(body or b"")))
    c.endheaders(body)
    r = c.getresponse()
    data = r.read()
    c.close()
    return r.status, data


def test_refuses_non_loopback_bind_without_host():
    state = ViewerState(tiny_image(), "tiny", dict(SETTINGS), cache=False)
    for host in ("0.0.0.0", "192.168.1.7", "::", "example.org"):
        with pytest.raises(ParameterError, match="127.0.0.1 only"):
            make_server(state, host, 0)
    with pytest.warns(UserWarning, match="no authentication"):
        server = make_server(state, "0.0.0.0", 0, allow_remote=True)
    server.server_close()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        make_server(state, "127.0.0.1", 0).server_close()
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost") and not is_loopback("10.0.0.1")


@pytest.mark.parametrize("path", ["/static/../server.py", "/static/%2e%2e/state.py", "/static/..%2fstate.py",
                                  "/../../../etc/passwd", "/static/__init__.py", "/static/", "/static//etc/passwd",
                                  "/static/static/index.html", "/server.py", "/api/../server.py"])
def test_paths_outside_the_assets_are_refused(viewer, path):
    status, body = request(viewer[0], "GET", path)
    assert status == 404
    assert b"import" not in body and b"root:" not in body
    assert "error" in json.loads(body)


def test_assets_and_api(viewer):
    url, state = viewer
    for path, marker in (("/", b'id="view"'), ("/static/viewer.js", b"webgl2"), ("/static/response.frag", b"#version 300 es")):
        status, body = request(url, "GET", path)
        assert status == 200 and marker in body
    status, body = request(url, "GET", "/api/stimulus")
    st = state.stimulus()
    got = np.frombuffer(body, dtype=np.float32).reshape(48, 64, 4)
    np.testing.assert_array_equal(got[..., :3], st.lms.permute(1, 2, 0).float().numpy())
    np.testing.assert_array_equal(got[..., 3], st.rod[0].float().numpy())
    c = http.client.HTTPConnection(*url.split("//")[1].rstrip("/").split(":"), timeout=60)
    c.request("GET", "/api/stimulus")
    aliasing = c.getresponse().getheader("X-Pupil-Aliasing")
    c.close()
    assert float(aliasing) == pytest.approx(st.info.plan.bounds["pupil_aliasing"], rel=1e-2) and float(aliasing) > 0


def test_bad_requests_get_one_line_and_the_server_goes_on(viewer):
    url, state = viewer
    before = request(url, "GET", "/api/state")[1]
    for method, path, body, words in (
        ("POST", "/api/upload?name=x.exr", b"garbage", "x.exr"),
        ("POST", "/api/state", b"{not json", "Expecting"),
        ("POST", "/api/state", json.dumps({"ref_white": -1}).encode(), "ref_white must be positive"),
        ("POST", "/api/state", json.dumps({"ref_black": 50.0}).encode(), "higher combined brightness"),
        ("POST", "/api/state", json.dumps({"k_kone": 1}).encode(), "unknown setting 'k_kone'"),
        ("GET", "/api/source?x=999&y=0", None, "must lie in the image"),
        ("GET", "/api/source?y=0", None, "takes the pixel as whole numbers"),  # was the bare KeyError "'x'"
        ("GET", "/api/source?x=a&y=0", None, "takes the pixel as whole numbers"),
        ("POST", "/api/state", json.dumps({"max_window": 2}).encode(), "max_window must be a window of at least 3"),
    ):
        status, reply = request(url, method, path, body)
        message = json.loads(reply)["error"]
        assert status == 400 and words in message and "\n" not in message, (path, message)
    assert request(url, "GET", "/api/state")[1] == before  # a refused change changes nothing


def test_scene_setting_recomputes_and_returns_are_cached(viewer):
    url, state = viewer
    first = state.stimulus()
    status, reply = request(url, "POST", "/api/state", json.dumps({"ref_white": 9.0}).encode())
    assert status == 200 and json.loads(reply)["recomputed"] is False and state.stimulus() is first
    status, reply = request(url, "POST", "/api/state", json.dumps({"particle_seed": 3}).encode())
    assert status == 200 and json.loads(reply)["recomputed"] is True
    assert not torch.equal(state.stimulus().lms, first.lms)  # another eye, another glare
    request(url, "POST", "/api/state", json.dumps({"particle_seed": 0}).encode())
    assert state.stimulus() is first  # back to the earlier setting: no recomputation


def test_exports(viewer, tmp_path):
    from torchglare.io import read_exr

    url, state = viewer
    status, png = request(url, "GET", "/api/export.png")
    assert status == 200 and png[:8] == b"\x89PNG\r\n\x1a\n"
    status, exr = request(url, "GET", "/api/export.exr")
    (tmp_path / "v.exr").write_bytes(exr)
    np.testing.assert_allclose(read_exr(tmp_path / "v.exr").numpy(), state.hdr().float().numpy(), rtol=1e-6)


def test_check_settings():
    assert check_settings({"ref_white": 3, "max_window": 21}) == {"ref_white": 3.0, "max_window": 21}
    for bad, words in (({"fov": 200.0}, "fov"), ({"max_window": 0}, "max_window"), ({"encoding": "gamma"}, "encoding"),
                       ({"k_rod": math.nan}, "k_rod"), ({"particle_density": 1.5}, "particle_density"), ([1], "object")):
        with pytest.raises(ParameterError, match=words):
            check_settings(bad)


def _fit_brightness(x: np.ndarray, c: dict) -> np.ndarray:
    """B(x) from the exported numbers alone, as the shader evaluates it (float64 numpy)."""
    r = x / c["level_one"]
    s = np.log(np.maximum(r, 1.0))
    m = np.minimum(s, c["span"])
    t = m * 2 / c["span"] - 1
    return np.clip(r, 0, 1) + m * np.polynomial.polynomial.polyval(t, c["poly"]) + (s - m) * c["slope"]


def test_exported_constants_reproduce_the_library():
    c = json.loads(json.dumps(response_constants()))  # what the server sends
    x = np.concatenate([[0.0], np.logspace(-5, 9, 3000)])
    for kind in ("cone", "rod"):
        want = brightness(torch.from_numpy(x), kind).numpy()
        np.testing.assert_allclose(_fit_brightness(x, c[kind]), want, rtol=1e-12, atol=1e-12)
    from torchglare.colorimetry import lms_to_rgb_matrix

    np.testing.assert_array_equal(np.array(c["lms_to_rgb"]), lms_to_rgb_matrix())
    v = torch.linspace(0, 1.2, 2001, dtype=torch.float64)
    k = SRGB_CURVE
    mine = torch.where(v > k["threshold"], k["scale"] * v.clamp_min(k["threshold"]) ** k["exponent"] - k["offset"],
                       k["linear_slope"] * v)
    torch.testing.assert_close(mine, kornia.color.linear_rgb_to_rgb(v.expand(3, -1)[:, None])[0, 0], rtol=0, atol=1e-15)
    from torchglare.response import GlareResponse

    assert c["rod_saturation"] == float(GlareResponse().rod_saturation)


def test_a_setting_the_library_refuses_changes_nothing(viewer):
    url, state = viewer
    before = request(url, "GET", "/api/state")[1]
    first = state.stimulus()
    status, reply = request(url, "POST", "/api/state", json.dumps({"spectrum": "no-such-lamp"}).encode())
    assert status == 400 and "no-such-lamp" in json.loads(reply)["error"]
    assert request(url, "GET", "/api/state")[1] == before and state.stimulus() is first


def test_progress_reports_the_librarys_tqdm_bars(viewer):
    import threading
    import time

    url, state = viewer
    assert json.loads(request(url, "GET", "/api/progress")[1]) == {"busy": False, "bars": []}
    seen = []
    t = threading.Thread(target=request, args=(url, "POST", "/api/state",
                                                json.dumps({"max_wavelengths": 9, "particle_seed": 5}).encode()))
    t.start()
    while t.is_alive():
        seen.append(json.loads(request(url, "GET", "/api/progress")[1]))
        time.sleep(0.005)
    t.join()
    bars = [b for p in seen for b in p["bars"] if b["desc"] == "spectral PSF"]
    assert any(p["busy"] for p in seen) and bars, seen[:3]
    # 9 wavelengths per window that has anchors of its own (the fovea's, where the display's sub-samples are coarse)
    assert all(b["total"] in (9, 18) and 0 <= b["n"] <= b["total"] for b in bars)
    assert json.loads(request(url, "GET", "/api/progress")[1])["busy"] is False


def test_depiction_and_particle_radius_reach_the_glare():
    """The scene controls for the depiction and the particles' median radius build the Glare that render builds."""
    from torchglare.viewer.state import apply_settings

    assert check_settings({"depiction": "physical", "particle_radius": 5e-6}) == {"depiction": "physical",
                                                                                   "particle_radius": 5e-6}
    for bad, words in (({"depiction": "retina"}, "depiction"), ({"particle_radius": 1.0}, "particle_radius")):
        with pytest.raises(ParameterError, match=words):
            check_settings(bad)
    state = ViewerState(tiny_image(), "tiny", {"pupil_radius": 2e-3, "particle_radius": 5e-6, "depiction": "physical"},
                        cache=False)
    g = state.glare()
    assert g.depiction == "physical" and g.eye.particles.median_radius == 5e-6
    assert ViewerState(tiny_image(), "tiny", cache=False).glare().depiction == "fovea"  # the viewer's default
    import argparse

    args = argparse.Namespace(night=False, day=False)
    apply_settings(args, {"depiction": "physical", "particle_radius": 5e-6, "pupil_radius": 2e-3})
    assert args.depiction == "physical" and args.particle_radius == 5e-6


def test_the_pages_data_is_renders_stimulus_in_l_m_s_rod_order(warm_viewer, warm_exr, tmp_path):
    """What the page gets (``/api/stimulus`` and ``/api/constants``' matrix, combined as viewer.js
    and response.frag combine them) is ``torchglare render``'s HDR with glare at the same settings,
    for a warm lamp whose channels differ: a swapped channel, a flipped row order or a transposed
    matrix would change the colour."""
    from torchglare.cli import main
    from torchglare.io import read_exr

    from .conftest import WARM_ANNULUS, WARM_CENTRE, annulus_mean, render_settings

    url, state = warm_viewer
    status, body = request(url, "GET", "/api/stimulus")
    assert status == 200
    texture = np.frombuffer(body, dtype=np.float32).reshape(48, 64, 4).astype(np.float64)
    matrix = np.array(json.loads(request(url, "GET", "/api/constants")[1])["lms_to_rgb"])  # rows are R, G, B
    page_hdr = texture[..., :3] @ matrix.T
    out = tmp_path / "render.exr"
    assert main(["render", str(warm_exr), str(tmp_path / "render.png"), "--settings", str(render_settings(state, tmp_path)),
                 "--exr", str(out), "--no-cache", "--quiet"]) == 0
    want = read_exr(out).permute(1, 2, 0).numpy().astype(np.float64)
    np.testing.assert_allclose(page_hdr, want, rtol=1e-4, atol=1e-6 * np.abs(want).max())
    r, g, b = annulus_mean(page_hdr, WARM_CENTRE, WARM_ANNULUS)
    assert r > 1.3 * g > 1.3 * b > 0, (r, g, b)  # the lamp's glare is warm (the lamp is 1 : 0.62 : 0.3)


def test_the_pages_channels_are_l_m_s_rod_of_the_image():
    """Without a source (no glare) the texture is the image's own stimulus: L, M, S from the
    colorimetry's RGB → LMS matrix and then the scotopic luminance, per pixel, rows from the top."""
    from torchglare.colorimetry import rgb_to_lms_matrix, rgb_to_scotopic_weights

    from .conftest import start

    img = torch.zeros(3, 4, 5, dtype=torch.float64)
    img[:, :2] = torch.tensor([0.08, 0.03, 0.01], dtype=torch.float64)[:, None, None]  # top: orange
    img[:, 2:] = torch.tensor([0.01, 0.03, 0.09], dtype=torch.float64)[:, None, None]  # bottom: blue
    state = ViewerState(img, "two colours", {"fov": 4.0, "pupil_radius": 2e-3, "ref_white": 1.0}, cache=False)
    server, url = start(state)
    try:
        status, body = request(url, "GET", "/api/stimulus")
    finally:
        server.shutdown()
        server.server_close()
    assert status == 200 and state.stimulus().info.source_pixels == 0
    texture = np.frombuffer(body, dtype=np.float32).reshape(4, 5, 4)
    rgb = img.permute(1, 2, 0).numpy()
    np.testing.assert_allclose(texture[..., :3], rgb @ rgb_to_lms_matrix().T, rtol=1e-6)
    np.testing.assert_allclose(texture[..., 3], rgb @ rgb_to_scotopic_weights(), rtol=1e-6)
    assert texture[3, 0, 3] / texture[3, 0, 0] > 2 * texture[0, 0, 3] / texture[0, 0, 0]  # rods favour the blue, L the orange


def test_sources_setting_reaches_the_glare_as_render_builds_it():
    """The lights-as-points setting: the viewer's default is the CLI's, a settings file carries it to render."""
    import argparse

    from torchglare.cli import _parser
    from torchglare.viewer.state import apply_settings

    assert ViewerState(tiny_image(), "tiny", cache=False).glare().sources == "points"
    parsed = _parser("render").parse_args(["render", "a.exr", "b.png", "--fov", "40"])
    assert (parsed.sources, parsed.point_size) == ("points", 64)  # the viewer's defaults are render's
    g = ViewerState(tiny_image(), "tiny", {"sources": "pixels", "point_size": 9}, cache=False).glare()
    assert (g.sources, g.point_size) == ("pixels", 9)
    for bad, words in (({"sources": "blobs"}, "sources"), ({"point_size": 0}, "point_size")):
        with pytest.raises(ParameterError, match=words):
            check_settings(bad)
    args = argparse.Namespace(night=False, day=False)
    apply_settings(args, {"sources": "pixels", "point_size": 9})
    assert (args.sources, args.point_size) == ("pixels", 9)
