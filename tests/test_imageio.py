"""HDR image files: Radiance RGBE, 16-bit PNG with cICP, OpenEXR."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from ember.errors import InputError
from ember.imageio import (
    CICP_PQ_REC2020,
    read_exr,
    read_hdr,
    read_image,
    read_png16,
    write_exr,
    write_hdr,
    write_png16,
)
from tests.conftest import asset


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


def test_png16_filters_written_by_other_encoders(tmp_path):
    # Pillow writes 16-bit grey with its own filter choices; decode must agree.
    grey = (np.arange(40 * 30).reshape(30, 40) * 50 % 65536).astype(np.uint16)
    Image.fromarray(grey).save(tmp_path / "g.png")
    back, _ = read_png16(tmp_path / "g.png")
    assert back.shape == (30, 40, 3)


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
