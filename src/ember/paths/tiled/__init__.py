"""Tiled deferred path: the deferred path's G-buffer, tile light culling from
its depth, then a compute pass with one workgroup per tile that shades the
tile's pixels from the tile's light list ("Tiled Shading", Olsson & Assarsson,
2011) into a storage texture. The sky fills the pixels it leaves, and
transparent surfaces are lit from the tiles' transparent lists, in the frame's
shared stages.

The tile culling itself (:func:`~ember.paths.lightgrid.tiles.add_tile_culling`)
is shared with the forward+ path.
"""

from __future__ import annotations

import wgpu

from ...gpu.shaders import load_wgsl
from ...graph import TextureDesc
from .. import RenderPath
from ..common import (
    HDR_FORMAT,
    scene_has_clearcoat,
    shading_key,
    shading_variant,
)
from ..deferred import add_geometry, gbuffer_bind_group, gbuffer_bind_group_layout
from ..lightgrid import grid_bind_group, grid_layout
from ..lightgrid.tiles import add_tile_culling

__all__ = ["PATH", "add_tiled_shading_pass"]


def _shading_pipeline(f):
    coated = scene_has_clearcoat(f.scene)

    def build():
        dev = f.device
        mod = f.cache.module(
            load_wgsl(
                "ember.paths.tiled",
                "tiled_shading.wgsl",
                shading_variant(f.view, clearcoat=coated),
            ),
            "tiled-shading",
        )
        out_layout = dev.create_bind_group_layout(
            label="tiled-shading-output",
            entries=[
                {
                    "binding": 0,
                    "visibility": wgpu.ShaderStage.COMPUTE,
                    "storage_texture": {
                        "access": "write-only",
                        "format": HDR_FORMAT,
                        "view_dimension": "2d",
                    },
                }
            ],
        )
        layout = dev.create_pipeline_layout(
            label="tiled-shading",
            bind_group_layouts=[
                f.layouts.frame_lit,
                gbuffer_bind_group_layout(f),
                out_layout,
                grid_layout(f),
            ],
        )
        pipe = dev.create_compute_pipeline(
            label="tiled-shading",
            layout=layout,
            compute={"module": mod, "entry_point": "cs_shade"},
        )
        return out_layout, pipe

    return f.cache.get(("tiled-shading", shading_key(f.view, coated)), build)


def add_tiled_shading_pass(f) -> None:
    """Shade the G-buffer tile by tile from the tiles' opaque light lists into
    a new ``rgba16float`` HDR colour (a storage texture); pixels where the
    depth is 0 are left for the sky stage."""
    r = f.resources
    gb, grid = r.gbuffer, r.light_grid
    spec = grid.spec
    out_layout, pipe = _shading_pipeline(f)

    def setup(b):
        hdr = b.write(
            b.create_texture(
                "hdr_color",
                TextureDesc(width=f.width, height=f.height, format=HDR_FORMAT),
            ),
            "storage",
        )
        gb.sample(b)
        for h in grid.reads:
            b.read(h, "storage")
        f.read_lighting_inputs(b)
        return hdr

    def execute(ctx, hdr):
        out_view = ctx.view(hdr)
        out = f.bind_group(
            ("tiled-shading-output", out_view),
            lambda: f.device.create_bind_group(
                label="tiled-shading-output",
                layout=out_layout,
                entries=[{"binding": 0, "resource": out_view}],
            ),
        )
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, f.lit_bind_group(ctx))
        cp.set_bind_group(1, gbuffer_bind_group(f, ctx, gb))
        cp.set_bind_group(2, out)
        cp.set_bind_group(3, grid_bind_group(f, ctx, grid))
        cp.dispatch_workgroups(spec.tiles_x, spec.tiles_y)
        cp.end()

    r.hdr = f.add_pass("tiled_shading", setup, execute, kind="compute")


def add_lighting(f) -> None:
    """Cull the lights per tile from the G-buffer depth, then shade per tile."""
    f.resources.light_grid = add_tile_culling(f, f.resources.depth)
    add_tiled_shading_pass(f)


PATH = RenderPath("tiled", add_geometry, add_lighting)
