"""Exposure: EV100 arithmetic, and automatic exposure against its numpy twin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ember.effects.exposure import (
    AutoExposure,
    Exposure,
    ExposureState,
    add_auto_exposure,
    ev100_from_camera,
    exposure_scale,
    reference_auto_ev100,
)
from ember.effects.image import run_on_image
from ember.errors import InputError
from ember.renderer import Renderer


def _hdr(seed: int, scale: float = 1.0, shape=(48, 64)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lum = 2.0 ** rng.uniform(-6, 6, shape)  # twelve stops of radiance
    tint = rng.uniform(0.5, 1.5, (*shape, 3))
    return (lum[..., None] * tint * scale).astype(np.float32)


def _run(rc, image, auto, state, dt=1 / 60, compensation=0.0):
    run_on_image(
        image,
        lambda f, h: (
            add_auto_exposure(f, h, auto, state, dt=dt, compensation=compensation),
            h,
        )[1],
        rc=rc,
    )
    return state.read(rc.ctx)


def test_sunny_sixteen():
    # f/16, 1/100 s, ISO 100 is the sunny-16 exposure: about EV 14.6.
    assert ev100_from_camera(16, 1 / 100, 100) == pytest.approx(math.log2(25600))
    assert exposure_scale(0.0) == pytest.approx(1 / 1.2)
    assert Exposure(aperture=16, shutter=1 / 100, iso=100).manual_ev100() == (
        pytest.approx(math.log2(25600))
    )
    assert Exposure(ev100=10, compensation=1).manual_ev100() == 9


@pytest.mark.parametrize("window", [(60.0, 95.0), (10.0, 90.0), (0.0, 100.0)])
def test_first_frame_jumps_to_the_histogram_target(gpu, window):
    auto = AutoExposure(low_percent=window[0], high_percent=window[1])
    image = _hdr(1)
    rc = Renderer(64, 48)
    st = _run(rc, image, auto, ExposureState(rc.ctx.device))
    want = reference_auto_ev100(image, auto)
    assert st["ev100"] == pytest.approx(want, abs=1e-4)
    assert st["scale"] == pytest.approx(exposure_scale(want), rel=1e-4)
    assert st["frames"] == 1


def test_adaptation_moves_at_its_rate(gpu):
    auto = AutoExposure(speed_up=2.0, speed_down=0.5)
    rc = Renderer(64, 48)
    state = ExposureState(rc.ctx.device)
    dark, bright = _hdr(2), _hdr(2, scale=16.0)  # four stops brighter
    ev0 = _run(rc, dark, auto, state)["ev100"]
    st = _run(rc, bright, auto, state, dt=0.25)
    target = reference_auto_ev100(bright, auto)
    assert target == pytest.approx(ev0 + 4.0, abs=0.2)
    # One step of exponential adaptation toward the brighter target.
    step = (target - ev0) * (1 - math.exp(-0.25 * 2.0))
    assert st["ev100"] == pytest.approx(ev0 + step, abs=1e-3)
    assert st["target_ev100"] == pytest.approx(target, abs=1e-4)
    # Back to dark adapts at the slower rate.
    st2 = _run(rc, dark, auto, state, dt=0.25)
    back = (ev0 - st["ev100"]) * (1 - math.exp(-0.25 * 0.5))
    assert st2["ev100"] == pytest.approx(st["ev100"] + back, abs=1e-3)


def test_nonfinite_and_black_pixels_carry_no_weight(gpu):
    auto = AutoExposure(low_percent=0.0, high_percent=100.0)
    image = _hdr(3)
    spoiled = image.copy()
    spoiled[::7, ::5] = np.nan
    spoiled[1::9, ::3] = np.inf
    rc = Renderer(64, 48)
    st = _run(rc, spoiled, auto, ExposureState(rc.ctx.device))
    assert math.isfinite(st["ev100"])
    assert st["ev100"] == pytest.approx(reference_auto_ev100(spoiled, auto), abs=1e-4)


def test_compensation_and_limits(gpu):
    rc = Renderer(64, 48)
    image = _hdr(4)
    auto = AutoExposure()
    base = _run(rc, image, auto, ExposureState(rc.ctx.device))["ev100"]
    brighter = _run(rc, image, auto, ExposureState(rc.ctx.device), compensation=1.5)[
        "ev100"
    ]
    assert brighter == pytest.approx(base - 1.5, abs=1e-4)
    capped = AutoExposure(min_ev100=-6.0, max_ev100=base - 2.0)
    assert _run(rc, image, capped, ExposureState(rc.ctx.device))[
        "ev100"
    ] == pytest.approx(base - 2.0, abs=1e-5)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({}, "exactly one"),
        ({"ev100": 1, "auto": AutoExposure()}, "exactly one"),
        ({"aperture": 2.8}, "go together"),
        ({"ev100": 99}, "ev100"),
        ({"ev100": float("nan")}, "ev100"),
        ({"ev100": 0, "compensation": 50}, "compensation"),
    ],
)
def test_exposure_validation_names_the_field(kwargs, field):
    with pytest.raises(InputError, match=field):
        Exposure(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"low_percent": 90, "high_percent": 10}, "high_percent"),
        ({"min_log2": 5, "max_log2": 1}, "max_log2"),
        ({"speed_up": 0}, "speed_up"),
    ],
)
def test_auto_validation_names_the_field(kwargs, field):
    with pytest.raises(InputError, match=field):
        AutoExposure(**kwargs)
