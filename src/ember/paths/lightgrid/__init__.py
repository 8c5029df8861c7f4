"""Light grids: per-tile or per-cluster light lists, shared by the tiled,
forward+, clustered and visibility-buffer paths.

The culling that fills them lives here too: :mod:`.tiles` (screen tiles from
the opaque depth, for tiled deferred and forward+) and :mod:`.clusters`
(froxels, for clustered and the visibility buffer).

A grid is ``tiles_x * tiles_y * slices`` cells (a tile grid has one slice), each
holding up to ``capacity`` light indices at ``cell * capacity`` in
``cell_lights`` and its count in ``cell_counts``. The culling pass of each path
fills them; ``common/light_grid.wgsl`` reads them (bind group 3). Lights that do
not fit a cell are counted in ``overflow`` (one u32 the culling pass adds to
atomically), read back after the frame into the frame stats and logged.

Only bounded lights (points and spots with a range) are culled; the unbounded
ones come first in the light buffer and every fragment loops over them.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import wgpu

from ...errors import InputError
from ...frame.context import read_u32
from ...gpu.layout import Struct
from ...graph import BufferDesc

log = logging.getLogger("ember")

__all__ = ["GridSpec", "LightGridHandles", "add_grid_buffers", "grid_bind_group"]


#: ``LightGridParams`` of ``common/light_grid.wgsl``.
LIGHT_GRID_PARAMS = Struct(
    "LightGridParams",
    [("dims", "vec4u"), ("tile", "vec4f"), ("lists", "vec4u")],
    wgsl=("ember.shaders", "common/light_grid.wgsl"),
)


@dataclass(frozen=True)
class GridSpec:
    """The shape of one frame's light grid."""

    tiles_x: int
    tiles_y: int
    slices: int
    capacity: int
    tile_w: float  # pixels
    tile_h: float
    z_near: float = 0.1  # metres; slice 0 starts here
    z_far: float = 1000.0
    transparent_lists: bool = False  # a second set of cells for blended surfaces

    @property
    def cells(self) -> int:
        """Cells of one list set."""
        return self.tiles_x * self.tiles_y * self.slices

    @property
    def total_cells(self) -> int:
        """Cells including the transparent set."""
        return self.cells * (2 if self.transparent_lists else 1)

    @property
    def log_scale(self) -> float:
        """Slices per natural-log unit of depth."""
        if self.slices <= 1:
            return 0.0
        return self.slices / float(np.log(self.z_far / self.z_near))

    def slice_bounds(self) -> np.ndarray:
        """View-depth bounds of each slice, ``(slices + 1,)`` metres."""
        k = np.arange(self.slices + 1, dtype=np.float64)
        return self.z_near * (self.z_far / self.z_near) ** (k / self.slices)

    def params(self) -> np.ndarray:
        """The :data:`LIGHT_GRID_PARAMS` record of this grid."""
        return LIGHT_GRID_PARAMS.pack(
            dims=(self.tiles_x, self.tiles_y, self.slices, self.capacity),
            tile=(self.tile_w, self.tile_h, self.z_near, self.log_scale),
            lists=(self.cells if self.transparent_lists else 0, 0, 0, 0),
        )

    def check_limits(self, ctx, what: str) -> None:
        """Refuse a grid the device cannot hold, naming the setting."""
        size = 4 * self.total_cells * self.capacity
        limit = int(ctx.limits.get("max-storage-buffer-binding-size", 1 << 27))
        if size > limit:
            raise InputError(
                f"{what}: {self.total_cells} cells x {self.capacity} lights needs a "
                f"{size:,}-byte light list, beyond this device's storage-buffer "
                f"limit of {limit:,} bytes; use fewer cells or a smaller capacity"
            )
        dims = int(ctx.limits.get("max-compute-workgroups-per-dimension", 65535))
        if max(self.tiles_x, self.tiles_y, self.slices) > dims:
            raise InputError(
                f"{what}: grid of {self.cells} cells exceeds device limits"
            )


@dataclass
class LightGridHandles:
    """Frame-graph handles of one frame's light grid."""

    spec: GridSpec
    params: object  # the wgpu uniform buffer (owned by the render services)
    counts: object  # BufferHandle, u32 per cell
    lights: object  # BufferHandle, capacity u32 per cell
    overflow: object  # BufferHandle, one u32

    @property
    def kind(self) -> str:
        """``"tiles"`` (one depth slice) or ``"clusters"``."""
        return "tiles" if self.spec.slices == 1 else "clusters"

    @property
    def reads(self) -> tuple:
        """Handles a shading pass reads."""
        return (self.counts, self.lights)


def add_grid_buffers(b, f, spec: GridSpec, name: str) -> LightGridHandles:
    """Inside a culling pass's setup: create and write the grid's buffers, and
    upload the grid parameters. Call from ``setup``."""
    params = f.uniform(f"{name}-params", spec.params())
    counts = b.write(
        b.create_buffer(
            f"{name}_counts", BufferDesc(size=4 * max(spec.total_cells, 1))
        ),
        "storage",
    )
    lights = b.write(
        b.create_buffer(
            f"{name}_lights",
            BufferDesc(size=4 * max(spec.total_cells * spec.capacity, 1)),
        ),
        "storage",
    )
    overflow = b.write(
        b.create_buffer(f"{name}_overflow", BufferDesc(size=4)), "storage"
    )
    return LightGridHandles(spec, params, counts, lights, overflow)


def grid_layout(f):
    """Bind group layout of group 3 (``common/light_grid.wgsl``)."""

    def build():
        vis = wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE
        return f.device.create_bind_group_layout(
            label="light-grid",
            entries=[
                {"binding": 0, "visibility": vis, "buffer": {"type": "uniform"}},
                {
                    "binding": 1,
                    "visibility": vis,
                    "buffer": {"type": "read-only-storage"},
                },
                {
                    "binding": 2,
                    "visibility": vis,
                    "buffer": {"type": "read-only-storage"},
                },
            ],
        )

    return f.cache.get(("layout", "light-grid"), build)


def mesh_grid_layout(f):
    """Pipeline layout for mesh passes that shade with a light grid."""

    def build():
        return f.device.create_pipeline_layout(
            label="mesh-lit-grid",
            bind_group_layouts=[
                f.layouts.frame_lit,
                f.layouts.material,
                f.layouts.instances,
                grid_layout(f),
            ],
        )

    return f.cache.get(("layout", "mesh-lit-grid"), build)


def grid_bind_group(f, ctx, grid: LightGridHandles):
    """Group 3 for a pass that declared ``grid.reads`` (call from ``execute``)."""
    counts = ctx.buffer(grid.counts)
    lights = ctx.buffer(grid.lights)
    return f.bind_group(
        ("light-grid", grid.params, counts, lights),
        lambda: f.device.create_bind_group(
            label="light-grid",
            layout=grid_layout(f),
            entries=[
                {"binding": 0, "resource": {"buffer": grid.params}},
                {"binding": 1, "resource": {"buffer": counts}},
                {"binding": 2, "resource": {"buffer": lights}},
            ],
        ),
    )


def add_overflow_readback(f, grid: LightGridHandles, what: str) -> None:
    """Copy the overflow counter out after the frame; the renderer adds it to the
    frame stats as ``light_list_overflow`` and logs a warning when it is not 0."""
    staging = f.staging_buffer(f"{what}-overflow", 4)

    def setup(b):
        b.read(grid.overflow, "copy_src")
        b.side_effect()

    def execute(ctx, _):
        ctx.encoder.copy_buffer_to_buffer(ctx.buffer(grid.overflow), 0, staging, 0, 4)

    def after():
        n = int(read_u32(staging)[0])
        if n:
            log.warning(
                "%s: %d light references did not fit their cells (capacity %d); "
                "those lights are missing from the image where they overflowed - "
                "raise the capacity",
                what,
                n,
                grid.spec.capacity,
            )
        return {"light_list_overflow": n}

    f.add_pass(f"readback_{what}_overflow", setup, execute, kind="transfer")
    f.after_frame(after)
