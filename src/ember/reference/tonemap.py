"""Float64 numpy references of every tone-mapping operator and output encoding.

These mirror ``ember/effects/tonemap/tonemap.wgsl`` step for step and are the
ground truth the GPU pass is tested against; they take and return ``(..., 3)``
arrays of scene-linear Rec.709 (sRGB primaries) colour.

Sources
-------
- Reinhard, Stark, Shirley, Ferwerda, "Photographic Tone Reproduction for
  Digital Images", SIGGRAPH 2002 (simple and extended operators).
- Hable, "Filmic Tonemapping Operators" / "Uncharted 2: HDR Lighting", GDC 2010.
- Narkowicz, "ACES Filmic Tone Mapping Curve", 2015.
- Hill, BakingLab ``ACES.hlsl``, 2016 (fit of the RRT + sRGB ODT).
- Academy Color Encoding System 1.x CTL (aces-dev): ``RRT.ctl``,
  ``ODT.Academy.RGBmonitor_100nits_dim.ctl``, ``ACESlib.Tonescales.ctl``,
  ``ACESlib.SSTS.ctl``, ``ACESlib.OutputTransforms.ctl`` and
  ``ODT.Academy.Rec2020_1000nits_15nits_ST2084.ctl``.
- Sobotka, AgX (2022), in the polynomial formulation used by Filament and
  Blender-compatible real-time ports, with its default, punchy and golden looks.
- Khronos 3D Formats Working Group, "PBR Neutral Tone Mapping", 2024.
- SMPTE ST 2084:2014 (PQ) and IEC 61966-2-1 (sRGB).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = [
    "OPERATORS",
    "aces_hdr_pq1000",
    "aces_sdr",
    "agx",
    "apply",
    "hable",
    "hill",
    "linear",
    "narkowicz",
    "pbr_neutral",
    "pq_encode",
    "reinhard",
    "reinhard_extended",
    "srgb_encode",
]

OPERATORS = (
    "linear",
    "reinhard",
    "reinhard_extended",
    "hable",
    "aces_narkowicz",
    "aces_hill",
    "aces",
    "agx",
    "pbr_neutral",
)

# -- colour-space matrices, derived from the primaries ------------------------

_AP0 = ((0.7347, 0.2653), (0.0, 1.0), (0.0001, -0.0770))
_AP1 = ((0.713, 0.293), (0.165, 0.830), (0.128, 0.044))
_REC709 = ((0.64, 0.33), (0.30, 0.60), (0.15, 0.06))
_REC2020 = ((0.708, 0.292), (0.170, 0.797), (0.131, 0.046))
_ACES_WHITE = (0.32168, 0.33767)
_D65 = (0.3127, 0.3290)

_BRADFORD = np.array(
    [
        [0.8951, 0.2664, -0.1614],
        [-0.7502, 1.7135, 0.0367],
        [0.0389, -0.0685, 1.0296],
    ]
)


def _xyz(xy) -> np.ndarray:
    x, y = xy
    return np.array([x / y, 1.0, (1.0 - x - y) / y])


def rgb_to_xyz(primaries, white) -> np.ndarray:
    """Normalised primary matrix (RGB -> CIE XYZ, Y of white = 1)."""
    p = np.stack([_xyz(c) for c in primaries], axis=1)
    s = np.linalg.solve(p, _xyz(white))
    return p * s


def bradford(src_white, dst_white) -> np.ndarray:
    """Von Kries adaptation in the Bradford cone space (XYZ -> XYZ)."""
    a = _BRADFORD @ _xyz(src_white)
    b = _BRADFORD @ _xyz(dst_white)
    return np.linalg.inv(_BRADFORD) @ np.diag(b / a) @ _BRADFORD


AP0_TO_XYZ = rgb_to_xyz(_AP0, _ACES_WHITE)
AP1_TO_XYZ = rgb_to_xyz(_AP1, _ACES_WHITE)
XYZ_TO_AP1 = np.linalg.inv(AP1_TO_XYZ)
AP0_TO_AP1 = XYZ_TO_AP1 @ AP0_TO_XYZ
REC709_TO_XYZ = rgb_to_xyz(_REC709, _D65)
REC2020_TO_XYZ = rgb_to_xyz(_REC2020, _D65)
D65_TO_D60 = bradford(_D65, _ACES_WHITE)
D60_TO_D65 = bradford(_ACES_WHITE, _D65)
#: ACES input transform for linear Rec.709: Rec.709 (D65) -> ACES2065-1 (AP0).
REC709_TO_AP0 = np.linalg.inv(AP0_TO_XYZ) @ D65_TO_D60 @ REC709_TO_XYZ
#: ODT: AP1 (D60) -> display Rec.709 (D65) with the Bradford CAT.
AP1_TO_REC709_D65 = np.linalg.inv(REC709_TO_XYZ) @ D60_TO_D65 @ AP1_TO_XYZ
#: Rec.709 -> Rec.2020, both D65.
REC709_TO_REC2020 = np.linalg.inv(REC2020_TO_XYZ) @ REC709_TO_XYZ
_AP1_Y = AP1_TO_XYZ[1]


def _sat_matrix(s: float) -> np.ndarray:
    """ACES ``calc_sat_adjust_matrix``: blend towards AP1 luminance by ``1 - s``."""
    return (1.0 - s) * np.tile(_AP1_Y, (3, 1)) + s * np.eye(3)


RRT_SAT = _sat_matrix(0.96)
ODT_SAT = _sat_matrix(0.93)


def _mul(m: np.ndarray, c: np.ndarray) -> np.ndarray:
    return c @ m.T


# -- simple curves -------------------------------------------------------------


def linear(c: np.ndarray) -> np.ndarray:
    """Clamp to the displayable range [0, 1]."""
    return np.clip(c, 0.0, 1.0)


def reinhard(c: np.ndarray) -> np.ndarray:
    """Reinhard et al. 2002 ``x / (1 + x)``, applied per channel."""
    return c / (1.0 + c)


def reinhard_extended(c: np.ndarray, white: float = 4.0) -> np.ndarray:
    """Reinhard et al. 2002 eq. 4 per channel: ``white`` maps to exactly 1."""
    return np.minimum(c * (1.0 + c / (white * white)) / (1.0 + c), 1.0)


HABLE_DEFAULTS = {"a": 0.15, "b": 0.50, "c": 0.10, "d": 0.20, "e": 0.02, "f": 0.30}


def _hable_curve(x, a, b, c, d, e, f):
    return (x * (a * x + c * b) + d * e) / (x * (a * x + b) + d * f) - e / f


def hable(
    c: np.ndarray,
    *,
    a: float = 0.15,
    b: float = 0.50,
    c_: float = 0.10,
    d: float = 0.20,
    e: float = 0.02,
    f: float = 0.30,
    white: float = 11.2,
) -> np.ndarray:
    """Hable's Uncharted 2 filmic curve per channel, normalised so ``white`` -> 1."""
    num = _hable_curve(c, a, b, c_, d, e, f)
    return np.clip(num / _hable_curve(white, a, b, c_, d, e, f), 0.0, 1.0)


def narkowicz(c: np.ndarray) -> np.ndarray:
    """Narkowicz 2015 ACES fit, with his 0.6 pre-exposure to match the RRT+ODT."""
    x = 0.6 * c
    return np.clip((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14), 0, 1)


_HILL_IN = np.array(
    [
        [0.59719, 0.35458, 0.04823],
        [0.07600, 0.90834, 0.01566],
        [0.02840, 0.13383, 0.83777],
    ]
)
_HILL_OUT = np.array(
    [
        [1.60475, -0.53108, -0.07367],
        [-0.10208, 1.10813, -0.00605],
        [-0.00327, -0.07276, 1.07602],
    ]
)


def hill(c: np.ndarray) -> np.ndarray:
    """Hill's BakingLab fit: input matrix, rational RRT+ODT fit, output matrix."""
    v = _mul(_HILL_IN, c)
    a = v * (v + 0.0245786) - 0.000090537
    b = v * (0.983729 * v + 0.4329510) + 0.238081
    return np.clip(_mul(_HILL_OUT, a / b), 0.0, 1.0)


# -- ACES 1.x reference ----------------------------------------------------------

_BSPLINE = np.array([[0.5, -1.0, 0.5], [-1.0, 1.0, 0.5], [0.5, 0.0, 0.0]])


@dataclass(frozen=True)
class AcesSpline:
    """A segmented quadratic B-spline tone scale in log10-log10 (ACES CTL).

    ``low``/``high`` are the B-spline coefficients of the two halves (each
    ``knots + 2`` long), ``x``/``y`` the log10 of the min, mid and max points.
    """

    low: tuple[float, ...]
    high: tuple[float, ...]
    log_x: tuple[float, float, float]
    log_y: tuple[float, float, float]
    slope_low: float
    slope_high: float
    knots: int


def _spline_half(logx, x0, x1, coefs, knots):
    kc = (knots - 1) * (logx - x0) / (x1 - x0)
    j = np.clip(np.floor(kc), 0, knots - 2).astype(int)
    t = kc - j
    cf = np.asarray(coefs)
    c0, c1, c2 = cf[j], cf[j + 1], cf[j + 2]
    return t * t * (0.5 * c0 - c1 + 0.5 * c2) + t * (c1 - c0) + 0.5 * (c0 + c1)


def spline_eval(x: np.ndarray, s: AcesSpline) -> np.ndarray:
    """Evaluate ``s`` on linear values ``x`` (``segmented_spline_c5/c9_fwd``)."""
    logx = np.log10(np.maximum(x, 5.96046448e-08))
    lx0, lx1, lx2 = s.log_x
    ly0, _, ly2 = s.log_y
    lo = _spline_half(np.clip(logx, lx0, lx1), lx0, lx1, s.low, s.knots)
    hi = _spline_half(np.clip(logx, lx1, lx2), lx1, lx2, s.high, s.knots)
    logy = np.where(logx < lx1, lo, hi)
    logy = np.where(logx <= lx0, (logx - lx0) * s.slope_low + ly0, logy)
    logy = np.where(logx >= lx2, (logx - lx2) * s.slope_high + ly2, logy)
    return 10.0**logy


#: RRT tone scale, ``segmented_spline_c5_fwd`` with the RRT parameters.
C5_RRT = AcesSpline(
    low=(-4.0, -4.0, -3.1573765773, -0.4852499958, 1.8477324706, 1.8477324706),
    high=(-0.7185482425, 2.0810307172, 3.6681241237, 4.0, 4.0, 4.0),
    log_x=(
        float(np.log10(0.18 * 2.0**-15)),
        float(np.log10(0.18)),
        float(np.log10(0.18 * 2.0**18)),
    ),
    log_y=(-4.0, float(np.log10(4.8)), 4.0),
    slope_low=0.0,
    slope_high=0.0,
    knots=4,
)


@lru_cache(maxsize=None)
def c9_odt_48nits() -> AcesSpline:
    """ODT tone scale for 48-nit cinema (``segmented_spline_c9_fwd``)."""

    def c5(v: float) -> float:
        return float(np.log10(spline_eval(np.array(v), C5_RRT)))

    return AcesSpline(
        low=(
            -1.6989700043,
            -1.6989700043,
            -1.4779000000,
            -1.2291000000,
            -0.8648000000,
            -0.4480000000,
            0.0051800000,
            0.4511080334,
            0.9113744414,
            0.9113744414,
        ),
        high=(
            0.5154386965,
            0.8470437783,
            1.1358000000,
            1.3802000000,
            1.5197000000,
            1.5985000000,
            1.6467000000,
            1.6746091357,
            1.6878733390,
            1.6878733390,
        ),
        log_x=(c5(0.18 * 2.0**-6.5), c5(0.18), c5(0.18 * 2.0**6.5)),
        log_y=(float(np.log10(0.02)), float(np.log10(4.8)), float(np.log10(48.0))),
        slope_low=0.0,
        slope_high=0.04,
        knots=8,
    )


def _interp(table, p):
    (x0, y0), (x1, y1) = table
    return float(np.interp(p, [x0, x1], [y0, y1]))


@lru_cache(maxsize=None)
def ssts(y_min: float = 0.0001, y_mid: float = 15.0, y_max: float = 1000.0):
    """The ACES 1.1 single-stage tone scale (``ACESlib.SSTS.ctl``) as a spline.

    Builds ``init_TsParams`` for the luminance range, then shifts exposure so
    that ACES 0.18 lands on ``y_mid`` nits (the CTL's ``expShift``).
    """
    min_table = ((np.log10(0.0001), -15.0), (np.log10(0.02), -6.5))
    max_table = ((np.log10(48.0), 6.5), (np.log10(10000.0), 18.0))
    x_min = 0.18 * 2.0 ** _interp(min_table, np.log10(y_min))
    x_max = 0.18 * 2.0 ** _interp(max_table, np.log10(y_max))
    mid_slope = 1.55
    lxmin, lxmid, lxmax = np.log10([x_min, 0.18, x_max])
    lymin, lymid, lymax = np.log10([y_min, 4.8, y_max])
    inc_lo = (lxmid - lxmin) / 3.0
    inc_hi = (lxmax - lxmid) / 3.0
    pct_lo = _interp(((-15.0, 0.18), (-6.5, 0.35)), np.log2(x_min / 0.18))
    pct_hi = _interp(((6.5, 0.89), (18.0, 0.90)), np.log2(x_max / 0.18))
    low = [
        lymin,
        lymin,
        lymin + pct_lo * (lymid - lymin),
        lymid - mid_slope * 0.5 * inc_lo,
        lymid + mid_slope * 0.5 * inc_lo,
    ]
    high = [
        lymid - mid_slope * 0.5 * inc_hi,
        lymid + mid_slope * 0.5 * inc_hi,
        lymid + pct_hi * (lymax - lymid),
        lymax,
        lymax,
    ]
    low.append(low[-1])
    high.append(high[-1])

    def make(shift_stops: float) -> AcesSpline:
        d = shift_stops * np.log10(2.0)
        return AcesSpline(
            low=tuple(low),
            high=tuple(high),
            log_x=(lxmin - d, lxmid - d, lxmax - d),
            log_y=(lymin, lymid, lymax),
            slope_low=0.0,
            slope_high=0.0,
            knots=4,
        )

    base = make(0.0)
    # expShift = log2(inv_ssts(y_mid)) - log2(0.18), inverted numerically: the
    # spline is strictly increasing between its end points.
    lo, hi = x_min, x_max
    for _ in range(200):
        m = np.sqrt(lo * hi)
        if spline_eval(np.array(m), base) < y_mid:
            lo = m
        else:
            hi = m
    return make(float(np.log2(np.sqrt(lo * hi)) - np.log2(0.18)))


def _rgb_to_saturation(c):
    tiny = 1e-10
    mx = np.maximum(c.max(axis=-1), tiny)
    mn = np.maximum(c.min(axis=-1), tiny)
    return (mx - mn) / np.maximum(c.max(axis=-1), 1e-2)


def _rgb_to_yc(c, radius_weight=1.75):
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    chroma = np.sqrt(np.maximum(b * (b - g) + g * (g - r) + r * (r - b), 0.0))
    return (b + g + r + radius_weight * chroma) / 3.0


def _sigmoid_shaper(x):
    t = np.maximum(1.0 - np.abs(x / 2.0), 0.0)
    return (1.0 + np.sign(x) * (1.0 - t * t)) / 2.0


def _glow_fwd(yc, gain, mid):
    return np.where(
        yc <= 2.0 / 3.0 * mid,
        gain,
        np.where(yc >= 2.0 * mid, 0.0, gain * (mid / np.maximum(yc, 1e-10) - 0.5)),
    )


def _rgb_to_hue(c):
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    hue = np.degrees(np.arctan2(np.sqrt(3.0) * (g - b), 2.0 * r - g - b))
    hue = np.where((r == g) & (g == b), 0.0, hue)
    return np.where(hue < 0.0, hue + 360.0, hue)


def _cubic_basis_shaper(x, w):
    kc = (x + w / 2.0) * 4.0 / w
    j = np.floor(kc)
    t = kc - j
    t2, t3 = t * t, t * t * t
    y = np.select(
        [j == 0, j == 1, j == 2, j == 3],
        [
            t3 / 6.0,
            (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
            (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
            (-t3 + 3.0 * t2 - 3.0 * t + 1.0) / 6.0,
        ],
        0.0,
    )
    inside = (x > -w / 2.0) & (x < w / 2.0)
    return np.where(inside, y * 1.5, 0.0)


def _rrt_sweeteners(aces):
    """RRT glow module, red modifier, clamps, AP1 and global desaturation."""
    sat = _rgb_to_saturation(aces)
    s = _sigmoid_shaper((sat - 0.4) / 0.2)
    aces = aces * (1.0 + _glow_fwd(_rgb_to_yc(aces), 0.05 * s, 0.08))[..., None]
    hue = _rgb_to_hue(aces)
    centred = np.where(hue > 180.0, hue - 360.0, hue)
    w = _cubic_basis_shaper(centred, 135.0)
    red = aces[..., 0] + w * sat * (0.03 - aces[..., 0]) * (1.0 - 0.82)
    aces = np.concatenate([red[..., None], aces[..., 1:]], axis=-1)
    aces = np.maximum(aces, 0.0)
    ap1 = np.maximum(_mul(AP0_TO_AP1, aces), 0.0)
    return _mul(RRT_SAT, ap1)


def _dark_to_dim(lin_ap1, gamma=0.9811):
    y = np.maximum(lin_ap1 @ _AP1_Y, 0.0)
    scale = np.where(y > 0.0, np.power(np.maximum(y, 1e-30), gamma - 1.0), 0.0)
    return lin_ap1 * scale[..., None]


def aces_sdr(c: np.ndarray) -> np.ndarray:
    """ACES 1.x RRT + SDR video ODT (100 nits, dim surround), linear Rec.709 out.

    Scene-linear Rec.709 in; display-linear Rec.709 in [0, 1] out (before the
    display encoding), as OCIO's "ACES 1.0 - SDR Video" view.
    """
    ap1 = _rrt_sweeteners(_mul(REC709_TO_AP0, c))
    y = spline_eval(spline_eval(ap1, C5_RRT), c9_odt_48nits())
    lin = (y - 0.02) / (48.0 - 0.02)
    lin = _mul(ODT_SAT, _dark_to_dim(lin))
    return np.clip(_mul(AP1_TO_REC709_D65, lin), 0.0, 1.0)


#: AP1 (D60) -> Rec.2020 RGB without adaptation: the "Rec.2020 limited" clip.
AP1_TO_REC2020_NOCAT = np.linalg.inv(REC2020_TO_XYZ) @ AP1_TO_XYZ
#: Limited Rec.2020 (D60 XYZ) -> Rec.2020 D65 display primaries, with the CAT.
REC2020_LIM_TO_DISPLAY = np.linalg.inv(REC2020_TO_XYZ) @ D60_TO_D65 @ REC2020_TO_XYZ


def aces_hdr_pq1000(c: np.ndarray) -> np.ndarray:
    """ACES 1.1 HDR ODT, 1000 nits, Rec.2020 limited, ST 2084 encoded in [0, 1].

    Follows ``ODT.Academy.Rec2020_1000nits_15nits_ST2084`` (dark surround,
    stretched black) with the limit to Rec.2020 primaries applied before the
    D60 -> D65 adaptation, as OCIO's "Rec.2100-PQ - Display" view does.
    """
    ap1 = _rrt_sweeteners(_mul(REC709_TO_AP0, c))
    y = spline_eval(ap1, ssts())
    lin = (y - 0.0001) / (1000.0 - 0.0001)
    lim = np.clip(_mul(AP1_TO_REC2020_NOCAT, lin), 0.0, 1.0)
    rgb = _mul(REC2020_LIM_TO_DISPLAY, lim)
    return pq_encode(np.maximum(rgb, 0.0) * 1000.0)


# -- AgX -----------------------------------------------------------------------

AGX_INSET = np.array(
    [
        [0.842479062253094, 0.0784335999999992, 0.0792237451477643],
        [0.0423282422610123, 0.878468636469772, 0.0791661274605434],
        [0.0423756549057051, 0.0784336, 0.879142973793104],
    ]
)
AGX_OUTSET = np.array(
    [
        [1.19687900512017, -0.0980208811401368, -0.0990297440797205],
        [-0.0528968517574562, 1.15190312990417, -0.0989611768448433],
        [-0.0529716355144438, -0.0980434501171241, 1.15107367264116],
    ]
)
AGX_MIN_EV = -12.47393
AGX_MAX_EV = 4.026069
#: ASC-CDL-style looks applied in AgX's encoded space: slope, power, saturation.
AGX_LOOKS = {
    "default": ((1.0, 1.0, 1.0), 1.0, 1.0),
    "golden": ((1.0, 0.9, 0.5), 0.8, 0.8),
    "punchy": ((1.0, 1.0, 1.0), 1.35, 1.4),
}


def agx(c: np.ndarray, look: str = "default") -> np.ndarray:
    """AgX: inset, log2 encode over 16.5 stops, sigmoid fit, look, outset."""
    x = _mul(AGX_INSET, np.maximum(c, 0.0))
    x = np.clip(np.log2(np.maximum(x, 1e-10)), AGX_MIN_EV, AGX_MAX_EV)
    x = (x - AGX_MIN_EV) / (AGX_MAX_EV - AGX_MIN_EV)
    x2 = x * x
    x4 = x2 * x2
    x = (
        15.5 * x4 * x2
        - 40.14 * x4 * x
        + 31.96 * x4
        - 6.868 * x2 * x
        + 0.4298 * x2
        + 0.1191 * x
        - 0.00232
    )
    slope, power, sat = AGX_LOOKS[look]
    luma = x @ np.array([0.2126, 0.7152, 0.0722])
    x = np.power(np.maximum(x * np.asarray(slope), 0.0), power)
    x = luma[..., None] + sat * (x - luma[..., None])
    x = _mul(AGX_OUTSET, x)
    return np.clip(np.power(np.maximum(x, 0.0), 2.2), 0.0, 1.0)


# -- Khronos PBR Neutral ---------------------------------------------------------


def pbr_neutral(c: np.ndarray) -> np.ndarray:
    """Khronos PBR Neutral tone mapping, exactly the reference formula."""
    start = 0.8 - 0.04
    desat = 0.15
    x = c.min(axis=-1)
    offset = np.where(x < 0.08, x - 6.25 * x * x, 0.04)
    c = c - offset[..., None]
    peak = c.max(axis=-1)
    d = 1.0 - start
    new_peak = 1.0 - d * d / (peak + d - start)
    g = 1.0 - 1.0 / (desat * (peak - new_peak) + 1.0)
    compressed = c * (new_peak / np.where(peak > 0, peak, 1.0))[..., None]
    compressed = compressed * (1.0 - g[..., None]) + new_peak[..., None] * g[..., None]
    return np.where((peak < start)[..., None], c, compressed)


# -- encodings --------------------------------------------------------------------


def srgb_encode(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 sRGB encoding of display-linear values."""
    c = np.asarray(c, np.float64)
    hi = 1.055 * np.power(np.maximum(c, 0.0), 1.0 / 2.4) - 0.055
    return np.where(c <= 0.0031308, c * 12.92, hi)


def pq_encode(nits: np.ndarray) -> np.ndarray:
    """SMPTE ST 2084 inverse EOTF: absolute luminance (cd/m^2) -> signal [0, 1]."""
    m1, m2 = 2610.0 / 16384.0, 2523.0 / 4096.0 * 128.0
    c1, c2, c3 = 3424.0 / 4096.0, 2413.0 / 4096.0 * 32.0, 2392.0 / 4096.0 * 32.0
    lp = np.power(np.clip(nits / 10000.0, 0.0, 1.0), m1)
    return np.power((c1 + c2 * lp) / (1.0 + c3 * lp), m2)


def apply(
    rgb: np.ndarray,
    operator: str,
    *,
    output: str = "srgb",
    exposure: float = 1.0,
    look: str = "default",
    white: float = 4.0,
    hable_params: dict | None = None,
) -> np.ndarray:
    """Reference of the whole tone-map pass: exposure, operator, encoding.

    Parameters
    ----------
    rgb
        ``(..., 3)`` scene-linear Rec.709.
    operator
        One of :data:`OPERATORS`.
    output
        ``"srgb"`` (sRGB-encoded), ``"pq1000"`` (PQ, Rec.2020; ``aces`` uses the
        HDR ODT, other operators place display white at 100 nits) or
        ``"linear"`` (exposure only).
    exposure
        Linear multiplier applied first.
    look
        AgX look.
    white
        Reinhard extended white point (scene-linear).
    hable_params
        Hable ``a``..``f`` and ``white``.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` float64 output values.
    """
    c = np.maximum(np.asarray(rgb, np.float64)[..., :3], 0.0) * exposure
    if output == "linear":
        return c
    if operator == "aces" and output == "pq1000":
        return aces_hdr_pq1000(c)
    hp = dict(hable_params or {})
    if "c" in hp:
        hp["c_"] = hp.pop("c")
    fn = {
        "linear": linear,
        "reinhard": reinhard,
        "reinhard_extended": lambda v: reinhard_extended(v, white),
        "hable": lambda v: hable(v, **hp),
        "aces_narkowicz": narkowicz,
        "aces_hill": hill,
        "aces": aces_sdr,
        "agx": lambda v: agx(v, look),
        "pbr_neutral": pbr_neutral,
    }[operator]
    d = np.clip(fn(c), 0.0, 1.0)
    if output == "srgb":
        return srgb_encode(d)
    return pq_encode(np.maximum(_mul(REC709_TO_REC2020, d), 0.0) * 100.0)
