"""Deferred path: a G-buffer of material inputs, then one full-screen lighting
pass that shades every covered pixel with every light.

The G-buffer ("Comprehensible Rendering of 3-D Shapes", Saito and Takahashi,
SIGGRAPH 1990) holds what the forward path's fragment shader reads from the
material, so the resolve can rebuild the same ``Surface`` and shade it with
the same BRDF, shadow and ambient functions. The targets, 28 bytes a pixel with
depth:

======  ===============  ==========================================  ==========  ===
target  format           contents                                    bits        B
======  ===============  ==========================================  ==========  ===
gb0     rgba8unorm-srgb  base colour rgb (sRGB-encoded by the        8/8/8/8     4
                         target), material occlusion a
gb1     rg32uint         x: shading normal (octahedral), perceptual  10/10/10/2  8
                         roughness, coverage flag (1 if drawn);      10/10/10/2
                         y: clearcoat normal (octahedral) and
                         roughness, 2 spare bits
gb2     rg32uint         x: metallic, geometric normal (octahedral)  8/8/8/8     8
                         for the shadow offset, clearcoat strength;  8/8/8/8
                         y: sqrt of the dielectric F0 rgb (ior and
                         specular colour), dielectric F90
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
* A dielectric's reflectance at normal incidence F0 follows from its index of
  refraction (``KHR_materials_ior``; 0.04 at the default 1.5), tinted by
  ``KHR_materials_specular``'s colour, so it is RGB. gb2's second word holds
  its square root in three 8-bit codes: 0.2 is a code of its own (51/255), so
  default materials shade exactly as forward, and other values are within 2 %
  where F0 is 0.04 or more. Its fourth code is the dielectric's F90 (the
  specular strength; 1 by default, exact).
* ``KHR_materials_clearcoat``'s coat has its own normal and roughness, which
  gb1's second word stores as its first does the base's (0.24 degrees, 10
  bits), and its strength is 8 bits of gb2's first word.
* gb1 and gb2 are two 32-bit words each, packed in the shader
  (``common/gbuffer.wgsl``): WebGPU's default maxColorAttachmentBytesPerSample
  is 32 and it charges 8 of them for each of rgba8unorm, rgb10a2unorm,
  rg11b10ufloat and rgba16float, so the four 4-byte targets of the plain
  layout already used all 32; rg32uint is charged 8 as well and holds twice
  their bits, which is where the extensions' eight values fit. The words are
  rounded to the nearest code in the shader (10-bit by hand, 8-bit by
  ``pack4x8unorm``), as the unorm targets were.
* Emissive is HDR, so it is stored as floats: rg11b10ufloat has 6 (5 for
  blue) mantissa bits, a relative error of at most 2^-6 (1.6 %) when rounded
  to nearest, on emissive pixels only.
  Without the device feature ``rg11b10ufloat-renderable`` the target falls
  back to rgba16float and the G-buffer is 32 bytes a pixel
  (:func:`gbuffer_bytes_per_pixel` with the context says which).
* World position is not stored: it is reconstructed from depth with
  ``frame.inv_view_proj`` (``gbuffer_position`` in ``common/gbuffer.wgsl``).

The path's stages: geometry is ``gbuffer`` (opaque and masked batches, depth
test greater, cleared to 0) and ``gbuffer_normals`` (the normals resource
decoded from gb1, culled unless something reads it); lighting is
``deferred_lighting`` (a full-screen resolve with every light). The sky and the
transparent surfaces are the frame's shared stages.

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
from ...frame.passes import add_fullscreen_pass, fullscreen_pipeline
from .. import RenderPath
from ..common import (
    DEPTH_FORMAT,
    HDR_FORMAT,
    NORMAL_FORMAT,
    depth_test,
    record_geometry_pass,
    mesh_pipeline,
    scene_has_clearcoat,
    shading_key,
    shading_variant,
)

__all__ = [
    "GBUFFER_LAYOUT",
    "PATH",
    "GBuffer",
    "add_deferred_lighting_pass",
    "add_gbuffer_pass",
    "add_normals_from_gbuffer",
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
        "rg32uint",
        "x: octahedral shading normal (10:10), roughness (10), coverage (2); "
        "y: octahedral clearcoat normal (10:10), clearcoat roughness (10)",
        8,
    ),
    (
        "gb2",
        "rg32uint",
        "x: unorm8 metallic, octahedral geometric normal (8:8), clearcoat; "
        "y: unorm8 sqrt dielectric F0 rgb, dielectric F90",
        8,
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
        The device whose formats count (28 with ``rg11b10ufloat``, 32 without);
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


def gbuffer_pipeline(f, *, alpha_mask: bool, double_sided: bool, clearcoat: bool):
    """The mesh pipeline that writes the G-buffer (depth test greater, writes);
    ``clearcoat`` samples the material's coat (otherwise its strength is 0)."""
    formats = _color_formats(f.gpu)
    key = ("gbuffer", alpha_mask, double_sided, clearcoat, tuple(formats))

    def build():
        code = load_wgsl(
            _PACKAGE,
            "gbuffer_pass.wgsl",
            {"ALPHA_MASK": alpha_mask, "CLEARCOAT": clearcoat},
        )
        return mesh_pipeline(
            f,
            label="gbuffer",
            module=f.cache.module(code, "gbuffer"),
            layout=f.layouts.mesh_basic,
            fragment="fs_gbuffer",
            targets=formats,
            double_sided=double_sided,
            depth=depth_test("greater", write=True),
        )

    return f.cache.get(key, build)


def add_gbuffer_pass(f) -> GBuffer:
    """Draw the opaque and masked batches into a new G-buffer.

    Sets ``f.resources.gbuffer`` and ``f.resources.depth``: the targets are
    cleared to 0 where nothing was drawn (so gb1's coverage flag is 0 there),
    the depth to 0 (the reversed-Z far plane).
    """
    w, h = f.size
    layout = gbuffer_layout(f.gpu)
    formats = [fmt for name, fmt, _, _ in layout if name != "depth"]
    names = [name for name, *_ in layout if name != "depth"]

    def setup(b):
        f.read_draw_lists(b)
        targets = [
            b.write(b.create_texture(n, TextureDesc(width=w, height=h, format=fm)))
            for n, fm in zip(names, formats, strict=True)
        ]
        depth = b.write(
            b.create_texture(
                "depth", TextureDesc(width=w, height=h, format=DEPTH_FORMAT)
            )
        )
        return GBuffer(targets, depth, formats)

    def execute(ctx, gb):
        record_geometry_pass(
            f,
            ctx,
            gb.depth,
            [
                {
                    "view": ctx.view(t),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0.0, 0.0, 0.0, 0.0),
                }
                for t in gb.targets
            ],
            lambda bt: gbuffer_pipeline(
                f,
                alpha_mask=bt.alpha_mask,
                double_sided=bt.double_sided,
                clearcoat=bt.clearcoat,
            ),
            key=("gbuffer", *formats),
            color_formats=formats,
        )

    gb = f.add_pass("gbuffer", setup, execute)
    f.resources.gbuffer = gb
    f.resources.depth = gb.depth
    return gb


def gbuffer_bind_group_layout(f):
    """Bind group layout of the G-buffer as the resolves read it: gb0..gb3 at
    bindings 0-3 (unfilterable float, the packed rg32uint ones uint) and depth
    at 4, fragment and compute."""
    n = len(GBUFFER_LAYOUT) - 1

    def build():
        vis = wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE
        entries = [
            {
                "binding": i,
                "visibility": vis,
                "texture": {
                    "sample_type": "uint"
                    if GBUFFER_LAYOUT[i][1].endswith("uint")
                    else "unfilterable-float"
                },
            }
            for i in range(n)
        ]
        entries.append(
            {"binding": n, "visibility": vis, "texture": {"sample_type": "depth"}}
        )
        return f.device.create_bind_group_layout(label="gbuffer", entries=entries)

    return f.cache.get(("gbuffer-layout",), build)


def gbuffer_bind_group(f, ctx, gbuffer: GBuffer):
    """The G-buffer's bind group (:func:`gbuffer_bind_group_layout`) inside a
    pass's execute; the pass must have declared the reads (:meth:`GBuffer.sample`)."""
    views = [ctx.view(t) for t in gbuffer.targets] + [ctx.view(gbuffer.depth)]
    return f.bind_group(
        ("gbuffer", *views),
        lambda: f.device.create_bind_group(
            label="gbuffer",
            layout=gbuffer_bind_group_layout(f),
            entries=[{"binding": i, "resource": v} for i, v in enumerate(views)],
        ),
    )


def add_deferred_lighting_pass(f) -> None:
    """Shade the G-buffer (``f.resources.gbuffer``) into a new HDR colour with
    the sun, every light, ambient and emissive.

    The G-buffer depth is also the pass's read-only depth attachment: the
    resolve's triangle lies on the far plane and passes only where a surface
    is in front of it, so sky pixels cost nothing here.
    """
    gb = f.resources.gbuffer

    coated = scene_has_clearcoat(f.scene)

    def pipeline():
        return fullscreen_pipeline(
            f,
            (*shading_key(f.view), coated),
            code=lambda: load_wgsl(
                _PACKAGE, "resolve.wgsl", shading_variant(f.view, clearcoat=coated)
            ),
            label="deferred-resolve",
            entry="fs_resolve",
            targets=[HDR_FORMAT],
            layout=[f.layouts.frame_lit, gbuffer_bind_group_layout(f)],
            depth=depth_test("less"),
        )

    r = f.resources
    local = r.local_shadows
    lighting_reads = [
        h
        for h in (
            r.ao,
            r.shadow_map and r.shadow_map.texture,
            local and local.texture,
        )
        if h
    ]
    r.hdr = add_fullscreen_pass(
        f,
        "deferred_lighting",
        pipeline=pipeline,
        output=TextureDesc(width=f.width, height=f.height, format=HDR_FORMAT),
        output_name="hdr_color",
        groups={
            0: f.lit_bind_group,
            1: lambda ctx: gbuffer_bind_group(f, ctx, gb),
        },
        reads=[*gb.targets, gb.depth, *lighting_reads],
        depth=gb.depth,
        clear=(0.0, 0.0, 0.0, 1.0),
    )


def add_normals_from_gbuffer(f) -> None:
    """Decode the normals resource from the G-buffer: ``rgba16float`` world
    shading normal xyz and perceptual roughness w, zero where no surface was
    drawn, like the forward prepass's normals. Culled unless read."""
    gb = f.resources.gbuffer

    def pipeline():
        return fullscreen_pipeline(
            f,
            (),
            code=lambda: load_wgsl(_PACKAGE, "normals.wgsl"),
            label="gbuffer-normals",
            entry="fs_normals",
            targets=[NORMAL_FORMAT],
            layout=[_empty_layout(f), gbuffer_bind_group_layout(f)],
        )

    f.resources.normals = add_fullscreen_pass(
        f,
        "gbuffer_normals",
        pipeline=pipeline,
        output=TextureDesc(width=f.width, height=f.height, format=NORMAL_FORMAT),
        output_name="normals",
        groups={
            0: lambda ctx: _empty_bind_group(f),
            1: lambda ctx: gbuffer_bind_group(f, ctx, gb),
        },
        reads=[*gb.targets, gb.depth],
    )


def _empty_layout(f):
    return f.cache.get(
        ("empty-layout",),
        lambda: f.device.create_bind_group_layout(label="empty", entries=[]),
    )


def _empty_bind_group(f):
    return f.bind_group(
        ("empty",),
        lambda: f.device.create_bind_group(
            label="empty", layout=_empty_layout(f), entries=[]
        ),
    )


def add_geometry(f) -> None:
    """The G-buffer, and the normals decoded from it (when read)."""
    add_gbuffer_pass(f)
    add_normals_from_gbuffer(f)


PATH = RenderPath("deferred", add_geometry, add_deferred_lighting_pass)
