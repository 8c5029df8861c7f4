"""Deferred path: a G-buffer of material inputs, then one full-screen lighting
pass that shades every covered pixel with every light.

The G-buffer ("Comprehensible Rendering of 3-D Shapes", Saito and Takahashi,
SIGGRAPH 1990) holds what the forward path's fragment shader reads from the
material, so the resolve can rebuild the same ``Surface`` and shade it with
the same BRDF, shadow and ambient functions. The targets, 20 bytes a pixel with
depth:

======  ===============  ==========================================  ==========  ===
target  format           contents                                    bits        B
======  ===============  ==========================================  ==========  ===
gb0     rgba8unorm-srgb  base colour rgb (sRGB-encoded by the        8/8/8/8     4
                         target), material occlusion a
gb1     rgb10a2unorm     shading normal (octahedral) rg, perceptual  10/10/10/2  4
                         roughness b, coverage flag a (1 if drawn)
gb2     rgba8unorm       metallic r, geometric normal (octahedral)   8/8/8/8     4
                         gb for the shadow offset, a spare (0)
gb3     rg11b10ufloat    emissive radiance rgb (HDR, >= 0)           11/11/10    4
depth   depth32float     reversed Z (1 near, 0 far), written by the  32          4
                         pass: world position and the sky mask
======  ===============  ==========================================  ==========  ===

Why these:

* Base colour is stored sRGB-encoded because 8 bits spread by perceptual
  steps bound the relative error of albedo by 1.5 % above 0.05 and 3 % above
  0.01 (linear), where 8 linear bits give 3.7 % and 18 %.
* Normals are octahedral-mapped ("A Survey of Efficient Representations for
  Independent Unit Vectors", Cigolle et al., JCGT 2014): 20 bits give a
  worst-case error of sqrt(18)/1023 rad (0.24 degrees) over the whole sphere,
  with no wasted codes and a cheap decode. The encoder rounds to the nearest
  code itself, since Vulkan lets a unorm target round either way (lavapipe's
  rgb10a2unorm does, which would double the error). The quantization is
  expected: it shows as tiny differences in the sharpest highlights, well
  inside the 40 dB agreement with forward.
* Roughness gets the remaining 10 bits of gb1 because the GGX lobes of smooth
  surfaces change fastest with it; metallic is nearly binary in practice and
  takes 8.
* The forward path offsets its shadow lookups along the interpolated vertex
  normal, not the normal-mapped one; the 8:8 octahedral geometric normal (0.95
  degree error) reproduces that offset to hundredths of a shadow texel, which
  keeps shadow edges where forward draws them.
* glTF's dielectric specular reflectance is fixed at 0.04, so it needs no
  channel; gb2's alpha is spare (written 0).
* Emissive is HDR, so it is stored as floats: rg11b10ufloat has 6 (5 for
  blue) mantissa bits, a relative error of at most 2^-6 (1.6 %) when rounded
  to nearest, on emissive pixels only.
  Without the device feature ``rg11b10ufloat-renderable`` the target falls
  back to rgba16float and the G-buffer is 24 bytes a pixel
  (:func:`gbuffer_bytes_per_pixel` with the context says which).
* World position is not stored: it is reconstructed from depth with
  ``frame.inv_view_proj`` (``gbuffer_position`` in ``common/gbuffer.wgsl``).

The frame: shadow map -> ``gbuffer`` (opaque and masked batches, depth test
greater, cleared to 0) -> ``deferred_lighting`` (full-screen resolve with every
light, then the sky where depth is 0) -> ``forward_transparent`` (the forward
path's blended pipeline over the resolved image). With ``normals=True`` a small
``gbuffer_normals`` pass decodes the normals AOV from gb1.

``add_gbuffer_pass``, :class:`GBuffer`, :func:`gbuffer_bind_group_layout`,
:func:`gbuffer_bind_group` and the WGSL of ``common/gbuffer.wgsl``
(``gbuffer_decode``, ``gbuffer_geometric_normal`` for ``sun_shadow``,
``gbuffer_covered``) are shared with the tiled deferred path.
"""

from __future__ import annotations

from dataclasses import dataclass

import wgpu

from ...gpu.shaders import load_wgsl
from ...graph import FORMAT_BYTES, TextureDesc, TextureHandle
from ..common import (
    DEPTH_FORMAT,
    HDR_FORMAT,
    NORMAL_FORMAT,
    FramePrep,
    add_shadow_pass,
    add_transparent_pass,
    draw_opaque,
    read_draw_inputs,
    sky_pipeline,
)
from ..forward import forward_pipeline
from ..scene_gpu import VERTEX_BUFFERS, SceneGpu

__all__ = [
    "GBUFFER_LAYOUT",
    "GBuffer",
    "add_deferred_lighting_pass",
    "add_gbuffer_pass",
    "add_normals_from_gbuffer",
    "add_path",
    "gbuffer_bind_group",
    "gbuffer_bind_group_layout",
    "gbuffer_bytes_per_pixel",
    "gbuffer_layout",
]

_PACKAGE = "ember.paths.deferred"

#: The G-buffer as ``(name, format, contents, bytes per pixel)``, targets in
#: order and depth last, on a device that renders to ``rg11b10ufloat``.
GBUFFER_LAYOUT: tuple[tuple[str, str, str, int], ...] = (
    ("gb0", "rgba8unorm-srgb", "base colour rgb (sRGB), occlusion a", 4),
    (
        "gb1",
        "rgb10a2unorm",
        "octahedral shading normal rg (10:10), roughness b (10), coverage a (2)",
        4,
    ),
    (
        "gb2",
        "rgba8unorm",
        "metallic r, octahedral geometric normal gb (8:8), spare a",
        4,
    ),
    ("gb3", "rg11b10ufloat", "emissive radiance rgb (HDR)", 4),
    ("depth", DEPTH_FORMAT, "reversed-Z depth (world position, sky mask)", 4),
)

#: Emissive target where ``rg11b10ufloat`` is not renderable.
_EMISSIVE_FALLBACK = "rgba16float"


def gbuffer_layout(ctx=None) -> tuple[tuple[str, str, str, int], ...]:
    """The G-buffer layout on ``ctx``'s device (:data:`GBUFFER_LAYOUT` without one).

    Parameters
    ----------
    ctx : GpuContext, optional
        Without ``rg11b10ufloat-renderable`` in ``ctx.features`` the emissive
        target gb3 is ``rgba16float``.

    Returns
    -------
    tuple of (name, format, contents, bytes)
        Colour targets in binding order, then depth.
    """
    if ctx is None or "rg11b10ufloat-renderable" in ctx.features:
        return GBUFFER_LAYOUT
    out = []
    for name, fmt, contents, size in GBUFFER_LAYOUT:
        if name == "gb3":
            fmt, size = _EMISSIVE_FALLBACK, FORMAT_BYTES[_EMISSIVE_FALLBACK]
        out.append((name, fmt, contents, size))
    return tuple(out)


def gbuffer_bytes_per_pixel(ctx=None) -> int:
    """Bytes one pixel of the G-buffer takes: the colour targets plus depth.

    Parameters
    ----------
    ctx : GpuContext, optional
        The device whose formats count (20 with ``rg11b10ufloat``, 24 without);
        :data:`GBUFFER_LAYOUT` without one.
    """
    return sum(size for *_, size in gbuffer_layout(ctx))


def _color_formats(ctx) -> list[str]:
    return [fmt for name, fmt, _, _ in gbuffer_layout(ctx) if name != "depth"]


@dataclass
class GBuffer:
    """The G-buffer pass's outputs.

    Attributes
    ----------
    targets
        Handles of gb0..gb3, in layout order.
    depth
        Handle of the reversed-Z depth (``depth32float``).
    formats
        Formats of ``targets``, in the same order.
    """

    targets: list[TextureHandle]
    depth: TextureHandle
    formats: list[str]

    def sample(self, b) -> None:
        """Declare, in a pass's setup, that it samples every target and depth."""
        for t in self.targets:
            b.sample(t)
        b.sample(self.depth)


def gbuffer_pipeline(rc, *, alpha_mask: bool, double_sided: bool):
    """The mesh pipeline that writes the G-buffer (depth test greater, writes)."""
    formats = _color_formats(rc.ctx)
    key = ("gbuffer", alpha_mask, double_sided, tuple(formats))

    def build():
        code = load_wgsl(_PACKAGE, "gbuffer_pass.wgsl", {"ALPHA_MASK": alpha_mask})
        mod = rc.cache.module(code, "gbuffer")
        return rc.ctx.device.create_render_pipeline(
            label="gbuffer",
            layout=rc.layouts.mesh_basic,
            vertex={"module": mod, "entry_point": "vs_main", "buffers": VERTEX_BUFFERS},
            primitive={
                "topology": "triangle-list",
                "front_face": "ccw",
                "cull_mode": "none" if double_sided else "back",
            },
            depth_stencil={
                "format": DEPTH_FORMAT,
                "depth_write_enabled": True,
                "depth_compare": "greater",
            },
            fragment={
                "module": mod,
                "entry_point": "fs_gbuffer",
                "targets": [{"format": f} for f in formats],
            },
        )

    return rc.cache.get(key, build)


def add_gbuffer_pass(fg, rc, sg: SceneGpu, prep: FramePrep) -> GBuffer:
    """Draw the opaque and masked batches into a new G-buffer.

    Parameters
    ----------
    fg : FrameGraph
    rc : Renderer
    sg : SceneGpu
    prep : FramePrep

    Returns
    -------
    GBuffer
        The targets (cleared to 0 where nothing was drawn, so gb1's coverage
        flag is 0 there) and the depth (cleared to 0, the reversed-Z far plane).
    """
    w, h = prep.width, prep.height
    layout = gbuffer_layout(rc.ctx)
    formats = [fmt for name, fmt, _, _ in layout if name != "depth"]
    names = [name for name, *_ in layout if name != "depth"]

    def setup(b):
        read_draw_inputs(b, prep)
        targets = [
            b.write(b.create_texture(n, TextureDesc(width=w, height=h, format=f)))
            for n, f in zip(names, formats, strict=True)
        ]
        depth = b.write(
            b.create_texture(
                "depth", TextureDesc(width=w, height=h, format=DEPTH_FORMAT)
            )
        )
        return GBuffer(targets, depth, formats)

    def execute(ctx, gb):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(t),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0.0, 0.0, 0.0, 0.0),
                }
                for t in gb.targets
            ],
            depth_stencil_attachment={
                "view": ctx.view(gb.depth),
                "depth_clear_value": 0.0,
                "depth_load_op": "clear",
                "depth_store_op": "store",
            },
        )
        draw_opaque(
            rp,
            rc,
            sg,
            prep,
            segment=0,
            bind0=rc.frame_bind_group(sg),
            pipeline_for=lambda bt: gbuffer_pipeline(
                rc, alpha_mask=bt.alpha_mask, double_sided=bt.double_sided
            ),
            key=("gbuffer", *formats),
            color_formats=formats,
            depth_format=DEPTH_FORMAT,
        )
        rp.end()

    return fg.add_pass("gbuffer", setup, execute)


def gbuffer_bind_group_layout(rc):
    """Bind group layout of the G-buffer as the resolves read it: gb0..gb3 at
    bindings 0-3 (unfilterable float) and depth at 4, fragment and compute."""

    def build():
        vis = wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE
        entries = [
            {
                "binding": i,
                "visibility": vis,
                "texture": {"sample_type": "unfilterable-float"},
            }
            for i in range(4)
        ]
        entries.append(
            {"binding": 4, "visibility": vis, "texture": {"sample_type": "depth"}}
        )
        return rc.ctx.device.create_bind_group_layout(label="gbuffer", entries=entries)

    return rc.cache.get(("gbuffer-layout",), build)


def gbuffer_bind_group(rc, ctx, gbuffer: GBuffer):
    """The G-buffer's bind group (:func:`gbuffer_bind_group_layout`) inside a
    pass's execute; the pass must have declared the reads (:meth:`GBuffer.sample`)."""
    views = [ctx.view(t) for t in gbuffer.targets] + [ctx.view(gbuffer.depth)]
    return rc.bind_group_cached(
        ("gbuffer", *views),
        lambda: rc.ctx.device.create_bind_group(
            label="gbuffer",
            layout=gbuffer_bind_group_layout(rc),
            entries=[{"binding": i, "resource": v} for i, v in enumerate(views)],
        ),
    )


def _fullscreen_pipeline(rc, *, shader: str, entry: str, bind0, depth_compare):
    """A full-screen-triangle pipeline over the G-buffer (group 1) writing one
    HDR-format target, optionally depth-tested against the G-buffer depth."""

    def build():
        mod = rc.cache.module(load_wgsl(_PACKAGE, shader), shader)
        layout = rc.ctx.device.create_pipeline_layout(
            label=entry,
            bind_group_layouts=[bind0, gbuffer_bind_group_layout(rc)],
        )
        depth = None
        if depth_compare is not None:
            depth = {
                "format": DEPTH_FORMAT,
                "depth_write_enabled": False,
                "depth_compare": depth_compare,
            }
        return rc.ctx.device.create_render_pipeline(
            label=entry,
            layout=layout,
            vertex={"module": mod, "entry_point": "vs_fullscreen", "buffers": []},
            primitive={"topology": "triangle-list"},
            depth_stencil=depth,
            fragment={
                "module": mod,
                "entry_point": entry,
                "targets": [{"format": HDR_FORMAT}],
            },
        )

    return rc.cache.get(("deferred", shader, entry), build)


def add_deferred_lighting_pass(
    fg, rc, sg: SceneGpu, prep: FramePrep, gbuffer: GBuffer, shadow
) -> TextureHandle:
    """Shade the G-buffer with the sun, every light, ambient and emissive, and
    draw the sky where nothing was drawn; returns the new HDR colour.

    The G-buffer depth is also the pass's read-only depth attachment: the
    resolve's triangle lies on the far plane and passes only where a surface
    is in front of it, the sky only where none is (``sky_pipeline``, depth
    equal).
    """
    w, h = prep.width, prep.height

    def setup(b):
        hdr = b.write(
            b.create_texture(
                "hdr_color", TextureDesc(width=w, height=h, format=HDR_FORMAT)
            )
        )
        gbuffer.sample(b)
        b.read(gbuffer.depth, "attachment")
        if shadow is not None:
            b.sample(shadow)
        return hdr

    def execute(ctx, hdr):
        lit = rc.lit_bind_group(sg, ctx.view(shadow) if shadow is not None else None)
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(hdr),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0, 0, 0, 1),
                }
            ],
            depth_stencil_attachment={
                "view": ctx.view(gbuffer.depth),
                "depth_read_only": True,
            },
        )
        rp.set_bind_group(0, lit)
        rp.set_bind_group(1, gbuffer_bind_group(rc, ctx, gbuffer))
        rp.set_pipeline(
            _fullscreen_pipeline(
                rc,
                shader="resolve.wgsl",
                entry="fs_resolve",
                bind0=rc.layouts.frame_lit,
                depth_compare="less",
            )
        )
        rp.draw(3)
        rp.set_pipeline(sky_pipeline(rc))
        rp.draw(3)
        rp.end()

    return fg.add_pass("deferred_lighting", setup, execute)


def add_normals_from_gbuffer(fg, rc, gbuffer: GBuffer, prep: FramePrep):
    """Decode the normals AOV from the G-buffer.

    Returns
    -------
    TextureHandle
        ``rgba16float``: world-space shading normal xyz and perceptual roughness
        w, zero where no surface was drawn, like the forward prepass's normals.
    """
    w, h = prep.width, prep.height

    def setup(b):
        out = b.write(
            b.create_texture(
                "normals", TextureDesc(width=w, height=h, format=NORMAL_FORMAT)
            )
        )
        gbuffer.sample(b)
        return out

    def execute(ctx, out):
        rp = ctx.begin_render_pass(
            color_attachments=[
                {"view": ctx.view(out), "load_op": "clear", "store_op": "store"}
            ],
        )
        rp.set_bind_group(0, _empty_bind_group(rc))
        rp.set_bind_group(1, gbuffer_bind_group(rc, ctx, gbuffer))
        rp.set_pipeline(
            _fullscreen_pipeline(
                rc,
                shader="normals.wgsl",
                entry="fs_normals",
                bind0=_empty_layout(rc),
                depth_compare=None,
            )
        )
        rp.draw(3)
        rp.end()

    return fg.add_pass("gbuffer_normals", setup, execute)


def _empty_layout(rc):
    return rc.cache.get(
        ("empty-layout",),
        lambda: rc.ctx.device.create_bind_group_layout(label="empty", entries=[]),
    )


def _empty_bind_group(rc):
    return rc.bind_group_cached(
        ("empty",),
        lambda: rc.ctx.device.create_bind_group(
            label="empty", layout=_empty_layout(rc), entries=[]
        ),
    )


def add_path(fg, rc, sg: SceneGpu, prep: FramePrep, settings, *, normals: bool):
    """Add the deferred path's passes; returns ``(hdr, depth, normals)`` handles."""
    shadow = add_shadow_pass(fg, rc, sg, prep, settings)
    gbuffer = add_gbuffer_pass(fg, rc, sg, prep)
    nrm = None
    if normals:
        nrm = add_normals_from_gbuffer(fg, rc, gbuffer, prep)
        if rc.normal_tap is not None:
            rc.normal_tap(fg, nrm)
    hdr = add_deferred_lighting_pass(fg, rc, sg, prep, gbuffer, shadow)
    hdr = add_transparent_pass(
        fg,
        rc,
        sg,
        prep,
        hdr,
        gbuffer.depth,
        shadow,
        pipeline_for=lambda bt: forward_pipeline(
            rc, alpha_mask=False, double_sided=bt.double_sided, blend=True
        ),
    )
    return hdr, gbuffer.depth, nrm
