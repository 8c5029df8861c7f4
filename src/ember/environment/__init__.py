"""Image-based lighting: environment maps and their GPU preprocessing.

:func:`load_equirect` reads an equirectangular ``.hdr`` / ``.exr`` map,
:func:`prefilter_environment` turns it (or an equirect texture already on the
GPU) into a GGX-prefiltered radiance cube and an irradiance cube
(:class:`EnvironmentMaps`), and :func:`dfg_lut` is the split-sum DFG table
with multiple-scattering compensation. :class:`Environment` holds the
settings.
"""

from .dfg import DFG_SAMPLES, dfg_lut
from .equirect import (
    direction_to_equirect,
    equirect_direction,
    equirect_from_array,
    load_equirect,
)
from .prefilter import (
    ALGORITHM_VERSION,
    EnvironmentMaps,
    PrefilterStats,
    mip_count_for,
    prefilter_environment,
    stats,
)
from .sample import sample_cube
from .settings import Environment

__all__ = [
    "ALGORITHM_VERSION",
    "DFG_SAMPLES",
    "Environment",
    "EnvironmentMaps",
    "PrefilterStats",
    "dfg_lut",
    "direction_to_equirect",
    "equirect_direction",
    "equirect_from_array",
    "load_equirect",
    "mip_count_for",
    "prefilter_environment",
    "sample_cube",
    "stats",
]
