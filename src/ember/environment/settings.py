"""The environment-lighting settings."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..settings import check_number, check_vector

__all__ = ["Environment"]


@dataclass(frozen=True)
class Environment:
    """Image-based lighting from an environment map.

    Attributes
    ----------
    source
        An equirectangular ``.hdr`` or ``.exr`` file of linear radiance, or
        None for the procedural sky (:class:`~ember.sky.Sky`, lit by the
        scene's sun and scaled to its units). Default None.
    intensity
        Multiplier of the map's radiance, >= 0. Default 1.
    rotation_deg
        Rotation of the map about +Y in degrees, applied when sampling (the
        prefiltered maps do not depend on it). Default 0.
    background
        What the camera sees where there is no geometry: ``"map"`` (the map
        itself), ``"blur"`` (a prefiltered mip, see ``background_blur``) or an
        ``(r, g, b)`` linear colour, each >= 0. Default ``"map"``.
    background_blur
        Perceptual roughness of the mip shown when ``background`` is
        ``"blur"``, 0-1. Default 0.5.
    size
        Face size of the radiance cube in texels, a power of two 16-2048.
        Default 256.
    turbidity, ground_albedo
        The procedural sky's haze (2-10) and ground reflectance (0-1), when
        ``source`` is None. Default 2.5 and 0.3.
    energy_compensation
        Compensate the energy that single-scattering GGX loses on rough
        surfaces (multiple scattering, Fdez-Aguera 2019). Default True; off
        only to measure what it adds.
    """

    source: str | Path | None = None
    intensity: float = 1.0
    rotation_deg: float = 0.0
    background: str | tuple = "map"
    background_blur: float = 0.5
    size: int = 256
    turbidity: float = 2.5
    ground_albedo: float = 0.3
    energy_compensation: bool = True

    def __post_init__(self) -> None:
        o = "Environment"
        s = self.source
        if s is not None:
            if not isinstance(s, (str, Path)):
                raise InputError(
                    f"{o}.source must be a file path or None, got {type(s).__name__}"
                )
            if not str(s).strip():
                raise InputError(f"{o}.source is empty; give a .hdr or .exr file")
        check_number(o, "intensity", self.intensity, 0, None)
        check_number(o, "rotation_deg", self.rotation_deg)
        b = self.background
        if isinstance(b, str):
            if b not in ("map", "blur"):
                raise InputError(
                    f"{o}.background: {b!r} is not one of map, blur or an "
                    "(r, g, b) colour"
                )
        else:
            # a colour: stored as a tuple of floats so the settings stay hashable
            object.__setattr__(
                self, "background", check_vector(o, "background", b, 3, 0)
            )
        check_number(o, "background_blur", self.background_blur, 0, 1)
        check_number(o, "size", self.size, 16, 2048, integer=True)
        from ..reference.sky import TURBIDITY_RANGE

        check_number(o, "turbidity", self.turbidity, *TURBIDITY_RANGE)
        check_number(o, "ground_albedo", self.ground_albedo, 0, 1)
        if not isinstance(self.energy_compensation, bool):
            raise InputError(
                f"{o}.energy_compensation must be true or false, got "
                f"{self.energy_compensation!r}"
            )
        if self.size & (self.size - 1):
            raise InputError(f"{o}.size must be a power of two, got {self.size}")
