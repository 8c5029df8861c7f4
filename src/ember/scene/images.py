"""Image decoding and encoding for the scene loaders and writers.

Everything is RGBA8 with rows top to bottom, the layout :class:`ember.scene.model.
Texture` holds. Pillow does the codec work. An image's size is read from its
header before its pixels: one over the pixel budget
(:func:`ember.imageio.max_image_pixels`) is decoded at a reduced size where the
format allows it (JPEG's DCT scaling, 1/2 to 1/8) and refused otherwise.
"""

from __future__ import annotations

import io
import logging
import struct
import threading
import warnings

import numpy as np
from PIL import Image, UnidentifiedImageError

from ..errors import InputError
from ..imageio import max_image_pixels, over_budget

__all__ = [
    "ImageDecodeError",
    "decode_image",
    "encode_png",
    "placeholder_image",
    "read_image_file",
]

log = logging.getLogger("ember")

# Pillow's own decompression-bomb limit is a module global; ember's budget
# replaces it while a texture's header is opened (then the size is checked
# below, before any pixel is decoded), so that the one budget is the one that
# counts, raised or lowered.
_PILLOW_LIMIT = threading.Lock()


class ImageDecodeError(Exception):
    """The bytes are not an image Pillow can decode; the message says why."""


def decode_image(
    data: bytes, what: str = "image", max_side: int | None = None
) -> np.ndarray:
    """Decode PNG, JPEG (or any format Pillow reads) into RGBA8.

    Parameters
    ----------
    data
        The encoded file contents.
    what
        The image's name for the warning when it is decoded at a reduced size.
    max_side
        The largest width or height wanted (a device's texture limit), or None.
        A JPEG beyond it is decoded at 1/2, 1/4 or 1/8 size, by the decoder's
        own DCT scaling, so its full size is never held; other formats are
        decoded whole (the upload then halves them).

    Returns
    -------
    numpy.ndarray
        ``(height, width, 4)`` uint8, rows top to bottom.

    Raises
    ------
    ImageDecodeError
        When the data is not a readable image or is over the pixel budget (and
        not a JPEG that fits it at 1/8 size); the message says why in one line.
    """
    budget = max_image_pixels()
    try:
        with warnings.catch_warnings(), _PILLOW_LIMIT:
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            saved, Image.MAX_IMAGE_PIXELS = Image.MAX_IMAGE_PIXELS, None
            try:
                img = Image.open(io.BytesIO(data))
            finally:
                Image.MAX_IMAGE_PIXELS = saved
        with img:
            w, h = img.size
            if w < 1 or h < 1:
                raise ImageDecodeError(f"empty image ({w}x{h})")
            if w * h > budget:
                _reduce(img, budget, what)
            if max_side is not None and max(img.size) > max_side:
                _reduce_to_side(img, max_side, what)
            img.load()
            return _to_rgba8(img)
    except UnidentifiedImageError:
        head = " ".join(f"{b:02x}" for b in data[:8]) or "none"
        raise ImageDecodeError(
            f"not a readable PNG/JPEG image (unknown format; first bytes: {head})"
        ) from None
    except (OSError, ValueError, SyntaxError, EOFError, struct.error) as e:
        raise ImageDecodeError(f"not a readable PNG/JPEG image ({_one_line(e)})") from e


def read_image_file(path) -> np.ndarray:
    """Read a PNG or JPEG file (a photo, a LUT strip) as ``(H, W, 4)`` uint8,
    under the pixel budget, with every failure an ``InputError`` naming it."""
    from pathlib import Path

    from ..errors import InputError

    from ..io import read_input

    p = Path(path)
    data = read_input(p)
    try:
        return decode_image(data, str(p))
    except ImageDecodeError as exc:
        raise InputError(f"{p}: {exc}") from None


def _reduce(img: Image.Image, budget: int, what: str) -> None:
    """Decode a JPEG over the budget at 1/2, 1/4 or 1/8 size; refuse the rest."""
    w, h = img.size
    for scale in (2, 4, 8):
        rw, rh = -(-w // scale), -(-h // scale)
        if img.format == "JPEG" and rw * rh <= budget:
            # draft() picks the smallest DCT scale whose size is at least the
            # one asked, so the decoder itself writes only rw x rh pixels.
            img.draft(img.mode, (rw, rh))
            if img.size[0] * img.size[1] <= budget:
                log.warning(
                    "%s: %dx%d is over the image pixel budget of %s; decoded at "
                    "%dx%d (1/%d)",
                    what,
                    w,
                    h,
                    f"{budget:,}",
                    img.size[0],
                    img.size[1],
                    round(w / img.size[0]),
                )
                return
    raise ImageDecodeError(over_budget(w, h, budget))


def _reduce_to_side(img: Image.Image, max_side: int, what: str) -> None:
    """Decode a JPEG wider or taller than ``max_side`` at the largest DCT scale
    (1/2, 1/4, 1/8) that fits; other formats are left to the upload's halving."""
    if img.format != "JPEG":
        return
    w, h = img.size
    for scale in (2, 4, 8):
        rw, rh = -(-w // scale), -(-h // scale)
        if max(rw, rh) <= max_side:
            img.draft(img.mode, (rw, rh))
            break
    else:
        img.draft(img.mode, (-(-w // 8), -(-h // 8)))
    if img.size != (w, h):
        log.warning(
            "%s: %dx%d is beyond the device's %d texture limit; decoded at %dx%d",
            what,
            w,
            h,
            max_side,
            img.size[0],
            img.size[1],
        )


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def _to_rgba8(img: Image.Image) -> np.ndarray:
    if img.mode in ("I;16", "I;16B", "I;16L", "I"):
        # Pillow's convert() clips 16-bit grey to 0..255 instead of rescaling,
        # which would turn a 16-bit height or occlusion map almost white.
        grey = np.asarray(img).astype(np.float64)
        grey = np.clip(np.rint(grey * (255.0 / 65535.0)), 0, 255).astype(np.uint8)
        rgba = np.empty((*grey.shape, 4), np.uint8)
        rgba[..., :3] = grey[..., None]
        rgba[..., 3] = 255
        return rgba
    if img.mode != "RGBA":
        img = img.convert("RGBA")
    return np.ascontiguousarray(np.asarray(img, dtype=np.uint8))


def encode_png(image: np.ndarray) -> bytes:
    """Encode an ``(H, W, 4)`` uint8 image as PNG.

    Parameters
    ----------
    image
        RGBA8 pixels, rows top to bottom.

    Returns
    -------
    bytes
        The PNG file contents.
    """
    arr = np.ascontiguousarray(image, dtype=np.uint8)
    if arr.ndim != 3 or arr.shape[2] != 4:
        raise InputError(f"image must be (H, W, 4) uint8, got shape {arr.shape}")
    out = io.BytesIO()
    Image.fromarray(arr, "RGBA").save(out, format="PNG")
    return out.getvalue()


def placeholder_image(size: int = 8, cell: int = 1) -> np.ndarray:
    """A magenta and black checkerboard that stands in for a missing texture.

    Parameters
    ----------
    size
        Width and height in pixels.
    cell
        Checker cell size in pixels.

    Returns
    -------
    numpy.ndarray
        ``(size, size, 4)`` uint8, opaque.
    """
    yy, xx = np.mgrid[0:size, 0:size]
    on = ((yy // cell + xx // cell) % 2) == 0
    img = np.zeros((size, size, 4), np.uint8)
    img[on, 0] = 255
    img[on, 2] = 255
    img[..., 3] = 255
    return img
