"""Frame sequences: many frames of one renderer as an iterator, written as
numbered PNGs (``out/frame_%04d.png``) or a video (``.mp4``, through
``imageio-ffmpeg``, the ``video`` extra).

Between frames the clock advances by ``1 / fps``: the scene's animations
(``Scene.animations``, a glTF file's) are posed at each frame's time, and the
caller may move nodes (or a camera) between two frames of the iterator.
Temporal passes (TAA, temporal AO, automatic exposure) carry their history
from frame to frame, as in a running engine.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from .errors import InputError

__all__ = ["MAX_FRAMES", "frame_paths", "render_sequence", "write_video"]

#: The most frames one sequence renders.
MAX_FRAMES = 100_000

_PRINTF = re.compile(r"%0?\d*d")


def frame_paths(pattern, count: int) -> list[Path]:
    """The file of each of ``count`` frames: ``pattern`` with a printf-style
    frame number (``frame_%04d.png``, counted from 0). Without one, only a
    single frame may be written."""
    text = str(pattern)
    marks = _PRINTF.findall(text)
    if len(marks) > 1:
        raise InputError(f"{text}: name the frame number once (found {len(marks)})")
    if not marks:
        if count > 1:
            raise InputError(
                f"{text}: {count} frames need a frame number in the name, "
                "e.g. out/frame_%04d.png"
            )
        return [Path(text)]
    # Only the frame number is substituted: any other % in the name is kept.
    return [
        Path(_PRINTF.sub(lambda m, i=i: m.group(0) % i, text)) for i in range(count)
    ]


def check_count(count, fps) -> None:
    """Refuse a frame count or rate out of range, naming the flag."""
    if (
        isinstance(count, bool)
        or not isinstance(count, int)
        or not 1 <= count <= MAX_FRAMES
    ):
        raise InputError(f"--frames must be 1-{MAX_FRAMES:,}, got {count!r}")
    if not (isinstance(fps, (int, float)) and np.isfinite(fps) and 0 < fps <= 1000):
        raise InputError(f"--fps must be in (0, 1000], got {fps!r}")


def render_sequence(
    renderer,
    scene,
    count: int,
    *,
    camera=None,
    fps: float = 30.0,
    before_frame: Callable[[int, float], object] | None = None,
) -> Iterator:
    """Yield ``count`` :class:`~ember.frame.Frame` objects of ``scene``, the
    clock at ``i / fps`` for frame ``i``, its animations posed at that time.
    ``camera`` may be a :class:`~ember.scene.camera_path.CameraPath`.
    ``before_frame(i, t)`` runs before each (to move things); it may return a
    camera for that frame."""
    check_count(count, fps)
    renderer.frame_seconds = 1.0 / float(fps)
    from .scene.camera_path import CameraPath

    for i in range(count):
        t = i / float(fps)
        cam = camera.camera(t) if isinstance(camera, CameraPath) else camera
        scene.animate(t)
        if before_frame is not None:
            got = before_frame(i, t)
            if got is not None:
                cam = got
        yield renderer.render(scene, cam, time=t)


def write_video(path, frames, fps: float, *, overwrite: bool = False) -> int:
    """Encode ``frames`` (RGBA or RGB uint8 images of one size) as H.264 in
    an ``.mp4`` at ``fps``; returns the number of frames written. The file is
    written beside and moved into place when complete."""
    from .io import atomic_path, check_writable

    try:
        import imageio_ffmpeg
    except ImportError:
        raise InputError(
            f"{path}: video needs imageio-ffmpeg: pip install 'ember[video]'"
        ) from None
    p = check_writable(path, overwrite=overwrite, what="video", suffixes=(".mp4",))
    n = 0
    with atomic_path(p) as tmp:
        writer = None
        try:
            for image in frames:
                a = np.ascontiguousarray(np.asarray(image)[..., :3], np.uint8)
                h, w = a.shape[:2]
                if writer is None:
                    if w % 2 or h % 2:
                        raise InputError(
                            f"{p}: H.264 video needs an even width and height, "
                            f"got {w}x{h}"
                        )
                    writer = imageio_ffmpeg.write_frames(
                        str(tmp),
                        (w, h),
                        fps=float(fps),
                        codec="libx264",
                        pix_fmt_out="yuv420p",
                        quality=8,
                        macro_block_size=1,
                        output_params=["-f", "mp4"],
                    )
                    writer.send(None)
                writer.send(a.tobytes())
                n += 1
        finally:
            if writer is not None:
                writer.close()
    return n
