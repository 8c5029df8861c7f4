"""Every command's outputs follow one policy (ember.io): an output that cannot
be written is refused before any work, with one ``ember: error:`` line naming
the user's path and exit 2; a failed write leaves no file, whole or partial,
and no temporary file behind."""

from __future__ import annotations

import errno
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import one_error
from ember.cli.main import main
from ember.errors import InputError


def run(capsys, *argv) -> tuple[int, str]:
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


@pytest.fixture
def inputs(tmp_path):
    """Small input files for the commands that read one."""
    from ember.effects.grading.lut import write_neutral_strip
    from ember.imageio import write_hdr

    d = tmp_path / "inputs"
    d.mkdir()
    write_hdr(d / "in.hdr", np.full((4, 4, 3), 0.5, np.float32))
    write_neutral_strip(d / "strip.png")
    from PIL import Image

    Image.new("RGB", (8, 8), (120, 90, 60)).save(d / "ref.png")
    return d


def commands(src: Path, out: Path) -> dict[str, list]:
    """Each command with its output (the last argument naming a file) in ``out``."""
    bench_lights = ["bench", "lights", "--paths", "forward", "--lights", "0"]
    bench_lights += ["--size", "8x8", "--frames", "1", "--warmup", "0"]
    return {
        "render": ["render", "--size", "8x8", "-o", out / "a.png"],
        "render --stats-json": [
            "render",
            "--size",
            "8x8",
            "-o",
            src / "fine.png",
            "--stats-json",
            out / "s.json",
        ],
        "post": ["post", src / "in.hdr", "-o", out / "a.png"],
        "demo-scene": ["demo-scene", "-o", out / "a.glb"],
        "lut neutral": ["lut", "neutral", "-o", out / "n.png"],
        "lut import": ["lut", "import", src / "strip.png", "-o", out / "l.cube"],
        "lut match": [
            "lut",
            "match",
            src / "ref.png",
            "--source",
            src / "ref.png",
            "-o",
            out / "l.cube",
        ],
        "bench frame --json": [
            "bench",
            "frame",
            "--size",
            "8x8",
            "--frames",
            "1",
            "--warmup",
            "0",
            "--json",
            out / "b.json",
        ],
        "bench lights --json": [*bench_lights, "--json", out / "b.json"],
        "bench lights --chart": [*bench_lights, "--chart", out / "c.png"],
        "bench post --out": ["bench", "post", "--quick", "--out", out / "p.json"],
        "bench tonemap-sheet --out": ["bench", "tonemap-sheet", "--out", out / "t.png"],
    }


@pytest.fixture
def no_work(monkeypatch):
    """Make every command's expensive step fail loudly (an internal error,
    exit 1): an output refused before it exits 2 instead."""
    import ember.bench.frame
    import ember.bench.lights
    import ember.effects.grading as grading
    import ember.postprocess
    import ember.renderer
    import ember.scene.demo

    def boom(*args, **kwargs):
        raise AssertionError("the work started before the output was checked")

    monkeypatch.setattr(ember.renderer.Renderer, "render", boom)
    monkeypatch.setattr(ember.postprocess, "post", boom)
    monkeypatch.setattr(ember.postprocess, "read_image", boom, raising=False)
    monkeypatch.setattr(ember.scene.demo, "demo_scene", boom)
    monkeypatch.setattr(grading, "write_neutral_strip", boom)
    monkeypatch.setattr(grading, "lut_from_strip", boom)
    monkeypatch.setattr(grading, "lut_match", boom)
    monkeypatch.setattr(ember.bench.frame, "bench_frame", boom)
    monkeypatch.setattr(ember.bench.lights, "bench_lights", boom)


@pytest.fixture
def mount_tmpfs(tmp_path):
    """Mount a small tmpfs (needs root and mount rights; skips otherwise)."""
    mounted = []

    def make(name: str, options: str) -> Path:
        d = tmp_path / name
        d.mkdir()
        r = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(d)],
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
        mounted.append(d)
        return d

    yield make
    for d in mounted:
        subprocess.run(["umount", str(d)], check=False)


def _fill(folder: Path) -> None:
    """Fill ``folder``'s file system to the last block."""
    with open(folder / "filler", "wb", buffering=0) as f:
        try:
            while True:
                f.write(b"\0" * 4096)
        except OSError as exc:
            assert exc.errno == errno.ENOSPC
    assert os.statvfs(folder).f_bavail == 0


PLACES = ["proc", "sys", "read-only mount", "read-only folder", "full disk"]


@pytest.mark.parametrize("place", PLACES)
@pytest.mark.parametrize("command", list(commands(Path("i"), Path("o"))))
def test_unwritable_outputs_exit_2_before_rendering(
    capsys, inputs, no_work, mount_tmpfs, tmp_path, place, command
):
    if place == "proc":
        out, reason = Path("/proc"), "takes no new files"
    elif place == "sys":
        out, reason = Path("/sys"), "cannot write"
    elif place == "read-only mount":
        out, reason = mount_tmpfs("ro", "ro,size=64k"), "Read-only file system"
    elif place == "read-only folder":
        if os.geteuid() == 0:
            pytest.skip("root writes into folders without write permission")
        out, reason = tmp_path / "ro", "Permission denied"
        out.mkdir()
        out.chmod(0o555)
    else:
        out, reason = mount_tmpfs("full", "size=64k"), "No space left on device"
        _fill(out)
    # (/proc's listing changes with the processes; it takes no files anyway.)
    listing = (lambda: None) if place == "proc" else (lambda: sorted(os.listdir(out)))
    before = listing()
    argv = commands(inputs, out)[command]
    code, err = run(capsys, *argv)
    one_error(code, err, str(argv[-1]), reason)
    # Nothing was left behind: no output, no temporary file.
    assert listing() == before
    assert not (inputs / "fine.png").exists()


def test_full_disk_during_the_write_leaves_no_file(capsys, inputs, mount_tmpfs):
    # 64 KiB free passes the check; a 65^3 .cube (about 8 MB of text) does not
    # fit, so the disk fills during the write itself.
    out = mount_tmpfs("small", "size=64k")
    target = out / "big.cube"
    argv = [
        "lut",
        "match",
        inputs / "ref.png",
        "--source",
        inputs / "ref.png",
        "-o",
        target,
        "--size",
        "65",
    ]
    code, err = run(capsys, *argv)
    one_error(code, err, str(target), "No space left on device")
    assert os.listdir(out) == []


def test_full_disk_injected_leaves_no_file(gpu, capsys, tmp_path, monkeypatch):
    import ember.io

    fsync = os.fsync

    def full_for(suffix):
        def fail(fd):
            if os.readlink(f"/proc/self/fd/{fd}").endswith(suffix):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            fsync(fd)

        return fail

    out = tmp_path / "out"
    out.mkdir()
    for suffix, argv in (
        (".png", ["render", "--size", "8x8", "-o", out / "a.png"]),
        (
            ".json",
            [
                *("render", "--size", "8x8", "-o", tmp_path / "b.png"),
                *("--stats-json", out / "s.json"),
            ],
        ),
    ):
        monkeypatch.setattr(ember.io.os, "fsync", full_for(suffix))
        code, err = run(capsys, *argv)
        one_error(code, err, str(argv[-1]), "No space left on device")
        assert os.listdir(out) == []


def test_dev_full_is_never_replaced(capsys):
    code, err = run(capsys, "render", "-o", "/dev/full", "--size", "8x8")
    one_error(code, err, "/dev/full", "exists", "--force")
    code, err = run(capsys, "render", "-o", "/dev/full", "--size", "8x8", "--force")
    one_error(code, err, "/dev/full", "not a regular file")
    assert Path("/dev/full").is_char_device()


@pytest.mark.parametrize(
    ("argv", "flags"),
    [
        (["render", "-o", "a.png", "--stats-json", "a.png"], ("-o", "--stats-json")),
        (
            ["render", "-o", "a.png", "--stats-json", "sub/../a.png"],
            ("-o", "--stats-json"),
        ),
        (
            ["bench", "lights", "--json", "x.json", "--chart", "./x.json"],
            ("--json", "--chart"),
        ),
    ],
)
def test_two_outputs_naming_one_file_are_refused(
    capsys, no_work, tmp_path, monkeypatch, argv, flags
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    code, err = run(capsys, *argv)
    one_error(code, err, "same file", *flags)
    assert sorted(os.listdir(tmp_path)) == ["sub"]


def test_two_outputs_through_a_link_are_refused(capsys, no_work, tmp_path):
    (tmp_path / "a.json").write_text("{}")
    (tmp_path / "link.png").symlink_to(tmp_path / "a.json")
    code, err = run(
        capsys,
        "render",
        "-o",
        tmp_path / "link.png",
        "--stats-json",
        tmp_path / "a.json",
        "--force",
    )
    one_error(code, err, "same file")
    assert (tmp_path / "a.json").read_text() == "{}"


@pytest.mark.parametrize(
    ("argv", "written"),
    [
        (["lut", "neutral", "-o", "n.txt"], ".png"),
        (["lut", "import", "strip.png", "-o", "n.txt"], ".cube"),
        (["lut", "match", "ref.png", "-o", "n.png"], ".cube"),
        (["render", "-o", "a.jpg"], ".png"),
        (["render", "--stats-json", "s.txt"], ".json"),
        (["demo-scene", "-o", "a.gltf"], ".glb"),
        (["post", "in.hdr", "-o", "a.tif"], ".png or .exr"),
        (["bench", "frame", "--json", "b.txt"], ".json"),
        (["bench", "lights", "--chart", "c.jpg"], ".png"),
        (["bench", "post", "--out", "p.txt"], ".json"),
        (["bench", "tonemap-sheet", "--out", "t.jpg"], ".png"),
    ],
)
def test_output_extension_must_match_what_is_written(
    capsys, no_work, inputs, monkeypatch, argv, written
):
    monkeypatch.chdir(inputs)
    before = sorted(os.listdir(inputs))
    code, err = run(capsys, *argv)
    one_error(code, err, f"{argv[-1]}: ", f"written as {written}")
    assert sorted(os.listdir(inputs)) == before


def test_python_overwrite_errors_name_overwrite_true(tmp_path):
    from ember.effects.grading import Lut3D
    from ember.io import save_png
    from ember.scene.demo import demo_scene
    from ember.scene.export import write_glb

    for name, write in (
        ("a.png", lambda p: save_png(np.zeros((2, 2, 3), np.uint8), p)),
        ("a.cube", lambda p: Lut3D.identity(17).save_cube(p)),
        ("a.glb", lambda p: write_glb(demo_scene(), p)),
    ):
        p = tmp_path / name
        p.write_bytes(b"keep")
        with pytest.raises(InputError) as info:
            write(p)
        assert "overwrite=True" in str(info.value) and "--force" not in str(info.value)
        assert p.read_bytes() == b"keep"


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    from ember.io import atomic_path

    p = tmp_path / "a.png"
    p.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_path(p) as tmp:
        tmp.write_bytes(b"half")
        raise RuntimeError("the encoder failed")
    assert p.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["a.png"]
