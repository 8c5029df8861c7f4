"""Keyframe animation of node transforms: glTF 2.0 animation channels
(section 3.11) with STEP, LINEAR and CUBICSPLINE interpolation.

A :class:`Channel` drives one property (``translation``, ``rotation`` or
``scale``) of one :class:`~ember.scene.model.Node` from keyframes; an
:class:`Animation` is a set of channels played together, looping over its
length. ``Scene.animate(t)`` poses every animation of a scene at ``t``
seconds; ``ember render --frames`` and ``Renderer.sequence`` do so before
each frame, and the renderer's per-instance previous transforms turn the
change into motion vectors.

Rotations interpolate on the unit sphere: LINEAR is a spherical linear
interpolation along the shorter arc, CUBICSPLINE evaluates the Hermite spline
on the quaternion's components and normalises the result (as the glTF
specification, appendix C, says).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

__all__ = ["INTERPOLATIONS", "PATHS", "Animation", "Channel"]

#: The node properties a channel may drive, and their component counts.
PATHS = {"translation": 3, "rotation": 4, "scale": 3}
#: glTF's interpolation modes.
INTERPOLATIONS = ("STEP", "LINEAR", "CUBICSPLINE")


@dataclass(eq=False)
class Channel:
    """One property of one node over time.

    Attributes
    ----------
    node
        The :class:`~ember.scene.model.Node` it drives.
    path
        ``"translation"``, ``"rotation"`` (a quaternion x, y, z, w) or
        ``"scale"``.
    times
        Keyframe times in seconds, strictly increasing, ``(n,)``.
    values
        ``(n, k)`` values (``(3n, k)`` for CUBICSPLINE: in-tangent, value,
        out-tangent of each key).
    interpolation
        ``"STEP"``, ``"LINEAR"`` or ``"CUBICSPLINE"``.
    """

    node: object
    path: str
    times: np.ndarray
    values: np.ndarray
    interpolation: str = "LINEAR"

    def __post_init__(self) -> None:
        if self.path not in PATHS:
            raise InputError(
                f"animation channel: path {self.path!r} is not one of "
                f"{', '.join(PATHS)}"
            )
        if self.interpolation not in INTERPOLATIONS:
            raise InputError(
                f"animation channel: interpolation {self.interpolation!r} is not one "
                f"of {', '.join(INTERPOLATIONS)}"
            )
        t = np.asarray(self.times, np.float64).reshape(-1)
        v = np.asarray(self.values, np.float64)
        k = PATHS[self.path]
        if v.ndim == 1 and v.size % k == 0:
            v = v.reshape(-1, k)
        per_key = 3 if self.interpolation == "CUBICSPLINE" else 1
        if len(t) < 1:
            raise InputError("animation channel: no keyframes")
        if not np.isfinite(t).all() or np.any(np.diff(t) <= 0.0):
            raise InputError(
                "animation channel: keyframe times must be finite and strictly "
                "increasing"
            )
        if v.shape != (per_key * len(t), k):
            raise InputError(
                f"animation channel: {len(t)} keys of {self.path} with "
                f"{self.interpolation} need {per_key * len(t)} values of {k} "
                f"components, got {v.shape[0]} of {v.shape[1] if v.ndim == 2 else '?'}"
            )
        if not np.isfinite(v).all():
            raise InputError(f"animation channel: {self.path} values must be finite")
        self.times, self.values = t, v

    @property
    def duration(self) -> float:
        """The last key's time."""
        return float(self.times[-1])

    def sample(self, t: float) -> np.ndarray:
        """The property's value at ``t`` seconds (clamped to the keys)."""
        times, v, mode = self.times, self.values, self.interpolation
        n = len(times)
        cubic = mode == "CUBICSPLINE"

        def key(i):
            return v[3 * i + 1] if cubic else v[i]

        if n == 1 or t <= times[0]:
            out = key(0)
        elif t >= times[-1]:
            out = key(n - 1)
        else:
            i = int(np.searchsorted(times, t, side="right")) - 1
            t0, t1 = times[i], times[i + 1]
            dt = t1 - t0
            s = (t - t0) / dt
            if mode == "STEP":
                out = key(i)
            elif mode == "LINEAR":
                a, b = key(i), key(i + 1)
                out = _slerp(a, b, s) if self.path == "rotation" else a + (b - a) * s
            else:
                p0, m0 = v[3 * i + 1], v[3 * i + 2] * dt  # value, out-tangent
                p1, m1 = v[3 * (i + 1) + 1], v[3 * (i + 1)] * dt  # value, in-tangent
                s2, s3 = s * s, s * s * s
                out = (
                    (2 * s3 - 3 * s2 + 1) * p0
                    + (s3 - 2 * s2 + s) * m0
                    + (-2 * s3 + 3 * s2) * p1
                    + (s3 - s2) * m1
                )
        if self.path == "rotation":
            norm = float(np.linalg.norm(out))
            out = out / norm if norm > 0 else np.array([0.0, 0.0, 0.0, 1.0])
        return out


def _slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions, the shorter arc."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    d = float(np.dot(a, b))
    if d < 0.0:
        b, d = -b, -d
    if d > 0.9995:  # nearly parallel: linear, normalised by the caller
        return a + (b - a) * s
    theta = np.arccos(min(d, 1.0))
    return (np.sin((1 - s) * theta) * a + np.sin(s * theta) * b) / np.sin(theta)


@dataclass(eq=False)
class Animation:
    """Channels played together (a glTF animation), looping over its length.

    Attributes
    ----------
    name
        Its name.
    channels
        The :class:`Channel` list.
    """

    name: str = "animation"
    channels: list[Channel] = field(default_factory=list)

    @property
    def duration(self) -> float:
        """The latest key of any channel (0 without channels)."""
        return max((c.duration for c in self.channels), default=0.0)

    def apply(self, t: float, *, loop: bool = True) -> None:
        """Pose the channels' nodes at ``t`` seconds (wrapped into the
        animation's length when ``loop``)."""
        d = self.duration
        if loop and d > 0.0:
            t = float(t) % d
        for c in self.channels:
            value = tuple(float(x) for x in c.sample(t))
            setattr(c.node, c.path, value)
