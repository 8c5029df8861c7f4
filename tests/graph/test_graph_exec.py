"""Execution against fake GPU objects: pool reuse, views, timers, feature passes."""

from __future__ import annotations

import pytest

from ember.graph import (
    BufferDesc,
    FrameGraph,
    GraphError,
    PassContext,
    ResourcePool,
    TextureDesc,
)


class FakeTexture:
    def __init__(self, desc, usage, label):
        self.desc, self.usage, self.label = desc, usage, label
        self.views = []

    def create_view(self, **kwargs):
        self.views.append(kwargs)
        return ("view", id(self), tuple(sorted(kwargs.items())))


class FakeBuffer:
    def __init__(self, desc, usage, label):
        self.desc, self.usage, self.label = desc, usage, label


class FakeEncoder:
    def __init__(self):
        self.calls = []

    def begin_render_pass(self, **kwargs):
        self.calls.append(("render", kwargs))
        return kwargs

    def begin_compute_pass(self, **kwargs):
        self.calls.append(("compute", kwargs))
        return kwargs


class FakeTimer:
    def __init__(self):
        self.asked = []

    def timestamp_writes(self, pass_name):
        self.asked.append(pass_name)
        return {"query_set": "qs", "index": len(self.asked) - 1}


def make_pool(max_idle_frames=4):
    destroyed = []
    pool = ResourcePool(FakeTexture, FakeBuffer, destroyed.append, max_idle_frames)
    return pool, destroyed


HDR = TextureDesc(width=64, height=32, format="rgba16float")
HALF = TextureDesc(width=32, height=16, format="rgba16float")
SWAP = TextureDesc(width=64, height=32, format="bgra8unorm")


def build_frame(with_bloom=True):
    """A small frame: lighting -> (half-res bloom) -> tonemap into the swapchain."""
    g = FrameGraph()
    swap_tex = FakeTexture(SWAP, frozenset(), "swapchain")
    swap = g.import_texture("swapchain", swap_tex, SWAP)

    def lighting(b):
        return b.write(b.create_texture("hdr", HDR))

    def lighting_exec(ctx, hdr):
        ctx.begin_render_pass(color_attachments=[{"view": ctx.view(hdr)}])

    hdr = g.add_pass("lighting", lighting, lighting_exec)
    if with_bloom:

        def down(b):
            b.sample(hdr)
            return b.write(b.create_texture("bloom_half", HALF))

        def down_exec(ctx, half):
            assert ctx.desc(half).width == HDR.width // 2
            ctx.begin_render_pass(color_attachments=[{"view": ctx.view(half)}])

        bloom = g.add_pass("bloom_down", down, down_exec)

    def tonemap(b):
        b.sample(hdr)
        if with_bloom:
            b.sample(bloom)
        b.write(swap)

    g.add_pass("tonemap", tonemap, lambda ctx, _: ctx.view(hdr))
    return g


def test_pool_steady_state_and_idle_destroy():
    pool, destroyed = make_pool(max_idle_frames=4)
    for _ in range(10):
        build_frame().execute(FakeEncoder(), pool)
    assert pool.created_total == 2 and pool.live_textures == 2
    assert pool.live_bytes == HDR.byte_size() + HALF.byte_size()
    views_after_warmup = pool.views_created
    build_frame().execute(FakeEncoder(), pool)
    assert pool.views_created == views_after_warmup  # cached views, no new ones
    # Frames without bloom leave the half-res target idle until it expires.
    for i in range(4):
        assert destroyed == []
        build_frame(with_bloom=False).execute(FakeEncoder(), pool)
        assert len(destroyed) == (1 if i == 3 else 0)
    assert destroyed[0].desc == HALF
    assert pool.live_textures == 1 and pool.created_total == 2


def test_execute_order_stats_and_labels():
    pool, _ = make_pool()
    g = build_frame()
    enc = FakeEncoder()
    g.execute(enc, pool, timer=FakeTimer())
    assert [p["name"] for p in g.stats.passes] == ["lighting", "bloom_down", "tonemap"]
    assert all(p["cpu_ms"] >= 0 for p in g.stats.passes)
    assert g.passes[0].cpu_ms is not None
    labels = [kw["label"] for _, kw in enc.calls]
    assert labels == ["lighting", "bloom_down"]
    assert [kw["timestamp_writes"]["index"] for _, kw in enc.calls] == [0, 1]


def test_begin_pass_keeps_caller_arguments():
    g = FrameGraph()
    timer = FakeTimer()

    def exec_(ctx, _):
        ctx.begin_compute_pass(label="custom", timestamp_writes={"mine": 1})
        ctx.begin_compute_pass()

    g.add_pass("cull", lambda b: b.side_effect(), exec_, kind="compute")
    enc = FakeEncoder()
    g.execute(enc, make_pool()[0], timer=timer)
    assert enc.calls[0] == (
        "compute",
        {"label": "custom", "timestamp_writes": {"mine": 1}},
    )
    assert enc.calls[1][1]["label"] == "cull"
    assert timer.asked == ["cull"]  # asked only for the pass without its own writes


def test_undeclared_access_names_pass_and_resource():
    g = FrameGraph()
    secret = g.import_texture("secret", FakeTexture(HDR, frozenset(), "s"), HDR)

    def exec_(ctx, _):
        ctx.texture(secret)

    g.add_pass("sneaky", lambda b: b.side_effect(), exec_)
    with pytest.raises(GraphError, match=r"'sneaky'.*'secret'"):
        g.execute(FakeEncoder(), make_pool()[0])


def test_transients_are_returned_even_when_a_pass_raises():
    pool, _ = make_pool()

    def frame(fail):
        def exec_(ctx, _):
            if fail:
                raise RuntimeError("boom")

        g = FrameGraph()
        g.add_pass(
            "p", lambda b: (b.side_effect(), b.write(b.create_texture("t", HDR))), exec_
        )
        g.execute(FakeEncoder(), pool)

    with pytest.raises(RuntimeError):
        frame(fail=True)
    frame(fail=False)
    assert pool.created_total == 1  # the failed frame's texture came back


def feature_frame(pool):
    """Light lists, froxels, shadow cascades, MSAA resolve and TAA history."""
    g = FrameGraph()
    enc, timer = FakeEncoder(), FakeTimer()
    seen = {}
    history_tex = FakeTexture(HDR, frozenset(), "history")
    history = g.import_texture("taa_history", history_tex, HDR)
    swap = g.import_texture("swapchain", FakeTexture(SWAP, frozenset(), "sc"), SWAP)
    cascades_desc = TextureDesc(
        width=128, height=128, format="depth32float", depth_or_array_layers=4
    )
    froxel_desc = TextureDesc(
        width=16,
        height=9,
        format="rgba16float",
        depth_or_array_layers=24,
        dimension="3d",
    )

    def cluster(b):
        lights = b.create_buffer("light_list", BufferDesc(size=4096))
        grid = b.create_buffer("light_grid", BufferDesc(size=1024))
        froxels = b.create_texture("froxels", froxel_desc)
        return (
            b.write(lights, "storage"),
            b.write(grid, "storage"),
            b.write(froxels, "storage"),
        )

    def cluster_exec(ctx: PassContext, data):
        seen["buffers"] = [ctx.buffer(h) for h in data[:2]]
        seen["froxel"] = ctx.texture(data[2])
        ctx.begin_compute_pass()

    lights, grid, froxels = g.add_pass("cluster", cluster, cluster_exec, kind="compute")

    def shadows(b):
        return b.write(b.create_texture("cascades", cascades_desc))

    def shadows_exec(ctx, cascades):
        for i in range(cascades_desc.depth_or_array_layers):
            view = ctx.view(
                cascades, dimension="2d", base_array_layer=i, array_layer_count=1
            )
            ctx.begin_render_pass(depth_stencil_attachment={"view": view})

    cascades = g.add_pass("shadows", shadows, shadows_exec)
    ms_desc = TextureDesc(width=64, height=32, format="rgba16float", sample_count=4)

    def forward(b):
        b.read(lights, "storage")
        b.read(grid, "storage")
        b.sample(froxels)
        b.sample(cascades)
        ms = b.write(b.create_texture("color_ms", ms_desc))
        return ms, b.write(b.create_texture("color", HDR))

    def forward_exec(ctx, data):
        ms, resolve = data
        ctx.begin_render_pass(
            color_attachments=[
                {"view": ctx.view(ms), "resolve_target": ctx.view(resolve)}
            ]
        )
        seen["ms"] = ctx.texture(ms)

    _, color = g.add_pass("forward", forward, forward_exec)

    def taa(b):
        b.sample(color)
        b.sample(history)  # last frame's result, valid at version 0
        return b.write(history, "copy_dst"), b.write(b.create_texture("resolved", HDR))

    hist1, resolved = g.add_pass("taa", taa, lambda ctx, d: ctx.texture(d[0]))
    half = {}

    def bloom(b):
        b.sample(resolved)
        half["h"] = b.write(b.create_texture("bloom_half", HALF))
        return half["h"]

    g.add_pass("bloom", bloom, lambda ctx, h: seen.setdefault("half", ctx.texture(h)))

    def post(b):
        b.sample(resolved)
        b.sample(half["h"])
        b.write(swap)

    g.add_pass("post", post, lambda ctx, _: None)
    g.execute(enc, pool, timer=timer)
    return g, enc, timer, seen, history, hist1


def test_feature_passes():
    pool, _ = make_pool()
    g, enc, timer, seen, history, hist1 = feature_frame(pool)

    assert g.stats.passes_culled == 0 and g.stats.passes_executed == 6
    assert hist1.version == 1 and g.resource_usage(history) == {
        "texture_binding",
        "copy_dst",
    }
    assert [b.usage for b in seen["buffers"]] == [frozenset({"storage"})] * 2
    assert seen["froxel"].desc.dimension == "3d"
    assert seen["froxel"].usage == {"storage_binding", "texture_binding"}
    assert seen["ms"].desc.sample_count == 4
    assert seen["half"].desc.width == 32
    assert timer.asked == ["cluster"] + ["shadows"] * 4 + ["forward"]
    shadow_calls = [kw for _, kw in enc.calls if kw["label"] == "shadows"]
    assert len(shadow_calls) == 4
    layers = [kw["depth_stencil_attachment"]["view"][2] for kw in shadow_calls]
    assert len(set(layers)) == 4 and ("base_array_layer", 3) in layers[3]
    fwd = next(kw for _, kw in enc.calls if kw["label"] == "forward")
    assert fwd["color_attachments"][0]["resolve_target"] is not None
    assert g.stats.buffers_requested == 2 and g.stats.buffer_bytes_requested == 5120
    # A second frame with the same graph shape creates neither objects nor views.
    created, views = pool.created_total, pool.views_created
    feature_frame(pool)
    assert pool.created_total == created and pool.views_created == views
