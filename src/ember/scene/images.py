"""Image decoding and encoding for the scene loaders and writers.

Everything is RGBA8 with rows top to bottom, the layout :class:`ember.scene.model.
Texture` holds. Pillow does the codec work.
"""

from __future__ import annotations

import io
import warnings

import numpy as np
from PIL import Image, UnidentifiedImageError

from ..errors import InputError

__all__ = ["ImageDecodeError", "decode_image", "encode_png", "placeholder_image"]


class ImageDecodeError(Exception):
    """The bytes are not an image Pillow can decode; the message says why."""


def decode_image(data: bytes) -> np.ndarray:
    """Decode PNG, JPEG (or any format Pillow reads) into RGBA8.

    Parameters
    ----------
    data
        The encoded file contents.

    Returns
    -------
    numpy.ndarray
        ``(height, width, 4)`` uint8, rows top to bottom.

    Raises
    ------
    ImageDecodeError
        When the data is not a readable image.
    """
    try:
        # Decompression-bomb warnings would otherwise surface as a Python warning
        # far from the asset that caused them; huge textures are legitimate.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as img:
                img.load()
                return _to_rgba8(img)
    except Image.DecompressionBombError as e:
        raise ImageDecodeError(f"image too large to decode safely ({e})") from e
    except (UnidentifiedImageError, OSError, ValueError, SyntaxError) as e:
        raise ImageDecodeError(str(e) or type(e).__name__) from e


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
