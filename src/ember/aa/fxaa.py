"""FXAA on the display image (the ``fxaa`` point, after the display
transform): one full-screen pass, ``fxaa.wgsl``."""

from __future__ import annotations

from ..frame.passes import add_fullscreen_pass, fullscreen_pipeline
from ..gpu.layout import Struct
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from . import FXAA_PRESETS

__all__ = ["add_fxaa"]

FXAA_PARAMS = Struct("FxaaParams", [("fxaa", "vec4f")], wgsl=("ember.aa", "fxaa.wgsl"))


def add_fxaa(f, settings, color):
    """FXAA (:class:`~ember.aa.Fxaa`) on ``color``; returns the new image,
    in ``color``'s format and size."""
    d = f.desc(color)
    steps = FXAA_PRESETS[settings.quality]
    values = {
        "STEP_COUNT": len(steps),
        "STEPS": ", ".join(f"{s:.1f}" for s in steps),
    }
    pipe = fullscreen_pipeline(
        f,
        (d.format, settings.quality),
        code=lambda: load_wgsl("ember.aa", "fxaa.wgsl", values),
        targets=[d.format],
        label="fxaa",
    )
    params = FXAA_PARAMS.pack(
        fxaa=(
            settings.edge_threshold,
            settings.edge_threshold_min,
            settings.subpixel,
            0,
        )
    )
    return add_fullscreen_pass(
        f,
        "fxaa",
        pipeline=pipe,
        output=TextureDesc(width=d.width, height=d.height, format=d.format),
        bindings={0: color, 1: f.sampler("linear"), 2: params},
    )
