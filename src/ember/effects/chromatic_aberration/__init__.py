"""Chromatic aberration: lateral (transverse) colour fringes of a lens.

A lens whose magnification depends on wavelength images red and blue at
slightly different scales than green, so colour edges fringe more the further
they are from the optical axis. The pass reads each channel at a radially
scaled position around the image centre: at pixel ``p`` (pixel units, centre
``c``) a wavelength with displacement factor ``t`` is read at ``c + (p - c) *
(1 - strength * t)``, so what it shows moves outward (``t > 0``) by ``strength
* t`` times its distance from the centre: ``strength`` half-diagonals in a
corner. The scale is the same on both axes, so the fringes are round on any
aspect ratio. Red has ``t = 1``, green ``t = 0`` (unchanged) and blue ``t =
blue_shift``.

With ``samples = 3`` each channel is one tap. More samples smear the
spectrum: ``samples`` taps at ``tau = k / (samples - 1)`` along it (0 red, 0.5
green, 1 blue), displaced by ``t = 1 - 2 tau`` on the red half and
``blue_shift * (2 tau - 1)`` on the blue half, each channel the average of the
taps weighted by its tent response (``R = max(0, 1 - 2 tau)``, ``G = max(0, 1
- |2 tau - 1|)``, ``B = max(0, 2 tau - 1)``). The responses sum to 1 at every
``tau``, so flat regions keep their colour. Taps are bilinear (from the four
nearest pixels, clamped to the edge), computed in the shader so that every
input format filters alike.

The default place is ``before="bloom"``: a lens's aberration happens in
scene-linear light, before the sensor records the image, so the pass runs on
the linear HDR colour after exposure metering (and any temporal
antialiasing, which should not see the fringes), ahead of bloom, grading and
the display transform. ``.at(after="tonemap")`` makes it a display-referred
look instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ember.frame import ScreenPass, param

__all__ = [
    "ChromaticAberration",
    "chromatic_aberration_reference",
    "chromatic_aberration_taps",
]


@dataclass(frozen=True)
class ChromaticAberration(ScreenPass):
    """Lateral chromatic aberration, radial about the image centre.

    Attributes
    ----------
    strength
        Red's outward displacement in a corner, as a fraction of the
        half-diagonal, -0.1-0.1; it grows linearly from 0 at the centre.
        Negative values move red inward (and blue the other way). Default
        0.005 (about 5 pixels in the corner of a 1920x1080 image).
    blue_shift
        Blue's displacement as a multiple of red's, -1-1: -1 moves blue inward
        as far as red moves outward, 0 keeps blue with green. Default -1.
    samples
        Taps along the spectrum, 3-32: 3 is one tap per channel (sharp red,
        green and blue fringes), more blend them into a smooth spectral smear
        at the cost of a tap each. Default 3.
    """

    wgsl = "chromatic_aberration.wgsl"
    after = None
    before = "bloom"

    strength: float = param(0.005, -0.1, 0.1)
    blue_shift: float = param(-1.0, -1.0, 1.0)
    samples: int = param(3, 3, 32)


def _bilinear(image: np.ndarray, qx: np.ndarray, qy: np.ndarray) -> np.ndarray:
    """``image`` at pixel positions ``(qx, qy)`` (pixel centres at k + 0.5),
    bilinear from the four nearest pixels, indices clamped to the edge."""
    h, w = image.shape[:2]
    px, py = qx - 0.5, qy - 0.5
    x0, y0 = np.floor(px), np.floor(py)
    fx, fy = (px - x0)[..., None], (py - y0)[..., None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)

    def at(x, y):
        return image[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)]

    top = at(x0, y0) * (1.0 - fx) + at(x0 + 1, y0) * fx
    bottom = at(x0, y0 + 1) * (1.0 - fx) + at(x0 + 1, y0 + 1) * fx
    return top * (1.0 - fy) + bottom * fy


def chromatic_aberration_taps(ca: ChromaticAberration) -> list[tuple]:
    """``(t, (wr, wg, wb))`` of each tap: its displacement factor and its
    weights for red, green and blue (see the module docs)."""
    n = ca.samples
    taps = []
    for k in range(n):
        tau = k / (n - 1)
        t = 1.0 - 2.0 * tau if tau < 0.5 else ca.blue_shift * (2.0 * tau - 1.0)
        weights = (
            max(0.0, 1.0 - 2.0 * tau),
            max(0.0, 1.0 - abs(2.0 * tau - 1.0)),
            max(0.0, 2.0 * tau - 1.0),
        )
        taps.append((t, weights))
    return taps


def chromatic_aberration_reference(
    image: np.ndarray, ca: ChromaticAberration
) -> np.ndarray:
    """The pass in numpy (float64), on ``(H, W, 3|4)`` images; alpha is kept."""
    src = np.array(image, np.float64)
    h, w = src.shape[:2]
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    dx, dy = x + 0.5 - 0.5 * w, y + 0.5 - 0.5 * h
    total = np.zeros((h, w, 3))
    weight = np.zeros(3)
    for t, wts in chromatic_aberration_taps(ca):
        k = 1.0 - ca.strength * t
        tap = _bilinear(src[..., :3], 0.5 * w + dx * k, 0.5 * h + dy * k)
        total += tap * np.asarray(wts)
        weight += wts
    out = src.copy()
    out[..., :3] = total / weight
    return out
