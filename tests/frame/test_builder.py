"""The frame builder: the stages in order for every path, the frame resources
each pass reads and writes, and resources offered for free when unread."""

from __future__ import annotations

import json

import pytest

import ember
from ember.cli.main import main
from ember.frame import POINTS, STAGES
from ember.renderer import Renderer
from ember.view import PATHS, View

RESOURCES = ("hdr", "depth", "normals", "motion", "shadow_map", "light_grid", "ao")


@pytest.fixture(scope="module")
def demo():
    return ember.demo_scene(point_lights=8)


@pytest.mark.parametrize("path", PATHS)
def test_every_pass_has_a_stage_in_frame_order(gpu, demo, path):
    fg, _ = Renderer(64, 36, View(path=path)).build(demo)
    doc = fg.to_json()
    passes = [p for p in doc["passes"] if not p["culled"]]
    assert all(p["stage"] in STAGES for p in doc["passes"]), doc["passes"]
    # Drawing and computing passes run in the stages' order; copies out (the
    # output stage's readbacks) run as soon as what they copy exists.
    ranks = [
        STAGES.index(p["stage"])
        for p in sorted(passes, key=lambda p: p["order"])
        if p["kind"] != "transfer"
    ]
    assert ranks == sorted(ranks)
    stages = {p["stage"] for p in passes}
    for s in (
        "shadows",
        "geometry",
        "screen_space",
        "lighting",
        "sky",
        "post",
        "output",
    ):
        if s == "screen_space":
            continue  # the neutral AO is an imported texture, no pass
        assert s in stages, f"{path}: no pass in stage {s}"


@pytest.mark.parametrize("path", PATHS)
def test_passes_name_the_frame_resources_they_touch(gpu, demo, path):
    fg, _ = Renderer(64, 36, View(path=path)).build(demo)
    doc = fg.to_json()
    by = {p["name"]: p for p in doc["passes"]}
    for p in doc["passes"]:
        for r in p["reads"] + p["writes"]:
            assert r in (*RESOURCES, "display", "draw_lists", "gbuffer", "visibility")
    assert "hdr" in by["sky"]["writes"] and "depth" in by["sky"]["reads"]
    assert "shadow_map" in by["shadow_map"]["writes"]
    lighting = [p for p in doc["passes"] if p["stage"] == "lighting"]
    assert any("hdr" in p["writes"] for p in lighting)
    assert all("ao" in p["reads"] for p in lighting if "hdr" in p["writes"])
    if path in ("tiled", "forward_plus", "clustered", "visibility"):
        assert any("light_grid" in p["writes"] for p in lighting)
        assert any("light_grid" in p["reads"] for p in lighting)
    geometry = [p for p in doc["passes"] if p["stage"] == "geometry"]
    assert any("depth" in p["writes"] for p in geometry)
    assert any("normals" in p["writes"] for p in geometry)


def test_cli_graph_json_has_the_stable_keys(gpu, capsys):
    assert main(["graph", "--size", "64x36", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for p in doc["passes"]:
        assert {"name", "stage", "reads", "writes"} <= set(p)
    assert {p["stage"] for p in doc["passes"]} >= {"prepare", "geometry", "post"}


@pytest.mark.parametrize(
    ("path", "unread"),
    [
        ("forward", None),  # an optional second target of the prepass
        ("forward_plus", None),
        ("clustered", None),
        ("deferred", "gbuffer_normals"),  # a pass of its own, culled
        ("tiled", "gbuffer_normals"),
        ("visibility", "mesh_normals"),
    ],
)
def test_unread_normals_cost_nothing(gpu, demo, path, unread):
    # Every path offers normals; with no normal AOV nothing reads them, and
    # the graph neither makes the target nor runs a pass for it.
    r = Renderer(64, 36, View(path=path, aovs=()))
    frame = r.render(demo)
    fg, info = r.build(demo)
    fg.compile()
    normals = info["context"].resources.normals
    assert fg.physical_index(normals) is None
    if unread is None:
        assert frame.graph["outputs_culled"] == 1
        assert frame.graph["passes_culled"] == 0
    else:
        assert unread in {p.name for p in fg.passes if p.culled}
        assert frame.graph["passes_culled"] == 1
    # Asked for, they are made.
    shown = Renderer(64, 36, View(path=path, aovs=("normal",))).render(demo)
    assert shown.graph["outputs_culled"] == 0 and shown.graph["passes_culled"] == 0
    assert shown.normal is not None and (shown.normal != 0).any()


def test_motion_is_offered_and_made_only_when_read(gpu, demo):
    r = Renderer(64, 36, View(aovs=()))
    fg, info = r.build(demo)
    assert "motion_vectors" not in [p.name for p in fg.passes]
    assert info["context"].resources.offered == ("motion",)
    frame = Renderer(64, 36, View(aovs=("motion",))).render(demo)
    passes = {p["name"]: p for p in frame.passes}
    assert "motion_vectors" in passes and frame.motion.shape == (36, 64, 2)
    fg, info = Renderer(64, 36, View(aovs=("motion",))).build(demo)
    stage = {p.name: p.stage for p in fg.passes}["motion_vectors"]
    assert stage == "geometry"


def test_the_named_points_are_the_colour_stages_then_the_post_chain():
    assert POINTS[:4] == ("lighting", "sky", "before_transparent", "transparent")
    assert POINTS[4:] == (
        "taa",
        "auto_exposure",
        "bloom",
        "grading",
        "tonemap",
        "display_grading",
        "fxaa",
    )
