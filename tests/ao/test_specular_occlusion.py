"""AO feeds the environment's specular occlusion hook: a metal corner under a
uniform white environment, with and without screen-space AO.

A white metal (F0 = 1) reflects only the environment's specular term, so the
ratio of the two renders is the specular occlusion the shading applied:
Lagarde and de Rousiers' approximation from the pixel's AO, N.V and
roughness, which this test evaluates in numpy from the AO buffer."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ember.ao import SsaoPlus
from ember.environment.settings import Environment
from ember.imageio import write_hdr
from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera
from ember.view import View

from .scenes import corner_scene

W, H = 96, 64
ROUGHNESS = 0.5


def _specular_occlusion(nov, ao, roughness):
    # common/environment.wgsl specular_occlusion (Lagarde & de Rousiers 2014)
    a = roughness * roughness
    return np.clip((nov + ao) ** (2.0 ** (-16.0 * a - 1.0)) - 1.0 + ao, 0.0, 1.0)


@pytest.fixture(scope="module")
def white(tmp_path_factory):
    p = tmp_path_factory.mktemp("env") / "white.hdr"
    write_hdr(p, np.ones((32, 64, 3), np.float32))
    return p


def _metal_corner():
    s = corner_scene()
    for node in s.nodes:
        for prim in node.mesh.primitives:
            m = prim.material
            m.base_color_factor = (1.0, 1.0, 1.0, 1.0)
            m.metallic_factor = 1.0
            m.roughness_factor = ROUGHNESS
    return s


def _camera():
    eye = np.array([1.6, 1.0, 0.0])
    view = look_at(eye, (0.2, 0.0, 0.0))
    return CameraSpec(view, Camera(yfov=0.9, znear=0.05), "corner"), eye


def _view_dirs(spec, eye):
    cam = np.linalg.inv(spec.view)
    f = math.tan(spec.camera.yfov / 2)
    xs = ((np.arange(W) + 0.5) / W * 2 - 1) * f * W / H
    ys = (1 - (np.arange(H) + 0.5) / H * 2) * f
    X, Y = np.meshgrid(xs, ys)
    d = np.stack([X, Y, -np.ones_like(X)], -1) @ cam[:3, :3].T
    return -d / np.linalg.norm(d, axis=-1, keepdims=True)


def test_a_metal_corner_takes_specular_occlusion_from_ao(gpu, white):
    spec, eye = _camera()
    env = Environment(white, background=(0.0, 0.0, 0.0), size=32)

    def render(ao):
        v = View(
            environment=env,
            shadows=None,
            default_lights=False,
            aovs=("hdr", "ao", "normal"),
            ao=ao,
        )
        return Renderer(W, H, v).render(_metal_corner(), spec)

    plain, occluded = render(None), render(SsaoPlus(radius=0.5))
    ao = occluded.ao
    n = occluded.normal
    lit = np.linalg.norm(n, axis=-1) > 0.5
    nov = np.clip(np.sum(n * _view_dirs(spec, eye), -1), 1e-4, 1.0)
    ratio = occluded.hdr[..., 1] / np.maximum(plain.hdr[..., 1], 1e-6)
    want = _specular_occlusion(nov, ao, ROUGHNESS)
    corner = lit & (ao < 0.9)
    assert corner.sum() > 50  # the corner is in view
    err = np.abs(ratio[corner] - want[corner])
    drop = 1.0 - ratio[corner].mean()
    print(
        f"metal corner: {corner.sum()} pixels with AO < 0.9, mean AO "
        f"{ao[corner].mean():.3f}, specular kept {ratio[corner].mean():.3f} "
        f"(Lagarde {want[corner].mean():.3f}), error {err.mean():.4f}"
    )
    # the half-float HDR targets round the ratio; measured well under 1%
    assert err.mean() < 0.01
    assert drop > 0.1
    # open surfaces lose nothing
    open_ = lit & (ao > 0.999)
    np.testing.assert_allclose(ratio[open_], 1.0, atol=2e-3)
