"""Tiled deferred path: the deferred path's G-buffer, tile light culling from
its depth, then a compute pass with one workgroup per tile that shades the
tile's pixels from the tile's light list ("Tiled Shading", Olsson & Assarsson,
2011), writing HDR colour and the sky to a storage texture; transparent surfaces
follow forward, lit from the tiles' transparent lists.

The tile culling itself (:func:`~ember.paths.tiled.culling.add_tile_culling`)
is shared with the forward+ path.
"""

from __future__ import annotations

import wgpu

from ...gpu.shaders import load_wgsl
from ...graph import TextureDesc, TextureHandle
from ..common import HDR_FORMAT, FramePrep, add_shadow_pass, add_transparent_pass
from ..deferred import (
    GBuffer,
    add_gbuffer_pass,
    add_normals_from_gbuffer,
    gbuffer_bind_group,
    gbuffer_bind_group_layout,
)
from ..lightgrid import LightGridHandles, grid_bind_group, grid_layout
from ..scene_gpu import SceneGpu
from .culling import add_tile_culling

# forward_plus imports .culling, which runs this module first: bind the module,
# not its names, so that either import order works (its pipeline is looked up
# when a frame is built).
from .. import forward_plus

__all__ = ["add_path", "add_tiled_shading_pass"]


def _shading_pipeline(rc):
    def build():
        dev = rc.ctx.device
        mod = rc.cache.module(
            load_wgsl("ember.paths.tiled", "tiled_shading.wgsl"), "tiled-shading"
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
                rc.layouts.frame_lit,
                gbuffer_bind_group_layout(rc),
                out_layout,
                grid_layout(rc),
            ],
        )
        pipe = dev.create_compute_pipeline(
            label="tiled-shading",
            layout=layout,
            compute={"module": mod, "entry_point": "cs_shade"},
        )
        return out_layout, pipe

    return rc.cache.get(("tiled-shading",), build)


def add_tiled_shading_pass(
    fg,
    rc,
    sg: SceneGpu,
    prep: FramePrep,
    gbuffer: GBuffer,
    grid: LightGridHandles,
    shadow,
) -> TextureHandle:
    """Shade the G-buffer tile by tile from the tiles' opaque light lists.

    Parameters
    ----------
    fg, rc, sg, prep
        Frame graph, renderer, uploaded scene and frame preparation.
    gbuffer
        The G-buffer (:func:`ember.paths.deferred.add_gbuffer_pass`).
    grid
        The tile lists (:func:`~ember.paths.tiled.culling.add_tile_culling`).
    shadow
        The sun's shadow map handle, or None.

    Returns
    -------
    TextureHandle
        The new ``rgba16float`` HDR colour (written as a storage texture): lit
        surfaces, and the sky where the depth is 0.
    """
    w, h = prep.width, prep.height
    spec = grid.spec
    out_layout, pipe = _shading_pipeline(rc)

    def setup(b):
        hdr = b.write(
            b.create_texture(
                "hdr_color", TextureDesc(width=w, height=h, format=HDR_FORMAT)
            ),
            "storage",
        )
        gbuffer.sample(b)
        for r in grid.reads:
            b.read(r, "storage")
        if shadow is not None:
            b.sample(shadow)
        return hdr

    def execute(ctx, hdr):
        lit = rc.lit_bind_group(sg, ctx.view(shadow) if shadow is not None else None)
        out_view = ctx.view(hdr)
        out = rc.bind_group_cached(
            ("tiled-shading-output", out_view),
            lambda: rc.ctx.device.create_bind_group(
                label="tiled-shading-output",
                layout=out_layout,
                entries=[{"binding": 0, "resource": out_view}],
            ),
        )
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, lit)
        cp.set_bind_group(1, gbuffer_bind_group(rc, ctx, gbuffer))
        cp.set_bind_group(2, out)
        cp.set_bind_group(3, grid_bind_group(rc, ctx, grid))
        cp.dispatch_workgroups(spec.tiles_x, spec.tiles_y)
        cp.end()

    return fg.add_pass("tiled_shading", setup, execute, kind="compute")


def add_path(fg, rc, sg: SceneGpu, prep: FramePrep, settings, *, normals: bool):
    """Add the tiled deferred path's passes; returns ``(hdr, depth, normals)``.

    Passes: shadow map, G-buffer (and the normals AOV decoded from it), tile
    culling of the G-buffer depth, the tiled compute shading, then the sorted
    transparent pass with the forward+ blended pipeline.
    """
    shadow = add_shadow_pass(fg, rc, sg, prep, settings)
    gbuffer = add_gbuffer_pass(fg, rc, sg, prep)
    nrm = None
    if normals:
        nrm = add_normals_from_gbuffer(fg, rc, gbuffer, prep)
        if rc.normal_tap is not None:
            rc.normal_tap(fg, nrm)
    grid = add_tile_culling(fg, rc, sg, prep, settings, gbuffer.depth)
    hdr = add_tiled_shading_pass(fg, rc, sg, prep, gbuffer, grid, shadow)
    hdr = add_transparent_pass(
        fg,
        rc,
        sg,
        prep,
        hdr,
        gbuffer.depth,
        shadow,
        pipeline_for=lambda bt: forward_plus.forward_plus_pipeline(
            rc, alpha_mask=False, double_sided=bt.double_sided, blend=True
        ),
        bind3=lambda ctx: grid_bind_group(rc, ctx, grid),
        reads=grid.reads,
    )
    return hdr, gbuffer.depth, nrm
