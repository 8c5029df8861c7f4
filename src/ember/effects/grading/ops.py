"""Grade operations on float64 RGB arrays, and their bake into a :class:`Lut3D`.

Every operation is a plain function of ``(..., 3)`` float64 arrays and is the
identity at its neutral settings (to rounding). :func:`bake` composes them in
a fixed order described in :class:`Grade`.

Sources:

- ACEScct: Academy S-2016-001, "ACEScct -- A Quasi-Logarithmic Encoding of
  ACES Data for use within Color Grading Systems" (2016); AP1 primaries and
  the ACES white from Academy TB-2014-004.
- White balance: von Kries adaptation in the Bradford cone space (Lam 1985;
  Hunt, "The Reproduction of Colour", 6th ed., 2004, and Lindbloom's tables);
  the illuminant's chromaticity from the Planckian locus approximation of
  Kim, Kim, Lee, Lee and Kim, US patent 7,024,034 / "Design of Advanced Color
  Temperature Control System for HDTV Applications" (2002), with tint as a
  CIE 1960 Δuv offset perpendicular to the locus.
- ASC CDL: American Society of Cinematographers, "ASC Color Decision List
  (ASC CDL) Transfer Functions and Interchange Syntax", v1.2 (2009).
- Curves: monotone piecewise cubic Hermite interpolation, Fritsch and Carlson,
  "Monotone Piecewise Cubic Interpolation", SIAM J. Numer. Anal. 17(2), 1980
  (scipy's PCHIP).
"""

from __future__ import annotations

import logging
import math
import numbers
from dataclasses import dataclass, fields

import numpy as np
from scipy.interpolate import PchipInterpolator

from ...errors import InputError
from .lut import Lut3D, identity_table

__all__ = [
    "ACESCCT_MAX",
    "AP1_TO_REC709",
    "LUMA_REC709",
    "REC709_TO_AP1",
    "Grade",
    "acescct_decode",
    "acescct_encode",
    "asc_cdl",
    "bake",
    "cct_white_xy",
    "contrast",
    "curve",
    "exposure",
    "hue_vs_saturation",
    "lift_gamma_gain",
    "lut_match",
    "lut_match_files",
    "read_display_image",
    "saturation",
    "split_toning",
    "vibrance",
    "white_balance",
    "white_balance_matrix",
]

log = logging.getLogger("ember")

LUMA_REC709 = np.array([0.2126, 0.7152, 0.0722])

# -- colour spaces --------------------------------------------------------------


def _xy_to_xyz(x: float, y: float) -> np.ndarray:
    return np.array([x / y, 1.0, (1.0 - x - y) / y])


def _rgb_to_xyz(primaries, white) -> np.ndarray:
    """RGB -> XYZ matrix from xy primaries and white (SMPTE RP 177)."""
    m = np.stack([_xy_to_xyz(*p) for p in primaries], axis=1)
    s = np.linalg.solve(m, _xy_to_xyz(*white))
    return m * s


_D65 = (0.3127, 0.3290)
_ACES_WHITE = (0.32168, 0.33767)
REC709_TO_XYZ = _rgb_to_xyz(((0.64, 0.33), (0.30, 0.60), (0.15, 0.06)), _D65)
AP1_TO_XYZ = _rgb_to_xyz(((0.713, 0.293), (0.165, 0.830), (0.128, 0.044)), _ACES_WHITE)
BRADFORD = np.array(
    [
        [0.8951, 0.2664, -0.1614],
        [-0.7502, 1.7135, 0.0367],
        [0.0389, -0.0685, 1.0296],
    ]
)


def _bradford(src_xyz: np.ndarray, dst_xyz: np.ndarray) -> np.ndarray:
    """XYZ -> XYZ von Kries adaptation in the Bradford space."""
    scale = (BRADFORD @ dst_xyz) / (BRADFORD @ src_xyz)
    return np.linalg.inv(BRADFORD) @ np.diag(scale) @ BRADFORD


#: Linear Rec.709 (D65) -> linear AP1 (ACES white), Bradford-adapted.
REC709_TO_AP1 = (
    np.linalg.inv(AP1_TO_XYZ)
    @ _bradford(_xy_to_xyz(*_D65), _xy_to_xyz(*_ACES_WHITE))
    @ REC709_TO_XYZ
)
AP1_TO_REC709 = np.linalg.inv(REC709_TO_AP1)

_CCT_A = 10.5402377416545
_CCT_B = 0.0729055341958355
_CCT_X_BRK = 0.0078125
_CCT_Y_BRK = 0.155251141552511
#: ACEScct value of the largest half float (65504).
ACESCCT_MAX = (math.log2(65504.0) + 9.72) / 17.52


def acescct_encode(lin: np.ndarray) -> np.ndarray:
    """Linear AP1 -> ACEScct (S-2016-001)."""
    lin = np.asarray(lin, dtype=np.float64)
    safe = np.maximum(lin, _CCT_X_BRK)
    return np.where(
        lin <= _CCT_X_BRK, _CCT_A * lin + _CCT_B, (np.log2(safe) + 9.72) / 17.52
    )


def acescct_decode(cct: np.ndarray) -> np.ndarray:
    """ACEScct -> linear AP1 (S-2016-001), saturating at 65504."""
    cct = np.asarray(cct, dtype=np.float64)
    hi = np.exp2(np.minimum(cct, ACESCCT_MAX) * 17.52 - 9.72)
    return np.where(cct <= _CCT_Y_BRK, (cct - _CCT_B) / _CCT_A, hi)


def _luma(rgb: np.ndarray) -> np.ndarray:
    return (rgb @ LUMA_REC709)[..., None]


def _spow(x: np.ndarray, p) -> np.ndarray:
    """Sign-preserving power, so negative (out-of-gamut) values stay finite."""
    return np.sign(x) * np.abs(x) ** p


# -- operations -----------------------------------------------------------------


def cct_white_xy(temperature: float, tint: float = 0.0) -> tuple[float, float]:
    """CIE xy of a white of ``temperature`` K shifted ``tint`` x 0.001 Δuv.

    The locus point follows Kim et al. (2002), valid for 1667..25000 K;
    positive tint moves toward green (above the locus in CIE 1960 uv).
    """

    def locus(t: float) -> tuple[float, float]:
        k = 1e3 / t
        if t <= 4000:
            x = -0.2661239 * k**3 - 0.2343589 * k**2 + 0.8776956 * k + 0.179910
        else:
            x = -3.0258469 * k**3 + 2.1070379 * k**2 + 0.2226347 * k + 0.240390
        if t <= 2222:
            y = -1.1063814 * x**3 - 1.34811020 * x**2 + 2.18555832 * x - 0.20219683
        elif t <= 4000:
            y = -0.9549476 * x**3 - 1.37418593 * x**2 + 2.09137015 * x - 0.16748867
        else:
            y = 3.0817580 * x**3 - 5.87338670 * x**2 + 3.75112997 * x - 0.37001483
        return x, y

    def to_uv(x, y):
        d = -2 * x + 12 * y + 3
        return 4 * x / d, 6 * y / d

    x, y = locus(temperature)
    if tint == 0.0:
        return x, y
    u, v = to_uv(x, y)
    u2, v2 = to_uv(*locus(temperature + 1.0))
    du, dv = u2 - u, v2 - v
    norm = math.hypot(du, dv)
    nu, nv = -dv / norm, du / norm
    if nv < 0:
        nu, nv = -nu, -nv
    u, v = u + nu * tint * 1e-3, v + nv * tint * 1e-3
    d = 2 * u - 8 * v + 4
    return 3 * u / d, 2 * v / d


def white_balance_matrix(
    temperature: float, tint: float = 0.0, reference: float = 6500.0
) -> np.ndarray:
    """Linear Rec.709 matrix rendering a ``temperature``/``tint`` light as the
    white of the ``reference`` temperature (Bradford adaptation)."""
    if temperature == reference and tint == 0.0:
        return np.eye(3)
    src = _xy_to_xyz(*cct_white_xy(temperature, tint))
    dst = _xy_to_xyz(*cct_white_xy(reference))
    return np.linalg.inv(REC709_TO_XYZ) @ _bradford(src, dst) @ REC709_TO_XYZ


def white_balance(
    rgb: np.ndarray, temperature: float, tint: float = 0.0, reference: float = 6500.0
) -> np.ndarray:
    """Neutralise a light of ``temperature`` K and ``tint`` (linear Rec.709)."""
    return (
        np.asarray(rgb, np.float64)
        @ white_balance_matrix(temperature, tint, reference).T
    )


def exposure(rgb: np.ndarray, stops: float) -> np.ndarray:
    """Scale linear values by ``2**stops``."""
    return np.asarray(rgb, np.float64) * 2.0**stops


def contrast(rgb: np.ndarray, amount: float, pivot: float = 0.18) -> np.ndarray:
    """Contrast around ``pivot``: ``pivot * (x / pivot) ** amount``.

    On linear values this is a slope of ``amount`` around ``log(pivot)`` in
    log space, i.e. log-space contrast; the pivot is unchanged.
    """
    rgb = np.asarray(rgb, np.float64)
    if amount == 1.0:
        return rgb
    return pivot * _spow(rgb / pivot, amount)


def saturation(rgb: np.ndarray, amount: float) -> np.ndarray:
    """Scale the distance from Rec.709 luma by ``amount`` (0 gives grey)."""
    rgb = np.asarray(rgb, np.float64)
    y = _luma(rgb)
    return y + amount * (rgb - y)


def vibrance(rgb: np.ndarray, amount: float) -> np.ndarray:
    """Saturation that favours muted colours: the boost is
    ``amount * (1 - s)`` with ``s = (max - min) / max`` the HSV saturation."""
    rgb = np.asarray(rgb, np.float64)
    if amount == 0.0:
        return rgb
    hi = rgb.max(axis=-1, keepdims=True)
    lo = rgb.min(axis=-1, keepdims=True)
    s = np.clip((hi - lo) / np.maximum(np.abs(hi), 1e-10), 0.0, 1.0)
    y = _luma(rgb)
    return y + (1.0 + amount * (1.0 - s)) * (rgb - y)


def lift_gamma_gain(rgb: np.ndarray, lift, gamma, gain) -> np.ndarray:
    """``(gain * (x + lift * (1 - x))) ** (1 / gamma)`` per channel.

    Lift raises black toward white while keeping 1 fixed, gain scales,
    gamma bends the mid-tones (a sign-preserving power).
    """
    rgb = np.asarray(rgb, np.float64)
    lift, gamma, gain = (np.asarray(v, np.float64) for v in (lift, gamma, gain))
    v = gain * (rgb + lift * (1.0 - rgb))
    if np.all(gamma == 1.0):
        return v
    return _spow(v, 1.0 / gamma)


def asc_cdl(rgb: np.ndarray, slope, offset, power, sat: float = 1.0) -> np.ndarray:
    """ASC CDL v1.2: ``out = (in * slope + offset) ** power`` then saturation.

    The saturation step uses the spec's Rec.709 luma weights:
    ``luma + sat * (out - luma)``. As in the spec, negative values are not
    raised to a power; unlike its 10-bit clamp, values above 1 pass (HDR and
    ACEScct data), which is OpenColorIO's "no clamp" CDL style.
    """
    rgb = np.asarray(rgb, np.float64)
    v = rgb * np.asarray(slope, np.float64) + np.asarray(offset, np.float64)
    p = np.asarray(power, np.float64)
    if not np.all(p == 1.0):
        v = np.where(v > 0.0, np.abs(v) ** p, v)
    if sat != 1.0:
        y = _luma(v)
        v = y + sat * (v - y)
    return v


def _hue_rgb(hue_deg: float) -> np.ndarray:
    """The fully saturated colour of ``hue_deg`` with unit Rec.709 luma."""
    h = (hue_deg % 360.0) / 60.0
    k = (np.array([5.0, 3.0, 1.0]) + h) % 6.0
    c = 1.0 - np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
    return c / (c @ LUMA_REC709)


def split_toning(
    rgb: np.ndarray,
    shadows_hue: float,
    shadows_strength: float,
    highlights_hue: float,
    highlights_strength: float,
    balance: float = 0.0,
    grey: float = 0.18,
) -> np.ndarray:
    """Tint shadows and highlights with two hues.

    The tone of a pixel is ``t = Y / (Y + grey)`` (0.5 at mid grey); the
    highlight weight is a smoothstep of ``t`` over ``[c - 0.5, c + 0.5]`` with
    the crossover ``c = 0.5 + 0.4 * balance``, the shadow weight is its
    complement. Tints multiply (black stays black) by colours of unit luma.
    """
    rgb = np.asarray(rgb, np.float64)
    if shadows_strength == 0.0 and highlights_strength == 0.0:
        return rgb
    y = np.maximum(_luma(rgb), 0.0)
    t = y / (y + grey)
    c = 0.5 + 0.4 * balance
    u = np.clip(t - c + 0.5, 0.0, 1.0)
    wh = u * u * (3.0 - 2.0 * u)
    ws = 1.0 - wh
    ts = 1.0 + shadows_strength * ws * (_hue_rgb(shadows_hue) - 1.0)
    th = 1.0 + highlights_strength * wh * (_hue_rgb(highlights_hue) - 1.0)
    return rgb * ts * th


def _curve_function(points, periodic: float | None = None):
    pts = np.asarray(points, np.float64)
    x, y = pts[:, 0], pts[:, 1]
    if periodic is not None:
        x = np.concatenate([x - periodic, x, x + periodic])
        y = np.concatenate([y, y, y])
    f = PchipInterpolator(x, y, extrapolate=False)
    d = f.derivative()
    x0, x1 = x[0], x[-1]
    y0, y1, s0, s1 = f(x0), f(x1), d(x0), d(x1)

    def evaluate(v: np.ndarray) -> np.ndarray:
        out = f(np.clip(v, x0, x1))
        out = np.where(v < x0, y0 + s0 * (v - x0), out)
        return np.where(v > x1, y1 + s1 * (v - x1), out)

    return evaluate


def curve(values: np.ndarray, points) -> np.ndarray:
    """Monotone cubic (PCHIP, Fritsch-Carlson) through ``(x, y)`` points.

    Outside the points the curve continues along its end tangents.
    """
    return _curve_function(points)(np.asarray(values, np.float64))


def hue_vs_saturation(rgb: np.ndarray, points) -> np.ndarray:
    """Scale saturation by a periodic curve of HSV hue (degrees, ``(hue,
    multiplier)`` points), around Rec.709 luma."""
    rgb = np.asarray(rgb, np.float64)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    hi = rgb.max(axis=-1)
    c = hi - rgb.min(axis=-1)
    safe = np.where(c > 0, c, 1.0)
    h = np.where(
        hi == r,
        ((g - b) / safe) % 6.0,
        np.where(hi == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0),
    )
    m = _curve_function(points, periodic=360.0)(h * 60.0)[..., None]
    y = _luma(rgb)
    return y + m * (rgb - y)


# -- the grade ------------------------------------------------------------------

_Curve = tuple[tuple[float, float], ...]


def _check_range(name: str, value, lo: float, hi: float) -> None:
    vals = value if isinstance(value, tuple) else (value,)
    if isinstance(value, tuple) and len(value) != 3:
        raise InputError(f"Grade.{name} must be 3 numbers (r, g, b), got {value!r}")
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise InputError(f"Grade.{name} must be a number, got {v!r}")
        if not (lo <= v <= hi):
            raise InputError(f"Grade.{name} = {v!r} is outside [{lo}, {hi}]")


def _check_curve(name: str, pts, xlo: float, xhi: float) -> None:
    if pts is None:
        return
    try:
        arr = np.asarray(pts, np.float64)
    except (TypeError, ValueError):
        raise InputError(f"Grade.{name} must be (x, y) pairs, got {pts!r}") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2:
        raise InputError(f"Grade.{name} needs at least 2 (x, y) pairs")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"Grade.{name} holds non-finite values")
    if np.any(np.diff(arr[:, 0]) <= 0):
        raise InputError(f"Grade.{name}: x values must increase strictly")
    if arr[0, 0] < xlo or arr[-1, 0] > xhi:
        raise InputError(f"Grade.{name}: x values must lie in [{xlo}, {xhi}]")


@dataclass(frozen=True, kw_only=True)
class Grade:
    """A colour grade: every operation of this module, baked by :func:`bake`.

    Order of application: white balance, exposure, contrast, saturation,
    vibrance, split toning (the "scene" stage, on linear Rec.709 values in the
    ``"acescct"`` space); then ASC CDL, lift/gamma/gain, curves and
    hue-vs-saturation (the "log" stage, on ACEScct values). In the
    ``"display"`` space both stages work on the display-referred values.
    Defaults are the identity.

    Attributes
    ----------
    temperature
        Colour temperature of the light to render as white, K, 2000..15000;
        default 6500 (no change). Lower values cool the image.
    tint
        Green (+) / magenta (-) of that light, 0.001 CIE 1960 Δuv, -50..50;
        default 0.
    exposure
        Exposure change, stops, -10..10; default 0.
    contrast
        Contrast (log-space slope around ``pivot``), 0..4; default 1.
    pivot
        Value contrast turns around (linear, or display value), 0.001..10;
        default 0.18 (mid grey).
    saturation
        Saturation around Rec.709 luma, 0..4 (0 is grey); default 1.
    vibrance
        Saturation of muted colours, -1..1; default 0.
    shadows_hue
        Split-toning hue of the shadows, degrees, 0..360; default 210.
    shadows_strength
        Split-toning strength of the shadows, 0..1; default 0.
    highlights_hue
        Split-toning hue of the highlights, degrees, 0..360; default 40.
    highlights_strength
        Split-toning strength of the highlights, 0..1; default 0.
    split_balance
        Shadow/highlight crossover, -1 (more highlights) .. 1; default 0.
    cdl_slope
        ASC CDL slope per channel, 0..10; default 1.
    cdl_offset
        ASC CDL offset per channel, -1..1; default 0.
    cdl_power
        ASC CDL power per channel, 0.1..10; default 1.
    cdl_saturation
        ASC CDL saturation, 0..4; default 1.
    lift
        Lift per channel, -1..1; default 0.
    gamma
        Gamma per channel, 0.1..10; default 1.
    gain
        Gain per channel, 0..10; default 1.
    curve_master
        (x, y) points of a curve on all channels (x in -1..2), or None.
    curve_red
        (x, y) points of the red curve, or None.
    curve_green
        (x, y) points of the green curve, or None.
    curve_blue
        (x, y) points of the blue curve, or None.
    hue_saturation
        (hue degrees 0..360, saturation multiplier) points, periodic, or None.
    """

    temperature: float = 6500.0
    tint: float = 0.0
    exposure: float = 0.0
    contrast: float = 1.0
    pivot: float = 0.18
    saturation: float = 1.0
    vibrance: float = 0.0
    shadows_hue: float = 210.0
    shadows_strength: float = 0.0
    highlights_hue: float = 40.0
    highlights_strength: float = 0.0
    split_balance: float = 0.0
    cdl_slope: tuple[float, float, float] = (1.0, 1.0, 1.0)
    cdl_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    cdl_power: tuple[float, float, float] = (1.0, 1.0, 1.0)
    cdl_saturation: float = 1.0
    lift: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gamma: tuple[float, float, float] = (1.0, 1.0, 1.0)
    gain: tuple[float, float, float] = (1.0, 1.0, 1.0)
    curve_master: _Curve | None = None
    curve_red: _Curve | None = None
    curve_green: _Curve | None = None
    curve_blue: _Curve | None = None
    hue_saturation: _Curve | None = None

    def __post_init__(self) -> None:
        ranges = {
            "temperature": (2000.0, 15000.0),
            "tint": (-50.0, 50.0),
            "exposure": (-10.0, 10.0),
            "contrast": (0.0, 4.0),
            "pivot": (0.001, 10.0),
            "saturation": (0.0, 4.0),
            "vibrance": (-1.0, 1.0),
            "shadows_hue": (0.0, 360.0),
            "shadows_strength": (0.0, 1.0),
            "highlights_hue": (0.0, 360.0),
            "highlights_strength": (0.0, 1.0),
            "split_balance": (-1.0, 1.0),
            "cdl_slope": (0.0, 10.0),
            "cdl_offset": (-1.0, 1.0),
            "cdl_power": (0.1, 10.0),
            "cdl_saturation": (0.0, 4.0),
            "lift": (-1.0, 1.0),
            "gamma": (0.1, 10.0),
            "gain": (0.0, 10.0),
        }
        for name, (lo, hi) in ranges.items():
            value = getattr(self, name)
            if isinstance(value, list):
                value = tuple(value)
                object.__setattr__(self, name, value)
            _check_range(name, value, lo, hi)
        for name in ("curve_master", "curve_red", "curve_green", "curve_blue"):
            _check_curve(name, getattr(self, name), -1.0, 2.0)
        _check_curve("hue_saturation", self.hue_saturation, 0.0, 360.0)
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.startswith(("curve_", "hue_")) and v is not None:
                object.__setattr__(
                    self, f.name, tuple((float(a), float(b)) for a, b in v)
                )

    def scene_stage(self, rgb: np.ndarray, grey: float = 0.18) -> np.ndarray:
        """White balance .. split toning on ``(..., 3)`` values."""
        v = white_balance(rgb, self.temperature, self.tint)
        v = exposure(v, self.exposure)
        v = contrast(v, self.contrast, self.pivot)
        v = saturation(v, self.saturation)
        v = vibrance(v, self.vibrance)
        return split_toning(
            v,
            self.shadows_hue,
            self.shadows_strength,
            self.highlights_hue,
            self.highlights_strength,
            self.split_balance,
            grey,
        )

    def log_stage(self, rgb: np.ndarray) -> np.ndarray:
        """ASC CDL .. hue-vs-saturation on ``(..., 3)`` values."""
        v = asc_cdl(
            rgb, self.cdl_slope, self.cdl_offset, self.cdl_power, self.cdl_saturation
        )
        v = lift_gamma_gain(v, self.lift, self.gamma, self.gain)
        if self.curve_master is not None:
            v = curve(v, self.curve_master)
        for c, pts in enumerate((self.curve_red, self.curve_green, self.curve_blue)):
            if pts is not None:
                v[..., c] = curve(v[..., c], pts)
        if self.hue_saturation is not None:
            v = hue_vs_saturation(v, self.hue_saturation)
        return v


def bake(grade: Grade, size: int = 33, space: str = "acescct") -> Lut3D:
    """Bake ``grade`` into a LUT for :class:`~ember.effects.grading.Grading`.

    Parameters
    ----------
    grade
        The grade.
    size
        Lattice points per axis, 16..65.
    space
        ``"acescct"``: the lattice is ACEScct (AP1) on [0, 1]; each point is
        decoded to linear AP1, converted to linear Rec.709 for the scene
        stage, converted back and encoded, then the log stage runs on the
        ACEScct values. ``"display"``: the lattice is display-referred
        [0, 1] and both stages work on it (split toning treats 0.5 as mid).

    Returns
    -------
    Lut3D
        The baked LUT, its :attr:`~Lut3D.space` set to ``space``; the identity
        grade gives the identity table to float32.
    """
    if not isinstance(grade, Grade):
        raise InputError(f"bake: grade must be a Grade, got {type(grade).__name__}")
    if space not in ("acescct", "display"):
        raise InputError(f"bake: space {space!r} must be 'acescct' or 'display'")
    if isinstance(size, bool) or not isinstance(size, int) or not 16 <= size <= 65:
        raise InputError(f"bake: size {size!r} must be an integer in 16..65")
    grid = identity_table(size)
    if space == "acescct":
        lin = acescct_decode(grid) @ AP1_TO_REC709.T
        lin = grade.scene_stage(lin, grey=0.18)
        v = acescct_encode(lin @ REC709_TO_AP1.T)
    else:
        v = grade.scene_stage(grid, grey=0.5)
    out = grade.log_stage(v)
    return Lut3D(out, title=f"ember grade ({space})", space=space)


# -- colour transfer ------------------------------------------------------------

# Reinhard, Ashikhmin, Gooch and Shirley, "Color Transfer between Images",
# IEEE CG&A 21(5), 2001: linear RGB -> LMS, log10, then a decorrelating
# rotation into l-alpha-beta (after Ruderman et al. 1998).
_RGB_TO_LMS = np.array(
    [[0.3811, 0.5783, 0.0402], [0.1967, 0.7244, 0.0782], [0.0241, 0.1288, 0.8444]]
)
_LMS_TO_LAB = np.diag([1 / math.sqrt(3), 1 / math.sqrt(6), 1 / math.sqrt(2)]) @ (
    np.array([[1.0, 1.0, 1.0], [1.0, 1.0, -2.0], [1.0, -1.0, 0.0]])
)
# Offset of the logarithm: log10(LMS + offset) keeps the transfer's slope
# finite at black (a pure log's power law is vertical there, and a clamp would
# kink), so no lattice cell holds a step.
_LMS_OFFSET = 0.01


def _srgb_to_linear(v: np.ndarray) -> np.ndarray:
    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(v: np.ndarray) -> np.ndarray:
    v = np.clip(v, 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def _to_lab(srgb: np.ndarray) -> np.ndarray:
    lms = _srgb_to_linear(srgb) @ _RGB_TO_LMS.T
    return np.log10(np.maximum(lms, 0.0) + _LMS_OFFSET) @ _LMS_TO_LAB.T


def _from_lab(lab: np.ndarray) -> np.ndarray:
    lms = 10.0 ** (lab @ np.linalg.inv(_LMS_TO_LAB).T) - _LMS_OFFSET
    return _linear_to_srgb(lms @ np.linalg.inv(_RGB_TO_LMS).T)


def _pixels(image, what: str) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[0] * a.shape[1] == 0:
        raise InputError(
            f"lut_match: {what} must be an (H, W, 3|4) image, got {a.shape}"
        )
    a = a[..., :3]
    if a.dtype == np.uint8:
        a = a / 255.0
    elif a.dtype == np.uint16:
        a = a / 65535.0
    a = np.asarray(a, np.float64).reshape(-1, 3)
    if not np.all(np.isfinite(a)):
        raise InputError(f"lut_match: {what} holds NaN or Inf values")
    return a


def lut_match(reference_rgb, source_rgb=None, size: int = 33) -> Lut3D:
    """A display-referred look that gives ``source_rgb`` the colours of
    ``reference_rgb`` (Reinhard et al. 2001 colour transfer).

    Parameters
    ----------
    reference_rgb
        ``(H, W, 3|4)`` sRGB-encoded image: uint8, uint16, or float in [0, 1].
    source_rgb
        The display image the look is made for (sRGB-encoded, as ``ember
        post`` writes it); default the neutral lattice itself (every display
        colour equally likely), a generic look. With the reference as the
        source the LUT is the identity.
    size
        Lattice points per axis, 16..65.

    Returns
    -------
    Lut3D
        A display look: its :attr:`~Lut3D.space` is ``"display"``, so
        :class:`Grading` applies it to the tone-mapped image.

    Notes
    -----
    The transfer matches the mean and standard deviation of each channel of
    l-alpha-beta; it is an affine map there (the scale of each channel is
    kept within 0.1..10), so the LUT is a smooth function of its input by
    construction: no histogram steps, no banding. The logarithm is offset,
    ``log10(LMS + 0.01)``, so the slope stays finite at black and a 33-point
    lattice agrees with a 65-point one to 2e-3. Only the final clip to the
    display range bends it.
    """
    if isinstance(size, bool) or not isinstance(size, int) or not 16 <= size <= 65:
        raise InputError(f"lut_match: size {size!r} must be an integer in 16..65")
    ref = _to_lab(_pixels(reference_rgb, "reference"))
    grid = identity_table(size)
    src = _to_lab(
        grid.reshape(-1, 3) if source_rgb is None else _pixels(source_rgb, "source")
    )
    mu_r, sd_r = ref.mean(axis=0), ref.std(axis=0)
    mu_s, sd_s = src.mean(axis=0), src.std(axis=0)
    scale = np.clip(sd_r / np.maximum(sd_s, 1e-12), 0.1, 10.0)
    lab = (_to_lab(grid) - mu_s) * scale + mu_r
    return Lut3D(_from_lab(lab), title="ember match", space="display")


#: Scene-linear formats, which are not the display image a look is made from.
_HDR_SUFFIXES = (".exr", ".hdr")


def read_display_image(path, what: str = "image") -> np.ndarray:
    """Read a display-referred picture (PNG, JPEG, ...) as ``(H, W, 3)`` uint8.

    ``what`` names the image in errors (``"--source"``). EXR and Radiance
    files hold scene-linear light, not a display image, and are refused with
    the command that makes one.
    """
    from pathlib import Path

    from ...scene.images import read_image_file

    p = Path(path)
    if p.suffix.lower() in _HDR_SUFFIXES:
        raise InputError(
            f"{p}: {what} must be a display image (PNG, JPEG); this is scene-"
            f"linear HDR: make the display image with `ember post {p} -o "
            f"{p.with_suffix('.png').name}` first, with the settings the look is for"
        )
    return np.ascontiguousarray(read_image_file(p)[..., :3])


def lut_match_files(reference, source=None, size: int = 33) -> Lut3D:
    """:func:`lut_match` of two image files (``source`` None: the lattice)."""
    ref = read_display_image(reference, "the reference")
    src = None if source is None else read_display_image(source, "--source")
    if src is None:
        log.warning(
            "%s: no --source image: the look maps a neutral spread of colours to "
            "the reference's; give --source (the display image it is for) to "
            "match that image",
            reference,
        )
    return lut_match(ref, src, size=size)
