"""GTAO: the per-slice closed forms against numeric integration, the
multi-bounce fit, and renders against the exact visibility of a 90-degree
corner, an open plane, the sky, half resolution, every path, bent normals and
a flat resident set."""

from __future__ import annotations

import gc
import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from ember.ao import Gtao
from ember.ao import gtao as g
from ember.errors import InputError
from ember.frame import Effect
from ember.frame.builder import add_readback
from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene import shapes
from ember.scene.model import Camera, Mesh, Node, Scene
from ember.view import PATHS, View

W, H = 160, 90
RADIUS = 0.5
#: The wall's plane, z = WALL_Z, facing +Z; the floor is y = 0.
WALL_Z = -1.0

# -- closed forms -----------------------------------------------------------------


def _quad(fn, a, b, n=20001):
    """Composite Simpson's rule of ``fn`` over [a, b] (arrays broadcast)."""
    t = np.linspace(0.0, 1.0, n)
    w = np.ones(n)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    x = a[..., None] + (b - a)[..., None] * t
    return (fn(x) * w).sum(-1) * (b - a) / (3.0 * (n - 1))


def _random_slices(count=200, seed=3):
    rng = np.random.default_rng(seed)
    gamma = rng.uniform(-np.pi / 2, np.pi / 2, count)
    h_pos = rng.uniform(0.0, 1.0, count) * (gamma + np.pi / 2)
    h_neg = rng.uniform(0.0, 1.0, count) * (gamma - np.pi / 2)
    return h_neg, h_pos, gamma


def test_slice_integral_matches_numeric_integration():
    h_neg, h_pos, gamma = _random_slices()
    exact = _quad(
        lambda t: np.cos(t - gamma[:, None]) * np.abs(np.sin(t)), h_neg, h_pos
    )
    got = g.slice_visibility(h_neg, h_pos, gamma)
    # Simpson's error at 20,001 nodes is ~1e-15 here; the |sin| kink at 0
    # costs ~1e-9
    np.testing.assert_allclose(got, exact, atol=1e-8)


def test_bent_direction_matches_numeric_integration():
    h_neg, h_pos, gamma = _random_slices(seed=5)

    def weighted(fn):
        return _quad(
            lambda t: np.cos(t - gamma[:, None]) * np.abs(np.sin(t)) * fn(t),
            h_neg,
            h_pos,
        )

    got = g.slice_bent(h_neg, h_pos, gamma)
    np.testing.assert_allclose(got[:, 0], weighted(np.cos), atol=1e-8)
    np.testing.assert_allclose(got[:, 1], weighted(np.sin), atol=1e-8)


def test_flat_plane_slice_is_open():
    gamma = np.linspace(-np.pi / 2, np.pi / 2, 41)
    vis = g.slice_visibility(gamma - np.pi / 2, gamma + np.pi / 2, gamma)
    np.testing.assert_allclose(vis, g.open_slice(gamma), rtol=1e-13)
    # facing the viewer the slice integral itself is 1
    assert g.slice_visibility(-np.pi / 2, np.pi / 2, 0.0) == pytest.approx(
        1.0, abs=1e-15
    )
    # and the ratio the shader takes is exactly 1 at any normal angle
    np.testing.assert_allclose(vis / g.open_slice(gamma), 1.0, rtol=1e-13)


def test_symmetric_horizons_give_sin_squared():
    # gamma = 0, horizons at -h and h: 2 * (1 - cos 2h) / 4 = sin^2 h
    h = np.linspace(0.0, np.pi / 2, 19)
    np.testing.assert_allclose(
        g.slice_visibility(-h, h, 0.0), np.sin(h) ** 2, atol=1e-14
    )
    assert g.slice_visibility(-np.pi / 4, np.pi / 4, 0.0) == pytest.approx(0.5)
    assert g.slice_visibility(-np.pi / 3, np.pi / 3, 0.0) == pytest.approx(0.75)


def _slices_for(normal, view, count):
    """Slices uniform in angle about ``view``: per slice the projected
    normal's length and angle ``gamma``, the slice direction ``d`` and the
    axis, as the shader computes them."""
    v = view / np.linalg.norm(view)
    e1 = np.cross(v, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(v, e1)
    psi = (np.arange(count) + 0.5) * np.pi / count
    d = np.cos(psi)[:, None] * e1 + np.sin(psi)[:, None] * e2
    axis = np.cross(d, v)
    np_ = normal - axis * (axis @ normal)[:, None]
    length = np.linalg.norm(np_, axis=1)
    cos_g = np.clip((np_ @ v) / length, 0.0, 1.0)
    gamma = np.sign(np.einsum("ij,ij->i", np_, d)) * np.arccos(cos_g)
    return length, gamma, d, v


def test_slices_of_an_open_hemisphere_integrate_to_one():
    # The projected normal's length weights the slices: with it, the mean of
    # |n_p| (cos gamma + gamma sin gamma) over the angle about V is exactly
    # the hemisphere's cosine integral / pi = 1; without it, not.
    normal = np.array([0.3, 0.8, 0.52])
    normal /= np.linalg.norm(normal)
    length, gamma, _, _ = _slices_for(normal, np.array([0.1, 0.4, 1.0]), 4096)
    assert np.mean(length * g.open_slice(gamma)) == pytest.approx(1.0, abs=1e-6)
    assert abs(np.mean(g.open_slice(gamma)) - 1.0) > 0.01


def corner_visibility(distance, radius):
    """The exact cosine-weighted visibility within ``radius`` at a point on a
    plane ``distance`` from a perpendicular infinite plane (a 90-degree
    corner): with the wall's normal as the polar axis, the rays with
    z < -c (c = distance / radius) hit it within the radius, and
    (1 / pi) * integral over z in [-1, -c] of 2 sqrt(1 - z^2) dz leaves
    1/2 + (c sqrt(1 - c^2) + asin c) / pi open."""
    c = np.clip(np.asarray(distance, np.float64) / radius, 0.0, 1.0)
    return 0.5 + (c * np.sqrt(1.0 - c * c) + np.arcsin(c)) / np.pi


def test_corner_closed_form_against_brute_force():
    # cosine-distributed directions about +Y against the wall at z = -d
    rng = np.random.default_rng(1)
    u1, u2 = rng.random(400_000), rng.random(400_000)
    r, phi = np.sqrt(u1), 2 * np.pi * u2
    z = r * np.sin(phi)
    for d in (0.0, 0.1, 0.25, 0.4, 0.6):
        open_ = np.mean(~((z < 0) & (d / np.maximum(-z, 1e-12) < RADIUS)))
        # 400,000 samples: standard error < 0.0008
        assert corner_visibility(d, RADIUS) == pytest.approx(open_, abs=0.003)


def test_gtao_slices_with_exact_horizons_give_the_corner_value():
    # The shader's decomposition with horizons found exactly (the highest
    # wall point within the radius in each slice, the floor below) gives the
    # corner's closed form: what is left of the error is in the sampling.
    view = np.array([0.0, 0.8, 0.6])  # toward a camera up and in front
    n = np.array([0.0, 1.0, 0.0])
    for dist in (0.1, 0.25, 0.4):
        length, gamma, d, v = _slices_for(n, view, 512)
        total = 0.0
        for side in (1.0, -1.0):
            # direction w(t) = cos t v + side sin t d; the horizon is the
            # largest-elevation direction that reaches the wall within R
            t = np.linspace(0.0, np.pi, 2001)[None, :]
            w = np.cos(t)[..., None] * v + side * np.sin(t)[..., None] * d[:, None, :]
            above = w @ n > 0
            hits = (w[..., 2] < 0) & (dist / np.maximum(-w[..., 2], 1e-12) < RADIUS)
            # the horizon: the first direction from V that is blocked
            blocked = hits | ~above
            h = t[0, np.argmax(blocked, axis=1)]
            total = total + (g._arc(h, side * gamma))
        vis = np.sum(length * total) / np.sum(length * g.open_slice(gamma))
        # 2,001 steps in angle: < 0.001 from the horizon's discretization
        assert vis == pytest.approx(corner_visibility(dist, RADIUS), abs=0.002)


def test_multi_bounce_fit():
    v = np.linspace(0.0, 1.0, 101)
    # at albedo 0 the cubic stays below v (it is 0.9996 at v = 1): V' = V
    np.testing.assert_array_equal(g.multi_bounce(v, 0.0), v)
    # at albedo 1 occlusion is lighter, and an open hemisphere stays open
    lit = g.multi_bounce(v, 1.0)
    assert np.all(lit[1:-1] > v[1:-1] + 1e-3)
    assert g.multi_bounce(0.5, 1.0) == pytest.approx(0.8979, abs=1e-3)
    assert g.multi_bounce(1.0, 1.0) == pytest.approx(1.0, abs=1e-3)
    # brighter with the albedo, everywhere
    mid = g.multi_bounce(v, 0.5)
    assert np.all(mid >= g.multi_bounce(v, 0.0)) and np.all(mid <= lit)


def test_thickness_pull_does_not_depend_on_the_step_count():
    for steps in (1, 4, 16):
        p = g.pull_per_step(0.5, steps)
        assert 1.0 - (1.0 - p) ** steps == pytest.approx(0.5)
    assert g.pull_per_step(0.0, 8) == 0.0
    assert g.pull_per_step(1.0, 8) == 1.0


@pytest.mark.parametrize(
    "fields",
    [
        {"thickness": 1.5},
        {"slices": 0},
        {"steps": 65},
        {"radius": 0.0},
        {"thickness": "a"},
        {"bent_normals": "yes"},
        {"multi_bounce": 1},
    ],
)
def test_bad_settings_are_input_errors(fields):
    with pytest.raises(InputError, match="Gtao"):
        Gtao(**fields)


# -- renders ----------------------------------------------------------------------


def _corner_scene(wall: bool = True) -> Scene:
    s = Scene(name="corner", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    s.add(Node(name="floor", mesh=Mesh([shapes.plane((40.0, 40.0))])))
    if wall:
        q = math.sin(math.pi / 4)
        s.add(
            Node(
                name="wall",
                mesh=Mesh([shapes.plane((40.0, 40.0))]),
                rotation=(q, 0.0, 0.0, q),  # +Y turned to +Z
                translation=(0.0, 0.0, WALL_Z),
            )
        )
    return s


EYE = (0.0, 1.3, 1.2)
TARGET = (0.0, 0.15, WALL_Z)
YFOV = 0.9
CAMERA = CameraSpec(look_at(EYE, TARGET), Camera(yfov=YFOV, znear=0.05), "test")


def _render(
    settings, scene=None, path="forward", aovs=("ao", "depth", "normal"), camera=CAMERA
):
    r = Renderer(W, H, View(path=path, ao=settings, aovs=aovs))
    return r.render(_corner_scene() if scene is None else scene, camera)


def _world_positions(depth):
    """Pixel centres' world positions from the linear view depth (the
    camera's position under the sky)."""
    depth = np.where(np.isfinite(depth), depth, 0.0)
    j, i = np.mgrid[0:H, 0:W] + 0.5
    t = math.tan(YFOV / 2)
    x = (2 * i / W - 1) * t * W / H
    y = (1 - 2 * j / H) * t
    view = np.stack([x * depth, y * depth, -depth, np.ones_like(depth)], -1)
    inv = np.linalg.inv(CAMERA.view)
    return (view @ inv.T)[..., :3]


def _corner_errors(frame):
    """AO minus the corner's closed form on floor and wall pixels within 1.4
    radii of the other plane, in the middle half of the columns (toward the
    sides the occluding plane leaves the screen)."""
    p = _world_positions(frame.depth.astype(np.float64))
    floor = frame.normal[..., 1] > 0.99
    wall = frame.normal[..., 2] > 0.99
    dist = np.where(floor, p[..., 2] - WALL_Z, p[..., 1])
    mask = (floor | wall) & (dist < 1.4 * RADIUS) & (dist > 0.02)
    mask[:, : W // 4] = mask[:, 3 * W // 4 :] = False
    assert mask.sum() > 1500
    return frame.ao[mask] - corner_visibility(dist[mask], RADIUS)


def test_corner_matches_the_closed_form(gpu):
    err = _corner_errors(_render(Gtao(radius=RADIUS)))
    mae, bias = np.abs(err).mean(), err.mean()
    print(f"corner: MAE {mae:.4f}, bias {bias:+.4f}, max {np.abs(err).max():.3f}")
    # Measured MAE 0.0146, bias +0.0143 (4 slices of 8 steps, blurred; the
    # horizon falls short of the radius between samples, which crowd toward
    # the centre: evenly spaced ones measured 0.0102): bounds with ~25 %
    # margin for other drivers' noise.
    assert mae < 0.018
    assert abs(bias) < 0.018


def test_occluders_beyond_the_radius_do_not_occlude(gpu):
    # A panel 3 radii in front of a wall, seen from the front: on screen it
    # lies within the radius of the wall pixels around it, but in 3-D every
    # point of it is farther than the radius from the wall, so the wall is
    # open everywhere (a halo around the panel would be occlusion from
    # beyond the radius).
    s = Scene(name="halo", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    q = math.sin(math.pi / 4)
    s.add(
        Node(
            name="wall",
            mesh=Mesh([shapes.plane((40.0, 40.0))]),
            rotation=(q, 0.0, 0.0, q),
            translation=(0.0, 0.0, WALL_Z),
        )
    )
    s.add(
        Node(
            name="panel",
            mesh=Mesh([shapes.box((0.8, 0.8, 0.05))]),
            translation=(0.0, 0.0, WALL_Z + 3 * RADIUS),
        )
    )
    cam = CameraSpec(
        look_at((0.3, 0.2, WALL_Z + 4.0), (0.0, 0.0, WALL_Z)),
        Camera(yfov=YFOV, znear=0.05),
        "t",
    )
    frame = _render(Gtao(radius=RADIUS, denoise=False), scene=s, camera=cam)
    wall = (frame.normal[..., 2] > 0.99) & (frame.depth > 3.0)
    panel = np.isfinite(frame.depth) & (frame.depth < 3.0)
    assert wall.mean() > 0.5 and panel.mean() > 0.02
    print(f"wall around a panel 3 radii in front: min AO {frame.ao[wall].min():.4f}")
    # measured 0.9995; without the 3-D cutoff the panel darkens the wall
    # around it to 0.52, and depths interpolated across its silhouette
    # (points in the gap, within the radius of the wall) did to 0.69
    assert frame.ao[wall].min() > 0.995


def test_half_resolution_matches_the_closed_form(gpu):
    frame = _render(Gtao(radius=RADIUS, resolution="half"))
    assert frame.ao.shape == (H, W)
    err = _corner_errors(frame)
    print(f"corner, half resolution: MAE {np.abs(err).mean():.4f}")
    # measured 0.0105; ~50 % margin as above
    assert np.abs(err).mean() < 0.016


def test_open_plane_and_sky_read_one(gpu):
    # looking almost level, so that the sky shows above the floor's far edge
    level = CameraSpec(
        look_at(EYE, (0.0, 0.8, -3.0)), Camera(yfov=YFOV, znear=0.05), "t"
    )
    frame = _render(
        Gtao(radius=RADIUS, denoise=False),
        scene=_corner_scene(wall=False),
        camera=level,
    )
    floor = np.isfinite(frame.depth)
    assert 0.3 < floor.mean() < 0.95  # both ground and sky in view
    assert np.isfinite(frame.ao).all()
    np.testing.assert_array_equal(frame.ao[~floor], 1.0)
    # measured minimum 0.9995, one half-float step below 1; samples left
    # half a pixel off the slice (not slid back) gave 0.82
    assert frame.ao[floor].min() > 0.998


def _pole_scene() -> Scene:
    s = _corner_scene(wall=False)
    s.add(
        Node(
            name="pole",
            mesh=Mesh([shapes.box((0.03, 1.0, 0.03))]),
            translation=(0.0, 0.5, WALL_Z),
        )
    )
    return s


def test_thickness_lets_light_past_a_thin_pole_but_not_a_wall(gpu):
    # Behind a 3 cm pole the depth buffer holds the floor again: with the
    # heuristic the horizon gives back what the pole raised, where a depth
    # buffer taken as infinitely thick would hide the floor behind it as if
    # the pole were a wall. A corner's horizons rise steadily, so there
    # thickness changes next to nothing.
    thin = _render(Gtao(radius=RADIUS, thickness=1.0), scene=_pole_scene())
    thick = _render(Gtao(radius=RADIUS, thickness=0.0), scene=_pole_scene())
    p = _world_positions(thin.depth.astype(np.float64))
    floor = thin.normal[..., 1] > 0.99
    r = np.hypot(p[..., 0], p[..., 2] - WALL_Z)
    near = floor & (r > 0.05) & (r < 0.3)
    gain = (thin.ao[near] - thick.ao[near]).mean()
    print(f"pole: AO {thick.ao[near].mean():.3f} -> {thin.ao[near].mean():.3f}")
    # measured +0.057 (0.864 -> 0.921)
    assert gain > 0.04
    a = _corner_errors(_render(Gtao(radius=RADIUS, thickness=1.0)))
    b = _corner_errors(_render(Gtao(radius=RADIUS, thickness=0.0)))
    print(f"corner MAE: thickness 1 {np.abs(a).mean():.4f}, 0 {np.abs(b).mean():.4f}")
    # measured 0.0146 and 0.0146 (samples on the wall could dip below the
    # running horizon, so they need not be identical)
    assert abs(np.abs(a).mean() - np.abs(b).mean()) < 0.002


def test_every_path_gives_the_same_ao(gpu):
    ref = _render(Gtao(radius=RADIUS), path=PATHS[0], aovs=("ao",)).ao
    assert np.isfinite(ref).all() and ref.min() < 0.7
    for path in PATHS[1:]:
        ao = _render(Gtao(radius=RADIUS), path=path, aovs=("ao",)).ao
        # the same depth and normals in every path: measured 0.001 at most
        # (one half-float step below 1)
        diff = np.abs(ao - ref).max()
        assert diff < 2e-3, f"{path}: AO differs by {diff}"


@dataclass(frozen=True)
class _BentProbe(Effect):
    """Runs the GTAO pass with bent normals and reads both targets back."""

    before: ClassVar[str | None] = "tonemap"
    after: ClassVar[str | None] = None
    name: ClassVar[str] = "gtao_probe"
    #: Whether the bent normals are read back (else only the AO).
    read_bent: ClassVar[bool] = True

    def add(self, f, color):
        r = f.resources
        out = g.add_gtao(
            f,
            Gtao(radius=RADIUS, bent_normals=True),
            r.depth,
            r.normals,
            name="probe_gtao",
        )
        if self.read_bent:
            add_readback(f, out.bent_normals, "probe_bent")
        add_readback(f, out.ao, "probe_ao")
        return color


def test_bent_normals_are_unit_and_tilt_away_from_the_wall(gpu):
    r = Renderer(
        W,
        H,
        View(ao=Gtao(radius=RADIUS), aovs=("depth", "normal"), passes=[_BentProbe()]),
    )
    frame = r.render(_corner_scene(), CAMERA)
    names = [p["name"] for p in frame.passes]
    assert "probe_gtao" in names
    bent = r.services.read("probe_bent").astype(np.float64)
    ao = r.services.read("probe_ao").astype(np.float64).reshape(H, W)
    assert bent.shape == (H, W, 4)
    np.testing.assert_allclose(bent[..., 0], ao, atol=1e-3)  # r: the visibility
    bent = bent[..., 1:]  # gba: the bent normal
    p = _world_positions(frame.depth.astype(np.float64))
    floor = frame.normal[..., 1] > 0.99
    drawn = np.isfinite(frame.depth)
    length = np.linalg.norm(bent, axis=-1)
    # unit to half-float precision where drawn, zero under the sky
    np.testing.assert_allclose(length[drawn], 1.0, atol=2e-3)
    np.testing.assert_array_equal(bent[~drawn], 0.0)
    d = p[..., 2] - WALL_Z
    near = floor & (d < 0.15)
    open_ = floor & (d > 1.5 * RADIUS)
    tilt_near = bent[near, 2].mean()
    tilt_open = np.abs(bent[open_, 2]).mean()
    print(f"bent normal z: near the wall {tilt_near:.3f}, open floor {tilt_open:.3f}")
    # Near the corner the cosine-weighted mean open direction leans away
    # from the wall (+Z): at d = 0 exactly it is (0, 2/3, 4 / (3 pi))
    # normalized, z = 0.54; measured mean 0.422 over d < 0.15 (less tilt
    # farther out). Open floor: measured 0.000.
    assert tilt_near > 0.35
    assert tilt_open < 0.02
    assert np.all(bent[near, 1] > 0.8)


@dataclass(frozen=True)
class _AoOnlyProbe(_BentProbe):
    """The GTAO pass asked for bent normals, with only its AO read."""

    name: ClassVar[str] = "gtao_ao_probe"
    read_bent: ClassVar[bool] = False


def test_bent_normal_target_is_dropped_without_a_reader(gpu):
    view = View(ao=Gtao(radius=RADIUS), aovs=("ao",), passes=[_AoOnlyProbe()])
    frame = Renderer(W, H, view).render(_corner_scene(), CAMERA)
    assert np.isfinite(frame.ao).all()
    assert frame.graph["outputs_culled"] >= 1


def test_resident_memory_stays_flat(gpu):
    from ember.bench.soak import resident_bytes

    try:
        resident_bytes()
    except InputError as exc:
        pytest.skip(str(exc))
    gc.collect()
    r = Renderer(64, 36, View(ao=Gtao(radius=RADIUS), aovs=(), gpu_timing=False))
    scene = _corner_scene()
    for _ in range(10):
        r.render(scene, CAMERA)
    rss = []
    for _ in range(40):
        r.render(scene, CAMERA)
        rss.append(resident_bytes())
    grown = (min(rss[-10:]) - min(rss[:10])) / 2**20
    print(f"resident set grew {grown:.2f} MiB over 30 frames")
    # a shader copy per bind would grow it by hundreds of KiB a frame
    # (> 6 MiB here); measured 0.01
    assert grown < 3.0


def test_shared_corner_from_above(gpu):
    # The corner every method is checked on (tests/ao/scenes.py), seen
    # straight down: the slices' view vector is the floor's normal.
    from .scenes import corner_ao, corner_scene, floor_x, top_camera

    spec = top_camera()
    v = View(aovs=("ao",), ao=Gtao(radius=RADIUS), shadows=None)
    f = Renderer(96, 64, v).render(corner_scene(), spec)
    x = floor_x(96, 64, spec)
    floor = x > 0.02
    err = f.ao[floor] - corner_ao(x[floor], RADIUS)
    print(f"corner from above: MAE {np.abs(err).mean():.4f}, bias {err.mean():+.4f}")
    # measured MAE 0.0103, bias +0.0096; ~50 % margin as above
    assert np.abs(err).mean() < 0.015
    assert f.ao[floor & (x > 0.55)].min() >= 0.999


def test_a_thin_bar_far_in_front_of_a_grazing_floor_does_not_darken_it(gpu):
    # A bar 2 cm thick floats 2 m in front of a floor seen at a grazing angle.
    # On screen, floor pixels next to its silhouette have the bar among their
    # four nearest depths; a sample interpolated between the two hangs in the
    # gap, within the radius of the floor and above it. The floor there is
    # open: every point of the bar is metres away.
    s = _corner_scene(wall=False)
    s.add(
        Node(
            name="bar",
            mesh=Mesh([shapes.box((6.0, 0.02, 0.02))]),
            translation=(0.0, 0.22, -1.0),
        )
    )
    cam = CameraSpec(
        look_at((0.0, 0.35, 1.0), (0.0, 0.0, -6.0)), Camera(yfov=0.7, znear=0.05), "low"
    )
    f = _render(Gtao(radius=RADIUS), scene=s, camera=cam)
    bare = _render(Gtao(radius=RADIUS), scene=_corner_scene(wall=False), camera=cam)
    depth = np.where(np.isfinite(f.depth), f.depth, 1e9)  # the sky far away
    bar = np.abs(depth - np.where(np.isfinite(bare.depth), bare.depth, 1e9)) > 0.1
    assert 40 < bar.sum() < 2000, bar.sum()
    near_bar = np.zeros_like(bar)
    for dy in range(-2, 3):
        near_bar |= np.roll(bar, dy, axis=0)
    floor = (f.normal[..., 1] > 0.99) & (depth > 4.0) & near_bar & ~bar
    assert floor.sum() > 50, floor.sum()
    ao = f.ao[floor]
    print(f"floor by the bar: AO mean {ao.mean():.3f}, min {ao.min():.3f}")
    # measured mean 1.000, min 1.000 (testing the step to the nearest texel
    # against its tangent plane instead gave mean 0.928, min 0.590)
    assert ao.mean() > 0.99
    assert ao.min() > 0.95


def test_temporal_accumulation_averages_the_turning_slices(gpu):
    # The slices turn every frame; averaged over frames the corner comes out
    # as many slices would: much closer to the closed form than one frame.
    one = _corner_errors(_render(Gtao(radius=RADIUS, slices=1, denoise=False)))
    r = Renderer(
        W,
        H,
        View(
            ao=Gtao(radius=RADIUS, slices=1, denoise=False, temporal=True),
            aovs=("ao", "depth", "normal"),
        ),
    )
    scene = _corner_scene()
    frame = None
    for _ in range(16):
        frame = r.render(scene, CAMERA)
    many = _corner_errors(frame)
    print(
        f"corner MAE, one slice: one frame {np.abs(one).mean():.4f}, "
        f"16 accumulated {np.abs(many).mean():.4f}"
    )
    # measured 0.0773 -> 0.0258 (unblurred: what remains is 16 slices' noise)
    assert np.abs(many).mean() < 0.5 * np.abs(one).mean()
    assert np.abs(many).mean() < 0.03


def test_temporal_history_restarts_when_an_object_moves(gpu):
    # The wall is taken away after the history has settled: the next frame
    # shows the open floor, not the corner's occlusion carried over.
    view = View(ao=Gtao(radius=RADIUS, temporal=True), aovs=("ao", "depth", "normal"))
    r = Renderer(W, H, view)
    scene = _corner_scene()
    for _ in range(8):
        r.render(scene, CAMERA)
    wall = next(n for n in scene.nodes if n.name == "wall")
    wall.translation = (0.0, 0.0, WALL_Z - 10.0)
    frame = r.render(scene, CAMERA)
    floor = frame.normal[..., 1] > 0.99
    p = _world_positions(frame.depth.astype(np.float64))
    near = floor & (p[..., 2] - WALL_Z < 0.2) & (p[..., 2] > WALL_Z)
    assert near.sum() > 50
    print(f"floor by the former wall: AO {frame.ao[near].mean():.3f}")
    # measured 1.000; carried over, the history would hold about 0.75 there
    assert frame.ao[near].mean() > 0.99


def test_temporal_and_bent_normals_are_refused_together():
    with pytest.raises(InputError, match=r"temporal .* bent_normals"):
        Gtao(temporal=True, bent_normals=True)
    with pytest.raises(InputError, match=r"Gtao\.temporal must be true or false"):
        Gtao(temporal="yes")
