"""Per-pass GPU timings: recorded for every pass that ran on a device with
timestamp queries, absent where they cannot be measured."""

from __future__ import annotations

import math
import time

import pytest

import ember
from ember.effects.bloom import Bloom
from ember.renderer import Renderer
from ember.view import View

W, H = 160, 90


def _timed_passes(frame):
    """Passes that begin their own GPU pass: not copies, not merged draws."""
    return [
        p for p in frame.passes if p["kind"] != "transfer" and p["merged_into"] is None
    ]


@pytest.mark.parametrize("path", ["forward", "clustered"])
def test_every_pass_that_ran_has_its_gpu_time(gpu, path):
    if not gpu.has_timestamps:
        pytest.skip(f"{gpu.name} has no timestamp queries: GPU times are not measured")
    r = Renderer(W, H, View(path=path, bloom=Bloom.NATURAL))
    scene = ember.demo_scene(point_lights=16)
    r.render(scene)  # the first frame compiles the pipelines
    t0 = time.perf_counter()
    frame = r.render(scene)
    wall_ms = (time.perf_counter() - t0) * 1e3
    timed = _timed_passes(frame)
    assert len(timed) >= 10  # culling, shadows, lighting, bloom's levels, tone map
    for p in timed:
        ms = p["gpu_ms"]
        assert isinstance(ms, float) and math.isfinite(ms) and ms > 0.0, p
    for p in frame.passes:
        if p not in timed:
            assert p["gpu_ms"] is None, p  # their time is their render pass's
    # The frame's GPU work all happens inside render() (it waits for the
    # readback), so the passes' times fit in its wall time; 1.5x and 1 ms of
    # slack allow for passes a real GPU overlaps.
    total = sum(p["gpu_ms"] for p in timed)
    assert total <= 1.5 * wall_ms + 1.0, (total, wall_ms)


def test_gpu_timing_off_records_none(gpu):
    frame = Renderer(W, H, View(gpu_timing=False)).render(ember.demo_scene())
    assert frame.passes and all(p["gpu_ms"] is None for p in frame.passes)
