"""Render-pass merging: a pass declared ``merge_render_pass`` records into the
previous pass's render pass when it draws to the same attachments, with the
same pixels as when it has its own, and only then."""

from __future__ import annotations

import numpy as np
import pytest

from ember.gpu.resources import TextureReadback, make_pool
from ember.graph import FrameGraph, TextureDesc

FULLSCREEN_VS = """
@vertex
fn vs(@builtin(vertex_index) i: u32) -> @builtin(position) vec4f {
    let p = vec2f(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4f(p * 2.0 - 1.0, 0.0, 1.0);
}
"""


def submit(gpu, graph, pool, timer=None):
    enc = gpu.device.create_command_encoder()
    graph.execute(enc, pool, timer=timer)
    gpu.device.queue.submit([enc.finish()])


SIZE = 8
FMT = "rgba8unorm"
DEPTH = "depth32float"

ADD_FS = """
struct Tint { value: vec4f }
@group(0) @binding(0) var<uniform> tint: Tint;
@fragment
fn fs() -> @location(0) vec4f { return tint.value; }
"""

SAMPLE_DEPTH_FS = """
@group(0) @binding(0) var depth: texture_depth_2d;
@fragment
fn fs(@builtin(position) p: vec4f) -> @location(0) vec4f {
    return vec4f(0.0, 0.0, textureLoad(depth, vec2u(p.xy), 0), 0.0);
}
"""


def _pipeline(gpu, fragment, *, depth=None, layout="auto"):
    mod = gpu.device.create_shader_module(code=FULLSCREEN_VS + fragment)
    add = {"operation": "add", "src_factor": "one", "dst_factor": "one"}
    return gpu.device.create_render_pipeline(
        layout=layout,
        vertex={"module": mod, "entry_point": "vs", "buffers": []},
        primitive={"topology": "triangle-list"},
        depth_stencil=depth,
        fragment={
            "module": mod,
            "entry_point": "fs",
            "targets": [{"format": FMT, "blend": {"color": add, "alpha": add}}],
        },
    )


def _tint(gpu, pipe, rgba):
    import wgpu

    buf = gpu.device.create_buffer_with_data(
        data=np.array(rgba, np.float32), usage=wgpu.BufferUsage.UNIFORM
    )
    return gpu.device.create_bind_group(
        layout=pipe.get_bind_group_layout(0),
        entries=[{"binding": 0, "resource": {"buffer": buf}}],
    )


class _Timer:
    """Hands out no queries; records which passes asked for them."""

    def __init__(self):
        self.asked = []

    def timestamp_writes(self, name):
        self.asked.append(name)


def _frame(gpu, *, merge=True, second_load="load", middle=False, encoder_pass=False):
    """``first`` clears and adds red; ``second`` (mergeable) adds green over the
    same target and depth; optionally a plain pass between them, or a mergeable
    pass that copies with the encoder instead of drawing."""
    pool = make_pool(gpu)
    timer = _Timer()
    rb = TextureReadback(gpu, SIZE, SIZE, FMT)
    depth_state = {
        "format": DEPTH,
        "depth_write_enabled": False,
        "depth_compare": "always",
    }
    pipe = _pipeline(gpu, ADD_FS, depth=depth_state)
    red, green, blue = (
        _tint(gpu, pipe, c)
        for c in ((0.2, 0, 0, 0.2), (0, 0.4, 0, 0.2), (0, 0, 0.6, 0.2))
    )
    g = FrameGraph("merge")
    g.merge_render_passes = merge
    desc = TextureDesc(width=SIZE, height=SIZE, format=FMT)
    ddesc = TextureDesc(width=SIZE, height=SIZE, format=DEPTH)

    def draw(ctx, color, depth, bg, load):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(color),
                    "load_op": load,
                    "store_op": "store",
                    "clear_value": (0, 0, 0, 0),
                }
            ],
            depth_stencil_attachment={"view": ctx.view(depth), "depth_read_only": True},
        )
        rp.set_pipeline(pipe)
        rp.set_bind_group(0, bg)
        rp.draw(3)
        rp.end()

    def clear_depth(b):
        return b.write(b.create_texture("depth", ddesc))

    def clear_depth_exec(ctx, d):
        rp = ctx.begin_render_pass(
            color_attachments=[],
            depth_stencil_attachment={
                "view": ctx.view(d),
                "depth_load_op": "clear",
                "depth_store_op": "store",
                "depth_clear_value": 0.5,
            },
        )
        rp.end()

    depth = g.add_pass("depth", clear_depth, clear_depth_exec)

    def first_setup(b):
        b.read(depth, "attachment")
        return b.write(b.create_texture("color", desc))

    color = g.add_pass(
        "first", first_setup, lambda ctx, c: draw(ctx, c, depth, red, "clear")
    )
    if middle:
        # A pass drawing elsewhere ends the first's render pass.

        def mid_setup(b):
            b.read(depth, "attachment")
            b.side_effect()
            return b.write(b.create_texture("other", desc))

        g.add_pass(
            "middle", mid_setup, lambda ctx, c: draw(ctx, c, depth, blue, "clear")
        )
    if encoder_pass:
        # A pass that records with the encoder itself ends the open render pass.
        staging = TextureReadback(gpu, SIZE, SIZE, FMT)

        def copy_setup(b):
            b.read(color, "copy_src")
            b.merge_render_pass()
            b.side_effect()

        def copy_exec(ctx, _):
            ctx.encoder.copy_texture_to_buffer(
                {"texture": ctx.texture(color)},
                {"buffer": staging.buffer, "bytes_per_row": staging.padded},
                (SIZE, SIZE, 1),
            )

        g.add_pass("copy_color", copy_setup, copy_exec)

    def second_setup(b):
        b.read(depth, "attachment")
        b.merge_render_pass()
        return b.write(color)

    color = g.add_pass(
        "second", second_setup, lambda ctx, c: draw(ctx, c, depth, green, second_load)
    )

    def out_setup(b):
        b.read(color, "copy_src")
        b.side_effect()

    def out_exec(ctx, _):
        ctx.encoder.copy_texture_to_buffer(
            {"texture": ctx.texture(color)},
            {"buffer": rb.buffer, "bytes_per_row": rb.padded},
            (SIZE, SIZE, 1),
        )

    g.add_pass("readback", out_setup, out_exec, kind="transfer")
    submit(gpu, g, pool, timer)
    merged = {p["name"]: p["merged_into"] for p in g.stats.passes}
    return rb.read(), merged, g.stats.render_passes_merged, timer.asked


def test_a_pass_merges_into_the_one_before_with_the_same_pixels(gpu):
    img, merged, count, asked = _frame(gpu)
    plain, plain_merged, plain_count, plain_asked = _frame(gpu, merge=False)
    assert merged["second"] == "first" and count == 1
    assert plain_merged["second"] is None and plain_count == 0
    np.testing.assert_array_equal(img, plain)
    assert tuple(img[0, 0]) == (51, 102, 0, 102)
    # The merged pass has no render pass, so no timestamps, of its own.
    assert "second" not in asked and "second" in plain_asked


@pytest.mark.parametrize(
    "case", ["clears", "plain_pass_between", "encoder_between"], ids=str
)
def test_no_merge_where_it_would_change_the_result(gpu, case):
    kw = {
        "clears": {"second_load": "clear"},
        "plain_pass_between": {"middle": True},
        "encoder_between": {"encoder_pass": True},
    }[case]
    img, merged, count, _ = _frame(gpu, **kw)
    plain, *_ = _frame(gpu, merge=False, **kw)
    np.testing.assert_array_equal(img, plain)
    if case == "clears":
        assert tuple(img[0, 0]) == (0, 102, 0, 51)
    assert merged["second"] is None and count == 0


def test_a_pass_sampling_an_attachment_is_not_merged(gpu):
    pool = make_pool(gpu)
    rb = TextureReadback(gpu, SIZE, SIZE, FMT)
    always = {"format": DEPTH, "depth_write_enabled": False, "depth_compare": "always"}
    add_pipe = _pipeline(gpu, ADD_FS, depth=always)
    red = _tint(gpu, add_pipe, (0.2, 0, 0, 1))
    sample_pipe = _pipeline(gpu, SAMPLE_DEPTH_FS, depth=always)
    g = FrameGraph("sampling")
    desc = TextureDesc(width=SIZE, height=SIZE, format=FMT)
    ddesc = TextureDesc(width=SIZE, height=SIZE, format=DEPTH)

    def first_setup(b):
        return (
            b.write(b.create_texture("color", desc)),
            b.write(b.create_texture("depth", ddesc)),
        )

    def first_exec(ctx, out):
        c, d = out
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(c),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0, 0, 0, 0),
                }
            ],
            depth_stencil_attachment={
                "view": ctx.view(d),
                "depth_load_op": "clear",
                "depth_store_op": "store",
                "depth_clear_value": 0.75,
            },
        )
        rp.set_pipeline(add_pipe)
        rp.set_bind_group(0, red)
        rp.end()

    color, depth = g.add_pass("first", first_setup, first_exec)

    def second_setup(b):
        b.sample(depth)
        b.read(depth, "attachment")
        b.merge_render_pass()
        return b.write(color)

    def second_exec(ctx, c):
        bg = gpu.device.create_bind_group(
            layout=sample_pipe.get_bind_group_layout(0),
            entries=[{"binding": 0, "resource": ctx.view(depth)}],
        )
        rp = ctx.begin_render_pass(
            color_attachments=[
                {"view": ctx.view(c), "load_op": "load", "store_op": "store"}
            ],
            depth_stencil_attachment={"view": ctx.view(depth), "depth_read_only": True},
        )
        rp.set_pipeline(sample_pipe)
        rp.set_bind_group(0, bg)
        rp.draw(3)
        rp.end()

    color = g.add_pass("second", second_setup, second_exec)

    def out_setup(b):
        b.read(color, "copy_src")
        b.side_effect()

    g.add_pass(
        "readback",
        out_setup,
        lambda ctx, _: ctx.encoder.copy_texture_to_buffer(
            {"texture": ctx.texture(color)},
            {"buffer": rb.buffer, "bytes_per_row": rb.padded},
            (SIZE, SIZE, 1),
        ),
        kind="transfer",
    )
    submit(gpu, g, pool)
    assert g.stats.render_passes_merged == 0
    assert tuple(rb.read()[0, 0]) == (0, 0, 191, 0)


@pytest.mark.parametrize("path", ["forward", "deferred", "visibility"])
def test_sky_and_transparent_merge_into_the_lighting_pass(gpu, path):
    import ember
    from ember.renderer import Renderer
    from ember.view import View

    scene = ember.demo_scene()
    r = Renderer(96, 54, View(path=path, aovs=()))
    frame = r.render(scene)
    merged = {p["name"]: p["merged_into"] for p in frame.passes}
    lighting = next(
        p["name"]
        for p in frame.passes
        if p["stage"] == "lighting" and p["kind"] == "render"
    )
    assert merged["sky"] == lighting and merged["forward_transparent"] == lighting
    assert frame.graph["render_passes_merged"] == 2
