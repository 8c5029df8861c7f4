"""Tone mapping operators and the display/HDR output encoding.

``add_tonemap`` adds one full-screen pass: exposure, the chosen operator, then
the output encoding (sRGB, PQ 1000-nit Rec.2020, or scene-linear passthrough).
Every operator has a float64 numpy mirror in :mod:`ember.reference.tonemap`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...errors import InputError
from ...gpu.shaders import load_wgsl
from ...graph import TextureDesc
from ...reference import tonemap as ref

__all__ = ["OPERATORS", "OUTPUTS", "Tonemap", "add_tonemap"]

OPERATORS = ref.OPERATORS
OUTPUTS = ("srgb", "pq1000", "linear")
LOOKS = tuple(ref.AGX_LOOKS)
_FORMATS = {
    "srgb": ("rgba8unorm", "rgba16float", "rgba32float"),
    "pq1000": ("rgba16float", "rgba32float"),
    "linear": ("rgba16float", "rgba32float"),
}


def _finite_positive(name: str, v: object, lo: float = 0.0) -> None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(f"Tonemap.{name}: expected a number, got {v!r}")
    if not math.isfinite(v) or v <= lo:
        raise InputError(f"Tonemap.{name}: must be finite and > {lo}, got {v!r}")


@dataclass(frozen=True, kw_only=True)
class Tonemap:
    """Tone mapping settings.

    Attributes
    ----------
    operator
        One of ``linear``, ``reinhard``, ``reinhard_extended``, ``hable``,
        ``aces_narkowicz``, ``aces_hill``, ``aces`` (ACES 1.x reference RRT+ODT),
        ``agx``, ``pbr_neutral``. Default ``"aces"``. Reinhard and Hable act per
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

    operator: str = "aces"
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
        ev = self.exposure_ev
        if isinstance(ev, bool) or not isinstance(ev, (int, float)):
            raise InputError(f"Tonemap.exposure_ev: expected a number, got {ev!r}")
        if not math.isfinite(ev) or not -24.0 <= ev <= 24.0:
            raise InputError(f"Tonemap.exposure_ev: must be in [-24, 24], got {ev!r}")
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
            _finite_positive(name, getattr(self, name))

    @property
    def target_format(self) -> str:
        """The texture format the pass writes."""
        if self.format is not None:
            return self.format
        return "rgba8unorm" if self.output == "srgb" else "rgba16float"

    def uniforms(self) -> np.ndarray:
        """The GPU uniform block (``TonemapUniforms`` in tonemap.wgsl)."""
        return np.array(
            [
                2.0**self.exposure_ev,
                self.white,
                0.0,
                0.0,
                self.hable_a,
                self.hable_b,
                self.hable_c,
                self.hable_d,
                self.hable_e,
                self.hable_f,
                self.hable_white,
                0.0,
            ],
            np.float32,
        )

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


def _pipeline(rc, settings: Tonemap, auto_exposure: bool = False):
    look = settings.look if settings.operator == "agx" else "default"
    key = (
        "tonemap",
        settings.operator,
        look,
        settings.output,
        settings.target_format,
        auto_exposure,
    )

    def build():
        mod = rc.cache.module(
            shader_source(settings.operator, settings.output, look, auto_exposure),
            "tonemap",
        )
        return rc.ctx.device.create_render_pipeline(
            label=f"tonemap-{settings.operator}-{settings.output}",
            layout="auto",
            vertex={"module": mod, "entry_point": "vs_fullscreen", "buffers": []},
            primitive={"topology": "triangle-list"},
            fragment={
                "module": mod,
                "entry_point": "fs_tonemap",
                "targets": [{"format": settings.target_format}],
            },
        )

    return rc.cache.get(key, build)


def add_tonemap(
    fg, rc, hdr, settings: Tonemap, *, name: str | None = None, exposure_state=None
):
    """Add the tone-mapping pass: scene-linear ``hdr`` -> display-encoded image.

    Parameters
    ----------
    fg
        The frame graph.
    rc
        The :class:`~ember.renderer.Renderer` (pipeline cache, uniforms).
    hdr
        Texture handle of scene-linear Rec.709 colour (any float format).
    settings
        A :class:`Tonemap`.
    name
        The pass's name (default ``tonemap_<operator>``); the renderer calls
        its display pass ``display_transform``.
    exposure_state
        Buffer handle of an automatic exposure's state
        (:func:`ember.effects.exposure.add_auto_exposure`): its scale then
        multiplies ``settings.exposure_ev``'s.

    Returns
    -------
    TextureHandle
        The output image, ``settings.target_format``, of the renderer's size
        (which ``hdr`` must have).
    """
    if not isinstance(settings, Tonemap):
        raise InputError(
            f"add_tonemap: settings must be a Tonemap, got {type(settings).__name__}"
        )
    width, height = rc.width, rc.height
    fmt = settings.target_format
    pass_name = name or f"tonemap_{settings.operator}"
    # One uniform block per pass name: two tone-map passes in one frame need
    # different names to keep their own settings.
    name = f"{pass_name}-params"

    auto = exposure_state is not None

    def setup(b):
        b.sample(hdr)
        if auto:
            b.read(exposure_state, "storage")
        return b.write(
            b.create_texture(
                "tonemapped", TextureDesc(width=width, height=height, format=fmt)
            )
        )

    def execute(ctx, out):
        pipe = _pipeline(rc, settings, auto)
        rc.queue_write(name, settings.uniforms())
        entries = [
            {"binding": 0, "resource": ctx.view(hdr)},
            {"binding": 1, "resource": {"buffer": rc.uniform(name, 48)}},
        ]
        state = ctx.buffer(exposure_state) if auto else None
        if auto:
            entries.append({"binding": 2, "resource": {"buffer": state}})
        bg = rc.bind_group_cached(
            ("tonemap", pipe, ctx.texture(hdr), state),
            lambda: rc.ctx.device.create_bind_group(
                layout=pipe.get_bind_group_layout(0), entries=entries
            ),
        )
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(out),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0, 0, 0, 1),
                }
            ]
        )
        rp.set_pipeline(pipe)
        rp.set_bind_group(0, bg)
        rp.draw(3)
        rp.end()

    return fg.add_pass(pass_name, setup, execute)
