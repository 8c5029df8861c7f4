"""Baked ambient occlusion (:class:`ember.ao.Baked`): nothing is computed per
frame. The occlusion was ray-traced offline into the materials' occlusion
textures (``ember bake-ao``, :func:`ember.ao.bake.bake_ao`), which the shared
surface shading already applies, so the lighting keeps the neutral
screen-space term. The texture made here is only what the ``ao`` output
shows: the opaque meshes drawn again where the depth equals the geometry
stage's, each writing its material's occlusion (texture times strength, 1
without a texture); the background is 1.
"""

from __future__ import annotations

from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from ..paths.common import DEPTH_FORMAT, depth_test, draw_opaque, mesh_pipeline

__all__ = ["AO_FORMAT", "add"]

#: The ``ao`` output's format, as every method's.
AO_FORMAT = "r16float"


def _pipeline(f, *, alpha_mask: bool, double_sided: bool):
    def build():
        code = load_wgsl("ember.ao", "baked.wgsl", {"ALPHA_MASK": alpha_mask})
        return mesh_pipeline(
            f,
            label="baked-ao",
            module=f.cache.module(code, "baked-ao"),
            layout=f.layouts.mesh_basic,
            fragment="fs_baked_ao",
            targets=[AO_FORMAT],
            double_sided=double_sided,
            depth=depth_test("equal"),
        )

    return f.cache.get(("baked-ao", alpha_mask, double_sided), build)


def add(f, settings, depth, normals):
    """The ``ao`` output of baked AO: the materials' occlusion at each pixel
    (``r16float``, full size, 1 = open). ``settings``' radius and resolution
    were the bake's; ``normals`` are not needed."""
    w, h = f.size

    def setup(b):
        f.read_draw_lists(b)
        b.read(depth, "attachment")
        desc = TextureDesc(width=w, height=h, format=AO_FORMAT)
        return b.write(b.create_texture("baked_ao", desc))

    def execute(ctx, target):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(target),
                    "load_op": "clear",
                    "store_op": "store",
                    # Open where no surface is drawn (the sky).
                    "clear_value": (1.0, 0.0, 0.0, 0.0),
                }
            ],
            depth_stencil_attachment={
                "view": ctx.view(depth),
                "depth_read_only": True,
            },
        )
        draw_opaque(
            rp,
            f,
            segment=0,
            bind0=f.frame_bind_group(),
            pipeline_for=lambda bt: _pipeline(
                f, alpha_mask=bt.alpha_mask, double_sided=bt.double_sided
            ),
            key=("baked_ao",),
            color_formats=[AO_FORMAT],
            depth_format=DEPTH_FORMAT,
            depth_read_only=True,
        )
        rp.end()

    return f.add_pass("baked_ao", setup, execute)
