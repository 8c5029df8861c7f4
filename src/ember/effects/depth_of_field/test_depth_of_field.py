"""Depth of field: its CoC against the numpy twin, the in-focus plane, the blur
of a far edge, a near object over a sharp background, settings and passes.

The CoC and the blurred HDR are read straight from the effect's own textures:
a small probe effect runs :func:`add_depth_of_field` and copies its ``coc``
(``r16float``) and result (``rgba16float``) back, so the comparisons see the
exact values the passes use, before any tone map or 8-bit quantisation.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

import ember
from ember.effects.depth_of_field import (
    DEFAULT_F_NUMBER,
    DepthOfField,
    add_depth_of_field,
    coc_reference,
)
from ember.effects.exposure import Exposure
from ember.errors import InputError
from ember.frame import Effect, run_on_image
from ember.frame.builder import add_readback
from ember.paths.common import look_at
from ember.renderer import CameraSpec
from ember.scene.model import Camera, Material, Mesh, Node, Primitive, Scene

W, H = 160, 90

#: A 2 m square in the z = 0 plane facing +Z.
QUAD = dict(
    positions=[[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]],
    indices=[0, 1, 2, 0, 2, 3],
)


def emissive(rgb, strength: float = 1.0) -> Material:
    """A material that shows exactly ``rgb * strength`` (black, fully metallic
    base: no reflection of the default sun)."""
    return Material(
        base_color_factor=(0, 0, 0, 1),
        metallic_factor=1.0,
        emissive_factor=tuple(rgb),
        emissive_strength=strength,
    )


def quad(name, material, translation, half_size, rotation=(0, 0, 0, 1)) -> Node:
    sx, sy = half_size
    return Node(
        name=name,
        translation=translation,
        rotation=rotation,
        scale=(sx, sy, 1.0),
        mesh=Mesh([Primitive(**QUAD, material=material)]),
    )


def dark_scene(*nodes) -> Scene:
    return Scene(name="dof", sky_color=(0, 0, 0), ground_color=(0, 0, 0)).add(*nodes)


def camera(yfov: float, eye=(0, 0, 0), target=(0, 0, -1)) -> CameraSpec:
    return CameraSpec(look_at(eye, target), Camera(yfov=yfov, znear=0.05), "test")


@dataclass(frozen=True)
class Probe(Effect):
    """Runs a DepthOfField and reads its CoC and result back."""

    before: ClassVar[str | None] = "tonemap"
    after: ClassVar[str | None] = None
    name: ClassVar[str] = "probe"
    dof: DepthOfField | None = None

    def add(self, f, color):
        t = add_depth_of_field(f, color, self.dof)
        add_readback(f, t.coc, "probe_coc")
        add_readback(f, t.color, "probe_out")
        return t.color


def render(scene, cam, dof, **view):
    """``(frame, dof output HDR (H, W, 4) float64, CoC (H, W) float64)``."""
    r = ember.Renderer(
        W, H, ember.View(aovs=("hdr", "depth"), passes=[Probe(dof=dof)], **view)
    )
    frame = r.render(scene, cam)
    out = r.services.read("probe_out").astype(np.float64)
    coc = r.services.read("probe_coc").astype(np.float64)
    return frame, out, coc


def crossing(profile: np.ndarray, level: float) -> float:
    """Where a rising profile first reaches ``level`` (linear interpolation)."""
    i = int(np.argmax(profile >= level))
    assert i > 0, "the profile starts above the level"
    a, b = profile[i - 1], profile[i]
    return i - 1 + (level - a) / (b - a)


def rise_width(profile: np.ndarray) -> float:
    """10-90 % rise width in pixels of a rising edge profile."""
    p = (profile - profile[:10].mean()) / (profile[-10:].mean() - profile[:10].mean())
    return crossing(p, 0.9) - crossing(p, 0.1)


def disk_rise_fraction() -> float:
    """10-90 % rise of a step edge blurred by a uniform disk, as a fraction of
    the disk's diameter: the disk's share left of x is 1/2 + (t sqrt(1 - t^2)
    + asin t) / pi at t = x / r (about 0.687)."""
    t = np.linspace(-1.0, 1.0, 200001)
    share = 0.5 + (t * np.sqrt(1.0 - t * t) + np.arcsin(t)) / np.pi
    return float((np.interp(0.9, share, t) - np.interp(0.1, share, t)) / 2.0)


# -- (1) the CoC ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("f_number", "exposure", "expect_n"),
    [
        (1.4, None, 1.4),
        (None, None, DEFAULT_F_NUMBER),
        (None, Exposure(aperture=2.0, shutter=0.01, iso=100), 2.0),
    ],
)
def test_coc_matches_the_numpy_twin(gpu, f_number, exposure, expect_n):
    # A ground plane from 2 m to the horizon, and sky above it: near, far and
    # clamped (both signs) CoCs in one frame.
    ground = quad(
        "ground",
        emissive((0.5, 0.5, 0.5)),
        (0, 0, -50),
        (50, 50),
        rotation=(-math.sqrt(0.5), 0, 0, math.sqrt(0.5)),
    )
    scene = dark_scene(ground)
    yfov = 0.5
    cam = camera(yfov, eye=(0, 1, 0), target=(0, 0.8, -1))
    dof = DepthOfField(
        focus_distance=4.0, f_number=f_number, sensor_height_mm=100.0, max_coc_px=3.0
    )
    view = {} if exposure is None else {"camera_exposure": exposure}
    frame, _, coc = render(scene, cam, dof, **view)
    want = coc_reference(frame.depth, yfov, H, dof, ember.View(**view))
    np.testing.assert_allclose(coc, want, rtol=1e-3, atol=1e-2)
    # The frame spans the whole range: near, in focus, far and both clamps.
    assert want.min() < -1.0 and (np.abs(want) < 0.1).any() and want.max() == 3.0
    assert np.isinf(frame.depth).any() and (coc[np.isinf(frame.depth)] == 3.0).all()
    # The f-number in use: the setting, else the camera's, else 2.8.
    assert dof.resolved_f_number(ember.View(**view)) == expect_n
    plain = coc_reference(
        frame.depth,
        yfov,
        H,
        DepthOfField(
            focus_distance=4.0,
            f_number=expect_n,
            sensor_height_mm=100.0,
            max_coc_px=3.0,
        ),
    )
    np.testing.assert_array_equal(want, plain)


def test_coc_reference_formula():
    # c = A f |z - S| / (z (S - f)), A = f / N, in pixels of a 1000 px image.
    dof = DepthOfField(focus_distance=3.0, f_number=2.0, max_coc_px=64.0)
    yfov = 2 * math.atan(0.024 / (2 * 0.05))  # a 50 mm lens on 24 mm
    z = np.array([1.5, 3.0, 6.0, 1e30])
    f = 0.05
    c = (f / 2.0) * f * np.abs(z - 3.0) / (z * (3.0 - f))
    want = np.sign(z - 3.0) * c / 0.024 * 1000
    z[-1] = np.inf  # the sky: the limit of a far point
    np.testing.assert_allclose(coc_reference(z, yfov, 1000, dof), want, rtol=1e-12)


# -- (2) in focus ----------------------------------------------------------------


@pytest.mark.parametrize("target_coc", [0.0, 0.8, -0.8])
def test_plane_at_the_focus_distance_is_unchanged(gpu, target_coc):
    # A high-contrast grid of emissive tiles (HDR values up to 4) filling the
    # view under a strong lens (CoC 11.7 px at infinity): exactly at the focus
    # distance, and where the CoC is 0.8 px behind and before it (under a
    # pixel is in focus).
    dof = DepthOfField(focus_distance=3.0, f_number=1.0, max_coc_px=32.0)
    yfov = 0.25
    at_infinity = float(coc_reference(np.inf, yfov, H, dof))
    z = 3.0 / (1.0 - target_coc / at_infinity)
    rng = np.random.default_rng(3)
    tiles = []
    for i in range(8):
        for j in range(4):
            rgb = rng.uniform(0.0, 1.0, 3) * (rng.uniform() < 0.8)
            tiles.append(
                quad(
                    f"t{i}{j}",
                    emissive(rgb, 4.0 if (i + j) % 5 == 0 else 1.0),
                    ((-0.7 + 0.2 * i) * z / 3, (-0.3 + 0.2 * j) * z / 3, -z),
                    (0.1 * z / 3, 0.1 * z / 3),
                )
            )
    scene = dark_scene(*tiles)
    cam = camera(yfov)
    frame, out, coc = render(scene, cam, dof)
    assert np.abs(coc - target_coc).max() < 0.01
    assert frame.hdr[..., :3].max() > 2.0 and frame.hdr[..., :3].min() < 0.01
    plain = ember.Renderer(W, H, ember.View(aovs=())).render(scene, cam).image
    diff = np.abs(frame.image.astype(int) - plain.astype(int))[..., :3].max(axis=2)
    assert (diff <= 1).mean() >= 0.999
    # In fact bit for bit, in HDR too.
    np.testing.assert_array_equal(out, frame.hdr)


# -- (3) a far edge ------------------------------------------------------------


def edge_scene(z: float):
    """A black | white (1.0) vertical edge through the centre of the view, on a
    plane at distance ``z``."""
    return dark_scene(
        quad("black", emissive((0, 0, 0)), (-20, 0, -z), (20, 20)),
        quad("white", emissive((1, 1, 1)), (20, 0, -z), (20, 20)),
    )


def test_far_edge_blurs_with_the_coc(gpu):
    yfov, z = 0.25, 8.0
    scene, cam = edge_scene(z), camera(yfov)
    fraction = disk_rise_fraction()
    widths = []
    for n in (2.8, 2.0, 1.4, 1.0):
        dof = DepthOfField(focus_distance=2.0, f_number=n, max_coc_px=24.0)
        frame, out, coc = render(scene, cam, dof)
        diameter = float(coc_reference(z, yfov, H, dof))
        assert np.abs(coc - diameter).max() < 0.02
        profile = out[25:65, :, 0].mean(axis=0)
        width = rise_width(profile)
        predicted = fraction * diameter
        print(
            f"f/{n}: CoC {diameter:.2f} px, 10-90 % rise {width:.2f} px "
            f"(uniform disk: {predicted:.2f} px)"
        )
        # Within 20 % of the disk's, plus a pixel for sampling and upsampling.
        assert abs(width - predicted) <= 0.2 * predicted + 1.0
        # The edge stays where it is.
        p = (profile - profile[:10].mean()) / (
            profile[-10:].mean() - profile[:10].mean()
        )
        assert abs(crossing(p, 0.5) - (W / 2 - 0.5)) < 0.75
        widths.append(width)
    # A smaller f-number blurs more.
    assert all(b > a + 0.5 for a, b in itertools.pairwise(widths))
    sharp = rise_width(frame.hdr[25:65, :, 0].astype(np.float64).mean(axis=0))
    assert sharp < 1.0 < widths[0]


# -- (4) a near object -----------------------------------------------------------


def test_near_object_spreads_over_a_sharp_background(gpu):
    # Background at the focus distance (4 m): black | yellow edge at x ~ 44 px.
    # A blue square 1 m from the camera, CoC clamped to 16 px (radius 8).
    scene = dark_scene(
        quad("black", emissive((0, 0, 0)), (-10.4, 0, -4), (10, 10)),
        quad("yellow", emissive((1, 1, 0)), (9.6, 0, -4), (10, 10)),
        quad("near", emissive((0, 0, 1)), (0.06, 0, -1), (0.05, 0.05)),
    )
    dof = DepthOfField(focus_distance=4.0, f_number=1.4, max_coc_px=16.0)
    frame, out, coc = render(scene, camera(0.25), dof)
    sharp = frame.hdr.astype(np.float64)
    obj = sharp[..., 2] > 0.5
    ys, xs = np.nonzero(obj)
    left, top, bottom = xs.min(), ys.min(), ys.max()
    assert (coc[obj] == -16.0).all() and np.abs(coc[~obj]).max() < 0.01
    radius = 8
    # The background beyond the foreground's reach keeps every value.
    np.testing.assert_array_equal(
        out[:, : left - radius - 1], sharp[:, : left - radius - 1]
    )
    assert rise_width(out[20:70, 30:60, 0].mean(axis=0)) < 1.0
    # Beside the square the background takes its blue, fading outward over
    # the radius: at least a third near the silhouette, nothing past it.
    rows = slice(top + radius, bottom - radius + 1)
    blue = out[rows, :, 2].mean(axis=0)
    outside = blue[left - radius : left][::-1]  # 1, 2, ... px outside
    print("near-field blue 1..8 px outside the silhouette:", np.round(outside, 3))
    assert outside[0] > 0.33 and outside[radius // 2] > 0.05
    assert (np.diff(outside) < 1e-6).all()
    assert sharp[rows, left - radius : left, 2].max() < 1e-4
    # Under it, the sharp (yellow) background seen through the foreground's
    # coverage and the pure blue of the foreground: red + blue = 1.
    ring = out[rows, left - radius : left]
    np.testing.assert_allclose(ring[..., 0] + ring[..., 2], 1.0, atol=0.01)


# -- (5) settings ------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {"focus_distance": -1.0},
        {"focus_distance": 0.0},
        {"focus_distance": float("nan")},
        {"f_number": 0.0},
        {"f_number": -2.0},
        {"f_number": float("nan")},
        {"f_number": "wide"},
        {"sensor_height_mm": 0.0},
        {"max_coc_px": float("inf")},
        {"samples": 4},
        {"samples": 24.5},
    ],
)
def test_bad_settings_name_the_field(kwargs):
    with pytest.raises(InputError, match=rf"DepthOfField\.{next(iter(kwargs))}"):
        DepthOfField(**kwargs)


def test_needs_a_depth_buffer(gpu):
    image = np.zeros((8, 8, 4), np.float32)
    with pytest.raises(InputError, match="depth"):
        run_on_image(image, lambda f, h: DepthOfField().add(f, h))


# -- (6) the passes ------------------------------------------------------------------


def test_passes_sit_before_the_display_transform_at_half_size(gpu):
    w, h = 75, 41  # odd: the half-resolution targets round up
    scene, cam = edge_scene(8.0), camera(0.25)
    r = ember.Renderer(
        w, h, ember.View(aovs=(), passes=[DepthOfField(focus_distance=2.0)])
    )
    names = [p["name"] for p in r.render(scene, cam).passes]
    ours = [n for n in names if n.startswith("dof_")]
    assert ours == [
        "dof_coc",
        "dof_downsample",
        "dof_dilate_x",
        "dof_dilate_y",
        "dof_gather",
        "dof_composite",
    ]
    assert names.index("dof_composite") < names.index("display_transform")
    graph = r.build(scene, cam)[0].to_json()
    sizes = {
        res["name"]: (
            res["desc"]["width"],
            res["desc"]["height"],
            res["desc"]["format"],
        )
        for res in graph["resources"]
        if res["name"].startswith("dof_")
    }
    half = ((w + 1) // 2, (h + 1) // 2)
    assert sizes == {
        "dof_coc": (w, h, "r16float"),
        "dof_downsample": (*half, "rgba16float"),
        "dof_dilate_x": (*half, "r16float"),
        "dof_dilate_y": (*half, "r16float"),
        "dof_far": (*half, "rgba16float"),
        "dof_near": (*half, "rgba16float"),
        "dof_composite": (w, h, "rgba16float"),
    }

    # Steady frames make no texture, view, pipeline or bind group.
    def counters():
        p = r.pool
        n = (p.created_total, p.live_textures, p.views_created)
        return (*n, len(r.cache), r.bind_groups_built)

    r.render(scene, cam)
    before = counters()
    for _ in range(3):
        r.render(scene, cam)
    assert counters() == before
    # Placed elsewhere, or renamed, it keeps working.
    moved = DepthOfField(focus_distance=2.0).at(after="sky", name="lens")
    r = ember.Renderer(w, h, ember.View(aovs=(), passes=[moved]))
    names = [p["name"] for p in r.render(scene, cam).passes]
    assert names.index("lens_composite") < names.index("display_transform")
