"""Bad environment maps and settings: one clear line naming the file or the
setting, or a logged warning and a fallback."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from ember.environment import Environment, equirect_from_array, load_equirect
from ember.errors import InputError
from ember.imageio import write_hdr, write_png16

from .maps import synthetic_sky


def _one_line(exc: pytest.ExceptionInfo, *needles: str) -> str:
    msg = str(exc.value)
    assert "\n" not in msg, msg
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"
    return msg


def test_a_good_map_reads_back(tmp_path):
    img = synthetic_sky(64)
    write_hdr(tmp_path / "sky.hdr", img)
    got = load_equirect(tmp_path / "sky.hdr")
    assert got.shape == (32, 64, 3) and got.dtype == np.float32
    # RGBE keeps 8 bits of mantissa per channel: 1% relative, per texel
    np.testing.assert_allclose(got, img, rtol=0.01, atol=1e-3)


def test_a_missing_file(tmp_path):
    with pytest.raises(InputError) as e:
        load_equirect(tmp_path / "nope.hdr")
    _one_line(e, "nope.hdr", "no such file")


def test_a_png_is_refused_with_the_reason(tmp_path):
    p = tmp_path / "sky.png"
    write_png16(p, np.zeros((4, 8, 3)), cicp=None)
    with pytest.raises(InputError) as e:
        load_equirect(p)
    _one_line(e, "sky.png", "HDR image (.hdr or .exr)", "not a .png file")


def test_a_png_named_hdr_is_refused(tmp_path):
    p = tmp_path / "sky.hdr"
    write_png16(tmp_path / "x.png", np.zeros((4, 8, 3)), cicp=None)
    p.write_bytes((tmp_path / "x.png").read_bytes())
    with pytest.raises(InputError) as e:
        load_equirect(p)
    _one_line(e, "sky.hdr", "not a Radiance .hdr file")


def test_an_empty_map_is_refused(tmp_path):
    p = tmp_path / "empty.hdr"
    p.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 0 +X 0\n")
    with pytest.raises(InputError) as e:
        load_equirect(p)
    _one_line(e, "empty.hdr", "empty image (0x0)")
    with pytest.raises(InputError) as e:
        equirect_from_array(np.zeros((0, 0, 3)), name="arr")
    _one_line(e, "arr", "empty image")
    with pytest.raises(InputError) as e:
        equirect_from_array(np.zeros((4, 8)), name="arr")
    _one_line(e, "arr", "(H, W, 3)")


def test_a_tiny_map_is_a_uniform_environment(tmp_path):
    # 1 x 1 is a legitimate map (a uniform environment): not refused
    p = tmp_path / "tiny.hdr"
    write_hdr(p, np.full((1, 2, 3), 0.5, np.float32))
    np.testing.assert_allclose(load_equirect(p), 0.5)


def test_a_map_that_is_not_2_to_1_warns_and_is_used(tmp_path, caplog):
    p = tmp_path / "wide.hdr"
    write_hdr(p, np.ones((10, 30, 3), np.float32))
    with caplog.at_level(logging.WARNING, logger="ember"):
        img = load_equirect(p)
    assert img.shape == (10, 30, 3)
    (rec,) = [r for r in caplog.records if "not 2:1" in r.message]
    assert "wide.hdr" in rec.message and "30x10" in rec.message


def test_non_finite_negative_and_too_bright_values_are_replaced(caplog):
    img = np.ones((8, 16, 3), np.float32)
    img[0, 0] = np.nan
    img[1, 1, 0] = np.inf
    img[2, 2, 1] = -3.0
    img[3, 3, 2] = 1e6
    with caplog.at_level(logging.WARNING, logger="ember"):
        out = equirect_from_array(img, name="map.exr")
    assert np.isfinite(out).all()
    assert out[0, 0].tolist() == [0, 0, 0] and out[1, 1, 0] == 0 and out[2, 2, 1] == 0
    assert out[3, 3, 2] == 65504.0
    text = " | ".join(r.message for r in caplog.records)
    assert "map.exr: 4 non-finite" in text
    assert "1 negative" in text
    assert "1 values above 65504" in text
    # the caller's array is untouched
    assert np.isnan(img[0, 0]).all()


def test_non_finite_values_in_an_exr(tmp_path, caplog):
    pytest.importorskip("OpenEXR")
    from ember.imageio import write_exr

    img = np.ones((8, 16, 3), np.float32)
    img[4, 4] = np.inf
    p = tmp_path / "sky.exr"
    write_exr(p, img)
    with caplog.at_level(logging.WARNING, logger="ember"):
        out = load_equirect(p)
    assert np.isfinite(out).all()
    assert any("sky.exr: 3 non-finite" in r.message for r in caplog.records)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"intensity": -1}, "Environment.intensity must be in [0, inf]"),
        ({"intensity": float("nan")}, "Environment.intensity must be a finite"),
        ({"rotation_deg": float("inf")}, "Environment.rotation_deg must be a finite"),
        ({"background": "sky"}, "Environment.background: 'sky' is not one of"),
        ({"background": (1, 2)}, "Environment.background must be 3 numbers"),
        ({"background": (1, -2, 0)}, "Environment.background[1] must be in"),
        ({"background_blur": 1.5}, "Environment.background_blur must be in [0, 1]"),
        ({"size": 100}, "Environment.size must be a power of two"),
        ({"size": 4096}, "Environment.size must be in [16, 2048]"),
        ({"size": 256.0}, "Environment.size must be an integer"),
        ({"source": 3}, "Environment.source must be a file path or None"),
        ({"source": " "}, "Environment.source is empty"),
    ],
)
def test_settings_are_checked(kwargs, needle):
    with pytest.raises(InputError) as e:
        Environment(**kwargs)
    _one_line(e, needle)


def test_settings_defaults_and_colour_background():
    env = Environment(source=Path("sky.hdr"), background=(1, 0.5, 0))
    assert env.background == (1.0, 0.5, 0.0)
    assert Environment().size == 256 and Environment().source is None
    hash(env)


def test_a_map_wider_than_the_device_allows_is_halved(caplog):
    from types import SimpleNamespace

    from ember.environment.prefilter import _fit_to_device

    img = synthetic_sky(32)  # 32 x 16
    with caplog.at_level(logging.WARNING, logger="ember"):
        out = _fit_to_device(SimpleNamespace(max_texture_2d=8), img, "big.hdr")
    assert out.shape == (4, 8, 3)
    # halving averages 2 x 2 blocks: the mean radiance stays
    np.testing.assert_allclose(out.mean(axis=(0, 1)), img.mean(axis=(0, 1)), rtol=1e-5)
    assert sum("big.hdr: 32x16 is larger" in r.message for r in caplog.records) == 1
