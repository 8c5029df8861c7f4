"""Forward path: every light for every shaded fragment, after a depth/normal
prepass (so each pixel is shaded once), then the sky, then transparent surfaces
sorted back to front."""

from __future__ import annotations

from ..common import FramePrep, add_forward_family, lit_mesh_pipeline
from ..scene_gpu import SceneGpu

__all__ = ["add_path", "forward_pipeline"]


def forward_pipeline(rc, *, alpha_mask: bool, double_sided: bool, blend: bool):
    """The lit mesh pipeline: opaque (depth equal to the prepass) or blended."""
    return lit_mesh_pipeline(
        rc,
        package="ember.paths.forward",
        wgsl="forward.wgsl",
        layout=rc.layouts.mesh_lit,
        alpha_mask=alpha_mask,
        double_sided=double_sided,
        blend=blend,
    )


def add_path(fg, rc, sg: SceneGpu, prep: FramePrep, settings, *, normals: bool):
    """Add the forward path's passes; returns ``(hdr, depth, normals)`` handles."""
    return add_forward_family(
        fg,
        rc,
        sg,
        prep,
        settings,
        normals=normals,
        name="forward",
        pipeline=lambda **kw: forward_pipeline(rc, **kw),
    )
