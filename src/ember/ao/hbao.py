"""HBAO (Bavoil, Sainz and Dimitrov 2008): ``hbao.wgsl``'s horizon search and
cosine-weighted integral per screen direction, then the shared depth-aware
blur and upsample (:mod:`ember.ao.common`)."""

from __future__ import annotations

from ..gpu.layout import Struct
from .common import add_ao_pass, ao_size, finish

__all__ = ["add"]

PARAMS = Struct("HbaoParams", [("ao", "vec4f")])


def add(f, settings, depth, normals):
    """HBAO at the settings' resolution, blurred and upsampled: the AO
    texture handle."""
    size = ao_size(f, settings)
    raw = add_ao_pass(
        f,
        "hbao",
        file="hbao.wgsl",
        params=PARAMS.pack(ao=(settings.radius, f.width / size[0], 0.0, 0.0)),
        depth=depth,
        normals=normals,
        size=size,
        values={
            "DIRECTIONS": settings.directions,
            "STEPS": settings.steps,
            "ATTENUATION": settings.attenuation,
        },
    )
    return finish(f, settings, raw, depth, normals, name="hbao")
