"""The frame builder: every stage of a frame, in order, on one screen.

::

    prepare            culling (GPU), shadow fit and uniforms (CPU)
    shadows            the sun's map, the local lights' atlas
                                                  -> shadow_map, local_shadows
    geometry           the path's: depth, normals (+ G-buffer | IDs); motion
    screen_space       ambient occlusion (neutral until a method is on) -> ao
    lighting           the path's: shading (+ light grid)       -> hdr, light_grid
    sky                the background, once for every path      -> hdr
    before_transparent fog over the opaque surfaces and the sky      -> hdr
    transparent        sorted, forward, shared by every path    -> hdr
    post               supersampling's resolve (MSAA's closes transparent),
                       then POST_STAGES: taa,
                       auto_exposure, bloom, grading, tonemap,
                       display_grading, fxaa                    -> display
    output             readbacks of the asked-for outputs, or a target texture

Every stage reads and writes :class:`~ember.frame.FrameResources`; resources
nobody reads are culled by the graph, so a stage may always offer them. Users'
passes (``View(passes=[...])``) run at the named :data:`POINTS` of the colour's
way through the frame, ``after=`` or ``before=`` one of them.
"""

from __future__ import annotations

import logging

import wgpu

from ..errors import InputError
from ..graph import TextureDesc
from .context import read_u32
from .post import POST_STAGES, Post

log = logging.getLogger("ember")

__all__ = ["POINTS", "SCENE_POINTS", "STAGES", "build_frame", "build_post"]

#: The frame's stages, in order (each pass's ``stage`` in the graph export).
STAGES = (
    "prepare",
    "shadows",
    "geometry",
    "screen_space",
    "lighting",
    "sky",
    "before_transparent",
    "transparent",
    "post",
    "output",
)

#: Points of the scene-linear colour's way before the post chain.
SCENE_POINTS = ("lighting", "sky", "before_transparent", "transparent")

#: Every named point a user's pass can sit ``after`` or ``before``.
POINTS = SCENE_POINTS + tuple(s.name for s in POST_STAGES)


def check_placement(effect) -> tuple[str, str]:
    """``(where, point)`` of an effect, checked against :data:`POINTS`."""
    where, point = effect.placement()
    if point not in POINTS:
        raise InputError(
            f"{type(effect).__name__}: {where}={point!r} is not a named point "
            f"(choose from {', '.join(POINTS)})"
        )
    if where == "before" and point == "lighting":
        raise InputError(
            f"{type(effect).__name__}: there is no colour before 'lighting'; "
            "use after='lighting' or a later point"
        )
    return where, point


def _by_point(passes) -> dict[tuple[str, str], list]:
    out: dict[tuple[str, str], list] = {}
    for p in passes:
        out.setdefault(check_placement(p), []).append(p)
    return out


def _run_user(f, placed, where: str, point: str, color):
    """Run the users' passes placed ``where`` ``point`` on ``color``."""
    if not placed:
        return color
    if f.resources.msaa is not None and placed.get((where, point)):
        # A user's pass reads the colour as a plain texture: resolve MSAA
        # here; the scene stages after this one draw single-sampled.
        from ..aa.msaa import add_msaa_resolve

        add_msaa_resolve(f)
        color = f.resources.hdr
    for effect in placed.get((where, point), ()):
        try:
            color = effect.add(f, color)
        except InputError as exc:
            from .user import UserPassError

            if not isinstance(exc, UserPassError) or f.strict:
                raise
            key = ("warned", str(exc))
            if key not in f.services.failed_passes:
                f.services.failed_passes[key] = str(exc)
                log.warning("%s; rendering without pass %r", exc, effect.pass_name)
    return color


def build_frame(f, path, post: Post, *, passes=(), aovs=(), target=None):
    """Add a whole frame to ``f.graph``; returns the display handle.

    Parameters
    ----------
    f
        The :class:`~ember.frame.FrameContext` (scene, prepared camera, view).
    path
        The :class:`~ember.paths.RenderPath`.
    post
        The post chain's settings (:class:`~ember.frame.post.Post`).
    passes
        Users' effects, each at its named point.
    aovs
        Outputs to read back beside the display image (``depth``, ``normal``,
        ``hdr``).
    target
        A texture (e.g. a window surface's) to write the display image to,
        instead of reading it back.
    """
    from ..effects.fog.passes import add_fog
    from ..paths import stages

    r = f.resources
    placed = _by_point(passes)

    with f.stage("prepare"):
        _add_pre_exposure(f, post)
        if f.prep.gpu_culling:
            stages.add_gpu_culling_stage(f)
            add_visible_count_readback(f)
    with f.stage("shadows"):
        stages.add_shadows(f)
        stages.add_local_shadows(f)
    with f.stage("geometry"):
        path.add_geometry(f)
        # Offered: the pass is added when a later stage first reads it.
        r.offer("motion", lambda: stages.add_motion_vectors(f))
    with f.stage("screen_space"):
        stages.add_screen_space_ao(f)

    scene_stages = (
        ("lighting", path.add_lighting),
        ("sky", stages.add_sky),
        ("before_transparent", add_fog),
        ("transparent", stages.add_transparent),
    )
    for point, add in scene_stages:
        with f.stage(point):
            if point != "lighting":
                r.hdr = _run_user(f, placed, "before", point, r.hdr)
            if add is not None:
                add(f)
            r.hdr = _run_user(f, placed, "after", point, r.hdr)

    # The count reads the finished lit colour, so it closes the last colour
    # stage (there is no stage between transparent and post), after MSAA's
    # resolve to one colour a pixel.
    with f.stage("transparent"):
        if r.msaa is not None:
            from ..aa.msaa import add_msaa_resolve

            add_msaa_resolve(f)
        add_nonfinite_count(f, r.hdr)

    with f.stage("post"):
        aa = post.aa
        if getattr(aa, "method", None) == "ssaa" and aa.factor > 1:
            from ..aa.ssaa import add_ssaa_resolve

            r.hdr = add_ssaa_resolve(f, aa, r.hdr)
        r.display = build_post(f, post, r.hdr, placed)

    with f.stage("output"):
        add_outputs(f, aovs, target)
    return r.display


def _add_pre_exposure(f, post: Post) -> None:
    """Under automatic exposure, once a frame has been metered, the lit passes
    write radiance exposed by the previous frame's scale (copied on the GPU)."""
    if post.auto_exposure is None or "auto_exposure" not in f.history:
        return
    state = f.history.get("auto_exposure", lambda: None)
    if state.frames > 0:
        from ..effects.exposure import add_pre_exposure_copy

        add_pre_exposure_copy(f, state)


def build_post(f, post: Post, color, placed=None):
    """The post chain on ``color`` (with users' passes at its points); returns
    the display image. ``ember.post`` runs this on images from elsewhere."""
    placed = placed or {}
    for stage in POST_STAGES:
        color = _run_user(f, placed, "before", stage.name, color)
        color = stage.add(f, post, color)
        color = _run_user(f, placed, "after", stage.name, color)
    return color


# -- output ---------------------------------------------------------------------


def add_readback(f, handle, name: str) -> None:
    """A side-effect pass copying ``handle`` into the renderer's staging buffer
    ``name`` (read after the frame with ``services.readback(...).read()``)."""
    d = f.desc(handle)
    rb = f.services.readback(name, d.width, d.height, d.format)

    def setup(b):
        b.read(handle, "copy_src")
        b.side_effect()

    def execute(ctx, _):
        rb.record(ctx.encoder, ctx.texture(handle))

    f.add_pass(f"readback_{name}", setup, execute, kind="transfer")


def add_outputs(f, aovs, target=None) -> None:
    """The output stage: read back the asked-for AOVs and the display image,
    or write the display image to ``target``."""
    r = f.resources
    if "depth" in aovs:
        add_readback(f, r.depth, "depth")
    if "normal" in aovs:
        add_readback(f, r.normals, "normal")
    if "hdr" in aovs:
        add_readback(f, r.hdr, "hdr")
    if "motion" in aovs:
        add_readback(f, r.motion, "motion")
    if "ao" in aovs:
        add_readback(f, r.ao if r.ao_output is None else r.ao_output, "ao")
    if target is None:
        add_readback(f, r.display, "display")
        f.graph.mark_output(r.display)
    else:
        add_present(f, r.display, target)


def add_present(f, display, target) -> None:
    """Write ``display`` into the imported ``target`` texture: a copy when the
    formats match, else a full-screen conversion (e.g. to a window surface's
    ``bgra8unorm``)."""
    from .passes import add_fullscreen_pass, fullscreen_pipeline

    d = f.desc(display)
    fmt = target.format
    if (target.width, target.height) != (d.width, d.height):
        raise InputError(
            f"output target is {target.width}x{target.height}, the frame "
            f"{d.width}x{d.height}"
        )
    desc = TextureDesc(width=d.width, height=d.height, format=fmt)
    h = f.graph.import_texture("output_target", target, desc)
    if fmt == d.format:

        def setup(b):
            b.read(display, "copy_src")
            return b.write(h, "copy_dst")

        def execute(ctx, dst):
            ctx.encoder.copy_texture_to_texture(
                {"texture": ctx.texture(display)},
                {"texture": ctx.texture(dst)},
                (d.width, d.height, 1),
            )

        f.add_pass("present", setup, execute, kind="transfer")
        return
    from ..gpu.shaders import load_wgsl

    # The display image holds sRGB-encoded values; an -srgb target encodes
    # again on write, so the conversion decodes first.
    decode = fmt.endswith("-srgb")
    add_fullscreen_pass(
        f,
        "present",
        pipeline=lambda: fullscreen_pipeline(
            f,
            (fmt, decode),
            code=lambda: load_wgsl(
                "ember.shaders", "common/present.wgsl", {"DECODE_SRGB": decode}
            ),
            label="present",
            targets=[fmt],
        ),
        output=h,
        bindings={0: display},
    )


def add_visible_count_readback(f) -> None:
    """Copy the camera's draw arguments written by the culling pass; their
    instance counts give the frame's visible-object count."""
    gc = f.scene.gpu_culling(f)
    size = 20 * max(gc.n_batches, 1)
    staging = f.staging_buffer("visible-counts", size)
    args = f.resources.draw_lists[0]

    def setup(b):
        b.read(args, "copy_src")
        b.side_effect()

    def execute(ctx, _):
        ctx.encoder.copy_buffer_to_buffer(ctx.buffer(args), 0, staging, 0, size)

    def after():
        a = read_u32(staging, size // 4)
        return {"_visible_opaque": int(a[1::5].sum())}

    f.add_pass("readback_visible_counts", setup, execute, kind="transfer")
    f.after_frame(after)


def add_nonfinite_count(f, color) -> None:
    """Count the pixels of the lit colour (before the post chain) holding NaN or
    Inf; the frame stats get ``nonfinite_lit_pixels`` and a warning is logged
    when it is not 0, since post effects would hide or spread them."""
    from ..graph import BufferDesc
    from .passes import compute_pipeline

    d = f.desc(color)
    w, h = d.width, d.height
    counter = f.cache.get(
        ("nonfinite-lit-counter",),
        lambda: f.device.create_buffer(
            label="nonfinite-lit-counter",
            size=16,
            usage=wgpu.BufferUsage.STORAGE
            | wgpu.BufferUsage.COPY_SRC
            | wgpu.BufferUsage.COPY_DST,
        ),
    )
    counter_h = f.graph.import_buffer(
        "nonfinite_lit_count", counter, BufferDesc(size=16)
    )
    staging = f.staging_buffer("nonfinite-lit", 4)

    def setup(b):
        b.sample(color)
        b.write(counter_h, "storage")
        b.side_effect()

    def execute(ctx, _):
        from ..gpu.shaders import load_wgsl

        pipe = compute_pipeline(
            f,
            (),
            code=lambda: load_wgsl("ember.shaders", "common/count_nonfinite.wgsl"),
            label="count-nonfinite-lit",
        )
        bg = f.bind_group(
            ("count-nonfinite-lit", pipe, ctx.texture(color), counter),
            lambda: f.device.create_bind_group(
                layout=pipe.get_bind_group_layout(0),
                entries=[
                    {"binding": 0, "resource": ctx.view(color)},
                    {"binding": 1, "resource": {"buffer": counter}},
                ],
            ),
        )
        ctx.encoder.clear_buffer(counter, 0, 16)
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, bg)
        cp.dispatch_workgroups((w + 7) // 8, (h + 7) // 8)
        cp.end()
        ctx.encoder.copy_buffer_to_buffer(counter, 0, staging, 0, 4)

    def after():
        n = int(read_u32(staging)[0])
        if n:
            log.warning(
                "%d of %d pixels are NaN or infinite after lighting; the scene "
                "holds values the GPU cannot shade (look for warnings about its "
                "lights, materials and meshes)",
                n,
                w * h,
            )
        return {"nonfinite_lit_pixels": n}

    f.add_pass("count_nonfinite_lit", setup, execute, kind="compute")
    f.after_frame(after)
