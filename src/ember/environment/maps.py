"""An :class:`~ember.environment.Environment`'s maps for a renderer."""

from __future__ import annotations

import logging
from pathlib import Path

from ..errors import InputError

log = logging.getLogger("ember")

__all__ = ["build_maps", "maps_key"]


def maps_key(env) -> tuple:
    """What the prefiltered maps of ``env`` depend on: its file (path, size on
    disk and modification time, so an edited file is read again) and the cube
    size. Intensity, rotation and background are applied when sampling."""
    if env.source is None:
        return ("sky", env.size)
    p = Path(env.source).expanduser()
    try:
        st = p.stat()
        stamp = (st.st_size, st.st_mtime_ns)
    except OSError:
        stamp = None
    return (str(p), stamp, env.size)


def build_maps(ctx, env):
    """Load and prefilter ``env``'s map (the prefiltered result comes from
    the disk cache when it holds this file's content at this size)."""
    from . import load_equirect, prefilter_environment

    if env.source is None:
        raise InputError(
            "Environment.source: give an equirectangular .hdr or .exr file "
            "(the procedural sky is not an environment source yet)"
        )
    arr = load_equirect(env.source)
    return prefilter_environment(ctx, arr, size=env.size)
