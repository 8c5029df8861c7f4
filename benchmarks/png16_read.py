"""Time reading a 48-bit (16-bit RGB) PNG whose every row uses the Paeth filter.

Paeth is the filter encoders pick most for photographic and rendered images,
and the one whose predictor depends on the byte to the left, so it is the
slowest to undo. The file is made here (a smooth gradient plus noise, like a
render with film grain), written to a temporary folder and read with
``ember.imageio.read_png16``; the script prints the median read time and the
peak memory numpy and the decoder allocate during one more read (tracemalloc).

    python benchmarks/png16_read.py [--size 4096x2048] [--repeat 3] [--no-memory]
                                    [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import statistics
import struct
import tempfile
import time
import tracemalloc
import zlib
from pathlib import Path

import numpy as np

from ember.imageio import read_png16


def paeth_png16(values: np.ndarray) -> bytes:
    """Encode (H, W, 3) uint16 as a PNG with filter 4 (Paeth) on every row.

    The predictor is the neighbour (left a, up b, up-left c) nearest to
    a + b - c, ties to a then b (PNG specification, section 9.4).
    """
    h, w, n = values.shape
    rows = values.astype(">u2").reshape(h, w * n).view(np.uint8).astype(np.int16)
    bpp = 2 * n
    up = np.zeros_like(rows)
    up[1:] = rows[:-1]
    left = np.zeros_like(rows)
    left[:, bpp:] = rows[:, :-bpp]
    upleft = np.zeros_like(rows)
    upleft[:, bpp:] = up[:, :-bpp]
    p = left + up - upleft
    pa, pb, pc = np.abs(p - left), np.abs(p - up), np.abs(p - upleft)
    pred = np.where((pa <= pb) & (pa <= pc), left, np.where(pb <= pc, up, upleft))
    raw = np.empty((h, 1 + w * bpp), np.uint8)
    raw[:, 0] = 4
    raw[:, 1:] = (rows - pred) & 0xFF

    def chunk(kind: bytes, body: bytes) -> bytes:
        crc = zlib.crc32(kind + body) & 0xFFFFFFFF
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", crc)

    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw.tobytes(), 6))
        + chunk(b"IEND", b"")
    )


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="4096x2048", help="WIDTHxHEIGHT")
    ap.add_argument("--repeat", type=int, default=3, help="reads to time")
    ap.add_argument("--json", metavar="PATH", help="also write the figures here")
    ap.add_argument(
        "--memory",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="one more read, traced, for the peak memory it allocates",
    )
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    base = np.stack([xx / w, yy / h, (xx + yy) / (w + h)], axis=-1) * 60000
    values = (base + rng.normal(0, 300, (h, w, 3))).clip(0, 65535).astype(np.uint16)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "paeth16.png"
        path.write_bytes(paeth_png16(values))
        size = path.stat().st_size
        del base
        times = []
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            img, _ = read_png16(path)
            times.append(time.perf_counter() - t0)
            exact = np.array_equal(np.rint(img * 65535.0).astype(np.uint16), values)
            del img
        peak = None
        if args.memory:
            # A separate read: tracing every allocation slows Python code a lot.
            tracemalloc.start()
            read_png16(path)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
    result = {
        "size": f"{w}x{h}",
        "file_bytes": size,
        "reads": len(times),
        "median_s": round(statistics.median(times), 3),
        "peak_mib": None if peak is None else round(peak / 2**20, 1),
        "exact": exact,
    }
    memory = "" if peak is None else f", peak {peak / 2**20:.0f} MiB allocated"
    print(
        f"read_png16 {w}x{h} Paeth 48-bit ({size / 2**20:.1f} MiB file): "
        f"median {result['median_s']:.3f} s over {len(times)} reads{memory}, "
        f"exact: {exact}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
