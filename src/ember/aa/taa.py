"""Temporal anti-aliasing: the jitter sequence the renderer applies to the
projection, and the resolve pass (``taa.wgsl``) at the post chain's ``taa``
point.

The history is two persistent textures of the frame's history registry,
imported into each frame's graph: a frame reads the one the previous frame
wrote and writes the other (its second target), so no copy is needed.
"""

from __future__ import annotations

import numpy as np

from ..frame.passes import add_fullscreen_pass, fullscreen_pipeline
from ..gpu.layout import Struct
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc

__all__ = ["HISTORY_FORMAT", "add_taa", "halton", "jitter_matrix", "jitter_offset"]

#: The history: colour and the frames it holds. In half floats the average's
#: small steps round away (FLIP 0.0159 against 0.0119 on the demo at 640x360).
HISTORY_FORMAT = "rgba32float"
#: The history's view depth (clip w), for disocclusions, and each texel's
#: thin-feature lock (its lifetime, and the clip w of the surface its line
#: lies on); half floats hold a view depth to 1/2048 of itself, finer than
#: the disocclusion test's 5 %.
HISTORY_DEPTH_FORMAT = "rgba16float"

TAA_PARAMS = Struct(
    "TaaParams",
    [("taa", "vec4f"), ("flags", "vec4u"), ("motion", "vec4f")],
    wgsl=("ember.aa", "taa.wgsl"),
)


def halton(index: int, base: int) -> float:
    """The ``index``-th (from 1) element of the van der Corput sequence in
    ``base``: Halton's sequence is base 2 for x and 3 for y."""
    f, r, i = 1.0, 0.0, int(index)
    while i > 0:
        f /= base
        r += f * (i % base)
        i //= base
    return r


def jitter_offset(frame: int, phases: int) -> tuple[float, float]:
    """The sub-pixel offset of frame ``frame`` in pixels, in [-0.5, 0.5):
    Halton(2, 3) elements 1..``phases`` in turn."""
    k = frame % phases + 1
    return halton(k, 2) - 0.5, halton(k, 3) - 0.5


def jitter_matrix(dx: float, dy: float, width: int, height: int) -> np.ndarray:
    """The NDC translation that moves the image by ``(dx, dy)`` pixels (x
    right, y down), applied on the left of a projection."""
    t = np.eye(4)
    t[0, 3] = 2.0 * dx / width
    t[1, 3] = -2.0 * dy / height
    return t


def add_taa(f, settings, color):
    """TAA (:class:`~ember.aa.Taa`) on the HDR ``color``; returns the
    anti-aliased colour (same size and format)."""
    r = f.resources
    d = f.desc(color)
    # the output's size: the frame's, or larger when TAA upscales
    ow, oh = f.output_size if settings.render_scale != 1.0 else (d.width, d.height)
    desc = TextureDesc(width=ow, height=oh, format=HISTORY_FORMAT)
    desc_w = TextureDesc(width=ow, height=oh, format=HISTORY_DEPTH_FORMAT)
    parity = f.frame_index % 2
    read_h, read = f.history.import_texture(f.graph, f"taa-{1 - parity}", desc)
    write_h, written = f.history.import_texture(f.graph, f"taa-{parity}", desc)
    read_w, _ = f.history.import_texture(f.graph, f"taa-depth-{1 - parity}", desc_w)
    write_w, _ = f.history.import_texture(f.graph, f"taa-depth-{parity}", desc_w)
    params = TAA_PARAMS.pack(
        taa=(
            settings.blend,
            float(read.valid),
            settings.clip_gamma,
            settings.depth_reject,
        ),
        flags=(
            int(settings.luma_weight),
            round(100 * settings.still_gamma),
            settings.lock_frames,
            0,
        ),
        motion=(
            settings.motion_blend,
            settings.filter_sharpness,
            float(settings.render_scale != 1.0),
            settings.reactive,
        ),
    )
    pipe = fullscreen_pipeline(
        f,
        (d.format,),
        code=lambda: load_wgsl("ember.aa", "taa.wgsl"),
        targets=[d.format, HISTORY_FORMAT, HISTORY_DEPTH_FORMAT],
        label="taa",
    )
    out, _, _ = add_fullscreen_pass(
        f,
        "taa",
        pipeline=pipe,
        output=TextureDesc(width=ow, height=oh, format=d.format),
        more_outputs=(write_h, write_w),
        bindings={
            0: r.depth,
            1: color,
            2: f.frame_uniforms,
            3: params,
            4: read_h,
            5: r.motion,
            6: f.sampler("linear"),
            7: read_w,
            8: r.reactive if r.reactive is not None else f.services.no_reactive,
        },
    )

    def mark():
        written.valid = True

    f.after_frame(mark)
    return out
