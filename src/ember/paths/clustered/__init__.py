"""Clustered forward path: a depth prepass (so each pixel is shaded once),
cluster (froxel) light assignment in compute, then the lit surfaces, each
fragment shading the unbounded lights and its froxel's list.

After "Clustered Deferred and Forward Shading" (Olsson, Billeter & Assarsson,
HPG 2012) and "Practical Clustered Shading" (Persson, 2013). The assignment
(:func:`~ember.paths.lightgrid.clusters.add_cluster_culling`) needs no depth
buffer; the visibility-buffer path shares it, and the froxel lists cover every
depth, so transparent surfaces use them too.
"""

from __future__ import annotations

from .. import RenderPath
from ..common import add_lit_opaque_pass, add_prepass
from ..lightgrid.clusters import add_cluster_culling

__all__ = ["PATH"]


def add_lighting(f) -> None:
    """Assign the lights to froxels, then shade with the froxel lists."""
    f.resources.light_grid = add_cluster_culling(f)
    add_lit_opaque_pass(f, name="clustered_opaque", light_grid=True)


PATH = RenderPath("clustered", add_prepass, add_lighting)
