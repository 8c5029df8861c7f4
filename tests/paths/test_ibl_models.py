"""Venice sunset on real glTF models: goldens at 320x180 on lavapipe, and the
metals reflecting the map rather than a flat grey."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ember
from ember.environment import Environment
from ember.renderer import Renderer
from ember.view import View
from tests.conftest import asset

VENICE = "envmap_venice_sunset_1k/venice_sunset_1k.hdr"

MODELS = {
    "damaged_helmet_venice": "DamagedHelmet/glTF-Binary/DamagedHelmet.glb",
    "flight_helmet_venice": "FlightHelmet/FlightHelmet.gltf",
    "metal_rough_spheres_venice": (
        "MetalRoughSpheresNoTextures/glTF-Binary/MetalRoughSpheresNoTextures.glb"
    ),
}


@pytest.fixture(scope="module")
def renderer(lavapipe):
    return Renderer(320, 180, View(environment=Environment(asset(VENICE))))


@pytest.mark.parametrize("name", sorted(MODELS))
def test_venice_golden(name, renderer, assert_golden):
    scene = ember.load(asset(MODELS[name]))
    frame = renderer.render(scene)
    covered = np.isfinite(frame.depth)
    assert 0.02 < covered.mean() < 0.98
    assert_golden(name, frame.image)


def test_metals_reflect_the_map(renderer):
    # The spheres mirror the map: turned half a turn, the map shows them
    # another part of Venice, and their pixels change (under the sky
    # hemisphere, symmetric about +Y, a turn would change nothing).
    scene = ember.load(asset(MODELS["metal_rough_spheres_venice"]))
    lit = renderer.render(scene)
    env = renderer.view.environment
    turned = Renderer(
        320, 180, View(environment=dataclasses.replace(env, rotation_deg=180.0))
    ).render(scene)
    covered = np.isfinite(lit.depth)
    a, b = lit.hdr[..., :3][covered], turned.hdr[..., :3][covered]
    change = float(np.abs(a - b).mean() / a.mean())
    print(f"half a turn of the map changes the spheres by {change:.1%}")
    assert change > 0.6  # measured 0.83
