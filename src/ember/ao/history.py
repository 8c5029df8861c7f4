"""Temporal accumulation of an AO buffer, shared by ray-traced AO and GTAO's
``temporal`` mode: each frame's raw AO is blended into a history that
persists across frames (``accumulate.wgsl``), then blurred with a width that
narrows as each texel's history grows (``denoise.wgsl``'s ``HISTORY``
variant), and upsampled when the AO is at half resolution.

AO depends on the geometry alone, not on the view, so a history reprojected
with the previous frame's view-projection stays right while nothing moves: a
moving camera keeps it (a disocclusion, told by the depth, restarts a texel),
a moving object restarts all of it.
"""

from __future__ import annotations

from ..frame.passes import add_fullscreen_pass, fullscreen_pipeline
from ..gpu.layout import Struct
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from .common import AO_FORMAT, DENOISE_PARAMS, DEPTH_TOLERANCE, add_upsample, ao_size

__all__ = [
    "ACCUMULATE_FRAMES",
    "DEPTH_REJECT",
    "HISTORY_FORMAT",
    "add_accumulate",
    "finish_accumulated",
]

_PKG = "ember.ao"

#: The history's weight cap: the moving average spans about this many frames
#: (32 measured 0.0205 against 16's 0.0232 for ray-traced AO on Sponza at
#: 320x180).
ACCUMULATE_FRAMES = 32
#: A history texel whose view depth differs from the reprojected point's by
#: more than this fraction is another surface (a disocclusion).
DEPTH_REJECT = 0.02
#: The history: AO, frames seen, view depth (see accumulate.wgsl). In 16-bit
#: floats the average stuck below its value: near 1 a step up of (1 - h) / n
#: rounds to nothing once it is under half a 16-bit step, while the steps
#: down do not, so the history darkened with the frame cap (ray-traced AO on
#: Sponza read 0.012 darker than the reference at 64 frames, 0.006 at one).
HISTORY_FORMAT = "rgba32float"

ACCUMULATE_PARAMS = Struct(
    "AccumulateParams", [("acc", "vec4f")], wgsl=(_PKG, "accumulate.wgsl")
)


def add_accumulate(f, name: str, key: str, raw, depth, *, fresh: bool):
    """Blend ``raw`` into the history ``key`` (reprojected, rejected on
    depth; all of it restarted when ``fresh``): the blended AO (r) with its
    frame count and depth, and the pass copying it into the history."""
    d = f.desc(raw)
    w, h = d.width, d.height
    desc = TextureDesc(width=w, height=h, format=HISTORY_FORMAT)
    hist_handle, hist = f.history.import_texture(f.graph, key, desc)
    params = ACCUMULATE_PARAMS.pack(
        acc=(f.width / w, float(hist.valid and not fresh), DEPTH_REJECT, 0.0)
    )
    values = {"FRAMES": ACCUMULATE_FRAMES}
    pipe = fullscreen_pipeline(
        f,
        ("ao_accumulate", tuple(values.items())),
        code=lambda: load_wgsl(_PKG, "accumulate.wgsl", values),
        targets=[HISTORY_FORMAT],
        label=f"{name}_accumulate",
        entry="fs_accumulate",
    )
    out = add_fullscreen_pass(
        f,
        f"{name}_accumulate",
        pipeline=pipe,
        output=desc,
        bindings={0: depth, 2: f.frame_uniforms, 3: params, 4: raw, 5: hist_handle},
    )

    def setup(b):
        b.read(out, "copy_src")
        return b.write(hist_handle, "copy_dst")

    def execute(ctx, dst):
        ctx.encoder.copy_texture_to_texture(
            {"texture": ctx.texture(out)}, {"texture": ctx.texture(dst)}, (w, h, 1)
        )
        hist.valid = True

    f.add_pass(f"{name}_history", setup, execute, kind="transfer")
    return out


def _resolve(f, name: str, acc):
    """The accumulated AO alone, in :data:`~ember.ao.common.AO_FORMAT`."""
    d = f.desc(acc)
    values = {"FRAMES": ACCUMULATE_FRAMES}
    pipe = fullscreen_pipeline(
        f,
        ("ao_resolve",),
        code=lambda: load_wgsl(_PKG, "accumulate.wgsl", values),
        targets=[AO_FORMAT],
        label=f"{name}_resolve",
        entry="fs_resolve",
    )
    return add_fullscreen_pass(
        f,
        f"{name}_resolve",
        pipeline=pipe,
        output=TextureDesc(width=d.width, height=d.height, format=AO_FORMAT),
        bindings={4: acc},
    )


def _blur(f, name: str, acc, depth, normals, *, radius: int, sigma: float):
    """The shared blur's two passes over the accumulated AO, each texel's
    sigma narrowed by its frame count to the power -1/3."""
    d = f.desc(acc)
    values = {"RADIUS": int(radius), "HISTORY": True, "VECTOR": False}
    out = acc
    for axis, step, fmt in (
        ("h", (1.0, 0.0), HISTORY_FORMAT),
        ("v", (0.0, 1.0), AO_FORMAT),
    ):
        pipe = fullscreen_pipeline(
            f,
            ("ao_history_blur", fmt, int(radius)),
            code=lambda: load_wgsl(_PKG, "denoise.wgsl", values),
            targets=[fmt],
            label=f"{name}_blur_{axis}",
            entry="fs_blur",
        )
        params = DENOISE_PARAMS.pack(
            blur=(*step, 0.0, sigma),
            edge=(DEPTH_TOLERANCE, 0.0, f.width / d.width, 0.0),
        )
        out = add_fullscreen_pass(
            f,
            f"{name}_blur_{axis}",
            pipeline=pipe,
            output=TextureDesc(width=d.width, height=d.height, format=fmt),
            bindings={0: depth, 1: normals, 2: f.frame_uniforms, 3: params, 4: out},
        )
    return out


def finish_accumulated(
    f,
    settings,
    raw,
    depth,
    normals,
    *,
    name: str,
    fresh: bool,
    radius: int,
    sigma: float,
):
    """``raw`` accumulated over frames (history ``<name>-<resolution>``),
    blurred when ``settings.denoise`` (``radius`` taps each side, ``sigma``
    before the history narrows it) and upsampled to the frame's size: the AO
    the lighting reads."""
    acc = add_accumulate(
        f, name, f"{name}-{settings.resolution}", raw, depth, fresh=fresh
    )
    size = ao_size(f, settings)
    if settings.denoise:
        ao = _blur(f, name, acc, depth, normals, radius=radius, sigma=sigma)
    elif size == (f.width, f.height):
        ao = _resolve(f, name, acc)
    else:
        ao = acc
    if size != (f.width, f.height):
        ao = add_upsample(f, ao, depth, normals, name=name)
    return ao
