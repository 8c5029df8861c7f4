"""Vignette against its numpy twin, in a rendered frame, and its settings."""

from __future__ import annotations

import numpy as np
import pytest

import ember
from ember.effects.vignette import Vignette, vignette_reference
from ember.errors import InputError
from ember.frame import run_on_image


def test_matches_the_numpy_twin(gpu):
    rng = np.random.default_rng(1)
    image = rng.uniform(0.0, 1.0, (45, 80, 4)).astype(np.float32)
    v = Vignette(strength=0.8, radius=0.2, softness=0.7, color=(0.2, 0.1, 0.0))
    out = run_on_image(image, lambda f, h: v.add(f, h))
    want = vignette_reference(image, v)
    np.testing.assert_allclose(out, want, atol=2e-6)
    # The centre keeps itself, the corners lose most.
    assert abs(out[22, 40, 0] - image[22, 40, 0]) < 1e-6
    assert np.abs(out[0, 0, :3] - image[0, 0, :3]).max() > 0.3


def test_runs_after_the_display_transform(gpu):
    scene = ember.demo_scene()
    view = ember.View(
        aovs=(), passes=[Vignette(strength=1.0, radius=0.0, softness=1.0)]
    )
    frame = ember.Renderer(64, 36, view).render(scene)
    names = [p["name"] for p in frame.passes]
    assert names.index("vignette") == names.index("display_transform") + 1
    plain = ember.Renderer(64, 36, ember.View(aovs=())).render(scene).image
    assert (frame.image[0, 0, :3] < plain[0, 0, :3]).all()


@pytest.mark.parametrize(
    "kwargs",
    [{"strength": 1.5}, {"softness": 0.0}, {"color": (1, 2)}, {"radius": float("nan")}],
)
def test_bad_settings_name_the_field(kwargs):
    with pytest.raises(InputError, match=rf"Vignette\.{next(iter(kwargs))}"):
        Vignette(**kwargs)
