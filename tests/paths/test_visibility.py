"""The visibility-buffer path: ID packing, agreement with the forward path on
the linear HDR image, alpha masks, back faces, fallbacks and memory (its
display image is held to forward's in test_agreement.py, not to a golden)."""

from __future__ import annotations

import numpy as np
import pytest

import ember
import ember.paths.visibility as vis
from ember.errors import InputError
from ember.gpu.shaders import compose
from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Light, Material, Mesh, Node, Primitive, Scene
from ember.view import View
from tests.conftest import asset
from .helpers import QUAD, dark_scene, psnr

SIZE = (160, 90)
#: HDR PSNR floors (peak 1.0) against forward at SIZE, dB: 1 dB under what
#: lavapipe measures (demo with 256 lights 41.2, DamagedHelmet 63.7,
#: AlphaBlendModeTest 65.3); the uv derivatives are analytic here and quad
#: differences in forward, which shows most on the demo's grazing paving at
#: this size. test_agreement.py holds the 320x180 bounds of every path.
MIN_PSNR_DB = {"demo": 40.2, "damaged_helmet": 62.7, "alpha_blend": 64.3}


def _frames(scene, camera=None, size=SIZE, **view):
    out = {}
    for path in ("forward", "visibility"):
        out[path] = Renderer(*size, View(path=path, **view)).render(scene, camera)
    return out["forward"], out["visibility"]


def _agreement(scene, camera=None, **view) -> tuple[float, object]:
    ref, frame = _frames(scene, camera, **view)
    db = psnr(frame.hdr, ref.hdr, peak=1.0)
    return db, frame


# -- ID packing (no GPU) ---------------------------------------------------------


def test_id_layout_splits_bits_by_the_scene():
    lay = vis.id_layout(instances=1000, max_triangles=70_000)
    assert (lay.triangle_bits, lay.slot_bits, lay.format) == (17, 15, "r32uint")
    assert lay.bytes_per_pixel == 8
    # A power of two needs no extra bit: triangles 0 .. 2**16 - 1.
    assert vis.id_layout(1, 1 << 16).triangle_bits == 16
    assert vis.id_layout(1, (1 << 16) + 1).triangle_bits == 17
    # slot + 1 must fit: 2**15 - 1 instances fit 15 bits, 2**15 do not.
    assert not vis.id_layout((1 << 15) - 1, 1 << 17).wide
    wide = vis.id_layout(1 << 15, 1 << 17)
    assert wide.wide and wide.format == "rg32uint" and wide.bytes_per_pixel == 12
    with pytest.raises(InputError, match="instances"):
        vis.id_layout(-1, 3)


@pytest.mark.parametrize(
    "lay", [vis.IdLayout(1), vis.IdLayout(17), vis.IdLayout(31), vis.IdLayout(17, True)]
)
def test_ids_round_trip(lay):
    rng = np.random.default_rng(1)
    n_slots = (1 << lay.slot_bits) - 1  # slot + 1 takes the slot bits
    n_tris = 1 << 20 if lay.wide else 1 << lay.triangle_bits
    slot = rng.integers(0, n_slots, 1000)
    tri = rng.integers(0, n_tris, 1000)
    # The extremes of both fields.
    slot[:2] = (0, n_slots - 1)
    tri[:2] = (0, n_tris - 1)
    words = vis.pack_ids(slot, tri, lay)
    assert words.dtype == np.uint32 and (words[..., 0] != 0).all()
    s, t = vis.unpack_ids(words, lay)
    np.testing.assert_array_equal(s, slot)
    np.testing.assert_array_equal(t, tri)
    s, t = vis.unpack_ids(np.zeros((3, 2), np.uint32), lay)
    assert (s == -1).all() and (t == 0).all()


def test_wgsl_packing_matches_python(gpu):
    """geometry.wgsl's pack_id/unpack_id give the Python words and round-trip."""
    import wgpu

    code = compose(
        '#include "geometry.wgsl"\n'
        "@group(0) @binding(0) var<storage, read> cases: array<vec2u>;\n"
        "@group(0) @binding(1) var<storage, read_write> out: array<vec4u>;\n"
        "@compute @workgroup_size(64)\n"
        "fn main(@builtin(global_invocation_id) g: vec3u) {\n"
        "    if (g.x >= arrayLength(&cases)) { return; }\n"
        "    let w = pack_id(cases[g.x].x, cases[g.x].y);\n"
        "    out[g.x] = vec4u(w, unpack_id(w));\n"
        "}\n",
        {"GEOMETRY_GROUP": 0},
        package="ember.paths.visibility",
    )
    dev = gpu.device
    mod = dev.create_shader_module(code=code)
    pipe = dev.create_compute_pipeline(
        layout="auto", compute={"module": mod, "entry_point": "main"}
    )
    rng = np.random.default_rng(2)
    for lay in (vis.IdLayout(13), vis.IdLayout(24), vis.IdLayout(13, True)):
        n = 256
        slot = rng.integers(0, (1 << lay.slot_bits) - 1, n, dtype=np.int64)
        tri = rng.integers(0, 1 << min(lay.triangle_bits, 20), n, dtype=np.int64)
        cases = np.stack([slot, tri], axis=1).astype(np.uint32)
        params = np.zeros(8, np.uint32)
        params[0:2] = lay.params()
        bufs = [
            dev.create_buffer_with_data(data=cases, usage=wgpu.BufferUsage.STORAGE),
            dev.create_buffer(
                size=16 * n,
                usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC,
            ),
            dev.create_buffer_with_data(data=params, usage=wgpu.BufferUsage.UNIFORM),
        ]
        bg = dev.create_bind_group(
            layout=pipe.get_bind_group_layout(0),
            entries=[
                {"binding": b, "resource": {"buffer": buf}}
                for b, buf in zip((0, 1, 7), bufs, strict=True)
            ],
        )
        enc = dev.create_command_encoder()
        cp = enc.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, bg)
        cp.dispatch_workgroups(n // 64)
        cp.end()
        dev.queue.submit([enc.finish()])
        got = np.frombuffer(dev.queue.read_buffer(bufs[1]), np.uint32).reshape(n, 4)
        np.testing.assert_array_equal(got[:, :2], vis.pack_ids(slot, tri, lay))
        np.testing.assert_array_equal(got[:, 2], slot)
        np.testing.assert_array_equal(got[:, 3], tri)


def test_bytes_per_pixel():
    from ember.paths.deferred import gbuffer_bytes_per_pixel

    scene = ember.demo_scene()
    assert vis.visibility_bytes_per_pixel(scene) == 8
    assert vis.visibility_bytes_per_pixel() == 8
    # The bound: at most 40% of the G-buffer's bytes per pixel.
    assert vis.visibility_bytes_per_pixel(scene) <= 0.4 * gbuffer_bytes_per_pixel()


def test_visibility_targets_are_the_bytes_reported(gpu):
    scene = ember.demo_scene()
    r = Renderer(64, 36, View(path="visibility"))
    fg, info = r.build(scene)
    sg = info["scene_gpu"]
    fg.compile()
    created = {p.name: p for p in fg.passes}["visibility"].creates
    descs = [fg._resources[i].desc for i in created]
    from ember.graph.resources import FORMAT_BYTES

    assert sorted(d.format for d in descs) == ["depth32float", "r32uint"]
    assert sum(FORMAT_BYTES[d.format] for d in descs) == (
        vis.visibility_bytes_per_pixel(sg)
    )


# -- agreement with the forward path -----------------------------------------------


def test_demo_256_lights_matches_forward(gpu):
    db, frame = _agreement(ember.demo_scene(point_lights=256))
    print(f"visibility vs forward, demo 256 lights {SIZE}: {db:.2f} dB")
    assert db >= MIN_PSNR_DB["demo"]
    assert frame.stats["light_list_overflow"] == 0
    names = [p["name"] for p in frame.passes]
    for name in ("visibility", "visibility_classify", "visibility_resolve"):
        assert name in names


def test_damaged_helmet_matches_forward(gpu):
    # Textured throughout: wrong uv derivatives would pick wrong mip levels.
    scene = ember.load(asset("DamagedHelmet/glTF-Binary/DamagedHelmet.glb"))
    db, _ = _agreement(scene)
    print(f"visibility vs forward, DamagedHelmet {SIZE}: {db:.2f} dB")
    assert db >= MIN_PSNR_DB["damaged_helmet"]


def test_alpha_mask_matches_forward(gpu):
    scene = ember.load(asset("AlphaBlendModeTest/glTF-Binary/AlphaBlendModeTest.glb"))
    db, _ = _agreement(scene)
    print(f"visibility vs forward, AlphaBlendModeTest {SIZE}: {db:.2f} dB")
    assert db >= MIN_PSNR_DB["alpha_blend"]


def _facing_camera(distance=1.0, yfov=0.5, eye_z=1.0):
    return CameraSpec(
        look_at((0, 0, eye_z * distance), (0, 0, 0)),
        Camera(yfov=yfov, znear=0.01),
        "test",
    )


def test_alpha_mask_cuts_out(gpu):
    mat = Material(
        name="cut",
        base_color_factor=(1, 1, 1, 0.2),
        alpha_mode="MASK",
        emissive_factor=(1, 1, 1),
    )
    r = Renderer(8, 8, View(path="visibility", shadows=None, default_lights=False))
    f = r.render(dark_scene(mat), _facing_camera())
    assert np.isinf(f.depth).all()
    assert np.all(f.hdr[..., :3] == 0.0)


def test_emissive_reaches_hdr_exactly(gpu):
    mat = Material(
        name="glow",
        base_color_factor=(0, 0, 0, 1),
        metallic_factor=0,
        emissive_factor=(0.5, 0.25, 1.0),
        emissive_strength=2.0,
    )
    r = Renderer(16, 16, View(path="visibility", shadows=None, default_lights=False))
    f = r.render(dark_scene(mat), _facing_camera())
    np.testing.assert_allclose(f.hdr[8, 8, :3], [1.0, 0.5, 2.0], rtol=1e-3)
    assert f.depth[8, 8] == pytest.approx(1.0, rel=1e-4)
    np.testing.assert_allclose(f.normal[8, 8], [0, 0, 1], atol=1e-3)


def test_back_faces_of_double_sided_materials(gpu):
    """Seen from behind, a double-sided quad is lit on its reversed normal: the
    resolve's winding test must agree with the rasterizer's front_facing."""
    mat = Material(
        name="two-sided",
        base_color_factor=(0.8, 0.7, 0.6, 1),
        metallic_factor=0.0,
        roughness_factor=0.6,
        double_sided=True,
    )
    lamp = Node(
        name="lamp",
        translation=(0.3, 0.2, -0.6),
        light=Light(kind="point", intensity=1.5),
    )
    scene = dark_scene(mat, [lamp])
    cam = _facing_camera(1.5, yfov=1.2, eye_z=-1.0)
    ref, frame = _frames(scene, cam, size=(32, 32), shadows=None, default_lights=False)
    assert ref.hdr[16, 16, :3].max() > 0.05  # lit from this side
    assert psnr(frame.hdr, ref.hdr) >= 100.0  # measured 107 dB: rounding only
    np.testing.assert_allclose(frame.normal[16, 16], [0, 0, -1], atol=1e-3)


def test_normals_aov_matches_forward(gpu):
    ref, frame = _frames(ember.demo_scene())
    covered = np.isfinite(ref.depth)
    np.testing.assert_array_equal(np.isfinite(frame.depth), covered)
    np.testing.assert_allclose(frame.depth[covered], ref.depth[covered], rtol=1e-6)
    err = np.abs(frame.normal - ref.normal).max(axis=-1)
    assert np.percentile(err, 99) < 0.01
    assert (frame.normal[~covered] == 0).all()


def test_without_normals_there_is_no_normals_target(gpu):
    # The path offers normals (a depth-equal pass); nothing reads them here, so
    # the graph culls the pass and allocates no normals texture.
    r = Renderer(64, 36, View(path="visibility", aovs=("hdr",)))
    fg, info = r.build(ember.demo_scene())
    fg.compile()
    culled = {p.name for p in fg.passes if p.culled}
    assert "mesh_normals" in culled
    assert fg.physical_index(info["context"].resources.normals) is None


def test_transparent_sorted_back_to_front(gpu):
    s = Scene(name="blend", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    for name, z, color in (("green", 0.2, (0, 1, 0)), ("red", -0.2, (1, 0, 0))):
        m = Material(
            name=name,
            base_color_factor=(0, 0, 0, 0.5),
            alpha_mode="BLEND",
            emissive_factor=color,
        )
        s.add(
            Node(
                name=name,
                translation=(0, 0, z),
                mesh=Mesh([Primitive(**QUAD, material=m)]),
            )
        )
    r = Renderer(16, 16, View(path="visibility", shadows=None, default_lights=False))
    f = r.render(s, _facing_camera(2.0))
    np.testing.assert_allclose(f.hdr[8, 8, :3], [0.25, 0.5, 0.0], atol=2e-3)


# -- fallbacks ---------------------------------------------------------------------


def test_vertex_pulling_without_primitive_index(gpu, monkeypatch):
    """Without the primitive-index feature the triangle comes from vertex
    pulling; the image is the same."""
    scene = ember.demo_scene(point_lights=32)
    base = Renderer(*SIZE, View(path="visibility")).render(scene)
    monkeypatch.setattr(vis, "_use_primitive_index", lambda rc: False)
    pulled = Renderer(*SIZE, View(path="visibility")).render(scene)
    np.testing.assert_array_equal(pulled.depth, base.depth)
    assert psnr(pulled.hdr, base.hdr) >= 80.0


def test_wide_ids_when_the_split_does_not_fit(gpu, monkeypatch):
    scene = ember.demo_scene(point_lights=32)
    base = Renderer(*SIZE, View(path="visibility")).render(scene)
    packed = vis.scene_id_layout

    def wide(s):
        return vis.IdLayout(packed(s).triangle_bits, True)

    monkeypatch.setattr(vis, "scene_id_layout", wide)
    r = Renderer(*SIZE, View(path="visibility"))
    fg, _ = r.build(scene)
    assert "rg32uint" in {getattr(res.desc, "format", None) for res in fg._resources}
    f = r.render(scene)
    np.testing.assert_array_equal(f.hdr, base.hdr)


def test_cpu_culled_direct_draws_agree(gpu):
    scene = ember.demo_scene(point_lights=32)
    base = Renderer(*SIZE, View(path="visibility")).render(scene)
    r = Renderer(*SIZE, View(path="visibility"))
    r.indirect_draws = r.gpu_culling = False
    f = r.render(scene)
    np.testing.assert_array_equal(f.hdr, base.hdr)
