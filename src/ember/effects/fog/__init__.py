"""Fog: one setting per kind (``View(fog=HeightFog(...))``, ``--fog height``).

``depth``
    By view distance alone: linear between ``start`` and ``end``, exponential
    or exponential-squared in ``density`` (the lecture's first kind).
``height``
    Exponential height fog: density ``D(h) = density * exp(-falloff *
    max(h - height, 0))``, constant below ``height`` and thinning above it,
    integrated along each view ray in closed form; an optional second layer.
``volumetric``
    Froxel volumetric fog (:class:`VolumetricFog`): a height fog and local
    :class:`FogVolume` s sampled in a view-aligned grid, lit by the shadowed
    sun, the point and spot lights and the sky, blended over frames and
    integrated front to back (:mod:`ember.effects.fog.volumetric`); its
    ground truth is :mod:`ember.reference.volumetric`.

Every kind applies in the frame's before-transparent stage to opaque
surfaces and the sky (one full-screen pass over the depth), and in the
transparent pass's shading to each transparent surface. Depth and height fog
blend each pixel toward the fog's colour by the in-scattered amount ``1 -
exp(-optical depth)`` (``final = lerp(color, fog_color, amount)``). Their
colour is a radiance in the scene's units (those of ``Scene.sky_color`` and
the lights), or ``"sky"``: the sky's radiance in the view direction (at the
horizon for rays below it), plus an optional lobe of the sun's light toward
it.

Coordinates are the scene's: +Y up (glTF's convention), metres.

:func:`depth_fog_amount` and :func:`height_fog_amount` are the CPU twins of
the shader's closed forms (numpy, vectorised over rays); the shader is tested
against them, and they against a numeric integral
(:func:`ember.reference.fog.numeric_height_fog_amount`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ...errors import InputError
from ...settings import check_choice, check_number

__all__ = [
    "DEPTH_MODES",
    "METHODS",
    "AnalyticFog",
    "DepthFog",
    "Fog",
    "FogVolume",
    "HeightFog",
    "VolumetricFog",
    "depth_fog_amount",
    "fog_from_name",
    "height_fog_amount",
    "height_fog_optical_depth",
    "henyey_greenstein",
    "sun_lobe",
]

#: Depth fog's curves of the view distance.
DEPTH_MODES = ("linear", "exp", "exp2")

#: Where the series of ``(1 - exp(-x)) / x`` replaces the closed form: below
#: it the closed form's cancellation loses digits in float32 (the shader's),
#: and the series to x^4 is exact to 1e-13.
SERIES_BELOW = 1e-2

#: The largest distance, density range and height, in metres.
MAX_DISTANCE = 1e7

#: The largest fog colour, in the scene's radiance units.
MAX_RADIANCE = 1e9


@dataclass(frozen=True, kw_only=True)
class Fog:
    """What every kind of fog is: its kind's name (``method``)."""

    method: ClassVar[str] = ""


@dataclass(frozen=True, kw_only=True)
class AnalyticFog(Fog):
    """What the closed-form kinds (depth and height fog) share.

    Attributes
    ----------
    color
        The fog's in-scattered radiance, rgb in the scene's units (those of
        ``Scene.sky_color``), or ``"sky"``: the sky's radiance in each view
        direction (for rays below the horizon, the horizon's), so the fog
        takes the colour of the sky it scatters. Default ``"sky"``.
    start
        Distance from the camera before which there is no fog, metres, >= 0.
        Default 0.
    cutoff
        Surfaces farther than this many metres get no fog (for backgrounds
        that carry their own haze), or None (default) for no cutoff.
    max_opacity
        The most fog a pixel gets, 0-1 (1 - this fraction of the scene always
        shows through). Default 1.
    sky_distance
        The distance, metres, along which the sky's pixels (where no surface
        was drawn) are fogged, 1-1e7. Default 5000.
    sun_scattering
        How much of the sun's illuminance the fog scatters toward the camera
        in a lobe around the sun's direction, 0-1: the lobe's radiance is
        ``sun_scattering * E_sun * (n + 1) / (2 pi) * max(cos, 0)^n`` with the
        angle between the view ray and the sun (a normalised phase function,
        unshadowed), added to ``color``. Default 0 (off).
    sun_exponent
        The lobe's exponent ``n``, 1-1024: larger is tighter around the sun.
        Default 8.
    """

    color: tuple[float, float, float] | str = "sky"
    start: float = 0.0
    cutoff: float | None = None
    max_opacity: float = 1.0
    sky_distance: float = 5000.0
    sun_scattering: float = 0.0
    sun_exponent: float = 8.0

    def __post_init__(self) -> None:
        name = type(self).__name__
        c = self.color
        if isinstance(c, str):
            if c != "sky":
                raise InputError(
                    f'{name}.color must be 3 numbers (rgb radiance) or "sky", got {c!r}'
                )
        else:
            # float32 in the shader: radiance beyond 1e9 would become inf
            c = _vector(name, "color", c, 0.0, MAX_RADIANCE)
            object.__setattr__(self, "color", c)
        check_number(name, "start", self.start, 0.0, MAX_DISTANCE)
        if self.cutoff is not None:
            check_number(name, "cutoff", self.cutoff, 0.0, MAX_DISTANCE, lo_open=True)
            if self.cutoff <= self.start:
                raise InputError(
                    f"{name}.cutoff ({self.cutoff}) must be beyond {name}.start "
                    f"({self.start}), or None for no cutoff"
                )
        check_number(name, "max_opacity", self.max_opacity, 0.0, 1.0)
        check_number(name, "sky_distance", self.sky_distance, 1.0, MAX_DISTANCE)
        check_number(name, "sun_scattering", self.sun_scattering, 0.0, 1.0)
        check_number(name, "sun_exponent", self.sun_exponent, 1.0, 1024.0)

    def _finish(self, amount: np.ndarray, distances: np.ndarray) -> np.ndarray:
        """The shared limits: the cutoff, then the most opacity."""
        if self.cutoff is not None:
            amount = np.where(distances > self.cutoff, 0.0, amount)
        return np.minimum(amount, self.max_opacity)


@dataclass(frozen=True, kw_only=True)
class DepthFog(AnalyticFog):
    """Fog by view distance ``d`` (metres from the camera) alone.

    Attributes
    ----------
    mode
        ``"linear"``: ``(d - start) / (end - start)`` clamped to 0-1;
        ``"exp"``: ``1 - exp(-density * (d - start))``; ``"exp2"``:
        ``1 - exp(-(density * (d - start))^2)``, with ``d - start`` clamped at
        0. Default ``"exp"``.
    density
        The exponential modes' extinction, 1/m, >= 0. Default 0.02.
    end
        Where linear fog is whole, metres, beyond ``start``. Default 100.

    The rest (colour, start, cutoff, opacity, sky, the sun's lobe) is
    :class:`AnalyticFog`'s.
    """

    method: ClassVar[str] = "depth"
    mode: str = "exp"
    density: float = 0.02
    end: float = 100.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice("DepthFog", "mode", self.mode, DEPTH_MODES)
        check_number("DepthFog", "density", self.density, 0.0, 1e3)
        check_number("DepthFog", "end", self.end, 0.0, MAX_DISTANCE)
        if self.mode == "linear" and not self.end > self.start:
            raise InputError(
                f"DepthFog.end ({self.end}) must be beyond DepthFog.start "
                f"({self.start}) for linear fog"
            )


@dataclass(frozen=True, kw_only=True)
class HeightFog(AnalyticFog):
    """Exponential height fog: density ``D(h) = density * exp(-falloff *
    max(h - height, 0))`` at height ``h`` (metres, +Y up), constant below
    ``height`` and thinning exponentially above it; a second layer of the same
    form adds to it.

    Attributes
    ----------
    density
        ``D_max``, the extinction at and below ``height``, 1/m, >= 0.
        Default 0.02.
    falloff
        ``sigma``, how fast the density thins above ``height``, 1/m, >= 0
        (0: constant everywhere). Default 0.2 (1/e every 5 m).
    height
        ``H_s``, the height below which the density is constant, metres.
        Default 0.
    second_density, second_falloff, second_height
        The second layer's ``D_max``, ``sigma`` and ``H_s``; its density 0
        (default) turns it off. Defaults 0, 0.2, 0.

    The rest (colour, start, cutoff, opacity, sky, the sun's lobe) is
    :class:`AnalyticFog`'s.
    """

    method: ClassVar[str] = "height"
    density: float = 0.02
    falloff: float = 0.2
    height: float = 0.0
    second_density: float = 0.0
    second_falloff: float = 0.2
    second_height: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        for pre in ("", "second_"):
            check_number(
                "HeightFog", f"{pre}density", getattr(self, f"{pre}density"), 0.0, 1e3
            )
            check_number(
                "HeightFog", f"{pre}falloff", getattr(self, f"{pre}falloff"), 0.0, 1e3
            )
            check_number(
                "HeightFog",
                f"{pre}height",
                getattr(self, f"{pre}height"),
                -MAX_DISTANCE,
                MAX_DISTANCE,
            )

    @property
    def layers(self) -> tuple[tuple[float, float, float], ...]:
        """``(density, falloff, height)`` of each layer that has density."""
        out = [(self.density, self.falloff, self.height)]
        if self.second_density > 0.0:
            out.append((self.second_density, self.second_falloff, self.second_height))
        return tuple(out)


#: Shapes of a :class:`FogVolume`.
VOLUME_SHAPES = ("box", "sphere")


def _vector(
    owner: str, name: str, value, lo=None, hi=MAX_DISTANCE, lo_open=False
) -> tuple:
    try:
        items = tuple(value)
    except TypeError:
        raise InputError(f"{owner}.{name} must be 3 numbers, got {value!r}") from None
    if len(items) != 3:
        raise InputError(f"{owner}.{name} must be 3 numbers, got {len(items)}")
    for i, v in enumerate(items):
        check_number(owner, f"{name}[{i}]", v, lo, hi, lo_open=lo_open)
    return tuple(float(v) for v in items)


@dataclass(frozen=True, kw_only=True)
class FogVolume:
    """A local volume of fog added to the volumetric fog's medium: an
    axis-aligned box or ellipsoid (a sphere when ``size`` is the same on all
    axes).

    Attributes
    ----------
    shape
        ``"box"`` or ``"sphere"``. Default ``"box"``.
    center
        Its centre, metres (+Y up). Default (0, 1, 0).
    size
        Its full extent along x, y and z (a sphere's diameters), metres, each
        > 0. Default (4, 2, 4).
    density
        Its extinction inside, 1/m, >= 0. Default 0.2.
    falloff
        The fraction of each half-size, from the surface inward, over which
        the density fades in from 0, 0-1 (0: a hard edge). Default 0.3.
    noise
        How much 3D value noise modulates the density, 0-1 (0: none, 1: the
        density times a noise in 0-1). Default 0.
    noise_scale
        The noise's feature size, metres, > 0. Default 2.
    """

    shape: str = "box"
    center: tuple[float, float, float] = (0.0, 1.0, 0.0)
    size: tuple[float, float, float] = (4.0, 2.0, 4.0)
    density: float = 0.2
    falloff: float = 0.3
    noise: float = 0.0
    noise_scale: float = 2.0

    def __post_init__(self) -> None:
        check_choice("FogVolume", "shape", self.shape, VOLUME_SHAPES)
        c = _vector("FogVolume", "center", self.center, -MAX_DISTANCE)
        object.__setattr__(self, "center", c)
        try:
            size = _vector("FogVolume", "size", self.size, 0.0, lo_open=True)
        except InputError as exc:
            raise InputError(f"{exc} (a fog volume needs a positive size)") from None
        object.__setattr__(self, "size", size)
        check_number("FogVolume", "density", self.density, 0.0, 1e3)
        check_number("FogVolume", "falloff", self.falloff, 0.0, 1.0)
        check_number("FogVolume", "noise", self.noise, 0.0, 1.0)
        check_number("FogVolume", "noise_scale", self.noise_scale, 1e-3, 1e4)


#: The most froxels a grid may have (a rgba16float 3D texture of them takes
#: 8 bytes each, and three are kept).
MAX_FROXELS = 1 << 24


@dataclass(frozen=True, kw_only=True)
class VolumetricFog(Fog):
    """Froxel volumetric fog: the medium (a global height fog plus local
    :class:`FogVolume` s) is sampled in a grid of cells aligned with the view
    frustum, lit there by the sun through its shadow map (light shafts), the
    point and spot lights of the clustered light lists and the sky's ambient
    light, blended with the previous frame's grid reprojected, and integrated
    front to back; surfaces, the sky and transparent surfaces read the result
    with one 3D texture lookup (Wronski, "Volumetric Fog", SIGGRAPH 2014;
    Hillaire, "Physically Based and Unified Volumetric Rendering in
    Frostbite", SIGGRAPH 2015).

    Attributes
    ----------
    grid
        Cells across, down and in depth, each 2-2048 (and the device's largest
        3D texture, checked when rendering). Default (160, 90, 64).
    near
        View depth, metres, where the exponential depth slices start (the
        first slice spans 0 to ``near``), > 0. Default 0.5.
    far
        View depth, metres, where the grid ends (beyond it there is no fog;
        the sky is fogged to it), > ``near``. Default 200.
    density
        The global height fog's extinction at and below ``height``, 1/m, >= 0
        (0: only the volumes). Default 0.02.
    falloff
        How fast it thins above ``height``, 1/m, >= 0. Default 0.1.
    height
        The height below which its density is constant, metres. Default 0.
    albedo
        The medium's single-scattering albedo (scattering / extinction), rgb
        0-1. Default (1, 1, 1).
    anisotropy
        Henyey-Greenstein's g, -0.95-0.95: > 0 scatters forward (bright
        toward the sun). Default 0.3.
    ambient
        Scale of the sky's ambient light scattered isotropically, 0-10.
        Default 1.
    volumes
        Local fog volumes (:class:`FogVolume`, or tables of its fields), at
        most 64. Default none.
    local_lights
        Whether the scene's lights besides the sun scatter in the fog: the
        unbounded ones (other directional lights, point and spot lights
        without a range) from the light list, the bounded ones through
        clustered light lists (built for the fog in paths without them).
        Default True.
    temporal
        Jitter the cells' sample positions each frame and blend with the
        previous frame's grid, reprojected. Default True.
    temporal_blend
        The weight of this frame's sample in that blend, 0.01-1 (1: no
        history). Default 0.1.
    """

    method: ClassVar[str] = "volumetric"
    grid: tuple[int, int, int] = (160, 90, 64)
    near: float = 0.5
    far: float = 200.0
    density: float = 0.02
    falloff: float = 0.1
    height: float = 0.0
    albedo: tuple[float, float, float] = (1.0, 1.0, 1.0)
    anisotropy: float = 0.3
    ambient: float = 1.0
    volumes: tuple[FogVolume, ...] = ()
    local_lights: bool = True
    temporal: bool = True
    temporal_blend: float = 0.1

    def __post_init__(self) -> None:
        try:
            grid = tuple(self.grid)
        except TypeError:
            raise InputError(
                f"VolumetricFog.grid must be 3 integers, got {self.grid!r}"
            ) from None
        if len(grid) != 3:
            raise InputError(f"VolumetricFog.grid must be 3 integers, got {len(grid)}")
        for i, v in enumerate(grid):
            check_number("VolumetricFog", f"grid[{i}]", v, 2, 2048, integer=True)
        n = grid[0] * grid[1] * grid[2]
        if n > MAX_FROXELS:
            raise InputError(
                f"VolumetricFog.grid: {grid[0]}x{grid[1]}x{grid[2]} is {n:,} cells, "
                f"more than {MAX_FROXELS:,}"
            )
        object.__setattr__(self, "grid", grid)
        check_number(
            "VolumetricFog", "near", self.near, 0.0, MAX_DISTANCE, lo_open=True
        )
        check_number("VolumetricFog", "far", self.far, 0.0, MAX_DISTANCE, lo_open=True)
        if not self.far > self.near:
            raise InputError(
                f"VolumetricFog.far ({self.far}) must be beyond VolumetricFog.near "
                f"({self.near})"
            )
        check_number("VolumetricFog", "density", self.density, 0.0, 1e3)
        check_number("VolumetricFog", "falloff", self.falloff, 0.0, 1e3)
        check_number(
            "VolumetricFog", "height", self.height, -MAX_DISTANCE, MAX_DISTANCE
        )
        albedo = _vector("VolumetricFog", "albedo", self.albedo, 0.0)
        if max(albedo) > 1.0:
            raise InputError(f"VolumetricFog.albedo must be in [0, 1], got {albedo}")
        object.__setattr__(self, "albedo", albedo)
        check_number("VolumetricFog", "anisotropy", self.anisotropy, -0.95, 0.95)
        check_number("VolumetricFog", "ambient", self.ambient, 0.0, 10.0)
        vols = self.volumes
        if isinstance(vols, (FogVolume, dict)):
            vols = (vols,)
        out = []
        for i, v in enumerate(tuple(vols)):
            if isinstance(v, dict):
                try:
                    v = FogVolume(**v)
                except InputError as exc:
                    raise InputError(f"VolumetricFog.volumes[{i}]: {exc}") from None
                except TypeError as exc:
                    raise InputError(f"VolumetricFog.volumes[{i}]: {exc}") from None
            if not isinstance(v, FogVolume):
                raise InputError(
                    f"VolumetricFog.volumes[{i}] must be a FogVolume, got "
                    f"{type(v).__name__}"
                )
            out.append(v)
        if len(out) > 64:
            raise InputError(f"VolumetricFog.volumes: at most 64, got {len(out)}")
        object.__setattr__(self, "volumes", tuple(out))
        for name in ("local_lights", "temporal"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(
                    f"VolumetricFog.{name} must be true or false, got "
                    f"{getattr(self, name)!r}"
                )
        check_number("VolumetricFog", "temporal_blend", self.temporal_blend, 0.01, 1.0)


#: The fog kinds by name (``--fog`` and TOML's ``[fog] method``).
METHODS: dict[str, type[Fog]] = {
    "depth": DepthFog,
    "height": HeightFog,
    "volumetric": VolumetricFog,
}


def fog_from_name(name: str, **fields) -> Fog:
    """The settings of the kind ``name`` (see :data:`METHODS`) with ``fields``."""
    cls = METHODS.get(name)
    if cls is None:
        raise InputError(f"unknown fog {name!r}; choose one of {', '.join(METHODS)}")
    return cls(**fields)


# -- CPU twins of the shader's closed forms ------------------------------------


def _rays(camera_pos, directions, distances):
    c = np.asarray(camera_pos, np.float64).reshape(3)
    d = np.asarray(directions, np.float64)
    if d.shape[-1] != 3:
        raise InputError(f"directions must have 3 components, got shape {d.shape}")
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    if not np.all(n > 0.0) or not np.all(np.isfinite(d)):
        raise InputError("directions must be finite and non-zero")
    t = np.asarray(distances, np.float64)
    if not np.all(np.isfinite(t)) or np.any(t < 0.0):
        raise InputError(
            "distances must be finite and >= 0 (the sky's rays end at "
            "sky_distance, as the shader's do)"
        )
    d = d / n
    d, t = np.broadcast_arrays(d, t[..., None])
    return c, d, t[..., 0]


def _one_minus_exp_over(x: np.ndarray) -> np.ndarray:
    """``(1 - exp(-x)) / x`` for ``x >= 0``, with its series near 0 (where the
    closed form is 0 / 0)."""
    x = np.asarray(x, np.float64)
    small = x < SERIES_BELOW
    xs = np.where(small, 1.0, x)
    closed = -np.expm1(-xs) / xs
    series = 1.0 - x * (1.0 / 2.0 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x / 120.0)))
    return np.where(small, series, closed)


def layer_optical_depth(h0, h1, length, density, falloff, height) -> np.ndarray:
    """The integral of ``density * exp(-falloff * max(h - height, 0))`` along a
    straight segment of ``length`` metres whose ends are at heights ``h0`` and
    ``h1``: the part below ``height`` at constant density, the part above it
    in closed form from its lower end (so no exponent grows), and the series
    of ``(1 - exp(-x)) / x`` when the rise is small (a nearly level ray)."""
    h0, h1, length = np.broadcast_arrays(
        np.asarray(h0, np.float64),
        np.asarray(h1, np.float64),
        np.asarray(length, np.float64),
    )
    lo = np.minimum(h0, h1)
    hi = np.maximum(h0, h1)
    rise = hi - lo
    level = rise <= 0.0
    safe = np.where(level, 1.0, rise)
    # The fractions of the segment below and above `height`.
    below = np.where(
        level, (lo <= height) * 1.0, np.clip(height - lo, 0.0, safe) / safe
    )
    start = np.maximum(lo, height)  # the above part's lower end
    above = np.where(level, (lo > height) * 1.0, np.clip(hi - start, 0.0, safe) / safe)
    x = falloff * np.maximum(hi - start, 0.0)
    part = np.exp(-falloff * (start - height)) * _one_minus_exp_over(x)
    return density * length * (below + above * part)


def height_fog_optical_depth(camera_pos, directions, distances, fog: HeightFog):
    """The fog's optical depth (the integral of its density) along each ray
    from ``camera_pos`` in ``directions`` (normalised here) over
    ``[fog.start, distance]``, summed over its layers. +Y is up."""
    c, d, t = _rays(camera_pos, directions, distances)
    t0 = np.minimum(fog.start, t)
    h0 = c[1] + t0 * d[..., 1]
    h1 = c[1] + t * d[..., 1]
    length = t - t0
    total = np.zeros(t.shape)
    for density, falloff, height in fog.layers:
        total += layer_optical_depth(h0, h1, length, density, falloff, height)
    return total


def height_fog_amount(camera_pos, directions, distances, fog: HeightFog) -> np.ndarray:
    """In-scattered amounts ``1 - exp(-optical depth)`` of ``fog`` along rays
    from ``camera_pos`` (x, y, z in metres; **+Y is up**, the scene's and
    glTF's convention) in ``directions`` (``(..., 3)``, any length but 0) to
    ``distances`` (metres, broadcast against the directions), after the start
    distance, the cutoff and the most opacity: what the shader blends toward
    the fog's colour. Vectorised over rays; the shader's twin."""
    if not isinstance(fog, HeightFog):
        raise InputError(
            f"height_fog_amount needs a HeightFog, got {type(fog).__name__}"
        )
    tau = height_fog_optical_depth(camera_pos, directions, distances, fog)
    _, _, t = _rays(camera_pos, directions, distances)
    return fog._finish(-np.expm1(-tau), t)


def depth_fog_amount(distances, fog: DepthFog) -> np.ndarray:
    """In-scattered amounts of depth fog at view ``distances`` (metres from the
    camera), after the cutoff and the most opacity; the shader's twin."""
    if not isinstance(fog, DepthFog):
        raise InputError(f"depth_fog_amount needs a DepthFog, got {type(fog).__name__}")
    t = np.asarray(distances, np.float64)
    if not np.all(np.isfinite(t)) or np.any(t < 0.0):
        raise InputError("distances must be finite and >= 0")
    s = np.maximum(t - fog.start, 0.0)
    if fog.mode == "linear":
        a = np.clip(s / (fog.end - fog.start), 0.0, 1.0)
    elif fog.mode == "exp":
        a = -np.expm1(-fog.density * s)
    else:
        a = -np.expm1(-((fog.density * s) ** 2))
    return fog._finish(a, t)


def sun_lobe(cos_angle, fog: AnalyticFog) -> np.ndarray:
    """The normalised phase lobe ``(n + 1) / (2 pi) * max(cos, 0)^n`` (1/sr)
    times ``sun_scattering``: multiplied by the sun's illuminance, the
    radiance the fog adds toward the sun."""
    n = fog.sun_exponent
    c = np.maximum(np.asarray(cos_angle, np.float64), 0.0)
    return fog.sun_scattering * (n + 1.0) / (2.0 * math.pi) * c**n


def henyey_greenstein(cos_angle, g: float) -> np.ndarray:
    """Henyey-Greenstein's phase function (1/sr) at the cosine of the angle
    between the light's direction of travel and the scattered direction
    (``froxels.wgsl``'s twin, its denominator floored alike)."""
    c = np.asarray(cos_angle, np.float64)
    d = np.maximum(1.0 + g * g - 2.0 * g * c, 1e-6)
    return (1.0 - g * g) / (4.0 * math.pi * d**1.5)
