"""Contrast Adaptive Sharpening: AMD FidelityFX CAS (Lottes 2019), no scaling.

Each pixel is sharpened with a cross-shaped kernel (centre 1, four neighbours
``w <= 0``), normalised to keep flat areas unchanged. The negative lobe ``w``
adapts to the local contrast: ``w = peak * sqrt(min(mn, 2 - mx) / mx)`` from
the soft minimum ``mn`` and maximum ``mx`` of the 3x3 neighbourhood (cross
plus diagonals, the reference's ``CAS_BETTER_DIAGONALS`` variant), so the
filter backs off where the neighbourhood is already near 0 or 1 (strong
edges do not ring or clip) and sharpens soft, low-contrast detail most.
``peak = -1 / lerp(8, 5, sharpness)``: even ``sharpness = 0`` sharpens a
little (``peak = -1/8``), as in the reference. The green channel's weight
filters all three channels (the reference's default path), and the result is
clamped to [0, 1].

The reference (``ffx_cas.h``) asks for linear input in [0, 1] with 1.0 at the
display's peak, after tone mapping, and warns that perceptual (sRGB, gamma
2.2) input over-sharpens. ember's colour after the tone map is display-
referred and sRGB-encoded, so the pass sits there and by default
(``decode_srgb``) decodes it, sharpens in linear light and encodes the result
again (the reference's sRGB integration; the FidelityFX SDK's
``FFX_CAS_COLOR_SPACE_SRGB_INPUT_OUTPUT``). Before the tone map, on
scene-linear HDR colour, it would clip everything above 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ember.frame import ScreenPass, param

__all__ = ["ContrastAdaptiveSharpening", "cas_reference"]


@dataclass(frozen=True)
class ContrastAdaptiveSharpening(ScreenPass):
    """FidelityFX Contrast Adaptive Sharpening (sharpen only, no scaling).

    Attributes
    ----------
    sharpness
        Strength of the negative lobe, 0-1 (unitless): the peak weight of the
        four neighbours is ``-1 / lerp(8, 5, sharpness)``, from -1/8 (the
        reference's default, least ringing) to -1/5 (most). Even 0 sharpens.
        Default 0.5.
    decode_srgb
        Filter in linear light: decode the sRGB-encoded display colour before
        filtering and encode the result again. False filters the values as
        they are (for colour that is already linear, in [0, 1]). Default True.
    """

    wgsl = "cas.wgsl"
    after = "tonemap"
    name = "cas"

    sharpness: float = param(0.5, 0.0, 1.0)
    decode_srgb: bool = True


def _srgb_decode(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _srgb_encode(c: np.ndarray) -> np.ndarray:
    hi = 1.055 * np.maximum(c, 0.0) ** (1.0 / 2.4) - 0.055
    return np.where(c <= 0.0031308, c * 12.92, hi)


def _taps(rgb: np.ndarray) -> list[np.ndarray]:
    """The 3x3 neighbourhood a..i (row by row), clamped at the image's edges."""
    h, w = rgb.shape[:2]
    p = np.pad(rgb, ((1, 1), (1, 1), (0, 0)), mode="edge")
    return [
        p[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
        for dy in (-1, 0, 1)
        for dx in (-1, 0, 1)
    ]


def _weight(taps, s: ContrastAdaptiveSharpening) -> np.ndarray:
    a, b, c, d, e, f, g, h, i = taps
    mn_cross = np.minimum.reduce([b, d, e, f, h])
    mx_cross = np.maximum.reduce([b, d, e, f, h])
    mn = mn_cross + np.minimum.reduce([mn_cross, a, c, g, i])
    mx = mx_cross + np.maximum.reduce([mx_cross, a, c, g, i])
    amp = np.sqrt(np.clip(np.minimum(mn, 2.0 - mx) / np.maximum(mx, 1e-30), 0.0, 1.0))
    peak = -1.0 / (8.0 + (5.0 - 8.0) * s.sharpness)
    return amp[..., 1] * peak


def cas_reference(image: np.ndarray, s: ContrastAdaptiveSharpening) -> np.ndarray:
    """The pass in numpy (float64), on ``(H, W, 3|4)`` images; alpha is kept.

    Pixels outside the image repeat the nearest edge pixel (as the pass's
    clamped loads do).
    """
    img = np.asarray(image, np.float64)
    rgb = img[..., :3]
    if s.decode_srgb:
        rgb = _srgb_decode(rgb)
    taps = _taps(rgb)
    w = _weight(taps, s)[..., None]
    _, b, _, d, e, f, _, h, _ = taps
    out_rgb = np.clip((w * (b + d + f + h) + e) / (1.0 + 4.0 * w), 0.0, 1.0)
    if s.decode_srgb:
        out_rgb = _srgb_encode(out_rgb)
    out = img.copy()
    out[..., :3] = out_rgb
    return out
