"""SSAO (Crytek) and SSAO+ (normal-oriented hemisphere): ``ssao.wgsl``, then
the shared depth-aware blur and upsample (:mod:`ember.ao.common`)."""

from __future__ import annotations

import functools

import numpy as np

from ..gpu.layout import Struct
from .common import add_ao_pass, ao_size, finish

__all__ = ["add", "kernel"]

#: Depth bias against self-occlusion, as a fraction of the radius.
BIAS = 0.02


def kernel(samples: int, hemisphere: bool, seed: int = 7) -> np.ndarray:
    """``(samples, 3)`` kernel offsets in units of the radius: points in the
    unit sphere (SSAO) or cosine-distributed directions on the +z hemisphere
    (SSAO+), at distances that crowd toward the centre, where occluders
    matter most (scale lerp(0.1, 1, (i / n)^2), the usual ramp). Directions
    are stratified over the sphere or disc, so a few samples still cover it."""
    rng = np.random.default_rng(seed)
    i = np.arange(samples)
    u = (i + rng.random(samples)) / samples  # stratified
    v = rng.random(samples)
    phi = 2.0 * np.pi * v
    if hemisphere:
        # cosine-distributed: r = sqrt(u) on the disc, z = sqrt(1 - u)
        r = np.sqrt(u)
        d = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1.0 - u)], -1)
    else:
        z = 1.0 - 2.0 * u
        r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
        d = np.stack([r * np.cos(phi), r * np.sin(phi), z], -1)
    scale = 0.1 + 0.9 * ((i + 1) / samples) ** 2
    rng.shuffle(scale)
    return d * scale[:, None]


@functools.lru_cache(maxsize=32)
def _params_for(
    samples: int, hemisphere: bool, radius: float, scale: float
) -> np.ndarray:
    struct = Struct(
        "SsaoParams", [("ao", "vec4f"), ("kernel", f"array<vec4f, {samples}>")]
    )
    p = struct.pack(ao=(radius, BIAS * radius, scale, 0.0))
    p["kernel"][0, :, :3] = kernel(samples, hemisphere)
    p.flags.writeable = False
    return p


def _params(settings, hemisphere: bool, scale: float) -> np.ndarray:
    """The pass's uniforms, built once per settings and frame size (about
    0.2 ms of Python each time otherwise, every frame)."""
    return _params_for(settings.samples, hemisphere, settings.radius, float(scale))


def add(f, settings, depth, normals):
    """SSAO or SSAO+ (``settings.method``) at the settings' resolution,
    blurred and upsampled: the AO texture handle."""
    hemisphere = settings.method == "ssao_plus"
    size = ao_size(f, settings)
    raw = add_ao_pass(
        f,
        settings.method,
        file="ssao.wgsl",
        params=_params(settings, hemisphere, f.width / size[0]),
        depth=depth,
        normals=normals,
        size=size,
        values={"SAMPLES": settings.samples, "HEMISPHERE": hemisphere},
    )
    return finish(f, settings, raw, depth, normals, name=settings.method)
