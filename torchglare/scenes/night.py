"""Procedural night-driving scene: a lit road, street lights and oncoming headlights, in cd/m².

Luminances are typical published orders of magnitude (not measurements of one place):

* sky 0.002–0.02 cd/m² (dark sky brightening towards the horizon from city light),
* road lit by street lights to about 0.5–2 cd/m² (road-lighting classes M1–M4 ask for
  0.75–2 cd/m² on average; asphalt luminance coefficient q₀ ≈ 0.07 sr⁻¹),
* lamp heads of LED street lights 2·10⁴ cd/m², LED low-beam headlights 10⁶ cd/m²,
  red tail lights 400 cd/m², lit windows 3–20 cd/m².

The road and the lamp pools come from a photometric model (point lamps of a given intensity over
a diffuse road of luminance coefficient q₀), so the scene is the same at any resolution; the only
randomness (skyline, windows, asphalt grain, stars) comes from ``seed``.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .draw import rgb_of
from .scene import scene_builder

__all__ = ["night_driving"]

_LANE = 3.5  # m
_LAMP_INTENSITY = 2500.0  # cd towards the road, per street light
_LAMP_HEIGHT = 8.0  # m
_Q0 = 0.07  # sr⁻¹, asphalt luminance coefficient (luminance = q0 · illuminance)
_HEADLIGHT = 1.0e6  # cd/m², LED low beam seen head-on
_LAMP_HEAD = 2.0e4  # cd/m², LED street-light luminaire
_TAIL = 400.0  # cd/m², red tail light


def _night(cv, cam, rng, w):
    """A night road seen from the driver's seat: street lights, an oncoming car, a car ahead.

    Example:
        >>> scene = night_driving(90, 160)
        >>> scene.image.shape, len(scene.luminance) > 0
        (torch.Size([3, 90, 160]), True)
    """
    sky = _sky_and_skyline(cv, cam, rng, w)
    lamps, oncoming = _road(cv, cam, rng, w, sky)
    heads = _street_lights(cv, cam, w, lamps)
    car_z = 28.0
    _cars(cv, cam, w, car_z, oncoming)
    background = cv.image.clone()
    return background, _night_sources(cv, cam, w, heads, oncoming, car_z)


night_driving = scene_builder(
    "night_driving", "night", _night, camera_height=1.2, horizon=0.52, pupil_radius=3e-3, when="night",
    description="night road: LED street lights (2e4 cd/m²), oncoming low beams (1e6 cd/m²), road 0.5–2 cd/m²",
    seeds="the skyline, lit windows, stars and asphalt grain")


def _sky_and_skyline(cv, cam, rng, w):
    """Sky (dark blue above, city glow at the horizon), stars, buildings with lit windows; returns the sky."""
    hz = cam.horizon

    def sky(y):
        top = rgb_of(1.0, (0.55, 0.7, 1.0), w)[:, None, None]
        glow = rgb_of(1.0, (1.0, 0.75, 0.5), w)[:, None, None]
        t = (hz - y).clamp_min(0)
        return top * 0.002 + glow * (0.018 * torch.exp(-t / 0.07))

    cv.fill(sky)
    for _ in range(int(40 * cv.aspect)):  # stars, 1–15 cd/m² over a tenth of a pixel
        x, y = rng.uniform(0, cv.aspect), rng.uniform(0, hz - 0.15)
        cv.disc(x, y, 0.18 * cv.pixel, rgb_of(rng.uniform(1, 15), (1, 1, 1), w), exact_area=True)

    # skyline: buildings and trees, with some windows lit
    x = 0.0
    while x < cv.aspect:
        bw = rng.uniform(0.03, 0.09)
        bh = rng.uniform(0.01, 0.08) if rng.random() < 0.6 else rng.uniform(0.005, 0.02)
        cv.rect(x, hz - bh, x + bw, hz + 0.002, rgb_of(0.004, (0.8, 0.85, 1.0), w))
        if bh > 0.025:
            for wy in np.arange(hz - bh + 0.006, hz - 0.004, 0.008):
                for wx in np.arange(x + 0.004, x + bw - 0.004, 0.007):
                    if rng.random() < 0.25:
                        cv.rect(wx, wy, wx + 0.003, wy + 0.004, rgb_of(rng.uniform(3, 20), (1.0, 0.8, 0.55), w))
        x += bw
    return sky


def _road(cv, cam, rng, w, sky):
    """Verges and the road lit by the lamps and low beams, and its markings; returns ``(lamps, oncoming)``."""
    hz = cam.horizon
    # ground: verges, then the road with its lamp pools
    near = cam.near_depth()
    far = 4000.0
    left_edge, right_edge = -_LANE * 1.5, _LANE * 0.5  # camera in the middle of the right lane
    box = cv.box(0, hz, cv.aspect, 1.0)
    where, xs, ys = box
    gx, gz = cam.ground(xs.expand(ys.shape[0], -1), ys.expand(-1, xs.shape[1]))
    lamps = [(right_edge + 1.5, z) for z in np.arange(18.0, 400.0, 32.0)]
    lamps += [(left_edge - 1.5, z + 16.0) for z in np.arange(18.0, 400.0, 32.0)]
    illuminance = torch.zeros_like(gx)
    for lx, lz in lamps:
        inv = torch.rsqrt((gx - lx).square_() + (gz - lz).square_() + _LAMP_HEIGHT**2)
        illuminance.add_(inv.mul_(inv).mul_(inv), alpha=_LAMP_INTENSITY * _LAMP_HEIGHT)  # E = I·cos θ / d²
    # low beams: the own car's (about 10 lux at 20 m ahead) and the oncoming cars' (ahead of them)
    oncoming = (36.0, 150.0)
    centre = -_LANE * 0.5
    illuminance += 12.0 * torch.exp(-(((gz - 22.0) / 14.0) ** 2)) * torch.exp(-((gx / 2.5) ** 2)) * (gz > 4)
    for z in oncoming:
        illuminance += 10.0 * torch.exp(-(((gz - z + 12.0) / 8.0) ** 2)) * torch.exp(-(((gx - centre + 1.75) / 2.0) ** 2))
    grain = cv.noise(rng, 140, 0.12)[where]
    road_l = (_Q0 * illuminance + 0.05) * grain
    verge_l = (0.3 * _Q0 * illuminance + 0.01) * grain
    on_road = (gx >= left_edge) & (gx <= right_edge)
    chroma_road = rgb_of(1.0, (1.0, 0.93, 0.8), w)[:, None, None]  # warm-white LED light on grey
    chroma_verge = rgb_of(1.0, (0.7, 1.0, 0.6), w)[:, None, None]
    ground = torch.where(on_road, chroma_road * road_l, chroma_verge * verge_l)
    # fade to the horizon's haze
    haze = torch.exp(-gz / 600.0)
    ground = ground * haze + sky(ys) * (1 - haze)
    cv.paint(where, torch.ones_like(gx), ground)

    # lane markings: dashed centre line, solid edge lines (retroreflective paint, ~4× the asphalt)
    def strip(x0, x1, z0, z1, factor):
        z0, z1 = max(z0, near * 0.98), min(z1, far)
        if z1 <= z0:
            return
        pts = [cam.project(x0, 0, z0), cam.project(x1, 0, z0), cam.project(x1, 0, z1), cam.project(x0, 0, z1)]
        zc = 0.5 * (z0 + z1)
        e = sum(_LAMP_INTENSITY * _LAMP_HEIGHT / ((0.5 * (x0 + x1) - lx) ** 2 + (zc - lz) ** 2 + _LAMP_HEIGHT**2) ** 1.5
                for lx, lz in lamps) + 12.0 * math.exp(-(((zc - 22.0) / 14.0) ** 2))
        cv.polygon(pts, rgb_of(factor * (_Q0 * e + 0.05) * math.exp(-zc / 600.0), (1, 1, 0.95), w))

    for z in np.arange(near, 600.0, 12.0):
        strip(centre - 0.07, centre + 0.07, z, z + 4.0, 4.0)
    strip(left_edge + 0.15, left_edge + 0.3, near, 800.0, 3.0)
    strip(right_edge - 0.3, right_edge - 0.15, near, 800.0, 3.0)
    return lamps, oncoming


def _street_lights(cv, cam, w, lamps):
    """Poles and arms of the street lights (dark); returns the lamp heads (sources, drawn later)."""
    # poles and arms of the street lights (dark), lamp heads are sources (below)
    heads = []
    for lx, lz in lamps:
        side = 1.0 if lx > 0 else -1.0
        pole_x = lx + side * 1.2
        bottom, top = cam.project(pole_x, 0.0, lz), cam.project(pole_x, _LAMP_HEIGHT + 0.3, lz)
        half = max(0.5 * cam.scale(lz) * 0.18, 0.3 * cv.pixel)
        pole = rgb_of(0.004 + 0.01 * math.exp(-lz / 60), (0.9, 0.9, 1.0), w)
        cv.rect(bottom[0] - half, top[1], bottom[0] + half, bottom[1], pole)
        arm_end = cam.project(lx, _LAMP_HEIGHT + 0.15, lz)
        cv.polygon([top, (top[0], top[1] + 2 * half), (arm_end[0], arm_end[1] + half), (arm_end[0], arm_end[1] - half)], pole)
        heads.append((lx, lz))
    return heads


def _cars(cv, cam, w, car_z, oncoming):
    """The car ahead in the own lane and the oncoming cars (dark bodies; their lights are sources)."""
    centre = -_LANE * 0.5
    # the car ahead in the own lane: dark body, lit plate; tail lights are sources
    bl, tr = cam.project(-0.9, 0.2, car_z), cam.project(0.9, 1.45, car_z)
    cv.rect(bl[0], tr[1], tr[0], bl[1], rgb_of(0.03, (0.8, 0.8, 0.9), w))
    rear = cam.project(-0.75, 1.4, car_z), cam.project(0.75, 1.05, car_z)
    cv.rect(rear[0][0], rear[0][1], rear[1][0], rear[1][1], rgb_of(0.01, (0.8, 0.8, 1.0), w))  # rear window
    plate = cam.project(-0.26, 0.55, car_z), cam.project(0.26, 0.43, car_z)
    cv.rect(plate[0][0], plate[0][1], plate[1][0], plate[1][1], rgb_of(4.0, (1, 1, 1), w))
    for k, (wx, wz) in enumerate(((-0.75, car_z), (0.75, car_z))):
        cx, cy = cam.project(wx, 0.25, wz)
        cv.rect(cx - 0.1 * cam.scale(wz), cy - 0.4 * cam.scale(wz), cx + 0.1 * cam.scale(wz), cy, rgb_of(0.005, (1, 1, 1), w))

    # oncoming cars in the left lane: dark bodies; headlights are sources
    for z in oncoming:
        bl, tr = cam.project(centre - 2.7, 0.25, z), cam.project(centre - 0.8, 1.45, z)
        cv.rect(bl[0], tr[1], tr[0], bl[1], rgb_of(0.02, (0.85, 0.85, 1.0), w))


def _night_sources(cv, cam, w, heads, oncoming, car_z):
    """Lamp heads, oncoming headlights and tail lights: drawn, and listed as ``((x, y), luminance, area)``."""
    centre = -_LANE * 0.5
    sources = []  # ((x, y) in pixels, luminance, area in pixels)

    def source(x, y, radius, lum, chroma):
        a = cv.disc(x, y, radius, rgb_of(lum, chroma, w), exact_area=True)
        if a > 0 and -radius <= x <= cv.aspect + radius and -radius <= y <= 1 + radius:
            sources.append((cv.to_pixels(x, y), lum, a))

    for lx, lz in heads:
        hx, hy = cam.project(lx, _LAMP_HEIGHT, lz)
        source(hx, hy, 0.3 * cam.scale(lz), _LAMP_HEAD, (1.0, 0.92, 0.8))
    for z in oncoming:
        for dx in (-0.72, 0.72):
            hx, hy = cam.project(centre - 1.75 + dx, 0.7, z)
            source(hx, hy, 0.11 * cam.scale(z), _HEADLIGHT, (0.95, 0.97, 1.0))
    for dx in (-0.72, 0.72):
        hx, hy = cam.project(dx, 0.95, car_z)
        source(hx, hy, 0.08 * cam.scale(car_z), _TAIL, (1.0, 0.05, 0.02))
    return sources
