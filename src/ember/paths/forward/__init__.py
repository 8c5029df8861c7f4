"""Forward path: a depth prepass (so each pixel is shaded once), then every
light for every shaded fragment (the brute-force baseline)."""

from __future__ import annotations

from .. import RenderPath
from ..common import add_lit_opaque_pass, add_prepass

__all__ = ["PATH"]


def add_lighting(f) -> None:
    """Shade the prepass's surfaces with every light."""
    add_lit_opaque_pass(f, name="forward_opaque", light_grid=False)


PATH = RenderPath("forward", add_prepass, add_lighting)
