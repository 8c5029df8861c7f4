"""Exposure: manual (EV100 or a physical camera) and automatic from a GPU
luminance histogram with a percentile window and adaptation across frames.

EV100 is the exposure value at ISO 100; a scene-linear colour is scaled by
``1 / (1.2 * 2**EV100)`` before tone mapping (Lagarde & de Rousiers, "Moving
Frostbite to Physically Based Rendering", 2014). The automatic exposure's
state (the adapted EV100) lives in a buffer that survives from frame to frame,
imported into each frame's graph.

The HDR colour a renderer meters is pre-exposed (Filament's and Unreal's
pre-exposure): its lit passes wrote radiance times the frame's pre-exposure,
which under automatic exposure is the previous frame's adapted scale, copied
into the frame uniforms on the GPU (:func:`add_pre_exposure_copy`). The meter
divides it back out, so the EV100 it finds is the scene's; the state records
it (``pre``), and the display transform multiplies by ``scale / pre``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import wgpu

from ...errors import InputError
from ...settings import check_number
from ...gpu.shaders import load_wgsl
from ...gpu.layout import Struct
from ...graph import BufferDesc

__all__ = [
    "AutoExposure",
    "Exposure",
    "ExposureState",
    "add_auto_exposure",
    "add_pre_exposure_copy",
    "ev100_from_camera",
    "exposure_scale",
    "reference_auto_ev100",
]

BINS = 128
#: Reflected-light meter calibration constant used for EV100 (ISO 2720).
K = 12.5


def ev100_from_camera(aperture: float, shutter: float, iso: float) -> float:
    """EV100 of a physical camera: ``log2(N^2 / t * 100 / S)``.

    Parameters
    ----------
    aperture
        f-number N, e.g. 16.
    shutter
        Shutter time t in seconds, e.g. 1/125.
    iso
        Sensitivity S, e.g. 100.
    """
    return math.log2(aperture * aperture / shutter * 100.0 / iso)


def exposure_scale(ev100: float) -> float:
    """The factor a scene-linear colour is multiplied by at ``ev100``."""
    return 1.0 / (1.2 * 2.0**ev100)


@dataclass(frozen=True, kw_only=True)
class AutoExposure:
    """Automatic exposure from the luminance histogram.

    Attributes
    ----------
    min_log2, max_log2
        Luminance range of the histogram in log2 cd/m^2, -20 to 20. Defaults
        -10 and 16: from a dim interior in scene units to daylight in physical
        units (a grey card in a 100,000 lux sun is about 2^12.5 cd/m^2).
    low_percent, high_percent
        The window of pixels averaged, as percentiles of all pixels, 0-100 with
        low < high. Defaults 60 and 95 (ignores the darkest 60% and the 5%
        brightest, e.g. the sun and emissive panels).
    speed_up, speed_down
        Adaptation rates in 1/s toward a higher EV (the scene got brighter) and
        a lower one, 0.01-100. Defaults 3 and 1.
    min_ev100, max_ev100
        Limits of the adapted EV100, -20 to 30. Defaults -6 and 20.
    """

    min_log2: float = -10.0
    max_log2: float = 16.0
    low_percent: float = 60.0
    high_percent: float = 95.0
    speed_up: float = 3.0
    speed_down: float = 1.0
    min_ev100: float = -6.0
    max_ev100: float = 20.0

    def __post_init__(self) -> None:
        o = "AutoExposure"
        check_number(o, "min_log2", self.min_log2, -20, 20)
        check_number(o, "max_log2", self.max_log2, -20, 20)
        if not self.max_log2 > self.min_log2:
            raise InputError(f"{o}.max_log2 must be > {o}.min_log2")
        check_number(o, "low_percent", self.low_percent, 0, 100)
        check_number(o, "high_percent", self.high_percent, 0, 100)
        if not self.high_percent > self.low_percent:
            raise InputError(f"{o}.high_percent must be > {o}.low_percent")
        check_number(o, "speed_up", self.speed_up, 0.01, 100)
        check_number(o, "speed_down", self.speed_down, 0.01, 100)
        check_number(o, "min_ev100", self.min_ev100, -20, 30)
        check_number(o, "max_ev100", self.max_ev100, -20, 30)
        if not self.max_ev100 >= self.min_ev100:
            raise InputError(f"{o}.max_ev100 must be >= {o}.min_ev100")


@dataclass(frozen=True, kw_only=True)
class Exposure:
    """How scene-linear radiance is exposed before tone mapping.

    Exactly one of ``ev100``, the camera triple (``aperture``, ``shutter``,
    ``iso``) or ``auto`` sets the exposure; ``compensation`` adds to it.

    Attributes
    ----------
    ev100
        Manual exposure value at ISO 100, -20 to 30.
    aperture, shutter, iso
        A physical camera: f-number (0.5-64), shutter seconds (1e-6-60), ISO
        (12-204800).
    auto
        Automatic exposure settings.
    compensation
        Exposure compensation in EV, -20 to 20 (positive is brighter). Default 0.
    """

    ev100: float | None = None
    aperture: float | None = None
    shutter: float | None = None
    iso: float | None = None
    auto: AutoExposure | None = None
    compensation: float = 0.0

    def __post_init__(self) -> None:
        o = "Exposure"
        camera = (self.aperture, self.shutter, self.iso)
        has_camera = any(v is not None for v in camera)
        if has_camera and any(v is None for v in camera):
            raise InputError(f"{o}: aperture, shutter and iso go together")
        chosen = [self.ev100 is not None, has_camera, self.auto is not None]
        if sum(chosen) != 1:
            raise InputError(f"{o}: set exactly one of ev100, the camera or auto")
        if self.ev100 is not None:
            check_number(o, "ev100", self.ev100, -20, 30)
        if has_camera:
            check_number(o, "aperture", self.aperture, 0.5, 64)
            check_number(o, "shutter", self.shutter, 1e-6, 60)
            check_number(o, "iso", self.iso, 12, 204800)
        check_number(o, "compensation", self.compensation, -20, 20)

    def manual_ev100(self) -> float | None:
        """EV100 of a manual exposure (compensation applied), None for auto."""
        if self.auto is not None:
            return None
        ev = self.ev100
        if ev is None:
            ev = ev100_from_camera(self.aperture, self.shutter, self.iso)
        return ev - self.compensation


#: ``ExposureParams`` of ``exposure.wgsl``.
EXPOSURE_PARAMS = Struct(
    "ExposureParams",
    [("range", "vec4f"), ("adapt", "vec4f"), ("limits", "vec4f")],
    wgsl=("ember.effects.exposure", "exposure.wgsl"),
)

#: ``ExposureState`` of ``exposure.wgsl``: what survives from frame to frame.
EXPOSURE_STATE = Struct(
    "ExposureState",
    [
        ("ev100", "f32"),
        ("scale", "f32"),
        ("target_ev100", "f32"),
        ("frames", "f32"),
        ("pre", "f32"),
    ],
    uniform=False,
    wgsl=("ember.effects.exposure", "exposure.wgsl"),
)


class ExposureState:
    """The adapted exposure that lives across frames (:data:`EXPOSURE_STATE`
    on the GPU: EV100, scale, target EV100, frames seen, and the pre-exposure
    of the last frame metered). Frames keep it in their
    :class:`~ember.frame.History` under ``"auto_exposure"``; ``frames`` counts
    the frames whose metering has been recorded, on the CPU."""

    def __init__(self, device) -> None:
        dev = device
        self.buffer = dev.create_buffer(
            label="exposure-state",
            size=EXPOSURE_STATE.size,
            usage=wgpu.BufferUsage.STORAGE
            | wgpu.BufferUsage.COPY_SRC
            | wgpu.BufferUsage.COPY_DST,
        )
        self.frames = 0

    def read(self, gpu) -> dict:
        """``{"ev100", "scale", "target_ev100", "frames", "pre"}`` (waits for
        the GPU)."""
        from ...gpu.resources import read_buffer

        raw = read_buffer(gpu, self.buffer, EXPOSURE_STATE.size)
        v = np.frombuffer(raw, EXPOSURE_STATE.dtype)[0]
        return {
            "ev100": float(v["ev100"]),
            "scale": float(v["scale"]),
            "target_ev100": float(v["target_ev100"]),
            "frames": int(v["frames"]),
            "pre": float(v["pre"]),
        }


def _pipelines(f):
    return f.cache.compute_set(
        "exposure",
        load_wgsl("ember.effects.exposure", "exposure.wgsl", {"BINS": BINS}),
        ["texture", "uniform", "storage", "storage", "uniform"],
        ("clear", "histogram", "adapt"),
    )


def add_auto_exposure(
    f,
    hdr,
    auto: AutoExposure,
    state: ExposureState | None = None,
    *,
    compensation: float = 0.0,
    dt: float | None = None,
):
    """Histogram ``hdr`` and adapt the exposure state toward its exposure.

    ``state`` defaults to the frame history's ``"auto_exposure"`` entry, so a
    renderer's frames adapt from one to the next; ``dt`` defaults to the
    frame's ``delta_time``. Returns the handle of the state buffer written this
    frame, whose ``scale`` a display transform multiplies by. The first frame
    jumps to the target; later ones move toward it at the adaptation rates.
    """
    if state is None:
        state = f.history.get("auto_exposure", lambda: ExposureState(f.device))
    dt = f.delta_time if dt is None else dt
    layout, pipes = _pipelines(f)
    params = EXPOSURE_PARAMS.pack(
        range=(
            auto.min_log2,
            auto.max_log2,
            auto.low_percent / 100,
            auto.high_percent / 100,
        ),
        adapt=(auto.speed_up, auto.speed_down, dt, compensation),
        limits=(auto.min_ev100, auto.max_ev100, 1.0 if state.frames == 0 else 0.0, 0),
    )
    state.frames += 1
    name = "exposure-params"
    state_h = f.graph.import_buffer(
        "exposure_state", state.buffer, BufferDesc(size=EXPOSURE_STATE.size)
    )

    def setup(b):
        b.sample(hdr)
        hist = b.write(
            b.create_buffer("luminance_histogram", BufferDesc(size=4 * BINS)), "storage"
        )
        return hist, b.write(state_h, "storage")

    def execute(ctx, res):
        hist, st = res
        ubo = f.uniform(name, params)
        bg = f.bind_group(
            ("exposure", ctx.texture(hdr), ctx.buffer(hist), state.buffer),
            lambda: f.device.create_bind_group(
                layout=layout,
                entries=[
                    {"binding": 0, "resource": ctx.view(hdr)},
                    {"binding": 1, "resource": {"buffer": ubo}},
                    {"binding": 2, "resource": {"buffer": ctx.buffer(hist)}},
                    {"binding": 3, "resource": {"buffer": ctx.buffer(st)}},
                    {"binding": 4, "resource": f.frame_uniforms},
                ],
            ),
        )
        d = ctx.desc(hdr)
        cp = ctx.begin_compute_pass()
        cp.set_bind_group(0, bg)
        cp.set_pipeline(pipes["clear"])
        cp.dispatch_workgroups((BINS + 63) // 64)
        cp.set_pipeline(pipes["histogram"])
        cp.dispatch_workgroups((d.width + 15) // 16, (d.height + 15) // 16)
        cp.set_pipeline(pipes["adapt"])
        cp.dispatch_workgroups(1)
        cp.end()

    _hist, out = f.add_pass("auto_exposure", setup, execute, kind="compute")
    return out


def add_pre_exposure_copy(f, state: ExposureState) -> None:
    """Copy ``state``'s adapted scale into this frame's pre-exposure (the
    frame uniforms' ``camera_pos.w``) on the GPU, before any pass reads it.

    The lit passes then write radiance exposed by the previous frame's
    automatic exposure, which keeps physical units (a sun of 100,000 lux, its
    disc in the billions of cd/m2) inside the rgba16float targets without a
    readback; the meter divides it back out. Add it first, before the lit
    passes, once ``state`` has metered a frame.
    """
    from ...frame.uniforms import FRAME_UNIFORMS

    src = EXPOSURE_STATE["scale"].offset
    dst = FRAME_UNIFORMS["camera_pos"].offset + 12

    def setup(b):
        b.side_effect()

    def execute(ctx, _):
        ctx.encoder.copy_buffer_to_buffer(
            state.buffer, src, f.services.frame_ubo, dst, 4
        )

    f.add_pass("pre_exposure", setup, execute, kind="transfer")


def reference_auto_ev100(
    rgb: np.ndarray, auto: AutoExposure, compensation: float = 0.0
) -> float:
    """The target EV100 the GPU computes, in numpy (float64), same binning."""
    lum = rgb[..., :3].astype(np.float64) @ np.array([0.2126, 0.7152, 0.0722])
    lum = lum.ravel()
    bins = np.zeros(lum.shape, np.int64)
    ok = np.isfinite(lum) & (lum > 0)
    t = (np.log2(lum[ok]) - auto.min_log2) / (auto.max_log2 - auto.min_log2)
    bins[ok] = np.clip(t * (BINS - 2), 0, BINS - 2).astype(np.int64) + 1
    hist = np.bincount(bins, minlength=BINS).astype(np.float64)
    total = hist.sum()
    lo, hi = auto.low_percent / 100 * total, auto.high_percent / 100 * total
    ends = np.cumsum(hist)
    starts = ends - hist
    w = np.clip(np.minimum(ends, hi) - np.maximum(starts, lo), 0, None)
    w[0] = 0.0
    centres = auto.min_log2 + (np.arange(BINS) - 1 + 0.5) / (BINS - 2) * (
        auto.max_log2 - auto.min_log2
    )
    ev = float((w * centres).sum() / w.sum()) + math.log2(100 / K) - compensation
    return float(np.clip(ev, auto.min_ev100, auto.max_ev100))
