"""The result of a procedural scene: an HDR image in cd/m² and where its light sources are."""

from __future__ import annotations

import math
import inspect
import textwrap
from dataclasses import dataclass, field

import numpy as np
import torch

from ..errors import ParameterError
from ..validation import is_integer, is_real
from .draw import Canvas, luminance_row
from .perspective import Camera

__all__ = ["Scene", "check_size", "make_scene", "scene_builder"]


@dataclass
class Scene:
    """A procedural HDR scene (linear sRGB in cd/m²) with its light sources listed.

    Attributes:
        name: short name (``"night"``, ``"day"``).
        image: ``(3, H, W)`` linear sRGB, cd/m² (the luminance Y of a pixel is its photopic luminance).
        background: ``(3, H, W)`` the same scene without its light sources (what lies behind them),
            for the stamping mode of Sec. 7.3 (:func:`torchglare.pipeline.stamp_glare`).
        positions: ``(N, 2)`` float64 ``(x, y)`` pixel coordinates of each source's centre
            (pixel centres at integers: column ``x``, row ``y``).
        luminance: ``(N,)`` float64 photopic luminance of each source, cd/m².
        area: ``(N,)`` float64 area of each source in pixels (its light is ``luminance × area``).
        field_of_view: horizontal field of view, radians.
        pupil_radius: the pupil the paper renders this kind of scene with (Sec. 7.3: 1 mm by day,
            3 mm at night), metres.
        description: one line about the scene.
    """

    name: str
    image: torch.Tensor
    background: torch.Tensor
    positions: torch.Tensor
    luminance: torch.Tensor
    area: torch.Tensor
    field_of_view: float
    pupil_radius: float
    description: str = ""
    info: dict = field(default_factory=dict)

    @property
    def size(self) -> tuple[int, int]:
        """``(height, width)`` in pixels."""
        return int(self.image.shape[-2]), int(self.image.shape[-1])

    @property
    def pixel_angle(self) -> float:
        """Angle subtended by one pixel, radians (``field_of_view / width``)."""
        return self.field_of_view / self.image.shape[-1]


def check_size(height, width, field_of_view_deg) -> float:
    """Validate a scene's size and field of view; returns the field of view in radians."""
    for name, v in (("height", height), ("width", width)):
        if not is_integer(v) or not (16 <= v <= 16384):
            raise ParameterError(f"{name} must be an integer number of pixels in [16, 16384], got {v!r}")
    if not (0.25 <= width / height <= 4):
        raise ParameterError(f"width/height must lie in [0.25, 4], got {width}x{height}")
    fov = field_of_view_deg
    if not is_real(fov) or not (1.0 <= fov <= 120.0):
        raise ParameterError(f"field_of_view_deg must be a horizontal angle in [1, 120] degrees, got {fov!r}")
    return math.radians(float(fov))


def start_scene(height, width, field_of_view_deg, seed: int, *, camera_height: float, horizon: float):
    """The common start of a procedural scene: ``(fov, rng, canvas, camera, w)`` — the validated
    field of view (radians), a seeded ``numpy`` generator (no global state), an empty
    :class:`Canvas`, a :class:`Camera` at ``camera_height`` metres with the horizon at ``horizon``
    of the image height, and the luminance weights of :func:`luminance_row`."""
    fov = check_size(height, width, field_of_view_deg)
    canvas = Canvas(height, width)
    camera = Camera(canvas.aspect, fov, height=camera_height, horizon=horizon)
    return fov, np.random.Generator(np.random.PCG64(seed)), canvas, camera, luminance_row()


def make_scene(name: str, image: torch.Tensor, background: torch.Tensor, sources: list, *, field_of_view: float,
               pupil_radius: float, description: str, seed: int, dtype: torch.dtype, device) -> Scene:
    """A :class:`Scene` from float64 CPU drawings and a list of ``((x, y), luminance, area)`` sources."""
    positions = [p for p, _, _ in sources]
    return Scene(
        name=name,
        image=image.to(device=device, dtype=dtype),
        background=background.to(device=device, dtype=dtype),
        positions=torch.tensor(positions, dtype=torch.float64).reshape(-1, 2),
        luminance=torch.tensor([lum for _, lum, _ in sources], dtype=torch.float64),
        area=torch.tensor([a for _, _, a in sources], dtype=torch.float64),
        field_of_view=field_of_view,
        pupil_radius=pupil_radius,
        description=description,
        info={"seed": seed},
    )


_ARGS = """Args:
    height, width: image size in pixels.
    field_of_view_deg: horizontal field of view, degrees.
    seed: seed of {seeds}.
    dtype, device: of the returned tensors (the scene is drawn in float64 on the CPU).

Returns:
    :class:`~torchglare.scenes.Scene` with the paper's {when} pupil ({radius:g} mm, Sec. 7.3)."""


def scene_builder(public: str, name: str, draw, *, camera_height: float, horizon: float, pupil_radius: float,
                  description: str, seeds: str, when: str):
    """The public builder ``public(height=540, width=960, *, field_of_view_deg=40.0, seed=0, dtype, device) → Scene``
    of one procedural scene, from its drawing ``draw(canvas, camera, rng, w) → (background, sources)``.

    What every scene shares is here: the size checks and the seeded start (:func:`start_scene`, camera at
    ``camera_height`` m, horizon at ``horizon`` of the height), the :class:`Scene` (:func:`make_scene`) and
    the documentation of the arguments (``seeds``: what the seed draws; ``when``: ``"day"`` or ``"night"``).
    ``draw`` paints on the canvas and returns the picture without its sources and the sources'
    ``((x, y), luminance, area)``; its docstring's first paragraph leads the builder's, the rest follows
    the arguments.
    """

    def build(height: int = 540, width: int = 960, *, field_of_view_deg: float = 40.0, seed: int = 0,
              dtype: torch.dtype = torch.float32, device=None) -> Scene:
        fov, rng, canvas, camera, w = start_scene(height, width, field_of_view_deg, seed, camera_height=camera_height,
                                                  horizon=horizon)
        background, sources = draw(canvas, camera, rng, w)
        return make_scene(name, canvas.image, background, sources, field_of_view=fov, pupil_radius=pupil_radius,
                          description=description, seed=seed, dtype=dtype, device=device)

    lead, *rest = inspect.cleandoc(draw.__doc__ or "").split("\n\n", 1)
    body = "\n\n".join([_ARGS.format(seeds=seeds, when=when, radius=pupil_radius * 1e3), *rest])
    build.__doc__ = lead + "\n\n" + textwrap.indent(body, "    ")
    build.__name__ = build.__qualname__ = public
    build.__module__ = draw.__module__
    return build
