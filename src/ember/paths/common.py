"""What every rendering path shares: the frame's preparation on the CPU (camera
and shadow matrices, frustum culling into draw lists) and the mesh-drawing
machinery (prepass and lit mesh pipelines, render bundles of indirect draws).

The stages every path runs alike (shadows, sky, transparent surfaces, motion
vectors) are in :mod:`ember.paths.stages`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from ..aa.msaa import add_msaa_prepass, msaa_samples, scene_depth, scene_samples
from .scene_gpu import VERTEX_BUFFERS, SceneGpu


DEPTH_FORMAT = "depth32float"
HDR_FORMAT = "rgba16float"
NORMAL_FORMAT = "rgba16float"
SHADOW_FORMAT = "depth32float"
#: TAA's reactive mask: how much a transparent surface covers each pixel.
REACTIVE_FORMAT = "r8unorm"


_EYE4 = np.eye(4)
_EYE4.flags.writeable = False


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
    shadow_view_proj: np.ndarray = field(default_factory=lambda: _EYE4)
    shadow_enabled: bool = False
    #: One orthographic view-projection per shadow cascade (the first is
    #: ``shadow_view_proj`` with one cascade), and each cascade's far view depth.
    shadow_cascades: list[np.ndarray] = field(default_factory=list)
    shadow_splits: list[float] = field(default_factory=list)
    visible_objects: int = 0
    indirect: np.ndarray | None = None
    visible: np.ndarray | None = None
    transparent_visible: np.ndarray | None = None
    camera_world: np.ndarray = field(default_factory=lambda: _EYE4)
    #: Whether the opaque and shadow lists come from the GPU culling pass.
    gpu_culling: bool = False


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


def shadow_far(prep: FramePrep, distance: float) -> float:
    """The view depth shadows reach: ``distance``, or the far plane when nearer."""
    return distance if prep.far is None else min(distance, prep.far)


def cascade_splits(near: float, far: float, count: int, lam: float) -> list[float]:
    """Far view depth of each of ``count`` cascades covering ``near``..``far``.

    The practical split scheme of Zhang et al., "Parallel-Split Shadow Maps
    for Large-scale Virtual Environments" (2006): split ``i`` of ``N`` is
    ``lam * n * (f / n) ** (i / N) + (1 - lam) * (n + (f - n) * i / N)``, a
    blend of the logarithmic split (even texel density in perspective) and
    the uniform one. The last split is ``far`` exactly."""
    out = []
    for i in range(1, count + 1):
        t = i / count
        log = near * (far / near) ** t
        uni = near + (far - near) * t
        out.append(lam * log + (1.0 - lam) * uni)
    out[-1] = far
    return out


def frustum_sphere(
    prep: FramePrep, distance: float, near: float | None = None
) -> tuple[np.ndarray, float]:
    """Centre and radius of the sphere around the camera's frustum from the
    near plane (or view depth ``near``) to ``distance`` (or the far plane, when
    nearer), in world space. Its radius depends only on the two depths and the
    projection, not on the camera's position or orientation."""
    cam_world = prep.camera_world
    far = shadow_far(prep, distance)
    p = prep.proj
    txy = np.array([1.0 / p[0, 0], 1.0 / p[1, 1]])
    vs = np.empty((8, 3))
    for k, z in enumerate((prep.near if near is None else near, far)):
        vs[4 * k : 4 * k + 4, :2] = _CORNER_SIGNS * txy * z
        vs[4 * k : 4 * k + 4, 2] = -z
    wc = vs @ cam_world[:3, :3].T + cam_world[:3, 3]
    f_center = wc.mean(axis=0)
    return f_center, float(np.sqrt(((wc - f_center) ** 2).sum(axis=1).max()))


def fit_shadow(
    prep: FramePrep,
    sg: SceneGpu,
    sun_dir: np.ndarray,
    resolution: int,
    distance: float,
    frustum: tuple[np.ndarray, float] | None = None,
) -> np.ndarray:
    """Orthographic sun view-projection around what the camera sees within
    ``distance`` (or the scene, when smaller), snapped to whole texels so the
    shadow does not shimmer as the camera moves. ``frustum`` is
    :func:`frustum_sphere`'s result, when the caller keeps it.

    The part that follows the scene's bounds is plain float arithmetic: it
    runs every frame in which objects move."""
    f_center, f_radius = frustum or frustum_sphere(prep, distance)
    (lx, ly, lz), (hx, hy, hz) = (b.tolist() for b in sg.bounds)
    s_radius = 0.5 * math.sqrt((hx - lx) ** 2 + (hy - ly) ** 2 + (hz - lz) ** 2)
    if s_radius < f_radius:
        center, radius = (0.5 * (lx + hx), 0.5 * (ly + hy), 0.5 * (lz + hz)), s_radius
    else:
        center, radius = f_center.tolist(), f_radius
    radius = max(radius, 1e-3)
    # The light view is anchored at the world origin, so the centre moves through
    # it continuously and can be snapped to the texel grid.
    light_view, z_near, z_far = sg.sun_frame(sun_dir)
    texel = 2.0 * radius / resolution
    snap = [
        math.floor((r0 * center[0] + r1 * center[1] + r2 * center[2] + r3) / texel)
        * texel
        for r0, r1, r2, r3 in light_view[:2].tolist()
    ]
    depth = z_far - z_near
    ortho = np.array(
        [
            [1.0 / radius, 0.0, 0.0, -snap[0] / radius],
            [0.0, 1.0 / radius, 0.0, -snap[1] / radius],
            [0.0, 0.0, -1.0 / depth, -z_near / depth],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    return ortho @ light_view


def fit_cascades(
    prep: FramePrep, sg: SceneGpu, sun_dir: np.ndarray, sh
) -> tuple[list[float], list[np.ndarray]]:
    """Split distances and one :func:`fit_shadow` projection per cascade of
    ``sh`` (a :class:`~ember.view.Shadows`), each fitted to the bounding sphere
    of its slice of the view frustum (so its size does not change as the camera
    turns) and snapped to whole texels (so it does not shimmer as it moves)."""
    far = shadow_far(prep, sh.distance)
    splits = cascade_splits(prep.near, far, sh.cascades, sh.split_lambda)
    mats = []
    for lo, hi in zip([prep.near, *splits[:-1]], splits, strict=True):
        sphere = frustum_sphere(prep, hi, near=lo)
        mats.append(fit_shadow(prep, sg, sun_dir, sh.resolution, hi, sphere))
    return splits, mats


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
    vp, cam_world = sg.memo(
        "camera", (view_m, proj), lambda: (proj @ view_m, np.linalg.inv(view_m))
    )
    prep = FramePrep(
        width,
        height,
        view_m,
        proj,
        vp,
        cam_world[:3, 3],
        near,
        far,
        camera_world=cam_world,
        gpu_culling=gpu_culling,
    )
    if sg.sun is not None and settings.shadows is not None and sg.sun[0].cast_shadows:
        # Toward the sun: the light shines down its node's -Z.
        sh = settings.shadows
        sun_world = sg.sun[1]
        camera = (view_m, proj, near, far, sh.distance)
        frustum = sg.memo(
            "shadow-frustum", camera, lambda: frustum_sphere(prep, sh.distance)
        )
        prep.shadow_view_proj = sg.memo(
            "shadow-fit",
            (*camera, sun_world, sh.resolution, sg.bounds_rev),
            lambda: fit_shadow(
                prep,
                sg,
                sun_world[:3, 2] / np.linalg.norm(sun_world[:3, 2]),
                sh.resolution,
                sh.distance,
                frustum,
            ),
        )
        prep.shadow_cascades = [prep.shadow_view_proj]
        prep.shadow_splits = [shadow_far(prep, sh.distance)]
        if sh.cascades > 1:
            sun_dir = sun_world[:3, 2] / np.linalg.norm(sun_world[:3, 2])
            prep.shadow_splits, prep.shadow_cascades = sg.memo(
                "shadow-cascades",
                (
                    *camera,
                    sun_world,
                    sh.resolution,
                    sh.cascades,
                    sh.split_lambda,
                    sg.bounds_rev,
                ),
                lambda: fit_cascades(prep, sg, sun_dir, sh),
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


# -- pipelines -----------------------------------------------------------------


def depth_test(compare: str, *, write: bool = False, fmt: str = DEPTH_FORMAT) -> dict:
    """A wgpu ``depth_stencil`` state testing with ``compare`` (the camera's
    depth is reversed Z: nearer is greater), writing only if ``write``."""
    return {"format": fmt, "depth_write_enabled": write, "depth_compare": compare}


def mesh_pipeline(
    f,
    *,
    label: str,
    module,
    layout,
    fragment: str,
    targets: list,
    double_sided: bool,
    depth: dict,
    vertex: str = "vs_main",
    buffers=VERTEX_BUFFERS,
    samples: int = 1,
    constants: dict | None = None,
):
    """A triangle-list pipeline for the scene's meshes (counter-clockwise front
    faces, back faces culled unless ``double_sided``); ``targets`` are formats
    or wgpu target dicts, ``depth`` a :func:`depth_test` state, ``samples``
    the attachments' sample count (MSAA), ``constants`` the fragment
    shader's override values."""
    fragment = {
        "module": module,
        "entry_point": fragment,
        "targets": [t if isinstance(t, dict) else {"format": t} for t in targets],
    }
    if constants:
        fragment["constants"] = constants
    return f.device.create_render_pipeline(
        label=label,
        layout=layout,
        vertex={"module": module, "entry_point": vertex, "buffers": buffers},
        primitive={
            "topology": "triangle-list",
            "front_face": "ccw",
            "cull_mode": "none" if double_sided else "back",
        },
        depth_stencil=depth,
        multisample={"count": samples},
        fragment=fragment,
    )


def prepass_pipeline(
    f,
    *,
    alpha_mask: bool,
    double_sided: bool,
    normals: bool,
    shadow: bool,
    cascade: int = 0,
    samples: int = 1,
    coverage: bool = False,
):
    """Depth (+ normals) prepass, or the shadow-caster variant (into shadow
    cascade ``cascade``); ``samples`` per pixel (MSAA), and with ``coverage``
    an alpha-masked material's alpha written as sample coverage."""
    coverage = coverage and alpha_mask and samples > 1
    key = ("prepass", alpha_mask, double_sided, normals, shadow, cascade)
    key += (samples, coverage)

    def build():
        code = load_wgsl(
            "ember.shaders",
            "common/prepass.wgsl",
            {
                "ALPHA_MASK": alpha_mask,
                "WRITE_NORMALS": normals and not shadow,
                "ALPHA_COVERAGE": coverage,
            },
        )
        mod = f.cache.module(code, "prepass")
        depth = depth_test(
            # The shadow map uses conventional depth; the camera, reversed Z.
            "less" if shadow else "greater",
            write=True,
            fmt=SHADOW_FORMAT if shadow else DEPTH_FORMAT,
        )
        depth.update(depth_bias=0, depth_bias_slope_scale=1.5 if shadow else 0.0)
        return mesh_pipeline(
            f,
            label="shadow-casters" if shadow else "depth-prepass",
            module=mod,
            layout=f.layouts.mesh_basic,
            vertex=(f"vs_shadow{cascade or ''}" if shadow else "vs_main"),
            fragment="fs_prepass",
            targets=[NORMAL_FORMAT] if (normals and not shadow) else [],
            double_sided=double_sided or shadow,
            depth=depth,
            samples=samples,
            constants={"SAMPLES": samples} if coverage else None,
        )

    return f.cache.get(key, build)


_PREMULTIPLIED = {
    "src_factor": "one",
    "dst_factor": "one-minus-src-alpha",
    "operation": "add",
}
_MAX_OP = {"src_factor": "one", "dst_factor": "one", "operation": "max"}
_MAX = {"color": _MAX_OP, "alpha": _MAX_OP}


def environment_variant(view) -> dict[str, object]:
    """Whether ambient light comes from the view's environment map (image-based
    lighting, ``common/environment.wgsl``) or the scene's sky hemisphere, and
    whether its diffuse occlusion takes GTAO's multi-bounce fit: pipeline
    variants of every shader that includes ``common/lighting.wgsl``."""
    ao = view.ao
    bounce = {
        "AO_MULTI_BOUNCE": bool(getattr(ao, "multi_bounce", False)),
        # GTAO's bent normal in the AO buffer, for the specular occlusion
        "AO_BENT": bool(getattr(ao, "bent_normals", False)),
    }
    env = view.environment
    if env is None:
        return {"IBL": False, **bounce}
    return {"IBL": True, "IBL_COMPENSATION": bool(env.energy_compensation), **bounce}


def shading_variant(view, clearcoat: bool = False) -> dict[str, object]:
    """The switches of the shaders that shade surfaces as template values:
    the environment (:func:`environment_variant`), whether the surfaces may
    have a ``KHR_materials_clearcoat`` coat (``clearcoat``: its lobe is shaded)
    and, for ``common/shadow.wgsl``, cascade count, PCF taps, PCSS and the
    cascade tint. They are pipeline variants, never uniforms that branches
    test (lavapipe specialises a shader on such uniforms' values and keeps
    every copy)."""
    env = {**environment_variant(view), "CLEARCOAT": bool(clearcoat)}
    sh = view.shadows
    n = 1 if sh is None else int(sh.cascades)
    # The splits a point's view depth is compared with: the first n - 1.
    mask = "vec4f(" + ", ".join("1.0" if i < n - 1 else "0.0" for i in range(4)) + ")"
    if sh is None:  # no sun shadow: the smallest variant, never sampled
        return {
            **env,
            "SHADOW_CASCADES": 1,
            "SHADOW_SPLIT_MASK": mask,
            "SHADOW_TAPS": 0,
            "SHADOW_PCSS": False,
            "SHADOW_DEBUG": False,
        }
    return {
        **env,
        "SHADOW_CASCADES": n,
        "SHADOW_SPLIT_MASK": mask,
        "SHADOW_TAPS": (int(sh.pcf_kernel) - 1) // 2,
        "SHADOW_PCSS": bool(sh.pcss),
        "SHADOW_DEBUG": bool(sh.debug_cascades),
    }


def shading_key(view, clearcoat: bool = False) -> tuple:
    """:func:`shading_variant` as a pipeline-cache key."""
    return tuple(sorted(shading_variant(view, clearcoat).items()))


def scene_has_clearcoat(sg) -> bool:
    """Whether an opaque batch of the uploaded scene ``sg`` has a coat: the
    screen-space resolves, which shade every material at once, then take the
    coated variant."""
    return any(b.clearcoat and not b.blend for b in sg.batches)


def lit_mesh_pipeline(
    f,
    *,
    light_grid: bool,
    alpha_mask: bool,
    double_sided: bool,
    blend: bool,
    clearcoat: bool = False,
    samples: int = 1,
    reactive: bool = False,
):
    """A lit mesh pipeline (``common/lit_mesh.wgsl``): opaque surfaces drawn
    where the depth equals the geometry stage's, or blended ones (premultiplied,
    in front of it). ``light_grid`` shades with a tile or cluster light grid
    bound in group 3; otherwise every light is looped over. ``samples`` is
    the targets' sample count (MSAA); ``reactive`` (blended ones) also writes
    TAA's reactive mask to an ``r8unorm`` second target.
    """
    reactive = reactive and blend
    key = (
        "lit-mesh",
        light_grid,
        alpha_mask,
        double_sided,
        blend,
        shading_key(f.view, clearcoat),
        samples,
        reactive,
    )

    def build():
        code = load_wgsl(
            "ember.shaders",
            "common/lit_mesh.wgsl",
            {
                "ALPHA_MASK": alpha_mask,
                "LIGHT_GRID": light_grid,
                "REACTIVE": reactive,
                **shading_variant(f.view, clearcoat),
            },
        )
        mod = f.cache.module(code, "lit-mesh")
        target = {"format": HDR_FORMAT}
        if blend:
            target["blend"] = {"color": _PREMULTIPLIED, "alpha": _PREMULTIPLIED}
        targets = [target]
        if reactive:
            targets.append({"format": REACTIVE_FORMAT, "blend": _MAX})
        if light_grid:
            from .lightgrid import mesh_grid_layout

            layout = mesh_grid_layout(f)
        else:
            layout = f.layouts.mesh_lit
        return mesh_pipeline(
            f,
            label=f"lit-mesh-{'transparent' if blend else 'opaque'}",
            module=mod,
            layout=layout,
            fragment="fs_transparent" if blend else "fs_opaque",
            targets=targets,
            double_sided=double_sided,
            # Opaque: only the surface the geometry stage kept. Blended: in
            # front of it.
            depth=depth_test("greater-equal" if blend else "equal"),
            samples=samples,
        )

    return f.cache.get(key, build)


def record_draws(
    rp, sg: SceneGpu, draws: list[Draw], pipeline_for, instances=None
) -> int:
    """Record ``draws`` into render pass ``rp``; returns the draw-call count.

    State changes are skipped when consecutive draws share them, so a steady
    frame costs one Python call per draw plus one per material change.
    ``instances`` is group 2 (default: the scene's instance bind group).
    """
    rp.set_vertex_buffer(0, sg.vertex_buffer)
    rp.set_index_buffer(sg.index_buffer, "uint32")
    rp.set_bind_group(2, sg.instances_bind_group if instances is None else instances)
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


def draw_opaque(
    rp,
    f,
    *,
    segment: int,
    bind0,
    pipeline_for,
    key: tuple,
    color_formats: list[str],
    depth_format: str,
    bind3=None,
    scene=None,
    depth_read_only: bool = False,
    samples: int = 1,
) -> None:
    """Draw the opaque/masked batches of ``segment`` (0 camera, 1 shadow).

    With ``indirect-first-instance`` the draws are a render bundle of
    indexed-indirect calls, recorded once per scene and pipeline set and replayed
    every frame, while the per-frame instance counts come from the indirect
    buffer; a steady frame then records one call here instead of one per batch.
    Without the feature the draws are recorded directly. ``bind3`` is the light
    grid group of the paths that have one; ``scene`` replaces ``f.scene`` (a
    view of it through other buffers); ``depth_read_only`` and ``samples`` must
    match the render pass's attachments.
    """
    sg = f.scene if scene is None else scene
    prep = f.prep
    if not f.indirect_draws:
        rp.set_bind_group(0, bind0)
        if bind3 is not None:
            rp.set_bind_group(3, bind3)
        record_draws(rp, sg, prep.opaque if segment == 0 else prep.shadow, pipeline_for)
        return

    def build():
        enc = f.device.create_render_bundle_encoder(
            label=f"bundle-{key[0]}",
            color_formats=color_formats,
            depth_stencil_format=depth_format,
            sample_count=samples,
            depth_read_only=depth_read_only,
            stencil_read_only=depth_read_only,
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

    bundle = f.bind_group(
        ("bundle", *key, sg, bind0, bind3, depth_read_only, samples), build
    )
    rp.execute_bundles([bundle])


def record_geometry_pass(
    f, ctx, depth, colors, pipeline_for, *, key, color_formats, samples=1, **draw
) -> None:
    """The render pass of a geometry stage (a depth prepass, a G-buffer, the
    visibility IDs): ``depth`` cleared to the far plane (reversed Z 0), the
    ``colors`` attachments, the opaque batches drawn with
    ``pipeline_for(batch)``; ``draw`` goes on to :func:`draw_opaque`
    (``bind3``, ``scene``)."""
    rp = ctx.begin_render_pass(
        color_attachments=colors,
        depth_stencil_attachment={
            "view": ctx.view(depth),
            "depth_clear_value": 0.0,
            "depth_load_op": "clear",
            "depth_store_op": "store",
        },
    )
    draw_opaque(
        rp,
        f,
        segment=0,
        bind0=f.frame_bind_group(),
        pipeline_for=pipeline_for,
        key=key,
        color_formats=color_formats,
        depth_format=DEPTH_FORMAT,
        samples=samples,
        **draw,
    )
    rp.end()


def add_prepass(f) -> None:
    """The forward family's geometry stage: depth (reversed Z) and the normals
    (world normal, roughness) as an optional second target, which the graph
    drops when nothing reads the normals."""
    w, h = f.size
    r = f.resources

    def setup(b):
        f.read_draw_lists(b)
        depth = b.write(
            b.create_texture(
                "depth", TextureDesc(width=w, height=h, format=DEPTH_FORMAT)
            )
        )
        nrm = b.write(
            b.create_texture(
                "normals", TextureDesc(width=w, height=h, format=NORMAL_FORMAT)
            ),
            optional=True,
        )
        return depth, nrm

    def execute(ctx, res):
        depth, nrm = res
        with_normals = ctx.has(nrm)
        colors = []
        if with_normals:
            colors.append(
                {
                    "view": ctx.view(nrm),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0.0, 0.0, 0.0, 0.0),
                }
            )
        record_geometry_pass(
            f,
            ctx,
            depth,
            colors,
            lambda bt: prepass_pipeline(
                f,
                alpha_mask=bt.alpha_mask,
                double_sided=bt.double_sided,
                normals=with_normals,
                shadow=False,
            ),
            key=("prepass", with_normals),
            color_formats=[NORMAL_FORMAT] if with_normals else [],
        )

    r.depth, r.normals = f.add_pass("depth_prepass", setup, execute)
    samples = msaa_samples(f.view)
    if samples > 1:
        # The scene colour's own depth; the single-sampled one above is for
        # the stages that read depth or normals as textures.
        coverage = bool(f.view.aa.alpha_to_coverage)
        add_msaa_prepass(
            f,
            samples,
            lambda bt: prepass_pipeline(
                f,
                alpha_mask=bt.alpha_mask,
                double_sided=bt.double_sided,
                normals=False,
                shadow=False,
                samples=samples,
                coverage=coverage,
            ),
            coverage,
        )


def lit_alpha_mask(f) -> bool:
    """Whether the lit opaque pass alpha-tests the masked materials: not where
    MSAA's prepass wrote their alpha as coverage (the depth test keeps the
    covered samples, and a test at the pixel's centre would drop the rest)."""
    return f.resources.msaa is None or not f.view.aa.alpha_to_coverage


def add_lit_opaque_pass(f, *, name: str, light_grid: bool) -> None:
    """The forward family's lighting: shade the surfaces the prepass kept (depth
    test ``equal``) into a new HDR target, with every light or with the frame's
    light grid (``light_grid``)."""
    from .lightgrid import grid_bind_group

    w, h = f.size
    r = f.resources
    grid = r.light_grid if light_grid else None
    samples = scene_samples(f)
    depth = scene_depth(f)
    # Decided now: the graph records the pass after MSAA's resolve was added.
    test_masked = lit_alpha_mask(f)

    def setup(b):
        desc = TextureDesc(width=w, height=h, format=HDR_FORMAT, sample_count=samples)
        hdr = b.write(b.create_texture("hdr_color", desc))
        b.read(depth, "attachment")
        f.read_draw_lists(b)
        f.read_lighting_inputs(b)
        if grid is not None:
            for h_ in grid.reads:
                b.read(h_, "storage")
        return hdr

    def execute(ctx, hdr):
        lit = f.lit_bind_group(ctx)
        g3 = grid_bind_group(f, ctx, grid) if grid is not None else None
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
                "view": ctx.view(depth),
                "depth_read_only": True,
            },
        )
        draw_opaque(
            rp,
            f,
            segment=0,
            bind0=lit,
            pipeline_for=lambda bt: lit_mesh_pipeline(
                f,
                light_grid=grid is not None,
                alpha_mask=bt.alpha_mask and test_masked,
                double_sided=bt.double_sided,
                blend=False,
                clearcoat=bt.clearcoat,
                samples=samples,
            ),
            key=("lit-mesh", grid is not None, test_masked),
            color_formats=[HDR_FORMAT],
            depth_format=DEPTH_FORMAT,
            bind3=g3,
            depth_read_only=True,
            samples=samples,
        )
        rp.end()

    r.hdr = f.add_pass(name, setup, execute)
