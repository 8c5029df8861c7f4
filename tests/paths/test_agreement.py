"""Every rendering path agrees with the forward path on the linear HDR image.

The paths share one BRDF, shadow and ambient library, so they shade the same
surfaces the same way; what differs is how they find the lights (all of them,
tiles, clusters) and where they store the surface (none, a G-buffer, a
visibility buffer).

The metric is the PSNR of the linear HDR colour against forward's, with the
forward image's maximum as the peak, over pixels where forward is finite. The
issue's bound is 40 dB; the demo's peak is the emissive panels (~40, ten times
the lit paving), which makes 40 dB lenient (the demo with 128 of its 256 point
lights still scores 42 dB), so the tests demand 50 dB, which dropping a quarter
of the lights fails (47.6 dB). The display-image PSNR (8-bit sRGB, peak 255) is
printed beside it. Deliberate difference: the visibility path filters textures
anisotropically in its shader from analytic gradients, which differs from the
device's anisotropic filter on the high-contrast paving at grazing angles (55 dB
HDR, about 30 dB on the display image, against 72-82 dB for the G-buffer paths
and identical images for forward+ and clustered).
"""

from __future__ import annotations

import importlib

import numpy as np
import pytest

import ember
from ember.renderer import Renderer
from ember.view import PATHS, View
from tests.conftest import asset
from .helpers import psnr

SIZE = (160, 90)
MIN_PSNR_DB = 50.0
NON_FORWARD = [p for p in PATHS if p != "forward"]

SCENES = {
    "demo_256_lights": lambda: ember.demo_scene(point_lights=256),
    "damaged_helmet": lambda: ember.load(
        asset("DamagedHelmet/glTF-Binary/DamagedHelmet.glb")
    ),
    "flight_helmet": lambda: ember.load(asset("FlightHelmet/FlightHelmet.gltf")),
}


def _hdr(path: str, scene) -> np.ndarray:
    frame = Renderer(*SIZE, View(path=path, aovs=("hdr",))).render(scene)
    assert frame.hdr is not None
    return frame.hdr[..., :3]


@pytest.fixture(scope="module")
def reference(gpu):
    """``get(name) -> (scene, forward HDR)``, each scene loaded and rendered once."""
    cache: dict[str, tuple] = {}

    def get(name: str):
        if name not in cache:
            scene = SCENES[name]()
            cache[name] = (scene, _hdr("forward", scene))
        return cache[name]

    return get


def test_psnr_of_a_known_error():
    ref = np.full((4, 6, 3), 2.0)
    ref[0, 0] = np.nan  # left out: the reference is not finite there
    test = ref + 0.02
    test[0, 0] = 123.0
    # peak 2, error 0.02 everywhere: 10 log10(4 / 4e-4) = 40 dB
    assert psnr(test, ref) == pytest.approx(40.0, abs=1e-9)
    assert psnr(ref, ref) == float("inf")
    test[1, 1, 2] = np.inf
    assert psnr(test, ref) == float("-inf")


def test_metric_sees_missing_point_lights(reference):
    # The bound must be able to fail: the demo with a quarter of its point
    # lights gone (as a path that lost them in culling would draw it) is below.
    _, ref = reference("demo_256_lights")
    db = psnr(_hdr("forward", ember.demo_scene(point_lights=192)), ref)
    print(f"\nforward with 192 of 256 point lights vs all: PSNR {db:.2f} dB")
    assert db < MIN_PSNR_DB


@pytest.mark.parametrize("scene_name", sorted(SCENES))
@pytest.mark.parametrize("path", NON_FORWARD)
def test_path_agrees_with_forward(path, scene_name, reference, record_property):
    # Import first so that a missing path fails with its own name.
    importlib.import_module(f"ember.paths.{path}")
    scene, ref = reference(scene_name)
    hdr = _hdr(path, scene)
    db = psnr(hdr, ref)
    record_property("psnr_db", db)
    print(f"\n{path} vs forward on {scene_name}: PSNR {db:.2f} dB")
    bad = int((~np.isfinite(hdr)).any(axis=-1).sum())
    assert db >= MIN_PSNR_DB, (
        f"{path} on {scene_name}: PSNR {db:.2f} dB vs forward < {MIN_PSNR_DB} dB "
        f"({bad} non-finite pixels)"
    )
