"""Chromatic aberration against its numpy twin, its geometry, in a rendered
frame, and its settings."""

from __future__ import annotations

import numpy as np
import pytest

import ember
from ember.effects.chromatic_aberration import (
    ChromaticAberration,
    chromatic_aberration_reference,
)
from ember.errors import InputError
from ember.frame import run_on_image


def _run(image, ca):
    return run_on_image(image, lambda f, h: ca.add(f, h))


def _dots(h: int, w: int, points) -> np.ndarray:
    image = np.zeros((h, w, 4), np.float32)
    image[..., 3] = 1.0
    for x, y in points:
        image[y, x, :3] = 1.0
    return image


def _centroid(channel: np.ndarray, x0: int, y0: int, r: int = 6):
    """Centroid (x, y) of ``channel`` in the window of radius ``r`` around a
    pixel."""
    win = channel[y0 - r : y0 + r + 1, x0 - r : x0 + r + 1].astype(np.float64)
    y, x = np.mgrid[y0 - r : y0 + r + 1, x0 - r : x0 + r + 1]
    return np.array([(x * win).sum(), (y * win).sum()]) / win.sum()


@pytest.mark.parametrize(
    "settings",
    [
        {"strength": 0.05},
        {"strength": -0.08, "blue_shift": 0.3, "samples": 8},
        {"strength": 0.1, "samples": 7},
    ],
)
def test_matches_the_numpy_twin(gpu, settings):
    rng = np.random.default_rng(1)
    image = rng.uniform(0.0, 1.0, (45, 80, 4)).astype(np.float32)
    ca = ChromaticAberration(**settings)
    out = _run(image, ca)
    np.testing.assert_allclose(
        out, chromatic_aberration_reference(image, ca), atol=2e-5
    )
    assert np.abs(out - image).max() > 0.3  # it did something
    np.testing.assert_array_equal(out[..., 3], image[..., 3])


def test_the_centre_and_green_are_unchanged(gpu):
    rng = np.random.default_rng(2)
    image = rng.uniform(0.0, 1.0, (45, 81, 4)).astype(np.float32)
    out = _run(image, ChromaticAberration(strength=0.1))
    np.testing.assert_array_equal(out[22, 40], image[22, 40])
    np.testing.assert_array_equal(out[..., 1], image[..., 1])
    smear = _run(image, ChromaticAberration(strength=0.1, samples=9))
    np.testing.assert_allclose(smear[22, 40], image[22, 40], atol=1e-6)


def test_red_moves_outward_and_blue_inward(gpu):
    # A 91x51 image: centre (45.5, 25.5) in pixel units. A dot 35 px right
    # of it and one up and to the left.
    h, w, s = 51, 91, 0.05
    dots = [(80, 25), (20, 10)]
    out = _run(_dots(h, w, dots), ChromaticAberration(strength=s))
    centre = np.array([0.5 * w, 0.5 * h])
    for x, y in dots:
        offset = np.array([x + 0.5, y + 0.5]) - centre
        want = offset * s / (1.0 - s)  # where red's image of the dot lands
        green = _centroid(out[..., 1], x, y)
        np.testing.assert_allclose(green, [x, y], atol=1e-6)
        red = _centroid(out[..., 0], x, y) - green
        blue = _centroid(out[..., 2], x, y) - green
        np.testing.assert_allclose(red, want, atol=0.15)
        np.testing.assert_allclose(blue, -offset * s / (1.0 + s), atol=0.15)
        assert red @ offset > 0 > blue @ offset


def test_round_on_a_wide_image_and_growing_outward(gpu):
    # Dots 20 px right of and 20 px below the centre of a 2:1 image are
    # displaced alike; one 5 px from the centre moves a quarter as far.
    h, w = 61, 121
    cx, cy = w // 2, h // 2
    dots = [(cx + 20, cy), (cx, cy + 20), (cx + 5, cy)]
    out = _run(_dots(h, w, dots), ChromaticAberration(strength=0.1, blue_shift=0))
    shift = [
        np.linalg.norm(_centroid(out[..., 0], x, y, 4) - _centroid(out[..., 1], x, y))
        for x, y in dots
    ]
    assert shift[0] > 1.5
    assert abs(shift[1] / shift[0] - 1.0) < 0.05
    assert abs(shift[2] / shift[0] - 0.25) < 0.05
    # blue_shift = 0 keeps blue on green.
    np.testing.assert_array_equal(out[..., 2], out[..., 1])


def test_a_smooth_smear_keeps_flat_colour(gpu):
    image = np.empty((36, 64, 4), np.float32)
    image[...] = (0.8, 0.3, 0.1, 1.0)
    out = _run(image, ChromaticAberration(strength=0.1, samples=16))
    np.testing.assert_allclose(out, image, atol=1e-6)


def test_runs_on_linear_light_before_bloom(gpu):
    from ember.effects.bloom import Bloom

    scene = ember.demo_scene()
    ca = ChromaticAberration(strength=0.1)
    view = ember.View(aovs=(), bloom=Bloom(), passes=[ca])
    names = [p["name"] for p in ember.Renderer(64, 36, view).render(scene).passes]
    i = names.index("chromatic_aberration")
    # After the transparent draws (and the frame's own count of non-finite
    # lit pixels, which only reads the HDR image).
    assert names[i - 1] in ("forward_transparent", "count_nonfinite_lit")
    assert names.index("forward_transparent") < i
    assert names[i + 1].startswith("bloom")
    frame = ember.Renderer(64, 36, ember.View(aovs=(), passes=[ca])).render(scene)
    names = [p["name"] for p in frame.passes]
    assert names.index("chromatic_aberration") + 1 == names.index("display_transform")
    plain = ember.Renderer(64, 36, ember.View(aovs=())).render(scene).image
    diff = frame.image[..., :3].astype(int) - plain[..., :3].astype(int)
    assert np.abs(diff).max() > 10


@pytest.mark.parametrize(
    "kwargs",
    [
        {"strength": 0.5},
        {"blue_shift": -2.0},
        {"samples": 2},
        {"samples": 4.5},
        {"strength": float("inf")},
    ],
)
def test_bad_settings_name_the_field(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(InputError, match=rf"ChromaticAberration\.{name}"):
        ChromaticAberration(**kwargs)
