"""GPU frustum culling against its CPU reference: the same draws, exactly."""

from __future__ import annotations

import numpy as np
import pytest

from ember.gpu.resources import read_buffer
from ember.paths.common import look_at, prepare_frame
from ember.renderer import CameraSpec, Renderer
from ember.scene.demo import demo_scene, many_objects_scene
from ember.scene.model import Camera
from ember.view import View


def _gpu_vs_cpu(gpu, scene, camera):
    r = Renderer(64, 36, View(aovs=()))
    assert r.gpu_culling, "lavapipe offers indirect-first-instance"
    frame = r.render(scene, camera)
    sg = r._scene_gpu
    nb = len(sg.batches)
    spec = camera
    proj = spec.camera.projection(64 / 36)
    cpu = prepare_frame(
        sg,
        spec.view,
        proj,
        spec.camera.znear,
        spec.camera.zfar,
        64,
        36,
        r.view,
        gpu_culling=False,
    )
    args = np.frombuffer(read_buffer(gpu, sg.indirect_buffer, 40 * nb), np.uint32)
    args = args.reshape(2 * nb, 5)
    np.testing.assert_array_equal(args, cpu.indirect)
    n = len(cpu.visible)
    vis = np.frombuffer(read_buffer(gpu, sg.visible_buffer, 4 * n), np.uint32)
    np.testing.assert_array_equal(vis, cpu.visible)
    return frame, cpu


@pytest.mark.parametrize("target", [(0, 0, -10), (40, 0, 0), (-30, 2, 25)])
def test_many_objects_gpu_lists_equal_cpu(gpu, target):
    scene = many_objects_scene()
    cam = CameraSpec(look_at((0, 8, 20), target), Camera(yfov=0.7, znear=0.1), "t")
    frame, cpu = _gpu_vs_cpu(gpu, scene, cam)
    total = frame.stats["objects"]
    # The views chosen cull a real share of the objects, not none or all.
    assert 0 < frame.stats["visible_objects"] < total
    assert frame.stats["visible_objects"] == cpu.visible_objects


def test_demo_scene_gpu_lists_equal_cpu(gpu):
    scene = demo_scene()
    _node, cam, world = next(c for c in scene.cameras() if c[0].name == "main")
    _gpu_vs_cpu(gpu, scene, CameraSpec(np.linalg.inv(world), cam, "main"))


def test_cpu_culling_path_renders_the_same(gpu):
    scene = demo_scene()
    a = Renderer(160, 90, View(aovs=()))
    b = Renderer(160, 90, View(aovs=()))
    b.gpu_culling = b.indirect_draws = False
    ia, ib = a.render(scene).image, b.render(scene).image
    np.testing.assert_array_equal(ia, ib)
