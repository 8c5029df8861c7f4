"""Soak: one renderer, every path and every effect, settings changing every 50
frames and the camera moving, keeps a flat resident set as the operating system
counts it (``benchmarks/soak.py`` runs the 1,000-frame version and plots it).

The pool, cache and bind-group counters of the steady-state tests see only
what ember makes; this sees the driver too. Bloom once leaked about 1 MB a
frame there (lavapipe compiled a fresh copy of its composite shader at every
bind) while all of those counters stayed flat.
"""

from __future__ import annotations

import importlib.util

import pytest
from PIL import Image

from ember.bench.soak import SoakResult, resident_bytes, write_chart
from ember.cli.main import main
from ember.errors import InputError
from ember.view import PATHS

#: Measured frames: six phases of 50 (one per path, each with other settings).
FRAMES = 6 * 50
#: Bound on the slope of the resident set after the warm-up (the lowest
#: reading of each camera loop), KiB per frame. Measured 4.0 to 7.5 on lavapipe
#: at 64x36 over seven runs, loaded and not (a settling of about 2 MiB over the
#: first 300 frames; 1.3 over 1,000), against 905 to 964 with the bloom leak
#: back and 87 with a 36 KiB buffer kept every frame. With a fog in every
#: phase and the test run's own (empty) Mesa shader cache: 13.9 twice (9.4
#: for the views without fog on the same machine that day; a warm 55 MB cache
#: read 26 for those). 20 fails a leak of 20 KiB a frame.
MAX_SLOPE_KIB = 20.0


def test_resident_memory_is_flat_under_every_effect_and_path(gpu, tmp_path):
    """In a process of its own with an empty Mesa shader cache, as on a fresh
    machine: lavapipe's resident set over the same soak grew by 26 KiB a
    frame with a warm 55 MB cache left by earlier runs, against 9 with none,
    for the same code."""
    import json
    import os
    import subprocess
    import sys

    try:
        assert resident_bytes() > 0
    except InputError as exc:  # neither /proc/self/statm nor psutil
        pytest.skip(str(exc))
    out = tmp_path / "soak.json"
    env = {**os.environ, "MESA_SHADER_CACHE_DIR": str(tmp_path / "mesa-cache")}
    argv = [sys.executable, "-m", "ember.cli.main", "bench", "soak"]
    argv += ["--frames", str(FRAMES), "--size", "64x36", "--phase-frames", "50"]
    argv += ["--json", str(out), "--chart", str(tmp_path / "soak.png")]
    run = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-2000:]
    d = json.loads(out.read_text())
    res = SoakResult(
        size=tuple(d["size"]),
        resident_mb=d["resident_mb"],
        frame_ms=d["frame_ms"],
        phases=d["phases"],
        warmup_frames=d["warmup_frames"],
        seconds=d["seconds"],
    )
    assert len(res.resident_mb) == FRAMES
    assert sorted(set(res.phases)) == list(range(len(PATHS)))
    slope = res.slope_kb_per_frame
    print(res.summary())
    assert slope < MAX_SLOPE_KIB, res.summary()


def test_soak_slope_json_and_chart_of_a_made_up_run(tmp_path):
    # 10 KiB a frame on top of +-1 MiB of alternating noise: the fit finds it.
    frames = 300
    mb = [300.0 + i * 10.0 / 1024 + (1.0 if i % 2 else -1.0) for i in range(frames)]
    res = SoakResult(
        size=(64, 36),
        resident_mb=mb,
        frame_ms=[50.0] * frames,
        phases=[i // 50 for i in range(frames)],
        warmup_frames=36,
        seconds=20.0,
    )
    assert abs(res.slope_kb_per_frame - 10.0) < 0.1
    d = res.as_dict()
    assert d["frames"] == frames and d["phases"][-1] == 5
    assert "slope 10.0" in res.summary()
    png = tmp_path / "soak.png"
    if importlib.util.find_spec("matplotlib") is None:
        assert not write_chart(res, png)
    else:
        assert write_chart(res, png)
        assert Image.open(png).size[0] > 100


def test_bench_soak_names_a_bad_frame_count(tmp_path, capsys):
    code = main(
        [
            "bench",
            "soak",
            "--frames",
            "1",
            "--json",
            str(tmp_path / "s.json"),
            "--chart",
            str(tmp_path / "s.png"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2
    assert "ember: error: soak: frames must be >= 2" in err
    assert not (tmp_path / "s.json").exists()


@pytest.mark.parametrize("path", ["forward", "deferred", "clustered", "visibility"])
def test_many_materials_keep_a_flat_resident_set(gpu, path):
    # 98 materials, one bind of each a frame: a branch on a material's uniform
    # made lavapipe compile a shader copy at every bind (17 MB a frame on the
    # deferred path, measured), which the demo's few materials did not show.
    from tests.conftest import asset

    import ember
    from ember.renderer import Renderer
    from ember.view import View

    try:
        resident_bytes()
    except InputError as exc:
        pytest.skip(str(exc))
    scene = ember.load(
        asset("MetalRoughSpheresNoTextures/glTF-Binary/MetalRoughSpheresNoTextures.glb")
    )
    import gc

    gc.collect()  # the renderers of earlier tests let go of their memory
    # Tiny frames: the copies are made per bind, not per pixel. No shadow
    # map: its depth-only draws bind no material, and the spheres' triangles
    # made it a third of each frame's time.
    r = Renderer(32, 18, View(path=path, aovs=(), gpu_timing=False, shadows=None))
    for _ in range(8):
        r.render(scene)
    rss = []
    for _ in range(24):
        r.render(scene)
        rss.append(resident_bytes())
    # The lowest reading of the last eight frames against that of the first
    # eight: the resident set swings by a few MiB from frame to frame (a copy
    # a bind grew it by 17 MB a frame, 270 MB over these 16).
    grown = (min(rss[-8:]) - min(rss[:8])) / 2**20
    print(f"{path}: {grown:.2f} MiB over 16 frames")
    assert grown < 8.0, f"{path}: resident set grew {grown:.1f} MiB over 16 frames"
