"""Motion vectors: an object moved between frames moves its pixels by its
projected displacement, the sky moves with the camera's rotation, and a still
frame has none."""

from __future__ import annotations

import numpy as np

from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Material, Mesh, Node, Primitive, Scene
from ember.view import View
from tests.paths.helpers import QUAD

W, H = 96, 54


def _scene():
    s = Scene(name="m", sky_color=(0.2, 0.3, 0.5), ground_color=(0.1, 0.1, 0.1))
    quad = Node(
        name="quad",
        scale=(0.4, 0.4, 1.0),
        mesh=Mesh([Primitive(**QUAD, material=Material(emissive_factor=(1, 1, 1)))]),
    )
    s.add(quad)
    return s, quad


def _camera(eye=(0.0, 0.0, 2.0), target=(0.0, 0.0, 0.0)):
    return CameraSpec(look_at(eye, target), Camera(yfov=0.8, znear=0.05), "c")


def test_a_moving_object_moves_by_its_projected_displacement(gpu):
    scene, quad = _scene()
    cam = _camera()
    r = Renderer(W, H, View(aovs=("motion", "depth"), shadows=None))
    r.render(scene, cam)
    still = r.render(scene, cam)
    assert np.abs(still.motion).max() < 1e-5  # a ten-thousandth of a pixel
    dx, dy = 0.05, -0.03
    quad.translation = (dx, dy, 0.0)
    f = r.render(scene, cam)
    covered = np.isfinite(f.depth)
    assert covered.sum() > 200
    proj = cam.camera.projection(W / H)
    # At view distance 2: NDC moves by P00 dx / 2 (and y up), uv by half that.
    want = np.array([0.5 * proj[0, 0] * dx / 2.0, -0.5 * proj[1, 1] * dy / 2.0])
    got = f.motion[covered]
    np.testing.assert_allclose(got, np.broadcast_to(want, got.shape), atol=2e-4)
    assert np.abs(f.motion[~covered]).max() < 1e-5  # the camera kept still
    after = r.render(scene, cam)  # nothing moves any more
    assert np.abs(after.motion).max() < 1e-5


def test_the_sky_moves_with_the_camera_rotation(gpu):
    scene, _ = _scene()
    r = Renderer(W, H, View(aovs=("motion", "depth"), shadows=None))
    a = _camera(target=(0.0, 0.0, 0.0))
    b = _camera(target=(0.3, 0.1, 0.0))  # turned a little
    r.render(scene, a)
    f = r.render(scene, b)
    sky = ~np.isfinite(f.depth)
    proj = b.camera.projection(W / H)
    vp_a, vp_b = proj @ a.view, proj @ b.view
    inv_b = np.linalg.inv(vp_b)
    ys, xs = np.nonzero(sky)
    ndc = np.stack([(xs + 0.5) / W * 2 - 1, 1 - (ys + 0.5) / H * 2], -1)
    far = np.c_[ndc, np.full(len(ndc), 1e-4), np.ones(len(ndc))] @ inv_b.T
    eye = np.linalg.inv(b.view)[:3, 3]
    d = far[:, :3] / far[:, 3:] - eye
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    prev = np.c_[d, np.zeros(len(d))] @ vp_a.T
    prev_uv = np.stack(
        [prev[:, 0] / prev[:, 3] * 0.5 + 0.5, 0.5 - prev[:, 1] / prev[:, 3] * 0.5], -1
    )
    cur_uv = np.stack([(xs + 0.5) / W, (ys + 0.5) / H], -1)
    got = f.motion[sky]
    np.testing.assert_allclose(got, cur_uv - prev_uv, atol=5e-4)
    assert np.abs(got).max() > 0.02  # it did turn
