"""Venice sunset on real glTF models: goldens at 320x180 on lavapipe, and the
metals reflecting the map rather than a flat grey."""

from __future__ import annotations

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
    # The smooth metal spheres mirror the map: their pixels vary as much as
    # the background does, where the hemisphere gave them one grey.
    scene = ember.load(asset(MODELS["metal_rough_spheres_venice"]))
    lit = renderer.render(scene)
    flat = Renderer(320, 180, View()).render(scene)
    covered = np.isfinite(lit.depth)
    spread = lit.hdr[..., :3][covered].std()
    assert spread > 1.5 * flat.hdr[..., :3][covered].std()
