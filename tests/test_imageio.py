"""HDR image files: Radiance RGBE, 16-bit PNG with cICP, OpenEXR; the pixel budget."""

from __future__ import annotations

import struct
import tracemalloc
import zlib

import numpy as np
import pytest
from PIL import Image

from ember import imageio
from ember.errors import InputError
from ember.imageio import (
    CICP_PQ_REC2020,
    CICP_SRGB,
    read_exr,
    read_hdr,
    read_image,
    read_png16,
    write_exr,
    write_hdr,
    write_png16,
)
from tests.conftest import asset
from tests.fuzzing import rle_rgbe_bytes


def test_reads_the_shared_radiance_map():
    img = read_hdr(asset("envmap_venice_sunset_1k/venice_sunset_1k.hdr"))
    assert img.shape == (512, 1024, 3) and img.dtype == np.float32
    assert np.isfinite(img).all() and img.min() >= 0
    # A sunset: the sky is far brighter than the ground, the sun brighter still.
    assert img[:128].mean() > 2 * img[-128:].mean()
    assert img.max() > 20 * np.median(img)


def test_rgbe_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    img = (2.0 ** rng.uniform(-8, 8, (9, 13, 3))).astype(np.float32)
    img[0, 0] = 0.0
    write_hdr(tmp_path / "a.hdr", img)
    back = read_hdr(tmp_path / "a.hdr")
    # RGBE keeps 8 mantissa bits of the largest channel.
    bound = img.max(axis=2, keepdims=True) / 128
    assert np.all(np.abs(back - img) <= bound)
    assert back[0, 0].tolist() == [0.0, 0.0, 0.0]


def test_png16_round_trip_with_cicp(tmp_path):
    rng = np.random.default_rng(1)
    img = rng.random((7, 11, 3))
    write_png16(tmp_path / "a.png", img, cicp=CICP_PQ_REC2020)
    back, cicp = read_png16(tmp_path / "a.png")
    assert cicp == CICP_PQ_REC2020
    np.testing.assert_allclose(back, img, atol=0.5 / 65535 + 1e-7)
    # A standard decoder reads it too (Pillow keeps 8 bits of 48-bit RGB).
    with Image.open(tmp_path / "a.png") as im:
        assert im.size == (11, 7)


def test_exr_round_trip(tmp_path):
    pytest.importorskip("OpenEXR", reason="EXR support needs the reference extra")
    img = np.linspace(0, 40, 5 * 6 * 3, dtype=np.float32).reshape(5, 6, 3)
    write_exr(tmp_path / "a.exr", img)
    np.testing.assert_allclose(read_exr(tmp_path / "a.exr"), img, rtol=1e-3)
    np.testing.assert_allclose(read_image(tmp_path / "a.exr"), img, rtol=1e-3)


def test_writers_refuse_to_overwrite(tmp_path):
    (tmp_path / "a.png").write_bytes(b"keep")
    with pytest.raises(InputError, match="exists"):
        write_png16(tmp_path / "a.png", np.zeros((2, 2, 3)), cicp=None)
    assert (tmp_path / "a.png").read_bytes() == b"keep"


@pytest.mark.parametrize(
    ("name", "data", "message"),
    [
        (
            "t.hdr",
            b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 4 +X 4\n\x01",
            "truncated",
        ),
        ("n.hdr", b"P6 not radiance", "not a Radiance"),
        ("r.hdr", b"#?RADIANCE\n\n+Y 4 +X 4\n", "top-down"),
        ("x.png", b"GIF89a", "not a PNG"),
        ("y.tga", b"", "unsupported image type"),
    ],
)
def test_bad_files_name_the_problem(tmp_path, name, data, message):
    (tmp_path / name).write_bytes(data)
    with pytest.raises(InputError, match=message):
        read_image(tmp_path / name)


# -- PNG: every colour type and row filter, decoded exactly -------------------------

# Bytes per pixel for 16-bit samples, by colour type: grey, RGB, grey+alpha, RGBA.
_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}


def _chunk(kind: bytes, body: bytes) -> bytes:
    crc = zlib.crc32(kind + body) & 0xFFFFFFFF
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", crc)


def _filter_rows(rows: np.ndarray, bpp: int, filters) -> bytes:
    """Apply PNG row filters (specification section 9) to raw scanlines.

    Encoding filters from the unfiltered bytes is independent of the decoder
    under test: each filtered byte is the raw byte minus a predictor of raw
    neighbours, so a whole row goes at once.
    """
    out = []
    prev = np.zeros(rows.shape[1], np.int32)
    for y, f in enumerate(filters):
        cur = rows[y].astype(np.int32)
        a = np.concatenate([np.zeros(bpp, np.int32), cur[:-bpp]])
        c = np.concatenate([np.zeros(bpp, np.int32), prev[:-bpp]])
        b = prev
        if f == 0 or f > 4:
            pred = np.zeros_like(cur)
        elif f == 1:
            pred = a
        elif f == 2:
            pred = b
        elif f == 3:
            pred = (a + b) // 2
        else:  # Paeth: the neighbour nearest to a + b - c, ties to a, then b.
            p = a + b - c
            pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
            pred = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
        out.append(bytes([f]) + ((cur - pred) & 0xFF).astype(np.uint8).tobytes())
        prev = cur
    return b"".join(out)


def _png16(values: np.ndarray, colour: int, filters, *, before_idat=b"") -> bytes:
    """A 16-bit PNG of ``values`` ((H, W, channels) uint16) with chosen filters."""
    h, w, n = values.shape
    rows = values.astype(">u2").reshape(h, w * n).view(np.uint8)
    raw = _filter_rows(rows, 2 * n, filters)
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, colour, 0, 0, 0))
        + before_idat
        + _chunk(b"IDAT", zlib.compress(raw))
        + _chunk(b"IEND", b"")
    )


def _values(h: int, w: int, n: int, seed: int) -> np.ndarray:
    # Random samples (every Paeth branch is taken) with both extremes and the
    # 50/65535 that an 8-bit path reads as 0.196 instead of 0.00076.
    v = np.random.default_rng(seed).integers(0, 65536, (h, w, n)).astype(np.uint16)
    v[0, 0], v[0, 1], v[-1, -1] = 0, 65535, 50
    return v


def _as_codes(img: np.ndarray) -> np.ndarray:
    return np.rint(img.astype(np.float64) * 65535).astype(np.int64)


@pytest.mark.parametrize("colour", [0, 2, 4, 6], ids=["grey", "rgb", "grey_a", "rgba"])
@pytest.mark.parametrize("filt", [0, 1, 2, 3, 4], ids=lambda f: f"filter{f}")
def test_png16_every_colour_type_and_filter_reads_exactly(tmp_path, colour, filt):
    v = _values(6, 9, _CHANNELS[colour], seed=10 * colour + filt)
    (tmp_path / "a.png").write_bytes(_png16(v, colour, [filt] * 6))
    img, cicp = read_png16(tmp_path / "a.png")
    assert img.shape == (6, 9, 3) and img.dtype == np.float32 and cicp is None
    assert img.flags.writeable and img.flags.c_contiguous
    colour_part = v[..., :1] if colour in (0, 4) else v[..., :3]  # alpha dropped
    expect = np.broadcast_to(colour_part, (6, 9, 3)).astype(np.int64)
    np.testing.assert_array_equal(_as_codes(img), expect)
    np.testing.assert_array_equal(img, expect.astype(np.float32) / np.float32(65535))


def test_png16_rows_with_different_filters(tmp_path):
    v = _values(10, 7, 3, seed=3)
    (tmp_path / "m.png").write_bytes(_png16(v, 2, [4, 0, 1, 3, 2, 4, 4, 3, 1, 0]))
    np.testing.assert_array_equal(_as_codes(read_png16(tmp_path / "m.png")[0]), v)


def test_png16_grey_keeps_16_bits(tmp_path):
    v = np.array([[[50], [65535], [1], [32768]]], np.uint16)
    (tmp_path / "g.png").write_bytes(_png16(v, 0, [0]))
    img, _ = read_png16(tmp_path / "g.png")
    assert img[0, 0, 0] == np.float32(50) / np.float32(65535)  # not 0.196
    np.testing.assert_array_equal(_as_codes(img)[0, :, 1], [50, 65535, 1, 32768])


def test_png16_written_by_pillow_reads_exactly(tmp_path):
    # Another encoder, with its own filter choices.
    grey = (np.arange(40 * 30).reshape(30, 40) * 50 % 65536).astype(np.uint16)
    Image.fromarray(grey).save(tmp_path / "g.png")
    back, _ = read_png16(tmp_path / "g.png")
    np.testing.assert_array_equal(_as_codes(back)[..., 0], grey)


@pytest.mark.parametrize("bad", [5, 7, 255])
def test_png16_unknown_filter_type_is_an_error(tmp_path, bad):
    v = _values(4, 5, 3, seed=4)
    (tmp_path / "f.png").write_bytes(_png16(v, 2, [0, 1, bad, 0]))
    with pytest.raises(InputError, match=r"f\.png: corrupt PNG .*filter"):
        read_png16(tmp_path / "f.png")


def test_png16_cicp_round_trip_is_bit_exact(tmp_path):
    rng = np.random.default_rng(5)
    img = rng.random((33, 47, 3))
    img[0, :4] = [[0, 0, 0], [1, 1, 1], [50 / 65535] * 3, [0.5, 0.25, 1.0]]
    write_png16(tmp_path / "pq.png", img, cicp=CICP_PQ_REC2020)
    back, cicp = read_png16(tmp_path / "pq.png")
    assert cicp == CICP_PQ_REC2020
    np.testing.assert_array_equal(_as_codes(back), np.rint(img * 65535))
    # Reading and writing again gives the same file, byte for byte.
    write_png16(tmp_path / "again.png", back, cicp=cicp)
    assert (tmp_path / "again.png").read_bytes() == (tmp_path / "pq.png").read_bytes()


def test_png_cicp_is_read_from_its_chunk_only(tmp_path):
    v = _values(3, 4, 3, seed=6)
    # The letters "cICP" inside another chunk's payload are not a cICP chunk.
    decoy = _chunk(b"tEXt", b"Comment\0cICP\x09\x10\x00\x01")
    (tmp_path / "d.png").write_bytes(_png16(v, 2, [0, 0, 0], before_idat=decoy))
    assert read_png16(tmp_path / "d.png")[1] is None
    good = _chunk(b"cICP", bytes(CICP_SRGB))
    (tmp_path / "c.png").write_bytes(_png16(v, 2, [0, 0, 0], before_idat=good))
    assert read_png16(tmp_path / "c.png")[1] == CICP_SRGB


@pytest.mark.parametrize("mode", ["1", "L", "LA", "P", "RGB", "RGBA"])
def test_8_bit_and_palette_pngs_read_at_full_scale(tmp_path, mode):
    src = Image.new("RGB", (5, 3), (255, 128, 0))
    src.convert(mode).save(tmp_path / "e.png")
    img, _ = read_png16(tmp_path / "e.png")
    with Image.open(tmp_path / "e.png") as im:
        expect = np.asarray(im.convert("RGB"), np.float32) / 255
    np.testing.assert_array_equal(img, expect)


def test_corrupt_pngs_are_input_errors(tmp_path):
    v = _values(8, 8, 3, seed=7)
    data = _png16(v, 2, [4] * 8)
    names = []
    # Every cut before the end of the IDAT chunk's CRC (IEND takes 12 bytes).
    for cut in range(len(data) - 12):
        names.append(f"cut{cut}.png")
        (tmp_path / names[-1]).write_bytes(data[:cut])
    bad_crc = bytearray(data)
    bad_crc[45] ^= 0xFF  # inside the IDAT payload: its CRC no longer matches
    names.append("crc.png")
    (tmp_path / "crc.png").write_bytes(bytes(bad_crc))
    for name in names:
        with pytest.raises(InputError, match=rf"{name}: (not a PNG|truncated|corrupt)"):
            read_png16(tmp_path / name)
    # Without the IEND chunk every pixel is still there, and read, as libpng
    # and Pillow read it.
    (tmp_path / "no_end.png").write_bytes(data[:-12])
    np.testing.assert_array_equal(_as_codes(read_png16(tmp_path / "no_end.png")[0]), v)


# -- Radiance .hdr: truncation and corruption -------------------------------------


def _rgbe_values(h: int, w: int) -> np.ndarray:
    rng = np.random.default_rng(8)
    rgbe = rng.integers(0, 256, (h, w, 4)).astype(np.uint8)
    rgbe[..., 3] = 128 + rng.integers(-4, 4, (h, w))
    rgbe[:, w // 2 :, :] = rgbe[:, w // 2 : w // 2 + 1, :]  # long runs too
    return rgbe


def _rgbe_to_float(rgbe: np.ndarray) -> np.ndarray:
    e = rgbe[..., 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0)
    return (rgbe[..., :3] * scale[..., None]).astype(np.float32)


def test_rle_hdr_decodes_exactly(tmp_path):
    rgbe = _rgbe_values(6, 300)
    (tmp_path / "r.hdr").write_bytes(rle_rgbe_bytes(rgbe))
    np.testing.assert_array_equal(read_hdr(tmp_path / "r.hdr"), _rgbe_to_float(rgbe))


@pytest.mark.parametrize("kind", ["rle", "flat"])
def test_hdr_cut_at_every_offset_is_one_input_error(tmp_path, kind):
    rgbe = _rgbe_values(4, 24)
    if kind == "rle":
        data = rle_rgbe_bytes(rgbe)
    else:
        write_hdr(tmp_path / "full.hdr", _rgbe_to_float(rgbe))
        data = (tmp_path / "full.hdr").read_bytes()
    path = tmp_path / "cut.hdr"
    for cut in range(len(data)):
        path.write_bytes(data[:cut])
        with pytest.raises(InputError) as info:
            read_hdr(path)
        msg = str(info.value)
        assert msg.startswith(f"{path}: ") and "\n" not in msg, (cut, msg)
    path.write_bytes(data)
    assert read_hdr(path).shape == (4, 24, 3)


def test_hdr_corrupt_runs_are_input_errors(tmp_path):
    rgbe = _rgbe_values(3, 40)
    data = bytearray(rle_rgbe_bytes(rgbe))
    start = data.index(b"+X 40\n") + 6
    cases = {
        "zero.hdr": (start + 4, 0),  # a run of length 0
        "over.hdr": (start + 4, 128 + 127),  # a run past the scanline's end
        "width.hdr": (start + 3, 41),  # the scanline says it is 41 wide
    }
    for name, (at, value) in cases.items():
        bad = bytearray(data)
        bad[at] = value
        (tmp_path / name).write_bytes(bytes(bad))
        with pytest.raises(InputError, match=rf"{name}: (corrupt|truncated)"):
            read_hdr(tmp_path / name)


def test_hdr_any_byte_changed_decodes_or_is_an_input_error(tmp_path):
    # RLE data has no checksum: a changed byte may still decode, to some image
    # of the declared size; it never escapes as another kind of error.
    rgbe = _rgbe_values(4, 40)
    data = rle_rgbe_bytes(rgbe)
    start = data.index(b"+X 40\n") + 6
    path = tmp_path / "x.hdr"
    for at in range(start, len(data), 3):
        bad = bytearray(data)
        bad[at] ^= 0xA5
        path.write_bytes(bytes(bad))
        try:
            img = read_hdr(path)
        except InputError as exc:
            assert str(exc).startswith(f"{path}: ")
        else:
            assert img.shape == (4, 40, 3)


# -- the pixel budget ---------------------------------------------------------------


def _ihdr_only_png(w: int, h: int, depth: int) -> bytes:
    """An RGB PNG that declares w x h and holds 64 bytes of zeros (a few rows)."""
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, 2, 0, 0, 0))
        + _chunk(b"IDAT", zlib.compress(bytes(64)))
        + _chunk(b"IEND", b"")
    )


@pytest.mark.parametrize(
    ("w", "h", "depth"), [(100_000, 100_000, 8), (20_000, 10_000, 16)]
)
def test_png_over_the_budget_is_refused_before_decoding(tmp_path, w, h, depth):
    (tmp_path / "bomb.png").write_bytes(_ihdr_only_png(w, h, depth))
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=r"bomb\.png: .*over the image pixel"):
            read_image(tmp_path / "bomb.png")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    # Only the file and the error: a decode would allocate w*h*6 bytes first.
    assert peak < 1 << 20


def test_hdr_shorter_than_its_declared_size_is_refused_before_decoding(tmp_path):
    # 8000 x 8000 is within the budget, but 10 bytes cannot hold it: refused
    # without the decoder first allocating the 768 MB float image.
    (tmp_path / "short.hdr").write_bytes(
        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 8000 +X 8000\n" + bytes(10)
    )
    tracemalloc.start()
    try:
        with pytest.raises(InputError, match=r"short\.hdr: truncated pixel data"):
            read_hdr(tmp_path / "short.hdr")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20


def test_hdr_and_exr_over_the_budget_are_refused(tmp_path, monkeypatch):
    (tmp_path / "big.hdr").write_bytes(
        b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 100000 +X 100000\n\x02\x02"
    )
    with pytest.raises(InputError, match=r"big\.hdr: 100000x100000 .*budget"):
        read_image(tmp_path / "big.hdr")
    write_hdr(tmp_path / "small.hdr", np.ones((4, 5, 3)))
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 19)
    with pytest.raises(InputError, match=r"small\.hdr: 5x4 is 20 pixels"):
        read_image(tmp_path / "small.hdr")
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 20)
    assert read_image(tmp_path / "small.hdr").shape == (4, 5, 3)
    pytest.importorskip("OpenEXR", reason="EXR support needs the reference extra")
    write_exr(tmp_path / "a.exr", np.ones((4, 5, 3)))
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 19)
    with pytest.raises(InputError, match=r"a\.exr: 5x4 is 20 pixels"):
        read_image(tmp_path / "a.exr")


def test_budget_from_the_environment(tmp_path, monkeypatch):
    write_png16(tmp_path / "a.png", np.zeros((4, 5, 3)), cicp=None)
    monkeypatch.setenv("EMBER_MAX_IMAGE_PIXELS", "19")
    with pytest.raises(InputError, match=r"a\.png: 5x4 is 20 pixels.*budget of 19"):
        read_image(tmp_path / "a.png")
    monkeypatch.setenv("EMBER_MAX_IMAGE_PIXELS", "20")
    assert read_image(tmp_path / "a.png").shape == (4, 5, 3)
    # The module setting wins over the environment.
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 19)
    with pytest.raises(InputError, match="budget of 19"):
        read_image(tmp_path / "a.png")
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", None)
    monkeypatch.setenv("EMBER_MAX_IMAGE_PIXELS", "lots")
    with pytest.raises(InputError, match="EMBER_MAX_IMAGE_PIXELS='lots': must be"):
        read_image(tmp_path / "a.png")
    monkeypatch.delenv("EMBER_MAX_IMAGE_PIXELS")
    assert imageio.max_image_pixels() == imageio.DEFAULT_MAX_IMAGE_PIXELS == 8192**2


def test_budget_for_one_block():
    with imageio.image_pixel_budget(123):
        assert imageio.max_image_pixels() == 123
    assert imageio.MAX_IMAGE_PIXELS is None
    with pytest.raises(InputError, match="--max-image-pixels: must be at least 1"):
        with imageio.image_pixel_budget(0):
            pass


# -- the command line ---------------------------------------------------------------


def test_cli_refuses_an_image_over_the_flag_budget(tmp_path, capsys):
    from ember.cli.main import main

    write_hdr(tmp_path / "in.hdr", np.ones((4, 5, 3)))
    out = tmp_path / "out.png"
    argv = ["post", str(tmp_path / "in.hdr"), "-o", str(out)]
    assert main([*argv, "--max-image-pixels", "19"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ember: error: ") and err.count("\n") == 1
    assert f"{tmp_path / 'in.hdr'}: 5x4 is 20 pixels" in err
    assert "budget of 19 (raise it with --max-image-pixels" in err
    assert imageio.MAX_IMAGE_PIXELS is None and not out.exists()
    assert main([*argv, "--max-image-pixels", "0"]) == 2
    assert "--max-image-pixels: must be at least 1" in capsys.readouterr().err


def test_cli_truncated_hdr_is_one_line_exit_2(tmp_path, capsys):
    from ember.cli.main import main

    write_hdr(tmp_path / "in.hdr", np.ones((4, 5, 3)))
    data = (tmp_path / "in.hdr").read_bytes()
    (tmp_path / "cut.hdr").write_bytes(data[:-7])
    assert main(["post", str(tmp_path / "cut.hdr"), "-o", str(tmp_path / "o.png")]) == 2
    err = capsys.readouterr().err
    assert err == f"ember: error: {tmp_path / 'cut.hdr'}: truncated pixel data\n"


def test_cli_flag_raises_the_budget_over_the_environment(tmp_path, monkeypatch):
    from ember.cli.main import main

    pytest.importorskip("wgpu")
    write_hdr(tmp_path / "in.hdr", np.ones((4, 5, 3)))
    monkeypatch.setenv("EMBER_MAX_IMAGE_PIXELS", "10")
    argv = ["post", str(tmp_path / "in.hdr"), "-o", str(tmp_path / "o.png")]
    assert main(argv) == 2
    assert main([*argv, "--max-image-pixels", "20"]) == 0
    assert (tmp_path / "o.png").exists()


def test_cli_lut_match_reference_photo_over_the_budget(tmp_path, capsys):
    from ember.cli.main import main

    Image.new("RGB", (64, 48), (90, 120, 200)).save(tmp_path / "ref.jpg")
    argv = ["lut", "match", str(tmp_path / "ref.jpg"), "-o", str(tmp_path / "m.cube")]
    # 1/8 size (8x6) is still over 47 pixels: refused, naming the photo.
    assert main([*argv, "--size", "17", "--max-image-pixels", "47"]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'ref.jpg'}: 64x48 is 3,072 pixels, over" in err
    # 1/8 size fits 48: decoded small, with a warning, and matched.
    assert main([*argv, "--size", "17", "--max-image-pixels", "48"]) == 0
    assert "decoded at 8x6 (1/8)" in capsys.readouterr().err
    (tmp_path / "bad.jpg").write_bytes(b"GIF89a")
    argv[2] = str(tmp_path / "bad.jpg")
    argv[-1] = str(tmp_path / "n.cube")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "bad.jpg: not a readable PNG/JPEG image (unknown format" in err
