"""Pixelate against its numpy twin, its cells and levels, in a rendered frame,
and its settings."""

from __future__ import annotations

import numpy as np
import pytest

import ember
from ember.effects.pixelate import Pixelate, pixelate_reference
from ember.errors import InputError
from ember.frame import run_on_image


def _image(seed: int = 1, h: int = 45, w: int = 80) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.1, 1.1, (h, w, 4)).astype(np.float32)


def _run(image, p):
    return run_on_image(image, lambda f, h: p.add(f, h))


@pytest.mark.parametrize(
    "settings",
    [
        {"block": 6},
        {"block": 7, "levels": 5},
        {"block": 4, "levels": 8, "srgb": True},
        {"block": 1, "levels": 2},
        {"block": 100},
    ],
)
def test_matches_the_numpy_twin(gpu, settings):
    image = _image()
    p = Pixelate(**settings)
    out = _run(image, p)
    np.testing.assert_allclose(out, pixelate_reference(image, p), atol=2e-6)


def test_every_block_is_constant(gpu):
    image = _image(2)
    out = _run(image, Pixelate(block=6))
    for y0 in range(0, 45, 6):
        for x0 in range(0, 80, 6):
            cell = out[y0 : y0 + 6, x0 : x0 + 6].reshape(-1, 4)
            assert (cell == cell[0]).all(), (x0, y0)
    # An odd cell takes its centre pixel; an even one the mean of its 2x2.
    np.testing.assert_array_equal(
        _run(image, Pixelate(block=5))[5:10, 10:15],
        np.broadcast_to(image[7, 12], (5, 5, 4)),
    )
    np.testing.assert_allclose(
        out[6, 6], image[8:10, 8:10].mean(axis=(0, 1)), atol=1e-6
    )
    # The last, cut cells sample the middle of what is inside: rows 42-44.
    np.testing.assert_allclose(out[44, 0], image[43, 2:4].mean(axis=0), atol=1e-6)
    # block 1 is the identity.
    np.testing.assert_array_equal(_run(image, Pixelate(block=1)), image)


def test_values_are_on_the_levels(gpu):
    image = _image(3)
    out = _run(image, Pixelate(block=3, levels=5))
    k = out[..., :3] * 4
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)
    assert set(np.unique(np.round(k))) == {0, 1, 2, 3, 4}
    # Nearest level: never more than half a step from the (clamped) sample.
    plain = np.clip(_run(image, Pixelate(block=3))[..., :3], 0, 1)
    assert np.abs(out[..., :3] - plain).max() <= 0.125 + 1e-6
    np.testing.assert_array_equal(out[..., 3], _run(image, Pixelate(block=3))[..., 3])
    # In sRGB, the encoded values are on the levels.
    out = _run(image, Pixelate(block=3, levels=5, srgb=True))[..., :3]
    encoded = np.where(out <= 0.0031308, out * 12.92, 1.055 * out ** (1 / 2.4) - 0.055)
    np.testing.assert_allclose(encoded * 4, np.round(encoded * 4), atol=1e-5)


def test_runs_after_the_display_transform(gpu):
    scene = ember.demo_scene()
    view = ember.View(aovs=(), passes=[Pixelate(block=4, levels=4)])
    frame = ember.Renderer(64, 36, view).render(scene)
    names = [p["name"] for p in frame.passes]
    assert names.index("pixelate") == names.index("display_transform") + 1
    img = frame.image.reshape(9, 4, 16, 4, 4)
    assert (img == img[:, :1, :, :1]).all()  # 4x4 cells
    assert set(np.unique(frame.image[..., :3])) <= {0, 85, 170, 255}


@pytest.mark.parametrize(
    "kwargs",
    [
        {"block": 0},
        {"block": 2.5},
        {"levels": 1},
        {"levels": 300},
        {"srgb": "yes"},
    ],
)
def test_bad_settings_name_the_field(kwargs):
    with pytest.raises(InputError, match=rf"Pixelate\.{next(iter(kwargs))}"):
        Pixelate(**kwargs)
