"""Scenes with known ambient occlusion, for every AO method's tests.

``corner_scene``: a floor (y = 0, x >= 0) meeting a wall (x = 0) seen from
straight above. A floor point at distance d from the wall, radius R, with the
normal straight up: a cosine-distributed direction is uniform on the unit
disc after projection (Malley's method), and it hits the wall within R
exactly when its x component is below -d / R, so the occluded fraction is the
disc's segment beyond a = d / R: (acos(a) - a sqrt(1 - a^2)) / pi.
"""

from __future__ import annotations

import math

import numpy as np

from ember.paths.common import look_at
from ember.renderer import CameraSpec
from ember.scene.model import Camera, Material, Mesh, Node, Primitive, Scene


def corner_ao(d, radius: float):
    """The exact AO of a floor point at distance ``d`` from an infinite wall."""
    a = np.clip(np.asarray(d, np.float64) / radius, 0.0, 1.0)
    return 1.0 - (np.arccos(a) - a * np.sqrt(1.0 - a * a)) / math.pi


def _quad(corners, name):
    idx = [0, 1, 2, 0, 2, 3]
    mat = Material(name=name, base_color_factor=(0.8, 0.8, 0.8, 1.0))
    return Node(
        name=name,
        mesh=Mesh([Primitive(positions=corners, indices=idx, material=mat)]),
    )


def corner_scene(size: float = 6.0, wall: bool = True) -> Scene:
    """The floor x in [0, size], z in [-size, size] and, with ``wall``, the
    wall x = 0 up to ``size`` high (both far larger than the radii tested)."""
    s = Scene(name="corner", sky_color=(1, 1, 1), ground_color=(1, 1, 1))
    # counter-clockwise seen from the side they face
    s.add(
        _quad([[0, 0, size], [size, 0, size], [size, 0, -size], [0, 0, -size]], "floor")
    )
    if wall:
        s.add(
            _quad(
                [[0, 0, -size], [0, size, -size], [0, size, size], [0, 0, size]], "wall"
            )
        )
    return s


def top_camera(height: float = 2.0, x: float = 0.8) -> CameraSpec:
    """Straight down at the floor around (x, 0, 0); image right is +x."""
    view = look_at((x, height, 0.0), (x, 0.0, 0.0), up=(0.0, 0.0, -1.0))
    return CameraSpec(view, Camera(yfov=0.9, znear=0.05), "top")


def floor_x(width: int, height: int, spec: CameraSpec) -> np.ndarray:
    """World x of each pixel centre's floor point ``(H, W)``."""
    cam = np.linalg.inv(spec.view)
    f = math.tan(spec.camera.yfov / 2)
    a = width / height
    xs = ((np.arange(width) + 0.5) / width * 2 - 1) * f * a
    ys = (1 - (np.arange(height) + 0.5) / height * 2) * f
    X, Y = np.meshgrid(xs, ys)
    d = np.stack([X, Y, -np.ones_like(X)], -1) @ cam[:3, :3].T
    o = cam[:3, 3]
    t = -o[1] / d[..., 1]
    return o[0] + t * d[..., 0]


def floating_scene(height: float = 1.2) -> Scene:
    """An open floor and, ``height`` above it, a small horizontal plate that
    the top camera sees in front of the floor: farther than any radius tested
    from the floor, so it occludes none of it (a method without a range
    check darkens a halo around it)."""
    s = corner_scene(wall=False)
    h = height
    s.add(
        _quad(
            [[0.6, h, 0.25], [1.0, h, 0.25], [1.0, h, -0.25], [0.6, h, -0.25]], "plate"
        )
    )
    return s
