"""Texture decoding: the pixel budget, reduced-size JPEG decoding, clean reasons."""

from __future__ import annotations

import io
import json
import logging
import struct
import zlib

import numpy as np
import pytest
from PIL import Image

from ember import imageio
from ember.errors import InputError
from ember.scene.gltf import load_gltf
from ember.scene.images import ImageDecodeError, decode_image
from tests.scene.test_gltf_input import _base, _messages, _write_gltf


def _chunk(kind: bytes, body: bytes) -> bytes:
    crc = zlib.crc32(kind + body) & 0xFFFFFFFF
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", crc)


def _declared_png(w: int, h: int) -> bytes:
    """An 8-bit RGB PNG header declaring w x h, with a few bytes of data."""
    return (
        b"\x89PNG\r\n\x1a\n"
        + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
        + _chunk(b"IDAT", zlib.compress(bytes(64)))
        + _chunk(b"IEND", b"")
    )


def _jpeg(w: int, h: int) -> bytes:
    # Four flat quadrants: a 1/2 or 1/4 size decode keeps their colours.
    img = np.zeros((h, w, 3), np.uint8)
    img[: h // 2, : w // 2] = (200, 40, 40)
    img[: h // 2, w // 2 :] = (40, 200, 40)
    img[h // 2 :, : w // 2] = (40, 40, 200)
    img[h // 2 :, w // 2 :] = (220, 220, 220)
    out = io.BytesIO()
    Image.fromarray(img).save(out, format="JPEG", quality=95)
    return out.getvalue()


def test_huge_declared_png_is_refused_by_the_budget_not_pillow():
    # 100000 x 100000 is past Pillow's own limit, whose DecompressionBombError
    # used to escape; the budget names the size and how to raise it.
    with pytest.raises(ImageDecodeError, match=r"100000x100000 .*--max-image-pixels"):
        decode_image(_declared_png(100_000, 100_000))
    with pytest.raises(ImageDecodeError, match="12000x12000 is 144,000,000 pixels"):
        decode_image(_declared_png(12_000, 12_000))


def test_budget_is_the_one_setting(monkeypatch):
    png = io.BytesIO()
    Image.new("RGBA", (10, 6), (1, 2, 3, 4)).save(png, format="PNG")
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 59)
    with pytest.raises(ImageDecodeError, match=r"10x6 is 60 pixels.*budget of 59"):
        decode_image(png.getvalue())
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 60)
    assert decode_image(png.getvalue()).shape == (6, 10, 4)
    saved = Image.MAX_IMAGE_PIXELS
    # Raised past Pillow's own limit (about 89 M pixels, an error at twice
    # that), the budget is the one that counts, and Pillow's is put back.
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 10**12)
    assert decode_image(png.getvalue()).shape == (6, 10, 4)
    assert Image.MAX_IMAGE_PIXELS == saved


def test_jpeg_over_the_budget_is_decoded_at_reduced_size(monkeypatch, caplog):
    data = _jpeg(64, 48)  # 3072 pixels
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 1000)
    with caplog.at_level(logging.WARNING, logger="ember"):
        px = decode_image(data, "tiles.jpg")
    assert px.shape == (24, 32, 4)  # 1/2: 768 pixels fit, 3072 do not
    (msg,) = _messages(caplog)
    assert "tiles.jpg: 64x48 is over the image pixel budget of 1,000" in msg
    assert "decoded at 32x24 (1/2)" in msg
    # The quadrants keep their colours (JPEG at quality 95: within 6 levels).
    for (y, x), rgb in {
        (5, 5): (200, 40, 40),
        (5, 26): (40, 200, 40),
        (18, 5): (40, 40, 200),
        (18, 26): (220, 220, 220),
    }.items():
        assert np.abs(px[y, x, :3].astype(int) - rgb).max() <= 6
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 200)
    assert decode_image(data).shape == (12, 16, 4)  # 1/4
    monkeypatch.setattr(imageio, "MAX_IMAGE_PIXELS", 47)  # 8x6 = 48 at 1/8
    with pytest.raises(ImageDecodeError, match="64x48 is 3,072 pixels"):
        decode_image(data)


def test_16_bit_grey_texture_scales_to_8_bits():
    grey = np.array([[0, 257 * 50, 65535]], np.uint16)
    out = io.BytesIO()
    Image.fromarray(grey).save(out, format="PNG")
    px = decode_image(out.getvalue())
    np.testing.assert_array_equal(px[0, :, 0], [0, 50, 255])
    assert (px[..., 3] == 255).all()


def _gltf_with_image(tmp_path, data: bytes, image: dict):
    doc, blob = _base()
    doc["images"] = [image]
    path = _write_gltf(tmp_path, doc, blob, png=False)
    if "uri" in image:
        (tmp_path / image["uri"]).write_bytes(data)
    return path


def test_undecodable_texture_warning_names_the_image_and_reason(tmp_path, caplog):
    path = _gltf_with_image(tmp_path, b"<html>not found</html>", {"uri": "paint.png"})
    with caplog.at_level(logging.WARNING, logger="ember"):
        tex = load_gltf(path).nodes[0].mesh.primitives[0].material.base_color_texture
    assert tex.texture.placeholder
    (msg,) = [m for m in _messages(caplog) if "placeholder" in m]
    assert "'paint.png'" in msg and "image 0: not a readable PNG/JPEG image" in msg
    assert "first bytes: 3c 68 74 6d 6c 3e 6e 6f" in msg
    assert "BytesIO" not in msg and " at 0x" not in msg


def test_truncated_texture_warning_is_one_clean_line(tmp_path, caplog):
    png = io.BytesIO()
    noise = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    Image.fromarray(noise).save(png, format="PNG")
    half = png.getvalue()[: len(png.getvalue()) // 2]
    path = _gltf_with_image(tmp_path, half, {"uri": "cut.png"})
    with caplog.at_level(logging.WARNING, logger="ember"):
        load_gltf(path)
    (msg,) = [m for m in _messages(caplog) if "placeholder" in m]
    assert "'cut.png' (image 0: not a readable PNG/JPEG image (" in msg
    assert "\n" not in msg and "BytesIO" not in msg


def test_texture_over_the_budget_falls_back_or_fails_strict(tmp_path, caplog):
    path = _gltf_with_image(
        tmp_path, _declared_png(12_000, 12_000), {"uri": "huge.png", "name": "Huge"}
    )
    with caplog.at_level(logging.WARNING, logger="ember"):
        tex = load_gltf(path).nodes[0].mesh.primitives[0].material.base_color_texture
    assert tex.texture.placeholder
    (msg,) = [m for m in _messages(caplog) if "placeholder" in m]
    assert "'huge.png' (image 0: 12000x12000 is 144,000,000 pixels, over" in msg
    with pytest.raises(InputError, match=r"huge\.png.*over the image pixel budget"):
        load_gltf(path, strict=True)


def test_embedded_texture_is_named_by_index(tmp_path, caplog):
    doc, blob = _base()
    bad = _declared_png(100_000, 100_000)
    blob = blob + b"\0" * (-len(blob) % 4)
    doc["bufferViews"].append(
        {"buffer": 0, "byteOffset": len(blob), "byteLength": len(bad)}
    )
    blob += bad
    doc["buffers"][0]["byteLength"] = len(blob)
    doc["images"] = [{"bufferView": 3, "mimeType": "image/png"}]
    path = _write_gltf(tmp_path, doc, blob, png=False)
    assert json.loads(path.read_text())["images"][0]["bufferView"] == 3
    with caplog.at_level(logging.WARNING, logger="ember"):
        load_gltf(path)
    (msg,) = [m for m in _messages(caplog) if "placeholder" in m]
    assert "'image 0 (bufferView 3)' (image 0: 100000x100000 is" in msg


def test_texture_beyond_the_device_limit_is_decoded_smaller_where_jpeg_allows(
    tmp_path, caplog
):
    # Within the pixel budget but wider than the device's textures: a JPEG is
    # decoded at the DCT scale that fits, never whole; a PNG cannot be, so it
    # is decoded whole and the upload halves it (as before).
    path = _gltf_with_image(tmp_path, _jpeg(64, 48), {"uri": "wide.jpg"})
    with caplog.at_level(logging.WARNING, logger="ember"):
        scene = load_gltf(path, max_texture_size=20)
    tex = scene.nodes[0].mesh.primitives[0].material.base_color_texture.texture
    assert tex.image.shape == (12, 16, 4)  # 1/4: 32 wide at 1/2 would not fit
    (msg,) = [m for m in _messages(caplog) if "texture limit" in m]
    assert "64x48 is beyond the device's 20 texture limit; decoded at 16x12" in msg
    full = load_gltf(path, max_texture_size=64).nodes[0].mesh.primitives[0]
    assert full.material.base_color_texture.texture.image.shape == (48, 64, 4)
    png = io.BytesIO()
    Image.fromarray(np.zeros((48, 64, 3), np.uint8)).save(png, format="PNG")
    path = _gltf_with_image(tmp_path, png.getvalue(), {"uri": "wide.png"})
    prim = load_gltf(path, max_texture_size=20).nodes[0].mesh.primitives[0]
    assert prim.material.base_color_texture.texture.image.shape == (48, 64, 4)
