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


def _lobe_visibility(p, n, v, rng, radius, samples=2048):
    """The fraction of a white metal's GGX reflection (F = 1, roughness
    ROUGHNESS) under a uniform environment that arrives unblocked by the
    corner's other plane within ``radius``: Monte Carlo over GGX-distributed
    half vectors, each reflected direction weighted by G2 (v.h) / ((n.h)
    (n.v)), the estimator of the reflected integral for that sampling."""
    a = ROUGHNESS**2
    u1, u2 = rng.random(samples), rng.random(samples)
    cos_t = 1.0 / np.sqrt(1.0 + a * a * u1 / (1.0 - u1))
    sin_t = np.sqrt(1.0 - cos_t**2)
    phi = 2.0 * np.pi * u2
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    tx = np.cross(helper, n)
    tx /= np.linalg.norm(tx)
    ty = np.cross(n, tx)
    h = (
        (sin_t * np.cos(phi))[:, None] * tx
        + (sin_t * np.sin(phi))[:, None] * ty
        + cos_t[:, None] * n
    )
    vh = h @ v
    ray = 2.0 * vh[:, None] * h - v
    nl, nv, nh = ray @ n, max(float(n @ v), 1e-4), h @ n

    def lam(c):
        c2 = np.maximum(c * c, 1e-12)
        return (np.sqrt(1.0 + a * a * (1.0 - c2) / c2) - 1.0) / 2.0

    g2 = 1.0 / (1.0 + lam(nv) + lam(np.maximum(nl, 1e-6)))
    w = np.where(nl > 0.0, g2 * np.abs(vh) / np.maximum(nh * nv, 1e-9), 0.0)
    # the other plane: the wall x = 0 from the floor, the floor y = 0 from
    # the wall
    axis = 0 if n[1] > 0.5 else 1
    toward = ray[:, axis] < 0.0
    t = np.where(toward, -p[axis] / np.where(toward, ray[:, axis], -1.0), np.inf)
    along = p[1 - axis] + t * ray[:, 1 - axis]
    hit = (t <= radius) & (along >= 0.0)
    return float((w * ~hit).sum() / max(w.sum(), 1e-12))


def test_bent_normals_aim_the_specular_occlusion(gpu, white):
    from ember.ao import Gtao

    spec, eye = _camera()
    env = Environment(white, background=(0.0, 0.0, 0.0), size=32)
    radius = 0.5

    def render(ao):
        v = View(
            environment=env,
            shadows=None,
            default_lights=False,
            aovs=("hdr", "ao", "normal", "depth"),
            ao=ao,
        )
        return Renderer(W, H, v).render(_metal_corner(), spec)

    plain = render(None)
    cones = render(Gtao(radius=radius, bent_normals=True))
    ao_only = render(Gtao(radius=radius))
    n = plain.normal
    lit = np.linalg.norm(n, axis=-1) > 0.5
    corner = lit & (ao_only.ao < 0.9)
    # world positions of the pixels from the linear depth
    cam = np.linalg.inv(spec.view)
    f = math.tan(spec.camera.yfov / 2)
    xs = ((np.arange(W) + 0.5) / W * 2 - 1) * f * W / H
    ys = (1 - (np.arange(H) + 0.5) / H * 2) * f
    x, y = np.meshgrid(xs, ys)
    z = np.where(np.isfinite(plain.depth), plain.depth, 0.0)
    world = np.stack([x * z, y * z, -z, np.ones_like(z)], -1) @ cam.T
    views = _view_dirs(spec, eye)
    rng = np.random.default_rng(1)
    want = np.array(
        [
            _lobe_visibility(
                world[j, i, :3],
                n[j, i] / np.linalg.norm(n[j, i]),
                views[j, i],
                rng,
                radius,
            )
            for j, i in zip(*np.nonzero(corner), strict=True)
        ]
    )

    def kept(frame, mask):
        return frame.hdr[..., 1][mask] / np.maximum(plain.hdr[..., 1][mask], 1e-6)

    err_cones = np.abs(kept(cones, corner) - want).mean()
    err_ao = np.abs(kept(ao_only, corner) - want).mean()
    print(
        f"metal corner, {corner.sum()} pixels: lobe visibility {want.mean():.3f}; "
        f"kept with bent normals {kept(cones, corner).mean():.3f} (error "
        f"{err_cones:.4f}), from the AO alone {kept(ao_only, corner).mean():.3f} "
        f"(error {err_ao:.4f})"
    )
    # The reflections near the wall run into it, which the AO alone (and N.V)
    # cannot tell: measured errors 0.268 with the bent normal's cones against
    # 0.382 from the AO alone (Lagarde), reference 0.362, kept 0.611 and 0.744.
    assert err_cones < 0.8 * err_ao
    assert kept(cones, corner).mean() < kept(ao_only, corner).mean() - 0.08
    # open surfaces keep every bit of their specular light at every angle
    open_ = lit & (ao_only.ao > 0.999)
    np.testing.assert_allclose(kept(cones, open_), 1.0, atol=2e-3)


def test_bent_normals_shade_alike_in_every_path_and_at_half_resolution(gpu, white):
    from ember.ao import Gtao
    from ember.view import PATHS

    spec, _ = _camera()
    env = Environment(white, background=(0.0, 0.0, 0.0), size=32)
    out = {}
    for path in PATHS:
        for res in ("full", "half"):
            v = View(
                path=path,
                environment=env,
                shadows=None,
                default_lights=False,
                aovs=("hdr",),
                ao=Gtao(radius=0.5, bent_normals=True, resolution=res),
            )
            out[path, res] = Renderer(W, H, v).render(_metal_corner(), spec).hdr
    for (path, res), hdr in out.items():
        assert np.isfinite(hdr).all(), (path, res)
        ref = out[PATHS[0], res]
        # the same depth, normals and AO buffer in every path
        diff = float(np.abs(hdr - ref).max())
        assert diff < 5e-3, (path, res, diff)
    # half resolution upsamples the bent normal with the AO: near the full one
    gap = float(np.abs(out[PATHS[0], "half"] - out[PATHS[0], "full"]).mean())
    print(f"bent normals, half against full resolution: mean difference {gap:.4f}")
    assert gap < 0.02
