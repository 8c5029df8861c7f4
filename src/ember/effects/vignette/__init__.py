"""Vignette: the image darkens (or fades to a colour) toward its corners.

The falloff is radial and round on any aspect ratio: ``d`` is the distance
from the centre in units of the half-diagonal (0 at the centre, 1 in a
corner), and the image keeps ``1 - strength * smoothstep(radius, radius +
softness, d)`` of itself, the rest going to ``color``. Display-referred by
default (after the tone map), where a vignette is a look, not a lens effect.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ember.frame import Color, ScreenPass, param

__all__ = ["Vignette", "vignette_reference"]


@dataclass(frozen=True)
class Vignette(ScreenPass):
    """A radial vignette.

    Attributes
    ----------
    strength
        How much of the image the corners lose, 0-1. Default 0.4.
    radius
        Distance (half-diagonals) where the falloff begins, 0-1.5. Default 0.5.
    softness
        Width of the falloff in half-diagonals, 0.01-2. Default 0.6.
    color
        Linear colour the edges go to (display-encoded after the tone map).
        Default black.
    """

    wgsl = "vignette.wgsl"
    after = "tonemap"

    strength: float = param(0.4, 0.0, 1.0)
    radius: float = param(0.5, 0.0, 1.5)
    softness: float = param(0.6, 0.01, 2.0)
    color: Color = (0.0, 0.0, 0.0)


def vignette_reference(image: np.ndarray, v: Vignette) -> np.ndarray:
    """The pass in numpy (float64), on ``(H, W, 3|4)`` images; alpha is kept."""
    h, w = image.shape[:2]
    y, x = np.mgrid[0:h, 0:w]
    u = ((x + 0.5) / w - 0.5) * (w / h)
    t = (y + 0.5) / h - 0.5
    d = np.hypot(u, t) / np.hypot(0.5 * w / h, 0.5)
    e = np.clip((d - v.radius) / v.softness, 0.0, 1.0)
    keep = 1.0 - v.strength * e * e * (3.0 - 2.0 * e)
    out = np.array(image, np.float64)
    out[..., :3] = out[..., :3] * keep[..., None] + np.asarray(v.color) * (
        1.0 - keep[..., None]
    )
    return out
