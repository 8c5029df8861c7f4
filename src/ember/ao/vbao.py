"""Visibility-bitmask AO (Therrien, Levesque and Gilet 2023): ``vbao.wgsl``,
then the shared depth-aware blur and upsample (:mod:`ember.ao.common`).

The sector weighting the shader uses is written here once more in numpy
(:func:`slice_measure`, :func:`sector_mask`, :func:`slice_visibility`), so that
its arithmetic can be checked against closed forms without a GPU.
"""

from __future__ import annotations

import numpy as np

from ..gpu.layout import Struct
from .common import add_ao_pass, ao_size, finish

__all__ = [
    "SECTORS",
    "VBAO_PARAMS",
    "add",
    "sector_mask",
    "slice_measure",
    "slice_visibility",
]

#: Sectors a slice's hemisphere is cut into: the bits of one ``u32``.
SECTORS = 32

VBAO_PARAMS = Struct("VbaoParams", [("ao", "vec4f")], wgsl=("ember.ao", "vbao.wgsl"))


def slice_measure(t, g):
    """The cosine-weighted measure of a slice between the view vector and the
    signed angle ``t``, for a projected normal at the angle ``g``:
    G(t) = integral from 0 to t of cos(s - g) |sin s| ds
    = sign(t) (cos g - cos(2t - g) + 2 t sin g) / 4 (``vbao_measure``)."""
    t = np.asarray(t, np.float64)
    v = 0.25 * (np.cos(g) - np.cos(2.0 * t - g)) + 0.5 * t * np.sin(g)
    return np.where(t >= 0.0, v, -v)


def sector_mask(intervals, g: float) -> int:
    """The bitfield of a slice whose occluded angles are ``intervals`` (pairs
    of signed angles from the view vector), for a projected normal at ``g``:
    each interval, clamped to the hemisphere [g - pi/2, g + pi/2], sets the
    sectors whose centres it covers, sectors being equal parts of the
    cosine-weighted measure (as ``vbao.wgsl`` marks them)."""
    lo, hi = g - 0.5 * np.pi, g + 0.5 * np.pi
    g_lo = float(slice_measure(lo, g))
    w = np.cos(g) + g * np.sin(g)
    mask = 0
    for a, b in intervals:
        t0, t1 = np.clip(sorted((a, b)), lo, hi)
        f0 = (float(slice_measure(t0, g)) - g_lo) / w
        f1 = (float(slice_measure(t1, g)) - g_lo) / w
        b0 = int(np.clip(np.round(f0 * SECTORS), 0, SECTORS))
        b1 = int(np.clip(np.round(f1 * SECTORS), 0, SECTORS))
        if b1 > b0:
            mask |= ((1 << (b1 - b0)) - 1) << b0
    return mask


def slice_visibility(intervals, g: float) -> float:
    """The open fraction of the slice's cosine-weighted measure with the
    occluded ``intervals`` (see :func:`sector_mask`)."""
    return 1.0 - bin(sector_mask(intervals, g)).count("1") / SECTORS


def add(f, settings, depth, normals):
    """Visibility-bitmask AO at the settings' resolution, blurred and
    upsampled: the AO texture handle."""
    size = ao_size(f, settings)
    params = VBAO_PARAMS.pack(
        ao=(settings.radius, settings.thickness, f.width / size[0], 0.0)
    )
    raw = add_ao_pass(
        f,
        "vbao",
        file="vbao.wgsl",
        params=params,
        depth=depth,
        normals=normals,
        size=size,
        values={"SLICES": settings.slices, "STEPS": settings.steps},
    )
    return finish(f, settings, raw, depth, normals, name="vbao")
