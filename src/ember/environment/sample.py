"""Reading a cube view back the way a shader samples it."""

from __future__ import annotations

import numpy as np
import wgpu

from ..gpu.resources import read_buffer
from ..gpu.shaders import load_wgsl
from .prefilter import gpu_state

__all__ = ["sample_cube"]


def sample_cube(ctx, view, directions, lods=0.0) -> np.ndarray:
    """``textureSampleLevel(view, trilinear, direction, lod)`` for each of
    ``directions`` ``(N, 3)`` (any length) at ``lods`` (a number or ``(N,)``),
    as an ``(N, 4)`` float32 array (waits for the GPU)."""
    d = np.asarray(directions, np.float32).reshape(-1, 3)
    n = len(d)
    q = np.zeros((max(n, 1), 4), np.float32)
    q[:n, :3] = d
    q[:n, 3] = np.broadcast_to(np.asarray(lods, np.float32), (n,))
    st = gpu_state(ctx)
    dev = ctx.device
    layout, pipes = st.cache.compute_set(
        "environment-sample-cube",
        load_wgsl("ember.environment", "sample_cube.wgsl"),
        [
            {"texture": {"sample_type": "float", "view_dimension": "cube"}},
            {"sampler": {"type": "filtering"}},
            "read-only-storage",
            "storage",
        ],
        ("main",),
    )
    qbuf = dev.create_buffer_with_data(data=q.tobytes(), usage=wgpu.BufferUsage.STORAGE)
    rbuf = dev.create_buffer(
        size=q.nbytes, usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC
    )
    bg = dev.create_bind_group(
        layout=layout,
        entries=[
            {"binding": 0, "resource": view},
            {"binding": 1, "resource": st.sampler},
            {"binding": 2, "resource": {"buffer": qbuf}},
            {"binding": 3, "resource": {"buffer": rbuf}},
        ],
    )
    enc = dev.create_command_encoder(label="environment-sample-cube")
    cp = enc.begin_compute_pass(label="environment-sample-cube")
    cp.set_pipeline(pipes["main"])
    cp.set_bind_group(0, bg)
    cp.dispatch_workgroups((len(q) + 63) // 64, 1, 1)
    cp.end()
    dev.queue.submit([enc.finish()])
    out = np.frombuffer(read_buffer(ctx, rbuf, q.nbytes), np.float32).reshape(-1, 4)
    return out[:n].copy()
