"""An :class:`~ember.environment.Environment`'s maps for a renderer: a file's
(prefiltered once, then from the disk cache) or the procedural sky's (rendered
and prefiltered on the GPU again whenever the sun moves)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["ViewEnvironment", "build_maps", "maps_key", "scene_sun"]

#: The sky's texture: 512 x 256 texels (0.7 degrees each) before prefiltering.
SKY_SIZE = (512, 256)

#: Toward the sun, and its illuminance, where a scene has no sun: the renderer's
#: default sun (ember.paths.scene_gpu), 3 lux.
DEFAULT_SUN = (np.array([0.45, 0.75, 0.5]) / math.sqrt(0.45**2 + 0.75**2 + 0.5**2), 3.0)

#: The sky is scaled by the sun's illuminance in the scene over the sky
#: model's direct sun; below this elevation (degrees) the model's sun fades
#: out, so the scale is taken there instead.
MIN_SCALE_ELEVATION = 5.0


#: Angular radius of the sun's disc drawn in the sky's background, degrees.
SUN_DISC_RADIUS_DEG = 0.2655


@dataclass
class ViewEnvironment:
    """Prefiltered maps and the factor that brings them into the scene's
    units (1 for a file; the sky's scale for the procedural sky), and for the
    sky the sun's disc its background draws: the unit vector toward it and
    its radiance (the sun light's illuminance over the disc's solid angle),
    zero where there is no sun light."""

    maps: object
    scale: float
    sun_dir: tuple = (0.0, 1.0, 0.0)
    sun_radiance: tuple = (0.0, 0.0, 0.0)


def scene_sun(sg) -> tuple:
    """``(toward the sun, illuminance, (r, g, b) illuminance or None)`` of a
    scene on the GPU: its sun (the shadowed directional light, else the first
    directional light; the illuminance is the luminance of colour times
    intensity), else :data:`DEFAULT_SUN` with no light (None)."""
    sun = None
    if sg is not None:
        sun = sg.sun
        if sun is None:
            sun = next((lw for lw in sg.lights if lw[0].kind == "directional"), None)
    if sun is None:
        return (*DEFAULT_SUN, None)
    light, world = sun
    d = np.asarray(world[:3, 2], np.float64)
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    rgb = np.asarray(light.color, np.float64) * float(light.intensity)
    lux = float(rgb @ (0.2126, 0.7152, 0.0722))
    return d, lux, tuple(float(v) for v in rgb)


def maps_key(env, sun=None) -> tuple:
    """What ``env``'s maps depend on: its file (path, size and modification
    time, so an edited file is read again) and the cube size; for the sky,
    its settings and the sun. Intensity, rotation and background are applied
    when sampling."""
    if env.source is None:
        d, lux, rgb = sun if sun is not None else (*DEFAULT_SUN, None)
        return ("sky", env.turbidity, env.ground_albedo, env.size, tuple(d), lux, rgb)
    p = Path(env.source).expanduser()
    try:
        st = p.stat()
        stamp = (st.st_size, st.st_mtime_ns)
    except OSError:
        stamp = None
    return (str(p), stamp, env.size)


def _sky_scale(sun_dir: np.ndarray, lux: float, turbidity: float) -> float:
    """Scene units per cd/m^2: the scene sun's illuminance over the sky
    model's direct sun (the same at ``MIN_SCALE_ELEVATION`` for a lower sun).
    A scene lit in lux gets a factor near 1."""
    from ..reference.sky import sun_illuminance

    d = np.asarray(sun_dir, np.float64)
    lo = math.sin(math.radians(MIN_SCALE_ELEVATION))
    if d[1] < lo:
        horiz = math.hypot(d[0], d[2])
        h = (d[0], d[2]) if horiz > 1e-9 else (1.0, 0.0)
        c = math.cos(math.radians(MIN_SCALE_ELEVATION)) / max(horiz, 1e-9)
        d = np.array([h[0] * c if horiz > 1e-9 else c, lo, h[1] * c])
        d = d / np.linalg.norm(d)
    e = np.asarray(sun_illuminance(d, turbidity), np.float64)
    y = float(e @ (0.2126, 0.7152, 0.0722))
    return lux / y


def build_maps(ctx, env, sun=None, reuse=None) -> ViewEnvironment:
    """Load or render ``env``'s map and prefilter it; the sky is filtered into
    ``reuse`` (the sky's previous :class:`ViewEnvironment`) when its size
    matches, so a moving sun allocates nothing."""
    from . import load_equirect, prefilter_environment

    if env.source is not None:
        arr = load_equirect(env.source)
        return ViewEnvironment(prefilter_environment(ctx, arr, size=env.size), 1.0)
    from ..sky import Sky, render_sky

    d, lux, rgb = sun if sun is not None else (*DEFAULT_SUN, None)
    scale = _sky_scale(d, lux, env.turbidity)
    sky = Sky(turbidity=env.turbidity, ground_albedo=env.ground_albedo, sun_disc=False)
    tex = render_sky(ctx, sky, d, *SKY_SIZE, scale=scale)
    # The texture is already in the scene's units: no further scale.
    into = None
    if reuse is not None and reuse.maps.size == env.size:
        into = reuse.maps
    maps = prefilter_environment(ctx, tex, size=env.size, maps=into)
    # The disc is left out of the map (the sun light already lights the
    # scene); the background draws it: its illuminance over its solid angle.
    solid = 2.0 * math.pi * (1.0 - math.cos(math.radians(SUN_DISC_RADIUS_DEG)))
    radiance = (0.0, 0.0, 0.0) if rgb is None else tuple(v / solid for v in rgb)
    return ViewEnvironment(maps, 1.0, tuple(float(v) for v in d), radiance)
