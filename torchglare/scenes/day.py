"""Procedural daytime scene: a sunny street, a car whose chrome and glass reflect the sun, in cd/m².

Luminances are typical orders of magnitude for a clear day (about 10⁵ lx of sunlight):

* sky 3·10³–7·10³ cd/m², a sunlit stone façade 2·10³ cd/m², asphalt in the sun 10³ cd/m²,
  the shaded side of the street 3·10² cd/m², dark interiors behind windows and doors 10–40 cd/m²,
  tyres 15 cd/m²;
* specular reflections of the sun (1.6·10⁹ cd/m²) in clear coat, chrome and glass: 2·10⁷–10⁸
  cd/m² over about a pixel — the secondary light sources of the paper's Fig. 14.

Some highlights lie on dark surroundings (tyres, windows, the open door: their glare shows) and
some on bright ones (the roof against the sky: it hardly shows), as in the paper's Sec. 7.3.
"""

from __future__ import annotations

import numpy as np
import torch

from .draw import rgb_of
from .scene import scene_builder

__all__ = ["daytime"]


def _day(cv, cam, rng, w):
    """A sunny street: a façade with windows and an open door, a parked car with sun glints."""
    hz = cam.horizon

    def sky(y):
        zenith = rgb_of(1.0, (0.35, 0.55, 1.0), w)[:, None, None]
        low = rgb_of(1.0, (0.75, 0.85, 1.0), w)[:, None, None]
        t = ((hz - y) / hz).clamp(0, 1)
        return zenith * (3000.0 * t) + low * (7000.0 * (1 - t))

    cv.fill(sky)

    # the façade across the street (a plane at 26 m), sunlit stone, and a shaded building on the right
    z_wall = 40.0
    top = cam.project(0, 7.5, z_wall)[1]
    ground_y = cam.project(0, 0.0, z_wall)[1]
    stone = rgb_of(1.0, (1.0, 0.9, 0.75), w)
    split = cv.aspect * 0.72
    cv.rect(-0.01, top, split, ground_y + 0.002, stone * 1800.0)
    rows = slice(int(np.ceil(top * cv.height)), int(np.floor(ground_y * cv.height)))
    cols = slice(0, int(np.floor(split * cv.height)))
    cv.multiply(cv.noise(rng, 90, 0.06)[rows, cols], where=(rows, cols))  # stone texture
    cv.rect(split, top - 0.12, cv.aspect + 0.01, ground_y + 0.002, rgb_of(300.0, (0.8, 0.85, 1.0), w))
    s = cam.scale(z_wall)
    windows = []
    for yw in (3.0, 5.2):
        for xw in np.arange(-24.0, 20.0, 3.0):
            x0, y0 = cam.project(xw, yw + 1.6, z_wall)
            x1, y1 = cam.project(xw + 1.5, yw, z_wall)
            if x1 > split - 0.01:
                continue
            cv.rect(x0 - 0.12 * s, y0 - 0.12 * s, x1 + 0.12 * s, y1 + 0.12 * s, stone * 2600.0)  # sills and frames
            cv.rect(x0, y0, x1, y1, rgb_of(rng.uniform(15, 45), (0.9, 0.95, 1.0), w))  # glass over a dark room
            windows.append((x0, y0, x1, y1))
    door = cam.project(-9.0, 2.6, z_wall), cam.project(-5.5, 0.0, z_wall)
    cv.rect(door[0][0], door[0][1], door[1][0], door[1][1], rgb_of(8.0, (1.0, 0.9, 0.8), w))  # the open door: indoors
    for xw in np.arange(split + 0.02, cv.aspect - 0.02, 0.05):  # windows of the shaded building
        for yw in np.arange(top - 0.1, ground_y - 0.04, 0.05):
            cv.rect(xw, yw, xw + 0.022, yw + 0.028, rgb_of(rng.uniform(20, 50), (0.9, 0.95, 1.0), w))

    # pavement and road
    where, xs, ys = cv.box(0, ground_y, cv.aspect, 1.0)
    gx, gz = cam.ground(xs.expand(ys.shape[0], -1), ys.expand(-1, xs.shape[1]))
    grain = cv.noise(rng, 160, 0.08)[where]
    pavement = gz > z_wall - 5.0
    grey = rgb_of(1.0, (1.0, 0.97, 0.92), w)[:, None, None]
    ground = torch.where(pavement, grey * 1500.0, grey * 900.0) * grain
    cv.paint(where, torch.ones_like(gx), ground)
    kerb = cam.project(0, 0.0, z_wall - 5.0)[1]
    cv.rect(-0.01, kerb - 0.003, cv.aspect + 0.01, kerb + 0.002, rgb_of(2200.0, (1, 1, 1), w))

    p, wheels = _car(cv, cam, w)

    background = cv.image.clone()
    sources = []  # ((x, y) in pixels, luminance, area in pixels)

    def glint(x, y, radius_px, lum):
        a = cv.disc(x, y, radius_px / 540.0, rgb_of(lum, (1, 1, 0.97), w), exact_area=True)  # sizes fixed at 540 rows
        sources.append((cv.to_pixels(x, y), lum, a))

    strength = lambda lo, hi: float(np.exp(rng.uniform(np.log(lo), np.log(hi))))  # noqa: E731
    for wx, wy in wheels:  # on the rims, against the dark tyre
        cx, cy = p(wx - 0.2 * 0.8, wy + 0.2 * 0.6)
        glint(cx, cy, 0.7, strength(4e7, 1e8))
    glint(*p(0.45, 1.30), 0.6, strength(3e7, 6e7))  # window frame, against the dark glass
    glint(*p(-0.4, 1.45), 0.8, strength(4e7, 8e7))  # roof edge, against the bright sky
    glint(*p(1.0, 0.575), 0.6, strength(3e7, 6e7))  # chrome strip, against red paint
    glint(*p(2.18, 0.70), 0.6, strength(2e7, 5e7))  # headlight glass
    for k in rng.choice(len(windows), size=min(2, len(windows)), replace=False):  # window panes across the street
        x0, y0, x1, y1 = windows[int(k)]
        glint(x0 + 0.3 * (x1 - x0), y0 + 0.3 * (y1 - y0), 0.5, strength(2e7, 4e7))
    glint(door[0][0] + 0.6 * (door[1][0] - door[0][0]), door[0][1] + 0.4 * (door[1][1] - door[0][1]), 0.5, 3e7)  # glass door

    return background, sources


daytime = scene_builder(
    "daytime", "day", _day, camera_height=1.5, horizon=0.47, pupil_radius=1e-3, when="day",
    description="sunny street: façade 1.8e3 cd/m², sky 3e3–7e3, sun glints on a car 2e7–1e8 cd/m²",
    seeds="the window interiors, the stone and asphalt texture and the glints' strengths")


def _car(cv, cam, w):
    """The car, side on, 11 m away, in the sun; returns its projection ``p(x, y)`` and wheel positions."""
    z = 11.0
    p = lambda x, y: cam.project(x - 0.3, y, z)  # noqa: E731
    sc = cam.scale(z)
    cx, cy = p(0.0, 0.0)
    cv.ellipse(cx, cy + 0.2 * sc * 0.1, 2.6 * sc, 0.12 * sc, rgb_of(120.0, (0.9, 0.9, 1.0), w))  # shadow
    paint = rgb_of(1.0, (0.75, 0.08, 0.06), w)
    cv.polygon([p(-2.3, 0.30), p(2.2, 0.30), p(2.28, 0.70), p(1.3, 0.86), p(-2.2, 0.92), p(-2.36, 0.62)], paint * 450.0)
    cv.polygon([p(-1.75, 0.86), p(1.15, 0.84), p(0.5, 1.42), p(-1.3, 1.45)], paint * 380.0)
    front_w = [p(0.08, 0.93), p(0.98, 0.92), p(0.48, 1.34), p(0.08, 1.35)]
    rear_w = [p(-1.58, 0.94), p(-0.06, 0.93), p(-0.06, 1.35), p(-1.22, 1.37)]
    for win in (front_w, rear_w):
        cv.polygon(win, rgb_of(30.0, (0.85, 0.9, 1.0), w))  # dark glass, the interior behind
    cv.rect(*p(-2.25, 0.60), *p(2.2, 0.55), rgb_of(700.0, (0.95, 0.95, 1.0), w))  # chrome strip
    wheels = ((-1.45, 0.33), (1.38, 0.33))
    for wx, wy in wheels:
        cx, cy = p(wx, wy)
        cv.disc(cx, cy, 0.34 * sc, rgb_of(12.0, (1, 1, 1), w))  # tyre
        cv.disc(cx, cy, 0.2 * sc, rgb_of(350.0, (0.95, 0.95, 1.0), w))  # rim
        cv.disc(cx, cy, 0.06 * sc, rgb_of(60.0, (1, 1, 1), w))  # hub
    cv.ellipse(*p(2.15, 0.66), 0.1 * sc, 0.07 * sc, rgb_of(1800.0, (1, 1, 0.95), w))  # headlight
    cv.ellipse(*p(-2.3, 0.78), 0.06 * sc, 0.06 * sc, rgb_of(150.0, (1, 0.1, 0.05), w))  # tail light
    return p, wheels
