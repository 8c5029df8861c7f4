"""Visibility-bitmask AO against closed forms: the sector weighting in numpy,
an open floor, a floor-wall corner at several distances from the wall, and a
thin plank that light passes under, plus the frame-level checks (sky, half
resolution, every path, steady memory)."""

from __future__ import annotations

import numpy as np
import pytest

from ember.ao import Vbao
from ember.ao.vbao import SECTORS, slice_measure, slice_visibility
from ember.errors import InputError
from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene import shapes
from ember.scene.model import Camera, Mesh, Node, Scene
from ember.view import PATHS, View

W, H = 160, 90
RADIUS = 0.5
#: The wall's face (x = WALL) and the camera looking at the corner.
WALL = 1.0
EYE, TARGET = (-1.2, 1.6, 0.0), (0.8, 0.0, 0.0)
CAMERA = Camera(yfov=0.9, znear=0.05)


# ---------------------------------------------------------------- numpy twin


def _quad(f, a, b, n=20001):
    x = np.linspace(a, b, n)
    return np.trapezoid(f(x), x)


def test_slice_measure_is_the_integral_of_the_cosine_weight():
    for g in (-1.2, -0.4, 0.0, 0.7, 1.5):
        for t in (g - np.pi / 2, -0.3, 0.0, 0.5, g + np.pi / 2):
            exact = _quad(lambda s, g=g: np.cos(s - g) * np.abs(np.sin(s)), 0.0, t)
            assert float(slice_measure(t, g)) == pytest.approx(exact, abs=1e-7)


def test_sectors_of_a_horizon_pair_sum_to_gtao_closed_form():
    # Occluded below the horizons h1 < 0 < h2 (the hemisphere's ends up to
    # them): the open fraction is GTAO's closed form (G(h2) - G(h1)) / W.
    # Each interval end snaps to the nearest sector boundary, half a sector at
    # most, so two ends are within 1 / SECTORS.
    rng = np.random.default_rng(3)
    worst = 0.0
    for _ in range(400):
        g = rng.uniform(-1.4, 1.4)
        lo, hi = g - np.pi / 2, g + np.pi / 2
        h1 = rng.uniform(lo, min(0.0, hi))
        h2 = rng.uniform(max(0.0, lo), hi)
        w = np.cos(g) + g * np.sin(g)
        exact = float(slice_measure(h2, g) - slice_measure(h1, g)) / w
        got = slice_visibility([(lo, h1), (h2, hi)], g)
        worst = max(worst, abs(got - exact))
    assert worst <= 1.0 / SECTORS + 1e-9
    # and the same pair, measured in equal angles instead (sectors as wide
    # as each other in angle, not in cosine-weighted measure), is off by far
    # more than the sector rounding: near the view vector (the pixel's own
    # facing direction, here) sin t weights little solid angle
    g, h1, h2 = 0.0, -0.3, 0.3
    lo, hi = g - np.pi / 2, g + np.pi / 2
    w = np.cos(g) + g * np.sin(g)
    exact = float(slice_measure(h2, g) - slice_measure(h1, g)) / w
    uniform = (h2 - h1) / np.pi
    assert abs(uniform - exact) > 0.1  # 0.191 against 0.087
    assert slice_visibility([(lo, h1), (h2, hi)], g) == pytest.approx(
        exact, abs=1.0 / SECTORS
    )


def test_slices_weighted_by_projected_normal_and_measure_cover_the_hemisphere():
    # (1 / pi) * integral over phi of l(phi) W(g(phi)) = 1 for any normal: the
    # weight the shader averages slices with is the slice's share of the
    # cosine-weighted hemisphere.
    for n in ([0, 0, 1], [0.6, 0, 0.8], [0.3, -0.9, 0.3], [0.99, 0.1, 0.05]):
        n = np.asarray(n, float) / np.linalg.norm(n)
        v = np.array([0.0, 0.0, 1.0])
        phi = np.linspace(0, np.pi, 4001)
        t = np.stack([np.cos(phi), np.sin(phi), 0 * phi], -1)
        axis = np.cross(v, t)
        npj = n - (axis @ n)[:, None] * axis
        length = np.linalg.norm(npj, axis=1)
        g = np.clip(np.arctan2((npj * t).sum(1), npj @ v), -np.pi / 2, np.pi / 2)
        w = np.cos(g) + g * np.sin(g)
        assert np.trapezoid(length * w, phi) / np.pi == pytest.approx(1.0, abs=1e-4)


# ------------------------------------------------------------------- scenes


def _floor_scene(*extra) -> Scene:
    s = Scene(name="ao", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    s.add(Node(name="floor", mesh=Mesh([shapes.plane((8, 8))])))
    for i, prim in enumerate(extra):
        s.add(Node(name=f"part{i}", mesh=Mesh([prim])))
    return s


def _corner_scene() -> Scene:
    # a wall 3 m high (above any ray within the radius) and 8 m wide
    wall = shapes.transformed(shapes.box((1.0, 3.0, 8.0)), (WALL + 0.5, 1.5, 0.0))
    return _floor_scene(wall)


def _render(scene, settings, *, eye=EYE, target=TARGET, path="forward", size=(W, H)):
    spec = CameraSpec(look_at(eye, target), CAMERA, "test")
    view = View(path=path, ao=settings, aovs=("ao", "depth"), shadows=None)
    r = Renderer(*size, view)
    return r.render(scene, spec), spec


def _floor_points(frame, spec, size=(W, H)):
    """World positions of the pixels (from the depth output) and a mask of
    those on the floor."""
    w, h = size
    z = frame.depth
    p = CAMERA.projection(w / h)
    ys, xs = np.mgrid[0:h, 0:w]
    ndc_x = (xs + 0.5) / w * 2 - 1
    ndc_y = 1 - (ys + 0.5) / h * 2
    zz = np.where(np.isfinite(z), z, 0.0)
    view = np.stack([zz * ndc_x / p[0, 0], zz * ndc_y / p[1, 1], -zz, 1 + 0 * zz], -1)
    world = view @ np.linalg.inv(spec.view).T
    floor = np.isfinite(z) & (np.abs(world[..., 1]) < 1e-3)
    return world[..., :3], floor


def corner_ao(d, radius=RADIUS):
    """Cosine-weighted visibility within ``radius`` of a point on a floor at
    distance ``d`` from an infinite wall. Cosine-weighted directions are
    uniform on the unit disc under the normal (Malley's method), and a
    direction with disc coordinate u toward the wall reaches it at distance
    d / u: occluded where u > d / radius, a circular segment of area
    acos(a) - a sqrt(1 - a^2), a = d / radius, of the disc's pi."""
    a = np.clip(np.asarray(d, float) / radius, 0.0, 1.0)
    return 1.0 - (np.arccos(a) - a * np.sqrt(1.0 - a * a)) / np.pi


def test_corner_closed_form_against_a_direct_integral():
    rng = np.random.default_rng(1)
    u = rng.random((2, 400000))
    r, phi = np.sqrt(u[0]), 2 * np.pi * u[1]
    x = r * np.cos(phi)
    for d in (0.1, 0.3):
        # a direction whose disc coordinate toward the wall is x reaches the
        # wall plane at the distance d / x
        with np.errstate(divide="ignore"):
            hit = (x > 0) & (d / x < RADIUS)
        assert 1 - hit.mean() == pytest.approx(float(corner_ao(d)), abs=3e-3)


# --------------------------------------------------------------- renderings


def test_open_floor_reads_one(gpu):
    frame, spec = _render(_floor_scene(), Vbao(radius=RADIUS))
    _, floor = _floor_points(frame, spec)
    assert floor.mean() > 0.5
    # measured exactly 1.0 on every floor pixel (samples in the tangent plane
    # land on the slice's horizon); 1e-3 allows for half-float rounding
    assert frame.ao[floor].min() > 0.999


def _corner_errors(frame, spec, size=(W, H), radius=RADIUS):
    world, floor = _floor_points(frame, spec, size)
    d = WALL - world[..., 0]
    near = floor & (d < radius) & (np.abs(world[..., 2]) < 1.0)
    err = frame.ao[near] - corner_ao(d[near], radius)
    bins = {}
    for lo in np.arange(0.0, radius, 0.1):
        m = (d[near] >= lo) & (d[near] < lo + 0.1)
        bins[round(float(lo), 2)] = float(err[m].mean())
    return float(np.abs(err).mean()), bins, frame.ao[floor & (d > radius + 0.05)]


def test_corner_matches_the_closed_form_with_a_hard_radius(gpu):
    frame, spec = _render(_corner_scene(), Vbao(radius=RADIUS))
    assert np.isfinite(frame.ao).all()
    mae, bins, beyond = _corner_errors(frame, spec)
    # measured MAE 0.0126 and bin means of +0.003 to +0.020 (slightly open:
    # the last sample of a slice falls short of the radius's edge); a method
    # with a smooth falloff instead of the hard cutoff, or without the cosine
    # weighting, is off by 0.05 to 0.15 there
    assert mae < 0.025, bins
    assert max(abs(e) for e in bins.values()) < 0.035, bins
    # beyond the radius the wall hides nothing: measured 0.9995 at the least
    # (the blur reaches a few pixels over the edge); without the cutoff 0.9
    assert beyond.min() > 0.995


def test_half_resolution_matches_full_on_the_corner(gpu):
    frame, spec = _render(_corner_scene(), Vbao(radius=RADIUS, resolution="half"))
    assert frame.ao.shape == (H, W)
    mae, bins, beyond = _corner_errors(frame, spec)
    # measured 0.0215 (full: 0.0126): the half-size buffer and its upsample
    # blur the corner's edge a little more
    assert mae < 0.03, bins
    assert beyond.min() > 0.995  # measured 0.9990


def test_sky_pixels_read_one_and_nothing_is_nan(gpu):
    # a low view over a box on the floor, the floor's far edge and the sky
    box = shapes.transformed(shapes.box((0.6, 0.4, 0.6)), (0.8, 0.2, 0.0))
    frame, _ = _render(_floor_scene(box), Vbao(radius=RADIUS), eye=(-3.0, 0.6, 0.0))
    sky = ~np.isfinite(frame.depth)
    assert sky.mean() > 0.2
    assert np.isfinite(frame.ao).all()
    assert (frame.ao[sky] == 1.0).all()
    # the box's foot is occluded
    assert frame.ao.min() < 0.8


# A plank 2 cm thick, 0.4 m wide, floating 0.25 m above the floor beside the
# floor points; seen from above and in front, so that the depth buffer hides
# the gap under it.
PLANK = (0.25, 0.27, 0.1, 0.5)  # bottom, top, near x, far x


def plank_ao(x0, radius=RADIUS, n=1200):
    """Cosine-weighted visibility within ``radius`` at the floor point
    (x0, 0, 0) under :data:`PLANK` (3 m long in z): directions on a fine grid
    of the unit disc under the normal (uniform there: cosine-weighted), each
    cast against the box by the slab method."""
    bot, top, x_near, x_far = PLANK
    g = (np.arange(n) + 0.5) / n * 2 - 1
    u, v = np.meshgrid(g, g)
    inside = u * u + v * v < 1
    u, v = u[inside], v[inside]
    d = np.stack([u, np.sqrt(1 - u * u - v * v), v], -1)
    lo = np.array([x_near - x0, bot, -1.5])
    hi = np.array([x_far - x0, top, 1.5])
    with np.errstate(divide="ignore", invalid="ignore"):
        t0, t1 = lo / d, hi / d
    t_in = np.nanmax(np.minimum(t0, t1), -1)
    t_out = np.nanmin(np.maximum(t0, t1), -1)
    hit = (t_in <= t_out) & (t_out > 0) & (t_in < radius)
    return 1.0 - float(hit.mean())


def test_light_passes_under_a_thin_plank(gpu):
    bot, top, x_near, x_far = PLANK
    plank = shapes.transformed(
        shapes.box((x_far - x_near, top - bot, 3.0)),
        ((x_near + x_far) / 2, (bot + top) / 2, 0.0),
    )
    scene = _floor_scene(plank)
    eye, target = (-1.0, 1.3, 0.0), (0.0, 0.0, 0.0)
    xs = (-0.1, -0.05, 0.0, 0.05)
    exact = np.array([plank_ao(x) for x in xs])
    got = {}
    for thickness in (0.05, 1000.0):
        frame, spec = _render(
            scene, Vbao(radius=RADIUS, thickness=thickness), eye=eye, target=target
        )
        m = CAMERA.projection(W / H) @ spec.view
        vals = []
        for x in xs:
            c = m @ np.array([x, 0.0, 0.0, 1.0])
            px = (c[0] / c[3] * 0.5 + 0.5) * W, (0.5 - c[1] / c[3] * 0.5) * H
            vals.append(float(frame.ao[int(px[1]), int(px[0])]))
        got[thickness] = np.array(vals)
    thin, deep = got[0.05], got[1000.0]
    # Measured: thin 0.914 0.883 0.845 0.773, infinitely deep 0.839 0.793
    # 0.734 0.617, exact 0.901 0.852 0.788 0.711. The deep slabs (a height
    # field, as GTAO sees it) close the gap under the plank; the 5 cm slabs
    # leave it open and come out nearer the truth (a little open: slabs of a
    # thin surface leave gaps between samples).
    assert (thin - deep > 0.05).all(), (thin, deep, exact)
    # mean error measured 0.041 thin, 0.067 deep
    assert np.abs(thin - exact).mean() < 0.75 * np.abs(deep - exact).mean()
    assert np.abs(thin - exact).max() < 0.08, (thin, exact)


def test_every_path_gives_the_same_ao(gpu):
    scene = _corner_scene()
    ref = None
    for path in PATHS:
        frame, _ = _render(scene, Vbao(radius=RADIUS), path=path)
        if ref is None:
            ref = frame.ao
            continue
        # Measured: the same depth everywhere, and the same AO on forward+,
        # clustered and visibility; deferred and tiled store their normals in
        # the G-buffer, whose rounding moves the AO of about 1,000 pixels by
        # 4e-5 on average and 0.0015 at most (three float16 steps). A path
        # that lost its normals or depth is off by 0.1 or more.
        diff = np.abs(frame.ao - ref)
        assert diff.max() < 0.005, path
        assert diff.mean() < 2e-4, path


def test_resident_memory_stays_flat(gpu):
    from ember.bench.soak import resident_bytes

    try:
        resident_bytes()
    except InputError as exc:
        pytest.skip(str(exc))
    spec = CameraSpec(look_at(EYE, TARGET), CAMERA, "test")
    r = Renderer(64, 36, View(ao=Vbao(radius=RADIUS), aovs=("ao",), shadows=None))
    scene = _corner_scene()
    for _ in range(5):
        r.render(scene, spec)
    before = resident_bytes()
    for _ in range(30):
        r.render(scene, spec)
    grown = (resident_bytes() - before) / 1024 / 30
    # measured 1.5 KiB a frame; a shader recompiled at every bind grows by
    # hundreds of KiB a frame
    assert grown < 40.0, f"{grown:.1f} KiB a frame"


def test_settings_are_checked():
    with pytest.raises(InputError, match="thickness"):
        Vbao(thickness=0.0)
    with pytest.raises(InputError, match="slices"):
        Vbao(slices=0)
    with pytest.raises(InputError, match="steps"):
        Vbao(steps=100)


def test_demo_scene_against_the_ray_traced_reference(gpu):
    from ember.reference.shadows import have_ray_caster

    if not have_ray_caster():
        pytest.skip("embreex (the reference extra) is not installed")
    import ember
    from ember.ao.compare import compare_ao

    _, res = compare_ao(
        ember.demo_scene(),
        W,
        H,
        methods=["vbao", "ssao_plus"],
        radius=RADIUS,
        rays=128,
        progress=False,
    )
    got = {r.method: r.mae for r in res}
    # Measured 0.0165 (SSAO+ 0.0266) at 160x90 against 128 rays a pixel; at
    # 640x360 and 256 rays 0.0113. The bound for the method is 0.035.
    assert got["vbao"] < 0.025, got
    assert got["vbao"] < got["ssao_plus"], got
