"""Every rendering path against the forward path: images and AOVs.

The paths share one BRDF, shadow, ambient and texture-filtering library, so
they shade the same surfaces the same way; what differs is how they find the
lights (all of them, tiles, clusters) and where they store the surface (none,
a G-buffer, a visibility buffer). So the bounds are, at 320x180:

* **Bit for bit** where nothing but the light lists differ: forward+ and
  clustered equal forward (the lists are in ascending light order and a culled
  light adds an exact zero in the forward loop), and tiled equals deferred (the
  same G-buffer, shaded in a compute pass instead of a full-screen draw).
* **The golden tolerance** (at most 0.1 % of pixels off by more than 5/255 on
  the display image) and **PSNR of the linear HDR image with peak 1.0** (the
  image's own maximum, the ~40 of the sun disc and the emissive panels, made
  every bound lenient) for deferred and visibility. Deferred quantizes normals
  (octahedral) and emission (rg11b10) in its G-buffer; the visibility resolve
  takes uv derivatives analytically where the rasterized passes take them from
  the quad. Measured on lavapipe, HDR PSNR / share of display pixels over
  5/255: deferred 42.2 dB / 0.004 % on the demo with 256 lights, 49.5 dB on
  DamagedHelmet, 69.7 dB on FlightHelmet; visibility 44.1 dB / 0.078 %,
  71.9 dB, 75.6 dB. The PSNR floors sit 1 dB under those (a quarter more
  squared error, room for another adapter's rounding); forward with the last
  32 of its 256 lights gone scores 20.3 dB and 10.9 % of pixels.
* **AOVs**: depth and motion equal forward's bit for bit in every path (one
  vertex shader and depth test), normals too except in the G-buffer paths,
  whose octahedral encoding is within 0.004 (measured 0.0037).
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest

import ember
from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera
from ember.view import PATHS, View
from tests.conftest import MAX_DIFF, MAX_FRACTION, asset
from .helpers import psnr

SIZE = (320, 180)
NON_FORWARD = [p for p in PATHS if p != "forward"]
#: Paths whose HDR image equals another path's bit for bit.
BIT_IDENTICAL = {"forward_plus": "forward", "clustered": "forward", "tiled": "deferred"}
#: HDR PSNR floors (peak 1.0), dB: 1 dB under what lavapipe measures.
MIN_PSNR_DB = {
    ("deferred", "demo_256_lights"): 41.2,
    ("deferred", "damaged_helmet"): 48.5,
    ("deferred", "flight_helmet"): 68.7,
    ("visibility", "demo_256_lights"): 43.1,
    ("visibility", "damaged_helmet"): 70.8,
    ("visibility", "flight_helmet"): 74.6,
}
#: Largest normal difference of the G-buffer paths (octahedral encoding).
GBUFFER_NORMAL_ERROR = 0.004

SCENES = {
    "demo_256_lights": lambda: ember.demo_scene(point_lights=256),
    "damaged_helmet": lambda: ember.load(
        asset("DamagedHelmet/glTF-Binary/DamagedHelmet.glb")
    ),
    "flight_helmet": lambda: ember.load(asset("FlightHelmet/FlightHelmet.gltf")),
}


def _render(path: str, scene, camera=None, size=SIZE, **view):
    return Renderer(
        *size, View(path=path, aovs=("hdr", "depth", "normal"), **view)
    ).render(scene, camera)


def bad_fraction(image: np.ndarray, reference: np.ndarray) -> float:
    """Share of pixels whose display colour differs by more than the golden
    tolerance (:data:`MAX_DIFF`) in some channel."""
    a = np.asarray(image)[..., :3].astype(np.int16)
    b = np.asarray(reference)[..., :3].astype(np.int16)
    return float((np.abs(a - b).max(axis=-1) > MAX_DIFF).mean())


def check_agreement(path: str, scene_name: str, frame, ref, frames=None) -> None:
    """Assert ``frame`` of ``path`` agrees with ``ref`` (forward's) on
    ``scene_name``; ``frames`` holds the other paths' frames of that scene."""
    twin = BIT_IDENTICAL.get(path)
    if twin is not None:
        other = ref if twin == "forward" else frames[twin]
        np.testing.assert_array_equal(
            frame.hdr, other.hdr, err_msg=f"{path} != {twin} on {scene_name}"
        )
        return
    db = psnr(frame.hdr, ref.hdr, peak=1.0)
    bad = bad_fraction(frame.image, ref.image)
    print(f"\n{path} vs forward on {scene_name}: {db:.2f} dB, {bad:.4%} over 5/255")
    floor = MIN_PSNR_DB[(path, scene_name)]
    assert db >= floor, f"{path} on {scene_name}: {db:.2f} dB < {floor} dB"
    assert bad <= MAX_FRACTION, f"{path} on {scene_name}: {bad:.4%} of pixels"


@pytest.fixture(scope="module")
def frames(gpu):
    """``get(name) -> {path: frame}``, each scene loaded and rendered once."""
    cache: dict[str, dict] = {}

    def get(name: str):
        if name not in cache:
            scene = SCENES[name]()
            cache[name] = {p: _render(p, scene) for p in PATHS}
        return cache[name]

    return get


def test_psnr_of_a_known_error():
    ref = np.full((4, 6, 3), 2.0)
    ref[0, 0] = np.nan  # left out: the reference is not finite there
    test = ref + 0.02
    test[0, 0] = 123.0
    # error 0.02 everywhere: 10 log10(1 / 4e-4) = 33.98 dB at peak 1, and with
    # the reference's maximum (2) as the peak 40 dB
    assert psnr(test, ref, peak=1.0) == pytest.approx(33.9794, abs=1e-4)
    assert psnr(test, ref) == psnr(test, ref, peak=1.0)
    assert psnr(test, ref, peak=None) == pytest.approx(40.0, abs=1e-9)
    assert psnr(ref, ref) == float("inf")
    test[1, 1, 2] = np.inf
    assert psnr(test, ref) == float("-inf")


def test_bounds_see_missing_point_lights(frames):
    # A path that lost the last 32 of the demo's 256 point lights (in culling,
    # say) fails both bounds by far.
    scene = ember.demo_scene(point_lights=256)
    group = next(n for n in scene.nodes if n.name == "point_lights")
    del group.children[-32:]
    scene.touch()
    ref = frames("demo_256_lights")["forward"]
    lost = _render("forward", scene)
    db = psnr(lost.hdr, ref.hdr, peak=1.0)
    bad = bad_fraction(lost.image, ref.image)
    print(f"\nforward with 224 of 256 point lights: {db:.2f} dB, {bad:.2%} over 5/255")
    assert db < min(MIN_PSNR_DB.values()) - 10
    assert bad > 50 * MAX_FRACTION


@pytest.mark.parametrize("scene_name", sorted(SCENES))
@pytest.mark.parametrize("path", NON_FORWARD)
def test_path_agrees_with_forward(path, scene_name, frames):
    # Import first so that a missing path fails with its own name.
    importlib.import_module(f"ember.paths.{path}")
    fr = frames(scene_name)
    check_agreement(path, scene_name, fr[path], fr["forward"], fr)


@pytest.mark.parametrize("path", NON_FORWARD)
def test_depth_and_normals_agree_with_forward(path, frames):
    fr = frames("demo_256_lights")
    f, ref = fr[path], fr["forward"]
    np.testing.assert_array_equal(f.depth, ref.depth)
    err = float(np.abs(f.normal - ref.normal).max())
    if path in ("deferred", "tiled"):
        assert 0 < err <= GBUFFER_NORMAL_ERROR, err
    else:
        assert err == 0.0, err


def test_motion_agrees_between_paths(gpu):
    # A moving camera and a moving object (the sphere grid, 1108 of the
    # 14400 pixels at 160x90 move differently from the camera's motion alone):
    # every path writes the same motion vectors, from one motion shader over
    # the same depth.
    c0 = CameraSpec(look_at((0.5, 3.2, 14), (0, 1.4, -20)), Camera(yfov=0.8), "a")
    c1 = CameraSpec(look_at((0.8, 3.0, 13.5), (0.2, 1.4, -20)), Camera(yfov=0.8), "b")
    out = {}
    for path in PATHS:
        scene = ember.demo_scene(point_lights=16)
        r = Renderer(160, 90, View(path=path, aovs=("depth", "motion")))
        r.render(scene, c0)
        grid = next(n for n in scene.nodes if n.name == "sphere_grid")
        grid.translation = tuple(np.add(grid.translation, (0.3, 0.1, 0.0)))
        out[path] = r.render(scene, c1)
    ref = out["forward"].motion
    assert np.nanmax(np.abs(ref)) > 0.01  # it moved
    for path in NON_FORWARD:
        np.testing.assert_array_equal(out[path].motion, ref, err_msg=path)
