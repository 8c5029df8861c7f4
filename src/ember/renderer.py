"""The renderer: builds a frame graph per view, executes it, returns a Frame."""

from __future__ import annotations

import logging
import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import wgpu

from .effects.tonemap import Tonemap, add_tonemap
from .errors import InputError
from .gpu.context import GpuContext, get_context
from .gpu.resources import GpuTimer, PipelineCache, TextureReadback, make_pool
from .graph import FrameGraph
from .paths.common import DEPTH_FORMAT, HDR_FORMAT, NORMAL_FORMAT, prepare_frame
from .paths.common import frame_uniforms as pack_frame_uniforms
from .paths.culling import add_gpu_culling, cull_params
from .paths import path_builder
from .paths.scene_gpu import GpuTextures, Layouts, SceneGpu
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
    passes
        ``[{"name", "gpu_ms", "cpu_ms"}]`` in execution order; ``gpu_ms`` is None
        without timestamp queries.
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


class Renderer:
    """Renders scenes at a fixed size with one :class:`~ember.View`.

    Parameters
    ----------
    width, height
        Output size in pixels, 1 to the device's largest 2D texture.
    view
        Path and effects; default :class:`View`.
    ctx
        GPU context; the process-wide one by default.

    Rendering many frames reuses pooled textures, cached pipelines and bind
    groups: steady-state frames allocate nothing on the GPU.
    """

    def __init__(
        self,
        width: int = 1280,
        height: int = 720,
        view: View | None = None,
        *,
        ctx: GpuContext | None = None,
    ) -> None:
        self.ctx = ctx or get_context()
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
        self.width, self.height = int(width), int(height)
        if view is not None and not isinstance(view, View):
            raise InputError(f"view must be an ember.View, got {type(view).__name__}")
        self.view = view or View()
        dev = self.ctx.device
        self.cache = PipelineCache(self.ctx)
        self.layouts = Layouts(self.ctx)
        self.textures = GpuTextures(self.ctx)
        self.pool = make_pool(self.ctx)
        self.timer = GpuTimer(self.ctx)
        self.frame_ubo = dev.create_buffer(
            label="frame-uniforms",
            size=448,
            usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
        )
        self.shadow_sampler = dev.create_sampler(
            label="shadow-compare",
            compare="less",
            mag_filter="linear",
            min_filter="linear",
            address_mode_u="clamp-to-edge",
            address_mode_v="clamp-to-edge",
        )
        self._dummy_shadow = dev.create_texture(
            label="no-shadow",
            size=(1, 1, 1),
            format="depth32float",
            usage=wgpu.TextureUsage.TEXTURE_BINDING,
        ).create_view()
        self._scene_gpu: SceneGpu | None = None
        self._bind_groups: OrderedDict = OrderedDict()
        self._uniforms: dict[str, object] = {}
        self._uniform_data: dict[str, np.ndarray] = {}
        self._after_frame: list = []
        #: Bind groups and bundles created so far (steady frames create none).
        self.bind_groups_built = 0
        self._exposure_state = None
        self._lut_cache = None
        #: Seconds per frame that automatic exposure adapts over (a fixed step,
        #: so that sequences render the same bytes wherever they run).
        self.frame_seconds = 1.0 / 60.0
        self._readbacks: dict[str, TextureReadback] = {}
        self.normal_tap = None
        self.frames = 0
        #: Replay opaque draws from render bundles with indirect arguments.
        self.indirect_draws = "indirect-first-instance" in self.ctx.features
        #: Cull on the GPU (needs indirect draws with a first instance).
        self.gpu_culling = self.indirect_draws
        #: Read back how many instances the GPU culling kept (frame stats).
        self.count_visible = True

    # -- helpers used by passes ----------------------------------------------

    def bind_group_cached(self, key, build):
        """A bind group (or bundle) cached by ``key``.

        The key must hold the GPU objects it binds themselves, not their
        ``id()``: pooled objects are destroyed when idle, and an id can be
        reused by a new object, which would hit a stale entry that binds a
        destroyed texture. Holding the object in the key keeps its id taken.
        """
        bg = self._bind_groups.get(key)
        if bg is None:
            bg = build()
            self.bind_groups_built += 1
            self._bind_groups[key] = bg
            if len(self._bind_groups) > 256:
                self._bind_groups.popitem(last=False)
        return bg

    def uniform(self, name: str, size: int):
        """A small named uniform buffer owned by the renderer."""
        buf = self._uniforms.get(name)
        if buf is None:
            buf = self.ctx.device.create_buffer(
                label=name,
                size=size,
                usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
            )
            self._uniforms[name] = buf
        return buf

    def staging_buffer(self, name: str, size: int):
        """A named MAP_READ buffer owned by the renderer, for small readbacks."""
        key = f"staging:{name}"
        buf = self._uniforms.get(key)
        if buf is None or buf.size < size:
            buf = self.ctx.device.create_buffer(
                label=name,
                size=size,
                usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ,
            )
            self._uniforms[key] = buf
        return buf

    def after_frame(self, fn) -> None:
        """Run ``fn()`` once this frame's GPU work is done; the dict it returns is
        merged into the frame's stats (e.g. light-list overflow counts)."""
        self._after_frame.append(fn)

    def queue_write(self, name: str, data: np.ndarray) -> None:
        """Write ``data`` into the named uniform buffer (skipped when unchanged)."""
        last = self._uniform_data.get(name)
        if last is not None and last.shape == data.shape and np.array_equal(last, data):
            return
        self.ctx.device.queue.write_buffer(self.uniform(name, data.nbytes), 0, data)
        self._uniform_data[name] = data.copy()

    def frame_bind_group(self, sg: SceneGpu):
        """Group 0 without the shadow map (prepass, shadow casters)."""
        return self.bind_group_cached(
            ("frame", sg),
            lambda: self.ctx.device.create_bind_group(
                label="frame",
                layout=self.layouts.frame,
                entries=[
                    {"binding": 0, "resource": {"buffer": self.frame_ubo}},
                    {"binding": 1, "resource": {"buffer": sg.light_buffer}},
                ],
            ),
        )

    def lit_bind_group(self, sg: SceneGpu, shadow_view):
        """Group 0 with the shadow map, for lit passes."""
        view = shadow_view if shadow_view is not None else self._dummy_shadow
        return self.bind_group_cached(
            ("frame-lit", sg, view),
            lambda: self.ctx.device.create_bind_group(
                label="frame-lit",
                layout=self.layouts.frame_lit,
                entries=[
                    {"binding": 0, "resource": {"buffer": self.frame_ubo}},
                    {"binding": 1, "resource": {"buffer": sg.light_buffer}},
                    {"binding": 2, "resource": view},
                    {"binding": 3, "resource": self.shadow_sampler},
                ],
            ),
        )

    def _readback(self, name: str, fmt: str) -> TextureReadback:
        rb = self._readbacks.get(name)
        if rb is None:
            rb = TextureReadback(self.ctx, self.width, self.height, fmt)
            self._readbacks[name] = rb
        return rb

    def _tap(self, fg: FrameGraph, handle, name: str, fmt: str) -> None:
        """A side-effect pass copying ``handle`` into a staging buffer."""
        rb = self._readback(name, fmt)

        def setup(b):
            b.read(handle, "copy_src")
            b.side_effect()

        def execute(ctx, _):
            rb.record(ctx.encoder, ctx.texture(handle))

        fg.add_pass(f"readback_{name}", setup, execute, kind="transfer")

    def _tap_counts(self, fg: FrameGraph, args_handle, gc) -> None:
        """Copy the camera's draw arguments written by the culling pass; their
        instance counts give the frame's visible-object count."""
        size = 20 * max(gc.n_batches, 1)
        staging = self.staging_buffer("visible-counts", size)

        def setup(b):
            b.read(args_handle, "copy_src")
            b.side_effect()

        def execute(ctx, _):
            ctx.encoder.copy_buffer_to_buffer(
                ctx.buffer(args_handle), 0, staging, 0, size
            )

        def after():
            staging.map_sync(wgpu.MapMode.READ, 0, size)
            try:
                args = np.frombuffer(staging.read_mapped(0, size), np.uint32)
                return {"_visible_opaque": int(args[1::5].sum())}
            finally:
                staging.unmap()

        fg.add_pass("readback_visible_counts", setup, execute, kind="transfer")
        self.after_frame(after)

    # -- the frame -------------------------------------------------------------

    def _add_post(self, fg: FrameGraph, hdr):
        """The post chain in pipeline order: auto exposure (metered on the
        path's HDR), bloom, ACEScct grading, the display transform, display
        grading. Returns the display image handle and its format."""
        v = self.view
        state_h = None
        if v.auto_exposure is not None:
            from .effects.exposure import ExposureState, add_auto_exposure

            if self._exposure_state is None:
                self._exposure_state = ExposureState(self)
            state_h = add_auto_exposure(
                fg,
                self,
                hdr,
                v.auto_exposure,
                self._exposure_state,
                dt=self.frame_seconds,
            )
        x = hdr
        if v.bloom is not None:
            from .effects.bloom import add_bloom

            x = add_bloom(fg, self, x, v.bloom)
        lut = self._grading_lut()
        if lut is not None and v.grading.space == "acescct":
            from .effects.grading import add_grading

            x = add_grading(fg, self, x, lut, v.grading)
        display_grade = lut is not None and v.grading.space == "display"
        ev = v.exposure
        if v.camera_exposure is not None:
            from .effects.exposure import exposure_scale

            ev += math.log2(exposure_scale(v.camera_exposure.manual_ev100()))
        tonemap = Tonemap(
            operator=v.tonemap,
            exposure_ev=ev,
            format="rgba16float" if display_grade else None,
        )
        out = add_tonemap(
            fg, self, x, tonemap, name="display_transform", exposure_state=state_h
        )
        if display_grade:
            from .effects.grading import add_grading

            out = add_grading(
                fg,
                self,
                out,
                lut,
                v.grading,
                output_format="rgba8unorm",
                name="display_grading",
            )
            return out, "rgba8unorm"
        return out, tonemap.target_format

    def _grading_lut(self):
        """The view's LUT, read once per path and modification time."""
        if self.view.lut is None:
            return None
        from pathlib import Path

        from .effects.grading import read_lut

        p = Path(self.view.lut)
        if not p.is_file():
            raise InputError(f"View.lut: {p}: no such file")
        key = (str(p.resolve()), p.stat().st_mtime_ns)
        if self._lut_cache is None or self._lut_cache[0] != key:
            self._lut_cache = (key, read_lut(p))
        return self._lut_cache[1]

    @property
    def exposure_state(self) -> dict | None:
        """The automatic exposure's adapted state (waits for the GPU), or None."""
        if self._exposure_state is None:
            return None
        return self._exposure_state.read(self)

    def scene_gpu(self, scene: Scene) -> SceneGpu:
        """The uploaded scene, rebuilt when the scene changed."""
        sg = self._scene_gpu
        if sg is None or sg.scene is not scene or sg.version != scene.version:
            if sg is not None:
                self._bind_groups.clear()
            self.textures.begin_scene()
            sg = SceneGpu(
                self.ctx,
                scene,
                self.textures,
                self.layouts,
                default_lights=self.view.default_lights,
            )
            self.textures.end_scene()
            self._scene_gpu = sg
        return sg

    def build(self, scene: Scene, camera=None) -> tuple[FrameGraph, dict]:
        """Cull, write per-frame buffers and build this frame's graph (not run)."""
        sg = self.scene_gpu(scene)
        self._after_frame = []
        cacheable = camera is None or isinstance(camera, str)
        spec = sg.camera_specs.get(camera) if cacheable else None
        if spec is None:
            spec = _resolve_camera(scene, camera, sg.cameras)
            if cacheable:
                sg.camera_specs[camera] = spec
        cam = spec.camera
        proj = cam.projection(self.width / self.height)
        gpu_cull = self.gpu_culling and sg.n_items > 0
        prep = prepare_frame(
            sg,
            spec.view,
            proj,
            cam.znear,
            cam.zfar,
            self.width,
            self.height,
            self.view,
            gpu_cull,
        )
        q = self.ctx.device.queue
        q.write_buffer(self.frame_ubo, 0, pack_frame_uniforms(prep, sg, self.view))
        if prep.visible is not None and len(prep.visible):
            q.write_buffer(sg.visible_buffer, 0, prep.visible)
        if prep.indirect is not None and self.indirect_draws and len(prep.indirect):
            q.write_buffer(sg.indirect_buffer, 0, prep.indirect)
        if prep.transparent_visible is not None and len(prep.transparent_visible):
            q.write_buffer(
                sg.visible_buffer, 4 * sg.transparent_base, prep.transparent_visible
            )

        aovs = self.view.aovs
        fg = FrameGraph("frame")
        self.normal_tap = (
            (lambda g, h: self._tap(g, h, "normal", NORMAL_FORMAT))
            if "normal" in aovs
            else None
        )
        if gpu_cull:
            gc = sg.gpu_culling(self)
            q.write_buffer(
                gc.params,
                0,
                cull_params(
                    sg,
                    prep.view_proj,
                    prep.shadow_view_proj if prep.shadow_enabled else None,
                    self.view.frustum_culling,
                ),
            )
            prep.draw_inputs = add_gpu_culling(fg, self, sg, prep)
            if self.count_visible:
                self._tap_counts(fg, prep.draw_inputs[0], gc)
        hdr, depth, _nrm = path_builder(self.view.path)(
            fg, self, sg, prep, self.view, normals="normal" in aovs
        )
        if "depth" in aovs:
            self._tap(fg, depth, "depth", DEPTH_FORMAT)
        display, display_format = self._add_post(fg, hdr)
        if "hdr" in aovs:
            self._tap(fg, hdr, "hdr", HDR_FORMAT)
        self._tap(fg, display, "display", display_format)
        fg.mark_output(display)
        info = {"prep": prep, "camera": spec, "scene_gpu": sg, "gpu_cull": gpu_cull}
        return fg, info

    def render(self, scene: Scene, camera=None) -> Frame:
        """Render ``scene`` from ``camera`` (a camera node name, a Node, a
        :class:`CameraSpec`, or None for the scene's first camera / an automatic
        framing) and read the results back."""
        t0 = time.perf_counter()
        c0 = time.thread_time()
        fg, info = self.build(scene, camera)
        fg.compile()
        timing = self.view.gpu_timing and self.timer.enabled
        self.timer.begin_frame()
        enc = self.ctx.device.create_command_encoder(label="frame")
        fg.execute(enc, self.pool, timer=self.timer if timing else None)
        if timing:
            self.timer.resolve(enc)
        self.ctx.device.queue.submit([enc.finish()])
        cpu_ms = (time.perf_counter() - t0) * 1e3
        # This thread's own CPU time: on a software adapter the wall time above
        # also holds waits for the driver's worker threads (the "GPU").
        python_ms = (time.thread_time() - c0) * 1e3
        gpu = self.timer.read() if timing else {}
        image = self._readbacks["display"].read()
        aovs = self.view.aovs
        hdr = (
            self._readbacks["hdr"].read().astype(np.float32) if "hdr" in aovs else None
        )
        depth = normal = None
        if "depth" in aovs:
            z = self._readbacks["depth"].read()
            cam = info["camera"].camera
            depth = _linear_depth(z, cam)
        if "normal" in aovs:
            normal = self._readbacks["normal"].read()[..., :3].astype(np.float32)
        st = fg.stats
        passes = [
            {
                "name": p["name"],
                "kind": p.get("kind"),
                "cpu_ms": p["cpu_ms"],
                "gpu_ms": gpu.get(p["name"])
                if timing and p.get("kind") != "transfer"
                else None,
            }
            for p in st.passes
        ]
        extra_stats = {}
        for fn in self._after_frame:
            extra_stats.update(fn())
        self._after_frame = []
        prep = info["prep"]
        prep.visible_objects += extra_stats.pop("_visible_opaque", 0)
        self.frames += 1
        return Frame(
            image=image,
            hdr=hdr,
            depth=depth,
            normal=normal,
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
