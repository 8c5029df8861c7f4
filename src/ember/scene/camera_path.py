"""Camera paths for sequences: an orbit, a dolly, or keyframes (from a TOML
file's ``[camera_path]`` table), each giving the camera at a time.

    [camera_path]              # ember render --frames 90 --camera-path path.toml
    kind = "keys"              # or "orbit", "dolly"
    yfov = 0.8
    [[camera_path.key]]
    time = 0.0
    position = [0.0, 2.0, 8.0]
    target = [0.0, 1.0, 0.0]
    [[camera_path.key]]
    time = 3.0
    position = [6.0, 2.0, 4.0]
    target = [0.0, 1.0, 0.0]

Keyframes interpolate position and target with a centripetal-free uniform
Catmull-Rom spline through the keys (linear between two), held at the ends.
An orbit circles ``center`` at ``radius`` and ``height`` once per ``period``
seconds; a dolly moves from ``start`` to ``end`` over ``duration`` seconds,
eased in and out, looking at ``target``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..settings import check_number, check_vector

__all__ = [
    "KINDS",
    "CameraKey",
    "CameraPath",
    "camera_path_from_dict",
    "load_camera_path",
]

KINDS = ("keys", "orbit", "dolly")


@dataclass(frozen=True)
class CameraKey:
    """A camera keyframe: ``position`` looking at ``target`` at ``time`` s."""

    time: float
    position: tuple[float, float, float]
    target: tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class CameraPath:
    """A camera over time (see the module's docs for the kinds)."""

    kind: str = "keys"
    keys: tuple[CameraKey, ...] = ()
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = 5.0
    height: float = 1.5
    period: float = 8.0
    start: tuple[float, float, float] = (0.0, 1.5, 6.0)
    end: tuple[float, float, float] = (0.0, 1.5, 3.0)
    target: tuple[float, float, float] = (0.0, 1.0, 0.0)
    duration: float = 3.0
    yfov: float = 0.8
    znear: float = 0.05
    name: str = field(default="camera path")

    def __post_init__(self) -> None:
        own = "camera_path"
        if self.kind not in KINDS:
            raise InputError(
                f"{own}.kind: {self.kind!r} is not one of {', '.join(KINDS)}"
            )
        check_number(own, "yfov", self.yfov, 0.01, 3.1)
        check_number(own, "znear", self.znear, 1e-6, 1e6, lo_open=True)
        for v in ("center", "start", "end", "target"):
            object.__setattr__(
                self, v, check_vector(own, v, getattr(self, v), 3, -1e7, 1e7)
            )
        if self.kind == "keys":
            keys = tuple(self.keys)
            if len(keys) < 2:
                raise InputError(
                    f"{own}: a path of keys needs at least 2 keys, got {len(keys)}"
                )
            times = [k.time for k in keys]
            if any(b <= a for a, b in itertools.pairwise(times)):
                raise InputError(f"{own}: key times must increase, got {times}")
            object.__setattr__(self, "keys", keys)
        if self.kind == "orbit":
            check_number(own, "radius", self.radius, 0.0, 1e7, lo_open=True)
            check_number(own, "height", self.height, -1e7, 1e7)
            check_number(own, "period", self.period, 0.0, 1e7, lo_open=True)
        if self.kind == "dolly":
            check_number(own, "duration", self.duration, 0.0, 1e7, lo_open=True)
            if np.allclose(self.start, self.target) or np.allclose(
                self.end, self.target
            ):
                raise InputError(
                    f"{own}: a dolly's start and end must not be its target"
                )

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(position, target)`` at ``t`` seconds."""
        if self.kind == "orbit":
            a = 2.0 * math.pi * t / self.period
            c = np.asarray(self.center)
            eye = c + np.array(
                [self.radius * math.sin(a), self.height, self.radius * math.cos(a)]
            )
            return eye, c
        if self.kind == "dolly":
            s = min(max(t / self.duration, 0.0), 1.0)
            s = s * s * (3.0 - 2.0 * s)
            a, b = np.asarray(self.start), np.asarray(self.end)
            return a + (b - a) * s, np.asarray(self.target)
        return _spline(self.keys, t)

    def camera(self, t: float):
        """The :class:`~ember.renderer.CameraSpec` at ``t`` seconds."""
        from ..paths.common import look_at
        from ..renderer import CameraSpec
        from .model import Camera

        eye, target = self.pose(t)
        if np.allclose(eye, target):
            raise InputError(f"camera_path: at {t:g} s the camera is at its target")
        cam = Camera(yfov=self.yfov, znear=self.znear, name=self.name)
        return CameraSpec(look_at(eye, target), cam, self.name)


def _spline(keys, t: float) -> tuple[np.ndarray, np.ndarray]:
    times = np.array([k.time for k in keys])
    pos = np.array([k.position for k in keys], np.float64)
    tgt = np.array([k.target for k in keys], np.float64)
    if t <= times[0]:
        return pos[0], tgt[0]
    if t >= times[-1]:
        return pos[-1], tgt[-1]
    i = int(np.searchsorted(times, t, side="right")) - 1
    s = (t - times[i]) / (times[i + 1] - times[i])

    def cr(p):
        # Catmull-Rom through p[i], p[i+1], with the end keys repeated
        p0 = p[max(i - 1, 0)]
        p1, p2 = p[i], p[i + 1]
        p3 = p[min(i + 2, len(p) - 1)]
        return 0.5 * (
            2 * p1
            + (-p0 + p2) * s
            + (2 * p0 - 5 * p1 + 4 * p2 - p3) * s * s
            + (-p0 + 3 * p1 - 3 * p2 + p3) * s * s * s
        )

    return cr(pos), cr(tgt)


def camera_path_from_dict(data: dict, origin: str = "camera path") -> CameraPath:
    """A :class:`CameraPath` from a dict shaped like the TOML table."""
    if not isinstance(data, dict):
        raise InputError(f"{origin}: [camera_path] must be a table")
    d = dict(data)
    keys = d.pop("key", [])
    if not isinstance(keys, list):
        raise InputError(
            f"{origin}: camera_path.key must be [[camera_path.key]] tables"
        )
    parsed = []
    for i, k in enumerate(keys):
        where = f"camera_path.key[{i}]"
        if not isinstance(k, dict) or set(k) - {"time", "position", "target"}:
            raise InputError(
                f"{origin}: {where} takes time, position and target, got {k!r}"
            )
        for need in ("time", "position", "target"):
            if need not in k:
                raise InputError(f"{origin}: {where} has no {need}")
        try:
            check_number(where, "time", k["time"], -1e7, 1e7)
            pos = check_vector(where, "position", k["position"], 3, -1e7, 1e7)
            tgt = check_vector(where, "target", k["target"], 3, -1e7, 1e7)
        except InputError as exc:
            raise InputError(f"{origin}: {exc}") from None
        parsed.append(CameraKey(float(k["time"]), pos, tgt))
    known = {f for f in CameraPath.__dataclass_fields__ if f != "keys"}
    extra = set(d) - known
    if extra:
        raise InputError(
            f"{origin}: unknown key camera_path.{sorted(extra)[0]} (known keys: "
            f"{', '.join(sorted(known | {'key'}))})"
        )
    try:
        return CameraPath(keys=tuple(parsed), **d)
    except InputError as exc:
        raise InputError(f"{origin}: {exc}") from None
    except TypeError as exc:
        raise InputError(f"{origin}: {exc}") from None


def load_camera_path(path) -> CameraPath:
    """Read the ``[camera_path]`` table of a TOML file."""
    import tomllib

    from ..io import check_readable

    p = check_readable(path, "camera path")
    try:
        with open(p, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: {exc}") from None
    if "camera_path" not in doc:
        raise InputError(f"{p}: no [camera_path] table")
    return camera_path_from_dict(doc["camera_path"], origin=str(p))
