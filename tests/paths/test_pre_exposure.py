"""Pre-exposure: a fixed exposure is applied where the lit passes write the
HDR colour, so radiance in physical units (a 100,000 lux sun, highlights in
the millions) fits the rgba16float targets instead of saturating them."""

from __future__ import annotations

import numpy as np
import pytest

from ember.effects.bloom import Bloom
from ember.effects.exposure import Exposure, exposure_scale
from ember.renderer import Renderer
from ember.scene.model import Light, Material, Node
from ember.scene.shapes import look_at_rotation
from ember.view import PATHS, View
from tests.paths.helpers import dark_scene, facing_camera

EV100 = 15.0  # sunny 16
K = exposure_scale(EV100)


def _scene(lux: float):
    mat = Material(
        name="glossy",
        base_color_factor=(0.8, 0.8, 0.8, 1.0),
        metallic_factor=0.0,
        roughness_factor=0.1,
    )
    eye = np.array([0.3, 0.2, 1.0]) * 100.0
    sun = Node(
        name="sun",
        translation=tuple(eye),
        rotation=look_at_rotation(eye, (0.0, 0.0, 0.0)),
        light=Light(kind="directional", intensity=lux, cast_shadows=False),
    )
    return dark_scene(mat, [sun])


def _render(path, lux, **view):
    v = View(path=path, shadows=None, default_lights=False, aovs=("hdr",), **view)
    return Renderer(48, 48, v).render(_scene(lux), facing_camera(1.2, yfov=1.0))


@pytest.mark.parametrize("path", PATHS)
def test_physical_units_expose_like_scene_units(path, gpu):
    # The same light: 100,000 lux at EV100 15, or lux * k with no exposure.
    physical = _render(path, 1e5, camera_exposure=Exposure(ev100=EV100))
    scaled = _render(path, 1e5 * K)
    # The highlight's radiance is in the millions: far past half floats.
    assert float(physical.hdr[..., :3].max()) > 1e5
    assert np.isfinite(physical.hdr).all()
    assert physical.stats.get("nonfinite_lit_pixels", 0) == 0
    diff = np.abs(physical.image.astype(int) - scaled.image.astype(int))
    # 8-bit display values: rounding of the two exposures' half floats only.
    assert diff.max() <= 2, diff.max()
    # The HDR output is radiance, not the exposed values the targets hold.
    np.testing.assert_allclose(
        physical.hdr[..., :3] * K, scaled.hdr[..., :3], rtol=4e-3, atol=1e-4
    )


def test_bloom_threshold_stays_in_scene_units(gpu):
    physical = _render(
        "forward",
        1e5,
        camera_exposure=Exposure(ev100=EV100),
        bloom=Bloom(threshold=0.5 / K, knee=0.0, intensity=0.5),
    )
    scaled = _render(
        "forward", 1e5 * K, bloom=Bloom(threshold=0.5, knee=0.0, intensity=0.5)
    )
    diff = np.abs(physical.image.astype(int) - scaled.image.astype(int))
    assert diff.max() <= 2, diff.max()
