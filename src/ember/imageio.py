"""HDR image files: Radiance .hdr (RGBE), OpenEXR and 16-bit PNG with cICP.

Readers return ``(H, W, 3)`` float32 arrays, rows top to bottom. Every reader
reads the image size from the file's header first (the PNG IHDR chunk, the
Radiance resolution line, the EXR data window) and refuses an image over the
pixel budget (:func:`max_image_pixels`) before any pixel is decoded. Decoding
is done by libraries: imagecodecs (libpng for PNG at any bit depth, the
Radiance reference code for RGBE) and OpenEXR.

16-bit PNGs are written here with zlib and struct: Pillow cannot write 48-bit
RGB, and the file is a few fixed chunks with unfiltered rows, including the
``cICP`` chunk (PNG Third Edition) that records the colour primaries, transfer
function and matrix, e.g. Rec.2020 + PQ for HDR output. Writers refuse to
replace an existing file unless asked.
"""

from __future__ import annotations

import contextlib
import os
import re
import struct
import zlib
from pathlib import Path

import numpy as np

from .errors import InputError
from .io import check_writable, read_input, write_atomic

__all__ = [
    "CICP_PQ_REC2020",
    "CICP_SRGB",
    "DEFAULT_MAX_IMAGE_PIXELS",
    "MAX_IMAGE_PIXELS",
    "check_image_size",
    "image_pixel_budget",
    "max_image_pixels",
    "read_exr",
    "read_hdr",
    "read_image",
    "read_png16",
    "write_exr",
    "write_hdr",
    "write_png16",
]

#: cICP (primaries, transfer, matrix, full range) for BT.2100 PQ: BT.2020
#: primaries (9), SMPTE ST 2084 (16), RGB (0), full range (1). ITU-T H.273.
CICP_PQ_REC2020 = (9, 16, 0, 1)
#: cICP for sRGB: BT.709 primaries (1), IEC 61966-2-1 (13), RGB, full range.
CICP_SRGB = (1, 13, 0, 1)


# -- the pixel budget -------------------------------------------------------------

#: The largest image ember decodes, in pixels (width x height): 8192 x 8192.
#: At this size an image read as float32 RGB takes 768 MiB and a texture as
#: RGBA8 256 MiB; 8K x 4K environment maps and 8K textures fit.
DEFAULT_MAX_IMAGE_PIXELS = 1 << 26
#: Set to change the budget for this process; None uses the environment
#: variable ``EMBER_MAX_IMAGE_PIXELS`` or else :data:`DEFAULT_MAX_IMAGE_PIXELS`.
#: The command line's ``--max-image-pixels`` sets it for one command.
MAX_IMAGE_PIXELS: int | None = None

_ENV = "EMBER_MAX_IMAGE_PIXELS"


def max_image_pixels() -> int:
    """The pixel budget: :data:`MAX_IMAGE_PIXELS`, else the environment, else 2^26."""
    if MAX_IMAGE_PIXELS is not None:
        return _budget(MAX_IMAGE_PIXELS, "MAX_IMAGE_PIXELS")
    env = os.environ.get(_ENV)
    if env is None or not env.strip():
        return DEFAULT_MAX_IMAGE_PIXELS
    return _budget(env, f"{_ENV}={env!r}")


def _budget(value, what: str) -> int:
    try:
        n = int(str(value).strip().replace(",", "_"))
    except ValueError:
        raise InputError(f"{what}: must be a whole number of pixels") from None
    if n < 1:
        raise InputError(f"{what}: must be at least 1 pixel, got {n}")
    return n


@contextlib.contextmanager
def image_pixel_budget(pixels: int | None):
    """Use ``pixels`` as the budget inside the ``with`` block (None: leave it)."""
    global MAX_IMAGE_PIXELS
    saved = MAX_IMAGE_PIXELS
    if pixels is not None:
        MAX_IMAGE_PIXELS = _budget(pixels, "--max-image-pixels")
    try:
        yield
    finally:
        MAX_IMAGE_PIXELS = saved


def check_image_size(what, width: int, height: int) -> None:
    """Refuse an empty image or one over the pixel budget, by its header's size.

    Raises
    ------
    InputError
        Naming ``what`` (a file, a glTF image), the size and the budget.
    """
    if width < 1 or height < 1:
        raise InputError(f"{what}: empty image ({width}x{height})")
    budget = max_image_pixels()
    if width * height > budget:
        raise InputError(f"{what}: {over_budget(width, height, budget)}")


def over_budget(width: int, height: int, budget: int) -> str:
    """The reason text for an image over the budget."""
    return (
        f"{width}x{height} is {width * height:,} pixels, over the image pixel "
        f"budget of {budget:,} (raise it with --max-image-pixels or {_ENV})"
    )


# -- Radiance RGBE ------------------------------------------------------------

# The header and the resolution line are parsed here (to refuse what is not
# supported and to check the size first); the run-length decoding is Greg
# Ward's and Bruce Walter's reference rgbe.c, as built into imagecodecs.
_RGBE_ERRORS = {
    "READ_ERROR": "truncated pixel data",
    "FORMAT_ERROR": "corrupt run-length pixel data",
    "MEMORY_ERROR": "out of memory",
}


def read_hdr(path) -> np.ndarray:
    """Read a Radiance RGBE file (flat or new-style run-length encoded)."""
    p = Path(path)
    data = read_input(p)
    if not (data.startswith(b"#?RADIANCE") or data.startswith(b"#?RGBE")):
        raise InputError(f"{p}: not a Radiance .hdr file (no #?RADIANCE header)")
    end = data.find(b"\n\n")
    if end < 0:
        raise InputError(f"{p}: truncated .hdr header")
    header = data[:end].decode("ascii", "replace")
    if "FORMAT=" in header and "32-bit_rle_rgbe" not in header:
        raise InputError(f"{p}: only FORMAT=32-bit_rle_rgbe is supported")
    line_end = data.find(b"\n", end + 2)
    if line_end < 0:
        raise InputError(f"{p}: truncated .hdr header (no resolution line)")
    line = data[end + 2 : line_end].decode("ascii", "replace").strip()
    m = re.fullmatch(r"-Y (\d{1,9}) \+X (\d{1,9})", line)
    if not m:
        raise InputError(f"{p}: only '-Y H +X W' (top-down) .hdr images are supported")
    h, w = int(m.group(1)), int(m.group(2))
    check_image_size(p, w, h)
    # A flat scanline takes 4 bytes a pixel, a run-length one at least 4 bytes
    # of header and 2 per run of up to 127 pixels in each of 4 channels: a file
    # shorter than that is truncated, and is refused before the decoder
    # allocates the whole image it declares.
    least = min(4 * w, 4 + 8 * -(-w // 127))
    if len(data) - line_end - 1 < h * least:
        raise InputError(f"{p}: truncated pixel data ({w}x{h} declared)")
    import imagecodecs

    try:
        img = imagecodecs.rgbe_decode(data)
    except (imagecodecs.RgbeError, ValueError) as exc:
        code = next((v for k, v in _RGBE_ERRORS.items() if k in str(exc)), str(exc))
        raise InputError(f"{p}: {code}") from None
    if img.shape != (h, w, 3):
        raise InputError(f"{p}: decoded {img.shape[1]}x{img.shape[0]}, not {w}x{h}")
    return np.ascontiguousarray(img, np.float32)


def write_hdr(path, image: np.ndarray, *, overwrite: bool = False) -> None:
    """Write a flat (uncompressed) Radiance RGBE file.

    Written here, in numpy: flat scanlines are the format's simplest form,
    which every reader accepts, and the encoding is Ward's float2rgbe (the
    largest channel's frexp mantissa times 256, truncated) on whole arrays.
    """
    p = check_writable(
        path, overwrite=overwrite, what="image", suffixes=(".hdr", ".pic")
    )
    rgb = np.clip(np.nan_to_num(np.asarray(image, np.float64)[..., :3]), 0, None)
    h, w = rgb.shape[:2]
    m = rgb.max(axis=2)
    mant, exp = np.frexp(m)
    ok = m > 1e-32
    scale = np.where(ok, mant * 256.0 / np.where(ok, m, 1.0), 0.0)
    out = np.zeros((h, w, 4), np.uint8)
    out[..., :3] = np.clip(rgb * scale[..., None], 0, 255).astype(np.uint8)
    out[..., 3] = np.where(ok, exp + 128, 0).astype(np.uint8)
    head = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode()
    write_atomic(p, head + out.tobytes())


# -- PNG, 16 bits per channel ---------------------------------------------------

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# Allowed bit depths for each colour type (PNG specification, table 11.1).
_PNG_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}


def _chunk(kind: bytes, payload: bytes) -> bytes:
    return (
        struct.pack(">I", len(payload))
        + kind
        + payload
        + struct.pack(">I", zlib.crc32(kind + payload) & 0xFFFFFFFF)
    )


def write_png16(
    path,
    image: np.ndarray,
    *,
    cicp: tuple[int, int, int, int] | None,
    overwrite: bool = False,
) -> None:
    """Write ``(H, W, 3)`` values in [0, 1] as a 48-bit RGB PNG, or ``(H, W)``
    (or ``(H, W, 1)``) as a 16-bit grey one.

    Parameters
    ----------
    cicp
        (primaries, transfer, matrix, full-range) for the cICP chunk, e.g.
        :data:`CICP_PQ_REC2020`; None writes none.
    """
    p = check_writable(path, overwrite=overwrite, what="image", suffixes=(".png",))
    a = np.asarray(image, np.float64)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] >= 3)):
        raise InputError(f"{p}: expected an (H, W) or (H, W, 3) image, got {a.shape}")
    channels = 1 if a.ndim == 2 else 3
    h, w = a.shape[:2]
    a = a if channels == 1 else a[..., :3]
    v = np.round(np.clip(np.nan_to_num(a), 0.0, 1.0) * 65535.0)
    rows = v.astype(">u2").reshape(h, w * channels)
    raw = np.empty((h, 1 + 2 * channels * w), np.uint8)
    raw[:, 0] = 0  # filter: none
    raw[:, 1:] = rows.view(np.uint8).reshape(h, 2 * channels * w)
    colour_type = 0 if channels == 1 else 2
    parts = [
        _PNG_SIGNATURE,
        _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, colour_type, 0, 0, 0)),
    ]
    if cicp is not None:
        parts.append(_chunk(b"cICP", bytes(cicp)))
    parts += [_chunk(b"IDAT", zlib.compress(raw.tobytes(), 6)), _chunk(b"IEND", b"")]
    write_atomic(p, b"".join(parts))


def read_png16(path) -> tuple[np.ndarray, tuple[int, int, int, int] | None]:
    """Read a PNG as float32 in [0, 1] and its cICP, if any.

    Any PNG is read: grey, grey + alpha, palette, RGB and RGBA at every bit
    depth, interlaced or not; 16-bit samples keep all 16 bits. Grey is repeated
    into R, G and B; alpha is dropped. libpng (through imagecodecs) decodes, and
    refuses a corrupt file (bad CRC, bad zlib data, an unknown row filter).
    """
    p = Path(path)
    data = read_input(p)
    (w, h), cicp = _png_header(p, data)
    check_image_size(p, w, h)
    import imagecodecs

    try:
        px = imagecodecs.png_decode(data)
    except (imagecodecs.PngError, ValueError) as exc:
        raise InputError(f"{p}: corrupt PNG ({exc})") from None
    if px.shape[:2] != (h, w):
        raise InputError(f"{p}: decoded {px.shape[1]}x{px.shape[0]}, not {w}x{h}")
    if px.ndim == 2:
        px = px[..., None]
    px = px[..., :1] if px.shape[2] == 2 else px[..., :3]
    out = px.astype(np.float32)
    out /= np.float32(65535 if px.dtype == np.uint16 else 255)
    if out.shape[2] == 1:
        out = np.repeat(out, 3, axis=2)
    return out, cicp


def _png_header(p: Path, data: bytes):
    """``((width, height), cicp or None)``.

    Walks the chunks up to the first IDAT: IHDR must come first and be valid;
    a cICP chunk counts only there (the specification puts it before IDAT),
    and only with a correct CRC.
    """
    if not data.startswith(_PNG_SIGNATURE) or len(data) < 33:
        raise InputError(f"{p}: not a PNG file")
    pos, ihdr, cicp = 8, None, None
    while True:
        if pos + 8 > len(data):
            raise InputError(f"{p}: truncated PNG (no image data)")
        n = struct.unpack(">I", data[pos : pos + 4])[0]
        kind = data[pos + 4 : pos + 8]
        if pos + 12 + n > len(data):
            raise InputError(f"{p}: truncated PNG ({kind.decode('latin-1')} chunk)")
        # Only the small chunks are sliced: a slice of bytes is a copy.
        body = data[pos + 8 : pos + 8 + n] if kind in (b"IHDR", b"cICP") else b""
        if ihdr is None:
            if kind != b"IHDR" or n != 13:
                raise InputError(f"{p}: corrupt PNG (the first chunk is not IHDR)")
            ihdr = struct.unpack(">IIBBBBB", body)
            w, h, depth, colour, comp, filt, interlace = ihdr
            if (
                depth not in _PNG_DEPTHS.get(colour, ())
                or comp
                or filt
                or interlace > 1
            ):
                raise InputError(
                    f"{p}: corrupt PNG header (bit depth {depth}, colour type "
                    f"{colour}, compression {comp}, filter {filt}, interlace "
                    f"{interlace})"
                )
        elif kind == b"cICP":
            crc = struct.unpack(">I", data[pos + 8 + n : pos + 12 + n])[0]
            if n != 4 or zlib.crc32(kind + body) & 0xFFFFFFFF != crc:
                raise InputError(f"{p}: corrupt cICP chunk")
            cicp = tuple(body)
        elif kind in (b"IDAT", b"IEND"):
            return (w, h), cicp
        pos += 12 + n


# -- OpenEXR --------------------------------------------------------------------


def _openexr():
    try:
        import OpenEXR
    except ImportError:
        raise InputError(
            "EXR files need OpenEXR: pip install 'ember[reference]' (or openexr)"
        ) from None
    return OpenEXR


def read_exr(path) -> np.ndarray:
    """Read the RGB channels of an OpenEXR file as float32."""
    exr = _openexr()
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    try:
        # The header first: the data window gives the size to check.
        with exr.File(str(p), header_only=True) as f:
            lo, hi = (np.asarray(v, np.int64) for v in f.header()["dataWindow"])
    except Exception as exc:
        raise InputError(f"{p}: cannot read EXR ({_one_line(exc)})") from None
    check_image_size(p, int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1))
    try:
        with exr.File(str(p)) as f:
            ch = f.channels()
            if "RGB" in ch:
                px = np.asarray(ch["RGB"].pixels, np.float32)
            elif "RGBA" in ch:
                px = np.asarray(ch["RGBA"].pixels, np.float32)[..., :3]
            elif all(c in ch for c in "RGB"):
                px = np.stack([np.asarray(ch[c].pixels, np.float32) for c in "RGB"], -1)
            else:
                raise InputError(f"{p}: no R, G, B channels (has {sorted(ch)})")
    except InputError:
        raise
    except Exception as exc:
        raise InputError(f"{p}: cannot read EXR ({_one_line(exc)})") from None
    return np.ascontiguousarray(px)


def write_exr(path, image: np.ndarray, *, overwrite: bool = False) -> None:
    """Write scene-linear RGB as a half-float OpenEXR file, or ``(H, W)`` data
    (depth, AO) as one full-float ``Y`` channel."""
    exr = _openexr()
    p = check_writable(path, overwrite=overwrite, what="image", suffixes=(".exr",))
    a = np.asarray(image, np.float32)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim == 2:
        channels = {"Y": np.ascontiguousarray(a)}
    else:
        channels = {"RGB": np.ascontiguousarray(a[..., :3].astype(np.float16))}
    header = {"compression": exr.ZIP_COMPRESSION, "type": exr.scanlineimage}
    from .io import atomic_path

    with atomic_path(p) as tmp:
        exr.File(header, channels).write(str(tmp))


def write_aov(path, name: str, data: np.ndarray, *, overwrite: bool = False) -> str:
    """Write one output of a frame linearly (never sRGB-encoded): a ``.exr``
    holds the values themselves; a ``.png`` 16 bits a channel, grey for one
    channel. In PNG, ``ao`` is as is (1 = open), ``normal`` and ``motion`` map
    [-1, 1] to [0, 1] (motion's blue is 0.5), ``depth`` is divided by the
    frame's farthest finite depth. Returns a note on the encoding."""
    a = np.asarray(data, np.float32)
    exr = str(path).lower().endswith(".exr")
    if name == "depth":
        finite = a[np.isfinite(a)]
        far = float(finite.max()) if finite.size else 1.0
        if exr:
            write_exr(path, a, overwrite=overwrite)
            return "view depth in scene units (inf: nothing drawn)"
        write_png16(
            path, np.where(np.isfinite(a), a / far, 1.0), cicp=None, overwrite=overwrite
        )
        return f"view depth / {far:.6g} (1: the farthest surface or nothing drawn)"
    if name in ("normal", "motion"):
        rgb = (
            a[..., :3]
            if a.shape[-1] >= 3
            else np.concatenate(
                [a[..., :2], np.zeros((*a.shape[:2], 1), np.float32)], -1
            )
        )
        if exr:
            write_exr(path, rgb, overwrite=overwrite)
            return "raw values"
        write_png16(path, rgb * 0.5 + 0.5, cicp=None, overwrite=overwrite)
        return "[-1, 1] as [0, 1]"
    if exr:
        write_exr(path, a, overwrite=overwrite)
        return "raw values"
    write_png16(path, a, cicp=None, overwrite=overwrite)
    return "16-bit linear"


# -- dispatch ---------------------------------------------------------------------


def read_image(path) -> np.ndarray:
    """Read an HDR image (.exr, .hdr, .png) as ``(H, W, 3)`` float32."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix == ".exr":
        return read_exr(p)
    if suffix in (".hdr", ".pic"):
        return read_hdr(p)
    if suffix == ".png":
        return read_png16(p)[0]
    raise InputError(f"{p}: unsupported image type {suffix!r} (use .exr, .hdr or .png)")


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__
