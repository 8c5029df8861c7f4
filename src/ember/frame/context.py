"""What a pass-building function sees: :class:`FrameContext`.

Every stage, path, effect and user pass is written against this one typed
object: the frame graph to add passes to, the frame's resources, its size,
settings and clock, and the GPU services that outlive the frame (pipeline
cache, bind-group cache, uniform buffers, samplers, history).

:class:`RenderServices` is that long-lived part; a :class:`~ember.Renderer`
owns one and hands each frame a fresh :class:`FrameContext` over it.
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import TYPE_CHECKING, Any

import numpy as np
import wgpu

from ..gpu.resources import GpuTimer, PipelineCache, make_pool
from ..graph import FrameGraph, TextureDesc
from .resources import FrameResources, History

if TYPE_CHECKING:
    from ..gpu.context import GpuContext
    from ..paths.common import FramePrep
    from ..paths.scene_gpu import SceneGpu
    from ..view import View

log = logging.getLogger("ember")

__all__ = ["FrameContext", "RenderServices", "read_u32"]

#: Most bind groups (and render bundles) kept; the oldest go first.
_BIND_GROUP_CAPACITY = 256


class RenderServices:
    """GPU objects and caches that outlive a frame (one per renderer).

    Parameters
    ----------
    gpu
        The GPU context (device, features, limits).
    """

    def __init__(self, gpu: GpuContext) -> None:
        from ..environment.prefilter import gpu_state
        from ..paths.scene_gpu import GpuTextures, Layouts
        from .uniforms import FRAME_UNIFORMS

        self.gpu = gpu
        dev = gpu.device
        self.cache = PipelineCache(gpu)
        self.layouts = Layouts(gpu)
        self.textures = GpuTextures(gpu)
        self.pool = make_pool(gpu)
        self.timer = GpuTimer(gpu)
        self.history = History(dev)
        self.frame_ubo = dev.create_buffer(
            label="frame-uniforms",
            size=FRAME_UNIFORMS.size,
            usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
        )
        self.samplers = {
            "shadow": dev.create_sampler(
                label="shadow-compare",
                compare="less",
                mag_filter="linear",
                min_filter="linear",
                address_mode_u="clamp-to-edge",
                address_mode_v="clamp-to-edge",
            ),
            "linear": dev.create_sampler(
                label="linear-clamp",
                mag_filter="linear",
                min_filter="linear",
                address_mode_u="clamp-to-edge",
                address_mode_v="clamp-to-edge",
            ),
            "nearest": dev.create_sampler(
                label="nearest-clamp",
                address_mode_u="clamp-to-edge",
                address_mode_v="clamp-to-edge",
            ),
            # Trilinear, for the environment's roughness mips and the DFG
            # table: the environment preprocessing's own.
            "environment": gpu_state(gpu).sampler,
        }

        def placeholder(label, fmt, layers=1, **view):
            """A 1x1 texture bound where a frame has nothing of the kind."""
            return dev.create_texture(
                label=label,
                size=(1, 1, layers),
                format=fmt,
                usage=wgpu.TextureUsage.TEXTURE_BINDING,
            ).create_view(**view)

        self.no_shadow = placeholder("no-shadow", "depth32float", dimension="2d-array")
        # The local lights' atlas and records where a frame has none (never
        # read: every light's index is -1).
        self.no_atlas = placeholder("no-local-shadow-atlas", "depth32float")
        self.no_local_shadows = dev.create_buffer(
            label="no-local-shadows", size=96, usage=wgpu.BufferUsage.STORAGE
        )
        # Ambient occlusion of 1 everywhere, for frames without an AO method.
        self.no_ao = dev.create_texture(
            label="no-ao",
            size=(1, 1, 1),
            format="r8unorm",
            usage=wgpu.TextureUsage.TEXTURE_BINDING
            | wgpu.TextureUsage.COPY_DST
            | wgpu.TextureUsage.COPY_SRC,
        )
        dev.queue.write_texture(
            {"texture": self.no_ao, "mip_level": 0, "origin": (0, 0, 0)},
            np.full((1, 4), 255, np.uint8),
            {"offset": 0, "bytes_per_row": 256, "rows_per_image": 1},
            (1, 1, 1),
        )
        self.no_ao_view = self.no_ao.create_view()
        # Bound where a view has no environment map (the hemisphere variant
        # never samples them): a black 1x1 cube and table.
        self.no_env_cube = placeholder(
            "no-environment", "rgba16float", layers=6, dimension="cube"
        )
        self.no_env_dfg = placeholder("no-dfg", "rgba16float")
        # TAA's reactive mask where no transparent surface wrote one: 0.
        self.no_reactive = placeholder("no-reactive", "r8unorm")
        # Volumetric fog's integration where a frame has none: no light in,
        # all transmitted (common/fog.wgsl).
        no_fog = dev.create_texture(
            label="no-fog-volume",
            size=(1, 1, 1),
            format="rgba16float",
            dimension="3d",
            usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
        )
        dev.queue.write_texture(
            {"texture": no_fog, "mip_level": 0, "origin": (0, 0, 0)},
            np.array([0.0, 0.0, 0.0, 1.0], np.float16).tobytes(),
            {"offset": 0, "bytes_per_row": 256, "rows_per_image": 1},
            (1, 1, 1),
        )
        self.no_fog_volume = no_fog.create_view()
        self._environment: tuple[Any, Any] | None = None
        self._bind_groups: OrderedDict = OrderedDict()
        self._uniforms: dict[str, Any] = {}
        self._uniform_data: dict[str, bytes] = {}
        #: Bind groups and bundles created so far (steady frames create none).
        self.bind_groups_built = 0
        #: Replay opaque draws from render bundles with indirect arguments.
        self.indirect_draws = "indirect-first-instance" in gpu.features
        #: Cull on the GPU (needs indirect draws with a first instance).
        self.gpu_culling = self.indirect_draws
        #: Read back how many instances the GPU culling kept (frame stats).
        self.count_visible = True
        #: Users' passes that failed to build, by key: warned about once.
        self.failed_passes: dict[Hashable, str] = {}
        self._readbacks: dict[tuple, Any] = {}

    @property
    def device(self):
        """The wgpu device."""
        return self.gpu.device

    def environment_maps(self, env, sg=None):
        """The prefiltered maps of ``env`` (an
        :class:`~ember.environment.Environment`) for the scene ``sg`` (whose
        sun lights the procedural sky), as a
        :class:`~ember.environment.maps.ViewEnvironment`; None for None.

        The last environment's maps are kept; another one replaces them (a
        file's prefiltered maps come from the disk cache when they are there;
        the sky is prefiltered again when the sun moves).
        """
        if env is None:
            return None
        from ..environment.maps import build_maps, maps_key, scene_sun

        sun = scene_sun(sg) if env.source is None else None
        key = maps_key(env, sun)
        if self._environment is not None and self._environment[0] == key:
            return self._environment[1]
        old = self._environment
        # The sky filters into its previous maps (a moving sun); anything
        # else gets new ones and the old are released.
        reuse = old[1] if old is not None and old[0][0] == "sky" and sun else None
        maps = build_maps(self.gpu, env, sun, reuse=reuse)
        if old is not None and old[1].maps is not maps.maps:
            old[1].maps.destroy()
        self._environment = (key, maps)
        return maps

    def bind_group(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """A bind group (or render bundle) cached by ``key``.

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
            if len(self._bind_groups) > _BIND_GROUP_CAPACITY:
                self._bind_groups.popitem(last=False)
        return bg

    def forget_bind_groups(self) -> None:
        """Drop every cached bind group and bundle (a new scene was uploaded)."""
        self._bind_groups.clear()

    def uniform_buffer(self, name: str, size: int):
        """A named ``UNIFORM | COPY_DST`` buffer of at least ``size`` bytes."""
        buf = self._uniforms.get(name)
        if buf is None or buf.size < size:
            buf = self.device.create_buffer(
                label=name,
                size=max(16, -(-size // 16) * 16),
                usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
            )
            self._uniforms[name] = buf
            self._uniform_data.pop(name, None)
        return buf

    def write_uniform(self, name: str, data: np.ndarray):
        """Write ``data`` into the named uniform buffer (skipped when unchanged)
        and return the buffer."""
        raw = np.asarray(data).tobytes()  # C order, whatever the layout
        buf = self.uniform_buffer(name, len(raw))
        if self._uniform_data.get(name) != raw:
            self.device.queue.write_buffer(buf, 0, raw)
            self._uniform_data[name] = raw
        return buf

    def readback(self, name: str, width: int, height: int, fmt: str):
        """The staging buffer that reads texture ``name`` back (one per name,
        size and format; a resize drops the others)."""
        from ..gpu.resources import TextureReadback

        key = (name, width, height, fmt)
        rb = self._readbacks.get(key)
        if rb is None:
            for k in [k for k in self._readbacks if k[0] == name]:
                self._readbacks.pop(k).buffer.destroy()
            rb = TextureReadback(self.gpu, width, height, fmt)
            self._readbacks[key] = rb
        return rb

    def read(self, name: str):
        """The last frame's readback ``name`` as numpy (waits for the GPU)."""
        for k, rb in self._readbacks.items():
            if k[0] == name:
                return rb.read()
        raise KeyError(f"no readback named {name!r}")

    def staging_buffer(self, name: str, size: int):
        """A named ``MAP_READ | COPY_DST`` buffer for small readbacks."""
        key = f"staging:{name}"
        buf = self._uniforms.get(key)
        if buf is None or buf.size < size:
            buf = self.device.create_buffer(
                label=name,
                size=size,
                usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ,
            )
            self._uniforms[key] = buf
        return buf


def read_u32(staging, count: int = 1) -> np.ndarray:
    """The first ``count`` uint32 values of a staging buffer (see
    :meth:`FrameContext.staging_buffer`), once the frame's copy into it is done;
    the buffer is unmapped again."""
    size = 4 * count
    staging.map_sync(wgpu.MapMode.READ, 0, size)
    try:
        return np.frombuffer(staging.read_mapped(0, size), np.uint32).copy()
    finally:
        staging.unmap()


class _Stage:
    __slots__ = ("graph", "name", "saved")

    def __init__(self, graph: FrameGraph, name: str) -> None:
        self.graph, self.name = graph, name

    def __enter__(self) -> None:
        self.saved = self.graph.current_stage
        self.graph.current_stage = self.name

    def __exit__(self, *exc) -> None:
        self.graph.current_stage = self.saved


class FrameContext:
    """Everything a pass-building function may use while a frame is built.

    Attributes
    ----------
    graph
        The frame graph (:class:`~ember.graph.FrameGraph`); add passes with
        :meth:`add_pass` so that they carry the current stage.
    resources
        The frame's named handles (:class:`~ember.frame.FrameResources`).
    view
        The :class:`~ember.View` being rendered (None for an image that came
        from elsewhere).
    size
        ``(width, height)`` of the output image in pixels.
    frame_index
        Frames rendered before this one by the same renderer (0 first).
    time, delta_time
        Seconds since the first frame and since the previous one; a fixed step
        per frame unless the caller gives times, so sequences are reproducible.
    scene
        The uploaded scene (:class:`~ember.paths.scene_gpu.SceneGpu`), or None.
    prep
        The frame's camera, shadow fit and draw lists
        (:class:`~ember.paths.common.FramePrep`), or None.
    history
        State kept across frames (:class:`~ember.frame.History`).
    strict
        Whether fallbacks (a user pass that does not compile) are errors.
    """

    def __init__(
        self,
        services: RenderServices,
        graph: FrameGraph,
        *,
        size: tuple[int, int],
        view: View | None = None,
        scene: SceneGpu | None = None,
        prep: FramePrep | None = None,
        frame_index: int = 0,
        time: float = 0.0,
        delta_time: float = 1.0 / 60.0,
        strict: bool = False,
        output_size: tuple[int, int] | None = None,
    ) -> None:
        self.services = services
        self.graph = graph
        self.resources = FrameResources(graph)
        self.view = view
        self.size = (int(size[0]), int(size[1]))
        #: The display image's size: ``size`` unless the frame is resolved to
        #: another (supersampled, or upscaled by TAA).
        self.output_size = self.size if output_size is None else tuple(output_size)
        self.scene = scene
        self.prep = prep
        self.frame_index = int(frame_index)
        self.time = float(time)
        self.delta_time = float(delta_time)
        self.strict = bool(strict)
        self.history = services.history
        self._after: list[Callable[[], dict]] = []

    # -- the GPU ---------------------------------------------------------------

    @property
    def gpu(self) -> GpuContext:
        """The GPU context: ``device``, ``features``, ``limits``, ``name``."""
        return self.services.gpu

    @property
    def device(self):
        """The wgpu device."""
        return self.services.gpu.device

    @property
    def cache(self) -> PipelineCache:
        """Pipelines and shader modules, keyed by what changes their code."""
        return self.services.cache

    @property
    def width(self) -> int:
        """Output width in pixels."""
        return self.size[0]

    @property
    def height(self) -> int:
        """Output height in pixels."""
        return self.size[1]

    @property
    def frame_uniforms(self) -> dict:
        """The binding of the frame's uniform buffer (``FrameUniforms`` of
        ``common/frame_types.wgsl``: matrices, camera, viewport, clock)."""
        return {"buffer": self.services.frame_ubo}

    def sampler(self, kind: str = "linear"):
        """A shared sampler: ``"linear"`` or ``"nearest"`` (clamp to edge), or
        ``"shadow"`` (depth comparison)."""
        return self.services.samplers[kind]

    def bind_group(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """A bind group (or render bundle) cached across frames by ``key``,
        which must hold the GPU objects it binds (see
        :meth:`RenderServices.bind_group`)."""
        return self.services.bind_group(key, build)

    def uniform(self, name: str, data: np.ndarray):
        """The uniform buffer ``name`` holding ``data`` (written only when the
        bytes change). Give each pass's block its own name."""
        return self.services.write_uniform(name, data)

    def staging_buffer(self, name: str, size: int):
        """A named mappable buffer for reading a few bytes back after the frame."""
        return self.services.staging_buffer(name, size)

    def after_frame(self, fn: Callable[[], dict | None]) -> None:
        """Run ``fn()`` once the frame's GPU work is done; the dict it returns
        is merged into the frame's stats."""
        self._after.append(fn)

    def run_after_frame(self) -> dict:
        """Run the :meth:`after_frame` callbacks; returns their merged stats."""
        stats: dict = {}
        for fn in self._after:
            out = fn()
            if out:
                stats.update(out)
        self._after = []
        return stats

    # -- the graph -------------------------------------------------------------

    def stage(self, name: str) -> _Stage:
        """``with f.stage(name):`` labels the passes added inside with stage
        ``name``."""
        return _Stage(self.graph, name)

    def add_pass(self, name: str, setup, execute, *, kind: str = "render"):
        """``graph.add_pass`` (the pass gets the current stage)."""
        return self.graph.add_pass(name, setup, execute, kind=kind)

    def desc(self, handle) -> TextureDesc:
        """The description (size, format) of the resource behind ``handle``."""
        return self.graph.desc(handle)

    # -- shared bind groups of the mesh passes (paths) ------------------------------

    @property
    def layouts(self):
        """Bind group and pipeline layouts the mesh passes share."""
        return self.services.layouts

    @property
    def indirect_draws(self) -> bool:
        """Whether opaque draws replay render bundles of indirect draws."""
        return self.services.indirect_draws

    def frame_bind_group(self):
        """Group 0 of the unlit mesh passes: frame uniforms and lights."""
        sg = self.scene
        svc = self.services
        return svc.bind_group(
            ("frame", sg),
            lambda: svc.device.create_bind_group(
                label="frame",
                layout=svc.layouts.frame,
                entries=[
                    {"binding": 0, "resource": {"buffer": svc.frame_ubo}},
                    {"binding": 1, "resource": {"buffer": sg.light_buffer}},
                ],
            ),
        )

    def lit_bind_group(self, ctx):
        """Group 0 of the lit passes, inside a pass's execute: frame uniforms,
        lights, the sun's shadow map, the ambient occlusion, the local
        lights' shadow atlas and the volumetric fog's integration (for the
        passes that declared it; the neutral volume for the others). The pass must have
        declared its reads with :meth:`read_lighting_inputs`."""
        r = self.resources
        sg = self.scene
        svc = self.services
        shadow = (
            ctx.view(r.shadow_map.texture, dimension="2d-array")
            if r.shadow_map is not None
            else svc.no_shadow
        )
        ao = ctx.view(r.ao) if r.ao is not None else svc.no_ao_view
        local = r.local_shadows
        atlas = ctx.view(local.texture) if local is not None else svc.no_atlas
        records = local.records if local is not None else svc.no_local_shadows
        # The fog's integration for the passes after it (which declared it);
        # the lighting passes before it get the neutral volume.
        vol = r.fog_volume
        fog = ctx.view(vol) if vol is not None and ctx.has(vol) else svc.no_fog_volume
        env = svc.environment_maps(self.view.environment, sg)
        maps = None if env is None else env.maps
        if maps is None:
            radiance = irradiance = svc.no_env_cube
            dfg = svc.no_env_dfg
        else:
            from ..environment import dfg_lut

            radiance, irradiance = maps.radiance_view, maps.irradiance_view
            dfg = dfg_lut(svc.gpu)
        return svc.bind_group(
            (
                "frame-lit",
                sg,
                shadow,
                ao,
                radiance,
                irradiance,
                dfg,
                atlas,
                records,
                fog,
            ),
            lambda: svc.device.create_bind_group(
                label="frame-lit",
                layout=svc.layouts.frame_lit,
                entries=[
                    {"binding": 0, "resource": {"buffer": svc.frame_ubo}},
                    {"binding": 1, "resource": {"buffer": sg.light_buffer}},
                    {"binding": 2, "resource": shadow},
                    {"binding": 3, "resource": svc.samplers["shadow"]},
                    {"binding": 4, "resource": ao},
                    {"binding": 5, "resource": radiance},
                    {"binding": 6, "resource": irradiance},
                    {"binding": 7, "resource": dfg},
                    {"binding": 8, "resource": svc.samplers["environment"]},
                    {"binding": 9, "resource": atlas},
                    {"binding": 10, "resource": {"buffer": records}},
                    {"binding": 11, "resource": svc.samplers["shadow"]},
                    {"binding": 12, "resource": fog},
                    {"binding": 13, "resource": svc.samplers["linear"]},
                ],
            ),
        )

    def read_lighting_inputs(self, b) -> None:
        """In a lit pass's setup: declare the reads :meth:`lit_bind_group`
        binds (shadow map, ambient occlusion, volumetric fog)."""
        r = self.resources
        if r.shadow_map is not None:
            b.sample(r.shadow_map.texture)
        if r.local_shadows is not None:
            b.sample(r.local_shadows.texture)
        if r.ao is not None:
            b.sample(r.ao)
        if r.fog_volume is not None:
            b.sample(r.fog_volume)

    def read_draw_lists(self, b) -> None:
        """In a mesh pass's setup: declare the culling pass's outputs."""
        for h in self.resources.draw_lists:
            b.read(h, "indirect" if h.name == "draw_args" else "storage")
