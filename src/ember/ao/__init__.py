"""Ambient occlusion: one setting per method, computed in the frame's
screen-space stage from the depth and normals every path provides, and read
by the shared surface shading (it attenuates ambient and environment light
only, with specular occlusion from the same term).

Every method means the same thing, so that they can be measured against one
ground truth (:mod:`ember.reference.ao`): the cosine-weighted fraction of the
hemisphere around the shading normal that is unoccluded within the
world-space distance ``radius`` (a hard cutoff). 1 is open.

Methods (``View(ao=Gtao(radius=0.5))``, ``--ao gtao``):

``baked``
    Occlusion ray-traced offline into the glTF's occlusion texture
    (``ember bake-ao``); nothing is computed per frame.
``ssao``
    Crytek-style: samples in a view-space sphere, compared with the depth.
``ssao_plus``
    The same on the normal-oriented hemisphere.
``hbao``
    Horizon-based: directions by steps over the depth as a height field.
``gtao``
    Ground-truth AO (Jimenez et al. 2016): horizon search on both sides of
    each slice and the cosine-weighted integral in closed form.
``vbao``
    Visibility bitmask (Therrien, Levesque and Gilet 2023): sectors of each
    slice instead of two horizons, with a constant thickness.
``rtao``
    Rays against a BVH of the scene, traversed in a compute shader.

Each method's passes live in ``ember.ao.<method>`` as ``add(f, settings,
depth, normals) -> TextureHandle``: an AO texture (``r16float``, 1 = open) at
full or half the frame's size.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import ClassVar

from ..errors import InputError
from ..settings import check_choice, check_number

__all__ = [
    "METHODS",
    "AmbientOcclusion",
    "Baked",
    "Gtao",
    "Hbao",
    "Rtao",
    "Ssao",
    "SsaoPlus",
    "Vbao",
    "add_ao",
    "ao_from_name",
]

#: The largest radius, in metres (and scene units).
MAX_RADIUS = 1000.0


@dataclass(frozen=True, kw_only=True)
class AmbientOcclusion:
    """What every method shares.

    Attributes
    ----------
    radius
        World-space distance within which geometry occludes (m, > 0). Default
        0.5.
    resolution
        ``"full"`` or ``"half"`` (each axis), upsampled with the depth.
    denoise
        The method's spatial (and, where it has one, temporal) denoiser.
        Default True.
    """

    method: ClassVar[str] = ""
    radius: float = 0.5
    resolution: str = "full"
    denoise: bool = True

    def __post_init__(self) -> None:
        o = type(self).__name__
        check_number(o, "radius", self.radius, 0.0, MAX_RADIUS, lo_open=True)
        check_choice(o, "resolution", self.resolution, ("full", "half"))
        if not isinstance(self.denoise, bool):
            raise InputError(f"{o}.denoise must be true or false, got {self.denoise!r}")

    def _count(self, name: str, lo: int, hi: int) -> None:
        check_number(
            type(self).__name__, name, getattr(self, name), lo, hi, integer=True
        )


@dataclass(frozen=True, kw_only=True)
class Baked(AmbientOcclusion):
    """Occlusion baked into the materials' occlusion textures (``ember
    bake-ao``). Nothing is computed per frame; the ``ao`` output shows the
    baked term."""

    method: ClassVar[str] = "baked"


@dataclass(frozen=True, kw_only=True)
class Ssao(AmbientOcclusion):
    """Crytek-style SSAO: ``samples`` points in a view-space sphere of
    ``radius`` around the pixel, each occluded when the depth buffer holds a
    surface in front of it within the radius (range check), with a
    per-pixel rotated kernel and a depth-aware blur."""

    method: ClassVar[str] = "ssao"
    samples: int = 16

    def __post_init__(self) -> None:
        super().__post_init__()
        self._count("samples", 1, 256)


@dataclass(frozen=True, kw_only=True)
class SsaoPlus(Ssao):
    """SSAO on the normal-oriented hemisphere (cosine-weighted samples)."""

    method: ClassVar[str] = "ssao_plus"


@dataclass(frozen=True, kw_only=True)
class Hbao(AmbientOcclusion):
    """Horizon-based AO (Bavoil, Sainz and Dimitrov 2008): ``directions``
    screen-space directions of ``steps`` steps each, jittered and rotated per
    pixel, the highest horizon within the radius along each, and the
    cosine-weighted open part of each direction's half-plane above it.
    ``attenuation`` weights each rise of the horizon by the paper's
    1 - r^2 / radius^2 (softer, but no longer the hard cutoff the ground
    truth uses). Default False."""

    method: ClassVar[str] = "hbao"
    directions: int = 8
    steps: int = 6
    attenuation: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        self._count("directions", 1, 64)
        self._count("steps", 1, 64)
        if not isinstance(self.attenuation, bool):
            raise InputError(
                f"Hbao.attenuation must be true or false, got {self.attenuation!r}"
            )


@dataclass(frozen=True, kw_only=True)
class Gtao(AmbientOcclusion):
    """Ground-truth AO (Jimenez, Wu, Pesce and Jarabo 2016, as XeGTAO does
    it): ``slices`` slices a pixel with ``steps`` horizon steps on each side,
    the cosine-weighted visibility of each slice in closed form with the
    projected normal, a thickness heuristic (``thickness``, 0-1: how much a
    sample below the current horizon pulls it back), the multi-bounce fit
    per albedo (``multi_bounce``), and optionally bent normals.

    ``thickness`` is the fraction of the gap between the horizon and lower
    samples that the horizon gives back over a whole side of them: 0 takes
    the depth buffer as infinitely thick (plain GTAO, the default, as in
    XeGTAO: against the ray-traced reference any pull raised the error on all
    three measured views, since their occluders are solid), 1 lets a thin
    object's horizon fall to what lies behind it. ``multi_bounce`` brightens the
    diffuse ambient term by the fit for the surface's diffuse colour, in the
    shared surface shading (``common/occlusion.wgsl``; the same fit is
    ``gtao_multi_bounce`` in ``ember/ao/gtao.wgsl`` for passes of one's own).
    The ``ao`` output is the plain visibility either way. ``bent_normals``
    adds a second target to the pass, the cosine-weighted mean open
    direction, which :func:`ember.ao.gtao.add_gtao` returns to a pass that
    reads it. ``temporal`` averages each pixel's AO over up to 32 frames with
    its reprojected history (as ray-traced AO does: the slices turn every
    frame, so the history sees fresh ones; a moving object restarts it), the
    blur narrowing as the history grows. It is on whenever the view's
    anti-aliasing is TAA (:class:`ember.aa.Taa`), without bent normals."""

    method: ClassVar[str] = "gtao"
    slices: int = 4
    steps: int = 8
    thickness: float = 0.0
    multi_bounce: bool = True
    bent_normals: bool = False
    temporal: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        self._count("slices", 1, 32)
        self._count("steps", 1, 64)
        check_number("Gtao", "thickness", self.thickness, 0.0, 1.0)
        for name in ("multi_bounce", "bent_normals", "temporal"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(
                    f"Gtao.{name} must be true or false, got {getattr(self, name)!r}"
                )
        if self.temporal and self.bent_normals:
            raise InputError(
                "Gtao: temporal accumulates the AO alone, not bent normals; turn "
                "one of temporal and bent_normals off"
            )


@dataclass(frozen=True, kw_only=True)
class Vbao(AmbientOcclusion):
    """Visibility-bitmask AO (Therrien, Levesque and Gilet 2023): ``slices``
    slices a pixel with ``steps`` samples on each side, per slice a 32-sector
    bitfield of occluded directions in equal parts of the cosine-weighted
    measure; every depth sample is a slab ``thickness`` metres deep (> 0),
    so light passes behind thinner objects. The default, 0.5, had the least
    error against the ray-traced reference at the default radius on the demo
    scene and DamagedHelmet (of 0.25, 0.35, 0.5, 1 and a height field)."""

    method: ClassVar[str] = "vbao"
    slices: int = 4
    steps: int = 8
    thickness: float = 0.5

    def __post_init__(self) -> None:
        super().__post_init__()
        self._count("slices", 1, 32)
        self._count("steps", 1, 64)
        check_number("Vbao", "thickness", self.thickness, 0.0, MAX_RADIUS, lo_open=True)


@dataclass(frozen=True, kw_only=True)
class Rtao(AmbientOcclusion):
    """Ray-traced AO: ``rays`` (1-4) cosine-distributed rays a pixel from the
    G-buffer against a BVH of the scene's opaque and alpha-masked triangles
    (masked ones occlude as if opaque), built on the CPU with the binned
    surface area heuristic and traversed in a full-screen pass. With
    ``accumulate`` each pixel averages its reprojected history over up to 16
    frames (restarting where the depth shows a disocclusion, and when the
    geometry moves), and ``denoise``'s blur narrows as that history grows."""

    method: ClassVar[str] = "rtao"
    rays: int = 2
    accumulate: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        self._count("rays", 1, 4)


#: Method name -> settings class.
METHODS: dict[str, type[AmbientOcclusion]] = {
    c.method: c for c in (Baked, Ssao, SsaoPlus, Hbao, Gtao, Vbao, Rtao)
}


def ao_from_name(name: str, **fields) -> AmbientOcclusion:
    """The settings of the method ``name`` (see :data:`METHODS`) with
    ``fields`` (e.g. ``radius``)."""
    cls = METHODS.get(name)
    if cls is None:
        raise InputError(
            f"unknown AO method {name!r}; choose one of {', '.join(METHODS)}"
        )
    return cls(**fields)


def add_ao(f, settings: AmbientOcclusion, depth, normals):
    """Add ``settings``' passes to the frame; returns its AO texture handle."""
    mod = importlib.import_module(f"{__name__}.{settings.method}")
    return mod.add(f, settings, depth, normals)
