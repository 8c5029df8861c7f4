"""The stages every rendering path runs alike: the GPU culling of prepare, the
sun's shadow map, motion vectors, the sky, and the transparent surfaces.

Each is a function of the :class:`~ember.frame.FrameContext` that reads and
writes :class:`~ember.frame.FrameResources`; the frame builder
(:func:`ember.frame.builder.build_frame`) calls them in order.
"""

from __future__ import annotations

from ..aa.msaa import scene_depth, scene_samples
from ..frame.resources import ShadowMap
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from ..frame.passes import fullscreen_pipeline
from .common import (
    DEPTH_FORMAT,
    HDR_FORMAT,
    NORMAL_FORMAT,
    REACTIVE_FORMAT,
    SHADOW_FORMAT,
    depth_test,
    environment_variant,
    draw_opaque,
    lit_mesh_pipeline,
    mesh_pipeline,
    prepass_pipeline,
    record_draws,
)

__all__ = [
    "MOTION_FORMAT",
    "add_gpu_culling_stage",
    "add_local_shadows",
    "add_mesh_normals",
    "add_motion_vectors",
    "add_neutral_ao",
    "add_screen_space_ao",
    "add_shadows",
    "add_sky",
    "add_transparent",
    "redraw_opaque",
    "redraw_pipeline",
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
    """The sun's shadow map (conventional depth, slope-scaled bias), one layer
    a cascade, when the scene has a shadowed sun and the view has shadows."""
    prep = f.prep
    if not prep.shadow_enabled:
        f.resources.shadow_map = None
        return
    res = f.view.shadows.resolution
    layers = len(prep.shadow_cascades)

    def setup(b):
        t = b.create_texture(
            "shadow_map",
            TextureDesc(
                width=res,
                height=res,
                format=SHADOW_FORMAT,
                depth_or_array_layers=layers,
            ),
        )
        f.read_draw_lists(b)
        return b.write(t)

    def execute(ctx, shadow):
        for c in range(layers):
            rp = ctx.begin_render_pass(
                color_attachments=[],
                depth_stencil_attachment={
                    "view": ctx.view(
                        shadow,
                        dimension="2d",
                        base_array_layer=c,
                        array_layer_count=1,
                    ),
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
                pipeline_for=lambda bt, c=c: prepass_pipeline(
                    f,
                    alpha_mask=bt.alpha_mask,
                    double_sided=bt.double_sided,
                    normals=False,
                    shadow=True,
                    cascade=c,
                ),
                key=("shadow", c),
                color_formats=[],
                depth_format=SHADOW_FORMAT,
            )
            rp.end()

    tex = f.add_pass("shadow_map", setup, execute)
    f.resources.shadow_map = ShadowMap(
        tex, prep.shadow_view_proj, res, list(prep.shadow_cascades)
    )


def add_local_shadows(f) -> None:
    """The spot and point lights' shadows, packed into one depth atlas
    (:mod:`ember.paths.local_shadows`)."""
    from .local_shadows import add_local_shadows as add

    add(f)


def add_screen_space_ao(f) -> None:
    """The screen-space stage: the view's AO method (:mod:`ember.ao`) from the
    depth and normals, or the neutral 1.0 without one. Baked AO is in the
    materials, so lighting gets the neutral term and the ``ao`` output the
    baked one."""
    settings = f.view.ao if f.view is not None else None
    add_neutral_ao(f)
    if settings is None:
        return
    from ..ao import add_ao

    r = f.resources
    out = add_ao(f, settings, r.depth, r.normals)
    if settings.method == "baked":
        r.ao_output = out
    else:
        r.ao = out


def add_neutral_ao(f) -> None:
    """The screen-space stage's default: ambient occlusion of 1 everywhere (a
    1x1 imported texture), until an AO method writes its own."""
    svc = f.services
    f.resources.ao = f.graph.import_texture(
        "ao_none", svc.no_ao, TextureDesc(width=1, height=1, format="r8unorm")
    )


def _sky_pipeline(f, samples: int):
    # The sky shades no surface: common/lighting.wgsl's coat lobe is left out.
    env = {**environment_variant(f.view), "CLEARCOAT": False}
    return fullscreen_pipeline(
        f,
        tuple(env.items()),
        code=lambda: load_wgsl("ember.shaders", "common/sky.wgsl", env),
        targets=[HDR_FORMAT],
        label="sky",
        layout=f.layouts.sky,
        vertex="vs_sky",
        entry="fs_sky",
        depth=depth_test("equal"),
        samples=samples,
    )


def add_sky(f) -> None:
    """The background, once for every path: drawn on the far plane where the
    depth still holds it (reversed Z 0), so covered pixels are never shaded."""
    r = f.resources
    depth = scene_depth(f)
    samples = scene_samples(f)

    def setup(b):
        b.read(depth, "attachment")
        f.read_lighting_inputs(b)  # the sky's group 0 is the lit passes'
        # Drawn into the lighting pass's render pass when that one draws to the
        # HDR colour over the same depth (every path but tiled's compute).
        b.merge_render_pass()
        return b.write(r.hdr)

    def execute(ctx, hdr):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {"view": ctx.view(hdr), "load_op": "load", "store_op": "store"}
            ],
            depth_stencil_attachment={
                "view": ctx.view(depth),
                "depth_read_only": True,
            },
        )
        rp.set_bind_group(0, f.lit_bind_group(ctx))
        rp.set_pipeline(_sky_pipeline(f, samples))
        rp.draw(3)
        rp.end()

    r.hdr = f.add_pass("sky", setup, execute)


def add_transparent(f) -> None:
    """Blend the transparent instances, sorted far to near, over the HDR colour,
    shaded forward in every path, with the frame's light grid where the path
    built one (``FrameResources.light_grid``), else with every light. Under
    TAA (with ``Taa.reactive``) they also write ``FrameResources.reactive``,
    the largest alpha over each pixel."""
    from .lightgrid import grid_bind_group

    r = f.resources
    prep = f.prep
    if not prep.transparent:
        return
    grid = r.light_grid
    depth = scene_depth(f)
    samples = scene_samples(f)
    aa = f.view.aa
    reactive = getattr(aa, "method", None) == "taa" and aa.reactive > 0.0
    w, h = f.size

    def setup(b):
        out = b.write(r.hdr)
        b.read(depth, "attachment")
        f.read_draw_lists(b)
        f.read_lighting_inputs(b)
        b.merge_render_pass()  # after the sky, unless a pass sits between
        if grid is not None:
            for hd in grid.reads:
                b.read(hd, "storage")
        if not reactive:
            return out
        desc = TextureDesc(
            width=w, height=h, format=REACTIVE_FORMAT, sample_count=samples
        )
        return out, b.write(b.create_texture("reactive", desc))

    def execute(ctx, targets):
        out, mask = targets if reactive else (targets, None)
        colors = [{"view": ctx.view(out), "load_op": "load", "store_op": "store"}]
        if mask is not None:
            colors.append(
                {
                    "view": ctx.view(mask),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0.0, 0.0, 0.0, 0.0),
                }
            )
        rp = ctx.begin_render_pass(
            color_attachments=colors,
            depth_stencil_attachment={
                "view": ctx.view(depth),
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
                clearcoat=bt.clearcoat,
                samples=samples,
                reactive=reactive,
            ),
        )
        rp.end()

    written = f.add_pass("forward_transparent", setup, execute)
    if reactive:
        r.hdr, r.reactive = written
    else:
        r.hdr = written


def redraw_pipeline(
    f,
    label: str,
    package: str,
    file: str,
    values: dict,
    *,
    fragment: str,
    fmt: str,
    alpha_mask: bool,
    double_sided: bool,
    vertex: str | None = None,
):
    """A pipeline that draws the opaque meshes again into one ``fmt`` target
    where the depth equals the geometry stage's (:func:`redraw_opaque`):
    ``file`` of ``package`` with ``values`` and ``ALPHA_MASK``, built once per
    variant."""

    def build():
        code = load_wgsl(package, file, {**values, "ALPHA_MASK": alpha_mask})
        extra = {} if vertex is None else {"vertex": vertex}
        return mesh_pipeline(
            f,
            label=label,
            module=f.cache.module(code, label),
            layout=f.layouts.mesh_basic,
            fragment=fragment,
            targets=[fmt],
            double_sided=double_sided,
            depth=depth_test("equal"),
            **extra,
        )

    key = (label, tuple(sorted(values.items())), alpha_mask, double_sided)
    return f.cache.get(key, build)


def _normals_pipeline(f, *, alpha_mask: bool, double_sided: bool):
    return redraw_pipeline(
        f,
        "mesh-normals",
        "ember.shaders",
        "common/prepass.wgsl",
        {"WRITE_NORMALS": True, "ALPHA_COVERAGE": False},
        fragment="fs_prepass",
        fmt=NORMAL_FORMAT,
        alpha_mask=alpha_mask,
        double_sided=double_sided,
    )


def _motion_pipeline(f, *, alpha_mask: bool, double_sided: bool):
    return redraw_pipeline(
        f,
        "motion",
        "ember.shaders",
        "common/motion.wgsl",
        {},
        vertex="vs_motion",
        fragment="fs_motion",
        fmt=MOTION_FORMAT,
        alpha_mask=alpha_mask,
        double_sided=double_sided,
    )


def _motion_sky_pipeline(f):
    return fullscreen_pipeline(
        f,
        (),
        code=lambda: load_wgsl(
            "ember.shaders", "common/motion.wgsl", {"ALPHA_MASK": False}
        ),
        targets=[MOTION_FORMAT],
        label="motion-sky",
        layout=f.layouts.sky_basic,
        vertex="vs_sky",
        entry="fs_sky",
        depth=depth_test("equal"),
    )


def redraw_opaque(
    f,
    name: str,
    texture: str,
    fmt: str,
    pipeline_for,
    after=None,
    clear=(0.0, 0.0, 0.0, 0.0),
):
    """Pass ``name``: the opaque meshes drawn again into a new ``fmt`` target
    ``texture``, cleared to ``clear``, where the depth equals the geometry
    stage's (the depth is read only), and then ``after(rp)``; returns the
    target's handle. ``pipeline_for(batch)`` gives each batch's pipeline
    (:func:`redraw_pipeline`)."""
    w, h = f.size
    r = f.resources

    def setup(b):
        f.read_draw_lists(b)
        b.read(r.depth, "attachment")
        desc = TextureDesc(width=w, height=h, format=fmt)
        return b.write(b.create_texture(texture, desc))

    def execute(ctx, target):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(target),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": clear,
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
            pipeline_for=pipeline_for,
            key=(name,),
            color_formats=[fmt],
            depth_format=DEPTH_FORMAT,
            depth_read_only=True,
        )
        if after is not None:
            rp.set_bind_group(0, bind0)
            after(rp)
        rp.end()

    return f.add_pass(name, setup, execute)


def add_mesh_normals(f) -> None:
    """Normals for a path whose geometry stage writes none (the visibility
    buffer): the opaque meshes drawn again where the depth equals the geometry
    stage's, writing what the forward prepass writes. Culled unless read."""
    f.resources.normals = redraw_opaque(
        f,
        "mesh_normals",
        "normals",
        NORMAL_FORMAT,
        lambda bt: _normals_pipeline(
            f, alpha_mask=bt.alpha_mask, double_sided=bt.double_sided
        ),
    )


def add_motion_vectors(f) -> None:
    """Screen motion of every pixel since the previous frame: the opaque meshes
    drawn where the depth equals the geometry stage's with this frame's and
    the previous frame's transforms (per instance) and view-projections, then
    the sky's motion from the camera's rotation alone. Culled unless read."""

    def sky(rp):
        rp.set_pipeline(_motion_sky_pipeline(f))
        rp.draw(3)

    f.resources.motion = redraw_opaque(
        f,
        "motion_vectors",
        "motion",
        MOTION_FORMAT,
        lambda bt: _motion_pipeline(
            f, alpha_mask=bt.alpha_mask, double_sided=bt.double_sided
        ),
        after=sky,
    )
