"""The many-light benchmark: ``ember bench lights`` on tiny sweeps, its flags,
and the report's tables and target ratios on made-up results."""

from __future__ import annotations

import importlib.util
import json
import sys
import types

import pytest
from PIL import Image

from ember.bench.lights import (
    format_report,
    main_target_bytes_per_pixel,
    parse_lights,
    targets,
)
from ember.cli.main import main
from ember.view import PATHS
from tests.conftest import ROOT

TINY = ["--paths", "forward", "--lights", "1,4", "--size", "64x36", "--frames", "1"]
# The cheapest sweep, for tests about files rather than figures.
ONE = ["--paths", "forward", "--lights", "0", "--size", "32x18"]
ONE += ["--frames", "1", "--warmup", "0"]
RESULT_KEYS = {"path", "lights", "gpu_ms", "bytes"}
HAVE_MATPLOTLIB = importlib.util.find_spec("matplotlib") is not None


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main(["bench", "lights", *(str(a) for a in argv)])
    out, err = capsys.readouterr()
    return code, out, err


def one_error_line(code: int, err: str, status: int = 2) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {err!r}"
    assert lines[0].startswith("ember: error: "), lines[0]
    assert code == status, f"exit {code}, expected {status}: {lines[0]}"
    return lines[0]


def test_tiny_sweep_writes_json_and_chart(gpu, tmp_path, capsys):
    out_json, out_png = tmp_path / "lights.json", tmp_path / "lights.png"
    code, out, err = run(capsys, *TINY, "--json", out_json, "--chart", out_png)
    assert code == 0, err
    doc = json.loads(out_json.read_text())
    assert {"adapter", "size", "results"} <= set(doc)
    assert doc["adapter"] == gpu.name
    # With timestamp queries the figures are GPU times, not the CPU fallback.
    assert doc["timing"] == ("gpu" if gpu.has_timestamps else "cpu")
    assert doc["size"] == [64, 36]
    assert [(r["path"], r["lights"]) for r in doc["results"]] == [
        ("forward", 1),
        ("forward", 4),
    ]
    for r in doc["results"]:
        assert set(r) == RESULT_KEYS
        assert isinstance(r["gpu_ms"], float) and r["gpu_ms"] > 0
        # At least the HDR target (rgba16float) and depth of 64x36 pixels.
        assert isinstance(r["bytes"], int) and r["bytes"] >= 64 * 36 * 12
    # The table: a header with the path and one row per light count.
    rows = [line.split() for line in out.splitlines()]
    assert ["lights", "forward"] in rows
    assert [r[0] for r in rows if len(r) == 2 and r[0] in ("1", "4")] == ["1", "4"]
    assert "clustered / forward GPU ms at 1024 lights" in out
    if HAVE_MATPLOTLIB:
        with Image.open(out_png) as img:
            assert img.format == "PNG" and img.width > 100 and img.height > 100
    else:
        assert not out_png.exists()


def test_refuses_to_overwrite_json_without_force(tmp_path, capsys):
    out_json = tmp_path / "lights.json"
    out_json.write_text("keep me")
    code, _, err = run(capsys, *ONE, "--json", out_json)
    line = one_error_line(code, err)
    assert "exists" in line and "--force" in line
    assert out_json.read_text() == "keep me"


def test_refuses_to_overwrite_chart_without_force(tmp_path, capsys):
    out_png = tmp_path / "lights.png"
    out_png.write_bytes(b"keep me")
    code, _, err = run(capsys, *ONE, "--chart", out_png)
    assert "--force" in one_error_line(code, err)
    assert out_png.read_bytes() == b"keep me"


def test_force_overwrites(gpu, tmp_path, capsys):
    out_json = tmp_path / "lights.json"
    out_json.write_text("old")
    code, _, err = run(capsys, *ONE, "--json", out_json, "--force")
    assert code == 0, err
    assert json.loads(out_json.read_text())["results"][0]["lights"] == 0


def test_without_matplotlib_the_chart_is_skipped_with_a_note(
    gpu, tmp_path, capsys, monkeypatch
):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import fails
    out_json, out_png = tmp_path / "lights.json", tmp_path / "lights.png"
    code, _, err = run(capsys, *ONE, "--json", out_json, "--chart", out_png)
    assert code == 0, err
    assert "matplotlib is not installed" in err and "ember[bench]" in err
    assert out_json.exists() and not out_png.exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--paths", "nope"], "--paths"),
        (["--paths", "forward,,deferred"], "--paths"),
        (["--paths", ""], "--paths"),
        (["--lights", "1,x"], "--lights"),
        (["--lights", "1.5"], "--lights"),
        (["--lights", "-3"], "--lights"),
        (["--lights", "4,-1"], "--lights"),
        (["--lights", ""], "--lights"),
        (["--frames", "0"], "--frames"),
        (["--frames", "two"], "--frames"),
        (["--warmup", "-1"], "--warmup"),
        (["--size", "0x0"], "--size"),
        (["--size", "big"], "--size"),
        (["--chart", "lights.jpg"], "--chart"),
        (["--bogus"], "--bogus"),
    ],
)
def test_bad_flags_are_one_line_and_exit_2(argv, needle, tmp_path, capsys):
    base = ["--paths", "forward", "--lights", "1"]
    code, out, err = run(capsys, *base, *argv)
    assert needle in one_error_line(code, err)
    assert out == ""


def test_a_path_whose_module_fails_to_import_is_an_error(capsys, monkeypatch):
    # A known path that does not import is reported, not left out of the sweep.
    monkeypatch.setitem(sys.modules, "ember.paths.deferred", None)
    code, out, err = run(capsys, "--paths", "forward,deferred", "--lights", "1")
    line = one_error_line(code, err, status=1)
    assert "'deferred'" in line and "ember.paths.deferred" in line
    assert out == ""


def test_parse_lights_sorts_and_drops_repeats():
    assert parse_lights("1024, 16,16,0") == (0, 16, 1024)


def _made_up(bpp: dict) -> dict:
    ms = {
        ("forward", 16): 10.0,
        ("forward", 1024): 200.0,
        ("clustered", 16): 8.0,
        ("clustered", 1024): 20.0,
        ("clustered", 4096): 24.0,
    }
    return {
        "adapter": "test adapter",
        "size": [100, 50],
        "frames": 5,
        "warmup": 2,
        "timing": "gpu",
        "results": [
            {"path": p, "lights": n, "gpu_ms": v, "bytes": 5_000_000 * (1 + (n > 16))}
            for (p, n), v in ms.items()
        ],
        "bytes_per_pixel": bpp,
        "light_list_overflow": {"clustered": {"4096": 7}},
    }


def test_target_ratios():
    res = _made_up({"deferred": 20.0, "visibility": 8.0})
    assert targets(res) == {
        "clustered_vs_forward_1024": pytest.approx(0.1),
        "clustered_4096_vs_16": pytest.approx(3.0),
        "visibility_vs_deferred_bytes_per_pixel": pytest.approx(0.4),
    }
    # Unmeasured figures are None, not zero or an error.
    assert targets(_made_up({}))["visibility_vs_deferred_bytes_per_pixel"] is None


def test_report_tables():
    text = format_report(_made_up({"deferred": 20.0}))
    rows = [line.split() for line in text.splitlines()]
    assert ["lights", "forward", "clustered"] in rows
    assert ["1024", "200.00", "20.00"] in rows
    assert ["4096", "-", "24.00"] in rows  # forward was not measured at 4096
    # Memory: 5-10 MB over 100x50 pixels, 2000 bytes/px at the most.
    assert ["clustered", "-", "5.0-10.0", "2000.0"] in rows
    assert ["forward", "-", "5.0-10.0", "2000.0"] in rows
    assert any("0.100" in line and "1024" in line for line in text.splitlines())
    assert any(
        "n/a" in line and "bytes per pixel" in line for line in text.splitlines()
    )
    assert "light-list overflow in clustered: 4096 lights: 7" in text


def test_main_target_bytes_per_pixel_asks_with_the_device_and_scene():
    ctx, scene = object(), object()
    module = types.SimpleNamespace(
        gbuffer_bytes_per_pixel=lambda c: 20 if c is ctx else -1,
        visibility_bytes_per_pixel=lambda s: 8 if s is scene else -1,
    )
    ask = main_target_bytes_per_pixel
    assert ask("deferred", module, ctx=ctx, scene=scene) == 20.0
    assert ask("visibility", module, ctx=ctx, scene=scene) == 8.0
    assert ask("forward", module, ctx=ctx, scene=scene) is None
    assert ask("deferred", types.SimpleNamespace(), ctx=ctx, scene=scene) is None


def test_deferred_and_visibility_publish_their_bytes_per_pixel(gpu):
    import ember
    from ember.bench.lights import load_paths

    mods = load_paths(["deferred", "visibility"])
    scene = ember.demo_scene()
    g = main_target_bytes_per_pixel("deferred", mods["deferred"], ctx=gpu, scene=scene)
    v = main_target_bytes_per_pixel(
        "visibility", mods["visibility"], ctx=gpu, scene=scene
    )
    assert g is not None and v is not None and 0 < v < g


def test_every_path_is_a_choice():
    # The default sweep is every path the view accepts.
    from ember.bench.lights import _parser

    assert _parser().parse_args([]).paths.split(",") == list(PATHS)


def _break_it():
    spec = importlib.util.spec_from_file_location(
        "break_it", ROOT / "benchmarks" / "break_it.py"
    )
    mod = importlib.util.module_from_spec(spec)
    sys.modules["break_it"] = mod  # dataclasses look their module up
    try:
        spec.loader.exec_module(mod)
    finally:
        del sys.modules["break_it"]
    return mod


def test_every_break_applies_to_the_tree_and_names_real_tests():
    # benchmarks/break_it.py applies each break to a copy; an entry whose old
    # text has moved would test nothing, so each must match exactly once here.
    mod = _break_it()
    assert len({b.id for b in mod.BREAKS}) == len(mod.BREAKS)
    for b in mod.BREAKS:
        for rel, old, new in b.edits:
            text = (ROOT / rel).read_text()
            assert text.count(old) == 1, (
                f"{b.id}: {rel} holds the old text {text.count(old)} times"
            )
            assert new != old
        for t in b.tests:
            assert (ROOT / t.split("::")[0]).is_file(), f"{b.id}: no {t}"


def test_break_it_applies_a_break_to_a_copy_only(tmp_path):
    mod = _break_it()
    b = mod.BREAKS[0]
    root = mod.copy_tree(tmp_path)
    assert mod.apply(root, b) is None
    for rel, old, new in b.edits:
        assert new in (root / rel).read_text()
        assert old in (ROOT / rel).read_text()  # the tree itself is untouched
    assert mod.apply(root, b) is not None  # applied twice: the old text is gone


def test_lighting_benchmark_writes_its_ratios(gpu, tmp_path, capsys):
    out = tmp_path / "lighting.json"
    assert main(["bench", "lighting", "--quick", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    s = doc["summary"]
    for key in (
        "copy_ms",
        "hemisphere_lit_x_copy",
        "cascades_4_over_1",
        "noise_lit",
        "ibl_sky_lit_over_hemisphere",
    ):
        assert s[key] > 0 or key == "noise_lit", key
    # Four cascades draw the casters four times.
    configs = doc["configs"]
    assert configs["cascades_4"]["shadow_ms"] > configs["cascades_1"]["shadow_ms"]
    assert "copy pass" in capsys.readouterr().out


def test_ao_benchmark_times_every_method_in_copies(gpu, tmp_path, capsys):
    out = tmp_path / "ao.json"
    assert main(["bench", "ao", "--quick", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    want = {"ssao", "ssao_plus", "hbao", "gtao", "gtao_half", "vbao", "vbao_half"}
    assert want <= set(doc["x_copy"]) and "baked" not in doc["x_copy"]
    for name, ms in doc["ms"].items():
        assert ms > 0, name
        assert doc["x_copy"][name] == pytest.approx(ms / doc["copy_ms"])
    # half resolution costs less than full
    assert doc["ms"]["gtao_half"] < doc["ms"]["gtao"]
    assert "x copy" in capsys.readouterr().out


def test_aa_benchmark_times_each_method(gpu, tmp_path, capsys):
    out = tmp_path / "aa.json"
    assert main(["bench", "aa", "--quick", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    methods = {"none", "fxaa", "smaa", "smaa_t2x", "taa", "taa_upscale67", "ssaa2"}
    methods |= {"msaa4"}
    assert set(doc["x_copy"]) == methods
    assert doc["pass_ms"]["none"] == 0.0
    for name in methods - {"none"}:
        assert doc["pass_ms"][name] > 0, name
    for name, ms in doc["frame_gpu_ms"].items():
        assert ms > 0 and doc["frame_x_none"][name] == pytest.approx(
            ms / doc["frame_gpu_ms"]["none"]
        ), name
    assert "x copy" in capsys.readouterr().out
