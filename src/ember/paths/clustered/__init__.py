"""Clustered forward path: the sun's shadow map, a depth/normal prepass (so each
pixel is shaded once), cluster (froxel) light assignment in compute, then the
lit surfaces, each fragment shading the unbounded lights and its froxel's list,
the sky, and transparent surfaces sorted back to front with the same lists.

After "Clustered Deferred and Forward Shading" (Olsson, Billeter & Assarsson,
HPG 2012) and "Practical Clustered Shading" (Persson, 2013). The light
assignment is :func:`~ember.paths.clustered.culling.add_cluster_culling`, which
the visibility-buffer path shares.
"""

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
from .culling import add_cluster_culling, cluster_grid_spec, cluster_lists_reference

__all__ = [
    "add_cluster_culling",
    "add_path",
    "cluster_grid_spec",
    "cluster_lists_reference",
    "clustered_pipeline",
]

_PREMULTIPLIED = {"src_factor": "one", "dst_factor": "one-minus-src-alpha"}


def clustered_pipeline(rc, *, alpha_mask: bool, double_sided: bool, blend: bool):
    """The lit mesh pipeline with the light grid in group 3: opaque (depth equal
    to the prepass) or blended (in front of it)."""
    key = ("clustered", alpha_mask, double_sided, blend)

    def build():
        code = load_wgsl(
            "ember.paths.clustered", "clustered.wgsl", {"ALPHA_MASK": alpha_mask}
        )
        mod = rc.cache.module(code, "clustered")
        target = {"format": HDR_FORMAT}
        if blend:
            target["blend"] = {
                "color": {**_PREMULTIPLIED, "operation": "add"},
                "alpha": {**_PREMULTIPLIED, "operation": "add"},
            }
        return rc.ctx.device.create_render_pipeline(
            label="clustered-transparent" if blend else "clustered-opaque",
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
    """Add the clustered path's passes; returns ``(hdr, depth, normals)`` handles.

    Parameters
    ----------
    fg
        The frame graph.
    rc
        The renderer.
    sg
        The scene on the GPU.
    prep
        The frame's preparation.
    settings
        The :class:`~ember.view.View` (``clusters`` shapes the light grid).
    normals
        Also write world-space normals for the normal AOV.

    Returns
    -------
    tuple
        Handles of the HDR colour, the reversed-Z depth and the normals (None
        when not asked for).
    """
    shadow = add_shadow_pass(fg, rc, sg, prep, settings)
    depth, nrm = add_prepass(fg, rc, sg, prep, normals=normals)
    if nrm is not None and rc.normal_tap is not None:
        rc.normal_tap(fg, nrm)
    grid = add_cluster_culling(fg, rc, sg, prep, settings)

    def bind3(ctx):
        return grid_bind_group(rc, ctx, grid)

    hdr, depth = add_lit_opaque_pass(
        fg,
        rc,
        sg,
        prep,
        depth,
        shadow,
        name="clustered_opaque",
        key=("clustered",),
        pipeline_for=lambda bt: clustered_pipeline(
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
        pipeline_for=lambda bt: clustered_pipeline(
            rc, alpha_mask=False, double_sided=bt.double_sided, blend=True
        ),
        bind3=bind3,
        reads=grid.reads,
    )
    return hdr, depth, nrm
