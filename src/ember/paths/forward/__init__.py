"""Forward path: every light for every shaded fragment, after a depth/normal
prepass (so each pixel is shaded once), then the sky, then transparent surfaces
sorted back to front."""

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
from ..scene_gpu import VERTEX_BUFFERS, SceneGpu

__all__ = ["add_path", "forward_pipeline"]


def forward_pipeline(rc, *, alpha_mask: bool, double_sided: bool, blend: bool):
    """The lit mesh pipeline: opaque (depth equal to the prepass) or blended."""
    key = ("forward", alpha_mask, double_sided, blend)

    def build():
        code = load_wgsl(
            "ember.paths.forward", "forward.wgsl", {"ALPHA_MASK": alpha_mask}
        )
        mod = rc.cache.module(code, "forward")
        target = {"format": HDR_FORMAT}
        if blend:
            target["blend"] = {
                "color": {
                    "src_factor": "one",
                    "dst_factor": "one-minus-src-alpha",
                    "operation": "add",
                },
                "alpha": {
                    "src_factor": "one",
                    "dst_factor": "one-minus-src-alpha",
                    "operation": "add",
                },
            }
        return rc.ctx.device.create_render_pipeline(
            label="forward-transparent" if blend else "forward-opaque",
            layout=rc.layouts.mesh_lit,
            vertex={"module": mod, "entry_point": "vs_main", "buffers": VERTEX_BUFFERS},
            primitive={
                "topology": "triangle-list",
                "front_face": "ccw",
                "cull_mode": "none" if double_sided else "back",
            },
            depth_stencil={
                "format": DEPTH_FORMAT,
                "depth_write_enabled": False,
                # Opaque: only the surface the prepass kept. Blended: in front of it.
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
    """Add the forward path's passes; returns ``(hdr, depth, normals)`` handles."""
    shadow = add_shadow_pass(fg, rc, sg, prep, settings)
    depth, nrm = add_prepass(fg, rc, sg, prep, normals=normals)
    if nrm is not None and rc.normal_tap is not None:
        rc.normal_tap(fg, nrm)
    hdr, depth = add_lit_opaque_pass(
        fg,
        rc,
        sg,
        prep,
        depth,
        shadow,
        name="forward_opaque",
        key=("forward",),
        pipeline_for=lambda bt: forward_pipeline(
            rc, alpha_mask=bt.alpha_mask, double_sided=bt.double_sided, blend=False
        ),
    )
    hdr = add_transparent_pass(
        fg,
        rc,
        sg,
        prep,
        hdr,
        depth,
        shadow,
        pipeline_for=lambda bt: forward_pipeline(
            rc, alpha_mask=False, double_sided=bt.double_sided, blend=True
        ),
    )
    return hdr, depth, nrm
