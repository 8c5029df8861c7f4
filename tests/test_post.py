"""ember.post and the `ember post` / `ember lut` commands."""

from __future__ import annotations

import numpy as np
import pytest

from ember.cli.main import main
from ember.effects.bloom import Bloom
from ember.effects.grading import read_lut
from ember.effects.tonemap import Tonemap
from ember.imageio import read_png16, write_exr
from ember.postprocess import post


def _hdr(seed=0, shape=(24, 40)):
    rng = np.random.default_rng(seed)
    return (2.0 ** rng.uniform(-5, 4, (*shape, 3))).astype(np.float32)


def test_linear_output_at_zero_ev_is_the_input(gpu):
    img = _hdr()
    np.testing.assert_allclose(post(img, output_space="linear"), img, rtol=1e-6)
    np.testing.assert_allclose(
        post(img, output_space="linear", exposure=1.0), 2 * img, rtol=1e-6
    )


@pytest.mark.parametrize("op", ["aces", "agx", "pbr_neutral"])
def test_display_output_matches_the_tonemap_reference(gpu, op):
    img = _hdr(1)
    out = post(img, tonemap=op, exposure=0.5, bits=16)
    want = Tonemap(operator=op, exposure_ev=0.5).reference(img.astype(np.float64))
    np.testing.assert_allclose(out, want, atol=1e-3)


def test_bloom_sanitizes_and_counts_nonfinite(gpu):
    img = _hdr(2)
    img[3, 5] = np.nan
    img[7, 9, 1] = np.inf
    stats = {}
    out = post(img, bloom=Bloom.NATURAL, stats=stats)
    assert np.isfinite(out).all()
    assert stats["nonfinite_pixels"] == 2


def test_srgb_input_space_decodes(gpu):
    srgb = np.full((8, 8, 3), 188, np.uint8)  # 188/255 encodes linear ~0.5
    out = post(srgb, input_space="srgb", output_space="linear")
    np.testing.assert_allclose(out, 0.5029, atol=2e-3)


def test_cli_post_png_pq_and_exr(gpu, tmp_path, capsys):
    src = tmp_path / "in.exr"
    write_exr(src, _hdr(3))
    assert main(["post", str(src), "-o", str(tmp_path / "a.png")]) == 0
    assert (
        main(
            [
                "post",
                str(src),
                "-o",
                str(tmp_path / "pq.png"),
                "--output-space",
                "pq1000",
            ]
        )
        == 0
    )
    img, cicp = read_png16(tmp_path / "pq.png")
    assert cicp == (9, 16, 0, 1) and img.shape == (24, 40, 3)
    assert (
        main(
            [
                "post",
                str(src),
                "-o",
                str(tmp_path / "l.exr"),
                "--output-space",
                "linear",
            ]
        )
        == 0
    )
    # Never over a file without --force; bad names are one-line errors.
    assert main(["post", str(src), "-o", str(tmp_path / "a.png")]) == 2
    assert (
        main(["post", str(src), "-o", str(tmp_path / "b.png"), "--tonemap", "nope"])
        == 2
    )
    assert (
        main(
            [
                "post",
                str(src),
                "-o",
                str(tmp_path / "c.png"),
                "--output-space",
                "linear",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith("ember: error:") for line in err) and len(err) == 3


def test_cli_lut_neutral_import_match(gpu, tmp_path, capsys):
    strip, cube = tmp_path / "neutral.png", tmp_path / "look.cube"
    assert main(["lut", "neutral", "-o", str(strip)]) == 0
    assert main(["lut", "import", str(strip), "-o", str(cube)]) == 0
    lut = read_lut(cube)
    rgb = np.random.default_rng(4).random((200, 3))
    # The neutral strip reads back as the identity (8-bit strip).
    np.testing.assert_allclose(lut.apply_cpu(rgb), rgb, atol=1.5 / 255)
    assert main(["lut", "match", str(strip), "-o", str(tmp_path / "m.cube")]) == 0
    assert read_lut(tmp_path / "m.cube").size == 33
    assert main(["lut", "import", str(strip), "-o", str(cube)]) == 2  # exists
