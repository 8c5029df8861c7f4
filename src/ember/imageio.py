"""HDR image files: Radiance .hdr (RGBE), OpenEXR and 16-bit PNG with cICP.

Readers return ``(H, W, 3)`` float32 arrays, rows top to bottom. 16-bit PNGs
are written by hand (zlib + chunks) because Pillow cannot write 48-bit RGB;
the ``cICP`` chunk (PNG Third Edition) records the colour primaries, transfer
function and matrix, e.g. Rec.2020 + PQ for HDR output. Writers refuse to
replace an existing file unless asked.
"""

from __future__ import annotations

import re
import struct
import zlib
from pathlib import Path

import numpy as np

from .errors import InputError
from .io import check_writable

__all__ = [
    "CICP_PQ_REC2020",
    "CICP_SRGB",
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


# -- Radiance RGBE ------------------------------------------------------------


def read_hdr(path) -> np.ndarray:
    """Read a Radiance RGBE file (flat or new-style run-length encoded)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    if not (data.startswith(b"#?RADIANCE") or data.startswith(b"#?RGBE")):
        raise InputError(f"{p}: not a Radiance .hdr file (no #?RADIANCE header)")
    end = data.find(b"\n\n")
    if end < 0:
        raise InputError(f"{p}: truncated .hdr header")
    header = data[:end].decode("ascii", "replace")
    if "FORMAT=" in header and "32-bit_rle_rgbe" not in header:
        raise InputError(f"{p}: only FORMAT=32-bit_rle_rgbe is supported")
    line_end = data.find(b"\n", end + 2)
    m = re.match(
        r"-Y (\d+) \+X (\d+)", data[end + 2 : line_end].decode("ascii", "replace")
    )
    if not m:
        raise InputError(f"{p}: only '-Y H +X W' (top-down) .hdr images are supported")
    h, w = int(m.group(1)), int(m.group(2))
    if h < 1 or w < 1 or h * w > 1 << 28:
        raise InputError(f"{p}: implausible image size {w}x{h}")
    buf = np.frombuffer(data, np.uint8, offset=line_end + 1)
    rgbe = np.empty((h, w, 4), np.uint8)
    pos = 0
    try:
        for y in range(h):
            if (
                w < 8
                or w > 0x7FFF
                or buf[pos] != 2
                or buf[pos + 1] != 2
                or buf[pos + 2] & 0x80
            ):
                # Flat (uncompressed) scanline.
                if pos + 4 * w > buf.size:
                    raise IndexError
                rgbe[y] = buf[pos : pos + 4 * w].reshape(w, 4)
                pos += 4 * w
                continue
            if (int(buf[pos + 2]) << 8 | int(buf[pos + 3])) != w:
                raise InputError(f"{p}: scanline {y} has a wrong length")
            pos += 4
            for c in range(4):
                x = 0
                row = rgbe[y, :, c]
                while x < w:
                    n = int(buf[pos])
                    pos += 1
                    if n > 128:  # a run
                        n -= 128
                        row[x : x + n] = buf[pos]
                        pos += 1
                    else:
                        row[x : x + n] = buf[pos : pos + n]
                        pos += n
                    if n == 0 or x + n > w:
                        raise InputError(f"{p}: corrupt run at scanline {y}")
                    x += n
    except IndexError:
        raise InputError(f"{p}: truncated pixel data") from None
    e = rgbe[..., 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0).astype(np.float32)
    return rgbe[..., :3].astype(np.float32) * scale[..., None]


def write_hdr(path, image: np.ndarray, *, overwrite: bool = False) -> None:
    """Write a flat (uncompressed) Radiance RGBE file."""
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
    _atomic_write(p, head + out.tobytes())


# -- PNG, 16 bits per channel ---------------------------------------------------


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
    """Write ``(H, W, 3)`` values in [0, 1] as a 48-bit RGB PNG.

    Parameters
    ----------
    cicp
        (primaries, transfer, matrix, full-range) for the cICP chunk, e.g.
        :data:`CICP_PQ_REC2020`; None writes none.
    """
    p = check_writable(path, overwrite=overwrite, what="image", suffixes=(".png",))
    a = np.asarray(image, np.float64)
    if a.ndim != 3 or a.shape[2] < 3:
        raise InputError(f"{p}: expected an (H, W, 3) image, got {a.shape}")
    h, w = a.shape[:2]
    v = np.round(np.clip(np.nan_to_num(a[..., :3]), 0.0, 1.0) * 65535.0)
    rows = v.astype(">u2").reshape(h, w * 3)
    raw = np.empty((h, 1 + 6 * w), np.uint8)
    raw[:, 0] = 0  # filter: none
    raw[:, 1:] = rows.view(np.uint8).reshape(h, 6 * w)
    parts = [
        b"\x89PNG\r\n\x1a\n",
        _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0)),
    ]
    if cicp is not None:
        parts.append(_chunk(b"cICP", bytes(cicp)))
    parts += [_chunk(b"IDAT", zlib.compress(raw.tobytes(), 6)), _chunk(b"IEND", b"")]
    _atomic_write(p, b"".join(parts))


def read_png16(path) -> tuple[np.ndarray, tuple[int, int, int, int] | None]:
    """Read a PNG as float32 in [0, 1] (8- or 16-bit) and its cICP, if any."""
    from PIL import Image

    p = Path(path)
    data = _read(p)
    cicp = None
    i = data.find(b"cICP")
    if i >= 4:
        cicp = tuple(data[i + 4 : i + 8])
    if data[24] == 16 and data[25] in (2, 6):  # 16-bit RGB(A): decode ourselves
        return _decode_png16(p, data), cicp
    try:
        with Image.open(p) as img:
            arr = np.asarray(img.convert("RGB"), np.float32) / 255.0
    except OSError as exc:
        raise InputError(f"{p}: cannot read PNG ({exc})") from None
    return arr, cicp


def _decode_png16(p: Path, data: bytes) -> np.ndarray:
    w, h = struct.unpack(">II", data[16:24])
    channels = 3 if data[25] == 2 else 4
    if data[28] != 0:
        raise InputError(f"{p}: interlaced 16-bit PNGs are not supported")
    idat = bytearray()
    pos = 8
    while pos + 8 <= len(data):
        n = struct.unpack(">I", data[pos : pos + 4])[0]
        kind = data[pos + 4 : pos + 8]
        if kind == b"IDAT":
            idat += data[pos + 8 : pos + 8 + n]
        pos += 12 + n
    try:
        raw = np.frombuffer(zlib.decompress(bytes(idat)), np.uint8)
    except zlib.error as exc:
        raise InputError(f"{p}: corrupt PNG data ({exc})") from None
    stride = 2 * channels * w
    if raw.size != h * (stride + 1):
        raise InputError(f"{p}: PNG data has the wrong size")
    rows = raw.reshape(h, stride + 1)
    out = np.zeros((h, stride), np.int32)
    bpp = 2 * channels
    prev = np.zeros(stride, np.int32)
    for y in range(h):
        f, line = rows[y, 0], rows[y, 1:].astype(np.int32)
        cur = np.zeros(stride, np.int32)
        if f == 0:
            cur = line
        elif f == 2:
            cur = (line + prev) & 0xFF
        elif f == 1:  # Sub: a running sum per byte position within a pixel
            cur = (np.cumsum(line.reshape(-1, bpp), axis=0) & 0xFF).reshape(-1)
        else:  # Average and Paeth depend on the byte to the left: go per byte
            for x in range(stride):
                a = cur[x - bpp] if x >= bpp else 0
                b = prev[x]
                c = prev[x - bpp] if x >= bpp else 0
                if f == 3:
                    pred = (a + b) // 2
                else:
                    pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                cur[x] = (line[x] + pred) & 0xFF
        out[y] = cur
        prev = cur
    v = out.astype(np.uint8).view(">u2").reshape(h, w, channels).astype(np.float32)
    return v[..., :3] / 65535.0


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
        raise InputError(f"{p}: cannot read EXR ({exc})") from None
    return np.ascontiguousarray(px)


def write_exr(path, image: np.ndarray, *, overwrite: bool = False) -> None:
    """Write scene-linear RGB as a half-float OpenEXR file."""
    exr = _openexr()
    p = check_writable(path, overwrite=overwrite, what="image", suffixes=(".exr",))
    rgb = np.ascontiguousarray(
        np.asarray(image, np.float32)[..., :3].astype(np.float16)
    )
    header = {"compression": exr.ZIP_COMPRESSION, "type": exr.scanlineimage}
    from .io import atomic_path

    with atomic_path(p) as tmp:
        exr.File(header, {"RGB": rgb}).write(str(tmp))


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


def _read(p: Path) -> bytes:
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    if not data.startswith(b"\x89PNG\r\n\x1a\n") or len(data) < 33:
        raise InputError(f"{p}: not a PNG file")
    return data


def _atomic_write(p: Path, data: bytes) -> None:
    from .io import write_atomic

    write_atomic(p, data)
