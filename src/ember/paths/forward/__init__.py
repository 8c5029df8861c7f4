"""Forward path: every light for every shaded fragment, after a depth/normal
prepass (so each pixel is shaded once), then the sky, then transparent surfaces
sorted back to front."""

from __future__ import annotations

from ...gpu.shaders import load_wgsl
from ...graph import TextureDesc
from ..common import (
    DEPTH_FORMAT,
    HDR_FORMAT,
    FramePrep,
    add_prepass,
    add_shadow_pass,
    draw_opaque,
    read_draw_inputs,
    record_draws,
    sky_pipeline,
)
from ..scene_gpu import VERTEX_BUFFERS, SceneGpu

__all__ = ["add_forward", "forward_pipeline"]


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


def add_forward(fg, rc, sg: SceneGpu, prep: FramePrep, settings, *, normals: bool):
    """Add the forward path's passes; returns ``(hdr, depth, normals)`` handles."""
    shadow = add_shadow_pass(fg, rc, sg, prep, settings)
    depth, nrm = add_prepass(fg, rc, sg, prep, normals=normals)
    if nrm is not None and rc.normal_tap is not None:
        rc.normal_tap(fg, nrm)
    w, h = prep.width, prep.height

    def setup_opaque(b):
        hdr = b.write(
            b.create_texture(
                "hdr_color", TextureDesc(width=w, height=h, format=HDR_FORMAT)
            )
        )
        d = b.write(depth)
        read_draw_inputs(b, prep)
        if shadow is not None:
            b.sample(shadow)
        return hdr, d

    def exec_opaque(ctx, res):
        hdr, d = res
        lit = rc.lit_bind_group(sg, ctx.view(shadow) if shadow is not None else None)
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(hdr),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0, 0, 0, 1),
                }
            ],
            depth_stencil_attachment={
                "view": ctx.view(d),
                "depth_load_op": "load",
                "depth_store_op": "store",
            },
        )
        draw_opaque(
            rp,
            rc,
            sg,
            prep,
            segment=0,
            bind0=lit,
            pipeline_for=lambda bt: forward_pipeline(
                rc, alpha_mask=bt.alpha_mask, double_sided=bt.double_sided, blend=False
            ),
            key=("forward",),
            color_formats=[HDR_FORMAT],
            depth_format=DEPTH_FORMAT,
        )
        rp.set_bind_group(0, lit)
        rp.set_pipeline(sky_pipeline(rc))
        rp.draw(3)
        rp.end()

    hdr, depth = fg.add_pass("forward_opaque", setup_opaque, exec_opaque)

    if prep.transparent:

        def setup_transparent(b):
            out = b.write(hdr)
            b.read(depth, "attachment")
            read_draw_inputs(b, prep)
            if shadow is not None:
                b.sample(shadow)
            return out

        def exec_transparent(ctx, out):
            lit = rc.lit_bind_group(
                sg, ctx.view(shadow) if shadow is not None else None
            )
            rp = ctx.begin_render_pass(
                color_attachments=[
                    {"view": ctx.view(out), "load_op": "load", "store_op": "store"}
                ],
                depth_stencil_attachment={
                    "view": ctx.view(depth),
                    "depth_read_only": True,
                },
            )
            rp.set_bind_group(0, lit)
            record_draws(
                rp,
                sg,
                prep.transparent,
                lambda bt: forward_pipeline(
                    rc, alpha_mask=False, double_sided=bt.double_sided, blend=True
                ),
            )
            rp.end()

        hdr = fg.add_pass("forward_transparent", setup_transparent, exec_transparent)
    return hdr, depth, nrm
