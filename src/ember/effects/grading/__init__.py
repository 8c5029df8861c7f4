"""Colour grading with 3D LUTs: settings, the GPU pass and the LUT library.

``add_grading(fg, rc, image, lut, settings)`` adds a full-screen pass that
applies a :class:`Lut3D` to an HDR (``"acescct"``) or display-referred
(``"display"``) image. LUTs come from files (``.cube``, ``.3dl``, strip PNGs),
from a :class:`Grade` baked with :func:`bake`, or from a reference photo with
:func:`lut_match`.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np
import wgpu

from ...errors import InputError
from ...gpu.shaders import load_wgsl
from ...graph import TextureDesc
from .lut import (
    Lut3D,
    format_cube,
    identity_table,
    lut_from_strip,
    parse_3dl,
    parse_cube,
    read_3dl,
    read_cube,
    read_lut,
    strip_image,
    write_3dl,
    write_neutral_strip,
    write_strip,
)
from .ops import REC709_TO_AP1, Grade, bake, lut_match

__all__ = [
    "Grade",
    "Grading",
    "Lut3D",
    "add_grading",
    "bake",
    "format_cube",
    "identity_table",
    "lut_from_strip",
    "lut_match",
    "parse_3dl",
    "parse_cube",
    "read_3dl",
    "read_cube",
    "read_lut",
    "strip_image",
    "write_3dl",
    "write_neutral_strip",
    "write_strip",
]

_SPACES = ("acescct", "display")
_INTERPOLATIONS = ("trilinear", "tetrahedral")
_OUTPUT_FORMATS = ("rgba16float", "rgba32float")


@dataclass(frozen=True, kw_only=True)
class Grading:
    """How a LUT is applied on the GPU.

    Raises :class:`~ember.errors.InputError` naming the field for bad values.
    """

    space: str = "acescct"
    """Domain the LUT expects: ``"acescct"`` (default; the input is linear
    Rec.709, converted to AP1 and encoded as ACEScct for the lookup, then
    converted back; for grading HDR before tone mapping) or ``"display"``
    (values used as they are; after tone mapping, in [0, 1])."""
    interpolation: str = "tetrahedral"
    """``"tetrahedral"`` (default) or ``"trilinear"``."""
    hardware_filtering: bool = False
    """Trilinear through the texture sampler instead of eight float32 taps
    (needs ``interpolation="trilinear"``). Cheaper; GPUs may filter with
    reduced weight precision. Default False."""
    strength: float = 1.0
    """Blend from the ungraded (0) to the graded image (1), 0..1; default 1."""

    def __post_init__(self) -> None:
        if self.space not in _SPACES:
            raise InputError(f"Grading.space {self.space!r}: use one of {_SPACES}")
        if self.interpolation not in _INTERPOLATIONS:
            raise InputError(
                f"Grading.interpolation {self.interpolation!r}: use one of "
                f"{_INTERPOLATIONS}"
            )
        if not isinstance(self.hardware_filtering, bool):
            raise InputError("Grading.hardware_filtering must be True or False")
        if self.hardware_filtering and self.interpolation != "trilinear":
            raise InputError(
                "Grading.hardware_filtering needs interpolation='trilinear'"
            )
        s = self.strength
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not 0 <= s <= 1:
            raise InputError(f"Grading.strength = {s!r} is outside [0, 1]")


# GPU copies of LUTs, per LUT (weakly: a dropped LUT frees its textures) and per
# (device, format).
_GPU_LUTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _lut_format(rc, settings: Grading) -> str:
    if settings.hardware_filtering and "float32-filterable" not in rc.ctx.features:
        return "rgba16float"
    return "rgba32float"


def _upload(rc, lut: Lut3D, fmt: str):
    per_lut = _GPU_LUTS.setdefault(lut, {})
    dev = rc.ctx.device
    key = (dev, fmt)
    if key in per_lut:
        return per_lut[key]
    dtype = np.float16 if fmt == "rgba16float" else np.float32
    n = lut.size
    # Texture x, y, z = r, g, b: the array is [z][y][x] = table[r, g, b] transposed.
    rgba = np.ones((n, n, n, 4), dtype)
    rgba[..., :3] = lut.table.transpose(2, 1, 0, 3)
    tex = dev.create_texture(
        label=f"lut3d:{lut.title}",
        size=(n, n, n),
        dimension="3d",
        format=fmt,
        usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
    )
    dev.queue.write_texture(
        {"texture": tex, "mip_level": 0, "origin": (0, 0, 0)},
        rgba,
        {"offset": 0, "bytes_per_row": n * rgba.itemsize * 4, "rows_per_image": n},
        (n, n, n),
    )
    shaper = None
    if lut.shaper is not None:
        m = lut.shaper.shape[0]
        s = np.ones((1, m, 4), np.float32)
        s[0, :, :3] = lut.shaper
        stex = dev.create_texture(
            label=f"lut-shaper:{lut.title}",
            size=(m, 1, 1),
            format="rgba32float",
            usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
        )
        dev.queue.write_texture(
            {"texture": stex, "mip_level": 0, "origin": (0, 0, 0)},
            s,
            {"offset": 0, "bytes_per_row": m * 16, "rows_per_image": 1},
            (m, 1, 1),
        )
        shaper = stex.create_view()
    per_lut[key] = (tex.create_view(), shaper)
    return per_lut[key]


def grading_uniforms(lut: Lut3D, settings: Grading) -> np.ndarray:
    """The pass's uniform block (160 bytes) for ``lut`` and ``settings``."""
    u = np.zeros(40, np.float32)
    to_lut = REC709_TO_AP1 if settings.space == "acescct" else np.eye(3)
    from_lut = np.linalg.inv(to_lut)
    # mat3x3f: three columns, each padded to a vec4.
    u[0:12] = np.pad(to_lut.T, ((0, 0), (0, 1))).ravel()
    u[12:24] = np.pad(from_lut.T, ((0, 0), (0, 1))).ravel()
    u[24:27], u[27] = lut.domain_min, lut.size
    u[28:31], u[31] = lut.domain_max, settings.strength
    u[32:35] = lut.shaper_min
    u[35] = 0 if lut.shaper is None else lut.shaper.shape[0]
    u[36:39] = lut.shaper_max
    return u


def _pipeline(rc, settings: Grading, has_shaper: bool, out_format: str):
    hardware = settings.hardware_filtering
    key = ("grading", settings.space, settings.interpolation, hardware)
    key = (*key, has_shaper, out_format)

    def build():
        code = load_wgsl(
            "ember.effects.grading",
            "grading.wgsl",
            {
                "ACESCCT": settings.space == "acescct",
                "TETRAHEDRAL": settings.interpolation == "tetrahedral",
                "HARDWARE": hardware,
                "SHAPER": has_shaper,
            },
        )
        mod = rc.cache.module(code, "grading")
        frag = wgpu.ShaderStage.FRAGMENT
        lut_sample = "float" if hardware else "unfilterable-float"
        entries = [
            {
                "binding": 0,
                "visibility": frag,
                "texture": {"sample_type": "unfilterable-float"},
            },
            {
                "binding": 1,
                "visibility": frag,
                "texture": {"sample_type": lut_sample, "view_dimension": "3d"},
            },
            {"binding": 2, "visibility": frag, "buffer": {"type": "uniform"}},
        ]
        if hardware:
            entries.append(
                {"binding": 3, "visibility": frag, "sampler": {"type": "filtering"}}
            )
        if has_shaper:
            entries.append(
                {
                    "binding": 4,
                    "visibility": frag,
                    "texture": {"sample_type": "unfilterable-float"},
                }
            )
        dev = rc.ctx.device
        bgl = dev.create_bind_group_layout(label="grading", entries=entries)
        layout = dev.create_pipeline_layout(label="grading", bind_group_layouts=[bgl])
        pipe = dev.create_render_pipeline(
            label="grading",
            layout=layout,
            vertex={"module": mod, "entry_point": "vs_fullscreen", "buffers": []},
            primitive={"topology": "triangle-list"},
            fragment={
                "module": mod,
                "entry_point": "fs_grading",
                "targets": [{"format": out_format}],
            },
        )
        sampler = None
        if hardware:
            sampler = dev.create_sampler(
                label="lut-trilinear",
                mag_filter="linear",
                min_filter="linear",
                address_mode_u="clamp-to-edge",
                address_mode_v="clamp-to-edge",
                address_mode_w="clamp-to-edge",
            )
        return pipe, bgl, sampler

    return rc.cache.get(key, build)


def add_grading(
    fg,
    rc,
    image,
    lut: Lut3D,
    settings: Grading | None = None,
    *,
    output_format: str = "rgba16float",
    name: str = "grading",
):
    """Apply ``lut`` to ``image`` in a full-screen pass.

    Parameters
    ----------
    fg
        The frame graph.
    rc
        The :class:`~ember.renderer.Renderer` (its size is the image's size).
    image
        Handle of an rgba16float or rgba32float texture: linear Rec.709 for
        ``space="acescct"``, display-referred for ``"display"``.
    lut
        The LUT.
    settings
        How to apply it; default :class:`Grading`.
    output_format
        ``"rgba16float"`` (default) or ``"rgba32float"``.
    name
        Pass name (also names its uniform buffer; give each grading pass of a
        graph its own).

    Returns
    -------
    TextureHandle
        The graded image; alpha is passed through.
    """
    settings = settings or Grading()
    if not isinstance(lut, Lut3D):
        raise InputError(f"add_grading: lut must be a Lut3D, got {type(lut).__name__}")
    if not isinstance(settings, Grading):
        raise InputError("add_grading: settings must be a Grading")
    if output_format == "rgba8unorm" and settings.space != "display":
        raise InputError(
            "add_grading: an rgba8unorm output holds display-referred values only "
            "(Grading.space='display')"
        )
    if output_format not in (*_OUTPUT_FORMATS, "rgba8unorm"):
        raise InputError(
            f"add_grading: output_format {output_format!r}: use {_OUTPUT_FORMATS} "
            "(or rgba8unorm for a display grade)"
        )
    has_shaper = lut.shaper is not None

    def setup(b):
        b.sample(image)
        return b.write(
            b.create_texture(
                name,
                TextureDesc(width=rc.width, height=rc.height, format=output_format),
            )
        )

    def execute(ctx, out):
        pipe, bgl, sampler = _pipeline(rc, settings, has_shaper, output_format)
        lut_view, shaper_view = _upload(rc, lut, _lut_format(rc, settings))
        ubo_name = f"{name}-params"
        rc.queue_write(ubo_name, grading_uniforms(lut, settings))
        src = ctx.texture(image)

        def build():
            entries = [
                {"binding": 0, "resource": ctx.view(image)},
                {"binding": 1, "resource": lut_view},
                {"binding": 2, "resource": {"buffer": rc.uniform(ubo_name, 160)}},
            ]
            if sampler is not None:
                entries.append({"binding": 3, "resource": sampler})
            if shaper_view is not None:
                entries.append({"binding": 4, "resource": shaper_view})
            return rc.ctx.device.create_bind_group(
                label=name, layout=bgl, entries=entries
            )

        bg = rc.bind_group_cached(
            ("grading", name, src, bgl, lut_view, shaper_view), build
        )
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(out),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0, 0, 0, 0),
                }
            ]
        )
        rp.set_pipeline(pipe)
        rp.set_bind_group(0, bg)
        rp.draw(3)
        rp.end()

    return fg.add_pass(name, setup, execute)
