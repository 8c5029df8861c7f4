"""SMAA 1x and T2x on the display image (the ``fxaa`` point, after the display
transform), after "SMAA: Enhanced Subpixel Morphological Antialiasing"
(Jimenez, Echevarria, Sousa & Gutierrez, Eurographics 2012) and the
morphological antialiasing it extends (Reshetov, "Morphological
Antialiasing", HPG 2009; Jimenez et al., "Practical Morphological
Antialiasing", GPU Pro 2, 2011).

Three full-screen passes:

1. ``smaa_edges`` (``smaa_edges.wgsl``): luma edges to the left and the top
   of each pixel, where the luma step passes the threshold and is at least
   half the largest step around it (local contrast adaptation).
2. ``smaa_weights`` (``smaa_weights.wgsl``): for each edge, the distances to
   its two ends along the edge, the crossing edges at each end (which way the
   silhouette steps), and from them, through the area texture, the fraction
   of the pixel on each side that the reconstructed silhouette line gives the
   other side's colour; at the corners of shapes (a crossing edge that goes
   on) it keeps only part of that (SMAA's corner rounding). (SMAA's diagonal
   patterns are not implemented: a 45-degree staircase is blended as a row
   of one-pixel Z steps.)
3. ``smaa_blend`` (``smaa_blend.wgsl``): each pixel mixes with the
   neighbours across its edges by those fractions, along the edges' dominant
   direction, in linear light.

The area texture is computed here (:func:`area_texture`): for every pair of
end patterns and distances, the exact area between the reconstructed line
and the edge over the pixel. The end search reads the edges a pixel at a
time (``textureLoad``), so SMAA's search texture, which decodes two
bilinearly fetched edges a step, has no use here.

SMAA T2x (``Smaa(temporal=True)``) jitters the projection between two
sub-pixel positions, a quarter pixel either way along the diagonal, runs SMAA
1x on each frame, and averages it with the previous frame's result
reprojected by the motion vectors and clamped to this frame's 3x3
neighbourhood (``smaa_temporal.wgsl``), less where the surface moves.
"""

from __future__ import annotations

import numpy as np

from ..frame.passes import add_fullscreen_pass, fullscreen_pipeline
from ..gpu.layout import Struct
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from . import SMAA_PRESETS

__all__ = ["AREA_OFFSETS", "T2X_JITTER", "add_smaa", "area_texture", "orthogonal_area"]

SMAA_PARAMS = Struct(
    "SmaaParams", [("smaa", "vec4f")], wgsl=("ember.aa", "smaa_edges.wgsl")
)
SMAA_WEIGHTS_PARAMS = Struct(
    "SmaaWeightsParams", [("offsets", "vec4u")], wgsl=("ember.aa", "smaa_weights.wgsl")
)
SMAA_TEMPORAL_PARAMS = Struct(
    "SmaaTemporalParams", [("t2x", "vec4f")], wgsl=("ember.aa", "smaa_temporal.wgsl")
)

#: SMAA T2x's two sub-pixel positions, in pixels (x right, y down).
T2X_JITTER = ((0.25, -0.25), (-0.25, 0.25))

#: The end patterns of an edge: no crossing edge, one on the pixel's own
#: side (the silhouette steps into its row or column), one on the
#: neighbour's side. Both sides (a junction) counts as none.
_NONE, _OWN, _OTHER = 0, 1, 2


def _signed_area(xa, ya, xb, yb, u, v) -> tuple[float, float]:
    """The integrals of max(y, 0) and max(-y, 0) over x in [u, v] of the line
    from (xa, ya) to (xb, yb), restricted to [xa, xb]."""
    lo, hi = max(u, xa), min(v, xb)
    if hi <= lo:
        return 0.0, 0.0

    def y(x):
        return ya + (yb - ya) * (x - xa) / (xb - xa)

    y0, y1 = y(lo), y(hi)
    if y0 * y1 >= 0.0:  # one sign over the span: a trapezoid
        a = 0.5 * (y0 + y1) * (hi - lo)
        return (a, 0.0) if a >= 0.0 else (0.0, -a)
    x0 = lo + (hi - lo) * y0 / (y0 - y1)  # the root: two triangles
    a0 = 0.5 * y0 * (x0 - lo)
    a1 = 0.5 * y1 * (hi - x0)
    pos = (a0 if a0 > 0 else 0.0) + (a1 if a1 > 0 else 0.0)
    neg = -(a0 if a0 < 0 else 0.0) - (a1 if a1 < 0 else 0.0)
    return pos, neg


def orthogonal_area(
    near: int, far: int, e_near: int, e_far: int, offset: float = 0.0
) -> tuple[float, float]:
    """The areas for the pixel ``near`` pixels from an edge's start end and
    ``far`` from its other end, whose ends have crossing patterns ``e_near``
    and ``e_far`` (0 none, 1 on the pixel's side, 2 on the neighbour's side).

    The edge runs along x from 0 to d = near + far + 1 between the pixel's
    row (y > 0) and its neighbour's (y < 0); the pixel spans [near, near + 1].
    A crossing edge at an end puts the silhouette half a pixel into that
    side there. Opposite crossings at the two ends (a Z, a step of a long
    slanted line) join by one line over the whole edge; otherwise (an L, or
    a U) each crossing end's line runs to the edge's middle. ``offset`` moves
    the crossing ends across the edge (into the pixel's side when positive):
    where the frame sampled each pixel that far off its centre across the
    edge (SMAA T2x's jittered frames), the steps it saw are that far off
    too; an edge without crossings stays unfiltered, as the reference's
    subsample areas leave it. Returns
    ``(own, other)``: the area of the pixel that the line gives the
    neighbour's colour, and the area of the neighbour's pixel that it gives
    this pixel's colour (each at most 1/2)."""
    d = near + far + 1.0
    side = {_NONE: 0.0, _OWN: 0.5, _OTHER: -0.5}
    ya, yb = side[e_near], side[e_far]
    u, v = float(near), near + 1.0
    if ya * yb < 0.0:  # Z: one line end to end
        return _signed_area(0.0, ya + offset, d, yb + offset, u, v)
    ya, yb = (ya + offset if ya else 0.0), (yb + offset if yb else 0.0)
    own = other = 0.0
    if ya != 0.0:
        p, n = _signed_area(0.0, ya, 0.5 * d, 0.0, u, v)
        own, other = own + p, other + n
    if yb != 0.0:
        p, n = _signed_area(0.5 * d, 0.0, d, yb, u, v)
        own, other = own + p, other + n
    return own, other


#: The area texture's sample offsets across the edge, one block each: SMAA
#: 1x's pixel centres, and T2x's quarter pixel either way.
AREA_OFFSETS = (0.0, 0.25, -0.25)


def area_texture(max_distance: int) -> np.ndarray:
    """The area lookup: ``(3 * 3 D, 3 D, 2)`` float32 for distances 0..D-1
    (D = ``max_distance``): for each offset ``k`` of :data:`AREA_OFFSETS`,
    texel ``(e_far * D + far, 3 D k + e_near * D + near)`` (x, y) holds
    :func:`orthogonal_area`."""
    n = int(max_distance)
    out = np.zeros((len(AREA_OFFSETS) * 3 * n, 3 * n, 2), np.float32)
    for k, off in enumerate(AREA_OFFSETS):
        for en in range(3):
            for ef in range(3):
                for near in range(n):
                    for far in range(n):
                        out[3 * n * k + en * n + near, ef * n + far] = orthogonal_area(
                            near, far, en, ef, off
                        )
    return out


def _area_view(f, max_distance: int):
    """The area texture of ``max_distance``, uploaded once per device."""
    caches = f.gpu._caches
    key = ("smaa-area", max_distance)
    view = caches.get(key)
    if view is not None:
        return view
    from ..gpu.resources import upload_texture

    data = area_texture(max_distance).astype(np.float16)
    tex = upload_texture(f.device, data, "rg16float", "smaa-area")
    caches[key] = view = tex.create_view()
    return view


def add_smaa(f, settings, color):
    """SMAA (:class:`~ember.aa.Smaa`) on the display image ``color``; returns
    the anti-aliased image (same size and format)."""
    d = f.desc(color)
    threshold, distance = SMAA_PRESETS[settings.quality]
    if settings.threshold is not None:
        threshold = settings.threshold
    params = SMAA_PARAMS.pack(smaa=(threshold, settings.contrast_adaptation, 0, 0))
    size = dict(width=d.width, height=d.height)
    edges_pipe = fullscreen_pipeline(
        f,
        (),
        code=lambda: load_wgsl("ember.aa", "smaa_edges.wgsl"),
        targets=["rg8unorm"],
        label="smaa_edges",
    )
    edges = add_fullscreen_pass(
        f,
        "smaa_edges",
        pipeline=edges_pipe,
        output=TextureDesc(format="rg8unorm", **size),
        bindings={0: color, 1: params},
    )
    values = {
        "MAX_DISTANCE": distance,
        "CORNER_ROUNDING": f"{settings.corner_rounding:.4f}",
    }
    weights_pipe = fullscreen_pipeline(
        f,
        (distance, settings.corner_rounding),
        code=lambda: load_wgsl("ember.aa", "smaa_weights.wgsl", values),
        targets=["rgba8unorm"],
        label="smaa_weights",
    )
    # T2x's frames sample each pixel off its centre by minus the jitter:
    # the area blocks for that offset across horizontal (y) and vertical (x)
    # edges.
    sx = sy = 0.0
    if settings.temporal:
        dx, dy = T2X_JITTER[f.frame_index % 2]
        sx, sy = -dx, -dy
    offsets = SMAA_WEIGHTS_PARAMS.pack(
        offsets=(AREA_OFFSETS.index(sy), AREA_OFFSETS.index(sx), 0, 0)
    )
    weights = add_fullscreen_pass(
        f,
        "smaa_weights",
        pipeline=weights_pipe,
        output=TextureDesc(format="rgba8unorm", **size),
        bindings={0: edges, 1: _area_view(f, distance), 2: offsets},
    )
    # sRGB-encoded display images are mixed in linear light; float ones as
    # they are (they are linear already).
    srgb = {"SRGB": "true" if "unorm" in d.format else "false"}
    blend_pipe = fullscreen_pipeline(
        f,
        (d.format,),
        code=lambda: load_wgsl("ember.aa", "smaa_blend.wgsl", srgb),
        targets=[d.format],
        label="smaa_blend",
    )
    desc = TextureDesc(format=d.format, **size)
    if settings.temporal:
        # T2x keeps each frame's SMAA 1x image for the next frame: it is
        # drawn straight into this frame's history texture.
        parity = f.frame_index % 2
        previous, read = f.history.import_texture(f.graph, f"smaa-{1 - parity}", desc)
        target, written = f.history.import_texture(f.graph, f"smaa-{parity}", desc)
    out = add_fullscreen_pass(
        f,
        "smaa_blend",
        pipeline=blend_pipe,
        output=target if settings.temporal else desc,
        bindings={0: color, 1: weights},
    )
    if not settings.temporal:
        return out

    def mark():
        written.valid = True

    f.after_frame(mark)
    return _add_temporal(f, settings, out, previous, read.valid)


def _add_temporal(f, settings, current, previous, valid: bool):
    """T2x's resolve: this frame's SMAA 1x image averaged with the previous
    frame's, reprojected by the motion vectors and clamped to this frame's
    neighbourhood (``smaa_temporal.wgsl``)."""
    d = f.desc(current)
    params = SMAA_TEMPORAL_PARAMS.pack(
        t2x=(float(valid), settings.motion_falloff, 0.0, 0.0)
    )
    pipe = fullscreen_pipeline(
        f,
        (d.format,),
        code=lambda: load_wgsl("ember.aa", "smaa_temporal.wgsl"),
        targets=[d.format],
        label="smaa_temporal",
    )
    return add_fullscreen_pass(
        f,
        "smaa_temporal",
        pipeline=pipe,
        output=TextureDesc(width=d.width, height=d.height, format=d.format),
        bindings={
            0: current,
            1: previous,
            2: f.resources.motion,
            3: f.sampler("linear"),
            4: params,
        },
    )
