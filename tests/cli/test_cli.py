"""The ``ember`` command, run in-process through ``main(argv)``.

Every failure must be one line on stderr starting ``ember: error:`` that names
the problem; bad input exits 2. Renders are tiny so that lavapipe keeps up.
"""

from __future__ import annotations

import base64
import io
import json
import logging
import re
import shutil
import stat
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import ember
from ember.cli.main import main

ASSETS = Path(__file__).resolve().parents[2] / ".." / "shared" / "assets"
SIZE = "64x36"

STATS_KEYS = {"adapter", "size", "passes", "graph"}
PASS_KEYS = {"name", "gpu_ms", "cpu_ms"}
GRAPH_KEYS = {
    "passes_declared",
    "passes_culled",
    "textures_requested",
    "textures_allocated",
    "bytes_requested",
    "bytes_allocated",
}


def asset(rel: str) -> Path:
    """Path of a shared test asset; skips the test when the assets are absent."""
    if not ASSETS.is_dir():
        pytest.skip(f"shared test assets not found at {ASSETS}")
    p = ASSETS / rel
    if not p.exists():
        pytest.skip(f"shared test asset {rel} not found")
    return p


def run(capsys, *argv: str | Path) -> tuple[int, str, str]:
    """``(exit status, stdout, stderr)`` of ``ember ARGV``."""
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_error(code: int, err: str, *needles: str, status: int = 2) -> str:
    """One ``ember: error:`` line on stderr that contains every needle."""
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {err!r}"
    line = lines[0]
    assert line.startswith("ember: error: "), line
    assert code == status, f"exit {code}, expected {status}: {line}"
    for needle in needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    return line


def _png_bytes(color=(200, 40, 40, 255)) -> bytes:
    buf = io.BytesIO()
    Image.new("RGBA", (2, 2), color).save(buf, format="PNG")
    return buf.getvalue()


def _triangle_gltf(path: Path, image_uri: str) -> Path:
    """A one-triangle glTF (buffer as a data URI) whose material has a base
    colour texture read from ``image_uri``."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    uvs = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    indices = np.array([0, 1, 2, 0], np.uint16)  # padded to 4 bytes
    blob = positions.tobytes() + uvs.tobytes() + indices.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [
            {
                "uri": "data:application/octet-stream;base64,"
                + base64.b64encode(blob).decode("ascii"),
                "byteLength": len(blob),
            }
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 24},
            {"buffer": 0, "byteOffset": 60, "byteLength": 6},
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 3,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 0],
            },
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"},
        ],
        "meshes": [
            {
                "name": "Tri",
                "primitives": [
                    {
                        "attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                        "indices": 2,
                        "material": 0,
                    }
                ],
            }
        ],
        "materials": [
            {
                "name": "Paint",
                "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}},
            }
        ],
        "textures": [{"source": 0}],
        "images": [{"uri": image_uri}],
        "nodes": [{"mesh": 0, "name": "tri"}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return path


# -- render ------------------------------------------------------------------ #


def test_render_demo_scene(gpu, tmp_path, capsys):
    out = tmp_path / "out.png"
    code, stdout, err = run(capsys, "render", "--size", SIZE, "-o", out)
    assert code == 0, err
    assert err == ""
    with Image.open(out) as im:
        assert im.format == "PNG"
        assert im.size == (64, 36)
    assert str(out) in stdout
    assert "64x36" in stdout


def test_render_refuses_to_overwrite_without_force(gpu, tmp_path, capsys):
    out = tmp_path / "out.png"
    out.write_bytes(b"not mine to replace")
    code, stdout, err = run(capsys, "render", "--size", SIZE, "-o", out)
    assert_error(code, err, str(out), "--force")
    assert stdout == ""
    assert out.read_bytes() == b"not mine to replace"

    code, stdout, err = run(capsys, "render", "--size", SIZE, "-o", out, "--force")
    assert code == 0, err
    with Image.open(out) as im:
        assert im.size == (64, 36)


def test_render_refuses_existing_stats_file_without_force(tmp_path, capsys):
    stats = tmp_path / "stats.json"
    stats.write_text("{}")
    out = tmp_path / "out.png"
    code, _, err = run(
        capsys, "render", "--size", SIZE, "-o", out, "--stats-json", stats
    )
    assert_error(code, err, str(stats), "--force")
    assert stats.read_text() == "{}"
    assert not out.exists()


def test_stats_json(gpu, tmp_path, capsys):
    out = tmp_path / "out.png"
    stats = tmp_path / "stats.json"
    code, _, err = run(
        capsys, "render", "--size", SIZE, "-o", out, "--stats-json", stats
    )
    assert code == 0, err
    doc = json.loads(stats.read_text())
    assert set(doc) == STATS_KEYS
    assert isinstance(doc["adapter"], str)
    assert doc["adapter"] == gpu.name
    assert doc["size"] == [64, 36]
    assert doc["passes"], "no passes reported"
    for p in doc["passes"]:
        assert set(p) == PASS_KEYS
        assert isinstance(p["name"], str)
        assert p["gpu_ms"] is None or isinstance(p["gpu_ms"], float)
        assert isinstance(p["cpu_ms"], float)
    names = [p["name"] for p in doc["passes"]]
    assert "forward_opaque" in names
    assert "display_transform" in names
    g = doc["graph"]
    assert set(g) == GRAPH_KEYS
    assert all(isinstance(v, int) for v in g.values())
    assert g["passes_declared"] >= len(doc["passes"])
    assert g["textures_allocated"] <= g["textures_requested"]
    assert g["bytes_allocated"] < g["bytes_requested"]


def test_render_rejects_non_png_output(tmp_path, capsys):
    out = tmp_path / "out.jpg"
    code, _, err = run(capsys, "render", "--size", SIZE, "-o", out)
    assert_error(code, err, str(out), ".png")
    assert not out.exists()


def test_render_rejects_missing_output_folder(tmp_path, capsys):
    out = tmp_path / "nowhere" / "out.png"
    code, _, err = run(capsys, "render", "--size", SIZE, "-o", out)
    assert_error(code, err, str(out), "does not exist")


def test_missing_scene_file(tmp_path, capsys):
    scene = tmp_path / "nothere.glb"
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", scene, "--size", SIZE, "-o", out)
    assert_error(code, err, str(scene), "no such file")
    assert not out.exists()


def test_scene_is_a_folder(tmp_path, capsys):
    code, _, err = run(
        capsys, "render", tmp_path, "--size", SIZE, "-o", tmp_path / "out.png"
    )
    assert_error(code, err, str(tmp_path), "folder")


def test_truncated_glb(tmp_path, capsys):
    data = asset("Box/glTF-Binary/Box.glb").read_bytes()
    scene = tmp_path / "Box.glb"
    scene.write_bytes(data[: len(data) // 2])
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", scene, "--size", SIZE, "-o", out)
    assert_error(code, err, str(scene), "truncated")
    assert not out.exists()


def test_render_alpha_blend_mode_test(gpu, tmp_path, capsys):
    scene = asset("AlphaBlendModeTest/glTF-Binary/AlphaBlendModeTest.glb")
    out = tmp_path / "out.png"
    code, stdout, err = run(capsys, "render", scene, "--size", SIZE, "-o", out)
    assert code == 0, err
    with Image.open(out) as im:
        assert im.size == (64, 36)
    assert str(out) in stdout


# -- URIs outside the asset's folder ----------------------------------------- #


def test_relative_uri_outside_the_folder_is_refused(tmp_path, capsys):
    uri = "../../x.png"
    scene = _triangle_gltf(tmp_path / "a" / "b" / "tri.gltf", uri)
    (tmp_path / "x.png").write_bytes(_png_bytes())
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", scene, "--size", SIZE, "-o", out)
    assert_error(code, err, uri, "not inside")
    assert not out.exists()


def test_absolute_uri_is_refused(tmp_path, capsys):
    png = tmp_path / "abs.png"
    png.write_bytes(_png_bytes())
    uri = png.resolve().as_posix()
    scene = _triangle_gltf(tmp_path / "scene" / "tri.gltf", uri)
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", scene, "--size", SIZE, "-o", out)
    assert_error(code, err, uri, "not inside")
    assert not out.exists()


@pytest.mark.parametrize("kind", ["relative", "absolute"])
def test_allow_external_reads_the_uri(gpu, tmp_path, capsys, kind):
    png = tmp_path / "x.png"
    png.write_bytes(_png_bytes())
    uri = "../../x.png" if kind == "relative" else png.resolve().as_posix()
    scene = _triangle_gltf(tmp_path / "a" / "b" / "tri.gltf", uri)
    out = tmp_path / "out.png"
    code, _, err = run(
        capsys, "render", scene, "--allow-external", "--size", SIZE, "-o", out
    )
    assert code == 0, err
    assert err == "", "the texture was readable, so nothing to warn about"
    assert out.is_file()


# -- missing textures -------------------------------------------------------- #


def test_missing_texture_warns_and_renders(gpu, tmp_path, capsys):
    scene = _triangle_gltf(tmp_path / "tri.gltf", "missing.png")
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", scene, "--size", SIZE, "-o", out)
    assert code == 0, err
    lines = err.splitlines()
    assert lines, "expected a warning about the missing texture"
    assert all(line.startswith("ember: warning: ") for line in lines), err
    assert any("missing.png" in line for line in lines), err
    assert out.is_file()


def test_missing_texture_with_strict_is_an_error(tmp_path, capsys):
    scene = _triangle_gltf(tmp_path / "tri.gltf", "missing.png")
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", scene, "--strict", "--size", SIZE, "-o", out)
    assert_error(code, err, "missing.png", str(scene))
    assert not out.exists()


# -- configs ----------------------------------------------------------------- #


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("expsoure = 1\n", "expsoure"),
        ("[shadows]\nresoluton = 1\n", "shadows.resoluton"),
    ],
)
def test_config_unknown_key(tmp_path, capsys, text, key):
    cfg = tmp_path / "view.toml"
    cfg.write_text(text)
    code, _, err = run(
        capsys,
        "render",
        "--config",
        cfg,
        "--size",
        SIZE,
        "-o",
        tmp_path / "out.png",
    )
    assert_error(code, err, str(cfg), f"'{key}'", "unknown key")
    assert not (tmp_path / "out.png").exists()


def test_config_invalid_toml(tmp_path, capsys):
    cfg = tmp_path / "view.toml"
    cfg.write_text("exposure = \n[shadows\n")
    code, _, err = run(capsys, "graph", "--config", cfg, "--size", SIZE)
    assert_error(code, err, str(cfg), "invalid TOML")


def test_config_missing_file(tmp_path, capsys):
    cfg = tmp_path / "nothere.toml"
    code, _, err = run(capsys, "graph", "--config", cfg, "--size", SIZE)
    assert_error(code, err, str(cfg))


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("exposure = 100\n", "exposure"),
        ("[shadows]\nresolution = 1\n", "resolution"),
        ("frustum_culling = 1\n", "frustum_culling"),
        ('path = "raytraced"\n', "raytraced"),
    ],
)
def test_config_bad_value(tmp_path, capsys, text, field):
    cfg = tmp_path / "view.toml"
    cfg.write_text(text)
    code, _, err = run(capsys, "graph", "--config", cfg, "--size", SIZE)
    assert_error(code, err, str(cfg), field)


def test_valid_config_renders(gpu, tmp_path, capsys):
    cfg = tmp_path / "view.toml"
    cfg.write_text("exposure = 1.0\n\n[shadows]\nresolution = 512\n")
    out = tmp_path / "out.png"
    stats = tmp_path / "stats.json"
    code, _, err = run(
        capsys,
        "render",
        "--config",
        cfg,
        "--size",
        SIZE,
        "-o",
        out,
        "--stats-json",
        stats,
    )
    assert code == 0, err
    assert out.is_file()
    names = [p["name"] for p in json.loads(stats.read_text())["passes"]]
    assert "shadow_map" in names


def test_config_without_shadows_renders(gpu, tmp_path, capsys):
    cfg = tmp_path / "view.toml"
    cfg.write_text("exposure = 1.0\nshadows = false\n")
    out = tmp_path / "out.png"
    stats = tmp_path / "stats.json"
    code, _, err = run(
        capsys,
        "render",
        "--config",
        cfg,
        "--size",
        SIZE,
        "-o",
        out,
        "--stats-json",
        stats,
    )
    assert code == 0, err
    assert out.is_file()
    names = [p["name"] for p in json.loads(stats.read_text())["passes"]]
    assert "shadow_map" not in names
    assert "forward_opaque" in names


def test_config_shadow_resolution_reaches_the_graph(gpu, tmp_path, capsys):
    cfg = tmp_path / "view.toml"
    cfg.write_text("[shadows]\nresolution = 512\n")
    code, stdout, err = run(capsys, "graph", "--config", cfg, "--size", SIZE)
    assert code == 0, err
    shadow = [ln for ln in stdout.splitlines() if ln.strip().startswith("shadow_map ")]
    assert shadow, stdout
    assert "512x512" in shadow[0]


@pytest.mark.parametrize("value", ["nan", "inf", "21"])
def test_exposure_flag_out_of_range(tmp_path, capsys, value):
    code, _, err = run(capsys, "graph", "--exposure", value, "--size", SIZE)
    assert_error(code, err, "exposure")


# -- --size ------------------------------------------------------------------ #


@pytest.mark.parametrize("size", ["0x0", "0x36", "64x0", "-64x36"])
def test_size_must_be_positive(tmp_path, capsys, size):
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", f"--size={size}", "-o", out)
    assert_error(code, err, "--size", ">= 1")
    assert not out.exists()


@pytest.mark.parametrize("size", ["abc", "64", "64x36x2", "64x", "x36", "1.5x2"])
def test_size_must_be_w_x_h(tmp_path, capsys, size):
    code, _, err = run(capsys, "render", f"--size={size}", "-o", tmp_path / "o.png")
    assert_error(code, err, "--size", "WIDTHxHEIGHT")


def test_size_with_superscript_digit_is_bad_input(tmp_path, capsys):
    code, _, err = run(capsys, "render", "--size", "²x3", "-o", tmp_path / "o.png")
    assert_error(code, err, "--size")


def test_size_beyond_the_device_limit(gpu, tmp_path, capsys):
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", "--size", "100000x10", "-o", out)
    assert_error(code, err, "100000x10", "exceeds")
    assert not out.exists()


# -- names and flags --------------------------------------------------------- #


def test_unknown_path(tmp_path, capsys):
    out = tmp_path / "out.png"
    code, _, err = run(
        capsys, "render", "--path", "deferred-ish", "--size", SIZE, "-o", out
    )
    assert_error(code, err, "'deferred-ish'", "forward")
    assert not out.exists()


def test_unknown_camera_lists_cameras(gpu, tmp_path, capsys):
    out = tmp_path / "out.png"
    code, _, err = run(capsys, "render", "--camera", "nope", "--size", SIZE, "-o", out)
    assert_error(code, err, "'nope'", "'main'", "'overview'", "'spheres'")
    assert not out.exists()


def test_named_camera(gpu, tmp_path, capsys):
    out = tmp_path / "out.png"
    code, stdout, err = run(
        capsys, "render", "--camera", "overview", "--size", SIZE, "-o", out
    )
    assert code == 0, err
    assert "'overview'" in stdout


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["frob"], "frob"),
        (["render", "--frob"], "--frob"),
        (["--frob", "info"], "--frob"),
        ([], "command"),
        (["graph", "--format", "svg"], "svg"),
        (["demo-scene"], "--output"),
        (["render", "--demo-lights", "many"], "many"),
    ],
)
def test_bad_arguments_are_one_line(capsys, argv, needle):
    code, stdout, err = run(capsys, *argv)
    assert_error(code, err, needle)
    assert stdout == ""


def test_negative_demo_lights(tmp_path, capsys):
    code, _, err = run(
        capsys, "render", "--demo-lights", "-1", "-o", tmp_path / "out.png"
    )
    assert_error(code, err, "--demo-lights")


def test_demo_lights_with_a_scene_file(tmp_path, capsys):
    scene = _triangle_gltf(tmp_path / "tri.gltf", "x.png")
    code, _, err = run(
        capsys,
        "render",
        scene,
        "--demo-lights",
        "2",
        "--size",
        SIZE,
        "-o",
        tmp_path / "out.png",
    )
    assert_error(code, err, "--demo-lights")


# -- graph ------------------------------------------------------------------- #


def test_graph_text(gpu, capsys):
    code, stdout, err = run(capsys, "graph", "--size", SIZE)
    assert code == 0, err
    assert re.search(
        r"^passes: \d+ declared, \d+ culled, \d+ executed; \d+ unread optional",
        stdout,
        re.M,
    )
    assert "textures:" in stdout
    # Each pass is listed with its stage.
    assert re.search(r"^\s+\d+\s+geometry\s+depth_prepass", stdout, re.M)
    for name in ("depth_prepass", "forward_opaque", "display_transform"):
        assert name in stdout


def test_graph_dot(gpu, capsys):
    code, stdout, err = run(capsys, "graph", "--size", SIZE, "--format", "dot")
    assert code == 0, err
    assert stdout.lstrip().startswith("digraph")
    assert "forward_opaque" in stdout


def test_graph_json(gpu, capsys):
    code, stdout, err = run(capsys, "graph", "--size", SIZE, "--format", "json")
    assert code == 0, err
    doc = json.loads(stdout)
    assert "passes" in doc
    names = {p["name"] for p in doc["passes"]}
    assert {"depth_prepass", "forward_opaque", "display_transform"} <= names


# -- info -------------------------------------------------------------------- #


def test_info(gpu, capsys):
    code, stdout, err = run(capsys, "info")
    assert code == 0, err
    assert gpu.name in stdout
    assert "limits:" in stdout


def test_info_json(gpu, capsys):
    code, stdout, err = run(capsys, "info", "--json")
    assert code == 0, err
    doc = json.loads(stdout)
    assert {"adapter", "backend", "limits", "features"} <= set(doc)
    assert doc["adapter"] == gpu.name
    assert isinstance(doc["limits"], dict)
    assert isinstance(doc["features"], list)


# -- demo-scene -------------------------------------------------------------- #


def test_demo_scene_round_trips(tmp_path, capsys):
    out = tmp_path / "x.glb"
    code, stdout, err = run(capsys, "demo-scene", "-o", out)
    assert code == 0, err
    assert str(out) in stdout
    scene = ember.load(out)
    names = {node.name for node, _, _ in scene.cameras()}
    assert "main" in names


def test_demo_scene_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "x.glb"
    out.write_bytes(b"keep")
    code, _, err = run(capsys, "demo-scene", "-o", out)
    assert_error(code, err, str(out), "exists")
    assert out.read_bytes() == b"keep"

    code, _, err = run(capsys, "demo-scene", "-o", out, "--force")
    assert code == 0, err
    assert out.read_bytes()[:4] == b"glTF"


def test_demo_scene_overwrite_message_names_force(tmp_path, capsys):
    out = tmp_path / "x.glb"
    out.write_bytes(b"keep")
    code, _, err = run(capsys, "demo-scene", "-o", out)
    assert_error(code, err, str(out), "--force")


def test_demo_scene_file_mode_follows_umask(tmp_path, capsys):
    out = tmp_path / "x.glb"
    ref = tmp_path / "ref"
    ref.write_bytes(b"")
    code, _, err = run(capsys, "demo-scene", "-o", out)
    assert code == 0, err
    assert stat.S_IMODE(out.stat().st_mode) == stat.S_IMODE(ref.stat().st_mode)


@pytest.mark.parametrize("name", ["x.gltf", "x.png", "x"])
def test_demo_scene_needs_a_glb_name(tmp_path, capsys, name):
    out = tmp_path / name
    code, _, err = run(capsys, "demo-scene", "-o", out)
    assert_error(code, err, str(out), ".glb")
    assert not out.exists()


def test_render_a_written_demo_scene(gpu, tmp_path, capsys):
    glb = tmp_path / "demo.glb"
    assert run(capsys, "demo-scene", "-o", glb)[0] == 0
    copy = tmp_path / "copy.glb"
    shutil.copy(glb, copy)
    out = tmp_path / "out.png"
    code, stdout, err = run(capsys, "render", copy, "--size", SIZE, "-o", out)
    assert code == 0, err
    assert "'main'" in stdout


# -- process-wide state ------------------------------------------------------ #


def test_main_leaves_the_ember_logger_as_it_found_it(capsys):
    log = logging.getLogger("ember")
    before = (log.propagate, log.level, list(log.handlers))
    run(capsys, "frob")
    assert (log.propagate, log.level, list(log.handlers)) == before
