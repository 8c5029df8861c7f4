"""The ink look: only the example passes and a LUT, and its golden image."""

from __future__ import annotations

from pathlib import Path

import numpy as np

import ember
from ember.effects import EFFECTS, effect_class
from ember.effects.grading import Lut3D
from ember.effects.ink import ink


def test_made_only_of_registered_passes_and_a_lut():
    view = ink()
    assert isinstance(view.lut, Lut3D) and view.grading.space == "display"
    classes = {effect_class(n) for n in EFFECTS}
    assert view.passes and all(type(p) in classes for p in view.passes)
    assert [p.placement() for p in view.passes] == [("after", "display_grading")] * len(
        view.passes
    )


def test_the_look_golden(assert_golden):
    frame = ember.Renderer(320, 180, ink(ember.View(aovs=()))).render(
        ember.demo_scene()
    )
    names = [p["name"] for p in frame.passes]
    order = ["display_transform", "display_grading", "ink_washes", "ink_lines"]
    assert [names.index(n) for n in order] == sorted(names.index(n) for n in order)
    img = frame.image[..., :3].astype(np.float64)
    # Nearly monochrome: the grade took most of the colour out.
    assert (img.max(axis=-1) - img.min(axis=-1)).mean() < 25
    assert_golden("ink_demo_320x180", frame.image, folder=Path(__file__).parent)
