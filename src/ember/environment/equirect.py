"""Equirectangular environment maps: reading, checking and the direction
convention every environment pass shares (``cube.wgsl`` spells it in WGSL).

For texel centre ``(u, v)`` in ``[0, 1]^2``: ``phi = (u - 0.5) * 2 pi``,
``theta = v * pi`` (the polar angle from +Y), and the direction is
``(sin theta sin phi, cos theta, -sin theta cos phi)``: ``v = 0`` is the zenith,
``u = 0.5`` looks toward -Z and ``u = 0.75`` toward +X.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import InputError

log = logging.getLogger("ember")

__all__ = [
    "HALF_MAX",
    "direction_to_equirect",
    "equirect_direction",
    "equirect_from_array",
    "load_equirect",
    "texel_directions",
]

#: The largest finite half float: the radiance maps are rgba16float, so a
#: brighter texel could only become infinity there.
HALF_MAX = 65504.0

_SUFFIXES = {".hdr": "hdr", ".pic": "hdr", ".exr": "exr"}


def equirect_direction(u, v) -> np.ndarray:
    """Unit world directions ``(..., 3)`` of equirect coordinates ``u, v``."""
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    phi = (u - 0.5) * 2.0 * np.pi
    theta = v * np.pi
    st = np.sin(theta)
    return np.stack([st * np.sin(phi), np.cos(theta), -st * np.cos(phi)], axis=-1)


def direction_to_equirect(d) -> tuple[np.ndarray, np.ndarray]:
    """Equirect ``(u, v)`` of world directions ``(..., 3)`` (any length)."""
    d = np.asarray(d, np.float64)
    n = d / np.linalg.norm(d, axis=-1, keepdims=True)
    phi = np.arctan2(n[..., 0], -n[..., 2])
    theta = np.arccos(np.clip(n[..., 1], -1.0, 1.0))
    return phi / (2.0 * np.pi) + 0.5, theta / np.pi


def texel_directions(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Directions ``(H, W, 3)`` of an equirect's texel centres and their solid
    angles ``(H, W)``: a row at polar angles ``theta0..theta1`` spans
    ``(cos theta0 - cos theta1) * 2 pi / W`` per texel, exactly."""
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    d = equirect_direction(u[None, :], v[:, None])
    edges = np.cos(np.arange(height + 1) * np.pi / height)
    row = (edges[:-1] - edges[1:]) * 2.0 * np.pi / width
    return d, np.broadcast_to(row[:, None], (height, width))


def equirect_from_array(array, *, name: str = "environment map") -> np.ndarray:
    """Check an in-memory equirect and return it as ``(H, W, 3)`` float32.

    An alpha channel is dropped. Non-finite and negative values become 0 and
    values above the half-float limit (65504) become that limit, each with a
    logged warning; a map that is not 2:1 is used with a warning (it will look
    stretched). ``name`` leads the messages (the file, for a file).

    Raises
    ------
    InputError
        When the array is not an image of 3 or 4 channels or is empty.
    """
    try:
        a = np.asarray(array, dtype=np.float32)
    except (TypeError, ValueError):
        raise InputError(f"{name}: not an array of numbers") from None
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise InputError(
            f"{name}: an environment map is an (H, W, 3) image, got shape {a.shape}"
        )
    h, w = a.shape[:2]
    if h < 1 or w < 1:
        raise InputError(f"{name}: empty image ({w}x{h})")
    a = np.array(a[..., :3], dtype=np.float32, order="C", copy=True)
    bad = ~np.isfinite(a)
    if bad.any():
        log.warning(
            "%s: %d non-finite values (NaN or infinity) replaced by 0",
            name,
            int(bad.sum()),
        )
        a[bad] = 0.0
    neg = a < 0
    if neg.any():
        log.warning("%s: %d negative values replaced by 0", name, int(neg.sum()))
        a[neg] = 0.0
    high = a > HALF_MAX
    if high.any():
        log.warning(
            "%s: %d values above %g (the half-float limit of the radiance maps) "
            "clamped to it",
            name,
            int(high.sum()),
            HALF_MAX,
        )
        a[high] = HALF_MAX
    if w != 2 * h:
        log.warning(
            "%s: %dx%d is not 2:1; an equirectangular map spans 360 x 180 degrees, "
            "so this one is stretched to fit",
            name,
            w,
            h,
        )
    return a


def load_equirect(path) -> np.ndarray:
    """Read an equirectangular environment map (.hdr or .exr) as linear
    radiance, ``(H, W, 3)`` float32, checked by :func:`equirect_from_array`.

    Raises
    ------
    InputError
        Naming the file: missing, not an HDR image (an 8-bit PNG holds display
        colours, not radiance), corrupt, or empty.
    """
    from .. import imageio

    p = Path(path)
    kind = _SUFFIXES.get(p.suffix.lower())
    if kind is None:
        what = f"a {p.suffix} file" if p.suffix else "a file without an extension"
        raise InputError(
            f"{p}: an environment map must be an HDR image (.hdr or .exr) of "
            f"linear radiance, not {what}"
        )
    if not p.exists():
        raise InputError(f"{p}: no such file")
    img = imageio.read_hdr(p) if kind == "hdr" else imageio.read_exr(p)
    return equirect_from_array(img, name=str(p))
