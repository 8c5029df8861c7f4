"""Forward+ path: a depth prepass, tile light culling from its depth, then every
fragment shades the unbounded lights and its tile's list ("Forward+", Harada,
McKee & Yang, 2012); transparent surfaces use the tiles' transparent lists."""

from __future__ import annotations

from ...gpu.shaders import load_wgsl
from ..common import (
    DEPTH_FORMAT,
    HDR_FORMAT,
    FramePrep,
    add_lit_opaque_pass,
    add_prepass,
    add_shadow_pass,
    add_transparent_pass,
)
from ..lightgrid import grid_bind_group, mesh_grid_layout
from ..scene_gpu import VERTEX_BUFFERS, SceneGpu
from ..tiled.culling import add_tile_culling

__all__ = ["add_path", "forward_plus_pipeline"]

_PREMULTIPLIED = {
    "src_factor": "one",
    "dst_factor": "one-minus-src-alpha",
    "operation": "add",
}


def forward_plus_pipeline(rc, *, alpha_mask: bool, double_sided: bool, blend: bool):
    """The tile-lit mesh pipeline: opaque (depth equal to the prepass) or
    blended (premultiplied, in front of it)."""
    key = ("forward_plus", alpha_mask, double_sided, blend)

    def build():
        code = load_wgsl(
            "ember.paths.forward_plus",
            "forward_plus.wgsl",
            {"ALPHA_MASK": alpha_mask},
        )
        mod = rc.cache.module(code, "forward_plus")
        target = {"format": HDR_FORMAT}
        if blend:
            target["blend"] = {"color": _PREMULTIPLIED, "alpha": _PREMULTIPLIED}
        return rc.ctx.device.create_render_pipeline(
            label="forward-plus-transparent" if blend else "forward-plus-opaque",
            layout=mesh_grid_layout(rc),
            vertex={"module": mod, "entry_point": "vs_main", "buffers": VERTEX_BUFFERS},
            primitive={
                "topology": "triangle-list",
                "front_face": "ccw",
                "cull_mode": "none" if double_sided else "back",
            },
            depth_stencil={
                "format": DEPTH_FORMAT,
                "depth_write_enabled": False,
                "depth_compare": "greater-equal" if blend else "equal",
            },
            fragment={
                "module": mod,
                "entry_point": "fs_transparent" if blend else "fs_opaque",
                "targets": [target],
            },
        )

    return rc.cache.get(key, build)


def add_path(fg, rc, sg: SceneGpu, prep: FramePrep, settings, *, normals: bool):
    """Add the forward+ path's passes; returns ``(hdr, depth, normals)`` handles.

    Passes: shadow map, depth prepass (and the normals AOV), tile culling of
    the prepass depth, the lit opaque pass with the sky, then the sorted
    transparent pass.
    """
    shadow = add_shadow_pass(fg, rc, sg, prep, settings)
    depth, nrm = add_prepass(fg, rc, sg, prep, normals=normals)
    if nrm is not None and rc.normal_tap is not None:
        rc.normal_tap(fg, nrm)
    grid = add_tile_culling(fg, rc, sg, prep, settings, depth)

    def bind3(ctx):
        return grid_bind_group(rc, ctx, grid)

    hdr, depth = add_lit_opaque_pass(
        fg,
        rc,
        sg,
        prep,
        depth,
        shadow,
        name="forward_plus_opaque",
        key=("forward_plus",),
        pipeline_for=lambda bt: forward_plus_pipeline(
            rc, alpha_mask=bt.alpha_mask, double_sided=bt.double_sided, blend=False
        ),
        bind3=bind3,
        reads=grid.reads,
    )
    hdr = add_transparent_pass(
        fg,
        rc,
        sg,
        prep,
        hdr,
        depth,
        shadow,
        pipeline_for=lambda bt: forward_plus_pipeline(
            rc, alpha_mask=False, double_sided=bt.double_sided, blend=True
        ),
        bind3=bind3,
        reads=grid.reads,
    )
    return hdr, depth, nrm
