"""The minimal display transform: exposure, ACES-fitted tone curve, sRGB encode."""

from __future__ import annotations

import numpy as np

from ...gpu.shaders import load_wgsl
from ...graph import TextureDesc

__all__ = ["DISPLAY_FORMAT", "add_display_transform"]

DISPLAY_FORMAT = "rgba8unorm"  # sRGB-encoded by the shader, read back as bytes


def _pipeline(rc):
    def build():
        mod = rc.cache.module(
            load_wgsl("ember.effects.display", "display.wgsl"), "display"
        )
        return rc.ctx.device.create_render_pipeline(
            label="display-transform",
            layout="auto",
            vertex={"module": mod, "entry_point": "vs_fullscreen", "buffers": []},
            primitive={"topology": "triangle-list"},
            fragment={
                "module": mod,
                "entry_point": "fs_display",
                "targets": [{"format": DISPLAY_FORMAT}],
            },
        )

    return rc.cache.get(("display",), build)


def add_display_transform(fg, rc, hdr, width: int, height: int, exposure_ev: float):
    """HDR scene-linear ``hdr`` -> display-referred 8-bit sRGB image handle."""

    def setup(b):
        b.sample(hdr)
        return b.write(
            b.create_texture(
                "display",
                TextureDesc(width=width, height=height, format=DISPLAY_FORMAT),
            )
        )

    def execute(ctx, out):
        pipe = _pipeline(rc)
        rc.queue_write(
            "display-params", np.array([2.0**exposure_ev, 0, 0, 0], np.float32)
        )
        bg = rc.bind_group_cached(
            ("display", ctx.texture(hdr)),
            lambda: rc.ctx.device.create_bind_group(
                layout=pipe.get_bind_group_layout(0),
                entries=[
                    {"binding": 0, "resource": ctx.view(hdr)},
                    {
                        "binding": 1,
                        "resource": {"buffer": rc.uniform("display-params", 16)},
                    },
                ],
            ),
        )
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(out),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0, 0, 0, 1),
                }
            ]
        )
        rp.set_pipeline(pipe)
        rp.set_bind_group(0, bg)
        rp.draw(3)
        rp.end()

    return fg.add_pass("display_transform", setup, execute)
