"""Rendering paths. Each is a module ``ember.paths.<name>`` with

    add_path(fg, rc, sg, prep, view, *, normals: bool) -> (hdr, depth, normals)

that adds its passes to the frame graph and returns the handles of the HDR scene
colour (opaque and transparent), the reversed-Z depth buffer and, when
``normals`` is asked for, world-space normals (rgba16float) for the AOV. They
share the lighting/BRDF WGSL in ``ember/shaders/common`` so that they agree.
"""

from __future__ import annotations

import importlib

from ..errors import InputError
from ..view import PATHS

__all__ = ["PATHS", "path_builder"]


def path_builder(name: str):
    """The ``add_path`` function of rendering path ``name``."""
    if name not in PATHS:
        raise InputError(
            f"unknown rendering path {name!r} (choose from {', '.join(PATHS)})"
        )
    module = importlib.import_module(f"ember.paths.{name}")
    return module.add_path
