"""Colour grading with 3D LUTs: settings, the GPU pass and the LUT library.

``add_grading(f, image, lut, settings)`` adds a full-screen pass that
applies a :class:`Lut3D` to an HDR (``"acescct"``) or display-referred
(``"display"``) image. LUTs come from files (``.cube``, ``.3dl``, strip PNGs),
from a :class:`Grade` baked with :func:`bake`, or from a reference photo with
:func:`lut_match`. Each LUT carries the space it was made in
(:attr:`Lut3D.space`), and :class:`Grading` applies it there by default.
"""

from __future__ import annotations

import dataclasses
import logging
import weakref
from dataclasses import dataclass

import numpy as np
import wgpu

from ...errors import InputError
from ...settings import check_number
from ...gpu.shaders import load_wgsl
from ...frame.passes import add_fullscreen_pass
from ...gpu.layout import Struct
from ...graph import TextureDesc
from .lut import (
    LUT_SPACES,
    UNMARKED_SPACE,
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
    write_lut,
    write_neutral_strip,
    write_strip,
)
from .ops import REC709_TO_AP1, Grade, bake, lut_match, lut_match_files

__all__ = [
    "LUT_SPACES",
    "UNMARKED_SPACE",
    "Grade",
    "Grading",
    "Lut3D",
    "add_grading",
    "bake",
    "format_cube",
    "identity_table",
    "lut_from_strip",
    "lut_match",
    "lut_match_files",
    "parse_3dl",
    "parse_cube",
    "read_3dl",
    "read_cube",
    "read_lut",
    "strip_image",
    "write_3dl",
    "write_lut",
    "write_neutral_strip",
    "write_strip",
]

log = logging.getLogger("ember")

_SPACES = ("auto", *LUT_SPACES)
_INTERPOLATIONS = ("trilinear", "tetrahedral")
_OUTPUT_FORMATS = ("rgba16float", "rgba32float")


@dataclass(frozen=True, kw_only=True)
class Grading:
    """How a LUT is applied on the GPU.

    Raises :class:`~ember.errors.InputError` naming the field for bad values.

    Attributes
    ----------
    space
        Domain the LUT expects: ``"auto"`` (default: the space the LUT records,
        :attr:`Lut3D.space`, and :data:`UNMARKED_SPACE` (``"acescct"``) for
        a LUT that records none), ``"acescct"`` (the input is linear Rec.709,
        converted to AP1 and encoded as ACEScct for the lookup, then converted
        back; for grading HDR before tone mapping) or ``"display"`` (values
        used as they are; after tone mapping, in [0, 1]). An explicit space
        overrides the LUT's, with a warning when they differ.
    interpolation
        ``"tetrahedral"`` (default) or ``"trilinear"``.
    hardware_filtering
        Trilinear through the texture sampler instead of eight float32 taps
        (needs ``interpolation="trilinear"``). Cheaper; GPUs may filter with
        reduced weight precision. Default False.
    strength
        Blend from the ungraded (0) to the graded image (1), 0..1; default 1.
    """

    space: str = "auto"
    interpolation: str = "tetrahedral"
    hardware_filtering: bool = False
    strength: float = 1.0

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
        check_number("Grading", "strength", self.strength, 0.0, 1.0)

    def for_lut(self, lut: Lut3D) -> Grading:
        """These settings with the space ``lut`` is applied in: ``"auto"``
        becomes the LUT's recorded space (or :data:`UNMARKED_SPACE`)."""
        recorded = getattr(lut, "space", None)
        if self.space == "auto":
            return dataclasses.replace(self, space=recorded or UNMARKED_SPACE)
        if recorded is not None and recorded != self.space:
            warned = _SPACE_WARNINGS.setdefault(lut, set())
            if self.space in warned:  # once per LUT, not every frame
                return self
            warned.add(self.space)
            log.warning(
                "LUT %r was made for the %s space; applying it in %s as asked",
                getattr(lut, "title", ""),
                recorded,
                self.space,
            )
        return self


# The overridden spaces already warned about, per LUT.
_SPACE_WARNINGS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

# GPU copies of LUTs, per LUT (weakly: a dropped LUT frees its textures) and per
# (device, format).
_GPU_LUTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _lut_format(f, settings: Grading) -> str:
    if settings.hardware_filtering and "float32-filterable" not in f.gpu.features:
        return "rgba16float"
    return "rgba32float"


def _upload(f, lut: Lut3D, fmt: str):
    per_lut = _GPU_LUTS.setdefault(lut, {})
    dev = f.device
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


#: ``GradingUniforms`` of ``grading.wgsl``.
GRADING_UNIFORMS = Struct(
    "GradingUniforms",
    [
        ("to_lut", "mat3x3f"),
        ("from_lut", "mat3x3f"),
        ("domain_min", "vec4f"),
        ("domain_max", "vec4f"),
        ("shaper_min", "vec4f"),
        ("shaper_max", "vec4f"),
    ],
    wgsl=("ember.effects.grading", "grading.wgsl"),
)


def grading_uniforms(lut: Lut3D, settings: Grading) -> np.ndarray:
    """The pass's uniform block (:data:`GRADING_UNIFORMS`) for ``lut`` and
    ``settings``."""
    if settings.space == "auto":
        settings = settings.for_lut(lut)
    to_lut = REC709_TO_AP1 if settings.space == "acescct" else np.eye(3)
    return GRADING_UNIFORMS.pack(
        to_lut=to_lut,
        from_lut=np.linalg.inv(to_lut),
        domain_min=(*lut.domain_min, lut.size),
        domain_max=(*lut.domain_max, settings.strength),
        shaper_min=(*lut.shaper_min, 0 if lut.shaper is None else lut.shaper.shape[0]),
        shaper_max=(*lut.shaper_max, 0.0),
    )


def _pipeline(f, settings: Grading, has_shaper: bool, out_format: str):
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
        mod = f.cache.module(code, "grading")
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
        dev = f.device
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

    return f.cache.get(key, build)


def add_grading(
    f,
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
    f
        The :class:`~ember.frame.FrameContext`.
    image
        Handle of an rgba16float or rgba32float texture: linear Rec.709 for
        ``space="acescct"``, display-referred for ``"display"``. The output has
        its size.
    lut
        The LUT.
    settings
        How to apply it; default :class:`Grading` (in the LUT's own space).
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
    settings = settings.for_lut(lut)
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
    pipe, _bgl, sampler = _pipeline(f, settings, has_shaper, output_format)
    lut_view, shaper_view = _upload(f, lut, _lut_format(f, settings))
    bindings = {0: image, 1: lut_view, 2: grading_uniforms(lut, settings)}
    if sampler is not None:
        bindings[3] = sampler
    if shaper_view is not None:
        bindings[4] = shaper_view
    d = f.desc(image)
    return add_fullscreen_pass(
        f,
        name,
        pipeline=pipe,
        output=TextureDesc(width=d.width, height=d.height, format=output_format),
        bindings=bindings,
    )
