"""Volumetric fog's passes in the before-transparent stage: the froxels'
medium and light (``froxels.wgsl``, blended with the previous frame's grid),
their front-to-back integration (``integrate.wgsl``) into
``FrameResources.fog_volume``, which the fog pass and the transparent
surfaces read (``common/fog.wgsl``)."""

from __future__ import annotations

import numpy as np
import wgpu

from ...aa.taa import halton
from ...errors import InputError
from ...gpu.layout import Struct
from ...gpu.shaders import load_wgsl
from ...graph import TextureDesc
from ...frame.passes import compute_pipeline
from ...paths.common import environment_variant, shading_variant

__all__ = ["FROXEL_PARAMS", "add_volumetric_fog", "pack_volumes", "sample_offset"]

FROXEL_PARAMS = Struct(
    "FroxelParams",
    [
        ("medium", "vec4f"),
        ("albedo", "vec4f"),
        ("temporal", "vec4f"),
        ("counts", "vec4u"),
    ],
    wgsl=("ember.effects.fog", "froxels.wgsl"),
)

VOLUME = Struct(
    "FogVolumeRecord",
    [("center", "vec4f"), ("half", "vec4f"), ("edge", "vec4f")],
    uniform=False,
    wgsl=("ember.effects.fog", "froxels.wgsl"),
)

#: The froxels' format: light per metre (rgb) and extinction (a), filterable.
FROXEL_FORMAT = "rgba16float"


def sample_offset(fog, frame_index: int) -> tuple[float, float, float]:
    """Where in its cell each froxel samples this frame (0-1 on each axis):
    the centre without temporal blending, else Halton(2, 3, 5) over 64
    frames."""
    if not fog.temporal:
        return (0.5, 0.5, 0.5)
    i = frame_index % 64 + 1
    return (halton(i, 2), halton(i, 3), halton(i, 5))


def pack_volumes(volumes) -> np.ndarray:
    """The ``FogVolumeRecord`` array of ``froxels.wgsl`` (one zero record when
    there are none: a storage buffer cannot be empty)."""
    out = VOLUME.array(max(len(volumes), 1))
    for i, v in enumerate(volumes):
        out["center"][i] = (*v.center, 1.0 if v.shape == "sphere" else 0.0)
        out["half"][i] = (*(0.5 * np.asarray(v.size)), v.density)
        out["edge"][i] = (v.falloff, v.noise, 1.0 / v.noise_scale, 0.0)
    return out


def _volume_buffer(f, records: np.ndarray):
    """One storage buffer per size for the volumes, written when they change
    (a scene may move them every frame)."""
    raw = records.tobytes()

    def build():
        buf = f.device.create_buffer(
            label="froxel-volumes",
            size=len(raw),
            usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST,
        )
        return {"buffer": buf, "data": None}

    state = f.cache.get(("froxel-volumes", len(raw)), build)
    if state["data"] != raw:
        f.device.queue.write_buffer(state["buffer"], 0, raw)
        state["data"] = raw
    return state["buffer"]


def check_grid(f, fog) -> None:
    """Refuse a grid beyond the device's largest 3D texture, naming it."""
    limit = int(f.gpu.limits.get("max-texture-dimension-3d", 2048))
    if max(fog.grid) > limit:
        gx, gy, gz = fog.grid
        raise InputError(
            f"VolumetricFog.grid: {gx}x{gy}x{gz} is beyond this device's largest "
            f"3D texture ({limit} a side)"
        )


def _layouts(f, light_grid: bool):
    def build():
        dev = f.device
        cs = wgpu.ShaderStage.COMPUTE
        inputs = dev.create_bind_group_layout(
            label="froxel-inputs",
            entries=[
                {"binding": 0, "visibility": cs, "buffer": {"type": "uniform"}},
                {
                    "binding": 1,
                    "visibility": cs,
                    "buffer": {"type": "read-only-storage"},
                },
                {
                    "binding": 2,
                    "visibility": cs,
                    "texture": {"sample_type": "float", "view_dimension": "3d"},
                },
                {"binding": 3, "visibility": cs, "sampler": {"type": "filtering"}},
            ],
        )

        def storage_3d(binding):
            return {
                "binding": binding,
                "visibility": cs,
                "storage_texture": {
                    "access": "write-only",
                    "format": FROXEL_FORMAT,
                    "view_dimension": "3d",
                },
            }

        out = dev.create_bind_group_layout(label="froxel-out", entries=[storage_3d(0)])
        integ = dev.create_bind_group_layout(
            label="froxel-integrate",
            entries=[
                {
                    "binding": 0,
                    "visibility": cs,
                    "texture": {
                        "sample_type": "unfilterable-float",
                        "view_dimension": "3d",
                    },
                },
                storage_3d(1),
            ],
        )
        groups = [f.layouts.frame_lit, inputs, out]
        if light_grid:
            from ...paths.lightgrid import grid_layout

            groups.append(grid_layout(f))
        return inputs, out, integ, groups

    return f.cache.get(("froxel-layouts", light_grid), build)


def _pipelines(f, lights: bool, light_grid: bool):
    """The froxel pass's pipeline and the integration's."""
    variant = {**shading_variant(f.view), "LIGHTS": lights, "LIGHT_GRID": light_grid}
    _, _, integ, groups = _layouts(f, light_grid)
    scatter = compute_pipeline(
        f,
        tuple(sorted(variant.items())),
        code=lambda: load_wgsl("ember.effects.fog", "froxels.wgsl", variant),
        label="froxel-scatter",
        entry="cs_scatter",
        layout=groups,
    )
    # The integration reads the frame uniforms of common/fog.wgsl alone.
    env = {**environment_variant(f.view), "CLEARCOAT": False}
    integrate = compute_pipeline(
        f,
        tuple(sorted(env.items())),
        code=lambda: load_wgsl("ember.effects.fog", "integrate.wgsl", env),
        label="froxel-integrate",
        entry="cs_integrate",
        layout=[f.layouts.frame, integ],
    )
    return scatter, integrate


def _light_grid(f):
    """The clustered light lists the froxels read: the path's, or built here
    for paths that have none (or only screen tiles, whose lists end at the
    opaque surfaces' depth)."""
    grid = f.resources.light_grid
    if grid is not None and grid.kind == "clusters":
        return grid
    from ...paths.lightgrid.clusters import add_cluster_culling

    return add_cluster_culling(f)


def add_volumetric_fog(f) -> None:
    """Add the froxel passes; sets ``FrameResources.fog_volume``."""
    fog = f.view.fog
    check_grid(f, fog)
    r = f.resources
    gx, gy, gz = fog.grid
    desc = TextureDesc(
        width=gx,
        height=gy,
        depth_or_array_layers=gz,
        dimension="3d",
        format=FROXEL_FORMAT,
    )
    # The lights besides the sun: the unbounded ones from the light list, the
    # bounded ones through clustered lists.
    sg = f.scene
    lights = fog.local_lights and sg.light_count > 0
    grid = _light_grid(f) if lights and sg.light_count > sg.global_light_count else None
    # Each frame writes one history texture and reads the other.
    parity = f.frame_index % 2
    previous, read = f.history.import_texture(f.graph, f"froxels-{1 - parity}", desc)
    target, written = f.history.import_texture(f.graph, f"froxels-{parity}", desc)
    valid = fog.temporal and read.valid
    params = FROXEL_PARAMS.pack(
        medium=(fog.density, fog.falloff, fog.height, fog.anisotropy),
        albedo=(*fog.albedo, fog.ambient),
        temporal=(*sample_offset(fog, f.frame_index), fog.temporal_blend),
        counts=(len(fog.volumes), 0, int(valid), 0),
    )
    volumes = pack_volumes(fog.volumes)

    def scatter_setup(b):
        f.read_lighting_inputs(b)
        b.sample(previous)
        if grid is not None:
            for h in grid.reads:
                b.read(h, "storage")
        return b.write(target, "storage")

    def scatter_execute(ctx, out):
        inputs, out_layout, *_ = _layouts(f, grid is not None)
        scatter, _ = _pipelines(f, lights, grid is not None)
        ubo = f.uniform("froxel-params", params)
        vbuf = _volume_buffer(f, volumes)
        hist = ctx.view(previous)
        g1 = f.bind_group(
            ("froxel-inputs", ubo, vbuf, hist),
            lambda: f.device.create_bind_group(
                label="froxel-inputs",
                layout=inputs,
                entries=[
                    {"binding": 0, "resource": {"buffer": ubo}},
                    {"binding": 1, "resource": {"buffer": vbuf}},
                    {"binding": 2, "resource": hist},
                    {"binding": 3, "resource": f.sampler("linear")},
                ],
            ),
        )
        view = ctx.view(out)
        g2 = f.bind_group(
            ("froxel-out", view),
            lambda: f.device.create_bind_group(
                label="froxel-out",
                layout=out_layout,
                entries=[{"binding": 0, "resource": view}],
            ),
        )
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(scatter)
        cp.set_bind_group(0, f.lit_bind_group(ctx))
        cp.set_bind_group(1, g1)
        cp.set_bind_group(2, g2)
        if grid is not None:
            from ...paths.lightgrid import grid_bind_group

            cp.set_bind_group(3, grid_bind_group(f, ctx, grid))
        cp.dispatch_workgroups((gx + 7) // 8, (gy + 7) // 8, gz)
        cp.end()

    scattered = f.add_pass(
        "fog_froxels", scatter_setup, scatter_execute, kind="compute"
    )

    def mark():
        written.valid = True

    f.after_frame(mark)

    def integrate_setup(b):
        b.sample(scattered)
        return b.write(b.create_texture("fog_volume", desc), "storage")

    def integrate_execute(ctx, out):
        _, _, integ_layout, _ = _layouts(f, grid is not None)
        _, integrate = _pipelines(f, lights, grid is not None)
        src = ctx.view(scattered)
        dst = ctx.view(out)
        g1 = f.bind_group(
            ("froxel-integrate", src, dst),
            lambda: f.device.create_bind_group(
                label="froxel-integrate",
                layout=integ_layout,
                entries=[
                    {"binding": 0, "resource": src},
                    {"binding": 1, "resource": dst},
                ],
            ),
        )
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(integrate)
        cp.set_bind_group(0, f.frame_bind_group())
        cp.set_bind_group(1, g1)
        cp.dispatch_workgroups((gx + 7) // 8, (gy + 7) // 8, 1)
        cp.end()

    r.fog_volume = f.add_pass(
        "fog_integrate", integrate_setup, integrate_execute, kind="compute"
    )
