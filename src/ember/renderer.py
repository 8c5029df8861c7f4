"""The renderer: builds each frame with the frame builder, executes it and
returns a :class:`Frame`."""

from __future__ import annotations

import logging
import time as time_module
from dataclasses import dataclass, field

import numpy as np

from .aa.msaa import check_msaa, msaa_samples
from .errors import InputError
from .frame.builder import build_frame
from .frame.context import FrameContext, RenderServices
from .frame.post import post_from_view, pre_exposure
from .frame.uniforms import FRAME_UNIFORMS, frame_uniforms
from .gpu.context import GpuContext, get_context
from .graph import FrameGraph
from .paths import render_path
from .paths.common import prepare_frame
from .paths.culling import cull_params
from .paths.local_shadows import check_atlas_size
from .paths.scene_gpu import SceneGpu, StructureChangedError
from .scene.model import Camera, Node, Scene
from .view import View

log = logging.getLogger("ember")

__all__ = ["CameraSpec", "Frame", "Renderer", "frame_camera"]


@dataclass
class Frame:
    """One rendered frame.

    Attributes
    ----------
    image
        ``(H, W, 4)`` uint8 display image, sRGB encoded.
    hdr
        ``(H, W, 4)`` float32 scene-linear HDR colour before exposure, or None.
    depth
        ``(H, W)`` float32 view-space distance along -Z in metres (``inf`` where
        nothing was drawn), or None.
    normal
        ``(H, W, 3)`` float32 world-space shading normals (zero where nothing was
        drawn), or None.
    motion
        ``(H, W, 2)`` float32 screen motion since the previous frame in uv
        units (this frame's uv minus the previous frame's), or None.
    ao
        ``(H, W)`` float32 ambient occlusion (1 = open) of the view's AO
        method, or None; a half-resolution buffer is repeated to full size.
    passes
        ``[{"name", "kind", "stage", "merged_into", "gpu_ms", "cpu_ms"}]`` in
        execution order; ``gpu_ms`` is None without timestamp queries, and for a
        pass whose draws were recorded into the render pass of ``merged_into``
        (its GPU time is that pass's).
    graph
        Frame-graph counters (passes declared/culled, textures and bytes
        requested vs allocated).
    cpu_ms
        Wall time from the call to the submit: culling, graph build, recording,
        submit (excluding the wait for results).
    python_ms
        CPU time of the calling thread over the same span: Python's own cost,
        without waits for the driver.
    adapter
        Adapter name.
    """

    image: np.ndarray
    hdr: np.ndarray | None
    depth: np.ndarray | None
    normal: np.ndarray | None
    passes: list[dict]
    graph: dict
    cpu_ms: float
    python_ms: float
    adapter: str
    size: tuple[int, int]
    stats: dict = field(default_factory=dict)
    motion: np.ndarray | None = None
    ao: np.ndarray | None = None

    def save(self, path, *, overwrite: bool = False) -> None:
        """Write the display image as PNG (refuses to overwrite unless asked)."""
        from .io import save_png

        save_png(self.image, path, overwrite=overwrite)

    def stats_json(self) -> dict:
        """The ``--stats-json`` document."""
        return {
            "adapter": self.adapter,
            "size": list(self.size),
            "passes": [
                {"name": p["name"], "gpu_ms": p["gpu_ms"], "cpu_ms": p["cpu_ms"]}
                for p in self.passes
            ],
            "graph": {
                k: self.graph[k]
                for k in (
                    "passes_declared",
                    "passes_culled",
                    "textures_requested",
                    "textures_allocated",
                    "bytes_requested",
                    "bytes_allocated",
                )
            },
        }


@dataclass
class CameraSpec:
    """A resolved camera: world-to-view matrix and projection parameters."""

    view: np.ndarray
    camera: Camera
    name: str


def frame_camera(scene: Scene, yfov: float = 0.8) -> CameraSpec:
    """A camera that frames the scene's bounds from the front, a little above."""
    lo, hi = scene.bounds()
    center = 0.5 * (lo + hi)
    radius = max(float(0.5 * np.linalg.norm(hi - lo)), 1e-3)
    dist = radius / np.sin(yfov / 2) * 1.05
    direction = np.array([0.35, 0.3, 1.0])
    direction /= np.linalg.norm(direction)
    from .paths.common import look_at

    eye = center + direction * dist
    cam = Camera(
        yfov=yfov, znear=max(dist - radius, radius * 1e-3, 1e-3) * 0.5, name="auto"
    )
    return CameraSpec(look_at(eye, center), cam, "auto")


def _resolve_camera(scene: Scene, camera, cams=None) -> CameraSpec:
    if isinstance(camera, CameraSpec):
        return camera
    if cams is None:
        cams = scene.cameras()
    if camera is None:
        if cams:
            node, cam, world = cams[0]
            return CameraSpec(np.linalg.inv(world), cam, node.name)
        return frame_camera(scene)
    if isinstance(camera, Node):
        for node, cam, world in cams:
            if node is camera:
                return CameraSpec(np.linalg.inv(world), cam, node.name)
        raise InputError(f"camera node {camera.name!r} is not in scene {scene.name!r}")
    if isinstance(camera, str):
        for node, cam, world in cams:
            if node.name == camera or cam.name == camera:
                return CameraSpec(np.linalg.inv(world), cam, node.name)
        names = ", ".join(repr(n.name) for n, _, _ in cams) or "none"
        raise InputError(
            f"scene {scene.name!r} has no camera named {camera!r} (cameras: {names})"
        )
    raise InputError(
        f"camera must be a name, a Node or a CameraSpec, got {type(camera)}"
    )


#: The most pixels a supersampled frame renders, and the most samples a
#: multisampled one keeps: 8192x8192, about 2 GiB of the frame's targets
#: (SSAA 4x4 of 2048x2048, or of 1920x1080 at 33 M; MSAA x4 of 4096x4096).
MAX_SUPERSAMPLED_PIXELS = 8192 * 8192


class Renderer:
    """Renders scenes at a fixed size with one :class:`~ember.View`.

    Parameters
    ----------
    width, height
        Output size in pixels, 1 to the device's largest 2D texture.
    view
        Path, effects and users' passes; default :class:`View`.
    ctx
        GPU context; the process-wide one by default.
    strict
        Treat fallbacks as errors: a user's pass that does not compile raises
        instead of being left out with a warning.

    Rendering many frames reuses pooled textures, cached pipelines and bind
    groups: steady-state frames allocate nothing on the GPU. A scene whose
    nodes move, or whose lights and material factors change, is updated in
    place; only a change of its structure uploads it again.
    """

    def __init__(
        self,
        width: int = 1280,
        height: int = 720,
        view: View | None = None,
        *,
        ctx: GpuContext | None = None,
        strict: bool = False,
    ) -> None:
        self.ctx = ctx or get_context()
        self.width, self.height = self._check_size(width, height)
        if view is not None and not isinstance(view, View):
            raise InputError(f"view must be an ember.View, got {type(view).__name__}")
        self.view = view or View()
        check_atlas_size(self.view.shadows, self.ctx)
        check_msaa(self.view, self.ctx)
        self.strict = bool(strict)
        self.services = RenderServices(self.ctx)
        self._scene_gpu: SceneGpu | None = None
        self._lut_cache = None
        self._post_cache: tuple | None = None
        self._prev_view_proj: np.ndarray | None = None
        self._prev_jitter = (0.0, 0.0)
        #: A sub-pixel offset ``(dx, dy)`` in pixels (x right, y down) to move
        #: the next frames' projection by, or None. TAA sets its own; this is
        #: for accumulating references over offsets of one's own choosing.
        self.subpixel_offset: tuple[float, float] | None = None
        self._uniform_writer = FRAME_UNIFORMS.writer()
        #: Seconds per frame that time and automatic exposure advance by (a fixed
        #: step, so that sequences render the same bytes wherever they run).
        self.frame_seconds = 1.0 / 60.0
        self.frames = 0
        self._time = 0.0
        self._last_context: FrameContext | None = None

    @property
    def supersampling(self) -> int:
        """Samples per pixel along each axis the frame is rendered with (the
        view's :class:`~ember.aa.Ssaa` factor; 1 without)."""
        aa = self.view.aa
        return aa.factor if getattr(aa, "method", None) == "ssaa" else 1

    @property
    def render_size(self) -> tuple[int, int]:
        """The size the frame's passes run at, before any resolve to the
        output size."""
        k = self.supersampling
        scale = getattr(self.view.aa, "render_scale", 1.0)
        if scale != 1.0:
            return (
                max(1, round(self.width * scale)),
                max(1, round(self.height * scale)),
            )
        return self.width * k, self.height * k

    def reset_history(self) -> None:
        """Forget what temporal passes carry from frame to frame (TAA's and
        temporal AO's history, the previous camera, the adapted exposure): call
        it at a camera cut, so the next frame does not blend with the last."""
        self.services.history.reset()
        self._prev_view_proj = None
        self._prev_jitter = (0.0, 0.0)

    def _check_size(self, width, height) -> tuple[int, int]:
        for name, v in (("width", width), ("height", height)):
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
                raise InputError(f"size: {name} must be an integer, got {v!r}")
        limit = self.ctx.max_texture_2d
        if width < 1 or height < 1:
            raise InputError(f"size {width}x{height}: width and height must be >= 1")
        if width > limit or height > limit:
            raise InputError(
                f"size {width}x{height}: exceeds this device's largest texture "
                f"({limit}x{limit} on {self.ctx.name})"
            )
        return int(width), int(height)

    # -- what the services own, for tools and tests --------------------------------

    @property
    def pool(self):
        """The frame graph's pool of transient textures and buffers."""
        return self.services.pool

    @property
    def cache(self):
        """Pipelines and shader modules."""
        return self.services.cache

    @property
    def bind_groups_built(self) -> int:
        """Bind groups and bundles created so far (steady frames create none)."""
        return self.services.bind_groups_built

    @property
    def gpu_culling(self) -> bool:
        """Whether frustum culling runs on the GPU."""
        return self.services.gpu_culling

    @gpu_culling.setter
    def gpu_culling(self, value: bool) -> None:
        self.services.gpu_culling = bool(value)

    @property
    def indirect_draws(self) -> bool:
        """Whether opaque draws replay bundles of indirect draws."""
        return self.services.indirect_draws

    @indirect_draws.setter
    def indirect_draws(self, value: bool) -> None:
        self.services.indirect_draws = bool(value)
        self.services.forget_bind_groups()

    def resize(self, width: int, height: int) -> None:
        """Render at a new size from the next frame on. The pool keeps its
        objects and frees the old size's once they stay unused; history that
        has the old size (temporal state) is reset."""
        w, h = self._check_size(width, height)
        if (w, h) == (self.width, self.height):
            return
        self.width, self.height = w, h
        self.reset_history()

    # -- scene ----------------------------------------------------------------------

    def scene_gpu(self, scene: Scene) -> SceneGpu:
        """The uploaded scene: updated in place, or uploaded again when its
        structure (or ``scene.version``) changed."""
        sg = self._scene_gpu
        # A scene without lights gets a default sun, except under an
        # environment map: the map's light is all there is (the procedural
        # sky has no sun disc of its own, so it keeps the sun).
        env = self.view.environment
        default_lights = self.view.default_lights and (
            env is None or env.source is None
        )
        if (
            sg is not None
            and sg.scene is scene
            and sg.version == scene.version
            and sg._default_lights == default_lights
        ):
            try:
                sg.sync()
                return sg
            except StructureChangedError:
                pass
        if sg is not None:
            self.services.forget_bind_groups()
        svc = self.services
        svc.textures.begin_scene()
        sg = SceneGpu(
            self.ctx,
            scene,
            svc.textures,
            svc.layouts,
            default_lights=default_lights,
        )
        svc.textures.end_scene()
        self._scene_gpu = sg
        return sg

    def _grading_lut(self):
        """The view's LUT, read once per path and modification time."""
        if self.view.lut is None:
            return None

        from .effects.grading import Lut3D, read_lut

        if isinstance(self.view.lut, Lut3D):
            return self.view.lut

        from .io import check_readable

        p = check_readable(self.view.lut, "View.lut")
        key = (str(p.resolve()), p.stat().st_mtime_ns)
        if self._lut_cache is None or self._lut_cache[0] != key:
            self._lut_cache = (key, read_lut(p))
        return self._lut_cache[1]

    def _post(self):
        lut = self._grading_lut()
        c = self._post_cache
        if c is None or c[0] is not self.view or c[1] is not lut:
            self._post_cache = c = (self.view, lut, post_from_view(self.view, lut))
        post = c[2]
        post.stats = {}
        return post

    @property
    def exposure_state(self) -> dict | None:
        """The automatic exposure's adapted state (waits for the GPU), or None."""
        if "auto_exposure" not in self.services.history:
            return None
        state = self.services.history.get("auto_exposure", lambda: None)
        return state.read(self.ctx)

    # -- the frame --------------------------------------------------------------------

    def build(
        self, scene: Scene, camera=None, *, target=None, time: float | None = None
    ) -> tuple[FrameGraph, dict]:
        """Prepare the frame (culling, uniforms) and build its graph (not run).

        Returns the graph and ``{"prep", "camera", "scene_gpu", "context",
        "post"}``.
        """
        sg = self.scene_gpu(scene)
        cacheable = camera is None or isinstance(camera, str)
        spec = sg.camera_specs.get(camera) if cacheable else None
        if spec is None:
            spec = _resolve_camera(scene, camera, sg.cameras)
            if cacheable:
                sg.camera_specs[camera] = spec
        cam = spec.camera
        proj = cam.projection(self.width / self.height)
        svc = self.services
        gpu_cull = svc.gpu_culling and sg.n_items > 0
        check_msaa(self.view, self.ctx)
        rw, rh = self.render_size
        if max(rw, rh) > self.ctx.max_texture_2d or rw * rh > MAX_SUPERSAMPLED_PIXELS:
            raise InputError(
                f"View.aa: Ssaa(factor={self.supersampling}) renders "
                f"{self.width}x{self.height} at {rw}x{rh}, beyond this device's "
                f"largest texture ({self.ctx.max_texture_2d}) or ember's "
                f"{MAX_SUPERSAMPLED_PIXELS:,} supersampled pixels (8192x8192); "
                "use a smaller factor or size"
            )
        samples = msaa_samples(self.view)
        if samples > 1 and rw * rh * samples > MAX_SUPERSAMPLED_PIXELS:
            raise InputError(
                f"View.aa: Msaa(samples={samples}) at {rw}x{rh} keeps "
                f"{rw * rh * samples:,} samples, beyond ember's "
                f"{MAX_SUPERSAMPLED_PIXELS:,} (as many as 8192x8192 pixels); "
                "use fewer samples or a smaller size"
            )
        prep = prepare_frame(
            sg,
            spec.view,
            proj,
            cam.znear,
            cam.zfar,
            rw,
            rh,
            self.view,
            gpu_cull,
        )
        # Culling and the previous frame's matrix use the unjittered camera.
        view_proj = prep.view_proj
        jitter = self._jitter(prep, rw, rh)
        dt = self.frame_seconds
        t = self._time if time is None else float(time)
        q = self.ctx.device.queue
        q.write_buffer(
            svc.frame_ubo,
            0,
            frame_uniforms(
                prep,
                sg,
                self.view,
                frame_index=self.frames,
                time=t,
                delta_time=dt,
                prev_view_proj=(
                    view_proj if self._prev_view_proj is None else self._prev_view_proj
                ),
                jitter=jitter,
                lod_bias=self._lod_bias(),
                environment=svc.environment_maps(self.view.environment, sg),
                out=self._uniform_writer,
            ),
        )
        self._prev_view_proj = view_proj
        if prep.visible is not None and len(prep.visible):
            q.write_buffer(sg.visible_buffer, 0, prep.visible)
        if prep.indirect is not None and svc.indirect_draws and len(prep.indirect):
            q.write_buffer(sg.indirect_buffer, 0, prep.indirect)
        if prep.transparent_visible is not None and len(prep.transparent_visible):
            q.write_buffer(
                sg.visible_buffer, 4 * sg.transparent_base, prep.transparent_visible
            )
        fg = FrameGraph("frame")
        f = FrameContext(
            svc,
            fg,
            size=(rw, rh),
            output_size=(self.width, self.height),
            view=self.view,
            scene=sg,
            prep=prep,
            frame_index=self.frames,
            time=t,
            delta_time=dt,
            strict=self.strict,
        )
        if gpu_cull:
            gc = sg.gpu_culling(f)
            params = sg.memo(
                "cull-params",
                (
                    view_proj,
                    prep.shadow_view_proj,
                    prep.shadow_enabled,
                    self.view.frustum_culling,
                ),
                lambda: cull_params(
                    sg,
                    view_proj,
                    prep.shadow_view_proj if prep.shadow_enabled else None,
                    self.view.frustum_culling,
                ),
            )
            if gc.params_written is not params:
                q.write_buffer(gc.params, 0, params)
                gc.params_written = params
        post = self._post()
        build_frame(
            f,
            render_path(self.view.path),
            post,
            passes=self.view.passes,
            aovs=self.view.aovs,
            target=target,
        )
        info = {
            "prep": prep,
            "camera": spec,
            "scene_gpu": sg,
            "gpu_cull": gpu_cull,
            "context": f,
            "post": post,
        }
        return fg, info

    def sequence(
        self,
        scene: Scene,
        count: int,
        *,
        camera=None,
        fps: float = 30.0,
        before_frame=None,
    ):
        """An iterator over ``count`` frames of ``scene``, frame ``i`` at time
        ``i / fps`` (see :func:`ember.sequence.render_sequence`): move nodes
        between two frames, or give ``before_frame(i, t)``, which may return
        the frame's camera."""
        from .sequence import render_sequence

        return render_sequence(
            self, scene, count, camera=camera, fps=fps, before_frame=before_frame
        )

    def _lod_bias(self) -> float:
        """The material textures' mip bias: TAA's, less the octaves its
        upscaling renders below the output (FSR 2: log2(render / output))."""
        aa = self.view.aa
        if getattr(aa, "method", None) != "taa":
            return 0.0
        return aa.mip_bias + float(np.log2(self.render_size[0] / self.width))

    def _jitter(self, prep, width: int, height: int) -> tuple[float, ...]:
        """Move ``prep``'s projection by this frame's sub-pixel offset (TAA's
        Halton sequence, SMAA T2x's two positions, or
        :attr:`subpixel_offset`); returns the frame
        uniforms' ``jitter``: this and the previous frame's offsets in NDC."""
        aa = self.view.aa
        if self.subpixel_offset is not None:
            dx, dy = (float(v) for v in self.subpixel_offset)
        elif getattr(aa, "method", None) == "taa":
            from .aa.taa import jitter_offset

            dx, dy = jitter_offset(self.frames, aa.phases)
        elif getattr(aa, "temporal", False):  # SMAA T2x's two positions
            from .aa.smaa import T2X_JITTER

            dx, dy = T2X_JITTER[self.frames % 2]
        else:
            dx = dy = 0.0
        prev = self._prev_jitter
        if dx == 0.0 and dy == 0.0:
            self._prev_jitter = (0.0, 0.0)
            return (0.0, 0.0, *prev)
        from .aa.taa import jitter_matrix

        t = jitter_matrix(dx, dy, width, height)
        prep.proj = t @ prep.proj
        prep.view_proj = t @ prep.view_proj
        ndc = (float(t[0, 3]), float(t[1, 3]))
        self._prev_jitter = ndc
        return (*ndc, *prev)

    def render(
        self, scene: Scene, camera=None, *, target=None, time: float | None = None
    ) -> Frame:
        """Render ``scene`` from ``camera`` (a camera node name, a Node, a
        :class:`CameraSpec`, or None for the scene's first camera / an automatic
        framing) and read the results back.

        Parameters
        ----------
        target
            A wgpu texture of the renderer's size (a window surface's, say) to
            write the display image to; ``Frame.image`` is then None.
        time
            Seconds since the start of the sequence (default: frames rendered
            times :attr:`frame_seconds`).
        """
        t0 = time_module.perf_counter()
        c0 = time_module.thread_time()
        fg, info = self.build(scene, camera, target=target, time=time)
        fg.compile()
        svc = self.services
        timing = self.view.gpu_timing and svc.timer.enabled
        svc.timer.begin_frame()
        enc = self.ctx.device.create_command_encoder(label="frame")
        fg.execute(enc, svc.pool, timer=svc.timer if timing else None)
        if timing:
            svc.timer.resolve(enc)
        self.ctx.device.queue.submit([enc.finish()])
        cpu_ms = (time_module.perf_counter() - t0) * 1e3
        # This thread's own CPU time: on a software adapter the wall time above
        # also holds waits for the driver's worker threads (the "GPU").
        python_ms = (time_module.thread_time() - c0) * 1e3
        gpu = svc.timer.read() if timing else {}
        image = svc.read("display") if target is None else None
        aovs = self.view.aovs
        hdr = None
        if "hdr" in aovs:
            # The HDR colour is pre-exposed; the AOV is radiance.
            if self.view.auto_exposure is not None:
                pre = self.exposure_state["pre"]
            else:
                pre = pre_exposure(self.view)
            hdr = svc.read("hdr").astype(np.float32) / np.float32(pre)
        depth = normal = motion = None
        rw, rh = self.render_size
        pick = _nearest_pick(rw, rh, self.width, self.height)
        if "depth" in aovs:
            z = svc.read("depth")[pick]
            depth = _linear_depth(z, info["camera"].camera)
        if "normal" in aovs:
            normal = svc.read("normal")[pick][..., :3].astype(np.float32)
        if "motion" in aovs:
            motion = svc.read("motion")[pick][..., :2].astype(np.float32)
        ao = None
        if "ao" in aovs:
            raw = np.asarray(svc.read("ao"))
            if raw.ndim == 3:
                raw = raw[..., 0]
            raw = raw.reshape(raw.shape[0] if raw.ndim == 2 else 1, -1)
            if raw.dtype == np.uint8:  # the neutral 1x1 r8unorm texture
                raw = raw / np.float32(255.0)
            ao = _full_size(raw.astype(np.float32), rh, rw)[pick]
        st = fg.stats
        passes = [
            {
                "name": p["name"],
                "kind": p.get("kind"),
                "stage": p.get("stage"),
                "merged_into": p.get("merged_into"),
                "cpu_ms": p["cpu_ms"],
                "gpu_ms": gpu.get(p["name"])
                if timing and p.get("kind") != "transfer"
                else None,
            }
            for p in st.passes
        ]
        f = info["context"]
        extra_stats = f.run_after_frame()
        post_stats = info["post"].stats
        if "bloom_stats" in post_stats:
            extra_stats.setdefault(
                "nonfinite_pixels", post_stats["bloom_stats"].nonfinite_pixels
            )
        prep = info["prep"]
        prep.visible_objects += extra_stats.pop("_visible_opaque", 0)
        self.frames += 1
        self._time += self.frame_seconds
        return Frame(
            image=image,
            hdr=hdr,
            depth=depth,
            normal=normal,
            motion=motion,
            ao=ao,
            passes=passes,
            graph=st.as_dict(),
            cpu_ms=cpu_ms,
            python_ms=python_ms,
            adapter=self.ctx.name,
            size=(self.width, self.height),
            stats={
                "visible_objects": prep.visible_objects,
                "objects": info["scene_gpu"].n_items,
                "triangles": info["scene_gpu"].triangles,
                "camera": info["camera"].name,
                **extra_stats,
            },
        )


def _nearest_pick(rw: int, rh: int, width: int, height: int):
    """An index of a ``(rh, rw)`` output that picks, for each of ``(height,
    width)`` pixels, the sample nearest its centre (supersampled, or upscaled
    by TAA); ``...`` (no copy) at the output size."""
    if (rw, rh) == (width, height):
        return ...
    ys = np.minimum(((np.arange(height) + 0.5) * rh / height).astype(int), rh - 1)
    xs = np.minimum(((np.arange(width) + 0.5) * rw / width).astype(int), rw - 1)
    return ys[:, None], xs[None, :]


def _full_size(a: np.ndarray, height: int, width: int) -> np.ndarray:
    """``a`` repeated up to ``(height, width)`` (a half-resolution buffer's
    texels cover 2x2 pixels, the last row or column clipped)."""
    h, w = a.shape[:2]
    if (h, w) == (height, width):
        return a
    ry, rx = -(-height // h), -(-width // w)
    return np.repeat(np.repeat(a, ry, axis=0), rx, axis=1)[:height, :width]


def _linear_depth(z: np.ndarray, cam: Camera) -> np.ndarray:
    """Reversed-Z depth values -> view distance along -Z (inf at the far plane)."""
    n = cam.znear
    with np.errstate(divide="ignore", invalid="ignore"):
        if cam.zfar is None:
            d = n / z
        else:
            f = cam.zfar
            d = (f * n) / (z * (f - n) + n)
    d = np.where(z <= 0.0, np.inf, d)
    return d.astype(np.float32)
