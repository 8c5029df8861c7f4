"""The deferred path: G-buffer layout and packing, agreement with forward."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import wgpu

from ember.graph import FORMAT_BYTES
from ember.paths import deferred
from ember.paths.common import look_at
from ember.paths.deferred import (
    GBUFFER_LAYOUT,
    gbuffer_bytes_per_pixel,
    gbuffer_layout,
)
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Light, Material, Mesh, Node, Primitive, Scene
from ember.view import View

from ..conftest import asset
from .helpers import QUAD, dark_scene, facing_camera, psnr

#: HDR PSNR floors against forward (peak 1.0), dB: 1 dB under lavapipe's
#: measurements (room for another adapter's rounding of the G-buffer
#: encodings): the demo with 64 lights 54.7, DamagedHelmet 61.0, and 58.9
#: with the rgba16float emissive fallback.
PSNR_MIN_DB = {"demo": 53.7, "helmet": 60.0, "fallback": 57.9}


def relative_error_p99(reference: np.ndarray, image: np.ndarray) -> float:
    """99th percentile over pixels of the largest channel difference relative to
    the reference's largest channel (floored at 0.05, so black pixels count in
    absolute terms)."""
    a = reference[..., :3].astype(np.float64)
    b = image[..., :3].astype(np.float64)
    rel = np.abs(a - b).max(axis=-1) / np.maximum(a.max(axis=-1), 0.05)
    return float(np.percentile(rel, 99))


def _render_both(scene, width=160, height=90, camera=None, ctx=None):
    fwd = Renderer(width, height, View(path="forward")).render(scene, camera)
    dfr = Renderer(width, height, View(path="deferred"), ctx=ctx).render(scene, camera)
    return fwd, dfr


# -- layout (no GPU) -----------------------------------------------------------


def test_layout_bytes_match_formats():
    for name, fmt, _contents, size in GBUFFER_LAYOUT:
        assert FORMAT_BYTES[fmt] == size, name
    assert [n for n, *_ in GBUFFER_LAYOUT] == ["gb0", "gb1", "gb2", "gb3", "depth"]
    assert GBUFFER_LAYOUT[-1][1] == "depth32float"
    assert (
        gbuffer_bytes_per_pixel()
        == sum(FORMAT_BYTES[f] for _, f, _, _ in GBUFFER_LAYOUT)
        == 28
    )


#: WebGPU's render-target pixel byte cost and alignment of the G-buffer's
#: formats (the specification's "Plain color formats" table), which
#: maxColorAttachmentBytesPerSample (32 by default) bounds.
_TARGET_COST = {
    "rgba8unorm-srgb": (8, 1),
    "rg32uint": (8, 4),
    "rg11b10ufloat": (8, 4),
    "rgba16float": (8, 2),
}


@pytest.mark.parametrize("renderable", [True, False])
def test_layout_fits_webgpu_default_attachment_bytes(renderable):
    feats = {"rg11b10ufloat-renderable"} if renderable else set()
    layout = gbuffer_layout(SimpleNamespace(features=frozenset(feats)))
    total = 0
    for name, fmt, _contents, _size in layout:
        if name == "depth":
            continue
        cost, align = _TARGET_COST[fmt]
        total = -(-total // align) * align + cost
    assert total <= 32


def test_layout_falls_back_without_rg11b10_rendering():
    with_it = SimpleNamespace(features=frozenset({"rg11b10ufloat-renderable"}))
    without = SimpleNamespace(features=frozenset())
    assert gbuffer_layout(with_it) == GBUFFER_LAYOUT
    fallback = gbuffer_layout(without)
    assert dict((n, f) for n, f, _, _ in fallback)["gb3"] == "rgba16float"
    for name, fmt, _contents, size in fallback:
        assert FORMAT_BYTES[fmt] == size, name
    assert gbuffer_bytes_per_pixel(with_it) == 28
    assert gbuffer_bytes_per_pixel(without) == 32


def test_layout_table_in_docstring_matches_constant():
    doc = deferred.__doc__
    rows = {
        line.split()[0]: line.split()[1]
        for line in doc.splitlines()
        if line.split() and line.split()[0] in {n for n, *_ in GBUFFER_LAYOUT}
    }
    assert rows == {n: f for n, f, _, _ in GBUFFER_LAYOUT}


# -- shaders -------------------------------------------------------------------


_ENCODE_WGSL = """
#include <common/gbuffer.wgsl>
@group(2) @binding(0) var<storage, read> dirs: array<vec4f>;

@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    let p = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4f(p * 2.0 - 1.0, 0.0, 1.0);
}

@fragment
fn fs(@builtin(position) pos: vec4f) -> GBufferOut {
    let d = dirs[u32(pos.y) * {{WIDTH}}u + u32(pos.x)];
    return gbuffer_encode(vec3f(0.5), 0.25, d.w, 1.0, vec3f(0.0), d.xyz, d.xyz,
                          vec3f(0.04), 1.0, 1.0, 1.0 - d.w, -d.xyz);
}
"""

_DECODE_WGSL = """
#include <common/gbuffer.wgsl>
@group(2) @binding(0) var gb1: texture_2d<u32>;
@group(2) @binding(1) var gb2: texture_2d<u32>;
@group(2) @binding(2) var<storage, read_write> out: array<vec4f>;

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3u) {
    let t1 = textureLoad(gb1, id.xy, 0).xy;
    let t2 = textureLoad(gb2, id.xy, 0).xy;
    let i = 3u * (id.y * {{WIDTH}}u + id.x);
    out[i] = vec4f(gbuffer_normal(t1), gbuffer_roughness(t1));
    out[i + 1u] = vec4f(gbuffer_geometric_normal(t2), select(0.0, 1.0,
                        gbuffer_covered(t1)));
    // The clearcoat's normal and roughness, in gb1's second word.
    let coat = unpack_unorm10x3(t1.y);
    out[i + 2u] = vec4f(oct_decode(coat.xy * 2.0 - 1.0), coat.z);
}
"""


def _unit_vectors(n_random: int) -> np.ndarray:
    special = [
        [x, y, z]
        for x in (-1, 0, 1)
        for y in (-1, 0, 1)
        for z in (-1, 0, 1)
        if (x, y, z) != (0, 0, 0)
    ]
    # Near the poles and on the fold of the lower hemisphere (z just below 0).
    special += [
        [1e-4, 2e-4, 1],
        [3e-4, -1e-4, -1],
        [0.6, 0.8, -1e-4],
        [0.3, -0.7, 1e-4],
    ]
    rng = np.random.default_rng(7)
    v = np.concatenate([np.array(special, np.float64), rng.normal(size=(n_random, 3))])
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_octahedral_round_trip_within_quantization_bound(gpu, record_property):
    from ember.gpu.shaders import compose

    w, h = 64, 16
    dirs = _unit_vectors(w * h - 30)
    assert len(dirs) == w * h
    rough = np.linspace(0.0, 1.0, w * h)
    data = np.concatenate([dirs, rough[:, None]], axis=1).astype(np.float32)
    dev = gpu.device
    formats = [f for n, f, _, _ in gbuffer_layout(gpu) if n != "depth"]
    targets = [
        dev.create_texture(
            size=(w, h, 1),
            format=f,
            usage=wgpu.TextureUsage.RENDER_ATTACHMENT
            | wgpu.TextureUsage.TEXTURE_BINDING,
        )
        for f in formats
    ]
    dir_buf = dev.create_buffer_with_data(data=data, usage=wgpu.BufferUsage.STORAGE)
    out_buf = dev.create_buffer(
        size=w * h * 48, usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC
    )
    enc_mod = dev.create_shader_module(code=compose(_ENCODE_WGSL, {"WIDTH": w}))
    draw = dev.create_render_pipeline(
        layout="auto",
        vertex={"module": enc_mod, "entry_point": "vs"},
        fragment={
            "module": enc_mod,
            "entry_point": "fs",
            "targets": [{"format": f} for f in formats],
        },
    )
    dec_mod = dev.create_shader_module(code=compose(_DECODE_WGSL, {"WIDTH": w}))
    decode = dev.create_compute_pipeline(
        layout="auto", compute={"module": dec_mod, "entry_point": "main"}
    )
    enc = dev.create_command_encoder()
    rp = enc.begin_render_pass(
        color_attachments=[
            {"view": t.create_view(), "load_op": "clear", "store_op": "store"}
            for t in targets
        ]
    )
    rp.set_pipeline(draw)
    rp.set_bind_group(
        2,
        dev.create_bind_group(
            layout=draw.get_bind_group_layout(2),
            entries=[{"binding": 0, "resource": {"buffer": dir_buf}}],
        ),
    )
    rp.draw(3)
    rp.end()
    cp = enc.begin_compute_pass()
    cp.set_pipeline(decode)
    cp.set_bind_group(
        2,
        dev.create_bind_group(
            layout=decode.get_bind_group_layout(2),
            entries=[
                {"binding": 0, "resource": targets[1].create_view()},
                {"binding": 1, "resource": targets[2].create_view()},
                {"binding": 2, "resource": {"buffer": out_buf}},
            ],
        ),
    )
    cp.dispatch_workgroups(w // 8, h // 8)
    cp.end()
    dev.queue.submit([enc.finish()])
    out = np.frombuffer(dev.queue.read_buffer(out_buf), np.float32).reshape(-1, 3, 4)
    shading, geometric, coat = out[:, 0], out[:, 1], out[:, 2]

    def angle(a):
        return np.arccos(np.clip((a[:, :3] * dirs).sum(axis=1), -1.0, 1.0))

    # Half a quantization step in each encoded axis moves the octahedron point
    # by at most sqrt(6) half-steps, and the sphere point by 1/|p| <= sqrt(3)
    # times that: sqrt(18) / (2^bits - 1) rad.
    err10 = angle(shading)
    err8 = angle(geometric)
    # The coat was written with the opposite normal and 1 - roughness.
    err_coat = angle(-coat)
    assert err_coat.max() <= np.sqrt(18) / 1023 + 2e-4, np.degrees(err_coat.max())
    np.testing.assert_allclose(coat[:, 3], 1 - rough, atol=0.5 / 1023 + 1e-6)
    record_property("max_error_10bit_deg", float(np.degrees(err10.max())))
    record_property("max_error_8bit_deg", float(np.degrees(err8.max())))
    tol = 2e-4  # float32 arccos near 1
    assert err10.max() <= np.sqrt(18) / 1023 + tol, np.degrees(err10.max())
    assert err8.max() <= np.sqrt(18) / 255 + tol, np.degrees(err8.max())
    # 20 bits must be much better than 16: the 10-bit target really is used.
    assert err10.max() < np.sqrt(18) / 255 / 3
    np.testing.assert_allclose(np.linalg.norm(shading[:, :3], axis=1), 1, atol=1e-5)
    np.testing.assert_allclose(shading[:, 3], rough, atol=0.5 / 1023 + 1e-6)
    assert (geometric[:, 3] == 1.0).all()  # coverage flag


# -- the path --------------------------------------------------------------------


def test_passes_and_no_prepass(gpu):
    import ember

    scene = ember.demo_scene()
    f = Renderer(64, 36, View(path="deferred")).render(scene)
    names = [p["name"] for p in f.passes]
    for n in (
        "shadow_map",
        "gbuffer",
        "gbuffer_normals",
        "deferred_lighting",
        "forward_transparent",
    ):
        assert n in names
    assert "depth_prepass" not in names
    assert names.index("gbuffer") < names.index("deferred_lighting")
    assert names.index("deferred_lighting") < names.index("forward_transparent")
    g = Renderer(64, 36, View(path="deferred", aovs=("hdr",))).render(scene)
    assert "gbuffer_normals" not in [p["name"] for p in g.passes]
    assert g.normal is None


def test_emissive_reaches_hdr_exactly(gpu):
    # 1, 0.5 and 2 are exact in rg11b10ufloat.
    mat = Material(
        name="glow",
        base_color_factor=(0, 0, 0, 1),
        metallic_factor=0,
        emissive_factor=(0.5, 0.25, 1.0),
        emissive_strength=2.0,
    )
    r = Renderer(16, 16, View(path="deferred", shadows=None, default_lights=False))
    f = r.render(dark_scene(mat), facing_camera())
    np.testing.assert_allclose(f.hdr[8, 8, :3], [1.0, 0.5, 2.0], rtol=1e-3)
    assert f.depth[8, 8] == pytest.approx(1.0, rel=1e-4)
    np.testing.assert_allclose(f.normal[8, 8], [0, 0, 1], atol=2e-3)


def test_point_light_inverse_square(gpu):
    d, intensity = 0.5, 2.0
    mat = Material(
        name="white",
        base_color_factor=(1, 1, 1, 1),
        metallic_factor=0.0,
        roughness_factor=1.0,
    )
    light = Node(
        name="lamp",
        translation=(0, 0, d),
        light=Light(kind="point", intensity=intensity),
    )
    r = Renderer(16, 16, View(path="deferred", shadows=None, default_lights=False))
    f = r.render(dark_scene(mat, [light]), facing_camera(1.0, yfov=0.05))
    expected = (1.0 / np.pi + 0.04 / (4 * np.pi)) * intensity / d**2
    np.testing.assert_allclose(f.hdr[8, 8, :3], expected, rtol=2e-3)


def test_back_face_of_double_sided_material(gpu):
    # Seen from behind, a double-sided quad faces the viewer with the reversed
    # normal: lit head-on by a lamp on the viewer's side, as the front would be.
    d, intensity = 0.5, 2.0
    mat = Material(
        name="white-2s",
        metallic_factor=0.0,
        roughness_factor=1.0,
        double_sided=True,
    )
    light = Node(
        name="lamp",
        translation=(0, 0, -d),
        light=Light(kind="point", intensity=intensity),
    )
    camera = CameraSpec(
        look_at((0, 0, -1.0), (0, 0, 0)), Camera(yfov=0.05, znear=0.01), "behind"
    )
    r = Renderer(16, 16, View(path="deferred", shadows=None, default_lights=False))
    f = r.render(dark_scene(mat, [light]), camera)
    expected = (1.0 / np.pi + 0.04 / (4 * np.pi)) * intensity / d**2
    np.testing.assert_allclose(f.hdr[8, 8, :3], expected, rtol=2e-3)
    np.testing.assert_allclose(f.normal[8, 8], [0, 0, -1], atol=2e-3)


def test_transparent_blended_over_deferred(gpu):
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
    r = Renderer(16, 16, View(path="deferred", shadows=None, default_lights=False))
    f = r.render(s, facing_camera(2.0))
    np.testing.assert_allclose(f.hdr[8, 8, :3], [0.25, 0.5, 0.0], atol=2e-3)


@pytest.fixture(scope="module")
def demo_pair(gpu):
    import ember

    return _render_both(ember.demo_scene(point_lights=64))


def test_demo_matches_forward(demo_pair, record_property):
    fwd, dfr = demo_pair
    db = psnr(dfr.hdr, fwd.hdr)
    record_property("psnr_db", db)
    assert db >= PSNR_MIN_DB["demo"], f"deferred vs forward: {db:.1f} dB"
    # The PSNR is a mean; also bound the error pixel by pixel.
    rel = relative_error_p99(fwd.hdr, dfr.hdr)
    record_property("relative_error_p99", rel)
    assert rel <= 0.03, rel
    # Same vertex shader and depth test: the same depth, and the same sky.
    sky = np.isinf(fwd.depth)
    assert sky.any() and (~sky).any()
    np.testing.assert_array_equal(np.isinf(dfr.depth), sky)
    np.testing.assert_allclose(dfr.depth[~sky], fwd.depth[~sky], rtol=1e-5)
    np.testing.assert_array_equal(dfr.hdr[sky], fwd.hdr[sky])


def test_normals_aov_matches_forward(demo_pair):
    fwd, dfr = demo_pair
    covered = np.isfinite(fwd.depth)
    assert (np.abs(fwd.normal[~covered]) == 0).all()
    assert (np.abs(dfr.normal[~covered]) == 0).all()
    err = np.abs(dfr.normal[covered] - fwd.normal[covered]).max()
    assert err <= 0.02, err


def test_helmet_matches_forward(gpu, record_property):
    import ember

    scene = ember.load(asset("DamagedHelmet/glTF-Binary/DamagedHelmet.glb"))
    fwd, dfr = _render_both(scene)
    db = psnr(dfr.hdr, fwd.hdr)
    record_property("psnr_db", db)
    assert db >= PSNR_MIN_DB["helmet"], f"deferred vs forward: {db:.1f} dB"
    assert relative_error_p99(fwd.hdr, dfr.hdr) <= 0.03
    covered = np.isfinite(fwd.depth)
    err = np.abs(dfr.normal[covered] - fwd.normal[covered]).max()
    assert err <= 0.02, err


def test_emissive_fallback_format_matches_forward(gpu):
    """On a device without rg11b10ufloat rendering, gb3 is rgba16float."""
    import ember
    from ember.gpu.context import GpuContext

    if "rg11b10ufloat-renderable" not in gpu.features:
        pytest.skip("the shared device already uses the fallback")
    features = [f for f in gpu.features if f != "rg11b10ufloat-renderable"]
    dev = gpu.adapter.request_device_sync(
        label="no-rg11b10", required_features=features
    )
    ctx = GpuContext(
        adapter=gpu.adapter,
        device=dev,
        info=dict(gpu.info),
        features=frozenset(dev.features),
        limits=dict(dev.limits),
    )
    assert gbuffer_bytes_per_pixel(ctx) == 32
    scene = ember.load(asset("DamagedHelmet/glTF-Binary/DamagedHelmet.glb"))
    fwd, dfr = _render_both(scene, 96, 54, ctx=ctx)
    assert psnr(dfr.hdr, fwd.hdr) >= PSNR_MIN_DB["fallback"]
