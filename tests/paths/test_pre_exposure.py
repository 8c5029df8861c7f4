"""Pre-exposure: a fixed exposure is applied where the lit passes write the
HDR colour, so radiance in physical units (a 100,000 lux sun, highlights in
the millions) fits the rgba16float targets instead of saturating them."""

from __future__ import annotations

import numpy as np
import pytest

from ember.effects.bloom import Bloom
from ember.effects.exposure import AutoExposure, Exposure, exposure_scale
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


# -- under automatic exposure ------------------------------------------------------


def _auto_frames(path, scene, n, **view):
    v = View(
        path=path,
        shadows=None,
        default_lights=False,
        aovs=("hdr",),
        auto_exposure=AutoExposure(),
        **view,
    )
    r = Renderer(48, 48, v)
    out = []
    for _ in range(n):
        frame = r.render(scene, facing_camera(1.2, yfov=1.0))
        out.append((frame, r.exposure_state))
    return out


@pytest.mark.parametrize("path", PATHS)
def test_automatic_exposure_pre_exposes_physical_units(path, gpu):
    frames = _auto_frames(path, _scene(1e5), 3)
    scaled = _render(path, 1e5 * K)
    for i, (frame, state) in enumerate(frames):
        # Each frame after the first is written with the previous one's scale.
        if i:
            assert state["pre"] == pytest.approx(frames[i - 1][1]["scale"], rel=1e-6)
        # The highlight is in the millions and survives the half floats, and
        # the HDR output is radiance.
        assert float(frame.hdr[..., :3].max()) > 1e5
        assert np.isfinite(frame.hdr).all()
        np.testing.assert_allclose(
            frame.hdr[..., :3] * K, scaled.hdr[..., :3], rtol=4e-3, atol=1e-4
        )
        # The display is the radiance at the adapted EV100, as a fixed
        # exposure at that EV100 shows it.
        fixed = _render(path, 1e5, camera_exposure=Exposure(ev100=state["ev100"]))
        diff = np.abs(frame.image.astype(int) - fixed.image.astype(int))
        assert diff.max() <= 2, (i, diff.max())
    # A grey card in a 100,000 lux sun meters near sunny 16.
    assert 14.0 < frames[-1][1]["ev100"] < 19.0


def _point_lit(intensity):
    # No directional light: the first frame has no guess and is written at 1.
    mat = Material(
        name="matte",
        base_color_factor=(0.8, 0.8, 0.8, 1.0),
        metallic_factor=0.0,
        roughness_factor=0.6,
    )
    lamp = Node(
        name="lamp",
        translation=(0.0, 0.0, 1.0),
        light=Light(kind="point", intensity=intensity, cast_shadows=False),
    )
    return dark_scene(mat, [lamp])


def test_the_second_frame_takes_the_first_frames_exposure(gpu):
    # 10^8 cd at a metre: radiance about 2.5e7, far past half floats.
    (first, s1), (second, s2) = _auto_frames("forward", _point_lit(1e8), 2)
    assert s1["pre"] == 1.0
    # Written at 1, the first frame clips at the half floats' largest value.
    assert float(np.nanmax(first.hdr[..., :3])) == 65504.0
    assert s2["pre"] == pytest.approx(s1["scale"], rel=1e-6)
    assert np.isfinite(second.hdr).all()
    assert float(second.hdr[..., :3].max()) > 1e6
    # Radiance scales with the light: the same as 10^8 times a 1 cd lamp's.
    (_, _), (dim, _) = _auto_frames("forward", _point_lit(1.0), 2)
    np.testing.assert_allclose(
        second.hdr[..., :3] * 1e-8, dim.hdr[..., :3], rtol=4e-3, atol=1e-6
    )


def test_the_first_frame_guesses_from_the_sun(gpu):
    ((_, state),) = _auto_frames("forward", _scene(1e5), 1)
    # A grey card facing 100,000 lux: 0.18 * 1e5 / pi cd/m2, EV100 12.5.
    want = exposure_scale(np.log2(0.18 * 1e5 / np.pi * 100 / 12.5))
    assert state["pre"] == pytest.approx(want, rel=1e-5)


def test_bloom_threshold_stays_in_scene_units_under_automatic_exposure(gpu):
    bloom = Bloom(threshold=0.5 / K, knee=0.0, intensity=0.5)
    frames = _auto_frames("forward", _scene(1e5), 2, bloom=bloom)
    frame, state = frames[-1]
    fixed = _render(
        "forward", 1e5, camera_exposure=Exposure(ev100=state["ev100"]), bloom=bloom
    )
    diff = np.abs(frame.image.astype(int) - fixed.image.astype(int))
    assert diff.max() <= 2, diff.max()
    # and the highlight over the threshold does bloom
    plain = _auto_frames("forward", _scene(1e5), 2)[-1][0]
    assert (frame.image.astype(int) - plain.image.astype(int)).max() > 10
