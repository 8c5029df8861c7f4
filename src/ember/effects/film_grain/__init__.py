"""Film grain: zero-mean monochrome noise, strongest in the mid-tones.

Each frame draws a fresh grain field from an integer hash of (lattice point,
frame index): the PCG hash of Jarzynski and Olano, "Hash Functions for GPU
Rendering" (JCGT 9(3), 2020), nested over the coordinates, its top 24 bits
mapped to a uniform variate in [0, 1) and centred and scaled to zero mean and
unit variance. The lattice is ``size`` pixels apart; between its points the
grain is interpolated with smoothstep weights and renormalised by the root of
the weights' sum of squares, so it keeps unit variance at every pixel whatever
its size. ``size = 1`` puts a lattice point on every pixel centre (white
noise).

The grain is added to every colour channel alike, scaled by ``intensity``
and by a luminance response ``w(L)``, ``L`` the Rec. 709 luminance of the
pixel clamped to [0, 1]::

    d = (L - midtone) / midtone        for L < midtone
    d = (L - midtone) / (1 - midtone)  otherwise
    w = (1 - d * d) ** response

``w`` is 1 at ``midtone`` and falls to 0 at black and white (a parabola on
either side, with zero slope at the peak); ``response = 0`` gives grain of one
strength everywhere. The result is not clipped (a display image clips on
write). Display-referred by default (after the tone map), where ``L`` is the
encoded, roughly perceptual value and grain is a look.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ember.frame import ScreenPass, param

__all__ = [
    "FilmGrain",
    "film_grain_noise",
    "film_grain_reference",
    "film_grain_response",
]


@dataclass(frozen=True)
class FilmGrain(ScreenPass):
    """Luminance-weighted film grain.

    Attributes
    ----------
    intensity
        Standard deviation of the grain where the response peaks, in units of
        the colour it is added to (display values after the tone map), 0-1.
        Default 0.04.
    size
        Grain size: spacing of the noise lattice in pixels, 1-16. 1 is a new
        value per pixel; larger values interpolate between lattice points for
        coarser, softer grain. Default 1.5.
    midtone
        Luminance (0-1 scale, clamped input) where the grain is strongest,
        0.05-0.95. Default 0.5.
    response
        Exponent of the fade toward black and white, 0-4: 0 keeps the grain
        equally strong at every luminance, 1 fades it along a parabola on
        either side of ``midtone``, larger values confine it closer to the
        mid-tones. Default 1.
    animated
        Draw a new grain field each frame (from the frame index); False keeps
        the same grain on every frame. Default True.
    """

    wgsl = "film_grain.wgsl"
    after = "tonemap"

    intensity: float = param(0.04, 0.0, 1.0)
    size: float = param(1.5, 1.0, 16.0)
    midtone: float = param(0.5, 0.05, 0.95)
    response: float = param(1.0, 0.0, 4.0)
    animated: bool = True


_M32 = np.uint64(0xFFFFFFFF)


def _pcg(v: np.ndarray) -> np.ndarray:
    """The PCG hash (Jarzynski and Olano 2020) on uint32 values (held in
    uint64 so that the products cannot overflow)."""
    v = v.astype(np.uint64) & _M32
    state = (v * np.uint64(747796405) + np.uint64(2891336453)) & _M32
    shift = (state >> np.uint64(28)) + np.uint64(4)
    word = (((state >> shift) ^ state) * np.uint64(277803737)) & _M32
    return (word >> np.uint64(22)) ^ word


def _grain_at(ix: np.ndarray, iy: np.ndarray, seed: int) -> np.ndarray:
    """Zero-mean, unit-variance uniform noise at integer lattice points."""
    s = _pcg(np.asarray([seed], np.uint64))[0]
    ux = ix.astype(np.int64).astype(np.uint64) & _M32
    uy = iy.astype(np.int64).astype(np.uint64) & _M32
    h = _pcg(ux + _pcg((uy + s) & _M32))
    u = (h >> np.uint64(8)).astype(np.float64) / 16777216.0
    return (u - 0.5) * np.sqrt(12.0)


def film_grain_noise(h: int, w: int, size: float, seed: int) -> np.ndarray:
    """The ``(h, w)`` unit-variance grain field the pass adds (before the
    response and intensity), for lattice spacing ``size`` and hash ``seed``."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    qx = (x + 0.5) / size - 0.5
    qy = (y + 0.5) / size - 0.5
    ix, iy = np.floor(qx), np.floor(qy)
    fx, fy = qx - ix, qy - iy
    sx = fx * fx * (3.0 - 2.0 * fx)
    sy = fy * fy * (3.0 - 2.0 * fy)
    wx = (1.0 - sx, sx)
    wy = (1.0 - sy, sy)
    total = np.zeros((h, w))
    norm = np.zeros((h, w))
    for j in (0, 1):
        for i in (0, 1):
            wt = wx[i] * wy[j]
            total += wt * _grain_at(ix + i, iy + j, seed)
            norm += wt * wt
    return total / np.sqrt(norm)


def film_grain_response(lum: np.ndarray, g: FilmGrain) -> np.ndarray:
    """The response ``w(L)`` (see the module docs) at luminances ``lum``."""
    L = np.clip(lum, 0.0, 1.0)
    m = g.midtone
    d = np.where(L < m, (L - m) / m, (L - m) / (1.0 - m))
    return np.maximum(1.0 - d * d, 1e-30) ** g.response


def film_grain_reference(image: np.ndarray, g: FilmGrain, frame: int = 0) -> np.ndarray:
    """The pass in numpy (float64), on ``(H, W, 3|4)`` images; alpha is kept.
    ``frame`` is the frame index the pass sees (ignored when not animated)."""
    h, w = image.shape[:2]
    seed = int(frame) if g.animated else 0
    out = np.array(image, np.float64)
    lum = out[..., :3] @ np.array([0.2126, 0.7152, 0.0722])
    amp = g.intensity * film_grain_response(lum, g)
    out[..., :3] += (amp * film_grain_noise(h, w, g.size, seed))[..., None]
    return out
