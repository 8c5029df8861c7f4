"""A procedural clear daylight sky in physical units (Preetham et al. 1999):
the GPU pass that renders it into an equirectangular HDR texture, the sun's
illuminance through the atmosphere for the scene's sun light, and the float64
reference the GPU is tested against."""

from ..reference.sky import (
    SUN_ANGULAR_RADIUS,
    sky_radiance_numpy,
    sun_disc_radiance,
    sun_illuminance,
)
from .sky import (
    SKY_FORMAT,
    Sky,
    SkyRenderer,
    equirect_direction,
    render_sky,
)

__all__ = [
    "SKY_FORMAT",
    "SUN_ANGULAR_RADIUS",
    "Sky",
    "SkyRenderer",
    "equirect_direction",
    "render_sky",
    "sky_radiance_numpy",
    "sun_disc_radiance",
    "sun_illuminance",
]
