"""Ray-traced AO (ember.ao.rtao): the GPU traversal against a brute-force
ray/triangle test, the AO of an open plane and of a 90-degree corner against
their closed forms, temporal accumulation, rebuilds, the storage-size
refusal, and agreement between the paths."""

from __future__ import annotations

import numpy as np
import pytest

from ember.ao import Rtao
from ember.ao.bvh import build_bvh, refit
from ember.ao import rtao
from ember.ao.history import ACCUMULATE_FRAMES
from ember.ao.rtao import BvhBuffers, trace_rays
from ember.errors import InputError
from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene import shapes
from ember.scene.model import Camera, Mesh, Node, Scene
from ember.view import PATHS, View

W, H = 160, 90
YFOV = 1.0
#: A quarter turn about +X: the XZ plane (facing +Y) becomes the XY plane
#: facing +Z.
WALL_TURN = (np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5))
RADIUS = 0.5


def brute_force(o, d, tmax, tris, eps):
    """Moller-Trumbore in float64 for every ray against every triangle:
    ``(sure, maybe)`` hits, where ``maybe`` widens the triangle and the
    distance range by ``eps`` and ``sure`` narrows them; rays where the two
    differ graze an edge or end on a triangle."""
    v0, v1, v2 = tris[:, 0], tris[:, 1], tris[:, 2]
    e1, e2 = v1 - v0, v2 - v0
    p = np.cross(d[:, None], e2[None])
    det = np.einsum("tk,rtk->rt", e1, p)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = o[:, None] - v0[None]
    u = np.einsum("rtk,rtk->rt", s, p) * inv
    q = np.cross(s, e1[None])
    v = np.einsum("rk,rtk->rt", d, q) * inv
    t = np.einsum("tk,rtk->rt", e2, q) * inv
    tm = tmax[:, None]

    def hit(m):
        return (
            ok & (u >= -m) & (v >= -m) & (u + v <= 1 + m) & (t > -m) & (t < tm + m * tm)
        ).any(axis=1)

    return hit(-eps), hit(eps)


def test_gpu_traversal_agrees_with_brute_force(gpu):
    rng = np.random.default_rng(11)
    n_tris = 400
    centres = rng.random((n_tris, 1, 3)) * 4.0
    tris = centres + rng.normal(size=(n_tris, 3, 3)) * 0.3
    bvh = build_bvh(tris)
    buffers = BvhBuffers(gpu.device, bvh)
    n = 4000
    o = rng.random((n, 3)) * 4.0
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # axis-aligned directions: a zero component in the slab test
    d[:200] = np.eye(3)[rng.integers(0, 3, 200)] * rng.choice([-1, 1], (200, 1))
    tmax = rng.random(n) * 3.0
    got = trace_rays(gpu.device, buffers, o, d, tmax)
    sure, maybe = brute_force(
        o, d, tmax, bvh.triangles.reshape(-1, 3, 4)[..., :3].astype(np.float64), 1e-4
    )
    clear = sure == maybe
    # grazing ties are rare: measured 3 of these 4000 rays (0.075%)
    assert clear.mean() > 0.99
    np.testing.assert_array_equal(got[clear], sure[clear])
    # both outcomes are well represented
    assert 0.2 < sure[clear].mean() < 0.8
    # the same rays after a third of the triangles moved, the tree refitted
    # in place
    moved = tris.copy()
    moved[: n_tris // 3] += np.array([0.5, -0.3, 0.2])
    fit = refit(bvh, moved)
    buffers.update(gpu.device, fit)
    got = trace_rays(gpu.device, buffers, o, d, tmax)
    tri64 = fit.triangles.reshape(-1, 3, 4)[..., :3].astype(np.float64)
    sure, maybe = brute_force(o, d, tmax, tri64, 1e-4)
    clear = sure == maybe
    assert clear.mean() > 0.99
    np.testing.assert_array_equal(got[clear], sure[clear])
    buffers.destroy()


def top_down(x: float, z: float, height: float) -> CameraSpec:
    """A camera ``height`` above (x, 0, z) looking straight down, -Z up."""
    return CameraSpec(
        look_at((x, height, z), (x, 0.0, z)), Camera(yfov=YFOV, znear=0.05), "top"
    )


def floor_points(cam: CameraSpec, w: int = W, h: int = H) -> np.ndarray:
    """``(h, w, 3)`` where each pixel centre's ray meets the plane y = 0."""
    to_world = np.linalg.inv(cam.view)
    j, i = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    t = np.tan(0.5 * YFOV)
    dv = np.stack(
        [(2 * j / w - 1) * t * w / h, (1 - 2 * i / h) * t, -np.ones_like(j)], -1
    )
    dw = dv @ to_world[:3, :3].T
    eye = to_world[:3, 3]
    s = -eye[1] / dw[..., 1]
    return eye + s[..., None] * dw


def corner_ao(d: np.ndarray, radius: float) -> np.ndarray:
    """Exact AO of a point on a floor at distance ``d`` from an infinite wall
    at right angles to it, with the hard cutoff at ``radius``. A ray along
    unit direction w (w_n toward the wall) meets the wall within the radius
    when w_n > a = d / radius. Cosine-weighted directions project to points
    spread uniformly over the unit disc (Malley's method), so the occluded
    fraction is the disc's segment beyond the chord at a over its area pi."""
    a = np.clip(np.asarray(d, np.float64) / radius, 0.0, 1.0)
    return 1.0 - (np.arccos(a) - a * np.sqrt(1.0 - a * a)) / np.pi


def corner_scene(wall_at: float = 0.0) -> Scene:
    s = Scene(name="corner")
    s.add(Node(name="floor", mesh=Mesh([shapes.plane((8.0, 8.0))])))
    s.add(
        Node(
            name="wall",
            mesh=Mesh([shapes.plane((8.0, 8.0))]),
            rotation=WALL_TURN,
            translation=(0.0, 0.0, wall_at),
        )
    )
    return s


#: The corner's camera: over the floor in front of the wall, the wall's foot
#: across the top of the image.
CORNER_CAM = top_down(0.0, 0.55, 1.6)


def corner_errors(r: Renderer, frames: int, scene=None) -> list[float]:
    """The mean absolute error against :func:`corner_ao` over the floor
    within 1.2 radii of the wall after each of ``frames`` frames."""
    scene = scene or corner_scene()
    p = floor_points(CORNER_CAM, r.width, r.height)
    # floor in front of the wall, away from the image's edges
    mask = (p[..., 2] > 0.01) & (p[..., 2] < 1.2 * RADIUS) & (np.abs(p[..., 0]) < 0.8)
    exact = corner_ao(p[..., 2], RADIUS)
    out = []
    for _ in range(frames):
        fr = r.render(scene, CORNER_CAM)
        assert np.isfinite(fr.ao).all()
        out.append(float(np.abs(fr.ao[mask] - exact[mask]).mean()))
    return out


def test_open_plane_and_sky_read_one(gpu):
    s = Scene(name="plane")
    s.add(Node(name="floor", mesh=Mesh([shapes.plane((20.0, 20.0))])))
    cam = CameraSpec(look_at((0, 1.0, 3.0), (0, 0, -2.0)), Camera(yfov=1.0), "c")
    for res in ("full", "half"):
        r = Renderer(
            W,
            H,
            View(ao=Rtao(radius=2.0, rays=4, resolution=res), aovs=("ao", "depth")),
        )
        fr = r.render(s, cam)
        # the sky (top rows) and the plane, grazing angles included: no ray
        # from an open plane meets anything, not even the plane itself
        assert np.isfinite(fr.depth).any() and not np.isfinite(fr.depth).all()
        assert fr.ao.shape == (H, W)
        assert (fr.ao == 1.0).all(), fr.ao.min()


def test_corner_matches_the_closed_form():
    r = Renderer(
        W, H, View(ao=Rtao(radius=RADIUS, rays=4, denoise=False), aovs=("ao",))
    )
    scene = corner_scene()
    p = floor_points(CORNER_CAM)
    fr = None
    for _ in range(24):
        fr = r.render(scene, CORNER_CAM)
    ao = fr.ao
    # bands across the floor at distances d from the wall: the band mean
    # against the closed form (each band holds 164 pixels of about 31
    # frames' worth of 4 rays: a standard error of about 0.0035)
    for d in (0.05, 0.15, 0.25, 0.35, 0.45, 0.6):
        band = (np.abs(p[..., 2] - d) < 0.02) & (np.abs(p[..., 0]) < 0.8)
        assert band.sum() > 50
        exact = corner_ao(p[..., 2][band], RADIUS).mean()
        got = float(ao[band].mean())
        # measured within 0.0042 of the closed form at each d; 0.015 (about
        # four standard errors) fails a uniform, not cosine-weighted,
        # hemisphere ((1 + d / R) / 2: off by 0.030-0.055 at d = 0.15-0.45)
        # and an infinite radius (0.5 everywhere)
        assert abs(got - exact) < 0.015, (d, got, exact)


def test_accumulation_converges_toward_the_exact_ao():
    r = Renderer(
        W, H, View(ao=Rtao(radius=RADIUS, rays=1, denoise=False), aovs=("ao",))
    )
    err = corner_errors(r, 16)
    # each pixel's history averages 1 ray a frame, and the error of a mean
    # of n samples falls as 1 / sqrt(n): measured 0.233, 0.118, 0.057 at
    # frames 1, 4, 16 (ratios 0.51 and 0.49, against 0.5 in theory); 0.65
    # leaves room for noise and fails a history that does not average
    assert err[3] < 0.65 * err[0], err
    assert err[15] < 0.65 * err[3], err
    assert err[15] < 0.08, err
    # without accumulation the error stays where one frame leaves it
    # (measured 0.233 to 0.234)
    r = Renderer(
        W,
        H,
        View(
            ao=Rtao(radius=RADIUS, rays=1, denoise=False, accumulate=False),
            aovs=("ao",),
        ),
    )
    still = corner_errors(r, 4)
    assert min(still) > 0.8 * err[0], (still, err)


def test_denoised_and_half_resolution_converge():
    for res, bound in (("full", 0.02), ("half", 0.025)):
        r = Renderer(
            W, H, View(ao=Rtao(radius=RADIUS, rays=2, resolution=res), aovs=("ao",))
        )
        err = corner_errors(r, 12)
        # measured 0.021 -> 0.0121 (full) and 0.031 -> 0.0158 (half) over 12
        # frames of 2 rays: the blur narrows as the history grows, so both
        # its noise and its bias at the wall's foot keep falling; the bounds
        # allow about 1.6 times that for noise, and a blur whose noise stays
        # level (sigma over sqrt(n): 0.018 from frame 2 on) fails the ratio
        assert err[-1] < bound, (res, err)
        assert err[-1] < 0.75 * err[0], (res, err)


def test_a_moved_wall_refits_the_bvh():
    r = Renderer(W, H, View(ao=Rtao(radius=RADIUS, rays=2), aovs=("ao",)))
    scene = corner_scene()
    p = floor_points(CORNER_CAM)
    near = (p[..., 2] > 0.02) & (p[..., 2] < 0.2) & (np.abs(p[..., 0]) < 0.5)
    for _ in range(3):
        fr = r.render(scene, CORNER_CAM)
    assert fr.ao[near].mean() < 0.8
    # the wall pulled back 3 m (out of every ray's reach): the floor is open,
    # and no history of the old wall survives
    before = rtao._CACHE[r._scene_gpu]
    before_z = before[1].bvh.triangles[:, 2].copy()
    wall = next(n for n in scene.nodes if n.name == "wall")
    wall.translation = (0.0, 0.0, -3.0)
    fr = r.render(scene, CORNER_CAM)
    assert fr.ao[near].min() == 1.0
    # refitted in place: the same buffers, the wall's triangles moved
    after = rtao._CACHE[r._scene_gpu]
    assert after[1] is before[1] and after[0] != before[0]
    v0z = after[1].bvh.triangles[:, 2]
    assert (v0z == -3.0).sum() == 2 and (before_z == 0.0).sum() == 2


def test_a_bvh_too_large_for_the_device_is_refused(gpu, monkeypatch):
    monkeypatch.setitem(gpu.limits, "max-storage-buffer-binding-size", 128)
    r = Renderer(32, 18, View(ao=Rtao()), ctx=gpu)
    with pytest.raises(InputError) as exc:
        r.render(corner_scene())
    msg = str(exc.value)
    assert "'corner'" in msg and "max-storage-buffer-binding-size 128" in msg
    assert "triangles" in msg and "MiB" in msg


def test_every_path_gives_the_same_ao():
    scene = corner_scene()
    cam = CameraSpec(look_at((1.0, 1.2, 1.6), (0, 0.2, 0)), Camera(yfov=1.0), "c")
    first = None
    for path in PATHS:
        raw = Renderer(
            64,
            36,
            View(
                path=path,
                ao=Rtao(radius=RADIUS, denoise=False, accumulate=False),
                aovs=("ao",),
            ),
        )
        full = Renderer(64, 36, View(path=path, ao=Rtao(radius=RADIUS), aovs=("ao",)))
        a = raw.render(scene, cam).ao
        for _ in range(2):
            b = full.render(scene, cam).ao
        assert np.isfinite(a).all() and np.isfinite(b).all() and b.min() < 0.7
        if first is None:
            first = a, b
            continue
        # The same depth and per-pixel rays; the deferred paths' normals come
        # back from the G-buffer's encoding within 1e-3, which turns a ray
        # grazing the wall now and then: measured 1 of 2304 raw pixels
        # differing (by one ray of two), 0 in the forward family.
        differ = a != first[0]
        assert differ.sum() <= 6, (path, np.argwhere(differ))
        # The accumulated, blurred result spreads such a pixel over its
        # neighbours: measured mean difference 1e-4, at most 0.09.
        d = np.abs(b - first[1])
        assert d.mean() < 1e-3 and d.max() < 0.2, (path, d.mean(), d.max())


def view_points(cam: CameraSpec, depth: np.ndarray) -> np.ndarray:
    """World positions of each pixel from the view depth (along -Z)."""
    h, w = depth.shape
    to_world = np.linalg.inv(cam.view)
    j, i = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    t = np.tan(0.5 * YFOV)
    dv = np.stack(
        [(2 * j / w - 1) * t * w / h, (1 - 2 * i / h) * t, -np.ones_like(j)], -1
    )
    d = np.where(np.isfinite(depth), depth, 1.0)[..., None]
    return (dv * d) @ to_world[:3, :3].T + to_world[:3, 3]


def project(cam: CameraSpec, p: np.ndarray, w: int, h: int):
    """Pixel (row, column) and view depth of world points ``p``."""
    v = p @ cam.view[:3, :3].T + cam.view[:3, 3]
    z = -v[..., 2]
    t = np.tan(0.5 * YFOV)
    x = v[..., 0] / (z * t * w / h)
    y = v[..., 1] / (z * t)
    col = np.floor(np.clip((x + 1) * 0.5 * w, -1, w)).astype(int)
    row = np.floor(np.clip((1 - y) * 0.5 * h, -1, h)).astype(int)
    return row, col, z


def test_history_follows_the_camera_and_restarts_where_disoccluded():
    scene = corner_scene()
    pillar = shapes.box((0.2, 1.0, 0.2))
    scene.add(Node(name="pillar", mesh=Mesh([pillar]), translation=(0.0, 0.5, 0.7)))
    cam_a = CameraSpec(look_at((-0.9, 1.0, 1.8), (0, 0, 0.3)), Camera(yfov=YFOV), "a")
    cam_b = CameraSpec(look_at((0.9, 1.0, 1.8), (0, 0, 0.3)), Camera(yfov=YFOV), "b")
    r = Renderer(
        W, H, View(ao=Rtao(radius=RADIUS, rays=1, denoise=False), aovs=("ao", "depth"))
    )
    for _ in range(8):
        a = r.render(scene, cam_a)
    b = r.render(scene, cam_b)
    p = view_points(cam_b, b.depth)
    row, col, z = project(cam_a, p, W, H)
    seen = np.isfinite(b.depth) & (row >= 0) & (row < H) & (col >= 0) & (col < W)
    depth_a = np.full(b.depth.shape, np.inf, np.float32)
    depth_a[seen] = a.depth[row[seen], col[seen]]
    # hidden in frame a behind something nearer (the pillar), by far more
    # than the 2% the history tolerates
    hidden = seen & (depth_a < 0.8 * z)
    kept = seen & (np.abs(depth_a - z) < 0.005 * z)
    assert hidden.sum() > 100 and kept.sum() > 2000
    fresh = (b.ao == 0.0) | (b.ao == 1.0)
    # one ray a pixel: a restarted history holds exactly 0 or 1, a kept one
    # the mean of 9 frames. Every disoccluded pixel restarts; of the pixels
    # seen in both frames, those in the corner's and pillar's shade average
    # (measured: all 1680 hidden pixels fresh, all 1606 kept shaded ones
    # averaged; reprojecting with this frame's matrix instead keeps 66%)
    shaded = kept & (b.ao < 0.95)
    assert fresh[hidden].all(), (~fresh[hidden]).sum()
    assert shaded.sum() > 300 and (~fresh[shaded]).mean() > 0.9


def test_a_long_history_stays_unbiased():
    # Averaged over the floor, the history after twice its frame cap meets
    # the closed form: the mean error is the history's bias, its noise
    # averaged away over the pixels and frames.
    r = Renderer(
        W, H, View(ao=Rtao(radius=RADIUS, rays=4, denoise=False), aovs=("ao",))
    )
    scene = corner_scene()
    p = floor_points(CORNER_CAM)
    mask = (p[..., 2] > 0.01) & (p[..., 2] < 1.2 * RADIUS) & (np.abs(p[..., 0]) < 0.8)
    exact = corner_ao(p[..., 2], RADIUS)[mask]
    fr = None
    for _ in range(2 * ACCUMULATE_FRAMES):
        fr = r.render(scene, CORNER_CAM)
    bias = float((fr.ao[mask] - exact).mean())
    print(f"bias after {2 * ACCUMULATE_FRAMES} frames: {bias:+.4f}")
    # measured -0.0008 (single frames scatter by about 0.003 about zero); a
    # 16-bit history, whose steps up toward 1 round to nothing, measured
    # -0.0055
    assert abs(bias) < 0.003, bias
