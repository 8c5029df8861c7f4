"""Frame sequences: the iterator, numbered PNGs, an .mp4, and the refusals
(no frame number, files that exist, odd video sizes, counts out of range)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import ember
from ember.cli.main import main
from ember.errors import InputError
from ember.renderer import Renderer
from ember.sequence import frame_paths
from ember.view import View


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_frame_paths():
    assert frame_paths("out/f_%04d.png", 3) == [
        Path("out/f_0000.png"),
        Path("out/f_0001.png"),
        Path("out/f_0002.png"),
    ]
    assert frame_paths("one.png", 1) == [Path("one.png")]
    # other % signs are part of the name
    assert frame_paths("a_%s_100%_%02d.png", 2) == [
        Path("a_%s_100%_00.png"),
        Path("a_%s_100%_01.png"),
    ]
    with pytest.raises(InputError, match="need a frame number"):
        frame_paths("one.png", 2)
    with pytest.raises(InputError, match="once"):
        frame_paths("%d_%d.png", 2)


def test_the_iterator_advances_the_clock_and_lets_things_move(gpu):
    scene = ember.demo_scene()
    node = next(n for n, _ in scene.walk() if n.name == "obelisk")
    x0 = node.translation[0]
    seen = []

    def move(i, t):
        seen.append((i, t))
        node.translation = (x0 + 2.0 * t, *node.translation[1:])

    r = Renderer(64, 36, View(aovs=("motion",)))
    frames = list(r.sequence(scene, 3, fps=10.0, before_frame=move))
    assert seen == [(0, 0.0), (1, 0.1), (2, 0.2)]
    assert len(frames) == 3 and r.frames == 3
    # the obelisk moves 0.2 m a frame (far off: 0.04 pixels), and the motion
    # vectors say so after the first
    assert np.abs(frames[0].motion).max() < 1e-6
    assert np.abs(frames[2].motion).max() > 3e-4
    node.translation = (x0, *node.translation[1:])
    with pytest.raises(InputError, match="--frames"):
        list(r.sequence(scene, 0))


def test_png_and_mp4_sequences(gpu, capsys, tmp_path):
    (tmp_path / "out").mkdir()
    pattern = tmp_path / "out" / "frame_%04d.png"
    code, out, err = run(
        capsys,
        "render",
        "--size",
        "64x36",
        "--frames",
        "3",
        "--aa",
        "taa",
        "-o",
        pattern,
    )
    assert code == 0, err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "frame_0000.png",
        "frame_0001.png",
        "frame_0002.png",
    ]
    # not overwritten without --force, and nothing rendered
    code, _, err = run(
        capsys, "render", "--size", "64x36", "--frames", "3", "-o", pattern
    )
    assert code == 2 and "frame_0000.png: image file exists" in err
    code, _, err = run(capsys, "render", "--frames", "2", "-o", tmp_path / "one.png")
    assert code == 2 and "need a frame number" in err
    code, _, err = run(capsys, "render", "--frames", "0", "-o", pattern)
    assert code == 2 and "--frames must be" in err
    code, _, err = run(capsys, "render", "--frames", "2", "--fps", "0", "-o", pattern)
    assert code == 2 and "--fps" in err
    code, _, err = run(
        capsys, "render", "--frames", "2", "--aov", "depth", "-o", pattern
    )
    assert code == 2 and "--aov" in err

    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg", reason="video extra")
    video = tmp_path / "clip.mp4"
    code, out, err = run(
        capsys, "render", "--size", "64x36", "--frames", "4", "-o", video
    )
    assert "4 frames of 64x36 at 30 fps" in out
    assert code == 0, err
    reader = imageio_ffmpeg.read_frames(str(video))
    meta = next(reader)
    assert tuple(meta["size"]) == (64, 36)
    assert sum(1 for _ in reader) == 4
    odd = tmp_path / "odd.mp4"
    code, _, err = run(capsys, "render", "--size", "63x36", "--frames", "2", "-o", odd)
    assert code == 2 and "even width and height" in err
    assert not odd.exists() and not list(tmp_path.glob(".odd.mp4*"))
