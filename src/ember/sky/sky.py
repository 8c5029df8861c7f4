"""An analytic clear daylight sky rendered on the GPU into an equirectangular
environment texture, in physical units.

The model is Preetham, Shirley & Smits, "A Practical Analytic Model for
Daylight" (SIGGRAPH 1999); the per-texel part runs in ``sky.wgsl`` and the
float64 twin, with the integrals (the sun through the atmosphere, the ground's
irradiance, the disc's normalisation), is :mod:`ember.reference.sky`.

The texture is ``rgba32float``. lavapipe writes rgba16float storage textures
too, but half floats end at 65504 (lavapipe clamps a larger store to it),
below what the texture must hold: the sun's texels carry 1e7-3e8 cd/m^2 at
512 x 256, and Preetham's zenith reaches 7.6e4 cd/m^2 at turbidity 10 with a
high sun. The prefilter samples it unfiltered or with ``float32-filterable``,
which lavapipe offers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import wgpu

from ..errors import InputError
from ..gpu.layout import Struct
from ..gpu.resources import PipelineCache
from ..gpu.shaders import load_wgsl
from ..reference import sky as ref
from ..settings import check_number, check_type

__all__ = [
    "SKY_FORMAT",
    "SKY_PARAMS",
    "Sky",
    "SkyRenderer",
    "equirect_direction",
    "render_sky",
]

#: Format of the sky texture (see the module's docstring for why not 16-bit).
SKY_FORMAT = "rgba32float"
#: Usage of the sky texture: sampled by a prefilter, written by the sky pass,
#: copied out by tests and tools.
SKY_USAGE = (
    wgpu.TextureUsage.TEXTURE_BINDING
    | wgpu.TextureUsage.STORAGE_BINDING
    | wgpu.TextureUsage.COPY_SRC
)
_PKG = "ember.sky"
_WORKGROUP = 8

#: ``SkyParams`` of ``sky.wgsl``.
SKY_PARAMS = Struct(
    "SkyParams",
    [
        ("sun", "vec4f"),
        ("shape", "vec4f"),
        ("ground", "vec4f"),
        ("disc_dir", "vec4f"),
        ("disc_amp", "vec4f"),
        ("xyz_to_rgb", "mat3x3f"),
    ],
    wgsl=(_PKG, "sky.wgsl"),
)


def equirect_direction(u, v) -> np.ndarray:
    """Unit direction of equirectangular texture coordinates ``(u, v)``.

    ember's one equirect convention (the sky texture, and whatever samples it):
    ``u`` in [0, 1] is the azimuth ``phi = (u - 0.5) * 2 pi``, ``v`` in [0, 1]
    the polar angle from +Y ``theta = v * pi``, and

        d = (sin(theta) sin(phi), cos(theta), -sin(theta) cos(phi)).

    So ``v = 0`` is the zenith (+Y), ``v = 1`` the nadir, ``u = 0.5`` looks
    toward -Z (the camera's default forward), ``u = 0.75`` toward +X and
    ``u = 0.25`` toward -X; the seam ``u = 0 = 1`` is +Z. Texel ``(i, j)`` of a
    ``W x H`` texture has its centre at ``((i + 0.5) / W, (j + 0.5) / H)``.

    Parameters
    ----------
    u, v
        Scalars or arrays that broadcast together.

    Returns
    -------
    numpy.ndarray
        ``(..., 3)`` float64 unit vectors.
    """
    return ref.equirect_directions(u, v)


@dataclass(frozen=True, kw_only=True)
class Sky:
    """A clear daylight sky (Preetham et al. 1999) and the ground below it.

    Attributes
    ----------
    turbidity
        Haze, as Preetham et al.'s turbidity: 2 (very clear) to 10 (hazy).
        Default 2.5 (clear). Below 2 the model's normalisation nears a pole
        and the sky brightens as the air clears (see
        ``ember.reference.sky.TURBIDITY_RANGE``).
    sun_dir
        Unit vector toward the sun (world +Y up), normalised here; None
        (default) takes the scene's sun, passed to :func:`render_sky`.
    ground_albedo
        Reflectance of the Lambertian ground below the horizon, 0-1. Default
        0.3.
    sun_disc
        Whether the environment texture holds the sun's disc. Default True.
        Turn it off where the same sun is also a directional light, or the
        lighting counts the sun twice.
    """

    turbidity: float = 2.5
    sun_dir: tuple[float, float, float] | None = None
    ground_albedo: float = 0.3
    sun_disc: bool = True

    def __post_init__(self) -> None:
        o = "Sky"
        check_number(o, "turbidity", self.turbidity, *ref.TURBIDITY_RANGE)
        if self.sun_dir is not None:
            unit = ref.unit_vector(o, "sun_dir", self.sun_dir)
            object.__setattr__(self, "sun_dir", tuple(float(c) for c in unit))
        check_number(o, "ground_albedo", self.ground_albedo, 0.0, 1.0)
        check_type(o, "sun_disc", self.sun_disc, bool)

    def sun(self, sun_dir=None) -> np.ndarray:
        """The sun this sky is lit by: :attr:`sun_dir` when set, else
        ``sun_dir`` (the scene's), as a float64 unit vector."""
        if self.sun_dir is not None:
            return np.array(self.sun_dir, np.float64)
        if sun_dir is None:
            raise InputError(
                "Sky.sun_dir: no sun direction (Sky.sun_dir is unset and no "
                "scene sun was given)"
            )
        return ref.unit_vector("Sky", "sun_dir (the scene's sun)", sun_dir)


class SkyRenderer:
    """The sky pass on one GPU context: its pipelines (one per disc variant),
    its uniform buffer and one texture per size, all reused from render to
    render, so a moving sun costs a uniform write and a dispatch."""

    #: Texture sizes kept; an older size's texture is released (not
    #: destroyed: whoever still holds it keeps it).
    MAX_SIZES = 4

    def __init__(self, ctx) -> None:
        self.ctx = ctx
        self.cache = PipelineCache(ctx)
        self.params = SKY_PARAMS.writer()
        self.uniform = ctx.device.create_buffer(
            label="sky-params",
            size=SKY_PARAMS.size,
            usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
        )
        self._targets: dict[tuple[int, int], tuple[object, object, dict]] = {}

    def _pipeline(self, disc: bool):
        layout, pipes = self.cache.compute_set(
            "sky",
            load_wgsl(_PKG, "sky.wgsl", {"SUN_DISC": disc}),
            [
                {
                    "storage_texture": {
                        "access": wgpu.StorageTextureAccess.write_only,
                        "format": SKY_FORMAT,
                        "view_dimension": "2d",
                    }
                },
                "uniform",
            ],
            ("sky",),
        )
        return layout, pipes["sky"]

    def _target(self, width: int, height: int, disc: bool, layout):
        """The texture of this size and its bind group for this variant
        (each variant's pipeline has its own layout)."""
        key = (width, height)
        hit = self._targets.pop(key, None)
        if hit is None:
            tex = self.ctx.device.create_texture(
                label=f"sky-{width}x{height}",
                size=(width, height, 1),
                format=SKY_FORMAT,
                usage=SKY_USAGE,
            )
            hit = (tex, tex.create_view(), {})
            while len(self._targets) >= self.MAX_SIZES:
                self._targets.pop(next(iter(self._targets)))
        self._targets[key] = hit  # most recently used last
        tex, view, groups = hit
        group = groups.get(disc)
        if group is None:
            group = groups[disc] = self.ctx.device.create_bind_group(
                label="sky",
                layout=layout,
                entries=[
                    {"binding": 0, "resource": view},
                    {"binding": 1, "resource": {"buffer": self.uniform}},
                ],
            )
        return tex, group

    def pack(
        self, sky: Sky, sun: np.ndarray, width: int, height: int, scale: float = 1.0
    ) -> np.ndarray:
        """The uniform block for ``sky`` lit by ``sun`` at this size, its
        radiance multiplied by ``scale``."""
        model_sun, fade = ref.sky_model_sun(sun)
        rc2, norm = ref.disc_kernel(sun, width, height)
        e_sun = ref.sun_illuminance(sun, sky.turbidity)
        p = self.params
        p["sun"] = (*model_sun, sky.turbidity)
        p["shape"] = (fade, math.sin(math.radians(ref.HORIZON_BLEND_DEG)), rc2, 0.0)
        p["ground"] = (*(scale * ref.ground_radiance(sky, sun)), 0.0)
        p["disc_dir"] = (*sun, 0.0)
        p["disc_amp"] = (*(scale * e_sun / norm), 0.0)
        p.matrix("xyz_to_rgb", scale * ref.XYZ_TO_REC709)
        return p.record

    def render(
        self,
        sky: Sky,
        sun_dir=None,
        width: int = 512,
        height: int = 256,
        scale: float = 1.0,
    ):
        """Render ``sky`` (see :func:`render_sky`)."""
        check_type("render_sky", "sky", sky, Sky)
        check_number("render_sky", "scale", scale, 0.0, None)
        limit = self.ctx.max_texture_2d
        check_number("render_sky", "width", width, 4, limit, integer=True)
        check_number("render_sky", "height", height, 2, limit, integer=True)
        sun = sky.sun(sun_dir)
        ref.warn_below_horizon(sun)
        layout, pipe = self._pipeline(sky.sun_disc)
        tex, group = self._target(width, height, sky.sun_disc, layout)
        dev = self.ctx.device
        dev.queue.write_buffer(
            self.uniform,
            0,
            Struct.as_bytes(self.pack(sky, sun, width, height, scale)),
        )
        enc = dev.create_command_encoder(label="sky")
        cp = enc.begin_compute_pass(label="sky")
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, group)
        cp.dispatch_workgroups(
            (width + _WORKGROUP - 1) // _WORKGROUP,
            (height + _WORKGROUP - 1) // _WORKGROUP,
        )
        cp.end()
        dev.queue.submit([enc.finish()])
        return tex


def render_sky(
    ctx,
    sky: Sky,
    sun_dir=None,
    width: int = 512,
    height: int = 256,
    scale: float = 1.0,
):
    """Render the sky into an equirectangular HDR texture on the GPU.

    Parameters
    ----------
    ctx
        The :class:`~ember.gpu.GpuContext`.
    sky
        The :class:`Sky`.
    sun_dir
        The scene's sun, a vector toward it (world +Y up); used when
        ``sky.sun_dir`` is None.
    width, height
        Texture size in texels (default 512 x 256).
    scale
        Multiplies the radiance (e.g. into a scene's units where its sun is
        not in lux: the texture then stays well within half floats).

    Returns
    -------
    wgpu.GPUTexture
        2D ``rgba32float`` with TEXTURE_BINDING | STORAGE_BINDING | COPY_SRC
        usage, laid out as :func:`equirect_direction` says, holding radiance in
        cd/m^2 per Rec.709 channel (alpha 1). The context's sky pass owns it
        and writes the same texture again at the next render of that size, so
        a moving sun reuses it; copy it to keep a frame.
    """
    renderer = ctx._caches.get("ember.sky")
    if renderer is None:
        renderer = ctx._caches["ember.sky"] = SkyRenderer(ctx)
    return renderer.render(sky, sun_dir, width, height, scale)
