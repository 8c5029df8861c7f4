"""Film grain against its numpy twin, its statistics, in a rendered frame, and
its settings."""

from __future__ import annotations

import numpy as np
import pytest

import ember
from ember.effects.film_grain import (
    FilmGrain,
    film_grain_noise,
    film_grain_reference,
)
from ember.errors import InputError
from ember.frame import run_on_image


def _grey(value: float, h: int = 90, w: int = 160) -> np.ndarray:
    image = np.full((h, w, 4), value, np.float32)
    image[..., 3] = 1.0
    return image


def _run(image, g, rc=None):
    return run_on_image(image, lambda f, h: g.add(f, h), rc=rc)


def test_matches_the_numpy_twin(gpu):
    rng = np.random.default_rng(1)
    image = rng.uniform(0.0, 1.0, (45, 80, 4)).astype(np.float32)
    g = FilmGrain(intensity=0.2, size=2.3, midtone=0.4, response=1.5)
    rc = ember.Renderer(80, 45)
    rc.frames = 7
    out = _run(image, g, rc)
    want = film_grain_reference(image, g, frame=7)
    np.testing.assert_allclose(out, want, atol=1e-5)
    assert np.abs(out - image).max() > 0.3  # it did something
    np.testing.assert_array_equal(out[..., 3], image[..., 3])


def test_white_noise_at_size_one_matches_the_twin(gpu):
    rng = np.random.default_rng(2)
    image = rng.uniform(0.0, 1.0, (36, 64, 4)).astype(np.float32)
    g = FilmGrain(intensity=0.1, size=1.0, response=0.0)
    np.testing.assert_allclose(
        _run(image, g), film_grain_reference(image, g, frame=0), atol=2e-6
    )


def test_zero_mean_with_the_intensity_as_its_std(gpu):
    g = FilmGrain(intensity=0.1, size=1.0, response=1.0)
    n = _run(_grey(0.5), g)[..., :3] - 0.5
    # 14400 independent samples of std 0.1: the mean's std is 8.3e-4.
    assert abs(n.mean()) < 4e-3
    assert abs(n.std() / 0.1 - 1.0) < 0.05
    # Monochrome: one value for the three channels.
    np.testing.assert_array_equal(n[..., 0], n[..., 2])
    # Coarser grain keeps its variance and its mean.
    n = _run(_grey(0.5), FilmGrain(intensity=0.1, size=3.0))[..., 0] - 0.5
    assert abs(n.mean()) < 1e-2
    assert abs(n.std() / 0.1 - 1.0) < 0.15


def test_grain_size_correlates_neighbours():
    def corr(size):
        n = film_grain_noise(90, 160, size, 5)
        return np.corrcoef(n[:, :-1].ravel(), n[:, 1:].ravel())[0, 1]

    assert abs(corr(1.0)) < 0.05
    assert corr(4.0) > 0.8


def test_strongest_in_the_midtones(gpu):
    g = FilmGrain(intensity=0.05, size=1.0, midtone=0.5, response=1.0)
    std = {v: (_run(_grey(v), g)[..., 0] - v).std() for v in (0.03, 0.5, 0.97)}
    assert std[0.5] > 0.045
    assert std[0.5] > 4 * std[0.03]
    assert std[0.5] > 4 * std[0.97]
    # The peak follows `midtone`.
    g = FilmGrain(intensity=0.05, size=1.0, midtone=0.2, response=1.0)
    low, mid = ((_run(_grey(v), g)[..., 0] - v).std() for v in (0.2, 0.7))
    assert low > 1.4 * mid


def test_animated_grain_changes_each_frame(gpu):
    image = _grey(0.5, 36, 64)
    rc = ember.Renderer(64, 36)
    g = FilmGrain(intensity=0.1, animated=True)
    a, b = _run(image, g, rc), _run(image, g, rc)
    assert np.abs(a - b).max() > 0.1
    # Fresh grain, not the same grain moved: the frames are uncorrelated.
    assert abs(np.corrcoef(a[..., 0].ravel(), b[..., 0].ravel())[0, 1]) < 0.05
    still = FilmGrain(intensity=0.1, animated=False)
    c, d = _run(image, still, rc), _run(image, still, rc)
    np.testing.assert_array_equal(c, d)
    assert np.abs(c - image).max() > 0.1


def test_runs_after_the_display_transform(gpu):
    scene = ember.demo_scene()
    view = ember.View(aovs=(), passes=[FilmGrain(intensity=0.2, size=1.0)])
    frame = ember.Renderer(64, 36, view).render(scene)
    names = [p["name"] for p in frame.passes]
    assert names.index("film_grain") == names.index("display_transform") + 1
    plain = ember.Renderer(64, 36, ember.View(aovs=())).render(scene).image
    diff = frame.image[..., :3].astype(int) - plain[..., :3].astype(int)
    assert np.abs(diff).max() > 10


@pytest.mark.parametrize(
    "kwargs",
    [
        {"intensity": -0.1},
        {"size": 0.5},
        {"midtone": 1.0},
        {"response": float("nan")},
        {"animated": 1},
    ],
)
def test_bad_settings_name_the_field(kwargs):
    with pytest.raises(InputError, match=rf"FilmGrain\.{next(iter(kwargs))}"):
        FilmGrain(**kwargs)
