"""Tone mapping operators and the display/HDR output encoding.

``add_tonemap`` adds one full-screen pass: exposure, the chosen operator, then
the output encoding (sRGB, PQ 1000-nit Rec.2020, or scene-linear passthrough).
Every operator has a float64 numpy mirror in :mod:`ember.reference.tonemap`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...settings import check_number
from ...gpu.shaders import load_wgsl
from ...frame.passes import Storage, add_fullscreen_pass, fullscreen_pipeline
from ...gpu.layout import Struct
from ...graph import TextureDesc
from ...reference import tonemap as ref

__all__ = ["DEFAULT_OPERATOR", "OPERATORS", "OUTPUTS", "Tonemap", "add_tonemap"]

OPERATORS = ref.OPERATORS
#: The tone mapper used wherever none is named (``View``, :class:`Tonemap`,
#: ``ember.post``, ``ember post``): Hill's fit of the ACES RRT+ODT, within a
#: few 8-bit codes of the reference at a tenth of its cost.
DEFAULT_OPERATOR = "aces_hill"

#: ``TonemapUniforms`` of ``tonemap.wgsl``.
TONEMAP_UNIFORMS = Struct(
    "TonemapUniforms",
    [("p0", "vec4f"), ("hable0", "vec4f"), ("hable1", "vec4f")],
    wgsl=("ember.effects.tonemap", "tonemap.wgsl"),
)
OUTPUTS = ("srgb", "pq1000", "linear")
LOOKS = tuple(ref.AGX_LOOKS)
_FORMATS = {
    "srgb": ("rgba8unorm", "rgba16float", "rgba32float"),
    "pq1000": ("rgba16float", "rgba32float"),
    "linear": ("rgba16float", "rgba32float"),
}


@dataclass(frozen=True, kw_only=True)
class Tonemap:
    """Tone mapping settings.

    Attributes
    ----------
    operator
        One of ``linear``, ``reinhard``, ``reinhard_extended``, ``hable``,
        ``aces_narkowicz``, ``aces_hill``, ``aces`` (ACES 1.x reference RRT+ODT),
        ``agx``, ``pbr_neutral``. Default :data:`DEFAULT_OPERATOR`
        (``"aces_hill"``), the default everywhere. Reinhard and Hable act per
        channel.
    output
        ``"srgb"`` (display-referred sRGB, default), ``"pq1000"`` (SMPTE ST 2084,
        Rec.2020; ``aces`` then uses the ACES 1.1 1000-nit HDR ODT, other
        operators put display white at 100 nits) or ``"linear"`` (no tone
        mapping: exposed scene-linear Rec.709).
    format
        Texture format of the result; None picks ``rgba8unorm`` for ``srgb`` and
        ``rgba16float`` otherwise. ``srgb`` also allows ``rgba16float`` and
        ``rgba32float`` (encoded values kept in float), the others
        ``rgba16float``/``rgba32float``.
    exposure_ev
        Exposure in stops applied before the operator, multiplier ``2**ev``;
        finite, in [-24, 24]. Default 0.
    look
        AgX look: ``default``, ``punchy`` or ``golden``. Default ``"default"``;
        only used by ``agx``.
    white
        Reinhard extended white point: scene-linear value mapped to 1; > 0.
        Default 4.0.
    hable_a, hable_b, hable_c, hable_d, hable_e, hable_f
        Hable's shoulder strength, linear strength, linear angle, toe strength,
        toe numerator and toe denominator; each > 0. Defaults 0.15, 0.50, 0.10,
        0.20, 0.02, 0.30 (Hable 2010).
    hable_white
        Hable linear white point W (scene-linear value mapped to 1); > 0.
        Default 11.2.
    """

    operator: str = DEFAULT_OPERATOR
    output: str = "srgb"
    format: str | None = None
    exposure_ev: float = 0.0
    look: str = "default"
    white: float = 4.0
    hable_a: float = 0.15
    hable_b: float = 0.50
    hable_c: float = 0.10
    hable_d: float = 0.20
    hable_e: float = 0.02
    hable_f: float = 0.30
    hable_white: float = 11.2

    def __post_init__(self) -> None:
        if self.operator not in OPERATORS:
            raise InputError(
                f"Tonemap.operator: {self.operator!r} is not one of {list(OPERATORS)}"
            )
        if self.output not in OUTPUTS:
            raise InputError(
                f"Tonemap.output: {self.output!r} is not one of {list(OUTPUTS)}"
            )
        if self.format is not None and self.format not in _FORMATS[self.output]:
            raise InputError(
                f"Tonemap.format: {self.format!r} is not valid for output "
                f"{self.output!r}; use one of {list(_FORMATS[self.output])}"
            )
        if self.look not in LOOKS:
            raise InputError(f"Tonemap.look: {self.look!r} is not one of {list(LOOKS)}")
        check_number("Tonemap", "exposure_ev", self.exposure_ev, -24.0, 24.0)
        for name in (
            "white",
            "hable_a",
            "hable_b",
            "hable_c",
            "hable_d",
            "hable_e",
            "hable_f",
            "hable_white",
        ):
            check_number("Tonemap", name, getattr(self, name), 0.0, lo_open=True)

    @property
    def target_format(self) -> str:
        """The texture format the pass writes."""
        if self.format is not None:
            return self.format
        return "rgba8unorm" if self.output == "srgb" else "rgba16float"

    @functools.cached_property
    def _uniforms(self) -> np.ndarray:
        return TONEMAP_UNIFORMS.pack(
            p0=(2.0**self.exposure_ev, self.white, 0.0, 0.0),
            hable0=(self.hable_a, self.hable_b, self.hable_c, self.hable_d),
            hable1=(self.hable_e, self.hable_f, self.hable_white, 0.0),
        )

    def uniforms(self) -> np.ndarray:
        """The GPU uniform block (:data:`TONEMAP_UNIFORMS`)."""
        return self._uniforms

    def reference(self, rgb: np.ndarray) -> np.ndarray:
        """The float64 numpy result of this pass on ``(..., 3)`` scene-linear RGB."""
        return ref.apply(
            rgb,
            self.operator,
            output=self.output,
            exposure=2.0**self.exposure_ev,
            look=self.look,
            white=self.white,
            hable_params={
                "a": self.hable_a,
                "b": self.hable_b,
                "c": self.hable_c,
                "d": self.hable_d,
                "e": self.hable_e,
                "f": self.hable_f,
                "white": self.hable_white,
            },
        )


def _f(v: float) -> str:
    return repr(float(v))


def _mat(m: np.ndarray) -> str:
    # WGSL matrices are column-major: one vec3f per column.
    cols = ", ".join(
        "vec3f(" + ", ".join(_f(x) for x in m[:, j]) + ")" for j in range(3)
    )
    return f"mat3x3f({cols})"


def _vec(v) -> str:
    return "vec3f(" + ", ".join(_f(x) for x in v) + ")"


def _spline(s: ref.AcesSpline) -> str:
    def arr(c):
        c = list(c) + [c[-1]] * (10 - len(c))
        return "array<f32, 10>(" + ", ".join(_f(x) for x in c) + ")"

    return (
        f"AcesSpline({arr(s.low)}, {arr(s.high)}, {_vec(s.log_x)}, "
        f"{_vec(s.log_y)}, {_f(s.slope_low)}, {_f(s.slope_high)}, {s.knots})"
    )


def shader_source(
    operator: str, output: str, look: str = "default", auto_exposure: bool = False
) -> str:
    """The composed WGSL of one pipeline variant."""
    slope, power, sat = ref.AGX_LOOKS[look]
    values = {
        "AUTO_EXPOSURE": auto_exposure,
        "OPERATOR": OPERATORS.index(operator),
        "OUTPUT": OUTPUTS.index(output),
        "REC709_TO_AP0": _mat(ref.REC709_TO_AP0),
        "AP0_TO_AP1": _mat(ref.AP0_TO_AP1),
        "RRT_SAT": _mat(ref.RRT_SAT),
        "ODT_SAT": _mat(ref.ODT_SAT),
        "AP1_TO_REC709_D65": _mat(ref.AP1_TO_REC709_D65),
        "AP1_TO_REC2020_NOCAT": _mat(ref.AP1_TO_REC2020_NOCAT),
        "REC2020_LIM_TO_DISPLAY": _mat(ref.REC2020_LIM_TO_DISPLAY),
        "REC709_TO_REC2020": _mat(ref.REC709_TO_REC2020),
        "AP1_Y": _vec(ref.AP1_TO_XYZ[1]),
        "AGX_INSET": _mat(ref.AGX_INSET),
        "AGX_OUTSET": _mat(ref.AGX_OUTSET),
        "AGX_SLOPE": _vec(slope),
        "AGX_POWER": _f(power),
        "AGX_SAT": _f(sat),
        "C5_RRT": _spline(ref.C5_RRT),
        "C9_ODT": _spline(ref.c9_odt_48nits()),
        "SSTS_1000": _spline(ref.ssts()),
    }
    return load_wgsl("ember.effects.tonemap", "tonemap.wgsl", values)


def _pipeline(f, settings: Tonemap, auto_exposure: bool = False):
    look = settings.look if settings.operator == "agx" else "default"
    return fullscreen_pipeline(
        f,
        (
            settings.operator,
            look,
            settings.output,
            settings.target_format,
            auto_exposure,
        ),
        code=lambda: shader_source(
            settings.operator, settings.output, look, auto_exposure
        ),
        label=f"tonemap-{settings.operator}-{settings.output}",
        entry="fs_tonemap",
        targets=[settings.target_format],
    )


def add_tonemap(
    f, hdr, settings: Tonemap, *, name: str | None = None, exposure_state=None
):
    """Add the tone-mapping pass: scene-linear ``hdr`` -> display-encoded image.

    Parameters
    ----------
    f
        The :class:`~ember.frame.FrameContext`.
    hdr
        Texture handle of scene-linear Rec.709 colour (any float format).
    settings
        A :class:`Tonemap`.
    name
        The pass's name (default ``tonemap_<operator>``); the post chain calls
        its display pass ``display_transform``. Two tone-map passes of one
        frame need different names (the name keys the uniform block).
    exposure_state
        Buffer handle of an automatic exposure's state
        (:func:`ember.effects.exposure.add_auto_exposure`): its scale then
        multiplies ``settings.exposure_ev``'s.

    Returns
    -------
    TextureHandle
        The output image, ``settings.target_format``, the size of ``hdr``.
    """
    if not isinstance(settings, Tonemap):
        raise InputError(
            f"add_tonemap: settings must be a Tonemap, got {type(settings).__name__}"
        )
    d = f.desc(hdr)
    auto = exposure_state is not None
    bindings = {0: hdr, 1: settings.uniforms()}
    if auto:
        bindings[2] = Storage(exposure_state)
    return add_fullscreen_pass(
        f,
        name or f"tonemap_{settings.operator}",
        pipeline=lambda: _pipeline(f, settings, auto),
        output=TextureDesc(
            width=d.width, height=d.height, format=settings.target_format
        ),
        output_name="tonemapped",
        bindings=bindings,
        clear=(0.0, 0.0, 0.0, 1.0),
    )
