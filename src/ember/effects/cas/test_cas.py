"""CAS against its numpy twin and hand-worked values, its shape on edges, its
range, its place in a rendered frame, and its settings."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ember
from ember.effects.cas import ContrastAdaptiveSharpening, cas_reference
from ember.errors import InputError
from ember.frame import run_on_image


def _sharpen(image, **kwargs):
    cas = ContrastAdaptiveSharpening(**kwargs)
    return run_on_image(image, lambda f, h: cas.add(f, h)), cas


def _edge(lo: float, hi: float, blur: float, width: int = 64) -> np.ndarray:
    """An (8, width) grey step from ``lo`` to ``hi`` across the middle, a
    logistic ramp of scale ``blur`` pixels (0: a hard step); alpha 1."""
    x = np.arange(width) + 0.5 - width / 2
    t = 1.0 / (1.0 + np.exp(-x / blur)) if blur > 0 else (x > 0).astype(float)
    img = np.ones((8, width, 4), np.float32)
    img[..., :3] = (lo + (hi - lo) * t)[None, :, None]
    return img


@pytest.mark.parametrize("decode_srgb", [False, True])
def test_matches_the_numpy_twin(gpu, decode_srgb):
    rng = np.random.default_rng(7)
    image = rng.uniform(0.0, 1.0, (45, 80, 4)).astype(np.float32)
    # Measured: 1.5e-7 on linear values, 4.5e-6 through the sRGB pow()s.
    atol = 4e-7 if not decode_srgb else 1e-5
    for sharpness in (0.0, 0.3, 1.0):
        out, cas = _sharpen(image, sharpness=sharpness, decode_srgb=decode_srgb)
        want = cas_reference(image, cas)
        np.testing.assert_allclose(out, want, rtol=0, atol=atol)
        assert np.abs(out[..., :3] - image[..., :3]).max() > 0.2  # it did sharpen
        np.testing.assert_array_equal(out[..., 3], image[..., 3])  # alpha kept


def test_hand_worked_neighbourhood(gpu):
    # Centre 0.5 in a field of 0.25: mn = 0.25 + 0.25, mx = 0.5 + 0.5, so
    # amp = sqrt(min(0.5, 2 - 1) / 1) = sqrt(0.5); w = amp * -1/lerp(8, 5, s);
    # out = (0.5 + 4 w 0.25) / (1 + 4 w). Worked here without the twin.
    image = np.full((5, 5, 4), 0.25, np.float32)
    image[2, 2, :3] = 0.5
    centre = {}
    for sharpness, peak in ((0.0, -1 / 8), (0.5, -1 / 6.5), (1.0, -1 / 5)):
        w = math.sqrt(0.5) * peak
        want = (0.5 + w) / (1 + 4 * w)
        out, _ = _sharpen(image, sharpness=sharpness, decode_srgb=False)
        assert out[2, 2, :3] == pytest.approx([want] * 3, abs=3e-7)
        centre[sharpness] = float(out[2, 2, 1])
    # sharpness = 0 still sharpens, as in the reference: 0.5 -> 0.637 (0.826 at 1).
    assert centre[0.0] > 0.63 and centre[1.0] > 0.82


@pytest.mark.parametrize("decode_srgb", [False, True])
def test_flat_image_is_unchanged(gpu, decode_srgb):
    for v in (0.0, 0.02, 0.5, 1.0):
        image = np.full((9, 16, 4), v, np.float32)
        image[..., 0] = 0.5 * v  # a colour, not only greys
        out, _ = _sharpen(image, sharpness=1.0, decode_srgb=decode_srgb)
        np.testing.assert_allclose(out, image, rtol=0, atol=1e-7)  # measured 6e-8


@pytest.mark.parametrize("decode_srgb", [False, True])
def test_blurred_edge_gets_steeper_with_sharpness(gpu, decode_srgb):
    image = _edge(0.2, 0.8, blur=1.5)
    slope_in = np.abs(np.diff(image[4, :, 1])).max()
    slopes = []
    for sharpness in (0.0, 0.5, 1.0):
        out, _ = _sharpen(image, sharpness=sharpness, decode_srgb=decode_srgb)
        row = out[4, :, 1]
        slopes.append(np.abs(np.diff(row)).max() / slope_in)
        # A soft edge gets no halo: the plateaus keep their level.
        assert 0.2 - 1e-6 < row.min() and row.max() < 0.8 + 1e-6
    # Measured 1.032, 1.047, 1.085 (linear) and 1.028, 1.038, 1.061 (sRGB).
    assert slopes[0] > 1.02  # even sharpness 0 sharpens
    assert slopes[0] < slopes[1] < slopes[2]
    assert slopes[2] > 1.05


def test_sharpening_adapts_to_contrast(gpu):
    # A hard step's overshoot, relative to the step, is |w| / (1 - 4|w|): the
    # lobe is strong on a low-contrast step (0.45 | 0.55, amp 0.90) and backs
    # off on one spanning most of the range (0.05 | 0.95, amp 0.23).
    def overshoot(lo, hi):
        out, _ = _sharpen(_edge(lo, hi, blur=0), sharpness=1.0, decode_srgb=False)
        return (out[4, :, 1].max() - hi) / (hi - lo)

    low, high = overshoot(0.45, 0.55), overshoot(0.05, 0.95)
    assert low == pytest.approx(0.6546, abs=1e-3)
    assert high == pytest.approx(0.0556, abs=1e-3)


@pytest.mark.parametrize("decode_srgb", [False, True])
def test_output_stays_in_range(gpu, decode_srgb):
    rng = np.random.default_rng(3)
    images = {
        "uniform": rng.uniform(0.0, 1.0, (45, 80, 4)),
        "binary": rng.integers(0, 2, (45, 80, 4)).astype(float),
        "dark": rng.uniform(0.0, 1.0, (45, 80, 4)) ** 8,
    }
    for name, image in images.items():
        out, _ = _sharpen(
            image.astype(np.float32), sharpness=1.0, decode_srgb=decode_srgb
        )
        assert out.min() >= 0.0 and out.max() <= 1.0, name


def test_runs_after_the_display_transform(gpu):
    scene = ember.demo_scene()
    view = ember.View(aovs=(), passes=[ContrastAdaptiveSharpening(sharpness=1.0)])
    frame = ember.Renderer(64, 36, view, strict=True).render(scene)
    names = [p["name"] for p in frame.passes]
    assert names.index("cas") == names.index("display_transform") + 1
    plain = ember.Renderer(64, 36, ember.View(aovs=())).render(scene).image
    diff = np.abs(frame.image.astype(int) - plain.astype(int))
    assert diff.max() > 10  # sharpened somewhere


@pytest.mark.parametrize(
    "kwargs",
    [
        {"sharpness": 1.5},
        {"sharpness": -0.1},
        {"sharpness": float("nan")},
        {"sharpness": "high"},
        {"decode_srgb": 1},
    ],
)
def test_bad_settings_name_the_field(kwargs):
    field = next(iter(kwargs))
    with pytest.raises(InputError, match=rf"ContrastAdaptiveSharpening\.{field}"):
        ContrastAdaptiveSharpening(**kwargs)
