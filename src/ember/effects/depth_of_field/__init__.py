"""Depth of field: a physical camera's defocus blur on scene-linear HDR.

The circle of confusion (CoC) comes from a thin lens: focal length ``f`` from
the view's vertical field of view and the sensor height ``h`` (``f = h / (2
tan(yfov / 2))``), aperture diameter ``A = f / N`` for the f-number ``N``,
focus distance ``S``. A point at view distance ``z`` is imaged as a disk of
diameter ``c = A f |z - S| / (z (S - f))`` on the sensor, ``c / h *
image_height`` pixels; the sign says which side of the focus it lies on (near
negative, far positive). :func:`coc_reference` is that formula in numpy.

The blur is a half-resolution scatter-as-gather bokeh (Jimenez, SIGGRAPH
2014; Abadie, SIGGRAPH 2018; see ``common.wgsl``), in passes named after the
effect (``dof_`` by default):

``dof_coc``
    Full resolution: the signed CoC in pixels (``r16float``), from the
    reversed-Z depth buffer.
``dof_downsample``
    Half resolution: colour and the 2x2 block's CoC of largest magnitude.
``dof_dilate_x``, ``dof_dilate_y``
    Half resolution: the near CoC spread to the pixels it reaches, so that an
    out-of-focus foreground blurs over the sharp surfaces behind it.
``dof_gather``
    Half resolution, compute: a golden-angle spiral of ``samples`` taps over
    each pixel's disk, giving the far field and the near field (premultiplied
    by its coverage).
``dof_composite``
    Full resolution: the far field over the sharp image by the pixel's far
    CoC, then the near field over that by its alpha. Pixels with a CoC under
    one pixel that no foreground reaches come through unchanged.

It sits before the tone map by default, on scene-linear radiance, as Unreal,
Filament and Bevy place theirs: bright highlights keep their energy when
spread into bokeh.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from ember.frame import (
    Effect,
    TextureDesc,
    TextureHandle,
    InputError,
    UserPassError,
    add_compute_pass,
    add_fullscreen_pass,
    compute_pipeline,
    fullscreen_pipeline,
    load_wgsl,
    param,
)

__all__ = [
    "DEFAULT_F_NUMBER",
    "DepthOfField",
    "DofTargets",
    "add_depth_of_field",
    "coc_reference",
]

_PKG = "ember.effects.depth_of_field"

#: The f-number used when neither the effect nor the view's camera sets one.
DEFAULT_F_NUMBER = 2.8

#: The range an f-number may take (the same as a camera exposure's aperture).
F_NUMBER_RANGE = (0.5, 64.0)

#: Smallest ``S - f`` (metres) the lens formula divides by: a focus distance at
#: or inside the focal length has no real image, and is treated as just past it.
_MIN_FOCUS_GAP = 1e-4


@dataclass(frozen=True)
class DepthOfField(Effect):
    """A physically based depth of field.

    Attributes
    ----------
    focus_distance
        Distance from the camera, along its view axis, of the plane in focus,
        in metres, 0.01 to 100000. Default 10. (A focus inside the focal
        length has no real image; the lens formula then uses ``S - f`` = 0.1
        mm, which blurs everything off the focus plane to ``max_coc_px``.)
    f_number
        The lens's f-number ``N`` (aperture diameter = focal length / N), 0.5
        to 64; smaller is a wider aperture and more blur. Default None: the
        view's ``camera_exposure.aperture`` when the View has a physical camera
        :class:`~ember.effects.exposure.Exposure` (aperture, shutter, ISO), so
        that exposure and defocus come from the same lens, else
        :data:`DEFAULT_F_NUMBER` (2.8).
    sensor_height_mm
        Height of the camera's sensor (film back) in millimetres, 1 to 100;
        with the view's vertical field of view it gives the focal length.
        Default 24 (full frame).
    max_coc_px
        Largest circle of confusion, as a diameter in full-resolution pixels,
        1 to 64; larger CoCs are clamped to it (the sky, a very near object).
        Default 16.
    samples
        Taps of the half-resolution gather per pixel (a golden-angle spiral,
        plus the centre), 8 to 128: more is smoother bokeh and a slower pass.
        Default 48.
    """

    before: ClassVar[str | None] = "tonemap"
    after: ClassVar[str | None] = None
    #: Prefix of the pass names (``dof_coc``, ...).
    name: ClassVar[str] = "dof"

    focus_distance: float = param(10.0, 0.01, 1e5)
    f_number: float | None = None
    sensor_height_mm: float = param(24.0, 1.0, 100.0)
    max_coc_px: float = param(16.0, 1.0, 64.0)
    samples: int = param(48, 8, 128)

    def check(self) -> None:
        super().check()
        v = self.f_number
        if v is None:
            return
        lo, hi = F_NUMBER_RANGE
        where = f"{type(self).__name__}.f_number"
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)):
            raise InputError(f"{where} must be a number or None, got {v!r}")
        if not math.isfinite(v):
            raise InputError(f"{where} must be finite, got {v!r}")
        if not lo <= v <= hi:
            raise InputError(f"{where} must be in [{lo}, {hi}], got {v}")

    def resolved_f_number(self, view=None) -> float:
        """The f-number in use: :attr:`f_number`, else the aperture of
        ``view.camera_exposure``, else :data:`DEFAULT_F_NUMBER`."""
        if self.f_number is not None:
            return float(self.f_number)
        exposure = getattr(view, "camera_exposure", None)
        aperture = getattr(exposure, "aperture", None)
        if aperture is not None:
            return float(aperture)
        return DEFAULT_F_NUMBER

    def add(self, f, color):
        return add_depth_of_field(f, color, self, name=self.pass_name).color


class DofTargets(NamedTuple):
    """The textures :func:`add_depth_of_field` makes (graph handles)."""

    #: Full resolution ``r16float``: the signed CoC diameter in pixels.
    coc: TextureHandle
    #: Half resolution ``rgba16float``: colour, and the block's CoC in alpha.
    half: TextureHandle
    #: Half resolution ``r16float``: the dilated near radius (half-res texels).
    near_radius: TextureHandle
    #: Half resolution ``rgba16float``: the far field (premultiplied).
    far: TextureHandle
    #: Half resolution ``rgba16float``: the near field (premultiplied).
    near: TextureHandle
    #: The result, the size and format of the input colour.
    color: TextureHandle


def _params(dof: DepthOfField, f_number: float, size, half) -> np.ndarray:
    """The ``DofParams`` uniform block of ``common.wgsl``."""
    max_radius = dof.max_coc_px / 4.0
    return np.array(
        [
            f_number,
            dof.focus_distance,
            dof.sensor_height_mm * 1e-3,
            dof.max_coc_px,
            size[0],
            size[1],
            half[0],
            half[1],
            dof.samples,
            max_radius,
            0.0,
            0.0,
        ],
        np.float32,
    )


def _screen_pipeline(f, file: str, fmt: str, values: dict | None = None):
    values = values or {}
    return fullscreen_pipeline(
        f,
        (file, fmt, *sorted(values.items())),
        code=lambda: load_wgsl(_PKG, file, values),
        label=f"dof-{file.removesuffix('.wgsl')}",
        targets=[fmt],
    )


def add_depth_of_field(f, color, dof: DepthOfField, *, name: str = "dof"):
    """Add the depth-of-field passes on ``color`` (scene-linear HDR, the size
    of the frame's depth buffer or any other: the CoC is made at the colour's
    size); returns every texture made (:class:`DofTargets`), the result in
    ``.color``.

    Raises
    ------
    UserPassError
        When the frame has no depth buffer (an image from elsewhere).
    """
    depth = f.resources.depth
    if depth is None:
        raise UserPassError(
            f"{type(dof).__name__}: needs the frame's depth buffer, and this "
            "frame has none"
        )
    d = f.desc(color)
    w, h = d.width, d.height
    hw, hh = (w + 1) // 2, (h + 1) // 2
    params = _params(dof, dof.resolved_f_number(f.view), (w, h), (hw, hh))
    full = TextureDesc(width=w, height=h, format="r16float")

    coc = add_fullscreen_pass(
        f,
        f"{name}_coc",
        pipeline=lambda: _screen_pipeline(f, "coc.wgsl", "r16float"),
        output=full,
        bindings={0: params, 1: f.frame_uniforms, 2: depth},
    )
    half = add_fullscreen_pass(
        f,
        f"{name}_downsample",
        pipeline=lambda: _screen_pipeline(f, "downsample.wgsl", "rgba16float"),
        output=TextureDesc(width=hw, height=hh, format="rgba16float"),
        bindings={0: params, 1: color, 2: coc},
    )
    radius = half
    for axis, vertical in (("x", False), ("y", True)):
        radius = add_fullscreen_pass(
            f,
            f"{name}_dilate_{axis}",
            pipeline=lambda v=vertical: _screen_pipeline(
                f, "dilate.wgsl", "r16float", {"VERTICAL": v}
            ),
            output=TextureDesc(width=hw, height=hh, format="r16float"),
            bindings={0: params, 1: radius},
        )
    layer = TextureDesc(width=hw, height=hh, format="rgba16float")
    far, near = add_compute_pass(
        f,
        f"{name}_gather",
        pipeline=lambda: compute_pipeline(
            f,
            ("gather.wgsl",),
            code=lambda: load_wgsl(_PKG, "gather.wgsl"),
            label="dof-gather",
        ),
        outputs={3: layer, 4: layer},
        output_names={3: f"{name}_far", 4: f"{name}_near"},
        bindings={0: params, 1: half, 2: radius},
        workgroups=lambda desc: ((desc.width + 7) // 8, (desc.height + 7) // 8, 1),
    )
    out = add_fullscreen_pass(
        f,
        f"{name}_composite",
        pipeline=lambda: _screen_pipeline(f, "composite.wgsl", d.format),
        output=TextureDesc(width=w, height=h, format=d.format),
        bindings={
            0: params,
            1: color,
            2: coc,
            3: far,
            4: near,
            5: f.sampler("linear"),
        },
    )
    return DofTargets(coc, half, radius, far, near, out)


def coc_reference(
    linear_depth_m, yfov: float, height_px: int, settings: DepthOfField, view=None
) -> np.ndarray:
    """The signed CoC diameter in pixels (near < 0 < far), as ``dof_coc``
    computes it, in float64.

    Parameters
    ----------
    linear_depth_m
        View distance along the camera's axis in metres (``inf`` for the sky),
        any shape.
    yfov
        The camera's vertical field of view in radians.
    height_px
        The image height in pixels.
    settings
        The :class:`DepthOfField`.
    view
        The View whose camera exposure supplies the f-number when
        ``settings.f_number`` is None.
    """
    z = np.asarray(linear_depth_m, np.float64)
    n = settings.resolved_f_number(view)
    s = float(settings.focus_distance)
    sensor = settings.sensor_height_mm * 1e-3
    focal = sensor / (2.0 * math.tan(yfov / 2.0))
    k = focal * focal / (n * max(s - focal, _MIN_FOCUS_GAP))
    with np.errstate(divide="ignore"):
        inv_z = np.where(np.isfinite(z) & (z > 0), 1.0 / z, 0.0)
    c = k * (1.0 - s * inv_z) / sensor * height_px
    return np.clip(c, -settings.max_coc_px, settings.max_coc_px)
