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

from ..common import FramePrep, add_forward_family, lit_mesh_pipeline
from ..lightgrid import mesh_grid_layout
from ..scene_gpu import SceneGpu
from .culling import add_cluster_culling, cluster_grid_spec, cluster_lists_reference

__all__ = [
    "add_cluster_culling",
    "add_path",
    "cluster_grid_spec",
    "cluster_lists_reference",
    "clustered_pipeline",
]


def clustered_pipeline(rc, *, alpha_mask: bool, double_sided: bool, blend: bool):
    """The lit mesh pipeline with the light grid in group 3: opaque (depth equal
    to the prepass) or blended (in front of it)."""
    return lit_mesh_pipeline(
        rc,
        package="ember.paths.clustered",
        wgsl="clustered.wgsl",
        layout=mesh_grid_layout(rc),
        alpha_mask=alpha_mask,
        double_sided=double_sided,
        blend=blend,
    )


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
    # The froxel lists cover every depth, so blended surfaces use them too.
    return add_forward_family(
        fg,
        rc,
        sg,
        prep,
        settings,
        normals=normals,
        name="clustered",
        pipeline=lambda **kw: clustered_pipeline(rc, **kw),
        cull=lambda depth: add_cluster_culling(fg, rc, sg, prep, settings),
    )
