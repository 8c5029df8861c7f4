"""SMAA: the area texture against the integral it holds, edges it smooths in
every orientation, flat areas and shapes' corners it leaves alone, and T2x's
two jittered frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ember.aa import Smaa
from ember.aa.smaa import (
    AREA_OFFSETS,
    T2X_JITTER,
    add_smaa,
    area_texture,
    orthogonal_area,
)
from ember.effects.image import run_on_image
from ember.errors import InputError
from ember.renderer import Renderer
from ember.view import View


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: Smaa(quality="max"), r"Smaa\.quality"),
        (lambda: Smaa(threshold=0.0), r"Smaa\.threshold"),
        (lambda: Smaa(contrast_adaptation=0.5), r"Smaa\.contrast_adaptation"),
        (lambda: Smaa(corner_rounding=float("inf")), r"Smaa\.corner_rounding"),
        (lambda: Smaa(temporal=1), r"Smaa\.temporal"),
        (lambda: Smaa(motion_falloff=0.0), r"Smaa\.motion_falloff"),
    ],
)
def test_bad_settings_are_named(make, needle):
    with pytest.raises(InputError, match=needle):
        make()


# -- the area texture ---------------------------------------------------------------


def _numeric_area(near, far, e_near, e_far, offset=0.0, n=20000):
    """The areas of :func:`orthogonal_area` by sampling the reconstructed
    line densely over the pixel."""
    d = near + far + 1.0
    side = {0: 0.0, 1: 0.5, 2: -0.5}
    ya, yb = side[e_near], side[e_far]
    x = near + (np.arange(n) + 0.5) / n
    if ya * yb < 0:
        y = (ya + offset) + (yb - ya) * x / d
    else:
        y = np.zeros(n)
        if ya:
            left = x < d / 2
            y[left] += ((ya + offset) * (1 - x / (d / 2)))[left]
        if yb:
            right = x >= d / 2
            y[right] += ((yb + offset) * ((x - d / 2) / (d / 2)))[right]
    return float(np.maximum(y, 0).mean()), float(np.maximum(-y, 0).mean())


@pytest.mark.parametrize(
    "case",
    [
        (0, 0, 1, 2, 0.0),  # a one-pixel Z step
        (3, 5, 1, 2, 0.0),  # inside a long Z
        (0, 4, 2, 1, 0.0),
        (1, 6, 1, 0, 0.0),  # an L: its line runs to the middle
        (6, 1, 1, 0, 0.0),  # beyond the middle: nothing
        (2, 2, 2, 2, 0.0),  # a U
        (0, 0, 0, 0, 0.0),  # no crossing: no blend
        (2, 3, 1, 2, 0.25),  # T2x's offsets
        (1, 4, 2, 0, -0.25),
    ],
)
def test_the_area_is_the_integral_of_the_reconstructed_line(case):
    got = orthogonal_area(*case)
    want = _numeric_area(*case)
    assert got == pytest.approx(want, abs=2e-4)


def test_the_area_texture_holds_each_pattern_and_offset():
    d = 8
    tex = area_texture(d)
    assert tex.shape == (len(AREA_OFFSETS) * 3 * d, 3 * d, 2)
    for k, off in enumerate(AREA_OFFSETS):
        for near, far, en, ef in ((0, 0, 1, 2), (3, 2, 2, 1), (1, 5, 1, 0)):
            want = orthogonal_area(near, far, en, ef, off)
            assert tuple(tex[3 * d * k + en * d + near, ef * d + far]) == (
                pytest.approx(want, abs=1e-6)
            )
    # a Z step of one pixel: an eighth of each pixel changes side
    assert orthogonal_area(0, 0, 1, 2) == pytest.approx((0.125, 0.125))
    # no crossing at either end: never blended, at any offset
    for k in range(len(AREA_OFFSETS)):
        assert (tex[3 * d * k : 3 * d * k + d, :d] == 0).all()


# -- on images ----------------------------------------------------------------------


def _linear(display: np.ndarray) -> np.ndarray:
    o = display / 255.0
    return np.where(o <= 0.04045, o / 12.92, ((o + 0.055) / 1.055) ** 2.4)


def _encode(lin: np.ndarray) -> np.ndarray:
    lin = np.clip(lin, 0, 1)
    e = np.where(lin <= 0.0031308, lin * 12.92, 1.055 * lin ** (1 / 2.4) - 0.055)
    img = np.full((*lin.shape, 4), 255, np.uint8)
    img[..., :3] = (e * 255 + 0.5).astype(np.uint8)[..., None]
    return img


def _half_plane(n: int, angle: float, size: int = 64) -> np.ndarray:
    """Coverage of a half-plane through the centre whose edge is at
    ``angle``, ``n`` x ``n`` samples a pixel (1: aliased)."""
    s = (np.arange(n) + 0.5) / n
    ys = (np.arange(size)[:, None] + s[None, :]).reshape(size, 1, n, 1) - size / 2
    xs = (np.arange(size)[:, None] + s[None, :]).reshape(1, size, 1, n) - size / 2
    return ((-math.sin(angle) * xs + math.cos(angle) * ys) > 0).mean(axis=(2, 3))


def _smaa(img, settings=None):
    return run_on_image(
        img, lambda f, h: add_smaa(f, settings or Smaa(), h), input_format="rgba8unorm"
    )


@pytest.mark.parametrize(
    ("angle", "ratio"),
    # measured: 0.089, 0.32, 0.58, 0.28, 0.089 and 0.35 of the aliased error
    [(0.1, 0.12), (0.35, 0.4), (0.7, 0.68), (1.2, 0.35), (-0.1, 0.12), (3.0, 0.42)],
)
def test_smaa_smooths_an_aliased_edge_in_every_orientation(gpu, angle, ratio):
    ref, alias = _half_plane(16, angle), _half_plane(1, angle)
    out = _linear(_smaa(_encode(alias))[..., 0])
    before = np.abs(alias - ref).mean()
    assert np.abs(out - ref).mean() < ratio * before


def test_smaa_leaves_flat_and_low_contrast_areas_alone(gpu):
    rng = np.random.default_rng(3)
    img = np.full((32, 48, 4), 255, np.uint8)
    img[..., :3] = 120 + rng.integers(0, 8, (32, 48, 1))  # below the threshold
    assert np.array_equal(_smaa(img), img)


def test_smaa_keeps_the_corners_of_shapes(gpu):
    """An axis-aligned square has no steps to smooth, but each side ends at a
    crossing edge, an L pattern: where the crossing goes on (a corner, not a
    step) only the corner rounding's share of its blend is kept."""
    lin = np.zeros((48, 48))
    lin[12:36, 12:36] = 1.0
    img = _encode(lin)

    def change(rounding):
        out = _linear(_smaa(img, Smaa(corner_rounding=rounding))[..., 0])
        return np.abs(out - lin)

    assert change(0.0).max() == 0.0
    # measured: summed change 5.50 at the default 0.25, 22.0 at 1
    kept, full = change(0.25), change(1.0)
    assert kept.sum() == pytest.approx(0.25 * full.sum(), rel=0.05)
    assert kept.max() < 0.13


# -- T2x ----------------------------------------------------------------------------


def test_t2x_alternates_two_jitters_and_averages_them(gpu):
    from ember.aa import Ssaa

    from .test_msaa import _edge_scene

    s, cam = _edge_scene(1.0)

    def render(aa, frames=1):
        r = Renderer(96, 96, View(aa=aa, aovs=("motion",), shadows=None))
        for _ in range(frames):
            fr = r.render(s, camera=cam)
        return r, fr, np.asarray(fr.image)[..., :3].astype(float)

    _, _, ref = render(Ssaa(factor=4))
    _, _, none = render(None)
    _, _, first = render(Smaa(temporal=True), 1)
    r, fr, t2x = render(Smaa(temporal=True), 4)
    assert r._prev_jitter != (0.0, 0.0)
    assert T2X_JITTER[0] == tuple(-v for v in T2X_JITTER[1])
    # a still camera: motion vectors leave the jitter out
    assert np.abs(fr.motion).max() < 1e-5
    # measured on the panel's edges: mean error 0.263 levels (1x: 0.192,
    # none 0.485)
    assert np.abs(t2x - ref).mean() < 0.65 * np.abs(none - ref).mean()
    # a first frame has one jittered image only (measured: 0.338)
    assert np.abs(first - ref).mean() > 1.15 * np.abs(t2x - ref).mean()
    # and so has the first after a reset (at the same jitter: frame 4)
    r.reset_history()
    again = np.asarray(r.render(s, camera=cam).image)[..., :3].astype(float)
    assert np.array_equal(first, again)
