"""Tile light culling, the forward+ path and the tiled deferred path.

The GPU's tile lists are compared with the float64 CPU reference
(:func:`~ember.paths.lightgrid.tiles.tile_lists_reference`). Float32 on the GPU and
float64 on the CPU may decide a light that grazes a tile plane (or the tile's
depth bounds) differently, so the comparison brackets the GPU lists between the
reference run with a relative slack of -1e-4 (every light that clears each test
by more than that) and +1e-4 (every light that is not outside by more than
that): outside that band the sets must be equal, and the band is checked to be
small so that the bracket cannot hide a real disagreement.

Forward+ is compared with the forward path bit for bit, tiled by the PSNR of
the linear HDR image with a peak of 1.0 (display white): stricter than the
image maximum, which the emissive panels and the sun disc push well above 1.
Neither has a golden image of its own: test_agreement.py holds their display
images to forward's, whose golden anchors them all on lavapipe.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

import ember
from ember.errors import InputError
from ember.paths.common import look_at
from ember.paths.lightgrid import GridSpec
from ember.paths.lightgrid import tiles as culling
from ember.renderer import CameraSpec, Renderer
from ember.scene import shapes
from ember.scene.model import Camera, Light, Material, Mesh, Node, Scene
from ember.view import Tiles, View
from .helpers import psnr

BAND = 1e-4
PSNR_MIN = 40.0


def _camera(zfar: float | None = None) -> CameraSpec:
    return CameraSpec(
        look_at((0.0, 2.0, 8.0), (0.0, 1.0, -10.0)),
        Camera(yfov=0.9, znear=0.1, zfar=zfar),
        "tiles",
    )


def _culling_scene(n_lights: int = 240, seed: int = 7) -> Scene:
    """A ground plane, boxes from 2 m to 40 m away, small point and spot lights
    in and around the view (some behind the camera, some off screen), one
    unbounded light and a shadowed sun; the upper part of the view is sky."""
    s = Scene(name="tiles", sky_color=(0.3, 0.4, 0.6), ground_color=(0.1, 0.1, 0.1))
    ground = Material(
        name="ground", base_color_factor=(0.6, 0.6, 0.6, 1), roughness_factor=0.8
    )
    s.add(Node(name="ground", mesh=Mesh([shapes.plane((40, 80), material=ground)])))
    rng = np.random.default_rng(seed)
    for k, z in enumerate((4.0, 0.0, -4.0, -9.0, -15.0, -22.0, -32.0)):
        h = 0.6 + 0.5 * k
        box = Material(
            name=f"box{k}",
            base_color_factor=(*rng.uniform(0.2, 0.9, 3), 1.0),
            metallic_factor=0.0,
            roughness_factor=0.5,
        )
        s.add(
            Node(
                name=f"box{k}",
                translation=(float((-1) ** k * (1.0 + 0.6 * k)), 0.5 * h, z),
                mesh=Mesh([shapes.box((1.2, h, 1.2), material=box)]),
            )
        )
    pos = np.column_stack(
        [
            rng.uniform(-14, 14, n_lights),
            rng.uniform(0.05, 4.5, n_lights),
            rng.uniform(-40, 12, n_lights),
        ]
    )
    reach = rng.uniform(0.3, 2.5, n_lights)
    for i in range(n_lights):
        spot = i % 7 == 0
        s.add(
            Node(
                name=f"lamp{i}",
                translation=tuple(pos[i]),
                rotation=(-0.7071068, 0.0, 0.0, 0.7071068) if spot else (0, 0, 0, 1),
                light=Light(
                    kind="spot" if spot else "point",
                    color=tuple(rng.uniform(0.2, 1.0, 3)),
                    intensity=float(rng.uniform(1.0, 4.0)),
                    range=float(reach[i]),
                    outer_cone_angle=0.8,
                    name=f"lamp{i}",
                ),
            )
        )
    s.add(
        Node(
            name="fill",
            translation=(0.0, 6.0, 0.0),
            light=Light(kind="point", intensity=5.0, range=None, name="fill"),
        )
    )
    sun_eye = (30.0, 60.0, 40.0)
    s.add(
        Node(
            name="sun",
            translation=sun_eye,
            rotation=shapes.look_at_rotation(sun_eye, (0.0, 0.0, 0.0)),
            light=Light(kind="directional", intensity=2.0, name="sun"),
        )
    )
    return s


@pytest.fixture
def grid_probe(monkeypatch):
    """Wrap the paths' tile culling so that each frame also reads back the
    lists; ``probe["read"]()`` returns ``(counts, lights)`` after a render."""
    import ember.paths.forward_plus as forward_plus
    import ember.paths.tiled as tiled

    probe: dict = {}
    real = culling.add_tile_culling

    def add_and_read(f, depth):
        grid = real(f, depth)
        probe.update(
            grid=grid,
            sg=f.scene,
            prep=f.prep,
            read=culling.add_light_grid_readback(f, grid, "test_tiles"),
        )
        return grid

    monkeypatch.setattr(forward_plus, "add_tile_culling", add_and_read)
    monkeypatch.setattr(tiled, "add_tile_culling", add_and_read)
    return probe


def _reference(probe, depth, tolerance=0.0):
    sg, prep = probe["sg"], probe["prep"]
    bounded = sg.light_data["position_range"][sg.global_light_count : sg.light_count]
    return culling.tile_lists_reference(
        depth,
        bounded,
        probe["grid"].spec,
        prep.view,
        prep.proj,
        first=sg.global_light_count,
        tolerance=tolerance,
    )


# -- without a GPU -------------------------------------------------------------


def test_tile_grid_covers_the_viewport_with_partial_tiles():
    from ember.paths.common import FramePrep

    eye = np.eye(4)
    prep = FramePrep(320, 180, eye, eye, eye, np.zeros(3), 0.1, None)
    spec = culling.tile_grid_spec(prep, View(tiles=Tiles(size=16, capacity=64)))
    assert (spec.tiles_x, spec.tiles_y, spec.slices) == (20, 12, 1)
    assert spec.capacity == 64 and spec.transparent_lists
    assert spec.total_cells == 2 * 20 * 12
    assert spec.z_near == pytest.approx(0.1)
    with pytest.raises(InputError, match=r"Tiles\.size"):
        Tiles(size=4)
    with pytest.raises(InputError, match=r"Tiles\.capacity"):
        Tiles(capacity=0)


def test_tile_planes_bound_exactly_their_pixels():
    # A view-space point projected to pixel (px, py) must be inside the planes
    # of the tile holding that pixel and outside at least one plane of every
    # other tile.
    w, h = 100, 60
    proj = Camera(yfov=0.9, znear=0.1).projection(w / h)
    spec = GridSpec(
        tiles_x=7, tiles_y=4, slices=1, capacity=1, tile_w=16.0, tile_h=16.0
    )
    planes = culling.tile_planes(spec, w, h, proj)
    rng = np.random.default_rng(1)
    # Keep clear of tile edges so the expectation is unambiguous.
    px = rng.integers(0, w, 200) + rng.uniform(0.2, 0.8, 200)
    py = rng.integers(0, h, 200) + rng.uniform(0.2, 0.8, 200)
    z = rng.uniform(0.5, 50.0, 200)
    ndc_x, ndc_y = 2.0 * px / w - 1.0, 1.0 - 2.0 * py / h
    pts = np.column_stack([ndc_x * z / proj[0, 0], ndc_y * z / proj[1, 1], -z])
    dist = planes[..., :3] @ pts.T + planes[..., 3:4]  # (ty, tx, 4, n)
    inside = (dist >= 0).all(axis=2)
    for i in range(len(pts)):
        hit = np.argwhere(inside[..., i])
        assert hit.tolist() == [[int(py[i] // 16), int(px[i] // 16)]]
    # Unit normals: the distances are metres.
    np.testing.assert_allclose(np.linalg.norm(planes[..., :3], axis=-1), 1.0)


def test_reference_tolerance_brackets_exact_lists():
    w, h = 64, 32
    proj = Camera(yfov=0.9, znear=0.1).projection(w / h)
    spec = GridSpec(
        tiles_x=4,
        tiles_y=2,
        slices=1,
        capacity=8,
        tile_w=16.0,
        tile_h=16.0,
        z_near=0.1,
        transparent_lists=True,
    )
    depth = np.full((h, w), np.inf)
    depth[16:, :] = 5.0  # bottom row of tiles: a wall 5 m away; top row: sky
    lights = np.array(
        [
            [0.0, -0.5, -5.0, 0.3],  # on the wall
            [0.0, -0.5, -2.0, 0.3],  # in front of the wall: transparent only
            [0.0, 0.5, -9.0, 0.3],  # above, far: sky tiles' transparent lists
            [0.0, 0.0, 3.0, 0.5],  # behind the camera: nowhere
        ]
    )
    counts, lists = culling.tile_lists_reference(
        depth, lights, spec, np.eye(4), proj, first=10
    )
    opaque, transparent = lists[:8], lists[8:]
    bottom = [opaque[4 + k].tolist() for k in range(4)]
    assert [10] in bottom and all(b in ([], [10]) for b in bottom)
    assert all(len(opaque[k]) == 0 for k in range(4))  # sky: no opaque list
    assert any(11 in t for t in transparent[4:])
    assert not any(11 in o for o in opaque)
    assert any(12 in t for t in transparent[:4])
    assert not any(13 in t for t in lists)
    assert counts.tolist() == [len(x) for x in lists]
    _, inner = culling.tile_lists_reference(
        depth, lights, spec, np.eye(4), proj, first=10, tolerance=-BAND
    )
    _, outer = culling.tile_lists_reference(
        depth, lights, spec, np.eye(4), proj, first=10, tolerance=BAND
    )
    for a, b, c in zip(inner, lists, outer, strict=True):
        assert set(a) <= set(b) <= set(c)


# -- on the GPU ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("path", "size", "zfar"),
    [
        ("forward_plus", 16, None),
        ("forward_plus", 24, None),
        ("forward_plus", 8, 30.0),  # a finite far plane cuts the distant boxes
        ("tiled", 16, None),
    ],
)
def test_gpu_tile_lists_match_reference(gpu, grid_probe, path, size, zfar):
    view = View(path=path, tiles=Tiles(size=size, capacity=256))
    f = Renderer(320, 180, view).render(_culling_scene(), _camera(zfar))
    assert f.stats["light_list_overflow"] == 0
    counts, lights = grid_probe["read"]()
    spec = grid_probe["grid"].spec
    assert spec.tiles_x == -(-320 // size) and spec.tiles_y == -(-180 // size)
    _, exact = _reference(grid_probe, f.depth)
    _, inner = _reference(grid_probe, f.depth, -BAND)
    _, outer = _reference(grid_probe, f.depth, BAND)
    first = grid_probe["sg"].global_light_count
    assert first == 1  # the unbounded fill light is not culled
    mismatched = band = 0
    for cell in range(spec.total_cells):
        got = lights[cell, : counts[cell]]
        # Ascending and without repeats: the lists are deterministic.
        assert np.all(np.diff(got.astype(np.int64)) > 0), cell
        assert got.size == 0 or got.min() >= first
        assert set(inner[cell]) <= set(got.tolist()) <= set(outer[cell]), cell
        mismatched += len(set(got.tolist()) ^ set(exact[cell]))
        band += len(outer[cell]) - len(inner[cell])
    total = sum(len(x) for x in exact)
    assert total > 1000  # a scene that exercises the lists
    assert band <= 0.01 * total  # the tolerance band is narrow
    assert mismatched <= band
    # Sky-only tiles have empty opaque lists but keep transparent ones.
    cells = spec.cells
    sky = [c for c in range(cells) if not np.isfinite(_tile_depths(f.depth, spec, c))]
    assert sky, "the test view should have sky-only tiles"
    assert all(counts[c] == 0 for c in sky)
    assert any(counts[cells + c] > 0 for c in sky)


def _tile_depths(depth: np.ndarray, spec: GridSpec, cell: int) -> float:
    ty, tx = divmod(cell, spec.tiles_x)
    s = int(spec.tile_w)
    return float(np.min(depth[ty * s : (ty + 1) * s, tx * s : (tx + 1) * s]))


def test_overflow_counted_logged_and_lists_keep_the_first_lights(
    gpu, grid_probe, caplog
):
    scene, cam = _culling_scene(), _camera()
    view = View(path="forward_plus", tiles=Tiles(capacity=2))
    with caplog.at_level(logging.WARNING, logger="ember"):
        f = Renderer(160, 90, view).render(scene, cam)
    counts, lights = grid_probe["read"]()
    lost = int(np.maximum(counts.astype(np.int64) - 2, 0).sum())
    assert lost > 0
    assert f.stats["light_list_overflow"] == lost
    assert any(
        "did not fit" in r.message and "View.tiles" in r.message for r in caplog.records
    )
    # Counts are uncapped; each full list holds the two lowest light indices.
    _, inner = _reference(grid_probe, f.depth, -BAND)
    ref_counts, exact = _reference(grid_probe, f.depth)
    _, outer = _reference(grid_probe, f.depth, BAND)
    checked = 0
    for cell in range(grid_probe["grid"].spec.total_cells):
        if len(inner[cell]) != len(outer[cell]):
            continue  # a borderline light may take either slot
        assert counts[cell] == ref_counts[cell]
        n = min(int(counts[cell]), 2)
        assert lights[cell, :n].tolist() == exact[cell][:n].tolist()
        checked += n
    assert checked > 50
    # The missing lights are missing from the image: the lists drive shading.
    full = Renderer(160, 90, View(path="forward")).render(scene, cam)
    assert psnr(f.hdr, full.hdr, peak=1.0) < PSNR_MIN


@pytest.mark.parametrize("path", ["forward_plus", "tiled"])
def test_path_matches_forward(gpu, path):
    scene = ember.demo_scene(point_lights=256)
    ref = Renderer(160, 90, View(path="forward")).render(scene, "main")
    f = Renderer(160, 90, View(path=path)).render(scene, "main")
    assert f.stats["light_list_overflow"] == 0
    if path == "forward_plus":
        # Ascending lists, and a culled light adds an exact zero in forward's
        # loop: the same image bit for bit.
        np.testing.assert_array_equal(f.hdr, ref.hdr)
    else:
        # The G-buffer quantizes normals and emission: 50.0 dB measured here,
        # the floor 1 dB under it (adapters round the encodings differently).
        db = psnr(f.hdr, ref.hdr, peak=1.0)
        assert db >= 49.0, f"{path} vs forward: {db:.1f} dB"
    # Same surfaces: depth from the prepass or the G-buffer agrees.
    np.testing.assert_array_equal(np.isinf(f.depth), np.isinf(ref.depth))


def test_forward_plus_is_bit_identical_to_forward(gpu):
    # The lists are in ascending light order and a culled light contributes an
    # exact zero in the forward loop, so the sums agree bit for bit.
    scene, cam = _culling_scene(), _camera()
    ref = Renderer(160, 90, View(path="forward")).render(scene, cam)
    f = Renderer(160, 90, View(path="forward_plus")).render(scene, cam)
    np.testing.assert_array_equal(f.hdr, ref.hdr)


def test_grid_beyond_device_limits_names_the_setting(gpu):
    from ember.paths.common import FramePrep

    eye = np.eye(4)
    prep = FramePrep(8192, 8192, eye, eye, eye, np.zeros(3), 0.1, None)
    spec = culling.tile_grid_spec(prep, View(tiles=Tiles(size=8, capacity=4096)))
    with pytest.raises(InputError, match=r"View\.tiles"):
        spec.check_limits(gpu, "View.tiles")
