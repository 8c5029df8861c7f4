"""Run effect passes on an image that did not come from a rendered scene.

The post-processing effects are functions of a frame context and texture
handles; :func:`run_on_image` imports a numpy image as a texture, lets ``build``
add the effect's passes, executes the graph and reads the result back. It is how the
effects are tested against references and how images from elsewhere (EXR,
Radiance .hdr) are post-processed.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import wgpu

from ..errors import InputError
from ..graph import FrameGraph, TextureDesc

__all__ = ["run_on_image"]

_FORMATS = {
    "rgba16float": np.float16,
    "rgba32float": np.float32,
    "rgba8unorm": np.uint8,
}


def _as_rgba(image: np.ndarray, what: str) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim != 3 or a.shape[2] not in (3, 4):
        raise InputError(f"{what}: expected an (H, W, 3|4) image, got shape {a.shape}")
    if a.shape[2] == 3:
        one = 255 if a.dtype == np.uint8 else 1
        alpha = np.full((*a.shape[:2], 1), one, a.dtype)
        a = np.concatenate([a, alpha], axis=2)
    return a


def run_on_image(
    image: np.ndarray,
    build: Callable,
    *,
    rc=None,
    input_format: str = "rgba32float",
    output_format: str | None = None,
    timer: bool = False,
    stats: dict | None = None,
):
    """Execute ``build(f, handle) -> handle`` over ``image``.

    Parameters
    ----------
    image
        ``(H, W, 3|4)`` array: float for ``rgba16float``/``rgba32float`` input,
        uint8 for ``rgba8unorm``.
    build
        Adds passes to the :class:`~ember.frame.FrameContext` ``f`` reading the
        imported input and returns the handle to read back.
    rc
        A :class:`~ember.renderer.Renderer` whose services (pipeline cache,
        pool, uniforms, history) to reuse; one is made when None. Its size
        does not matter: the passes take their sizes from the image.
    input_format
        Texture format of the imported input.
    output_format
        Format of the returned handle (default: the input's).
    timer
        Also return per-pass GPU milliseconds.
    stats
        A dict that receives what the passes report after the frame (e.g.
        ``nonfinite_pixels``).

    Returns
    -------
    numpy.ndarray or (numpy.ndarray, dict)
        The output image ``(H, W, 4)`` (float32 for float formats), and the
        per-pass GPU times when ``timer``.
    """
    from ..frame.context import FrameContext
    from ..frame.uniforms import FRAME_UNIFORMS
    from ..renderer import Renderer

    if input_format not in _FORMATS:
        raise InputError(
            f"input_format {input_format!r}: use one of {sorted(_FORMATS)}"
        )
    a = _as_rgba(image, "image")
    h, w = a.shape[:2]
    rc = rc or Renderer(w, h)
    svc = rc.services
    dev = rc.ctx.device
    data = np.ascontiguousarray(a.astype(_FORMATS[input_format]))
    tex = dev.create_texture(
        label="input-image",
        size=(w, h, 1),
        format=input_format,
        usage=wgpu.TextureUsage.TEXTURE_BINDING
        | wgpu.TextureUsage.COPY_DST
        | wgpu.TextureUsage.COPY_SRC
        | wgpu.TextureUsage.STORAGE_BINDING,
    )
    dev.queue.write_texture(
        {"texture": tex, "mip_level": 0, "origin": (0, 0, 0)},
        data,
        {"offset": 0, "bytes_per_row": data.strides[0], "rows_per_image": h},
        (w, h, 1),
    )
    # An image has no camera: the frame uniforms hold its size and the clock.
    u = FRAME_UNIFORMS.pack(
        viewport=(w, h, 1.0 / w, 1.0 / h),
        camera_pos=(0.0, 0.0, 0.0, 1.0),
        counts=(0, 0, rc.frames, 0),
        time=(rc.frames * rc.frame_seconds, rc.frame_seconds, 0.0, 0.0),
    )
    dev.queue.write_buffer(svc.frame_ubo, 0, u)
    fg = FrameGraph("image")
    f = FrameContext(
        svc,
        fg,
        size=(w, h),
        frame_index=rc.frames,
        time=rc.frames * rc.frame_seconds,
        delta_time=rc.frame_seconds,
        strict=rc.strict,
    )
    handle = fg.import_texture(
        "input", tex, TextureDesc(width=w, height=h, format=input_format)
    )
    out = build(f, handle)
    out_format = output_format or input_format
    d = fg.desc(out)
    rb = svc.readback("image-output", d.width, d.height, out_format)

    def setup(b):
        b.read(out, "copy_src")
        b.side_effect()

    fg.add_pass(
        "readback_output",
        setup,
        lambda ctx, _: rb.record(ctx.encoder, ctx.texture(out)),
        kind="transfer",
    )
    fg.compile()
    svc.timer.begin_frame()
    enc = dev.create_command_encoder(label="image")
    fg.execute(enc, svc.pool, timer=svc.timer if timer else None)
    if timer:
        svc.timer.resolve(enc)
    dev.queue.submit([enc.finish()])
    times = svc.timer.read() if timer else {}
    result = rb.read()
    after = f.run_after_frame()
    if stats is not None:
        stats.update(after)
    rc.frames += 1
    if result.dtype != np.uint8:
        result = result.astype(np.float32)
    tex.destroy()
    return (result, times) if timer else result
