"""The fog's passes: the before-transparent stage's full-screen fog over the
opaque surfaces and the sky, after volumetric fog's froxel passes
(:mod:`ember.effects.fog.volumetric`); transparent surfaces are fogged in
their own shading, ``common/lit_mesh.wgsl``."""

from __future__ import annotations

import wgpu

from ...aa.msaa import scene_depth, scene_samples
from ...gpu.shaders import load_wgsl
from ...frame.passes import fullscreen_pipeline
from ...paths.common import HDR_FORMAT, environment_variant

__all__ = ["add_fog"]

#: colour * transmittance + in-scattered light, in place; alpha kept.
_BLEND = {
    "color": {"src_factor": "one", "dst_factor": "src-alpha", "operation": "add"},
    "alpha": {"src_factor": "zero", "dst_factor": "one", "operation": "add"},
}


def _depth_layout(f, samples: int):
    def build():
        return f.device.create_bind_group_layout(
            label="fog-depth",
            entries=[
                {
                    "binding": 0,
                    "visibility": wgpu.ShaderStage.FRAGMENT,
                    "texture": {
                        "sample_type": "depth",
                        "view_dimension": "2d",
                        "multisampled": samples > 1,
                    },
                }
            ],
        )

    return f.cache.get(("fog-depth-layout", samples), build)


def _pipeline(f, samples: int):
    env = {
        **environment_variant(f.view),
        "CLEARCOAT": False,
        "MSAA": samples > 1,
        "VOLUMETRIC": f.view.fog.method == "volumetric",
    }
    return fullscreen_pipeline(
        f,
        tuple(env.items()),
        code=lambda: load_wgsl("ember.effects.fog", "fog.wgsl", env),
        targets=[{"format": HDR_FORMAT, "blend": _BLEND}],
        label="fog",
        layout=[f.layouts.frame_lit, _depth_layout(f, samples)],
        entry="fs_fog",
        samples=samples,
    )


def add_fog(f) -> None:
    """The before-transparent stage's fog: blends ``FrameResources.hdr`` toward
    the fog's colour by the amount along each pixel's view ray to its depth
    (the sky's pixels to ``sky_distance``), or, for volumetric fog, adds the
    froxel passes and applies their integration (the sky's pixels to the
    grid's far end). Nothing is added without fog."""
    fog = f.view.fog
    if fog is None:
        return
    if fog.method == "volumetric":
        from .volumetric import add_volumetric_fog

        add_volumetric_fog(f)
    r = f.resources
    depth = scene_depth(f)
    samples = scene_samples(f)

    def setup(b):
        b.sample(depth)
        f.read_lighting_inputs(b)
        return b.write(r.hdr)

    def execute(ctx, hdr):
        pipe = _pipeline(f, samples)
        view = ctx.view(depth)
        group = f.bind_group(
            ("fog-depth", pipe, view),
            lambda: f.device.create_bind_group(
                label="fog-depth",
                layout=pipe.get_bind_group_layout(1),
                entries=[{"binding": 0, "resource": view}],
            ),
        )
        rp = ctx.begin_render_pass(
            color_attachments=[
                {"view": ctx.view(hdr), "load_op": "load", "store_op": "store"}
            ]
        )
        rp.set_pipeline(pipe)
        rp.set_bind_group(0, f.lit_bind_group(ctx))
        rp.set_bind_group(1, group)
        rp.draw(3)
        rp.end()

    r.hdr = f.add_pass("fog", setup, execute)
