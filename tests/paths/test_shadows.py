"""Sun shadows on every adapter: a square occluder over a plane.

A 1 m square 2 m above a grey plane, the sun at 45 degrees in the x-y plane:
the shadow is the square moved 2 m along -x, x in [-2.5, -1.5], z in
[-0.5, 0.5]. Each pixel's world position comes from the depth AOV and its sun
visibility from three renders of the same scene: ``t = (hdr - unlit) / (lit -
unlit)``, where ``lit`` has shadows off and ``unlit`` no sun. The map is coarse
(256 texels across the scene's 11.5 m bounding sphere: 4.5 cm a texel) so that
the penumbra spans pixels: the 3 x 3 PCF taps at +-1 texel, each a bilinear
comparison, reach 2 texels, 13 cm on the plane at 45 degrees (1/cos 45), so
t goes from 1 to 0 within 0.25 m across the shadow's far edge (x = -2.5).

Measured on lavapipe: t is exactly 0 in the umbra and exactly 1 in the light
(acne or light leaking would break either); across the far edge t is 0.9 at
-3.2 cm, 0.5 at +4.4 cm (the normal-offset and depth biases move the edge by
about a texel) and 0.1 at +12.1 cm, falling monotonically, alike in every path.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Light, Material, Mesh, Node, Primitive, Scene
from ember.scene.shapes import look_at_rotation
from ember.view import PATHS, Shadows, View

SIZE = (160, 90)
HEIGHT = 2.0  # of the occluder above the plane
EDGE_X = -0.5 - HEIGHT  # the shadow's far edge on the plane
TEXEL = 2 * 5.74 / 256  # m: the map spans the scene's bounding sphere
FOOTPRINT = 2 * TEXEL / math.cos(math.pi / 4)  # PCF reach on the plane, each side
EYE, TARGET, YFOV = (-5.0, 4.0, 0.5), (-2.0, 0.0, 0.0), 0.8


def _quad(half: float, y: float, material: Material, name: str) -> Node:
    corners = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], np.float32)
    prim = Primitive(
        positions=corners * half + (0, y, 0),
        indices=np.array([0, 1, 2, 0, 2, 3], np.uint32),
        normals=np.array([[0, 1, 0]] * 4, np.float32),
        material=material,
    )
    return Node(name=name, mesh=Mesh([prim]))


def _scene(sun: bool) -> Scene:
    grey = Material(
        name="grey",
        base_color_factor=(0.8, 0.8, 0.8, 1),
        metallic_factor=0,
        roughness_factor=1.0,
        double_sided=True,
    )
    s = Scene(name="shadow", sky_color=(0.2, 0.2, 0.2), ground_color=(0.2, 0.2, 0.2))
    s.add(_quad(4.0, 0.0, grey, "plane"))
    s.add(_quad(0.5, HEIGHT, grey, "occluder"))
    if sun:
        q = look_at_rotation((0, 0, 0), (-1.0, -1.0, 0.0))
        sun_light = Light(kind="directional", intensity=3.0, cast_shadows=True)
        s.add(Node(name="sun", rotation=q, light=sun_light))
    return s


def _world_positions(depth: np.ndarray) -> np.ndarray:
    """World position of each pixel centre from the depth AOV (view distance
    along -Z)."""
    h, w = depth.shape
    t = math.tan(YFOV / 2)
    px = ((np.arange(w) + 0.5) / w * 2 - 1) * t * w / h
    py = (1 - (np.arange(h) + 0.5) / h * 2) * t
    rays = np.stack(np.broadcast_arrays(px[None, :], py[:, None], -np.ones((h, w))), -1)
    p_view = rays * np.where(np.isfinite(depth), depth, np.nan)[..., None]
    inv = np.linalg.inv(look_at(EYE, TARGET))
    with np.errstate(invalid="ignore"):  # the sky's pixels are NaN
        return np.einsum("hwj,ij->hwi", p_view, inv[:3, :3]) + inv[:3, 3]


@pytest.mark.parametrize("path", PATHS)
def test_umbra_penumbra_and_light(gpu, path):
    cam = CameraSpec(look_at(EYE, TARGET), Camera(yfov=YFOV, znear=0.05), "above")
    view = View(
        path=path,
        aovs=("hdr", "depth"),
        default_lights=False,
        shadows=Shadows(resolution=256),
    )
    frames = {
        "shadow": Renderer(*SIZE, view).render(_scene(True), cam),
        "lit": Renderer(*SIZE, replace(view, shadows=None)).render(_scene(True), cam),
        "unlit": Renderer(*SIZE, view).render(_scene(False), cam),
    }
    f = frames["shadow"]
    x, y, z = np.moveaxis(_world_positions(f.depth), -1, 0)
    # The plane on the shadow's side of the occluder (x < -0.5).
    plane = np.isfinite(f.depth) & (np.abs(y) < 0.01) & (x < -0.5)

    def luminance(key):
        return frames[key].hdr[..., :3].astype(np.float64).mean(axis=-1)

    lit, unlit, got = luminance("lit"), luminance("unlit"), luminance("shadow")
    assert (lit - unlit)[plane].min() > 0.1  # the sun lights the plane
    t = (got - unlit) / np.where(plane, lit - unlit, 1.0)
    d = x - EDGE_X  # into the shadow across its far edge
    margin = 2 * FOOTPRINT  # the biases move the edge by about a texel
    across = plane & (np.abs(z) < 0.5 - margin)
    umbra = across & (d > margin) & (d < 1.0 - margin)
    light = plane & ((d < -margin) | (np.abs(z) > 0.5 + margin))
    assert umbra.sum() > 50 and light.sum() > 1000
    assert t[umbra].max() < 0.005, f"{path}: light in the umbra"
    assert t[light].min() > 0.995, f"{path}: shadow outside the umbra"

    # The penumbra across the far edge: t falls from 1 to 0 within the PCF
    # footprint, through 0.5 within a texel and a half of the edge.
    edge = across & (np.abs(d) < 0.4)
    order = np.argsort(d[edge])
    dd, tt = d[edge][order], t[edge][order]
    assert np.all(np.diff(tt) < 0.03), f"{path}: the penumbra is not monotonic"

    def where(level):
        return float(np.interp(level, tt[::-1], dd[::-1]))

    d90, d50, d10 = where(0.9), where(0.5), where(0.1)
    print(f"\n{path}: t = 0.9, 0.5, 0.1 at {d90:.3f}, {d50:.3f}, {d10:.3f} m")
    assert 0.0 <= d50 <= 1.5 * FOOTPRINT / 2, d50
    assert 0.3 * FOOTPRINT < d10 - d90 < 2 * FOOTPRINT, (d90, d10)
