"""Passes every screen-space AO method shares: its own full-screen pass over
the depth and normals (:func:`add_ao_pass`), the depth-aware blur and the
half-to-full upsample (:func:`finish`).

A method's WGSL includes ``common.wgsl`` (bindings 0-2: depth, normals, frame
uniforms) and declares its uniforms at binding 3 and any further inputs after
it; its fragment entry writes the AO (1 = open) to the red channel of an
``r16float`` target of :func:`ao_size`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..frame.passes import add_fullscreen_pass, fullscreen_pipeline
from ..gpu.layout import Struct
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc

__all__ = [
    "AO_FORMAT",
    "BENT_AO_FORMAT",
    "add_ao_pass",
    "add_denoise",
    "add_upsample",
    "ao_size",
    "finish",
]

_PKG = "ember.ao"

#: The AO buffer's format (1 = open, in red).
AO_FORMAT = "r16float"
#: The AO buffer with a bent normal (GTAO's ``bent_normals``): r the AO, gba
#: the world-space cosine-weighted mean open direction (zero where nothing
#: was drawn). The lighting reads the AO from red either way.
BENT_AO_FORMAT = "rgba16float"

#: Taps each side of the centre in the blur, and its Gaussian sigma (texels)
#: at that radius. Against the ray-traced reference on the demo scene (320x180)
#: a smaller blur was better for every method (HBAO 0.0146 / 0.0156 / 0.0167
#: at 1 / 2 / 4 taps, GTAO 0.0163 / 0.0174 / 0.0187); 2 keeps the noise of a
#: few slices a pixel from showing.
BLUR_RADIUS = 2
BLUR_SIGMA = 1.25
#: Depth difference, relative to the view depth, at which a blur or upsample
#: tap's weight falls by 1/e; the power of the normals' cosine is 8 (in
#: denoise.wgsl).
DEPTH_TOLERANCE = 0.02

DENOISE_PARAMS = Struct(
    "DenoiseParams",
    [("blur", "vec4f"), ("edge", "vec4f")],
    wgsl=(_PKG, "denoise.wgsl"),
)


def ao_size(f, settings) -> tuple[int, int]:
    """The AO buffer's size: the frame's, or half of it (rounded up)."""
    if settings.resolution == "half":
        return (f.width + 1) // 2, (f.height + 1) // 2
    return f.width, f.height


def add_ao_pass(
    f,
    name: str,
    *,
    file: str,
    params: np.ndarray,
    depth,
    normals,
    size: tuple[int, int],
    values: Mapping[str, Any] | None = None,
    extra: Mapping[int, Any] | None = None,
    entry: str = "fs_main",
    use_normals: bool = True,
    fmt: str = AO_FORMAT,
):
    """One full-screen AO pass of ``file`` (in ``ember.ao``) into a new
    ``fmt`` target of ``size`` (default :data:`AO_FORMAT`); ``values`` are
    its template values (pipeline variants), ``params`` its uniforms at
    binding 3, ``extra`` further bindings. ``use_normals=False`` for shaders
    that never read them (the automatic layout then has no binding 1)."""
    vals = dict(values or {})
    key = (file, entry, fmt, tuple(sorted(vals.items())))
    pipe = fullscreen_pipeline(
        f,
        key,
        code=lambda: load_wgsl(_PKG, file, vals),
        targets=[fmt],
        label=name,
        entry=entry,
    )
    bindings: dict[int, Any] = {0: depth, 2: f.frame_uniforms, 3: params}
    if use_normals:
        bindings[1] = normals
    bindings.update(extra or {})
    w, h = size
    return add_fullscreen_pass(
        f,
        name,
        pipeline=pipe,
        output=TextureDesc(width=w, height=h, format=fmt),
        bindings=bindings,
    )


def _scale(f, ao) -> float:
    d = f.desc(ao)
    return f.width / d.width


def add_denoise(f, ao, depth, normals, *, name: str = "ao", radius: int | None = None):
    """The separable depth- and normal-aware blur of ``ao`` (two passes);
    every channel of an ``rgba16float`` input (AO and bent normal), the AO
    alone of any other."""
    radius = BLUR_RADIUS if radius is None else int(radius)
    d = f.desc(ao)
    vector = d.format == BENT_AO_FORMAT
    out = ao
    for axis, step in (("h", (1.0, 0.0)), ("v", (0.0, 1.0))):
        params = DENOISE_PARAMS.pack(
            blur=(*step, 0.0, BLUR_SIGMA * max(radius, 1) / BLUR_RADIUS),
            edge=(DEPTH_TOLERANCE, 0.0, _scale(f, ao), 0.0),
        )
        out = add_ao_pass(
            f,
            f"{name}_blur_{axis}",
            file="denoise.wgsl",
            entry="fs_blur",
            params=params,
            depth=depth,
            normals=normals,
            size=(d.width, d.height),
            values={"RADIUS": int(radius), "HISTORY": False, "VECTOR": vector},
            extra={4: out},
            fmt=d.format if vector else AO_FORMAT,
        )
    return out


def add_upsample(f, ao, depth, normals, *, name: str = "ao"):
    """``ao`` at the frame's full size, by depth-aware bilinear upsampling
    (every channel of an ``rgba16float`` input)."""
    vector = f.desc(ao).format == BENT_AO_FORMAT
    params = DENOISE_PARAMS.pack(
        blur=(0.0, 0.0, 0.0, 1.0),
        edge=(DEPTH_TOLERANCE, 0.0, _scale(f, ao), 0.0),
    )
    return add_ao_pass(
        f,
        f"{name}_upsample",
        file="denoise.wgsl",
        entry="fs_upsample",
        params=params,
        depth=depth,
        normals=normals,
        size=(f.width, f.height),
        values={"RADIUS": BLUR_RADIUS, "HISTORY": False, "VECTOR": vector},
        extra={4: ao},
        fmt=BENT_AO_FORMAT if vector else AO_FORMAT,
    )


def finish(
    f, settings, ao, depth, normals, *, name: str = "ao", radius: int | None = None
):
    """The blur (when ``settings.denoise``; ``radius`` taps each side, default
    :data:`BLUR_RADIUS`) and, for a half-resolution buffer, the upsample: the
    AO the lighting reads."""
    if settings.denoise:
        r = BLUR_RADIUS if radius is None else radius
        ao = add_denoise(f, ao, depth, normals, name=name, radius=r)
    if f.desc(ao).width != f.width or f.desc(ao).height != f.height:
        ao = add_upsample(f, ao, depth, normals, name=name)
    return ao
