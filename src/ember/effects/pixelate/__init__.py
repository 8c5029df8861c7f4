"""Pixelate and posterize: big square pixels with few colour levels.

The image is cut into ``block`` x ``block`` pixel cells from its top-left
corner; every pixel of a cell takes the colour at the cell's centre (bilinear
from the four nearest pixels, so an even ``block`` averages the central 2x2).
Cells cut by the right or bottom edge are sampled at the centre of their part
inside the image.

With ``levels`` > 0, each colour channel is then clamped to [0, 1] and rounded
to the nearest of ``levels`` evenly spaced values ``k / (levels - 1)``
(posterize); ``levels = 0`` leaves the colour as sampled. With ``srgb`` the
rounding is done on sRGB-encoded values (IEC 61966-2-1) and decoded again, so
the levels are spaced evenly to the eye on linear colour. Display-referred by
default (after the tone map), where the colour is encoded already and ``srgb``
stays off. Alpha is pixelated but not posterized.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ember.frame import InputError, ScreenPass, param

__all__ = ["Pixelate", "pixelate_quantize", "pixelate_reference"]


@dataclass(frozen=True)
class Pixelate(ScreenPass):
    """Pixelate (square cells) and posterize (few levels per channel).

    Attributes
    ----------
    block
        Cell size in pixels, an integer 1-256 (1 keeps every pixel). Default 8.
    levels
        Levels per colour channel, an integer: 0 (off, the default) or 2-256.
    srgb
        Posterize sRGB-encoded values (for linear colour, e.g. a pass placed
        before the tone map) instead of the values as they are. Default False.
    """

    wgsl = "pixelate.wgsl"
    after = "tonemap"

    block: int = param(8, 1, 256)
    levels: int = param(0, 0, 256)
    srgb: bool = False

    def check(self) -> None:
        super().check()
        # One level is no image; 0 is the "off" value.
        if self.levels == 1:
            raise InputError(
                f"{type(self).__name__}.levels must be 0 (off) or 2-256, got 1"
            )


def _srgb_encode(c: np.ndarray) -> np.ndarray:
    hi = 1.055 * np.power(np.maximum(c, 0.0), 1.0 / 2.4) - 0.055
    return np.where(c <= 0.0031308, c * 12.92, hi)


def _srgb_decode(c: np.ndarray) -> np.ndarray:
    hi = np.power((c + 0.055) / 1.055, 2.4)
    return np.where(c <= 0.04045, c / 12.92, hi)


def pixelate_quantize(rgb: np.ndarray, p: Pixelate) -> np.ndarray:
    """The posterize step on colour values (identity when ``levels`` is 0)."""
    if p.levels == 0:
        return np.asarray(rgb, np.float64)
    v = np.clip(rgb, 0.0, 1.0)
    if p.srgb:
        v = _srgb_encode(v)
    n = p.levels - 1
    q = np.floor(v * n + 0.5) / n
    return _srgb_decode(q) if p.srgb else q


def pixelate_reference(image: np.ndarray, p: Pixelate) -> np.ndarray:
    """The pass in numpy (float64), on ``(H, W, 3|4)`` images."""
    src = np.array(image, np.float64)
    h, w = src.shape[:2]
    b = p.block

    def centres(n):
        start = np.arange(n) // b * b
        return 0.5 * (start + np.minimum(start + b, n))

    qy, qx = np.meshgrid(centres(h), centres(w), indexing="ij")
    px, py = qx - 0.5, qy - 0.5
    x0, y0 = np.floor(px), np.floor(py)
    fx, fy = (px - x0)[..., None], (py - y0)[..., None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)

    def at(x, y):
        return src[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)]

    top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx
    bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx
    out = top * (1.0 - fy) + bottom * fy
    out[..., :3] = pixelate_quantize(out[..., :3], p)
    return out
