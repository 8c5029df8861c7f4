"""The stages every rendering path runs alike: the GPU culling of prepare, the
sun's shadow map, motion vectors, the sky, and the transparent surfaces.

Each is a function of the :class:`~ember.frame.FrameContext` that reads and
writes :class:`~ember.frame.FrameResources`; the frame builder
(:func:`ember.frame.builder.build_frame`) calls them in order.
"""

from __future__ import annotations

from ..frame.resources import ShadowMap
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from .common import (
    DEPTH_FORMAT,
    HDR_FORMAT,
    NORMAL_FORMAT,
    SHADOW_FORMAT,
    draw_opaque,
    lit_mesh_pipeline,
    prepass_pipeline,
    record_draws,
)
from .scene_gpu import VERTEX_BUFFERS

__all__ = [
    "MOTION_FORMAT",
    "add_gpu_culling_stage",
    "add_mesh_normals",
    "add_motion_vectors",
    "add_neutral_ao",
    "add_shadows",
    "add_sky",
    "add_transparent",
]

#: Screen motion in uv units per frame; half floats hold 1/2048 of a pixel at
#: 4K across the whole range a frame can move.
MOTION_FORMAT = "rg16float"


def add_gpu_culling_stage(f) -> None:
    """Prepare on the GPU: frustum-cull the opaque instances into the indirect
    draw arguments and visible-instance lists every mesh pass reads."""
    from .culling import add_gpu_culling

    f.resources.draw_lists = add_gpu_culling(f)


def add_shadows(f) -> None:
    """The sun's shadow map (conventional depth, slope-scaled bias), when the
    scene has a shadowed sun and the view has shadows."""
    prep = f.prep
    if not prep.shadow_enabled:
        f.resources.shadow_map = None
        return
    res = f.view.shadows.resolution

    def setup(b):
        t = b.create_texture(
            "shadow_map", TextureDesc(width=res, height=res, format=SHADOW_FORMAT)
        )
        f.read_draw_lists(b)
        return b.write(t)

    def execute(ctx, shadow):
        rp = ctx.begin_render_pass(
            color_attachments=[],
            depth_stencil_attachment={
                "view": ctx.view(shadow),
                "depth_clear_value": 1.0,
                "depth_load_op": "clear",
                "depth_store_op": "store",
            },
        )
        draw_opaque(
            rp,
            f,
            segment=1,
            bind0=f.frame_bind_group(),
            pipeline_for=lambda bt: prepass_pipeline(
                f,
                alpha_mask=bt.alpha_mask,
                double_sided=bt.double_sided,
                normals=False,
                shadow=True,
            ),
            key=("shadow",),
            color_formats=[],
            depth_format=SHADOW_FORMAT,
        )
        rp.end()

    tex = f.add_pass("shadow_map", setup, execute)
    f.resources.shadow_map = ShadowMap(tex, prep.shadow_view_proj, res)


def add_neutral_ao(f) -> None:
    """The screen-space stage's default: ambient occlusion of 1 everywhere (a
    1x1 imported texture), until an AO method writes its own."""
    svc = f.services
    f.resources.ao = f.graph.import_texture(
        "ao_none", svc.no_ao, TextureDesc(width=1, height=1, format="r8unorm")
    )


def _sky_pipeline(f):
    def build():
        mod = f.cache.module(load_wgsl("ember.shaders", "common/sky.wgsl"), "sky")
        return f.device.create_render_pipeline(
            label="sky",
            layout=f.layouts.sky,
            vertex={"module": mod, "entry_point": "vs_sky", "buffers": []},
            primitive={"topology": "triangle-list"},
            depth_stencil={
                "format": DEPTH_FORMAT,
                "depth_write_enabled": False,
                "depth_compare": "equal",
            },
            fragment={
                "module": mod,
                "entry_point": "fs_sky",
                "targets": [{"format": HDR_FORMAT}],
            },
        )

    return f.cache.get(("sky",), build)


def add_sky(f) -> None:
    """The background, once for every path: drawn on the far plane where the
    depth still holds it (reversed Z 0), so covered pixels are never shaded."""
    r = f.resources

    def setup(b):
        b.read(r.depth, "attachment")
        f.read_lighting_inputs(b)  # the sky's group 0 is the lit passes'
        return b.write(r.hdr)

    def execute(ctx, hdr):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {"view": ctx.view(hdr), "load_op": "load", "store_op": "store"}
            ],
            depth_stencil_attachment={
                "view": ctx.view(r.depth),
                "depth_read_only": True,
            },
        )
        rp.set_bind_group(0, f.lit_bind_group(ctx))
        rp.set_pipeline(_sky_pipeline(f))
        rp.draw(3)
        rp.end()

    r.hdr = f.add_pass("sky", setup, execute)


def add_transparent(f) -> None:
    """Blend the transparent instances, sorted far to near, over the HDR colour,
    shaded forward in every path, with the frame's light grid where the path
    built one (``FrameResources.light_grid``), else with every light."""
    from .lightgrid import grid_bind_group

    r = f.resources
    prep = f.prep
    if not prep.transparent:
        return
    grid = r.light_grid

    def setup(b):
        out = b.write(r.hdr)
        b.read(r.depth, "attachment")
        f.read_draw_lists(b)
        f.read_lighting_inputs(b)
        if grid is not None:
            for h in grid.reads:
                b.read(h, "storage")
        return out

    def execute(ctx, out):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {"view": ctx.view(out), "load_op": "load", "store_op": "store"}
            ],
            depth_stencil_attachment={
                "view": ctx.view(r.depth),
                "depth_read_only": True,
            },
        )
        rp.set_bind_group(0, f.lit_bind_group(ctx))
        if grid is not None:
            rp.set_bind_group(3, grid_bind_group(f, ctx, grid))
        record_draws(
            rp,
            f.scene,
            prep.transparent,
            lambda bt: lit_mesh_pipeline(
                f,
                light_grid=grid is not None,
                alpha_mask=False,
                double_sided=bt.double_sided,
                blend=True,
            ),
        )
        rp.end()

    r.hdr = f.add_pass("forward_transparent", setup, execute)


def _normals_pipeline(f, *, alpha_mask: bool, double_sided: bool):
    def build():
        code = load_wgsl(
            "ember.shaders",
            "common/prepass.wgsl",
            {"ALPHA_MASK": alpha_mask, "WRITE_NORMALS": True},
        )
        mod = f.cache.module(code, "prepass")
        return f.device.create_render_pipeline(
            label="mesh-normals",
            layout=f.layouts.mesh_basic,
            vertex={"module": mod, "entry_point": "vs_main", "buffers": VERTEX_BUFFERS},
            primitive={
                "topology": "triangle-list",
                "front_face": "ccw",
                "cull_mode": "none" if double_sided else "back",
            },
            depth_stencil={
                "format": DEPTH_FORMAT,
                "depth_write_enabled": False,
                "depth_compare": "equal",
            },
            fragment={
                "module": mod,
                "entry_point": "fs_prepass",
                "targets": [{"format": NORMAL_FORMAT}],
            },
        )

    return f.cache.get(("mesh-normals", alpha_mask, double_sided), build)


def add_mesh_normals(f) -> None:
    """Normals for a path whose geometry stage writes none (the visibility
    buffer): the opaque meshes drawn again where the depth equals the geometry
    stage's, writing what the forward prepass writes. Culled unless read."""
    w, h = f.size
    r = f.resources

    def setup(b):
        f.read_draw_lists(b)
        b.read(r.depth, "attachment")
        return b.write(
            b.create_texture(
                "normals", TextureDesc(width=w, height=h, format=NORMAL_FORMAT)
            )
        )

    def execute(ctx, nrm):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(nrm),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0.0, 0.0, 0.0, 0.0),
                }
            ],
            depth_stencil_attachment={
                "view": ctx.view(r.depth),
                "depth_read_only": True,
            },
        )
        draw_opaque(
            rp,
            f,
            segment=0,
            bind0=f.frame_bind_group(),
            pipeline_for=lambda bt: _normals_pipeline(
                f, alpha_mask=bt.alpha_mask, double_sided=bt.double_sided
            ),
            key=("mesh-normals",),
            color_formats=[NORMAL_FORMAT],
            depth_format=DEPTH_FORMAT,
            depth_read_only=True,
        )
        rp.end()

    r.normals = f.add_pass("mesh_normals", setup, execute)


def _motion_pipeline(f, *, alpha_mask: bool, double_sided: bool, sky: bool):
    def build():
        code = load_wgsl(
            "ember.shaders", "common/motion.wgsl", {"ALPHA_MASK": alpha_mask}
        )
        mod = f.cache.module(code, "motion")
        if sky:
            vertex = {"module": mod, "entry_point": "vs_sky", "buffers": []}
            primitive = {"topology": "triangle-list"}
            layout = f.layouts.sky_basic
            entry = "fs_sky"
        else:
            vertex = {
                "module": mod,
                "entry_point": "vs_motion",
                "buffers": VERTEX_BUFFERS,
            }
            primitive = {
                "topology": "triangle-list",
                "front_face": "ccw",
                "cull_mode": "none" if double_sided else "back",
            }
            layout = f.layouts.mesh_basic
            entry = "fs_motion"
        return f.device.create_render_pipeline(
            label="motion-sky" if sky else "motion",
            layout=layout,
            vertex=vertex,
            primitive=primitive,
            depth_stencil={
                "format": DEPTH_FORMAT,
                "depth_write_enabled": False,
                "depth_compare": "equal",
            },
            fragment={
                "module": mod,
                "entry_point": entry,
                "targets": [{"format": MOTION_FORMAT}],
            },
        )

    key = ("motion", alpha_mask, double_sided, sky)
    return f.cache.get(key, build)


def add_motion_vectors(f) -> None:
    """Screen motion of every pixel since the previous frame: the opaque meshes
    drawn where the depth equals the geometry stage's with this frame's and
    the previous frame's transforms (per instance) and view-projections, then
    the sky's motion from the camera's rotation alone. Culled unless read."""
    w, h = f.size
    r = f.resources

    def setup(b):
        f.read_draw_lists(b)
        b.read(r.depth, "attachment")
        return b.write(
            b.create_texture(
                "motion", TextureDesc(width=w, height=h, format=MOTION_FORMAT)
            )
        )

    def execute(ctx, motion):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(motion),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0.0, 0.0, 0.0, 0.0),
                }
            ],
            depth_stencil_attachment={
                "view": ctx.view(r.depth),
                "depth_read_only": True,
            },
        )
        bind0 = f.frame_bind_group()
        draw_opaque(
            rp,
            f,
            segment=0,
            bind0=bind0,
            pipeline_for=lambda bt: _motion_pipeline(
                f, alpha_mask=bt.alpha_mask, double_sided=bt.double_sided, sky=False
            ),
            key=("motion",),
            color_formats=[MOTION_FORMAT],
            depth_format=DEPTH_FORMAT,
            depth_read_only=True,
        )
        rp.set_bind_group(0, bind0)
        rp.set_pipeline(
            _motion_pipeline(f, alpha_mask=False, double_sided=False, sky=True)
        )
        rp.draw(3)
        rp.end()

    r.motion = f.add_pass("motion_vectors", setup, execute)
