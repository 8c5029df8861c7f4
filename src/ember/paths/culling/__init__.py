"""GPU-driven frustum culling shared by every path.

A compute pass tests every opaque instance against the camera's and the sun's
frusta and writes, per batch and view, the indexed-indirect draw arguments and
the list of visible instances, in item order (deterministic). The render passes
replay render bundles that read those buffers, so a frame's draws cost Python
nothing per object. :func:`ember.paths.common.prepare_frame` computes the same
lists on the CPU; it is the fallback without ``indirect-first-instance`` and the
reference the tests compare against.
"""

from __future__ import annotations

import numpy as np
import wgpu

from ...gpu.layout import Struct
from ...gpu.shaders import load_wgsl
from ...graph import BufferDesc

__all__ = ["GpuCulling", "add_gpu_culling", "cull_params"]

WG = 64
# Rows of the clip matrix combined into frustum planes (Gribb & Hartmann 2001)
# for WebGPU's 0 <= z <= w: left, right, bottom, top, near, far.
PLANE_COMBOS = np.array(
    [
        [1.0, 0.0, 0.0, 1.0],
        [-1.0, 0.0, 0.0, 1.0],
        [0.0, 1.0, 0.0, 1.0],
        [0.0, -1.0, 0.0, 1.0],
        [0.0, 0.0, 1.0, 0.0],
        [0.0, 0.0, -1.0, 1.0],
    ]
)


_WGSL = ("ember.paths.culling", "culling.wgsl")
#: ``CullParams``, ``Item`` and ``Batch`` of ``culling.wgsl``.
CULL_PARAMS = Struct(
    "CullParams", [("planes", "array<vec4f, 12>"), ("counts", "vec4u")], wgsl=_WGSL
)
ITEM = Struct(
    "Item", [("center", "vec4f"), ("extent", "vec4f")], uniform=False, wgsl=_WGSL
)
BATCH = Struct(
    "Batch",
    [
        ("first_item", "u32"),
        ("item_count", "u32"),
        ("index_count", "u32"),
        ("first_index", "u32"),
        ("base_vertex", "i32"),
        ("blend", "u32"),
        ("pad0", "u32"),
        ("pad1", "u32"),
    ],
    uniform=False,
    wgsl=_WGSL,
)


def cull_params(
    sg, view_proj: np.ndarray, shadow_view_proj: np.ndarray | None, enabled: bool = True
) -> np.ndarray:
    """The :data:`CULL_PARAMS` record: the camera's (and the sun's) frustum
    planes and the counts."""
    u = CULL_PARAMS.array(1)
    planes = u["planes"][0]
    if enabled:
        planes[0:6] = PLANE_COMBOS @ view_proj
        if shadow_view_proj is not None:
            planes[6:12] = PLANE_COMBOS @ shadow_view_proj
    else:
        # Planes that pass everything: 0*x + 1 >= 0.
        planes[:, 3] = 1.0
    views = 2 if shadow_view_proj is not None else 1
    u["counts"] = (len(sg.batches), views, sg.n_items, 0)
    return u


class GpuCulling:
    """Per-scene buffers and pipelines of the culling pass."""

    def __init__(self, f, sg) -> None:
        dev = f.device
        nb = max(len(sg.batches), 1)
        first = np.searchsorted(sg.item_batch, np.arange(len(sg.batches)))
        count = np.bincount(sg.item_batch, minlength=len(sg.batches))
        batches = BATCH.array(nb)
        for i, b in enumerate(sg.batches):
            batches[i] = (
                first[i],
                count[i],
                b.index_count,
                b.first_index,
                b.base_vertex,
                int(b.blend),
                0,
                0,
            )
        self._items = self._item_bounds(sg)
        self.items = dev.create_buffer_with_data(
            label="cull-items",
            data=self._items,
            usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST,
        )
        self.batches = dev.create_buffer_with_data(
            label="cull-batches", data=batches, usage=wgpu.BufferUsage.STORAGE
        )
        self.counts = dev.create_buffer(
            label="cull-counts",
            size=8 * nb,
            usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC,
        )
        self.firsts = dev.create_buffer(
            label="cull-firsts", size=8 * nb, usage=wgpu.BufferUsage.STORAGE
        )
        self.params = dev.create_buffer(
            label="cull-params",
            size=CULL_PARAMS.size,
            usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
        )
        self.n_batches = len(sg.batches)
        #: The parameter block last uploaded (rewritten when it changes).
        self.params_written = None

        self.layout, self.pipelines = f.cache.compute_set(
            "culling",
            load_wgsl("ember.paths.culling", "culling.wgsl"),
            [
                "uniform",
                "read-only-storage",
                "read-only-storage",
                "storage",
                "storage",
                "storage",
                "storage",
            ],
            ("count", "scan", "compact"),
        )
        self.bind_group = dev.create_bind_group(
            layout=self.layout,
            entries=[
                {"binding": 0, "resource": {"buffer": self.params}},
                {"binding": 1, "resource": {"buffer": self.items}},
                {"binding": 2, "resource": {"buffer": self.batches}},
                {"binding": 3, "resource": {"buffer": self.counts}},
                {"binding": 4, "resource": {"buffer": self.firsts}},
                {"binding": 5, "resource": {"buffer": sg.indirect_buffer}},
                {"binding": 6, "resource": {"buffer": sg.visible_buffer}},
            ],
        )

    @staticmethod
    def _item_bounds(sg) -> np.ndarray:
        items = ITEM.array(max(sg.n_items, 1))
        if sg.n_items:
            items["center"][:, :3] = sg.centers
            items["extent"][:, :3] = sg.extents
        return items

    def write_items(self, sg) -> None:
        """Upload the items' world bounds again (they moved)."""
        if sg.n_items:
            rows = self._items.view(np.float32).reshape(len(self._items), 8)
            rows[:, 0:3] = sg.centers
            rows[:, 4:7] = sg.extents
        sg.ctx.device.queue.write_buffer(self.items, 0, self._items)


def add_gpu_culling(f):
    """The culling compute pass; returns ``(draw_args, visible)`` buffer handles
    that the render passes read."""
    sg, prep = f.scene, f.prep
    gc = sg.gpu_culling(f)
    views = 2 if prep.shadow_enabled else 1
    args_h = f.graph.import_buffer(
        "draw_args", sg.indirect_buffer, BufferDesc(size=sg.indirect_buffer.size)
    )
    vis_h = f.graph.import_buffer(
        "visible_instances", sg.visible_buffer, BufferDesc(size=sg.visible_buffer.size)
    )

    def setup(b):
        return b.write(args_h, "storage"), b.write(vis_h, "storage")

    def execute(ctx, _handles):
        if gc.n_batches == 0:
            return
        cp = ctx.begin_compute_pass()
        cp.set_bind_group(0, gc.bind_group)
        cp.set_pipeline(gc.pipelines["count"])
        cp.dispatch_workgroups(gc.n_batches, views)
        cp.set_pipeline(gc.pipelines["scan"])
        cp.dispatch_workgroups(1)
        cp.set_pipeline(gc.pipelines["compact"])
        cp.dispatch_workgroups(gc.n_batches, views)
        cp.end()

    return f.add_pass("gpu_culling", setup, execute, kind="compute")
