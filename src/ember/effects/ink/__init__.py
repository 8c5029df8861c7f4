"""Ink: a stylised look made only from ember's example passes and one LUT.

The display image is graded toward a warm, nearly monochrome paper tone (a LUT
baked from a :class:`~ember.effects.grading.Grade`, applied after the display
transform), posterized into a few tones like layered washes
(:class:`~ember.effects.pixelate.Pixelate` with one-pixel cells), inked with
dark outlines where depth and normals break
(:class:`~ember.effects.outline.Outline`), given a fixed paper grain
(:class:`~ember.effects.film_grain.FilmGrain`) and a soft vignette.
"""

from __future__ import annotations

import dataclasses
import functools

from ember.effects.film_grain import FilmGrain
from ember.effects.grading import Grade, Grading, Lut3D, bake
from ember.effects.outline import Outline
from ember.effects.pixelate import Pixelate
from ember.effects.vignette import Vignette
from ember.view import View

__all__ = ["INK_GRADE", "ink", "ink_lut"]

#: The paper-and-ink grade: most colour gone, warm highlights, cool shadows.
INK_GRADE = Grade(
    saturation=0.18,
    contrast=1.35,
    pivot=0.5,
    highlights_hue=42.0,
    highlights_strength=0.45,
    shadows_hue=215.0,
    shadows_strength=0.25,
    lift=(0.035, 0.03, 0.02),
    gain=(1.0, 0.97, 0.88),
)


@functools.lru_cache(maxsize=1)
def ink_lut() -> Lut3D:
    """:data:`INK_GRADE` baked into a 33-point display-space LUT (made once)."""
    return bake(INK_GRADE, size=33, space="display")


def ink(view: View | None = None, *, lines: int = 1) -> View:
    """``view`` (default :class:`~ember.View`) with the ink look.

    Parameters
    ----------
    view
        The view to restyle; its own passes run before the look's.
    lines
        Outline thickness in pixels, 1-4.
    """
    base = view or View()
    at = "display_grading"
    passes = (
        Pixelate(block=1, levels=6, srgb=True).at(after=at, name="ink_washes"),
        Outline(
            color=(0.07, 0.055, 0.04),
            thickness=lines,
            depth_threshold=0.08,
            normal_threshold=0.35,
        ).at(after=at, name="ink_lines"),
        FilmGrain(intensity=0.02, size=1.5, animated=False).at(
            after=at, name="ink_paper"
        ),
        Vignette(strength=0.35, radius=0.55, softness=0.7, color=(0.25, 0.2, 0.15)).at(
            after=at, name="ink_vignette"
        ),
    )
    return dataclasses.replace(
        base,
        lut=ink_lut(),
        grading=Grading(space="display"),
        passes=(*base.passes, *passes),
    )
