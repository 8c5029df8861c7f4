"""Per-frame preparation and passes shared by every rendering path: camera and
shadow matrices, frustum culling into draw lists, the frame uniforms, the shadow
map, the depth/normal prepass and the sky."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from .scene_gpu import VERTEX_BUFFERS, SceneGpu

DEPTH_FORMAT = "depth32float"
HDR_FORMAT = "rgba16float"
NORMAL_FORMAT = "rgba16float"
SHADOW_FORMAT = "depth32float"


@dataclass
class Draw:
    """One instanced draw: a batch and its slice of the visible-instance list."""

    batch: int
    first_instance: int
    instance_count: int


@dataclass
class FramePrep:
    """What a frame's passes need, computed once on the CPU."""

    width: int
    height: int
    view: np.ndarray
    proj: np.ndarray
    view_proj: np.ndarray
    camera_pos: np.ndarray
    near: float
    far: float | None
    opaque: list[Draw] = field(default_factory=list)
    transparent: list[Draw] = field(default_factory=list)
    shadow: list[Draw] = field(default_factory=list)
    shadow_view_proj: np.ndarray = field(default_factory=lambda: np.eye(4))
    shadow_enabled: bool = False
    visible_objects: int = 0
    indirect: np.ndarray | None = None
    visible: np.ndarray | None = None
    transparent_visible: np.ndarray | None = None
    draw_inputs: tuple = ()
    camera_world: np.ndarray = field(default_factory=lambda: np.eye(4))


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """World-to-view matrix looking from ``eye`` to ``target`` (-Z forward)."""
    eye = np.asarray(eye, np.float64)
    f = np.asarray(target, np.float64) - eye
    f /= max(np.linalg.norm(f), 1e-12)
    upv = np.asarray(up, np.float64)
    if abs(np.dot(f, upv)) > 0.999:
        upv = (
            np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        )
    s = np.cross(f, upv)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


_CORNER_SIGNS = np.array(
    [[sx, sy] for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)], np.float64
)


def sun_frame(sg: SceneGpu, sun_dir: np.ndarray) -> tuple[np.ndarray, float, float]:
    """Light view anchored at the world origin and the depth range that holds
    every caster in the scene bounds; static for a scene version, so cached."""
    key = tuple(np.round(sun_dir, 12))
    cached = getattr(sg, "_sun_frame", None)
    if cached is not None and cached[0] == key:
        return cached[1]
    light_view = look_at(sun_dir, np.zeros(3))
    lo, hi = sg.bounds
    box = np.array(
        [
            [x, y, z]
            for x in (lo[0], hi[0])
            for y in (lo[1], hi[1])
            for z in (lo[2], hi[2])
        ]
    )
    zs = box @ light_view[2, :3] + light_view[2, 3]
    out = (light_view, -float(zs.max()) - 0.1, -float(zs.min()) + 0.1)
    sg._sun_frame = (key, out)
    return out


def fit_shadow(
    prep: FramePrep, sg: SceneGpu, sun_dir: np.ndarray, resolution: int, distance: float
) -> np.ndarray:
    """Orthographic sun view-projection around what the camera sees within
    ``distance`` (or the scene, when smaller), snapped to whole texels so the
    shadow does not shimmer as the camera moves."""
    cam_world = prep.camera_world
    # Frustum corners from the near plane to the shadow distance, in world space.
    far = distance if prep.far is None else min(distance, prep.far)
    p = prep.proj
    txy = np.array([1.0 / p[0, 0], 1.0 / p[1, 1]])
    vs = np.empty((8, 3))
    for k, z in enumerate((prep.near, far)):
        vs[4 * k : 4 * k + 4, :2] = _CORNER_SIGNS * txy * z
        vs[4 * k : 4 * k + 4, 2] = -z
    wc = vs @ cam_world[:3, :3].T + cam_world[:3, 3]
    f_center = wc.mean(axis=0)
    f_radius = float(np.sqrt(((wc - f_center) ** 2).sum(axis=1).max()))
    lo, hi = sg.bounds
    s_radius = float(0.5 * np.linalg.norm(hi - lo))
    if s_radius < f_radius:
        center, radius = 0.5 * (lo + hi), s_radius
    else:
        center, radius = f_center, f_radius
    radius = max(radius, 1e-3)
    # The light view is anchored at the world origin, so the centre moves through
    # it continuously and can be snapped to the texel grid.
    light_view, z_near, z_far = sun_frame(sg, sun_dir)
    texel = 2.0 * radius / resolution
    c_ls = light_view[:2, :3] @ center + light_view[:2, 3]
    snap = np.floor(c_ls / texel) * texel
    ortho = np.eye(4)
    ortho[0, 0] = 1.0 / radius
    ortho[1, 1] = 1.0 / radius
    ortho[0, 3] = -snap[0] / radius
    ortho[1, 3] = -snap[1] / radius
    ortho[2, 2] = -1.0 / (z_far - z_near)
    ortho[2, 3] = -z_near / (z_far - z_near)
    return ortho @ light_view


def draws_for(
    sg: SceneGpu,
    mask: np.ndarray,
    offset: int,
    args: np.ndarray | None = None,
) -> tuple[list[Draw], np.ndarray]:
    """Group visible items into per-batch draws starting at ``offset`` in the list.

    When ``args`` is given (``(batches, 5)`` uint32), it is filled with the
    indexed-indirect arguments of every batch, zero instances for hidden ones.
    """
    ids = np.nonzero(mask)[0]
    nb = len(sg.batches)
    counts = (
        np.bincount(sg.item_batch[ids], minlength=nb)
        if len(ids)
        else np.zeros(nb, np.int64)
    )
    firsts = offset + np.concatenate([[0], np.cumsum(counts)[:-1]])
    if args is not None:
        args[:] = sg.static_args
        args[:, 1] = counts
        args[:, 4] = firsts
    nz = np.nonzero(counts)[0]
    draws = [Draw(int(b), int(firsts[b]), int(counts[b])) for b in nz]
    return draws, ids.astype(np.uint32)


def prepare_frame(
    sg: SceneGpu,
    view_m: np.ndarray,
    proj: np.ndarray,
    near: float,
    far: float | None,
    width: int,
    height: int,
    settings,
    gpu_culling: bool = False,
) -> FramePrep:
    """Camera and shadow matrices, and the draw lists.

    With ``gpu_culling`` the opaque and shadow lists are left to the culling
    compute pass; otherwise they are computed here (``prep.visible`` from index
    0, ``prep.indirect`` with the same arguments the GPU pass would write).
    Blended instances are always culled and sorted here, far to near, and listed
    from ``sg.transparent_base``.
    """
    vp = proj @ view_m
    cam_world = np.linalg.inv(view_m)
    prep = FramePrep(width, height, view_m, proj, vp, cam_world[:3, 3], near, far)
    prep.camera_world = cam_world
    if sg.sun is not None and settings.shadows is not None and sg.sun[0].cast_shadows:
        # Toward the sun: the light shines down its node's -Z.
        sun_dir = sg.sun[1][:3, 2] / np.linalg.norm(sg.sun[1][:3, 2])
        prep.shadow_view_proj = fit_shadow(
            prep, sg, sun_dir, settings.shadows.resolution, settings.shadows.distance
        )
        prep.shadow_enabled = True
    culling = settings.frustum_culling
    if not gpu_culling:
        nb = len(sg.batches)
        # Indexed-indirect arguments: the camera's batches, then the shadow's.
        prep.indirect = np.zeros((2 * nb, 5), np.uint32)
        vis = sg.cull(vp, culling) & ~sg.item_blend
        prep.opaque, ids = draws_for(sg, vis, 0, prep.indirect[:nb])
        lists = [ids]
        prep.visible_objects = len(ids)
        if prep.shadow_enabled:
            smask = sg.cull(prep.shadow_view_proj, culling) & ~sg.item_blend
            prep.shadow, ids = draws_for(sg, smask, len(lists[0]), prep.indirect[nb:])
            lists.append(ids)
        prep.visible = np.concatenate(lists)
    # Blended instances one by one, farthest first.
    blend = sg.blend_items
    if len(blend):
        tid = blend[sg.cull(vp, culling, blend)]
        depth = (sg.centers[tid] - prep.camera_pos) @ -view_m[2, :3]
        tid = tid[np.argsort(-depth, kind="stable")]
        base = sg.transparent_base
        prep.transparent = [
            Draw(int(sg.item_batch[t]), base + i, 1) for i, t in enumerate(tid)
        ]
        prep.transparent_visible = tid.astype(np.uint32)
        prep.visible_objects += len(tid)
    return prep


def frame_uniforms(prep: FramePrep, sg: SceneGpu, settings) -> np.ndarray:
    """The FrameUniforms block of ``common/frame.wgsl``."""
    u = np.zeros(112, np.float32)
    u[0:16] = prep.view.T.ravel()
    u[16:32] = prep.proj.T.ravel()
    u[32:48] = prep.view_proj.T.ravel()
    u[48:64] = np.linalg.inv(prep.view_proj).T.ravel()
    u[64:80] = prep.shadow_view_proj.T.ravel()
    u[80:83] = prep.camera_pos
    u[83] = 2.0**settings.exposure
    if sg.sun is not None:
        light, world = sg.sun
        d = world[:3, 2]  # toward the sun: the light shines down -Z
        u[84:87] = d / np.linalg.norm(d)
        u[87] = 1.0
        u[88:91] = np.asarray(light.color) * light.intensity
        u[91] = 1.0 if prep.shadow_enabled else 0.0
    u[92:95] = sg.scene.sky_color
    u[96:99] = sg.scene.ground_color
    if settings.shadows is not None and prep.shadow_enabled:
        sh = settings.shadows
        res = sh.resolution
        svp = prep.shadow_view_proj
        # The orthographic scale is along the light's rows, so read it as the
        # length of each row's 3x3 part, not one entry of the rotated matrix.
        radius = 1.0 / max(float(np.linalg.norm(svp[0, :3])), 1e-12)
        depth_range = 1.0 / max(float(np.linalg.norm(svp[2, :3])), 1e-12)
        texel_world = 2.0 * radius / res
        u[100] = 1.0 / res
        u[101] = sh.depth_bias * texel_world / depth_range
        u[102] = sh.normal_bias * texel_world
        u[103] = sh.pcf_radius
    u[104:108] = (prep.width, prep.height, 1.0 / prep.width, 1.0 / prep.height)
    counts = np.array([sg.light_count, sg.global_light_count, 0, 0], np.uint32)
    u[108:112] = counts.view(np.float32)
    return u


# -- pipelines -----------------------------------------------------------------


def _cull_mode(double_sided: bool) -> str:
    return "none" if double_sided else "back"


def prepass_pipeline(
    rc, *, alpha_mask: bool, double_sided: bool, normals: bool, shadow: bool
):
    """Depth (+ normals) prepass, or the shadow-caster variant."""
    key = ("prepass", alpha_mask, double_sided, normals, shadow)

    def build():
        code = load_wgsl(
            "ember.shaders",
            "common/prepass.wgsl",
            {"ALPHA_MASK": alpha_mask, "WRITE_NORMALS": normals and not shadow},
        )
        mod = rc.cache.module(code, "prepass")
        targets = [{"format": NORMAL_FORMAT}] if (normals and not shadow) else []
        return rc.ctx.device.create_render_pipeline(
            label="shadow-casters" if shadow else "depth-prepass",
            layout=rc.layouts.mesh_basic,
            vertex={
                "module": mod,
                "entry_point": "vs_shadow" if shadow else "vs_main",
                "buffers": VERTEX_BUFFERS,
            },
            primitive={
                "topology": "triangle-list",
                "front_face": "ccw",
                "cull_mode": _cull_mode(double_sided or shadow),
            },
            depth_stencil={
                "format": SHADOW_FORMAT if shadow else DEPTH_FORMAT,
                "depth_write_enabled": True,
                # The shadow map uses conventional depth; the camera, reversed Z.
                "depth_compare": "less" if shadow else "greater",
                "depth_bias": 0,
                "depth_bias_slope_scale": 1.5 if shadow else 0.0,
            },
            fragment={"module": mod, "entry_point": "fs_prepass", "targets": targets},
        )

    return rc.cache.get(key, build)


def sky_pipeline(rc, color_format: str = HDR_FORMAT, untouched: tuple[str, ...] = ()):
    """Sky drawn where the depth buffer still holds the far plane.

    ``untouched`` are formats of further colour targets of the same render
    pass that the sky leaves as they are (e.g. a normals target).
    """

    def build():
        code = load_wgsl("ember.shaders", "common/sky.wgsl")
        mod = rc.cache.module(code, "sky")
        targets = [{"format": color_format}]
        targets += [{"format": f, "write_mask": 0} for f in untouched]
        return rc.ctx.device.create_render_pipeline(
            label="sky",
            layout=rc.layouts.sky,
            vertex={"module": mod, "entry_point": "vs_sky", "buffers": []},
            primitive={"topology": "triangle-list"},
            depth_stencil={
                "format": DEPTH_FORMAT,
                "depth_write_enabled": False,
                "depth_compare": "equal",
            },
            fragment={"module": mod, "entry_point": "fs_sky", "targets": targets},
        )

    return rc.cache.get(("sky", color_format, untouched), build)


def record_draws(rp, sg: SceneGpu, draws: list[Draw], pipeline_for) -> int:
    """Record ``draws`` into render pass ``rp``; returns the draw-call count.

    State changes are skipped when consecutive draws share them, so a steady
    frame costs one Python call per draw plus one per material change.
    """
    rp.set_vertex_buffer(0, sg.vertex_buffer)
    rp.set_index_buffer(sg.index_buffer, "uint32")
    rp.set_bind_group(2, sg.instances_bind_group)
    last_pipe = last_mat = None
    batches = sg.batches
    groups = sg.material_bind_groups
    for d in draws:
        b = batches[d.batch]
        pipe = pipeline_for(b)
        if pipe is not last_pipe:
            rp.set_pipeline(pipe)
            last_pipe = pipe
        if b.material_index != last_mat:
            rp.set_bind_group(1, groups[b.material_index])
            last_mat = b.material_index
        rp.draw_indexed(
            b.index_count,
            d.instance_count,
            b.first_index,
            b.base_vertex,
            d.first_instance,
        )
    return len(draws)


def read_draw_inputs(b, prep: FramePrep) -> None:
    """Declare the culling pass's outputs as inputs of a drawing pass."""
    for h in prep.draw_inputs:
        b.read(h, "indirect" if h.name == "draw_args" else "storage")


def draw_opaque(
    rp,
    rc,
    sg: SceneGpu,
    prep: FramePrep,
    *,
    segment: int,
    bind0,
    pipeline_for,
    key: tuple,
    color_formats: list[str],
    depth_format: str,
    bind3=None,
) -> None:
    """Draw the opaque/masked batches of ``segment`` (0 camera, 1 shadow).

    With ``indirect-first-instance`` the draws are a render bundle of
    indexed-indirect calls, recorded once per scene and pipeline set and replayed
    every frame, while the per-frame instance counts come from the indirect
    buffer; a steady frame then records one call here instead of one per batch.
    Without the feature the draws are recorded directly. ``bind3`` is the light
    grid group of the paths that have one.
    """
    if not rc.indirect_draws:
        rp.set_bind_group(0, bind0)
        if bind3 is not None:
            rp.set_bind_group(3, bind3)
        record_draws(rp, sg, prep.opaque if segment == 0 else prep.shadow, pipeline_for)
        return

    def build():
        enc = rc.ctx.device.create_render_bundle_encoder(
            label=f"bundle-{key[0]}",
            color_formats=color_formats,
            depth_stencil_format=depth_format,
            sample_count=1,
        )
        enc.set_bind_group(0, bind0)
        if bind3 is not None:
            enc.set_bind_group(3, bind3)
        enc.set_vertex_buffer(0, sg.vertex_buffer)
        enc.set_index_buffer(sg.index_buffer, "uint32")
        enc.set_bind_group(2, sg.instances_bind_group)
        nb = len(sg.batches)
        last_pipe = last_mat = None
        for i, b in enumerate(sg.batches):
            if b.blend:
                continue
            pipe = pipeline_for(b)
            if pipe is not last_pipe:
                enc.set_pipeline(pipe)
                last_pipe = pipe
            if b.material_index != last_mat:
                enc.set_bind_group(1, sg.material_bind_groups[b.material_index])
                last_mat = b.material_index
            enc.draw_indexed_indirect(sg.indirect_buffer, 20 * (segment * nb + i))
        return enc.finish()

    bundle = rc.bind_group_cached(("bundle", *key, sg, bind0, bind3), build)
    rp.execute_bundles([bundle])


def add_shadow_pass(fg, rc, sg: SceneGpu, prep: FramePrep, settings):
    """The sun's shadow map, or None when there is no shadowed sun."""
    if not prep.shadow_enabled:
        return None
    res = settings.shadows.resolution

    def setup(b):
        t = b.create_texture(
            "shadow_map", TextureDesc(width=res, height=res, format=SHADOW_FORMAT)
        )
        read_draw_inputs(b, prep)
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
            rc,
            sg,
            prep,
            segment=1,
            bind0=rc.frame_bind_group(sg),
            pipeline_for=lambda bt: prepass_pipeline(
                rc,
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

    return fg.add_pass("shadow_map", setup, execute)


def add_prepass(fg, rc, sg: SceneGpu, prep: FramePrep, *, normals: bool):
    """Depth (reversed Z) and, when asked, world normals + roughness."""
    w, h = prep.width, prep.height

    def setup(b):
        read_draw_inputs(b, prep)
        depth = b.write(
            b.create_texture(
                "depth", TextureDesc(width=w, height=h, format=DEPTH_FORMAT)
            )
        )
        nrm = None
        if normals:
            nrm = b.write(
                b.create_texture(
                    "normals", TextureDesc(width=w, height=h, format=NORMAL_FORMAT)
                )
            )
        return depth, nrm

    def execute(ctx, res):
        depth, nrm = res
        colors = []
        if nrm is not None:
            colors.append(
                {
                    "view": ctx.view(nrm),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0.0, 0.0, 0.0, 0.0),
                }
            )
        rp = ctx.begin_render_pass(
            color_attachments=colors,
            depth_stencil_attachment={
                "view": ctx.view(depth),
                "depth_clear_value": 0.0,
                "depth_load_op": "clear",
                "depth_store_op": "store",
            },
        )
        with_normals = nrm is not None
        draw_opaque(
            rp,
            rc,
            sg,
            prep,
            segment=0,
            bind0=rc.frame_bind_group(sg),
            pipeline_for=lambda bt: prepass_pipeline(
                rc,
                alpha_mask=bt.alpha_mask,
                double_sided=bt.double_sided,
                normals=with_normals,
                shadow=False,
            ),
            key=("prepass", with_normals),
            color_formats=[NORMAL_FORMAT] if with_normals else [],
            depth_format=DEPTH_FORMAT,
        )
        rp.end()

    return fg.add_pass("depth_prepass", setup, execute)


def add_lit_opaque_pass(
    fg,
    rc,
    sg: SceneGpu,
    prep: FramePrep,
    depth,
    shadow,
    *,
    name: str,
    pipeline_for,
    key: tuple,
    bind3=None,
    reads=(),
):
    """Shade the prepass's surfaces (depth test ``equal``) into a new HDR target
    and draw the sky behind them; returns ``(hdr, depth)``.

    ``pipeline_for(batch)`` gives the path's lit pipeline, ``bind3`` its light
    grid bind group (or a callable taking the pass context, when it binds graph
    resources) and ``reads`` the handles it samples (light lists).
    """
    w, h = prep.width, prep.height

    def setup(b):
        hdr = b.write(
            b.create_texture(
                "hdr_color", TextureDesc(width=w, height=h, format=HDR_FORMAT)
            )
        )
        d = b.write(depth)
        read_draw_inputs(b, prep)
        if shadow is not None:
            b.sample(shadow)
        for r in reads:
            b.read(r, "storage")
        return hdr, d

    def execute(ctx, res):
        hdr, d = res
        lit = rc.lit_bind_group(sg, ctx.view(shadow) if shadow is not None else None)
        g3 = bind3(ctx) if callable(bind3) else bind3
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
            pipeline_for=pipeline_for,
            key=key,
            color_formats=[HDR_FORMAT],
            depth_format=DEPTH_FORMAT,
            bind3=g3,
        )
        rp.set_bind_group(0, lit)
        rp.set_pipeline(sky_pipeline(rc))
        rp.draw(3)
        rp.end()

    return fg.add_pass(name, setup, execute)


def add_transparent_pass(
    fg,
    rc,
    sg: SceneGpu,
    prep: FramePrep,
    hdr,
    depth,
    shadow,
    *,
    pipeline_for,
    bind3=None,
    reads=(),
):
    """Blend the transparent instances, sorted far to near, over ``hdr``; every
    path shades them forward after its opaque surfaces. Returns the new ``hdr``
    (unchanged when nothing is transparent)."""
    if not prep.transparent:
        return hdr

    def setup(b):
        out = b.write(hdr)
        b.read(depth, "attachment")
        read_draw_inputs(b, prep)
        if shadow is not None:
            b.sample(shadow)
        for r in reads:
            b.read(r, "storage")
        return out

    def execute(ctx, out):
        lit = rc.lit_bind_group(sg, ctx.view(shadow) if shadow is not None else None)
        rp = ctx.begin_render_pass(
            color_attachments=[
                {"view": ctx.view(out), "load_op": "load", "store_op": "store"}
            ],
            depth_stencil_attachment={"view": ctx.view(depth), "depth_read_only": True},
        )
        rp.set_bind_group(0, lit)
        g3 = bind3(ctx) if callable(bind3) else bind3
        if g3 is not None:
            rp.set_bind_group(3, g3)
        record_draws(rp, sg, prep.transparent, pipeline_for)
        rp.end()

    return fg.add_pass("forward_transparent", setup, execute)


_PREMULTIPLIED = {
    "src_factor": "one",
    "dst_factor": "one-minus-src-alpha",
    "operation": "add",
}


def lit_mesh_pipeline(
    rc,
    *,
    package: str,
    wgsl: str,
    layout,
    alpha_mask: bool,
    double_sided: bool,
    blend: bool,
):
    """A lit mesh pipeline of the forward family (forward, forward+, clustered).

    The shader ``package:wgsl`` has ``fs_opaque`` (drawn where the depth equals
    the prepass's) and ``fs_transparent`` (premultiplied, blended over the
    opaque image in front of it); ``layout`` is its pipeline layout.
    """
    key = ("lit-mesh", package, wgsl, alpha_mask, double_sided, blend)

    def build():
        code = load_wgsl(package, wgsl, {"ALPHA_MASK": alpha_mask})
        mod = rc.cache.module(code, wgsl)
        target = {"format": HDR_FORMAT}
        if blend:
            target["blend"] = {"color": _PREMULTIPLIED, "alpha": _PREMULTIPLIED}
        stem = wgsl.removesuffix(".wgsl").replace("_", "-")
        return rc.ctx.device.create_render_pipeline(
            label=f"{stem}-{'transparent' if blend else 'opaque'}",
            layout=layout,
            vertex={"module": mod, "entry_point": "vs_main", "buffers": VERTEX_BUFFERS},
            primitive={
                "topology": "triangle-list",
                "front_face": "ccw",
                "cull_mode": "none" if double_sided else "back",
            },
            depth_stencil={
                "format": DEPTH_FORMAT,
                "depth_write_enabled": False,
                # Opaque: only the surface the prepass kept. Blended: in front.
                "depth_compare": "greater-equal" if blend else "equal",
            },
            fragment={
                "module": mod,
                "entry_point": "fs_transparent" if blend else "fs_opaque",
                "targets": [target],
            },
        )

    return rc.cache.get(key, build)


def add_forward_family(
    fg,
    rc,
    sg: SceneGpu,
    prep: FramePrep,
    settings,
    *,
    normals: bool,
    name: str,
    pipeline,
    cull=None,
):
    """The passes the forward, forward+ and clustered paths share: shadow map,
    depth/normal prepass, an optional light-grid culling ``cull(depth) ->
    LightGridHandles``, the lit opaque pass with the sky and the sorted
    transparent pass. ``pipeline(alpha_mask=, double_sided=, blend=)`` gives
    the lit pipelines. Returns ``(hdr, depth, normals)``.
    """
    from .lightgrid import grid_bind_group

    shadow = add_shadow_pass(fg, rc, sg, prep, settings)
    depth, nrm = add_prepass(fg, rc, sg, prep, normals=normals)
    if nrm is not None and rc.normal_tap is not None:
        rc.normal_tap(fg, nrm)
    grid = cull(depth) if cull is not None else None
    extra = {}
    if grid is not None:
        extra = {
            "bind3": lambda ctx: grid_bind_group(rc, ctx, grid),
            "reads": grid.reads,
        }
    hdr, depth = add_lit_opaque_pass(
        fg,
        rc,
        sg,
        prep,
        depth,
        shadow,
        name=f"{name}_opaque",
        key=(name,),
        pipeline_for=lambda bt: pipeline(
            alpha_mask=bt.alpha_mask, double_sided=bt.double_sided, blend=False
        ),
        **extra,
    )
    hdr = add_transparent_pass(
        fg,
        rc,
        sg,
        prep,
        hdr,
        depth,
        shadow,
        pipeline_for=lambda bt: pipeline(
            alpha_mask=False, double_sided=bt.double_sided, blend=True
        ),
        **extra,
    )
    return hdr, depth, nrm
