"""The post chain inside the renderer: bloom, auto exposure and grading from View."""

from __future__ import annotations

import itertools

import numpy as np

import ember
from ember.config import load_view
from ember.effects.bloom import Bloom
from ember.effects.exposure import AutoExposure
from ember.effects.grading import Lut3D
from ember.renderer import Renderer
from ember.view import View

SIZE = (160, 90)


def _render(view, scene=None):
    return Renderer(*SIZE, view).render(scene or ember.demo_scene())


def _brighter_demo(k: float):
    scene = ember.demo_scene()
    for _node, light, _w in scene.lights():
        light.intensity *= k
    scene.sky_color = tuple(c * k for c in scene.sky_color)
    scene.ground_color = tuple(c * k for c in scene.ground_color)
    seen = set()
    for _node, mesh, _w in scene.mesh_instances():
        for prim in mesh.primitives:
            if prim.material.id not in seen:  # emitters brighten with the lights
                seen.add(prim.material.id)
                prim.material.emissive_strength *= k
    scene.touch()
    return scene


def test_bloom_from_view_spreads_the_emissive_panels(gpu):
    plain = _render(View(aovs=())).image.astype(int)
    f = _render(View(aovs=(), bloom=Bloom.OLD_SCHOOL))
    bloomed = f.image.astype(int)
    assert f.stats["nonfinite_pixels"] == 0
    assert "bloom" in " ".join(p["name"] for p in f.passes)
    # Bloom only adds light around bright emitters: brighter, never darker.
    diff = bloomed - plain
    assert diff.max() > 10 and np.percentile(diff, 1) >= -2


def test_auto_exposure_cancels_a_brighter_scene(gpu):
    # Sixteen times the light everywhere; a fixed exposure shows it, the
    # histogram exposure takes it back out on the first frame.
    auto = View(aovs=(), auto_exposure=AutoExposure())
    a = _render(auto).image.astype(int)
    b = _render(auto, _brighter_demo(16.0)).image.astype(int)
    fixed = _render(View(aovs=()), _brighter_demo(16.0)).image.astype(int)
    assert np.abs(a - b).mean() < 2.0
    assert np.abs(a - fixed).mean() > 20.0


def test_auto_exposure_adapts_over_frames(gpu):
    r = Renderer(*SIZE, View(aovs=(), auto_exposure=AutoExposure(speed_up=2.0)))
    r.render(ember.demo_scene())
    ev0 = r.exposure_state["ev100"]
    bright = _brighter_demo(16.0)
    evs = []
    for _ in range(4):
        r.render(bright)
        evs.append(r.exposure_state["ev100"])
    target = r.exposure_state["target_ev100"]
    assert abs(target - (ev0 + 4.0)) < 0.3
    # Each frame closes the same fraction of the remaining gap: 1 - exp(-dt k).
    frac = 1 - np.exp(-r.frame_seconds * 2.0)
    gaps = [target - e for e in [ev0, *evs]]
    for before, after in itertools.pairwise(gaps):
        assert abs(after - before * (1 - frac)) < 1e-3


def test_identity_lut_from_view_changes_nothing(gpu, tmp_path):
    path = tmp_path / "id.cube"
    Lut3D.identity(33).save_cube(path)
    plain = _render(View(aovs=())).image.astype(int)
    graded = _render(View(aovs=(), lut=str(path))).image.astype(int)
    assert np.abs(plain - graded).max() <= 1


def test_toml_configures_the_post_chain(gpu, tmp_path):
    cfg = tmp_path / "look.toml"
    cfg.write_text(
        'tonemap = "agx"\n[bloom]\nintensity = 0.1\n[auto_exposure]\nlow_percent = 50\n'
    )
    view = load_view(cfg)
    assert view.tonemap == "agx" and view.bloom.intensity == 0.1
    assert view.auto_exposure.low_percent == 50
    assert _render(view).image.shape == (90, 160, 4)


def test_camera_exposure_scales_like_its_ev100(gpu):
    from ember.effects.exposure import Exposure, exposure_scale

    # A scene as many times brighter as EV100 5 takes away looks like the demo.
    # (Much brighter scenes overflow the rgba16float HDR target in the sun disc.)
    cam = Exposure(ev100=5.0)
    k = 1.0 / exposure_scale(cam.manual_ev100())
    physical = _render(View(aovs=(), camera_exposure=cam), _brighter_demo(k))
    plain = _render(View(aovs=()))
    assert np.abs(physical.image.astype(int) - plain.image.astype(int)).max() <= 2


def test_post_ev100_matches_the_scale(gpu):
    from ember.effects.exposure import exposure_scale
    from ember.postprocess import post

    img = np.full((4, 4, 3), 3.0, np.float32)
    out = post(img, ev100=5.0, output_space="linear")
    np.testing.assert_allclose(out, 3.0 * exposure_scale(5.0), rtol=1e-5)
