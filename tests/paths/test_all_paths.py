"""What every rendering path must do alike: the CLI's stats, zero lights,
thousands of lights, and the same AOVs."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ember
from ember.cli.main import main
from ember.renderer import Renderer
from ember.view import PATHS, Clusters, Tiles, View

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


def _demo_with_lights(keep) -> ember.Scene:
    """The demo with 4096 point lights of range 1 m, keeping those whose index
    ``keep`` accepts."""
    scene = ember.demo_scene(point_lights=4096, point_light_range=1.0)
    group = next(n for n in scene.nodes if n.name == "point_lights")
    group.children[:] = [c for k, c in enumerate(group.children) if keep(k)]
    return scene


@pytest.mark.parametrize("path", PATHS)
def test_thousands_of_lights_are_not_capped(gpu, path):
    # Light adds up: the image of all 4096 lights is the image of the first
    # 2048 plus that of the last 2048, less the unlit one counted twice. A cap
    # anywhere below 4096 (a shader constant, the upload, a list) loses the
    # last lights from the whole image but not from the halves, and breaks the
    # sum by the last half's light (mean 0.31 over the frame). Tolerance: the
    # four rgba16f images each round by half an ulp (2^-11 relative), 0.05 at
    # the brightest pixel (72); the measured worst is 0.047.
    view = View(
        path=path,
        aovs=("hdr",),
        tiles=Tiles(capacity=4096),
        clusters=Clusters(capacity=1024),
    )
    r = Renderer(64, 36, view)
    frames = [
        r.render(_demo_with_lights(keep))
        for keep in (
            lambda k: False,
            lambda k: k < 2048,
            lambda k: k >= 2048,
            lambda k: True,
        )
    ]
    for f in frames:
        assert f.stats.get("light_list_overflow", 0) == 0
    none, first, last, both = (f.hdr[..., :3].astype(np.float64) for f in frames)
    assert np.isfinite(both).all()
    assert float(np.mean(last - none)) > 0.1  # the last half lights the frame
    np.testing.assert_allclose(both, first + last - none, rtol=3e-3, atol=1e-3)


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
