"""The ``ember`` command's arguments: where ``-v`` goes, negative values, flags
with choices, the render command's view flags, the demo-lights limit, the
adapter choice, and paths inside a TOML config."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import ember
from tests.conftest import one_error
from ember.cli.main import MAX_DEMO_LIGHTS, build_parser, main
from ember.errors import InputError


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# -- -v, negative numbers ---------------------------------------------------- #


@pytest.mark.parametrize(
    "argv",
    [
        ["-v", "info"],
        ["info", "-v"],
        ["render", "--verbose", "--size", "8x8"],
        ["lut", "neutral", "-o", "n.png", "-v"],
    ],
)
def test_verbose_goes_before_or_after_the_command(argv):
    assert build_parser().parse_args(argv).verbose is True
    argv = [a for a in argv if a not in ("-v", "--verbose")]
    assert build_parser().parse_args(argv).verbose is False


def test_verbose_after_the_command_logs_info(gpu, capsys, tmp_path):
    scene = tmp_path / "no-lights.gltf"
    scene.write_text(
        json.dumps(
            {"asset": {"version": "2.0"}, "scenes": [{"nodes": []}], "nodes": []}
        )
    )
    out = tmp_path / "a.png"
    code, _, err = run(capsys, "render", scene, "--size", "8x8", "-o", out, "-v")
    assert code == 0, err
    assert "ember: info: " in err


def test_verbose_after_a_benchmark_is_embers(capsys):
    # The benchmark's own parser never sees -v: its error is about --paths.
    code, _, err = run(capsys, "bench", "lights", "--paths", "nope", "-v")
    line = one_error(code, err, "--paths")
    assert "-v" not in line


@pytest.mark.parametrize(
    ("argv", "key", "value"),
    [
        (["post", "i.exr", "-o", "o.png", "--ev100", "-2"], "ev100", -2.0),
        (["post", "i.exr", "-o", "o.png", "--exposure", "-1e-1"], "exposure", -0.1),
        (["post", "i.exr", "-o", "o.png", "--exposure", "-.5"], "exposure", -0.5),
        (["render", "--exposure", "-1.5"], "exposure", -1.5),
        (["render", "--exposure=-3"], "exposure", -3.0),
    ],
)
def test_negative_numbers_are_option_values(argv, key, value):
    assert getattr(build_parser().parse_args(argv), key) == pytest.approx(value)


def test_negative_ev100_renders(capsys, tmp_path):
    from ember.imageio import write_hdr

    hdr = np.full((4, 4, 3), 0.01, np.float32)
    write_hdr(tmp_path / "in.hdr", hdr)
    means = {}
    for ev in ("0", "-2"):
        out = tmp_path / f"ev{ev}.png"
        code, _, err = run(
            capsys, "post", tmp_path / "in.hdr", "-o", out, "--ev100", ev
        )
        assert code == 0, err
        means[ev] = np.asarray(Image.open(out)).mean()
    # Two stops lower EV100 expose the same radiance four times brighter.
    assert means["-2"] > means["0"] + 10
    want = ember.post(hdr, ev100=-2.0) * 255.0
    assert abs(means["-2"] - want.mean()) <= 1


# -- choices ----------------------------------------------------------------- #


def _parsers(parser, name="ember"):
    yield name, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, p in action.choices.items():
                yield from _parsers(p, f"{name} {sub}")


def test_every_flag_with_choices_lists_them_in_help():
    checked = 0
    for name, parser in _parsers(build_parser()):
        text = " ".join(parser.format_help().split())
        for action in parser._actions:
            if not action.choices or isinstance(action, argparse._SubParsersAction):
                continue
            choices = [str(c) for c in action.choices]
            flag = action.option_strings[-1] if action.option_strings else action.dest
            # Either argparse's {a,b,c} beside the flag or the help text names them.
            inline = "{" + ",".join(choices) + "}"
            helptext = action.help or ""
            assert inline in text or all(c in helptext for c in choices), (
                f"{name} {flag}: its --help does not list {choices}"
            )
            checked += 1
    # render and graph (--path, --bloom, --tonemap), post, lut, bench, ...
    assert checked >= 15, checked


@pytest.mark.parametrize(
    ("command", "flag"),
    [
        ("render", "--path"),
        ("render", "--tonemap"),
        ("render", "--bloom"),
        ("graph", "--tonemap"),
        ("post", "--tonemap"),
        ("post", "--bloom"),
    ],
)
def test_set_valued_flags_have_choices(command, flag):
    parser = dict(_parsers(build_parser()))[f"ember {command}"]
    action = next(a for a in parser._actions if flag in a.option_strings)
    assert action.choices, f"ember {command} {flag} takes any text"


def test_a_bad_choice_is_worded_alike_everywhere(capsys, tmp_path):
    messages = []
    for argv in (
        ["render", "--tonemap", "bogus"],
        ["post", "in.exr", "-o", "o.png", "--tonemap", "bogus"],
    ):
        code, _, err = run(capsys, *argv)
        line = one_error(code, err, "--tonemap", "'bogus'", "aces_hill")
        messages.append(line.split(": ", 3)[-1])
    assert messages[0] == messages[1]


# -- render's view flags ----------------------------------------------------- #


SIZE = (64, 36)


def _cli_image(capsys, tmp_path, name, *flags) -> np.ndarray:
    out = tmp_path / f"{name}.png"
    size = f"{SIZE[0]}x{SIZE[1]}"
    code, _, err = run(capsys, "render", "--size", size, "-o", out, *flags)
    assert code == 0, err
    return np.asarray(Image.open(out).convert("RGB")).astype(np.float64)


def _python_image(**view) -> np.ndarray:
    # `ember render` lights the demo by the procedural sky.
    view.setdefault("environment", ember.Environment())
    frame = ember.Renderer(*SIZE, ember.View(**view)).render(ember.demo_scene())
    return frame.image[..., :3].astype(np.float64)


def test_render_view_flags_change_the_image_as_they_say(gpu, capsys, tmp_path):
    from ember.effects.grading import Grade, bake

    base = _cli_image(capsys, tmp_path, "base")
    # Each flag renders what the View setting of the same name renders, and
    # that differs from the default image.
    for flags, view in (
        (("--tonemap", "agx"), {"tonemap": "agx"}),
        (("--bloom", "natural"), {"bloom": ember.Bloom.NATURAL}),
        (("--auto-exposure",), {"auto_exposure": ember.AutoExposure()}),
    ):
        img = _cli_image(capsys, tmp_path, flags[0].strip("-"), *flags)
        assert np.abs(img - base).max() > 4, flags
        assert np.abs(img - _python_image(**view)).max() <= 1, flags
    # One EV down halves the light: a darker image.
    dark = _cli_image(capsys, tmp_path, "dark", "--exposure", "-1")
    assert dark.mean() < base.mean() - 10
    # A LUT without saturation makes the image grey.
    bake(Grade(saturation=0.0), size=17).save_cube(tmp_path / "grey.cube")
    grey = _cli_image(capsys, tmp_path, "grey", "--lut", tmp_path / "grey.cube")
    spread = lambda im: (im.max(axis=2) - im.min(axis=2)).mean()  # noqa: E731
    assert spread(base) > 10 and spread(grey) < 2
    # A flag wins over the config file's setting.
    (tmp_path / "look.toml").write_text('tonemap = "reinhard"\n')
    both = _cli_image(
        capsys, tmp_path, "both", "--config", tmp_path / "look.toml", "--tonemap", "agx"
    )
    assert np.abs(both - _python_image(tonemap="agx")).max() <= 1


# -- --demo-lights ----------------------------------------------------------- #


def test_demo_lights_limit_is_the_light_buffers(capsys, tmp_path):
    from ember.frame.uniforms import LIGHT

    # The sun and the point lights fill, and do not pass, WebGPU's guaranteed
    # 128 MiB storage binding.
    assert (MAX_DEMO_LIGHTS + 1) * LIGHT.size == 128 << 20
    for argv in (
        ["render", "-o", tmp_path / "a.png"],
        ["demo-scene", "-o", tmp_path / "a.glb"],
    ):
        code, _, err = run(capsys, *argv, "--demo-lights", MAX_DEMO_LIGHTS + 1)
        one_error(code, err, "--demo-lights", f"{MAX_DEMO_LIGHTS:,}")
    assert os.listdir(tmp_path) == []


def test_a_long_demo_scene_build_shows_progress(capsys):
    from ember.scene.demo import PROGRESS_FROM

    ember.demo_scene(point_lights=PROGRESS_FROM - 1)
    assert capsys.readouterr().err == ""
    ember.demo_scene(point_lights=PROGRESS_FROM)
    assert "demo scene: point lights" in capsys.readouterr().err


# -- EMBER_ADAPTER ----------------------------------------------------------- #


def test_unknown_adapter_exits_2_and_lists_the_adapters(gpu):
    # A new process: the GPU context is chosen once per process.
    env = dict(os.environ, EMBER_ADAPTER="no-such-adapter-name")
    r = subprocess.run(
        [sys.executable, "-m", "ember.cli.main", "info"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    one_error(r.returncode, r.stderr, "EMBER_ADAPTER='no-such-adapter-name'")
    assert "gpu, cpu" in r.stderr and gpu.name.split(" (")[0] in r.stderr


# -- messages ---------------------------------------------------------------- #


def test_counts_in_messages_are_plural_english(capsys, tmp_path):
    scene = tmp_path / "bad.gltf"
    scene.write_text(
        json.dumps(
            {
                "asset": {"version": "2.0"},
                "scenes": [{"nodes": [0]}],
                "nodes": [{"mesh": 0}],
            }
        )
    )
    code, _, err = run(capsys, "render", scene, "-o", tmp_path / "a.png")
    one_error(code, err, "0 meshes")


# -- paths inside a TOML config ---------------------------------------------- #


def test_config_paths_are_taken_next_to_the_toml_file(tmp_path, monkeypatch):
    from ember.config import load_view
    from ember.effects.grading import Lut3D

    looks = tmp_path / "looks"
    looks.mkdir()
    Lut3D.identity(17).save_cube(looks / "look.cube")
    Image.new("RGB", (8, 8), (255, 255, 255)).save(looks / "kernel.png")
    cfg = looks / "look.toml"
    cfg.write_text(
        'lut = "look.cube"\n[bloom]\nmethod = "fft"\nkernel = "kernel.png"\n'
    )
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    view = load_view(cfg)
    assert Path(view.lut) == looks / "look.cube"
    assert Path(view.bloom.kernel) == looks / "kernel.png"


@pytest.mark.parametrize(
    ("text", "key", "what"),
    [
        ('lut = "gone.cube"\n', "'lut'", "no such file"),
        ('lut = "folder"\n', "'lut'", "is a folder"),
        (
            '[bloom]\nmethod = "fft"\nkernel = "folder"\n',
            "'bloom.kernel'",
            "is a folder",
        ),
        ('[[pass]]\nwgsl = "gone.wgsl"\n', "'pass[0].wgsl'", "no such file"),
    ],
)
def test_config_path_errors_name_the_file_and_key(tmp_path, text, key, what):
    from ember.config import load_view

    (tmp_path / "folder").mkdir()
    cfg = tmp_path / "look.toml"
    cfg.write_text(text)
    with pytest.raises(InputError) as info:
        load_view(cfg)
    msg = str(info.value)
    assert str(cfg) in msg and key in msg and what in msg, msg


def test_config_and_scene_folders_say_so(capsys, tmp_path):
    code, _, err = run(capsys, "render", "--config", tmp_path, "-o", tmp_path / "a.png")
    one_error(code, err, str(tmp_path), "is a folder")
    code, _, err = run(capsys, "render", "--lut", tmp_path, "-o", tmp_path / "a.png")
    one_error(code, err, str(tmp_path), "is a folder")
