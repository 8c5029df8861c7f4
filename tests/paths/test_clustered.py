"""The clustered path: cluster lists against their CPU reference, overflow and
limits, agreement with the forward path (bit for bit)."""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np
import pytest
import wgpu

import ember
from ember.errors import InputError
from ember.graph import FrameGraph
from ember.frame import FrameContext
from ember.paths.lightgrid.clusters import (
    add_cluster_culling,
    cluster_grid_spec,
    cluster_lists_reference,
)
from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Light, Material, Mesh, Node, Primitive, Scene
from ember.view import Clusters, View
from tests.conftest import asset
from .helpers import QUAD, psnr

#: Lights may only disagree with the reference when they lie within this
#: fraction of (range + distance from the eye) of a cluster's boundary: the GPU
#: works in float32 (light positions, view matrix, exp of the slice depths),
#: the reference in float64.
BOUNDARY = 1e-4


def _render_pair(scene, width, height, camera=None, **view):
    fwd = Renderer(width, height, View(path="forward", **view)).render(scene, camera)
    clu = Renderer(width, height, View(path="clustered", **view)).render(scene, camera)
    return fwd, clu


# -- the grid, without a GPU -----------------------------------------------------


def test_grid_spec_tiles_cover_the_frame():
    spec = cluster_grid_spec(Clusters(tiles_x=16, tiles_y=9, slices=24), 1280, 720)
    assert (spec.tile_w, spec.tile_h) == (80.0, 80.0)
    assert (spec.z_near, spec.z_far, spec.cells) == (0.1, 500.0, 16 * 9 * 24)
    # Sizes that do not divide round the tiles up, so the tiles cover the frame
    # (here the last column lies wholly beyond it and stays unused).
    odd = cluster_grid_spec(Clusters(tiles_x=16, tiles_y=9), 100, 60)
    assert (odd.tile_w, odd.tile_h) == (7.0, 7.0)
    assert odd.tile_w * odd.tiles_x >= 100 and odd.tile_h * odd.tiles_y >= 60


def _light_cell(spec, x, y, z):
    """``light_cell`` of common/light_grid.wgsl, in numpy."""
    tx = np.minimum((x / spec.tile_w).astype(int), spec.tiles_x - 1)
    ty = np.minimum((y / spec.tile_h).astype(int), spec.tiles_y - 1)
    s = np.floor(np.log(np.maximum(z, spec.z_near) / spec.z_near) * spec.log_scale)
    s = np.clip(s, 0, spec.slices - 1).astype(int)
    return (s * spec.tiles_y + ty) * spec.tiles_x + tx


@pytest.mark.parametrize(
    "clusters, size",
    [
        (Clusters(), (160, 90)),
        (Clusters(tiles_x=7, tiles_y=5, slices=9, near=0.5, far=30.0), (100, 60)),
        (Clusters(tiles_x=4, tiles_y=3, slices=1), (64, 36)),
    ],
)
def test_reference_lists_every_light_reaching_a_fragment(clusters, size):
    # Whatever surface a pixel shows, at any depth (nearer than Clusters.near
    # and beyond Clusters.far too), every light whose sphere holds the point
    # is in the list of the cell the fragment shader looks up.
    w, h = size
    spec = cluster_grid_spec(clusters, w, h)
    spec = dataclasses.replace(spec, capacity=4096)
    proj = Camera(yfov=0.9, znear=0.05).projection(w / h)
    rng = np.random.default_rng(7)
    n = 400
    z = np.exp(rng.uniform(np.log(0.05), np.log(2000.0), n))
    lights = np.c_[
        rng.uniform(-1.2, 1.2, (n, 2)) * z[:, None] * [w / h * 0.5, 0.5],
        -z,
        rng.uniform(0.05, 0.3, n) * np.maximum(z, 1.0),
    ]
    counts, lists = cluster_lists_reference(lights, spec, proj, w, h)
    members = [set(lst.tolist()) for lst in lists]
    # The clusters hold lights, but far from all of them each: it culls.
    assert counts.max() > 0 and counts.mean() < 0.5 * n
    px = rng.uniform(0, w, 4000)
    py = rng.uniform(0, h, 4000)
    pz = np.exp(rng.uniform(np.log(0.05), np.log(3000.0), 4000))
    pts = np.c_[
        ((2 * px / w - 1) / proj[0, 0]) * pz, ((1 - 2 * py / h) / proj[1, 1]) * pz, -pz
    ]
    cells = _light_cell(spec, px, py, pz)
    d2 = ((pts[:, None, :] - lights[None, :, :3]) ** 2).sum(-1)
    reached = 0
    for k, i in zip(*np.nonzero(d2 < lights[None, :, 3] ** 2), strict=True):
        assert i in members[cells[k]], (k, i)
        reached += 1
    assert reached > 100


# -- GPU lists against the reference --------------------------------------------


def _light_scene(n: int = 300, seed: int = 3) -> Scene:
    """A floor, an unbounded point light, a directional fill and ``n`` small
    bounded lights in and around the view (behind the eye, straddling it,
    beyond Clusters.far)."""
    s = Scene(name="lights", sky_color=(0.1, 0.1, 0.1), ground_color=(0.05, 0.05, 0.05))
    floor = Material(name="floor", metallic_factor=0.0, roughness_factor=0.7)
    s.add(
        Node(
            name="floor",
            rotation=(-math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)),
            scale=(40.0, 60.0, 1.0),
            translation=(0.0, -1.0, -20.0),
            mesh=Mesh([Primitive(**QUAD, material=floor)]),
        )
    )
    s.add(Node(name="bulb", translation=(0, 3, -4), light=Light(intensity=3.0)))
    s.add(
        Node(
            name="fill",
            light=Light(kind="directional", intensity=0.3, cast_shadows=False),
        )
    )
    rng = np.random.default_rng(seed)
    pos = np.c_[
        rng.uniform(-14, 14, n), rng.uniform(-1.5, 4.0, n), rng.uniform(-45, 8, n)
    ]
    ranges = rng.uniform(0.1, 1.5, n)
    special = [((0, 1, 5), 0.4), ((0.5, 1, 7), 0.3), ((0, 0, -2000), 60.0)]
    for p, r in special:
        pos = np.vstack([pos, p])
        ranges = np.append(ranges, r)
    for i, (p, r) in enumerate(zip(pos.tolist(), ranges.tolist(), strict=True)):
        s.add(
            Node(
                name=f"lamp{i}",
                translation=tuple(p),
                light=Light(intensity=1.0, range=r, color=(1, 0.8, 0.6)),
            )
        )
    return s


def _camera() -> CameraSpec:
    return CameraSpec(
        look_at((0.0, 1.0, 5.0), (0.0, 0.5, -10.0)),
        Camera(yfov=0.9, znear=0.05),
        "test",
    )


def _gpu_lists(renderer: Renderer, scene: Scene, camera: CameraSpec):
    """Run only the cluster assignment; read back counts, lists and overflow."""
    _, info = renderer.build(scene, camera)
    sg, prep = info["scene_gpu"], info["prep"]
    dev = renderer.ctx.device
    fg = FrameGraph("cluster-test")
    f = FrameContext(
        renderer.services,
        fg,
        size=(renderer.width, renderer.height),
        view=renderer.view,
        scene=sg,
        prep=prep,
    )
    grid = add_cluster_culling(f)
    spec = grid.spec
    sizes = (4 * spec.cells, 4 * spec.cells * spec.capacity, 4)
    staging = [
        dev.create_buffer(
            size=n, usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ
        )
        for n in sizes
    ]

    def setup(b):
        for h in (grid.counts, grid.lights, grid.overflow):
            b.read(h, "copy_src")
        b.side_effect()

    def execute(ctx, _):
        for h, st, n in zip(
            (grid.counts, grid.lights, grid.overflow), staging, sizes, strict=True
        ):
            ctx.encoder.copy_buffer_to_buffer(ctx.buffer(h), 0, st, 0, n)

    fg.add_pass("copy_lists", setup, execute, kind="transfer")
    fg.compile()
    enc = dev.create_command_encoder()
    fg.execute(enc, renderer.pool)
    dev.queue.submit([enc.finish()])
    out = []
    for st in staging:
        st.map_sync(wgpu.MapMode.READ)
        out.append(np.frombuffer(st.read_mapped(), np.uint32).copy())
        st.unmap()
    counts, lights, overflow = out
    lists = lights.reshape(spec.cells, spec.capacity)
    return sg, prep, spec, counts, lists, int(overflow[0])


def _view_space_lights(sg, prep) -> np.ndarray:
    data = sg.light_data["position_range"][sg.global_light_count : sg.light_count]
    data = data.astype(np.float64)
    pos = data[:, :3] @ prep.view[:3, :3].T + prep.view[:3, 3]
    return np.c_[pos, data[:, 3]]


@pytest.mark.parametrize(
    "clusters, size",
    [
        (Clusters(capacity=256), (160, 90)),
        (
            Clusters(tiles_x=7, tiles_y=5, slices=9, near=0.5, far=30.0, capacity=256),
            (100, 60),
        ),
    ],
)
def test_gpu_lists_equal_reference(gpu, clusters, size):
    w, h = size
    r = Renderer(w, h, View(path="clustered", clusters=clusters, aovs=()))
    sg, prep, spec, counts, lists, overflow = _gpu_lists(r, _light_scene(), _camera())
    assert sg.global_light_count == 2 and sg.light_count == 305
    lv = _view_space_lights(sg, prep)
    first = sg.global_light_count
    c_lo, l_lo = cluster_lists_reference(lv, spec, prep.proj, w, h, margin=-BOUNDARY)
    c_hi, l_hi = cluster_lists_reference(lv, spec, prep.proj, w, h, margin=BOUNDARY)
    assert c_hi.max() <= spec.capacity and overflow == 0
    assert np.all(c_lo <= counts) and np.all(counts <= c_hi)
    boundary = 0
    for cell in range(spec.cells):
        got = lists[cell, : counts[cell]].astype(np.int64) - first
        # Ascending light order, the order the forward path sums in.
        assert np.all(np.diff(got) > 0), cell
        inner, outer = set(l_lo[cell].tolist()), set(l_hi[cell].tolist())
        assert inner <= set(got.tolist()) <= outer, cell
        boundary += len(outer - inner)
    # The lists are substantial, and boundary cases are rare.
    total = int(c_lo.sum())
    assert total > 300 and (counts > 0).mean() > 0.2 and (counts == 0).any()
    assert boundary <= 0.01 * total


def test_overflow_counted_reported_and_logged(gpu, caplog):
    w, h = 160, 90
    clusters = Clusters(capacity=2)
    r = Renderer(w, h, View(path="clustered", clusters=clusters, aovs=()))
    sg, prep, spec, counts, lists, overflow = _gpu_lists(r, _light_scene(), _camera())
    lv = _view_space_lights(sg, prep)
    c_lo, _ = cluster_lists_reference(lv, spec, prep.proj, w, h, margin=-BOUNDARY)
    c_hi, _ = cluster_lists_reference(lv, spec, prep.proj, w, h, margin=BOUNDARY)
    lost_lo = int(np.maximum(c_lo - 2, 0).sum())
    lost_hi = int(np.maximum(c_hi - 2, 0).sum())
    assert lost_lo > 100
    assert lost_lo <= overflow <= lost_hi
    # Counts keep counting past the capacity; the first two lights are kept.
    assert counts.max() > 2
    _, ref = cluster_lists_reference(lv, spec, prep.proj, w, h)
    full = np.nonzero((c_lo == c_hi) & (c_lo >= 2))[0]
    assert len(full) > 50
    for cell in full:
        np.testing.assert_array_equal(
            lists[cell, :2] - sg.global_light_count, ref[cell]
        )
    # A whole frame reports it in the stats and logs it.
    with caplog.at_level(logging.WARNING, logger="ember"):
        frame = r.render(_light_scene(), _camera())
    assert lost_lo <= frame.stats["light_list_overflow"] <= lost_hi
    msgs = [
        rec.getMessage() for rec in caplog.records if rec.levelno >= logging.WARNING
    ]
    assert any("clusters" in m and "capacity 2" in m for m in msgs), msgs


def test_no_overflow_is_reported_as_zero(gpu):
    r = Renderer(160, 90, View(path="clustered", aovs=()))
    frame = r.render(_light_scene(), _camera())
    assert frame.stats["light_list_overflow"] == 0


def test_grid_beyond_device_limits_names_the_setting(gpu):
    clusters = Clusters(tiles_x=128, tiles_y=128, slices=64, capacity=1024)
    r = Renderer(64, 36, View(path="clustered", clusters=clusters))
    with pytest.raises(InputError, match=r"View\.clusters"):
        r.render(ember.demo_scene())


# -- the clustered path against the forward path ---------------------------------


def test_demo_256_lights_matches_forward(gpu):
    fwd, clu = _render_pair(ember.demo_scene(point_lights=256), 160, 90)
    assert clu.stats["light_list_overflow"] == 0
    # The cluster lists are in ascending light order and a culled light adds an
    # exact zero in forward's loop: the same image bit for bit. A list that
    # loses any light reaching a pixel (a cull radius too small, say) breaks it.
    np.testing.assert_array_equal(clu.hdr, fwd.hdr)
    # The point lights are really there: they change the image.
    dark = Renderer(160, 90, View(path="clustered")).render(ember.demo_scene())
    assert psnr(clu.hdr, dark.hdr, peak=1.0) < 40.0
    np.testing.assert_array_equal(np.isfinite(fwd.depth), np.isfinite(clu.depth))


def test_dropped_lights_fail_the_psnr_bound(gpu):
    # The metric can fail: one light per cluster loses most of the lights.
    fwd, clu = _render_pair(
        ember.demo_scene(point_lights=256), 160, 90, clusters=Clusters(capacity=1)
    )
    assert clu.stats["light_list_overflow"] > 0
    assert psnr(clu.hdr, fwd.hdr, peak=1.0) < 40.0


def test_flight_helmet_with_lights_matches_forward(gpu):
    scene = ember.load(asset("FlightHelmet/FlightHelmet.gltf"))
    lo, hi = scene.bounds()
    centre, size = 0.5 * (lo + hi), float(np.linalg.norm(hi - lo))
    rng = np.random.default_rng(5)
    for i in range(48):
        p = centre + rng.uniform(-0.6, 0.6, 3) * size
        scene.add(
            Node(
                name=f"lamp{i}",
                translation=tuple(p.tolist()),
                light=Light(
                    intensity=0.05 * size**2,
                    range=float(rng.uniform(0.15, 0.5) * size),
                    color=tuple(rng.uniform(0.3, 1.0, 3).tolist()),
                ),
            )
        )
    fwd, clu = _render_pair(scene, 160, 90)
    assert clu.stats["light_list_overflow"] == 0
    db = psnr(clu.hdr, fwd.hdr, peak=1.0)
    print(f"clustered vs forward, FlightHelmet + 48 lights 160x90: PSNR {db:.1f} dB")
    assert db >= 40.0
    assert np.isfinite(clu.depth).mean() > 0.05


def test_transparent_surface_lit_by_cluster_lists(gpu):
    # A blended quad in front of an opaque one, lit by a bounded light between
    # them: its froxel lists must hold the light although no opaque depth
    # lies there.
    s = Scene(name="glass", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    wall = Material(name="wall", metallic_factor=0.0, roughness_factor=1.0)
    glass = Material(
        name="glass",
        base_color_factor=(1, 1, 1, 0.5),
        metallic_factor=0.0,
        roughness_factor=1.0,
        alpha_mode="BLEND",
    )
    s.add(
        Node(
            name="wall",
            translation=(0, 0, -3),
            mesh=Mesh([Primitive(**QUAD, material=wall)]),
        )
    )
    s.add(Node(name="glass", mesh=Mesh([Primitive(**QUAD, material=glass)])))
    s.add(
        Node(
            name="lamp", translation=(0, 0, 0.4), light=Light(intensity=1.0, range=0.9)
        )
    )
    cam = CameraSpec(look_at((0, 0, 2), (0, 0, 0)), Camera(yfov=0.3, znear=0.01), "c")
    fwd, clu = _render_pair(s, 32, 32, cam, shadows=None, default_lights=False)
    assert fwd.hdr[16, 16, :3].max() > 0.1  # the glass is lit, the wall is not
    assert psnr(clu.hdr, fwd.hdr, peak=1.0) >= 40.0
    np.testing.assert_allclose(clu.hdr[16, 16], fwd.hdr[16, 16], rtol=1e-3)


def test_point_light_inverse_square(gpu):
    # The forward path's exact check, through the cluster lists.
    d, intensity = 0.5, 2.0
    mat = Material(name="white", metallic_factor=0.0, roughness_factor=1.0)
    s = Scene(name="exact", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    s.add(Node(name="quad", mesh=Mesh([Primitive(**QUAD, material=mat)])))
    s.add(
        Node(
            name="lamp",
            translation=(0, 0, d),
            light=Light(kind="point", intensity=intensity, range=5.0),
        )
    )
    cam = CameraSpec(look_at((0, 0, 1), (0, 0, 0)), Camera(yfov=0.05, znear=0.01), "c")
    r = Renderer(16, 16, View(path="clustered", shadows=None, default_lights=False))
    f = r.render(s, cam)
    window = (1.0 - (d * d / 25.0) ** 2) ** 2
    expected = (1.0 / np.pi + 0.04 / (4 * np.pi)) * intensity / d**2 * window
    np.testing.assert_allclose(f.hdr[8, 8, :3], expected, rtol=2e-3)


def test_zero_bounded_lights(gpu):
    # Only the sun and an unbounded point light: empty lists, same image.
    scene = ember.demo_scene()
    scene.add(Node(name="bulb", translation=(0, 2, 4), light=Light(intensity=5.0)))
    r = Renderer(96, 54, View(path="clustered", aovs=()))
    sg, _, _, counts, _, overflow = _gpu_lists(r, scene, None)
    assert sg.light_count == sg.global_light_count == 1
    assert not counts.any() and overflow == 0
    fwd, clu = _render_pair(scene, 96, 54)
    assert clu.stats["light_list_overflow"] == 0
    assert psnr(clu.hdr, fwd.hdr, peak=1.0) >= 40.0


def test_4096_lights_render(gpu):
    scene = ember.demo_scene(point_lights=4096)
    # Enough capacity for the densest froxel here: the same image as forward.
    fwd, clu = _render_pair(scene, 48, 27, clusters=Clusters(capacity=1024))
    assert clu.stats["light_list_overflow"] == 0
    assert np.isfinite(clu.hdr).all()
    np.testing.assert_array_equal(clu.hdr, fwd.hdr)
    # The default capacity (128) cannot hold this many: it still renders, and
    # reports the references that did not fit.
    r = Renderer(48, 27, View(path="clustered", aovs=("hdr",)))
    frame = r.render(scene)
    assert np.isfinite(frame.hdr).all()
    assert frame.stats["light_list_overflow"] > 0
