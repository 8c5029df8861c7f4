"""Declaration, culling, ordering, aliasing plan and export of the frame graph."""

from __future__ import annotations

import json

import pytest

from ember.errors import EmberError
from ember.graph import BufferDesc, FrameGraph, GraphError, TextureDesc

HDR = TextureDesc(width=64, height=32, format="rgba16float")
SWAP = TextureDesc(width=64, height=32, format="bgra8unorm")


def noop(ctx, data):
    pass


def producer(graph, name, desc=HDR, src=None):
    """Add a pass that creates ``name`` (optionally sampling ``src``); return v1."""

    def setup(b):
        if src is not None:
            b.sample(src)
        return b.write(b.create_texture(name, desc))

    return graph.add_pass(name + "_pass", setup, noop)


def present(graph, src):
    """Add a pass that samples ``src`` into an imported swapchain texture."""
    swap = graph.import_texture("swapchain", object(), SWAP)

    def setup(b):
        b.sample(src)
        return b.write(swap)

    return graph.add_pass("present", setup, noop)


def names(graph, culled):
    return [p.name for p in graph.passes if p.culled is culled]


def test_desc_validation_and_size():
    d = TextureDesc(width=8, height=4, format="rgba8unorm", mip_level_count=4)
    assert d.byte_size() == (32 + 8 + 2 + 1) * 4
    cube = TextureDesc(width=4, height=4, format="r32float", depth_or_array_layers=6)
    assert cube.byte_size() == 4 * 4 * 6 * 4
    vol = TextureDesc(
        width=4,
        height=4,
        format="r8unorm",
        depth_or_array_layers=4,
        dimension="3d",
        mip_level_count=3,
    )
    assert vol.byte_size() == 64 + 8 + 1
    ms = TextureDesc(width=2, height=2, format="depth32float", sample_count=4)
    assert ms.byte_size() == 2 * 2 * 4 * 4
    bad = [
        ({"width": 0}, "width"),
        ({"format": "rgb8"}, "format"),
        ({"sample_count": 3}, "sample_count"),
        ({"mip_level_count": 8}, "mip_level_count"),
        ({"dimension": "3d", "sample_count": 4}, "sample_count"),
    ]
    for override, field in bad:
        kwargs = {"width": 16, "height": 16, "format": "rgba8unorm", **override}
        with pytest.raises(ValueError, match=field):
            TextureDesc(**kwargs)
    with pytest.raises(ValueError, match="size"):
        BufferDesc(size=0)


def test_unused_output_is_culled_with_its_producers():
    g = FrameGraph()
    a = producer(g, "a")
    b = producer(g, "b", src=a)  # only consumer of a; nothing consumes b
    producer(g, "c", src=b)
    live = producer(g, "live")
    present(g, live)
    g.compile()
    assert names(g, culled=True) == ["a_pass", "b_pass", "c_pass"]
    assert names(g, culled=False) == ["live_pass", "present"]
    assert g.stats.passes_culled == 3 and g.stats.passes_executed == 2
    # Culled passes' transients are not allocated.
    assert g.stats.textures_requested == 1
    assert g.physical_index(a) is None


def test_side_effect_and_imported_write_are_roots():
    g = FrameGraph()
    g.add_pass("readback", lambda b: b.side_effect(), noop, kind="transfer")
    hist = g.import_texture("history", object(), HDR)
    g.add_pass("taa", lambda b: b.write(hist), noop)
    g.add_pass("dead", lambda b: b.write(b.create_texture("t", HDR)), noop)
    g.compile()
    assert names(g, culled=False) == ["readback", "taa"]
    assert names(g, culled=True) == ["dead"]


def test_marked_output_is_root():
    g = FrameGraph()
    out = producer(g, "out")
    g.mark_output(out)
    g.compile()
    assert not g.passes[0].culled


def test_order_is_topological_with_declaration_tie_break():
    g = FrameGraph()
    swap = g.import_texture("swapchain", object(), SWAP)
    holder = {}

    def late_setup(b):
        holder["x"] = b.write(b.create_texture("x", HDR))

    # "combine" is declared first but must run after both producers it reads;
    # producers are declared inside its setup (handles exist only after writes).
    def combine_setup(b):
        g.add_pass("shadow", late_setup, noop)
        y = producer(g, "y")
        b.sample(holder["x"])
        b.sample(y)
        b.write(swap)

    g.add_pass("combine", combine_setup, noop)
    g.add_pass("ui", lambda b: b.side_effect(), noop)
    g.compile()
    by_order = sorted((p for p in g.passes if not p.culled), key=lambda p: p.order)
    assert [p.name for p in by_order] == ["shadow", "y_pass", "combine", "ui"]


def test_write_returns_next_version_and_rmw_orders_writers():
    g = FrameGraph()
    h = {}

    def first(b):
        h[0] = b.create_texture("color", HDR)
        h[1] = b.write(h[0])

    g.add_pass("opaque", first, noop)
    g.add_pass("sky", lambda b: h.__setitem__(2, b.write(h[1])), noop)
    assert (h[0].version, h[1].version, h[2].version) == (0, 1, 2)
    assert h[2].name == "color" and h[2].index == h[0].index
    g.mark_output(h[2])
    g.compile()
    # sky's write depends on opaque's version, so opaque survives too.
    assert [p.order for p in g.passes] == [0, 1]


def test_cycle_error_names_passes():
    g = FrameGraph()

    def self_loop(b):
        v1 = b.write(b.create_texture("feedback", HDR))
        b.sample(v1)
        b.side_effect()

    g.add_pass("loop", self_loop, noop)
    with pytest.raises(GraphError, match=r"cycle.*'loop'.*'feedback'"):
        g.compile()

    g2 = FrameGraph()
    h = {}

    def outer(b):
        h["a1"] = b.write(b.create_texture("a", HDR))

        def inner(bi):
            bi.sample(h["a1"])
            h["b1"] = bi.write(bi.create_texture("b", HDR))

        g2.add_pass("inner", inner, noop)
        b.sample(h["b1"])
        b.side_effect()

    g2.add_pass("outer", outer, noop)
    with pytest.raises(GraphError, match="cycle") as err:
        g2.compile()
    assert "'outer'" in str(err.value) and "'inner'" in str(err.value)


def test_read_of_unwritten_and_two_writers():
    g = FrameGraph()
    h = {}
    g.add_pass("make", lambda b: h.setdefault("t", b.create_texture("t", HDR)), noop)
    with pytest.raises(GraphError, match=r"'blur' reads 't' \(version 0\) which no"):
        g.add_pass("blur", lambda b: b.sample(h["t"]), noop)
    g.add_pass("w1", lambda b: b.write(h["t"]), noop)
    with pytest.raises(GraphError, match="two writers") as err:
        g.add_pass("w2", lambda b: b.write(h["t"]), noop)
    msg = str(err.value)
    assert "'w1'" in msg and "'w2'" in msg and "'t'" in msg
    assert issubclass(GraphError, EmberError)


def test_misuse_errors():
    g = FrameGraph()
    other = FrameGraph().import_texture("x", object(), HDR)
    with pytest.raises(GraphError, match="another graph"):
        g.add_pass("p", lambda b: b.sample(other), noop)
    kept = {}
    g.add_pass("q", lambda b: kept.setdefault("b", b), noop)
    with pytest.raises(GraphError, match="after setup"):
        kept["b"].create_texture("late", HDR)
    with pytest.raises(GraphError, match="declared twice"):
        g.add_pass("q", lambda b: None, noop)
    with pytest.raises(GraphError, match="usage"):
        g.add_pass(
            "r",
            lambda b: b.write(b.create_buffer("u", BufferDesc(size=4)), "attachment"),
            noop,
        )
    with pytest.raises(GraphError, match="kind"):
        g.add_pass("s", lambda b: None, noop, kind="raytrace")


def test_aliasing_non_overlapping_lifetimes_share():
    g = FrameGraph()
    a = producer(g, "a")
    b = producer(g, "b", src=a)  # a dies here
    c = producer(g, "c", src=b)  # b dies here; c may take a's object
    present(g, c)
    g.compile()
    assert g.physical_index(a) == g.physical_index(c) != g.physical_index(b)
    st = g.stats
    assert st.textures_requested == 3 and st.textures_allocated == 2
    assert st.bytes_allocated == 2 * HDR.byte_size() < st.bytes_requested


def test_overlapping_lifetimes_and_outputs_do_not_share():
    g = FrameGraph()
    a = producer(g, "a")
    b = producer(g, "b")
    swap = g.import_texture("swapchain", object(), SWAP)

    def both(bld):
        bld.sample(a)
        bld.sample(b)
        bld.write(swap)

    g.add_pass("present", both, noop)
    g.compile()
    assert g.physical_index(a) != g.physical_index(b)

    g3 = FrameGraph()
    out = producer(g3, "out")
    mid = producer(g3, "mid", src=out)
    g3.mark_output(out)
    end = producer(g3, "end", src=mid)  # starts after out's last read
    swap = g3.import_texture("swapchain", object(), SWAP)

    def blit(bld):
        bld.sample(end)
        bld.read(end, "copy_src")
        bld.write(swap)

    g3.add_pass("present", blit, noop)
    g3.compile()
    # Same desc and usage would allow sharing; the output must stay untouched.
    assert g3.resource_usage(end) == g3.resource_usage(out)
    assert g3.physical_index(end) != g3.physical_index(out)
    assert g3.stats.textures_allocated == 3


def test_usage_inference():
    g = FrameGraph()
    h = {}

    def gbuf(b):
        h["depth"] = b.write(b.create_texture("depth", HDR))

    g.add_pass("prepass", gbuf, noop)

    def ao(b):
        b.sample(h["depth"])
        b.read(h["depth"], "attachment")
        return b.write(b.create_buffer("lights", BufferDesc(size=256)), "storage")

    lights = g.add_pass("ao", ao, noop, kind="compute")
    g.mark_output(lights)
    g.mark_output(h["depth"])
    g.compile()
    assert g.resource_usage(h["depth"]) == {
        "texture_binding",
        "render_attachment",
        "copy_src",
    }
    assert g.resource_usage(lights) == {"storage", "copy_src"}


def test_export_dot_and_json():
    g = FrameGraph("demo")
    a = producer(g, "a")
    producer(g, "unused")
    present(g, a)
    dot = g.to_dot()
    assert dot.startswith('digraph "demo" {')
    assert '"a v1\\nrgba16float 64x32"' in dot
    assert "style=dashed" in dot  # the culled pass
    assert "peripheries=2" in dot  # imported swapchain
    assert "p0 -> r0_1" in dot and "r0_1 -> p2" in dot
    data = g.to_json()
    json.dumps(data)
    assert list(data) == ["name", "passes", "resources", "stats"]
    present_pass = data["passes"][2]
    assert present_pass == {
        "name": "present",
        "kind": "render",
        "stage": None,
        "culled": False,
        "order": 1,
        "reads": [],
        "writes": [],
        "inputs": ["a@1"],
        "outputs": ["swapchain@1"],
        "dropped_outputs": [],
        "side_effect": False,
        "merge_render_pass": False,
    }
    res = {r["name"]: r for r in data["resources"]}
    assert res["a"]["first_pass"] == "a_pass" and res["a"]["last_pass"] == "present"
    assert res["a"]["physical"] == 0 and res["unused"]["physical"] is None
    assert res["swapchain"]["imported"] and res["a"]["desc"]["width"] == 64
    assert res["a"]["usage"] == ["render_attachment", "texture_binding"]
    assert data["stats"]["passes_culled"] == 1 and "passes" not in data["stats"]


def test_package_imports_no_gpu_module():
    import subprocess
    import sys

    code = "import sys, ember.graph; print(any('wgpu' in m for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


# -- stages, roles, optional writes, ordering -------------------------------- #


def _two_outputs(graph, name="prepass"):
    """A pass writing a depth (needed) and a normals target (optional)."""

    def setup(b):
        d = b.write(b.create_texture("depth", HDR))
        n = b.write(b.create_texture("normals", HDR), optional=True)
        return d, n

    return graph.add_pass(name, setup, noop)


def _reader(graph, name, *handles):
    def setup(b):
        for h in handles:
            b.sample(h)
        b.side_effect()

    graph.add_pass(name, setup, noop)


def test_an_unread_optional_write_is_dropped_and_not_allocated():
    g = FrameGraph()
    depth, normals = _two_outputs(g)
    _reader(g, "lighting", depth)
    g.compile()
    info = g.passes[0]
    assert not info.culled and g.stats.outputs_culled == 1
    assert g.physical_index(normals) is None
    assert g.physical_index(depth) is not None
    assert [r for r, _, _ in info.dropped] == [normals.index]
    assert g.stats.textures_requested == 1
    doc = g.to_json()
    assert doc["passes"][0]["dropped_outputs"] == ["normals@1"]


def test_a_read_optional_write_is_kept_and_ctx_has_tells():
    seen = {}

    def run(label):
        g = FrameGraph()

        def setup(b):
            d = b.write(b.create_texture("depth", HDR))
            n = b.write(b.create_texture("normals", HDR), optional=True)
            return d, n

        def execute(ctx, res):
            seen[label] = ctx.has(res[1])
            if not ctx.has(res[1]):
                with pytest.raises(GraphError, match="dropped because nothing reads"):
                    ctx.view(res[1])

        depth, normals = g.add_pass("prepass", setup, execute)
        _reader(g, "lighting", depth, normals) if label == "read" else _reader(
            g, "lighting", depth
        )
        g.compile()
        from ember.graph import ResourcePool

        pool = ResourcePool(lambda *a: object(), lambda *a: object())
        g.execute(object(), pool)
        return g

    g = run("read")
    assert g.stats.outputs_culled == 0 and seen["read"] is True
    run("unread")
    assert seen["unread"] is False


def test_only_a_new_resource_can_be_written_optionally():
    g = FrameGraph()
    a = producer(g, "a")

    def setup(b):
        b.write(a, optional=True)

    with pytest.raises(GraphError, match="optional"):
        g.add_pass("again", setup, noop)


def test_write_after_read_waits_for_the_readers():
    # "late" reads version 1, declared after the pass writing version 2: it
    # must still run before that writer, since both versions share a texture.
    g = FrameGraph()
    a = producer(g, "a")

    def overwrite(b):
        return b.write(a)

    a2 = g.add_pass("overwrite", overwrite, noop)
    _reader(g, "late", a)
    _reader(g, "final", a2)
    g.compile()
    order = {p.name: p.order for p in g.passes}
    assert order["late"] < order["overwrite"] < order["final"]


def test_transfers_run_as_soon_as_ready():
    # A copy out of "a" declared last runs right after "a"'s producer, ending
    # a's lifetime before "b" starts, so b can reuse a's memory.
    g = FrameGraph()
    a = producer(g, "a")
    b = producer(g, "b")

    def copy_out(bld):
        bld.read(a, "copy_src")
        bld.side_effect()

    _reader(g, "use_b", b)
    g.add_pass("copy_a", copy_out, noop, kind="transfer")
    g.compile()
    order = [p.name for p in sorted(g.passes, key=lambda p: p.order)]
    assert order == ["a_pass", "copy_a", "b_pass", "use_b"]
    assert g.stats.textures_allocated == 1 < g.stats.textures_requested


def test_passes_carry_their_stage_and_resources_their_role():
    g = FrameGraph()
    g.current_stage = "geometry"
    depth, normals = _two_outputs(g)
    g.tag(depth, "depth")
    g.tag_later("normals", normals, lambda v: [v])
    g.current_stage = "lighting"
    _reader(g, "lighting", depth)
    doc = g.to_json()
    by = {p["name"]: p for p in doc["passes"]}
    assert by["prepass"]["stage"] == "geometry"
    assert by["prepass"]["writes"] == ["depth"]  # normals were dropped
    assert by["lighting"]["stage"] == "lighting"
    assert by["lighting"]["reads"] == ["depth"]
    assert {r["name"]: r["role"] for r in doc["resources"]}["normals"] == "normals"
    assert "(geometry)" in g.to_dot()
