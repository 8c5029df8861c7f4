"""Rendering paths. Each is a module ``ember.paths.<name>`` whose ``PATH`` is a
:class:`RenderPath`: two stage functions of the frame context,

``add_geometry(f)``
    finds the visible opaque surfaces: writes ``f.resources.depth`` and offers
    ``normals`` (and its own ``gbuffer`` or ``visibility`` IDs);
``add_lighting(f)``
    shades them into ``f.resources.hdr`` through the one surface-shading
    function of ``shaders/common/surface.wgsl``, building
    ``f.resources.light_grid`` where the path culls lights.

Everything else (shadows, motion vectors, screen-space effects, the sky, the
transparent surfaces, the post chain) is the frame builder's, the same for
every path (:mod:`ember.frame.builder`).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from ..errors import InputError
from ..view import PATHS

__all__ = ["PATHS", "RenderPath", "render_path"]


@dataclass(frozen=True)
class RenderPath:
    """A rendering path as two frame stages.

    Attributes
    ----------
    name
        The name ``View.path`` selects.
    add_geometry, add_lighting
        Stage functions of the :class:`~ember.frame.FrameContext`.
    """

    name: str
    add_geometry: Callable
    add_lighting: Callable


_LOADED: dict[str, RenderPath] = {}


def render_path(name: str) -> RenderPath:
    """The :class:`RenderPath` of rendering path ``name``."""
    path = _LOADED.get(name)
    if path is None:
        if name not in PATHS:
            raise InputError(
                f"unknown rendering path {name!r} (choose from {', '.join(PATHS)})"
            )
        path = _LOADED[name] = importlib.import_module(f"ember.paths.{name}").PATH
    return path
