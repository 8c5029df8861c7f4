"""Post-processing effects, one folder each.

The chain's own stages (exposure, bloom, grading, tone mapping) are wired into
:data:`ember.frame.POST_STAGES`; the effects below are users'-pass effects
(:class:`ember.frame.Effect`), built only on the public pass API, that a
``View(passes=[...])`` or a TOML ``[[pass]] effect = "<name>"`` table adds.
Registering one is one line here: its name and ``module:Class``.
"""

from __future__ import annotations

import importlib

from ..errors import InputError

__all__ = ["EFFECTS", "effect_class"]

#: Effects by the name TOML's ``[[pass]] effect = "..."`` uses.
EFFECTS: dict[str, str] = {
    "vignette": "ember.effects.vignette:Vignette",
    "film_grain": "ember.effects.film_grain:FilmGrain",
    "chromatic_aberration": "ember.effects.chromatic_aberration:ChromaticAberration",
    "cas": "ember.effects.cas:ContrastAdaptiveSharpening",
    "outline": "ember.effects.outline:Outline",
    "pixelate": "ember.effects.pixelate:Pixelate",
    "depth_of_field": "ember.effects.depth_of_field:DepthOfField",
}


def effect_class(name: str):
    """The :class:`~ember.frame.Effect` class registered as ``name``."""
    target = EFFECTS.get(name)
    if target is None:
        known = ", ".join(sorted(EFFECTS)) or "none"
        raise InputError(f"unknown effect {name!r} (registered: {known})")
    module, _, cls = target.partition(":")
    return getattr(importlib.import_module(module), cls)
