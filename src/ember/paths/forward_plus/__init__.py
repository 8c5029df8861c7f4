"""Forward+ path: a depth prepass, tile light culling from its depth, then every
fragment shades the unbounded lights and its tile's list ("Forward+", Harada,
McKee & Yang, 2012); transparent surfaces use the tiles' transparent lists."""

from __future__ import annotations

from .. import RenderPath
from ..common import add_lit_opaque_pass, add_prepass
from ..lightgrid.tiles import add_tile_culling

__all__ = ["PATH"]


def add_lighting(f) -> None:
    """Cull the lights per tile from the prepass depth, then shade with them."""
    f.resources.light_grid = add_tile_culling(f, f.resources.depth)
    add_lit_opaque_pass(f, name="forward_plus_opaque", light_grid=True)


PATH = RenderPath("forward_plus", add_prepass, add_lighting)
