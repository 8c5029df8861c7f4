"""Frame graphs whose passes run on the real device through ``make_pool``.

Each test declares passes with the builder API, lets the graph allocate physical
wgpu objects from the usage it infers, executes, and checks exact values read back.
"""

from __future__ import annotations

import numpy as np
import pytest
import wgpu

from ember.gpu.resources import GpuTimer, TextureReadback, make_pool, read_texture
from ember.graph import BufferDesc, FrameGraph, TextureDesc

FULLSCREEN_VS = """
@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    let p = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4f(p * 2.0 - 1.0, 0.0, 1.0);
}
"""


def compute_pipeline(gpu, code):
    mod = gpu.device.create_shader_module(code=code)
    return gpu.device.create_compute_pipeline(
        layout="auto", compute={"module": mod, "entry_point": "main"}
    )


def fullscreen_pipeline(gpu, fragment, fmt, sample_count=1):
    mod = gpu.device.create_shader_module(code=FULLSCREEN_VS + fragment)
    return gpu.device.create_render_pipeline(
        layout="auto",
        vertex={"module": mod, "entry_point": "vs", "buffers": []},
        primitive={"topology": "triangle-list"},
        multisample={"count": sample_count},
        fragment={"module": mod, "entry_point": "fs", "targets": [{"format": fmt}]},
    )


def bind(gpu, pipe, *resources):
    entries = [
        {
            "binding": i,
            "resource": {"buffer": r} if isinstance(r, wgpu.GPUBuffer) else r,
        }
        for i, r in enumerate(resources)
    ]
    return gpu.device.create_bind_group(
        layout=pipe.get_bind_group_layout(0), entries=entries
    )


def staging_buffer(gpu, size):
    return gpu.device.create_buffer(
        size=size, usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ
    )


def map_read(buf, dtype):
    buf.map_sync(wgpu.MapMode.READ)
    try:
        return np.frombuffer(buf.read_mapped(), dtype).copy()
    finally:
        buf.unmap()


def color_attachment(view, clear=(0, 0, 0, 0), **extra):
    return {
        "view": view,
        "load_op": "clear",
        "store_op": "store",
        "clear_value": clear,
        **extra,
    }


def draw_fullscreen(ctx, pipe, attachments, bind_group=None):
    rp = ctx.begin_render_pass(color_attachments=attachments)
    rp.set_pipeline(pipe)
    if bind_group is not None:
        rp.set_bind_group(0, bind_group)
    rp.draw(3)
    rp.end()


def submit(gpu, graph, pool, timer=None):
    enc = gpu.device.create_command_encoder()
    graph.execute(enc, pool, timer=timer)
    if timer is not None:
        timer.resolve(enc)
    gpu.device.queue.submit([enc.finish()])


def dispatch(ctx, pipe, bind_group, *groups):
    cp = ctx.begin_compute_pass()
    cp.set_pipeline(pipe)
    cp.set_bind_group(0, bind_group)
    cp.dispatch_workgroups(*groups)
    cp.end()


# -- 1. storage buffers: produce, consume, copy out ------------------------------

LIGHTS = 64

LIGHTS_WGSL = """
@group(0) @binding(0) var<storage, read_write> lights: array<u32>;
@compute @workgroup_size(16)
fn main(@builtin(global_invocation_id) id: vec3u) {
    lights[id.x] = id.x * id.x + 7u;
}
"""

SHADE_WGSL = """
@group(0) @binding(0) var<storage, read> lights: array<u32>;
@group(0) @binding(1) var<storage, read_write> result: array<u32>;
@compute @workgroup_size(16)
fn main(@builtin(global_invocation_id) id: vec3u) {
    let n = arrayLength(&lights);
    result[id.x] = lights[id.x] * 3u + lights[n - 1u - id.x];
}
"""


def test_compute_storage_buffer_chain(gpu):
    pool = make_pool(gpu)
    fill = compute_pipeline(gpu, LIGHTS_WGSL)
    shade = compute_pipeline(gpu, SHADE_WGSL)
    staging = staging_buffer(gpu, 4 * LIGHTS)
    desc = BufferDesc(size=4 * LIGHTS)
    g = FrameGraph("lights")

    def fill_exec(ctx, lights):
        dispatch(ctx, fill, bind(gpu, fill, ctx.buffer(lights)), LIGHTS // 16)

    lights = g.add_pass(
        "light_list",
        lambda b: b.write(b.create_buffer("lights", desc), "storage"),
        fill_exec,
        kind="compute",
    )

    def shade_setup(b):
        b.read(lights, "storage")
        return b.write(b.create_buffer("result", desc), "storage")

    def shade_exec(ctx, result):
        bg = bind(gpu, shade, ctx.buffer(lights), ctx.buffer(result))
        dispatch(ctx, shade, bg, LIGHTS // 16)

    result = g.add_pass("shade", shade_setup, shade_exec, kind="compute")

    def copy_setup(b):
        b.read(result, "copy_src")
        b.side_effect()

    def copy_exec(ctx, _):
        ctx.encoder.copy_buffer_to_buffer(ctx.buffer(result), 0, staging, 0, desc.size)

    g.add_pass("copy_out", copy_setup, copy_exec, kind="transfer")
    g.compile()
    assert g.resource_usage(lights) == {"storage"}
    assert g.resource_usage(result) == {"storage", "copy_src"}
    assert g.physical_index(lights) != g.physical_index(result)
    submit(gpu, g, pool)

    i = np.arange(LIGHTS, dtype=np.uint32)
    light = i * i + 7
    np.testing.assert_array_equal(map_read(staging, np.uint32), light * 3 + light[::-1])
    assert pool.created_total == 2 and pool.live_buffers == 2


# -- 2. 3d storage texture: compute write, textureLoad read ------------------------

VOL = (8, 8, 4)

VOLUME_WRITE_WGSL = """
@group(0) @binding(0) var vol: texture_storage_3d<{fmt}, write>;
@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) id: vec3u) {{
    let v = f32(id.x + 10u * id.y + 100u * id.z);
    textureStore(vol, id, vec4f(v, 0.5, 0.25, 1.0));
}}
"""

VOLUME_READ_WGSL = """
@group(0) @binding(0) var vol: texture_3d<f32>;
@group(0) @binding(1) var<storage, read_write> out: array<f32>;
@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) id: vec3u) {
    let t = textureLoad(vol, id, 0);
    out[id.x + 8u * (id.y + 8u * id.z)] = t.x + t.y + t.z + t.w;
}
"""


@pytest.mark.parametrize("fmt", ["r32float", "rgba16float"])
def test_3d_storage_texture_write_then_load(gpu, fmt):
    pool = make_pool(gpu)
    write = compute_pipeline(gpu, VOLUME_WRITE_WGSL.format(fmt=fmt))
    read = compute_pipeline(gpu, VOLUME_READ_WGSL)
    count = VOL[0] * VOL[1] * VOL[2]
    staging = staging_buffer(gpu, 4 * count)
    vol_desc = TextureDesc(
        width=VOL[0],
        height=VOL[1],
        depth_or_array_layers=VOL[2],
        format=fmt,
        dimension="3d",
    )
    g = FrameGraph("volume")

    def write_exec(ctx, vol):
        tex = ctx.texture(vol)
        assert tex.dimension == "3d" and tex.size == VOL
        dispatch(ctx, write, bind(gpu, write, ctx.view(vol)), 1, 1, VOL[2])

    vol = g.add_pass(
        "froxel_fill",
        lambda b: b.write(b.create_texture("froxels", vol_desc), "storage"),
        write_exec,
        kind="compute",
    )

    def read_setup(b):
        b.sample(vol)
        return b.write(
            b.create_buffer("samples", BufferDesc(size=4 * count)), "storage"
        )

    def read_exec(ctx, out):
        bg = bind(gpu, read, ctx.view(vol), ctx.buffer(out))
        dispatch(ctx, read, bg, 1, 1, VOL[2])

    out = g.add_pass("froxel_read", read_setup, read_exec, kind="compute")

    def copy_setup(b):
        b.read(out, "copy_src")
        b.side_effect()

    def copy_exec(ctx, _):
        ctx.encoder.copy_buffer_to_buffer(ctx.buffer(out), 0, staging, 0, 4 * count)

    g.add_pass("copy_out", copy_setup, copy_exec, kind="transfer")
    g.compile()
    assert g.resource_usage(vol) == {"storage_binding", "texture_binding"}
    submit(gpu, g, pool)

    z, y, x = np.meshgrid(*(np.arange(n) for n in VOL[::-1]), indexing="ij")
    value = (x + 10 * y + 100 * z).astype(np.float32)
    # r32float stores only red; the missing channels read back as (0, 0, 1).
    extra = 1.75 if fmt == "rgba16float" else 1.0
    np.testing.assert_array_equal(map_read(staging, np.float32), value.ravel() + extra)


# -- 3. 2d-array target: one graph pass, one sub-pass per layer, timed -------------

LAYERS = 4
ARRAY_SIZE = 16


class CountingTimer(GpuTimer):
    """A real timer that also records what it handed to each sub-pass."""

    def __init__(self, ctx):
        super().__init__(ctx)
        self.handed = []

    def timestamp_writes(self, pass_name):
        writes = super().timestamp_writes(pass_name)
        self.handed.append((pass_name, writes))
        return writes


@pytest.mark.parametrize("fmt", ["rgba8unorm", "depth32float"])
def test_array_layers_rendered_in_one_pass_with_timer(gpu, fmt):
    pool = make_pool(gpu)
    timer = CountingTimer(gpu)
    timer.begin_frame()
    desc = TextureDesc(
        width=ARRAY_SIZE,
        height=ARRAY_SIZE,
        depth_or_array_layers=LAYERS,
        format=fmt,
    )
    readbacks = [TextureReadback(gpu, ARRAY_SIZE, ARRAY_SIZE, fmt) for _ in range(4)]
    depth = fmt.startswith("depth")
    values = [0.125, 0.25, 0.5, 1.0]
    colors = [(i * 40 + 10, 200 - i * 30, i * 17, 255) for i in range(LAYERS)]
    g = FrameGraph("cascades")

    def cascade_exec(ctx, arr):
        assert ctx.texture(arr).size == (ARRAY_SIZE, ARRAY_SIZE, LAYERS)
        for layer in range(LAYERS):
            view = ctx.view(
                arr, dimension="2d", base_array_layer=layer, array_layer_count=1
            )
            if depth:
                rp = ctx.begin_render_pass(
                    color_attachments=[],
                    depth_stencil_attachment={
                        "view": view,
                        "depth_load_op": "clear",
                        "depth_store_op": "store",
                        "depth_clear_value": values[layer],
                    },
                )
            else:
                clear = tuple(c / 255 for c in colors[layer])
                rp = ctx.begin_render_pass(
                    color_attachments=[color_attachment(view, clear)]
                )
            rp.end()

    arr = g.add_pass(
        "shadow_cascades",
        lambda b: b.write(b.create_texture("cascades", desc)),
        cascade_exec,
    )

    def copy_setup(b):
        b.read(arr, "copy_src")
        b.side_effect()

    def copy_exec(ctx, _):
        tex = ctx.texture(arr)
        aspect = "depth-only" if depth else "all"
        for layer, rb in enumerate(readbacks):
            ctx.encoder.copy_texture_to_buffer(
                {"texture": tex, "origin": (0, 0, layer), "aspect": aspect},
                {"buffer": rb.buffer, "bytes_per_row": rb.padded},
                (ARRAY_SIZE, ARRAY_SIZE, 1),
            )

    g.add_pass("copy_layers", copy_setup, copy_exec, kind="transfer")
    submit(gpu, g, pool, timer)

    for layer, rb in enumerate(readbacks):
        img = rb.read()
        if depth:
            assert np.all(img == np.float32(values[layer])), layer
        else:
            assert np.all(img == np.array(colors[layer], np.uint8)), layer
    # Four distinct single-layer views, cached by the pool.
    assert pool.views_created == LAYERS
    assert [name for name, _ in timer.handed] == ["shadow_cascades"] * LAYERS
    if gpu.has_timestamps:
        begins = [w["beginning_of_pass_write_index"] for _, w in timer.handed]
        assert begins == [0, 2, 4, 6]
        times = timer.read()
        assert set(times) == {"shadow_cascades"}
        assert isinstance(times["shadow_cascades"], float)
        assert times["shadow_cascades"] >= 0.0
    else:
        assert timer.read() == {}


# -- 4. multisampled target resolved in the same render pass -----------------------

MSAA_SIZE = 16
CONSTANT_FS = """
@fragment
fn fs() -> @location(0) vec4f {
    return vec4f(51.0, 102.0, 153.0, 204.0) / 255.0;
}
"""


def test_msaa_target_resolved_in_same_pass(gpu):
    pool = make_pool(gpu)
    pipe = fullscreen_pipeline(gpu, CONSTANT_FS, "rgba8unorm", sample_count=4)
    rb = TextureReadback(gpu, MSAA_SIZE, MSAA_SIZE, "rgba8unorm")
    ms_desc = TextureDesc(
        width=MSAA_SIZE, height=MSAA_SIZE, format="rgba8unorm", sample_count=4
    )
    res_desc = TextureDesc(width=MSAA_SIZE, height=MSAA_SIZE, format="rgba8unorm")
    g = FrameGraph("msaa")

    def draw_setup(b):
        ms = b.write(b.create_texture("color_ms", ms_desc))
        return ms, b.write(b.create_texture("color", res_desc))

    def draw_exec(ctx, data):
        ms, resolved = data
        assert ctx.texture(ms).sample_count == 4
        assert ctx.texture(resolved).sample_count == 1
        att = color_attachment(
            ctx.view(ms), resolve_target=ctx.view(resolved), store_op="discard"
        )
        draw_fullscreen(ctx, pipe, [att])

    ms, resolved = g.add_pass("forward_msaa", draw_setup, draw_exec)

    def copy_setup(b):
        b.read(resolved, "copy_src")
        b.side_effect()

    g.add_pass(
        "readback",
        copy_setup,
        lambda ctx, _: rb.record(ctx.encoder, ctx.texture(resolved)),
        kind="transfer",
    )
    g.compile()
    assert g.resource_usage(ms) == {"render_attachment"}
    assert g.resource_usage(resolved) == {"render_attachment", "copy_src"}
    submit(gpu, g, pool)

    img = rb.read()
    assert img.shape == (MSAA_SIZE, MSAA_SIZE, 4)
    assert np.all(img == np.array([51, 102, 153, 204], np.uint8))


# -- 5. imported persistent history across frames ----------------------------------

HIST = 8
HIST_DESC = TextureDesc(width=HIST, height=HIST, format="rgba8unorm")
ACCUMULATE_FS = """
@group(0) @binding(0) var history: texture_2d<f32>;
@fragment
fn fs(@builtin(position) pos: vec4f) -> @location(0) vec4f {
    let h = textureLoad(history, vec2i(pos.xy), 0);
    return vec4f(h.r + 16.0 / 255.0, h.g + 1.0 / 255.0, h.b, 1.0);
}
"""


def build_taa_frame(gpu, history_tex, pipe, rb):
    g = FrameGraph("taa")
    history = g.import_texture("history", history_tex, HIST_DESC)

    def resolve_setup(b):
        b.sample(history)
        return b.write(b.create_texture("taa_out", HIST_DESC))

    def resolve_exec(ctx, out):
        assert ctx.texture(history) is history_tex
        bg = bind(gpu, pipe, ctx.view(history))
        draw_fullscreen(ctx, pipe, [color_attachment(ctx.view(out))], bg)

    out = g.add_pass("taa_resolve", resolve_setup, resolve_exec)

    def update_setup(b):
        b.read(out, "copy_src")
        b.write(history, "copy_dst")

    def update_exec(ctx, _):
        ctx.encoder.copy_texture_to_texture(
            {"texture": ctx.texture(out)},
            {"texture": ctx.texture(history)},
            (HIST, HIST, 1),
        )

    # Writing an imported texture keeps the pass alive without a side effect.
    g.add_pass("history_update", update_setup, update_exec, kind="transfer")

    def copy_setup(b):
        b.read(out, "copy_src")
        b.side_effect()

    g.add_pass(
        "readback",
        copy_setup,
        lambda ctx, _: rb.record(ctx.encoder, ctx.texture(out)),
        kind="transfer",
    )
    return g


def test_imported_history_carries_between_frames(gpu):
    pool = make_pool(gpu)
    pipe = fullscreen_pipeline(gpu, ACCUMULATE_FS, "rgba8unorm")
    rb = TextureReadback(gpu, HIST, HIST, "rgba8unorm")
    history_tex = gpu.device.create_texture(
        size=(HIST, HIST, 1),
        format="rgba8unorm",
        usage=wgpu.TextureUsage.TEXTURE_BINDING
        | wgpu.TextureUsage.COPY_DST
        | wgpu.TextureUsage.COPY_SRC,
    )
    start = np.zeros((HIST, HIST, 4), np.uint8)
    start[..., 2] = np.arange(HIST, dtype=np.uint8)[None, :] * 3
    gpu.device.queue.write_texture(
        {"texture": history_tex},
        start,
        {"bytes_per_row": HIST * 4, "rows_per_image": HIST},
        (HIST, HIST, 1),
    )

    for frame in (1, 2, 3):
        g = build_taa_frame(gpu, history_tex, pipe, rb)
        g.compile()
        assert [p.culled for p in g.passes] == [False, False, False]
        submit(gpu, g, pool)
        expected = start.copy()
        expected[..., 0] = 16 * frame
        expected[..., 1] = frame
        expected[..., 3] = 255
        np.testing.assert_array_equal(rb.read(), expected)
        hist = read_texture(gpu, history_tex, HIST, HIST, "rgba8unorm")
        np.testing.assert_array_equal(hist, expected)
    assert pool.created_total == 1


# -- 6. half resolution, aliasing and a steady pool --------------------------------

W, H = 32, 16
FULL = TextureDesc(width=W, height=H, format="rgba8unorm")
HALF = TextureDesc(width=W // 2, height=H // 2, format="rgba8unorm")
DOWN_FS = """
@group(0) @binding(0) var src: texture_2d<f32>;
@fragment
fn fs(@builtin(position) pos: vec4f) -> @location(0) vec4f {
    return textureLoad(src, vec2i(pos.xy) * 2, 0).bgra;
}
"""
UP_FS = """
@group(0) @binding(0) var src: texture_2d<f32>;
@fragment
fn fs(@builtin(position) pos: vec4f) -> @location(0) vec4f {
    let x = vec2i(pos.xy);
    return textureLoad(src, x / 2, 0) * f32(1 + (x.x & 1)) * 0.5;
}
"""


def build_half_res_frame(gpu, pipes, rb, frame, seen):
    down, up = pipes
    g = FrameGraph("halfres")
    color = (frame * 10, 100, 200, 128)

    def scene_exec(ctx, full):
        seen.setdefault("scene", []).append(ctx.texture(full))
        clear = tuple(c / 255 for c in color)
        rp = ctx.begin_render_pass(
            color_attachments=[color_attachment(ctx.view(full), clear)]
        )
        rp.end()

    full_a = g.add_pass(
        "scene",
        lambda b: b.write(b.create_texture("scene_color", FULL)),
        scene_exec,
    )

    def down_setup(b):
        b.sample(full_a)
        return b.write(b.create_texture("half", HALF))

    def down_exec(ctx, half):
        tex = ctx.texture(half)
        assert tex.size == (W // 2, H // 2, 1)
        assert ctx.desc(half) == HALF
        bg = bind(gpu, down, ctx.view(full_a))
        draw_fullscreen(ctx, down, [color_attachment(ctx.view(half))], bg)

    half = g.add_pass("downsample", down_setup, down_exec)

    def up_setup(b):
        b.sample(half)
        return b.write(b.create_texture("upsampled", FULL))

    def up_exec(ctx, full):
        seen.setdefault("upsample", []).append(ctx.texture(full))
        bg = bind(gpu, up, ctx.view(half))
        draw_fullscreen(ctx, up, [color_attachment(ctx.view(full))], bg)

    full_b = g.add_pass("upsample", up_setup, up_exec)

    def copy_setup(b):
        b.read(full_b, "copy_src")
        b.side_effect()

    g.add_pass(
        "readback",
        copy_setup,
        lambda ctx, _: rb.record(ctx.encoder, ctx.texture(full_b)),
        kind="transfer",
    )
    return g, (full_a, half, full_b), color


def test_half_res_aliasing_and_steady_pool(gpu):
    pool = make_pool(gpu)
    pipes = (
        fullscreen_pipeline(gpu, DOWN_FS, "rgba8unorm"),
        fullscreen_pipeline(gpu, UP_FS, "rgba8unorm"),
    )
    rb = TextureReadback(gpu, W, H, "rgba8unorm")
    seen: dict[str, list] = {}
    created = None
    for frame in range(5):
        g, (full_a, half, full_b), color = build_half_res_frame(
            gpu, pipes, rb, frame, seen
        )
        g.compile()
        assert g.physical_index(full_a) == g.physical_index(full_b)
        assert g.physical_index(half) != g.physical_index(full_a)
        assert g.stats.textures_requested == 3
        assert g.stats.textures_allocated == 2
        assert g.stats.bytes_allocated == FULL.byte_size() + HALF.byte_size()
        submit(gpu, g, pool)

        # Same object in both passes of this frame, and the same across frames.
        assert seen["scene"][-1] is seen["upsample"][-1]
        assert seen["scene"][-1] is seen["scene"][0]
        if created is None:
            created = pool.created_total
            assert created == 2
        assert pool.created_total == created
        assert pool.live_textures == 2 and pool.destroyed_total == 0

        swizzled = np.array([color[2], color[1], color[0], color[3]], np.float64)
        odd = np.round(swizzled).astype(np.uint8)
        even = np.round(swizzled * 0.5).astype(np.uint8)
        expected = np.empty((H, W, 4), np.uint8)
        expected[:, 0::2] = even
        expected[:, 1::2] = odd
        np.testing.assert_array_equal(rb.read(), expected)
