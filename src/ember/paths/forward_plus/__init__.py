"""Forward+ path: a depth prepass, tile light culling from its depth, then every
fragment shades the unbounded lights and its tile's list ("Forward+", Harada,
McKee & Yang, 2012); transparent surfaces use the tiles' transparent lists."""

from __future__ import annotations

from ..common import FramePrep, add_forward_family, lit_mesh_pipeline
from ..lightgrid import mesh_grid_layout
from ..scene_gpu import SceneGpu
from ..tiled.culling import add_tile_culling

__all__ = ["add_path", "forward_plus_pipeline"]


def forward_plus_pipeline(rc, *, alpha_mask: bool, double_sided: bool, blend: bool):
    """The tile-lit mesh pipeline: opaque (depth equal to the prepass) or
    blended (premultiplied, in front of it)."""
    return lit_mesh_pipeline(
        rc,
        package="ember.paths.forward_plus",
        wgsl="forward_plus.wgsl",
        layout=mesh_grid_layout(rc),
        alpha_mask=alpha_mask,
        double_sided=double_sided,
        blend=blend,
    )


def add_path(fg, rc, sg: SceneGpu, prep: FramePrep, settings, *, normals: bool):
    """Add the forward+ path's passes; returns ``(hdr, depth, normals)`` handles.

    Passes: shadow map, depth prepass (and the normals AOV), tile culling of
    the prepass depth, the lit opaque pass with the sky, then the sorted
    transparent pass (with the tiles' transparent lists).
    """
    return add_forward_family(
        fg,
        rc,
        sg,
        prep,
        settings,
        normals=normals,
        name="forward_plus",
        pipeline=lambda **kw: forward_plus_pipeline(rc, **kw),
        cull=lambda depth: add_tile_culling(fg, rc, sg, prep, settings, depth),
    )
