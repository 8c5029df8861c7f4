"""Real glTF assets through the forward path: goldens at 320x180 on lavapipe."""

from __future__ import annotations

import numpy as np
import pytest

import ember
from ember.renderer import Renderer
from tests.conftest import asset

MODELS = {
    "damaged_helmet": "DamagedHelmet/glTF-Binary/DamagedHelmet.glb",
    "flight_helmet": "FlightHelmet/FlightHelmet.gltf",
    "alpha_blend_mode_test": "AlphaBlendModeTest/glTF-Binary/AlphaBlendModeTest.glb",
    "sponza_lod4": "Sponza_lod4_geometry/sponza_s_lod4.glb",
}


@pytest.fixture(scope="module")
def renderer(lavapipe):
    return Renderer(320, 180)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_model_golden(name, renderer, assert_golden):
    scene = ember.load(asset(MODELS[name]))
    frame = renderer.render(scene)
    # The model covers part of the frame and is not flat grey (textures, lights).
    covered = np.isfinite(frame.depth)
    assert 0.02 < covered.mean() < 0.98
    assert frame.image[covered][:, :3].std() > 3
    assert_golden(name, frame.image)


def test_emissive_strength_brightens(renderer):
    scene = ember.load(
        asset("EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb")
    )
    frame = renderer.render(scene)
    # Strengths above 1 push emissive radiance past the [0, 1] factor range.
    assert float(np.nanmax(frame.hdr[..., :3])) > 2.0
