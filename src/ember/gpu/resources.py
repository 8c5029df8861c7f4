"""GPU-side helpers: pipeline cache, pooled-resource factories, timestamps, readback."""

from __future__ import annotations

from collections.abc import Callable, Hashable

import numpy as np
import wgpu

from ..errors import EmberError
from .context import GpuContext
from .shaders import ShaderError

__all__ = [
    "GpuTimer",
    "PipelineCache",
    "buffer_usage",
    "make_pool",
    "read_buffer",
    "read_texture",
    "texture_usage",
]

_TEX_USAGE = {
    "render_attachment": wgpu.TextureUsage.RENDER_ATTACHMENT,
    "texture_binding": wgpu.TextureUsage.TEXTURE_BINDING,
    "storage_binding": wgpu.TextureUsage.STORAGE_BINDING,
    "copy_src": wgpu.TextureUsage.COPY_SRC,
    "copy_dst": wgpu.TextureUsage.COPY_DST,
}
_BUF_USAGE = {
    "storage": wgpu.BufferUsage.STORAGE,
    "uniform": wgpu.BufferUsage.UNIFORM,
    "vertex": wgpu.BufferUsage.VERTEX,
    "index": wgpu.BufferUsage.INDEX,
    "indirect": wgpu.BufferUsage.INDIRECT,
    "copy_src": wgpu.BufferUsage.COPY_SRC,
    "copy_dst": wgpu.BufferUsage.COPY_DST,
}


def texture_usage(names) -> int:
    """wgpu texture usage flags from the frame graph's usage names."""
    flags = 0
    for n in names:
        flags |= _TEX_USAGE[n]
    return flags or wgpu.TextureUsage.TEXTURE_BINDING


def buffer_usage(names) -> int:
    """wgpu buffer usage flags from the frame graph's usage names."""
    flags = 0
    for n in names:
        flags |= _BUF_USAGE[n]
    return flags or wgpu.BufferUsage.STORAGE


def make_pool(ctx: GpuContext, max_idle_frames: int = 4):
    """A frame-graph :class:`~ember.graph.ResourcePool` that allocates on ``ctx``."""
    from ..graph import ResourcePool

    dev = ctx.device

    def create_texture(desc, usage, label):
        return dev.create_texture(
            label=label,
            size=(desc.width, desc.height, desc.depth_or_array_layers),
            format=desc.format,
            dimension=desc.dimension,
            mip_level_count=desc.mip_level_count,
            sample_count=desc.sample_count,
            usage=texture_usage(usage),
        )

    def create_buffer(desc, usage, label):
        return dev.create_buffer(label=label, size=desc.size, usage=buffer_usage(usage))

    def destroy(obj):
        obj.destroy()

    return ResourcePool(create_texture, create_buffer, destroy, max_idle_frames)


class PipelineCache:
    """Render/compute pipelines and shader modules keyed by what changes their code.

    Keys are whatever the caller says changes the shader (formats, variant flags,
    sample count); intensities and radii belong in uniforms, not keys.
    """

    def __init__(self, ctx: GpuContext) -> None:
        self.ctx = ctx
        self._pipelines: dict[Hashable, object] = {}
        self._modules: dict[str, object] = {}
        self.compiles = 0

    def module(self, code: str, label: str):
        """A shader module for composed WGSL, compiled once per distinct text."""
        mod = self._modules.get(code)
        if mod is None:
            try:
                mod = self.ctx.device.create_shader_module(label=label, code=code)
            except Exception as exc:
                raise ShaderError(f"WGSL '{label}' failed to compile: {exc}") from exc
            self._modules[code] = mod
            self.compiles += 1
        return mod

    def lookup(self, key: Hashable):
        """The pipeline cached for ``key``, or None."""
        return self._pipelines.get(key)

    def get(self, key: Hashable, build: Callable[[], object]):
        """The pipeline for ``key``, built by ``build()`` the first time."""
        p = self._pipelines.get(key)
        if p is None:
            p = build()
            self._pipelines[key] = p
        return p

    def compute_set(
        self,
        label: str,
        code: str,
        bindings: list,
        entry_points: tuple[str, ...],
        *,
        groups_before: tuple = (),
    ):
        """A compute pass's bind group layout and one pipeline per entry point.

        Parameters
        ----------
        label
            Names the layout and pipelines (``<label>-<entry>``).
        code
            Composed WGSL with ``cs_<entry>`` functions.
        bindings
            The layout's entries in binding order, each a wgpu entry dict or
            one of ``"uniform"``, ``"storage"``, ``"read-only-storage"``,
            ``"texture"`` (unfilterable float 2D) and ``"depth-texture"``.
        entry_points
            The names after ``cs_``.
        groups_before
            Bind group layouts of the groups before this one (e.g. the frame's).

        Returns
        -------
        tuple
            ``(layout, {entry: pipeline})``, built once per label and code.
        """

        def build():
            dev = self.ctx.device
            cs = wgpu.ShaderStage.COMPUTE
            kinds = {
                "uniform": {"buffer": {"type": "uniform"}},
                "storage": {"buffer": {"type": "storage"}},
                "read-only-storage": {"buffer": {"type": "read-only-storage"}},
                "texture": {"texture": {"sample_type": "unfilterable-float"}},
                "depth-texture": {
                    "texture": {"sample_type": "depth", "view_dimension": "2d"}
                },
            }
            entries = []
            for i, b in enumerate(bindings):
                entry = dict(kinds[b]) if isinstance(b, str) else dict(b)
                entries.append({"binding": i, "visibility": cs, **entry})
            layout = dev.create_bind_group_layout(label=label, entries=entries)
            pl = dev.create_pipeline_layout(
                label=label, bind_group_layouts=[*groups_before, layout]
            )
            mod = self.module(code, label)
            pipes = {
                name: dev.create_compute_pipeline(
                    label=f"{label}-{name}",
                    layout=pl,
                    compute={"module": mod, "entry_point": f"cs_{name}"},
                )
                for name in entry_points
            }
            return layout, pipes

        return self.get(("compute-set", label, code), build)

    def __len__(self) -> int:
        return len(self._pipelines)


def _timestamp_period(ctx: GpuContext) -> float:
    """Nanoseconds per timestamp tick: resolved queries are raw ticks, which are
    1 ns on some adapters (lavapipe, NVIDIA) and tens of ns on others."""
    try:
        from wgpu.backends.wgpu_native._api import libf

        period = float(libf.wgpuQueueGetTimestampPeriod(ctx.device.queue._internal))
    except Exception:  # not exposed by this wgpu build: assume nanoseconds
        return 1.0
    return period if period > 0 else 1.0


class GpuTimer:
    """GPU timestamps for every render/compute pass a frame begins.

    Each sub-pass gets a begin/end query pair; a graph pass's GPU time is the sum
    over its sub-passes. Without ``timestamp-query`` the timer hands out nothing
    and reports ``None``.
    """

    def __init__(self, ctx: GpuContext, capacity: int = 256) -> None:
        self.ctx = ctx
        self.enabled = ctx.has_timestamps
        self.capacity = capacity
        self._owners: list[str] = []
        if self.enabled:
            dev = ctx.device
            self.query_set = dev.create_query_set(
                label="ember-timestamps", type="timestamp", count=2 * capacity
            )
            self.resolve_buf = dev.create_buffer(
                label="ember-timestamps-resolve",
                size=16 * capacity,
                usage=wgpu.BufferUsage.QUERY_RESOLVE | wgpu.BufferUsage.COPY_SRC,
            )
            self.read_buf = dev.create_buffer(
                label="ember-timestamps-read",
                size=16 * capacity,
                usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ,
            )
            self.period_ns = _timestamp_period(ctx)

    def begin_frame(self) -> None:
        """Forget the previous frame's queries."""
        self._owners = []

    def timestamp_writes(self, pass_name: str) -> dict | None:
        """``timestamp_writes`` for one sub-pass of ``pass_name``."""
        if not self.enabled or len(self._owners) >= self.capacity:
            return None
        i = len(self._owners)
        self._owners.append(pass_name)
        return {
            "query_set": self.query_set,
            "beginning_of_pass_write_index": 2 * i,
            "end_of_pass_write_index": 2 * i + 1,
        }

    def resolve(self, encoder) -> None:
        """Record the query resolve and copy (call once, after all passes)."""
        n = len(self._owners)
        if self.enabled and n:
            encoder.resolve_query_set(self.query_set, 0, 2 * n, self.resolve_buf, 0)
            encoder.copy_buffer_to_buffer(self.resolve_buf, 0, self.read_buf, 0, 16 * n)

    def read(self) -> dict[str, float]:
        """GPU milliseconds per pass name (waits for the GPU)."""
        n = len(self._owners)
        if not self.enabled or not n:
            return {}
        self.read_buf.map_sync(wgpu.MapMode.READ, 0, 16 * n)
        try:
            raw = np.frombuffer(self.read_buf.read_mapped(0, 16 * n), np.uint64).copy()
        finally:
            self.read_buf.unmap()
        out: dict[str, float] = {}
        for i, name in enumerate(self._owners):
            t0, t1 = int(raw[2 * i]), int(raw[2 * i + 1])
            ms = max(t1 - t0, 0) * self.period_ns / 1e6
            out[name] = out.get(name, 0.0) + ms
        return out


def _bytes_per_texel(fmt: str) -> tuple[int, np.dtype, int]:
    table = {
        "rgba8unorm": (4, np.uint8, 4),
        "rgba8unorm-srgb": (4, np.uint8, 4),
        "bgra8unorm": (4, np.uint8, 4),
        "rgba16float": (8, np.float16, 4),
        "rgba32float": (16, np.float32, 4),
        "r32float": (4, np.float32, 1),
        "rg16float": (4, np.float16, 2),
        "r16float": (2, np.float16, 1),
        "r8unorm": (1, np.uint8, 1),
        "r32uint": (4, np.uint32, 1),
        "rg32uint": (8, np.uint32, 2),
        "depth32float": (4, np.float32, 1),
    }
    if fmt not in table:
        raise EmberError(f"readback of format {fmt!r} is not supported")
    return table[fmt]


class TextureReadback:
    """A staging buffer for copying one texture back to numpy.

    Record :meth:`record` in the frame's encoder, submit, then :meth:`read`.
    """

    def __init__(self, ctx: GpuContext, width: int, height: int, fmt: str) -> None:
        bpp, dtype, channels = _bytes_per_texel(fmt)
        self.width, self.height, self.format = width, height, fmt
        self.bpp, self.dtype, self.channels = bpp, dtype, channels
        self.row_bytes = width * bpp
        self.padded = (self.row_bytes + 255) // 256 * 256  # WebGPU's row alignment
        self.buffer = ctx.device.create_buffer(
            label=f"readback-{fmt}-{width}x{height}",
            size=self.padded * height,
            usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ,
        )

    def record(self, encoder, texture) -> None:
        """Copy ``texture`` (mip 0, layer 0) into the staging buffer."""
        aspect = "depth-only" if self.format.startswith("depth") else "all"
        encoder.copy_texture_to_buffer(
            {"texture": texture, "mip_level": 0, "origin": (0, 0, 0), "aspect": aspect},
            {
                "buffer": self.buffer,
                "offset": 0,
                "bytes_per_row": self.padded,
                "rows_per_image": self.height,
            },
            (self.width, self.height, 1),
        )

    def read(self) -> np.ndarray:
        """``(H, W, C)`` (or ``(H, W)`` for one channel) array; waits for the GPU."""
        self.buffer.map_sync(wgpu.MapMode.READ)
        try:
            raw = np.frombuffer(self.buffer.read_mapped(), np.uint8)
            rows = raw.reshape(self.height, self.padded)[:, : self.row_bytes]
            arr = np.ascontiguousarray(rows).view(self.dtype)
        finally:
            self.buffer.unmap()
        arr = arr.reshape(self.height, self.width, self.channels)
        return arr[..., 0].copy() if self.channels == 1 else arr.copy()


def upload_texture(device, data: np.ndarray, fmt: str, label: str):
    """A sampled 2D texture of ``fmt`` holding ``data`` (``(h, w, c)``, its
    dtype and channels already the format's, e.g. float16 x 2 for
    ``rg16float``), written through the queue; returns the texture."""
    data = np.ascontiguousarray(data)
    h, w = data.shape[:2]
    tex = device.create_texture(
        label=label,
        size=(w, h, 1),
        format=fmt,
        usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
    )
    device.queue.write_texture(
        {"texture": tex, "mip_level": 0, "origin": (0, 0, 0)},
        data,
        {"offset": 0, "bytes_per_row": data.strides[0], "rows_per_image": h},
        (w, h, 1),
    )
    return tex


def read_texture(
    ctx: GpuContext, texture, width: int, height: int, fmt: str
) -> np.ndarray:
    """Read a texture back to numpy in its own submission (tests, tools)."""
    rb = TextureReadback(ctx, width, height, fmt)
    enc = ctx.device.create_command_encoder(label="readback")
    rb.record(enc, texture)
    ctx.device.queue.submit([enc.finish()])
    return rb.read()


def read_buffer(ctx: GpuContext, buffer, size: int, offset: int = 0) -> bytes:
    """Copy ``size`` bytes of a GPU buffer back to the host (waits)."""
    staging = ctx.device.create_buffer(
        size=size, usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ
    )
    enc = ctx.device.create_command_encoder(label="readback-buffer")
    enc.copy_buffer_to_buffer(buffer, offset, staging, 0, size)
    ctx.device.queue.submit([enc.finish()])
    staging.map_sync(wgpu.MapMode.READ)
    data = bytes(staging.read_mapped())
    staging.unmap()
    staging.destroy()
    return data
