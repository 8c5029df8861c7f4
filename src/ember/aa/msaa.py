"""Multisample anti-aliasing in the forward-family paths.

Under :class:`~ember.aa.Msaa` the colour of the scene is multisampled from
the lighting stage to the end of the transparent stage:

- the geometry stage draws a second depth prepass into a multisampled depth
  (:func:`add_msaa_prepass`), beside the single-sampled depth and normals
  every later stage reads (AO, motion vectors, the forward+ tiles, the depth
  output): the graph drops those when nothing reads them;
- the opaque lighting, the sky and the transparent surfaces draw into a
  multisampled HDR target over that depth, so the rasteriser keeps one colour
  per sample while the fragment shader runs once per pixel and triangle;
- the resolve (``msaa.wgsl``, :func:`add_msaa_resolve`) weighs the samples in
  a tone-compressed space and writes the single-sampled HDR colour the post
  chain reads. A user's pass at a scene point (``after="sky"``...) reads a
  plain texture, so the colour is resolved before the first such pass, and
  the stages after it draw single-sampled.

The deferred paths (deferred, tiled, visibility) shade once a pixel from a
G-buffer or IDs and refuse MSAA with a message naming the paths that take it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

from ..errors import InputError
from ..frame.passes import add_fullscreen_pass, fullscreen_pipeline
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from . import MSAA_PATHS

log = logging.getLogger("ember")

__all__ = [
    "MsaaTargets",
    "add_msaa_prepass",
    "add_msaa_resolve",
    "check_msaa",
    "msaa_samples",
    "scene_depth",
    "scene_samples",
    "supported_samples",
]

#: The formats a multisampled frame attaches: the HDR colour and the depth.
_FORMATS = ("rgba16float", "depth32float")


@dataclass
class MsaaTargets:
    """The multisampled scene colour's depth, while the colour in
    ``FrameResources.hdr`` is multisampled (None once it is resolved).

    Attributes
    ----------
    samples
        Samples a pixel.
    depth
        The multisampled ``depth32float`` the colour passes test against.
    """

    samples: int
    depth: Any


def supported_samples(ctx) -> tuple[int, ...]:
    """The sample counts (1, 2, 4, 8) the adapter renders for both of the
    frame's multisampled formats (rgba16float colour, depth32float), found by
    creating a small texture of each; cached on the context. WebGPU
    guarantees 1 and 4; lavapipe offers only those."""
    cached = ctx._caches.get("msaa-samples")
    if cached is not None:
        return cached
    import wgpu

    ok = [1]
    for n in (2, 4, 8):
        try:
            for fmt in _FORMATS:
                t = ctx.device.create_texture(
                    label=f"msaa-probe-{n}",
                    size=(4, 4, 1),
                    format=fmt,
                    usage=wgpu.TextureUsage.RENDER_ATTACHMENT,
                    sample_count=n,
                )
                t.destroy()
        except Exception as exc:  # wgpu raises its validation error here
            log.debug("MSAA x%d not offered: %s", n, str(exc).splitlines()[0])
            continue
        ok.append(n)
    ctx._caches["msaa-samples"] = out = tuple(ok)
    return out


def check_msaa(view, ctx) -> None:
    """Raise an :class:`~ember.errors.InputError` unless the view's MSAA (if
    any) fits its path and the adapter's sample counts."""
    aa = view.aa
    if getattr(aa, "method", None) != "msaa":
        return
    if view.path not in MSAA_PATHS:
        raise InputError(
            f"View.aa: Msaa(samples={aa.samples}) needs a forward-family path "
            f"({', '.join(MSAA_PATHS)}); the {view.path!r} path shades a "
            "G-buffer or visibility IDs once a pixel, where multisampling does "
            "not fit. Use path='clustered' (or forward, forward_plus), or "
            "aa='ssaa2' or 'taa' with this path"
        )
    have = supported_samples(ctx)
    if aa.samples not in have:
        raise InputError(
            f"View.aa: Msaa(samples={aa.samples}): the adapter {ctx.name!r} "
            f"renders {', '.join(str(n) for n in have if n > 1)} samples a pixel "
            "(rgba16float colour and depth32float); choose one of those"
        )


def msaa_samples(view) -> int:
    """Samples a pixel of the view's scene colour: its
    :class:`~ember.aa.Msaa` count in the forward family, else 1."""
    if view is None:
        return 1
    aa = view.aa
    if getattr(aa, "method", None) != "msaa" or view.path not in MSAA_PATHS:
        return 1
    return aa.samples


def scene_depth(f):
    """The depth the scene colour's passes attach: the multisampled one while
    the colour is multisampled, else ``FrameResources.depth``."""
    ms = f.resources.msaa
    return f.resources.depth if ms is None else ms.depth


def scene_samples(f) -> int:
    """Samples a pixel of ``FrameResources.hdr`` as the frame stands."""
    ms = f.resources.msaa
    return 1 if ms is None else ms.samples


def add_msaa_prepass(f, samples: int, pipeline_for, coverage: bool) -> None:
    """The geometry stage's multisampled depth (reversed Z, cleared to the far
    plane 0), drawn with ``pipeline_for(batch)`` (``coverage``: whether it
    writes masked materials' alpha as coverage); sets
    ``FrameResources.msaa``."""
    from ..paths.common import DEPTH_FORMAT, record_geometry_pass

    w, h = f.size

    def setup(b):
        f.read_draw_lists(b)
        desc = TextureDesc(width=w, height=h, format=DEPTH_FORMAT, sample_count=samples)
        return b.write(b.create_texture("depth_msaa", desc))

    def execute(ctx, depth):
        record_geometry_pass(
            f,
            ctx,
            depth,
            [],
            pipeline_for,
            key=("prepass-msaa", samples, coverage),
            color_formats=[],
            samples=samples,
        )

    f.resources.msaa = MsaaTargets(
        samples, f.add_pass("depth_prepass_msaa", setup, execute)
    )


def add_msaa_resolve(f) -> None:
    """Resolve the multisampled ``FrameResources.hdr`` to one colour a pixel
    (``msaa.wgsl``), tone-compressed unless ``Msaa.compress`` is off; a no-op
    once the colour is single-sampled."""
    r = f.resources
    ms = r.msaa
    if ms is None:
        return
    compress = bool(getattr(f.view.aa, "compress", True))
    values = {"SAMPLES": ms.samples, "COMPRESS": "true" if compress else "false"}
    d = f.desc(r.hdr)
    pipe = fullscreen_pipeline(
        f,
        (d.format, ms.samples, compress),
        code=lambda: load_wgsl("ember.aa", "msaa.wgsl", values),
        targets=[d.format],
        label="msaa_resolve",
    )
    hdr = add_fullscreen_pass(
        f,
        "msaa_resolve",
        pipeline=pipe,
        output=TextureDesc(width=d.width, height=d.height, format=d.format),
        bindings={0: r.hdr},
        output_name="hdr_resolved",
    )
    r.msaa = None
    r.hdr = hdr
