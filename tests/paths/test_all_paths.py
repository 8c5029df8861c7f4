"""What every rendering path must do alike: the CLI's stats, zero lights,
thousands of lights, and the same AOVs."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ember
from ember.cli.main import main
from ember.renderer import Renderer
from ember.view import PATHS, View

from .helpers import assert_steady_state


@pytest.mark.parametrize("path", PATHS)
def test_render_stats_json_for_every_path(gpu, tmp_path, capsys, path):
    out, stats = tmp_path / "o.png", tmp_path / "s.json"
    code = main(
        [
            "render",
            "--path",
            path,
            "--size",
            "64x36",
            "-o",
            str(out),
            "--stats-json",
            str(stats),
        ]
    )
    assert code == 0, capsys.readouterr().err
    doc = json.loads(stats.read_text())
    assert set(doc) == {"adapter", "size", "passes", "graph"}
    assert doc["size"] == [64, 36]
    names = [p["name"] for p in doc["passes"]]
    assert "display_transform" in names and len(names) == len(set(names))
    assert all(set(p) == {"name", "gpu_ms", "cpu_ms"} for p in doc["passes"])


@pytest.mark.parametrize("path", PATHS)
def test_zero_lights_render_ambient_only(gpu, path):
    scene = ember.demo_scene()
    for node in list(scene.nodes):
        if node.light is not None:
            scene.nodes.remove(node)
    scene.touch()
    assert scene.lights() == []
    f = Renderer(48, 27, View(path=path, default_lights=False)).render(scene)
    covered = np.isfinite(f.depth)
    assert covered.any()
    lit = f.hdr[covered][:, :3]
    assert np.isfinite(lit).all() and lit.max() > 0  # the sky hemisphere lights it


@pytest.mark.parametrize("path", PATHS)
def test_thousands_of_lights_are_not_capped(gpu, path):
    # 4096 lights, each reaching the pixels near it: no shader constant caps
    # the count, and the lights near the camera brighten the image.
    few = ember.demo_scene(point_lights=0)
    many = ember.demo_scene(point_lights=4096, point_light_range=1.0)
    r = Renderer(48, 27, View(path=path, aovs=("hdr",)))
    a, b = r.render(few).hdr[..., :3], r.render(many).hdr[..., :3]
    assert np.isfinite(b).all()
    assert float(np.mean(b - a)) > 0.01


@pytest.mark.parametrize("path", PATHS)
def test_same_aovs_for_every_path(gpu, path):
    f = Renderer(48, 27, View(path=path)).render(ember.demo_scene())
    assert f.depth.shape == (27, 48) and f.normal.shape == (27, 48, 3)
    covered = np.isfinite(f.depth)
    n = np.linalg.norm(f.normal[covered], axis=1)
    assert np.allclose(n, 1.0, atol=0.02)


@pytest.mark.parametrize("path", PATHS)
def test_steady_state_allocates_nothing(gpu, path):
    # Rendering frame after frame reuses pooled textures, views, pipelines,
    # bind groups and bundles: nothing is created once the pool is warm.
    scene = ember.demo_scene(point_lights=32)
    assert_steady_state(Renderer(96, 64, View(path=path)), scene)
