"""The viewer in a real headless browser (Debian's Chromium, software WebGL2): the page loads and
draws, the controls redraw, the shader's pixels equal GlareResponse's, a warm lamp's glare has
``torchglare render``'s colour, the settings JSON round-trips through ``torchglare render --settings``,
a folding pupil grid is reported, and a damaged upload is reported while the server goes on."""

import json
import re
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import torch

from torchglare.cli import main
from torchglare.response import GlareResponse

from .conftest import open_page

DOCS = Path(__file__).resolve().parents[2] / "docs"


def pixels(page) -> np.ndarray:
    """The canvas as ``(H, W, 4)`` uint8, rows from the top (read back with gl.readPixels)."""
    px = page.evaluate("window.torchglare.pixels()")
    return np.array(px["rows"], dtype=np.uint8).reshape(px["height"], px["width"], 4)


def set_control(page, name: str, value) -> None:
    """Type ``value`` into control ``name`` and fire its ``input`` event (what a user's edit does)."""
    if page.eval_on_selector(f"#{name}", "e => e.tagName") == "SELECT":
        page.select_option(f"#{name}", str(value))  # dispatches `input` and `change`
    else:
        page.fill(f"#{name}", str(value))  # dispatches `input`


def get(url: str):
    with urllib.request.urlopen(url, timeout=30) as r:
        return r.read()


def test_page_loads_and_draws(page, viewer):
    assert page.eval_on_selector("canvas", "c => c.id") == "view"
    img = pixels(page)
    assert img.shape == (48, 64, 4)
    assert (img[..., 3] == 255).all()
    assert img[..., :3].std() > 5, "the canvas is blank"
    assert img[20, 30, :3].min() == 255  # the source is white; its glare lies around it
    assert img[20, 30 + 3, :3].mean() > img[45, 60, :3].mean()


def test_reference_white_redraws(page, viewer):
    url, state = viewer
    before = pixels(page)
    set_control(page, "ref_white", 5.0)
    after = pixels(page)
    assert (after[..., :3].astype(int) - before[..., :3]).mean() > 10, "a lower white must brighten the view"
    page.evaluate("window.torchglare.flush()")
    assert json.loads(get(url + "api/state"))["ref_white"] == 5.0


SETTINGS = [
    dict(ref_white=20.0, ref_black=0.0, k_cone=1.0, k_rod=1.0, rod_saturation=10.0, background=0.0, encoding="linear"),
    dict(ref_white=3.0, ref_black=0.02, k_cone=0.7, k_rod=2.5, rod_saturation=4.0, background=0.01, encoding="srgb"),
    dict(ref_white=1e3, ref_black=0.5, k_cone=1.8, k_rod=0.3, rod_saturation=10.0, background=0.0, encoding="linear"),
]


@pytest.mark.parametrize("settings", SETTINGS)
def test_shader_equals_glare_response(page, viewer, settings):
    """Every pixel within 1/255 of GlareResponse on the same stimulus (the shader gets it in float32)."""
    _, state = viewer
    for name, value in settings.items():
        set_control(page, name, value)
    got = pixels(page)[..., :3].astype(np.float64) / 255
    st = state.stimulus()
    response = GlareResponse(ref_black=settings["ref_black"], ref_white=settings["ref_white"], k_cone=settings["k_cone"],
                             k_rod=settings["k_rod"], rod_saturation=settings["rod_saturation"],
                             encoding=settings["encoding"])
    with torch.no_grad():
        want = response(st.lms[None], st.rod[None], settings["background"] or None)[0].clamp(0, 1)
    want = want.permute(1, 2, 0).numpy()
    err = np.abs(got - want)
    assert err.max() <= 1 / 255 + 1e-9, f"worst pixel {np.unravel_index(err.argmax(), err.shape)}: {err.max() * 255:.2f}/255"
    assert 0.05 < want.mean() < 0.95  # the comparison sees a real range of values


def test_settings_round_trip_through_render(page, viewer, tmp_path, tiny_exr):
    url, _ = viewer
    for name, value in dict(ref_white=7.5, k_cone=1.3, k_rod=0.8, encoding="srgb").items():
        set_control(page, name, value)
    page.evaluate("window.torchglare.flush()")
    with page.expect_download() as d:
        page.click("#export_json")
    settings_file = tmp_path / "settings.json"
    d.value.save_as(settings_file)
    saved = json.loads(settings_file.read_text())
    assert saved["ref_white"] == 7.5 and saved["k_cone"] == 1.3 and saved["encoding"] == "srgb"
    view_png = get(url + "api/export.png")
    out = tmp_path / "render.png"
    assert main(["render", str(tiny_exr), str(out), "--settings", str(settings_file), "--no-cache", "--quiet"]) == 0
    assert out.read_bytes() == view_png
    from torchglare.viewer.state import RESPONSE_SETTINGS

    assert set(RESPONSE_SETTINGS) <= set(saved)


def read_png(path) -> np.ndarray:
    """``(H, W, 3)`` in [0, 1] of an 8-bit PNG (Pillow, which matplotlib brings)."""
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=np.float64) / 255


def test_page_shows_renders_colour_of_a_warm_lamp(browser_context, warm_viewer, warm_exr, tmp_path):
    """The page's glare around a warm lamp (spectrum A) has ``torchglare render``'s colour at the same
    settings: per channel, the mean over the glare annulus within 2/255 (each of the two is rounded
    to 8 bits, ±0.5/255, and the shader's float32 stays within 1/255 of the library per pixel), and
    the hue is not turned (red > green > blue in both, as the lamp is). Catches what the data path
    from the server to the canvas could do to colour: channel order, matrix, texture upload."""
    from .conftest import WARM_ANNULUS, WARM_CENTRE, annulus_mean, open_page, render_settings

    url, state = warm_viewer
    page = open_page(browser_context, url)
    got = pixels(page)[..., :3].astype(np.float64) / 255
    page.close()
    out = tmp_path / "render.png"
    assert main(["render", str(warm_exr), str(out), "--settings", str(render_settings(state, tmp_path)), "--no-cache",
                 "--quiet"]) == 0
    want = read_png(out)
    g, w = annulus_mean(got, WARM_CENTRE, WARM_ANNULUS), annulus_mean(want, WARM_CENTRE, WARM_ANNULUS)
    assert np.abs(g - w).max() <= 2 / 255, f"page {g * 255} vs render {w * 255} (/255)"
    assert w[0] - w[2] > 10 / 255 and (np.diff(g) < 0).all() and (np.diff(w) < 0).all(), (g * 255, w * 255)
    assert np.abs(got - want).max() <= 1.5 / 255  # and pixel by pixel


def library_error(tmp_path, name: str, data: bytes) -> str:
    """The one-line message of :func:`torchglare.io.read_exr` for ``data`` in a file called ``name``."""
    from torchglare.io import read_exr

    path = tmp_path / name
    path.write_bytes(data)
    with pytest.raises(OSError) as e:
        read_exr(path)
    return " ".join(str(e.value).split()).replace(str(path), name)


def test_damaged_upload_is_reported_and_the_server_goes_on(page, viewer, tiny_exr, tmp_path):
    url, state = viewer
    before = pixels(page)
    good = Path(tiny_exr).read_bytes()
    for name, data in (("broken.exr", b"this is not an EXR file"), ("cut.exr", good[: len(good) // 2])):
        page.set_input_files("#upload", files=[{"name": name, "mimeType": "image/x-exr", "buffer": data}])
        page.wait_for_function("document.body.dataset.ready === '1' && document.getElementById('error').textContent !== ''")
        message = page.inner_text("#error")
        assert message == library_error(tmp_path, name, data) and name in message and "\n" not in message, message
        page.evaluate("document.getElementById('error').textContent = ''")
    assert json.loads(get(url + "api/state"))["source"] == str(tiny_exr)
    assert (pixels(page) == before).all()
    page.set_input_files("#upload", files=[{"name": "again.exr", "mimeType": "image/x-exr", "buffer": good}])
    page.wait_for_function("document.body.dataset.ready === '1' && document.getElementById('status').textContent.startsWith('again')")
    assert page.inner_text("#error") == ""
    assert json.loads(get(url + "api/state"))["source"] == "again.exr"


def test_scene_control_recomputes(page, viewer):
    url, state = viewer
    before = pixels(page)
    page.fill("#particle_seed", "7")
    page.dispatch_event("#particle_seed", "change")
    page.wait_for_function("document.body.dataset.ready === '1' && window.torchglare && "
                           "document.getElementById('busy').textContent === ''")
    page.wait_for_function("fetch('/api/state').then(r => r.json()).then(s => s.particle_seed === 7)")
    assert state.settings()["particle_seed"] == 7
    assert page.inner_text("#error") == ""
    assert (pixels(page) != before).any(), "another eye must give another glare pattern"


def test_click_a_source(page, viewer):
    page.click("#view", position={"x": 30.5 * page.eval_on_selector("#view", "c => c.clientWidth / c.width"),
                                  "y": 20.5 * page.eval_on_selector("#view", "c => c.clientHeight / c.height")})
    page.wait_for_function("document.querySelector('#source pre') !== null")
    text = page.inner_text("#source pre")
    assert "pixel (30, 20)" in text and "a source" in text and "needles" in text
    assert page.eval_on_selector_all("#source img", "imgs => imgs.length") == 2


HEADLIGHTS = (74.5, 87.5)  # (row, column) between the oncoming headlights of the 240×135 night scene, seed 0


def test_screenshot_for_the_readme(browser_context, psf_cache, tmp_path):
    """The README's picture: the night scene, small and coarse (taken by every run into a temporary
    folder; ``TORCHGLARE_UPDATE_DOCS=1`` writes docs/viewer.png, to commit when it changes).

    The pupil grid is capped at 4096 samples, not fewer: at 1024 the particles' halos fold back into
    the window at 2e3 JND (the plan's bound), and since the transform's field of view grows with the
    wavelength the short wavelengths fold back most: the glare came out teal (red 0.26, blue 0.35 of
    r+g+b 9–20 px from the headlights, green/red 1.53). At 2048 (2.5e2 JND) the far halo, 20–40 px
    out, is still greenish (green/red 1.06); at 4096 (31 JND) both rings are neutral-warm (red 0.35,
    blue 0.32, green/red 0.96), as in render's own output."""
    import math
    import os

    import torchglare.scenes as scenes
    from torchglare.viewer import ViewerState

    from .conftest import annulus_mean, start

    scene = scenes.SCENES["night"](135, 240, seed=0, dtype=torch.float64)
    near = (scene.positions.flip(1) - torch.tensor(HEADLIGHTS, dtype=torch.float64)).norm(dim=1)
    assert int((near < 8).sum()) >= 2, "the headlights moved: update HEADLIGHTS"
    state = ViewerState(scene.image, "scene:night", {"fov": math.degrees(scene.field_of_view), "pupil_radius": scene.pupil_radius,
                                                     "max_wavelengths": 16, "max_window": 41, "max_pupil_size": 4096},
                        cache=psf_cache)
    state.stimulus()  # before the page asks for it (tens of seconds on 2 cores: more than the page's wait)
    server, url = start(state)
    try:
        page = open_page(browser_context, url)
        page.set_viewport_size({"width": 1100, "height": 760})
        page.add_style_tag(content="#view { width: 720px; }")
        set_control(page, "ref_white", 400)
        img = pixels(page)
        assert img[..., :3].std() > 5
        target = DOCS / "viewer.png" if os.environ.get("TORCHGLARE_UPDATE_DOCS") == "1" else tmp_path / "viewer.png"
        target.parent.mkdir(exist_ok=True)
        page.screenshot(path=str(target))
        page.close()
    finally:
        server.shutdown()
        server.server_close()
    assert target.stat().st_size > 10_000
    for ring in ((9.0, 20.0), (20.0, 40.0)):
        r, g, b = annulus_mean(img[..., :3].astype(np.float64), HEADLIGHTS, ring) / 255
        assert g < r and b < r, f"the headlights' glare {ring} px out is tinted: RGB {r:.3f} {g:.3f} {b:.3f}"


def test_status_says_when_the_pupil_grid_folds_halos_back(browser_context, warm_viewer):
    """The warm lamp at a 256-sample pupil grid: the plan's bound on the folded-back halos is far above
    1 JND and the status line says so; the max pupil size control recomputes, and at 1024 samples
    (below 1 JND) the warning goes."""
    from .conftest import open_page

    url, state = warm_viewer
    page = open_page(browser_context, url)
    bound = state.stimulus().info.plan.bounds["pupil_aliasing"]
    said = re.search(r"fold back at (\S+) JND", page.inner_text("#status"))
    assert bound > 1 and said and float(said.group(1)) == pytest.approx(bound, rel=0.05), page.inner_text("#status")
    assert page.input_value("#max_pupil_size") == "256"
    page.fill("#max_pupil_size", "1024")
    page.dispatch_event("#max_pupil_size", "change")
    page.wait_for_function("document.body.dataset.ready === '1' && document.getElementById('busy').textContent === '' && "
                           "!document.getElementById('status').textContent.includes('fold back')", timeout=60000)
    assert state.settings()["max_pupil_size"] == 1024 and state.stimulus().info.plan.bounds["pupil_aliasing"] < 1
    assert page.inner_text("#error") == ""
    page.close()
