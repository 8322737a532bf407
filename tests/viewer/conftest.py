"""Fixtures of the viewer tests: a tiny HDR image, a server on a free loopback port, and Debian's
headless Chromium driven by Playwright (never a downloaded browser)."""

import os
import shutil
import tempfile
import threading

import pytest
import torch

from torchglare.io import write_exr
from torchglare.viewer import ViewerState, make_server

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
# tiny and fast: 64×48 pixels, 4° field of view, 3 wavelengths, a 21-pixel window
SETTINGS = {"fov": 4.0, "pupil_radius": 2e-3, "max_wavelengths": 3, "max_window": 21, "max_pupil_size": 256,
            "ref_white": 20.0}


# a warm lamp (spectrum A) on a dark grey background: its glare annulus is clearly orange, so a
# channel swap, a transposed LMS → RGB matrix or a tint of the preview shows in its mean colour
WARM_SETTINGS = {**SETTINGS, "spectrum": "A", "ref_white": 50.0, "encoding": "srgb"}
WARM_CENTRE = (24, 32)
WARM_ANNULUS = (6.0, 12.0)  # pixels from the lamp's centre: glare, none of it saturated


def warm_image() -> torch.Tensor:
    """A 3×3 warm lamp (linear RGB 1 : 0.62 : 0.3, 2e4 cd/m² red) at :data:`WARM_CENTRE` on 0.02 cd/m² grey, ``(3, 48, 64)``."""
    img = torch.full((3, 48, 64), 0.02, dtype=torch.float64)
    cy, cx = WARM_CENTRE
    img[:, cy - 1:cy + 2, cx - 1:cx + 2] = torch.tensor([1.0, 0.62, 0.3], dtype=torch.float64)[:, None, None] * 2e4
    return img


def annulus_mean(rgb, centre, radii):
    """Per-channel mean of ``rgb (H, W, C)`` (numpy) over the pixels whose distance from ``centre`` lies in ``radii``."""
    import numpy as np

    y, x = np.mgrid[0:rgb.shape[0], 0:rgb.shape[1]]
    r = np.hypot(y - centre[0], x - centre[1])
    return rgb[(r >= radii[0]) & (r < radii[1])].mean(0)


def tiny_image() -> torch.Tensor:
    """A dim mesopic background with a brighter patch and two point sources, ``(3, 48, 64)`` cd/m²."""
    g = torch.Generator().manual_seed(1)
    img = 0.05 + 0.5 * torch.rand(3, 48, 64, generator=g, dtype=torch.float64)
    img[:, 30:40, 5:20] = torch.tensor([8.0, 5.0, 2.0], dtype=torch.float64)[:, None, None]
    img[:, 20, 30] = 3e4
    img[:, 10, 50] = torch.tensor([9e3, 4e3, 1e3], dtype=torch.float64)
    return img


@pytest.fixture(scope="session")
def tiny_exr(tmp_path_factory):
    path = tmp_path_factory.mktemp("viewer") / "tiny.exr"
    write_exr(path, tiny_image().float(), pixel_type="float")
    return path


@pytest.fixture(scope="session")
def warm_exr(tmp_path_factory):
    path = tmp_path_factory.mktemp("viewer-warm") / "warm.exr"
    write_exr(path, warm_image().float(), pixel_type="float")
    return path


@pytest.fixture
def warm_viewer(warm_exr, psf_cache):
    """``(url, state)`` of a server showing the warm lamp (read back from its EXR file) at :data:`WARM_SETTINGS`."""
    yield from serving(warm_exr, WARM_SETTINGS, psf_cache)


def serving(exr, settings: dict, cache):
    """Yield ``(url, state)`` of a server showing ``exr`` (as read back) at ``settings``; then stop it."""
    from torchglare.io import read_exr

    state = ViewerState(read_exr(exr).to(torch.float64), str(exr), dict(settings), cache=cache)
    server, url = start(state)
    yield url, state
    server.shutdown()
    server.server_close()


def render_settings(state, tmp_path):
    """The viewer's settings as a file for ``torchglare render --settings`` (what the page exports)."""
    import json

    path = tmp_path / "settings.json"
    path.write_text(json.dumps(state.settings()))
    return path


def start(state):
    server = make_server(state, "127.0.0.1", 0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    return server, f"http://127.0.0.1:{server.server_address[1]}/"


@pytest.fixture(scope="session")
def psf_cache(tmp_path_factory):
    """A PSF cache of the test session's own (each kernel is computed once, never read from the user's)."""
    return tmp_path_factory.mktemp("psf-cache")


@pytest.fixture
def viewer(tiny_exr, psf_cache):
    """``(url, state)`` of a server showing the tiny image (as read back from its EXR file)."""
    yield from serving(tiny_exr, SETTINGS, psf_cache)


@pytest.fixture(scope="session")
def browser_context():
    if not os.path.exists(CHROMIUM) or not _has_playwright():
        if os.environ.get("CI"):
            pytest.fail(f"{CHROMIUM} or playwright is missing: .ci/run installs them")
        pytest.skip(f"{CHROMIUM} or playwright is missing (apt-get install chromium; pip install -e '.[test]')")
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="torchglare-chromium-")
    with sync_playwright() as p:
        context = p.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                                       headless=True, accept_downloads=True)
        yield context
        context.close()
    shutil.rmtree(profile, ignore_errors=True)


def _has_playwright() -> bool:
    try:
        import playwright  # noqa: F401
    except ImportError:
        return False
    return True


def open_page(context, url: str):
    """A page at ``url`` once its first frame is drawn (``document.body.dataset.ready``)."""
    page = context.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(url)
    page.wait_for_function("document.body.dataset.ready === '1'", timeout=30000)
    assert not errors, errors
    assert page.inner_text("#error") == ""
    return page


@pytest.fixture
def page(browser_context, viewer):
    p = open_page(browser_context, viewer[0])
    yield p
    p.close()
