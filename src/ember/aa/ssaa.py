"""Supersampling's resolve: the frame, rendered at ``factor`` times the
output size along each axis, filtered down to it (``ssaa.wgsl``) before the
post chain, which then runs at the output size."""

from __future__ import annotations

import math

from ..frame.passes import add_fullscreen_pass, fullscreen_pipeline
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from . import SSAA_FILTERS

__all__ = ["add_ssaa_resolve"]

_FILTER_CODE = {"box": 0, "tent": 1, "mitchell": 2, "lanczos": 3}


def add_ssaa_resolve(f, settings, color):
    """``color`` (``factor`` times the output size) filtered down by
    ``settings`` (:class:`~ember.aa.Ssaa`); returns the output-size HDR."""
    d = f.desc(color)
    k = settings.factor
    radius = SSAA_FILTERS[settings.filter]
    values = {
        "K": k,
        "RADIUS": f"{radius:.1f}",
        "TAPS": math.ceil(2.0 * radius * k) + 1,
        "FILTER": _FILTER_CODE[settings.filter],
        "COMPRESS": "true" if settings.compress else "false",
    }
    pipe = fullscreen_pipeline(
        f,
        (d.format, k, settings.filter, settings.compress),
        code=lambda: load_wgsl("ember.aa", "ssaa.wgsl", values),
        targets=[d.format],
        label="ssaa_resolve",
    )
    return add_fullscreen_pass(
        f,
        "ssaa_resolve",
        pipeline=pipe,
        output=TextureDesc(width=d.width // k, height=d.height // k, format=d.format),
        bindings={0: color},
    )
