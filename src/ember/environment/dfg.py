"""The split-sum DFG table (``dfg.wgsl``), computed on the GPU once per device
and table size and kept for the process."""

from __future__ import annotations

import wgpu

from ..errors import InputError
from ..gpu.shaders import load_wgsl
from .prefilter import gpu_state

__all__ = ["DFG_SAMPLES", "dfg_lut"]

#: GGX samples per table texel. The table is computed once, so this is
#: generous: at 4096 the furnace products over the table stay inside 0.1%
#: of a numpy quadrature (tests/environment/test_dfg.py).
DFG_SAMPLES = 4096


def dfg_lut(ctx, size: int = 128):
    """The DFG table's view: 2D rgba16float, ``size`` x ``size``.

    Texel ``(x, y)`` is for ``N.V = (x + 0.5) / size`` and perceptual roughness
    ``(y + 0.5) / size`` (sample it at ``uv = (N.V, roughness)`` with a linear,
    clamp-to-edge sampler). ``r`` = mean of Gv Fc and ``g`` = mean of Gv (see
    ``dfg.wgsl``): the single-scattering directional albedo for Schlick
    Fresnel is ``mix(lut.rrr, lut.ggg, f0)``, and multiple scattering is
    compensated by the factor ``1 + f0 * (1 / lut.g - 1)``.
    """
    if isinstance(size, bool) or not isinstance(size, int) or not 8 <= size <= 1024:
        raise InputError(f"DFG table size must be an integer 8-1024, got {size!r}")
    st = gpu_state(ctx)
    hit = st.dfg.get(size)
    if hit is not None:
        return hit[1]
    dev = ctx.device
    layout, pipes = st.cache.compute_set(
        f"environment-dfg-n{DFG_SAMPLES}",
        load_wgsl("ember.environment", "dfg.wgsl", {"SAMPLES": DFG_SAMPLES}),
        [
            {
                "storage_texture": {
                    "access": "write-only",
                    "format": "rgba16float",
                    "view_dimension": "2d",
                }
            }
        ],
        ("main",),
    )
    tex = dev.create_texture(
        label=f"environment-dfg-{size}",
        size=(size, size, 1),
        format="rgba16float",
        usage=wgpu.TextureUsage.TEXTURE_BINDING
        | wgpu.TextureUsage.STORAGE_BINDING
        | wgpu.TextureUsage.COPY_SRC,
    )
    view = tex.create_view()
    bg = dev.create_bind_group(
        layout=layout, entries=[{"binding": 0, "resource": view}]
    )
    enc = dev.create_command_encoder(label="environment-dfg")
    cp = enc.begin_compute_pass(label="environment-dfg")
    cp.set_pipeline(pipes["main"])
    cp.set_bind_group(0, bg)
    cp.dispatch_workgroups((size + 7) // 8, (size + 7) // 8, 1)
    cp.end()
    dev.queue.submit([enc.finish()])
    st.dfg[size] = (tex, view)
    return view
