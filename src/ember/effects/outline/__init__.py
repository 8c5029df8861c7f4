"""Outline: lines where the scene's depth jumps or its surface turns.

An image-space edge detector on the depth and normal buffers (after Saito and
Takahashi 1990, and Decaudin 1996). Each pixel is compared with its four
neighbours ``thickness`` pixels away along x and y; of two pixels that
straddle an edge the nearer one is drawn, so silhouettes are ``thickness``
pixels wide and lie on the object. A pair is an edge when

* the neighbour is sky and the pixel is not (the sky counts as infinitely far;
  the sky itself is never outlined),
* the neighbour is farther by more than ``depth_threshold`` of the pixel's
  view distance: ``d_q - d_p > depth_threshold * d_p`` (relative, so one
  threshold serves near and far objects), or
* the pixel is not the farther one and the normals differ:
  ``1 - dot(n_p, n_q) > normal_threshold``.

Edge pixels go ``opacity`` of the way to ``color``. The pass reads the scene's
depth and normals but draws over the display image, after the tone map by
default. Edges are binary (not anti-aliased).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ember.frame import ScreenPass, param

__all__ = ["Outline", "outline_mask", "outline_reference"]


@dataclass(frozen=True)
class Outline(ScreenPass):
    """Depth and normal edge outline.

    Attributes
    ----------
    color
        Colour of the lines, RGB 0-1 (display-encoded after the tone map).
        Default black.
    opacity
        How far edge pixels go toward ``color``, 0-1. Default 1.
    thickness
        Distance in pixels, 1-4, at which neighbours are compared: the width
        of a silhouette line. Default 1.
    depth_threshold
        Relative depth jump that makes an edge, 0-100 (fraction of the
        nearer pixel's view distance; 0.1 = 10 % farther). Surfaces seen at
        grazing angles change depth quickly too: raise it if they fill with
        lines. Default 0.1.
    normal_threshold
        ``1 - cos(angle)`` between the normals of two pixels that makes an
        edge, 0-2 (0.3 is about 46 degrees; 2 turns crease lines off).
        Default 0.3.
    """

    wgsl = "outline.wgsl"
    after = "tonemap"
    inputs = ("color", "depth", "normals")

    # An ember.frame.Color (a vec3f), spelled out so that it may carry a range.
    color: tuple[float, float, float] = param((0.0, 0.0, 0.0), 0.0, 1.0)
    opacity: float = param(1.0, 0.0, 1.0)
    thickness: int = param(1, 1, 4)
    depth_threshold: float = param(0.1, 0.0, 100.0)
    normal_threshold: float = param(0.3, 0.0, 2.0)


def _shifted(a: np.ndarray, dy: int, dx: int) -> np.ndarray:
    """``a`` at ``(y + dy, x + dx)``, clamped to the image's edges."""
    h, w = a.shape[:2]
    ys = np.clip(np.arange(h) + dy, 0, h - 1)
    xs = np.clip(np.arange(w) + dx, 0, w - 1)
    return a[ys][:, xs]


def outline_mask(
    linear_depth: np.ndarray, normals: np.ndarray, o: Outline
) -> np.ndarray:
    """The ``(H, W)`` boolean edge mask of the pass.

    ``linear_depth`` is the view distance (``inf`` for the sky, as
    :attr:`ember.Frame.depth` has it), ``normals`` the ``(H, W, 3)`` normals
    (zero for the sky, as :attr:`ember.Frame.normal`).
    """
    d = np.asarray(linear_depth, np.float64)
    n = np.asarray(normals, np.float64)[..., :3]
    length = np.linalg.norm(n, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = np.where(length > 0, n / length, 0.0)
    sky = ~np.isfinite(d)
    t = int(o.thickness)
    edge = np.zeros(d.shape, bool)
    for dy, dx in ((0, t), (0, -t), (t, 0), (-t, 0)):
        dq, nq, skyq = _shifted(d, dy, dx), _shifted(n, dy, dx), _shifted(sky, dy, dx)
        with np.errstate(invalid="ignore"):
            deeper = dq - d > o.depth_threshold * d
            turned = (d <= dq) & (1.0 - np.sum(n * nq, axis=-1) > o.normal_threshold)
        edge |= skyq | (~skyq & (deeper | turned))
    return edge & ~sky


def outline_reference(
    color: np.ndarray, linear_depth: np.ndarray, normals: np.ndarray, o: Outline
) -> np.ndarray:
    """The pass in numpy (float64): ``color`` ``(H, W, 3|4)`` with the edges of
    :func:`outline_mask` mixed toward ``o.color``; alpha is kept."""
    out = np.array(color, np.float64)
    k = o.opacity * outline_mask(linear_depth, normals, o)[..., None]
    out[..., :3] = out[..., :3] * (1.0 - k) + np.asarray(o.color) * k
    return out
