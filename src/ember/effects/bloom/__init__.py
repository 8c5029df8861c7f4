"""Bloom: sanitize, bright pass, then a pyramid, a separable Gaussian or an FFT.

Every method starts with one pass that replaces NaN/Inf by 0 (and counts the bad
pixels), so a single broken pixel cannot spread, then takes the bright part of
the image (luminance threshold with a soft knee), spreads it, and composites it
back into the HDR image by ``intensity``:

``"pyramid"``
    Jimenez (SIGGRAPH 2014): a chain of 13-tap downsamples (the first with the
    Karis average against fireflies) and 3x3 tent upsamples accumulated with
    per-level weights.
``"gaussian"``
    The separable Gaussian of the lecture at ``resolution_scale``: a 1-4-6-4-1
    binomial kernel, or a wider kernel from ``blur_sigma``.
``"fft"``
    Convolution with a kernel image by FFT on the GPU: an Airy disk from an
    aperture and three wavelengths by default, or a PNG/EXR kernel.

The composite adds ``intensity * bloom``; with ``energy_conserving`` it replaces
the bright part by its spread copy instead (``hdr + k (bloom - bright)``, which
is ``mix(hdr, bloom, k)`` at threshold 0), so the total light is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import wgpu

from ...errors import InputError
from ...settings import check_number
from ...gpu.shaders import load_wgsl
from ...frame.passes import (
    add_fullscreen_pass,
    compute_pipeline,
    fullscreen_pipeline,
)
from ...frame.context import read_u32
from ...gpu.layout import Struct
from ...graph import BufferDesc, TextureDesc
from .kernels import airy_kernel, load_kernel_image

__all__ = [
    "BLOOM_FORMAT",
    "Bloom",
    "BloomStats",
    "add_bloom",
    "binomial_weights",
    "bloom_kernel",
    "gaussian_weights",
]

#: Default format of the working textures and of the bloomed output.
BLOOM_FORMAT = "rgba16float"
_PKG = "ember.effects.bloom"
_METHODS = ("pyramid", "gaussian", "fft")
_MAX_TAPS = 63  # blur radius limit: 64 weights in the uniform block
_MAX_FFT = 2048  # one line of one channel in 16 KiB of workgroup memory
_PARAM_FLOATS = 16 + 64
# Largest finite value each working format holds; the sanitize pass clamps to it.
_LIMITS = {"rgba16float": "65504.0", "rgba32float": "3.0e38"}


@dataclass(frozen=True, kw_only=True)
class Bloom:
    """Bloom settings; the effect is off when the view holds no ``Bloom``.

    Presets: ``Bloom.NATURAL`` (energy-conserving pyramid, no threshold, like
    Bevy's default), ``Bloom.OLD_SCHOOL`` (additive pyramid over a threshold),
    ``Bloom.SOFT_GAUSSIAN`` (separable Gaussian) and ``Bloom.AIRY`` (FFT
    convolution with a chromatic Airy disk).

    Attributes
    ----------
    method
        ``"pyramid"``, ``"gaussian"`` or ``"fft"``. Default ``"pyramid"``.
    intensity
        Bloom strength, unitless, [0, 10]; at most 1 with ``energy_conserving``.
        Default 0.15.
    threshold
        Luminance (Rec.709, linear scene units) below which pixels do not bloom,
        [0, 65504]. Default 1.0.
    knee
        Soft-knee width as a fraction of ``threshold``, [0, 1]; 0 is a hard cut.
        Default 0.5.
    energy_conserving
        Replace the bright part by its spread copy instead of adding light.
        Default False.
    levels
        Pyramid levels below full resolution, [1, 12]; fewer are used when the
        image is too small to halve that often. Default 6.
    level_weights
        Pyramid: weight of each level, finest first, each >= 0, not all 0,
        normalized to sum 1; None derives them from ``low_frequency_boost``.
        Default None.
    low_frequency_boost
        Pyramid: level ``i`` weighs ``(1 + boost)^i`` before normalization, so
        coarse levels (wide glow) gain weight, [0, 4]. Default 0.5.
    karis_average
        Pyramid: weight the first downsample's boxes by ``1 / (1 + luma)`` to
        suppress fireflies. Default True.
    blur_sigma
        Gaussian: standard deviation in pixels of the blur resolution, [0, 21];
        0 selects the 5-tap binomial 1-4-6-4-1 kernel. Default 0.
    resolution_scale
        Gaussian and FFT: full-resolution pixels per bloom pixel, 1, 2 or 4.
        Default 2 (half resolution).
    kernel
        FFT: path of a PNG (values taken as linear) or EXR kernel image, or None
        for the Airy disk. Default None.
    kernel_size
        FFT, Airy disk: kernel width and height in bloom pixels, odd, [3, 1023].
        Default 63.
    aperture_mm
        FFT, Airy disk: aperture diameter ``D`` in mm, (0, 1000]. Default 1.0.
    focal_mm
        FFT, Airy disk: focal length ``f`` in mm, (0, 10000]. Default 10.0.
    pixel_pitch_um
        FFT, Airy disk: size of one bloom pixel on the sensor in micrometres,
        (0, 1000]. Default 2.0.
    wavelengths_nm
        FFT, Airy disk: wavelengths of R, G, B in nm, each in [300, 1000].
        Default (650, 550, 450).

    Raises
    ------
    ember.errors.InputError
        A ``ValueError`` naming the field and its allowed range.
    """

    method: str = "pyramid"
    intensity: float = 0.15
    threshold: float = 1.0
    knee: float = 0.5
    energy_conserving: bool = False
    levels: int = 6
    level_weights: tuple[float, ...] | None = None
    low_frequency_boost: float = 0.5
    karis_average: bool = True
    blur_sigma: float = 0.0
    resolution_scale: int = 2
    kernel: str | None = None
    kernel_size: int = 63
    aperture_mm: float = 1.0
    focal_mm: float = 10.0
    pixel_pitch_um: float = 2.0
    wavelengths_nm: tuple[float, float, float] = (650.0, 550.0, 450.0)

    NATURAL: ClassVar[Bloom]
    OLD_SCHOOL: ClassVar[Bloom]
    SOFT_GAUSSIAN: ClassVar[Bloom]
    AIRY: ClassVar[Bloom]

    def __post_init__(self) -> None:
        if self.method not in _METHODS:
            raise InputError(
                f"Bloom.method must be one of {_METHODS}, got {self.method!r}"
            )
        check_number(
            "Bloom",
            "intensity",
            self.intensity,
            0.0,
            1.0 if self.energy_conserving else 10.0,
        )
        check_number("Bloom", "threshold", self.threshold, 0.0, 65504.0)
        check_number("Bloom", "knee", self.knee, 0.0, 1.0)
        if not isinstance(self.energy_conserving, bool):
            raise InputError("Bloom.energy_conserving must be a bool")
        if not isinstance(self.karis_average, bool):
            raise InputError("Bloom.karis_average must be a bool")
        check_number("Bloom", "levels", self.levels, 1, 12)
        # Lists (from TOML) are accepted and stored as tuples, keeping it hashable.
        for seq in ("level_weights", "wavelengths_nm"):
            if isinstance(getattr(self, seq), list):
                object.__setattr__(self, seq, tuple(getattr(self, seq)))
        if self.level_weights is not None:
            w = self.level_weights
            if not isinstance(w, tuple) or len(w) != self.levels:
                raise InputError(
                    f"Bloom.level_weights must be a tuple of {self.levels} floats "
                    f"(one per level), got {w!r}"
                )
            for i, v in enumerate(w):
                check_number("Bloom", f"level_weights[{i}]", v, 0.0, 1e6)
            if sum(w) <= 0:
                raise InputError("Bloom.level_weights must not all be 0")
        check_number("Bloom", "low_frequency_boost", self.low_frequency_boost, 0.0, 4.0)
        check_number("Bloom", "blur_sigma", self.blur_sigma, 0.0, 21.0)
        if self.resolution_scale not in (1, 2, 4) or isinstance(
            self.resolution_scale, bool
        ):
            raise InputError(
                f"Bloom.resolution_scale must be 1, 2 or 4, got "
                f"{self.resolution_scale!r}"
            )
        if self.kernel is not None and not isinstance(self.kernel, (str, Path)):
            raise InputError(
                f"Bloom.kernel must be a path or None, got {self.kernel!r}"
            )
        check_number("Bloom", "kernel_size", self.kernel_size, 3, 1023)
        if self.kernel_size % 2 == 0:
            raise InputError(f"Bloom.kernel_size must be odd, got {self.kernel_size}")
        check_number(
            "Bloom", "aperture_mm", self.aperture_mm, 0.0, 1000.0, lo_open=True
        )
        check_number("Bloom", "focal_mm", self.focal_mm, 0.0, 10000.0, lo_open=True)
        check_number(
            "Bloom", "pixel_pitch_um", self.pixel_pitch_um, 0.0, 1000.0, lo_open=True
        )
        wl = self.wavelengths_nm
        if not isinstance(wl, tuple) or len(wl) != 3:
            raise InputError(f"Bloom.wavelengths_nm must be 3 floats, got {wl!r}")
        for i, v in enumerate(wl):
            check_number("Bloom", f"wavelengths_nm[{i}]", v, 300.0, 1000.0)

    def weights(self, levels: int | None = None) -> np.ndarray:
        """Per-level pyramid weights for ``levels`` levels, summing to 1."""
        n = self.levels if levels is None else levels
        if self.level_weights is not None:
            w = np.asarray(self.level_weights[:n], np.float64)
            if w.sum() <= 0:
                w = np.ones(n)
        else:
            w = (1.0 + self.low_frequency_boost) ** np.arange(n, dtype=np.float64)
        return w / w.sum()


Bloom.NATURAL = Bloom(
    intensity=0.15, threshold=0.0, knee=0.0, energy_conserving=True,
    low_frequency_boost=0.7,
)  # fmt: skip
Bloom.OLD_SCHOOL = Bloom(intensity=0.05, threshold=0.6, knee=0.2)
Bloom.SOFT_GAUSSIAN = Bloom(method="gaussian", intensity=0.3, blur_sigma=6.0)
Bloom.AIRY = Bloom(method="fft", intensity=0.5, threshold=1.0, knee=0.2)


class BloomStats:
    """What the bloom passes report once the GPU work has run.

    Attributes
    ----------
    nonfinite_pixels : int
        Pixels of the input holding NaN or Inf in any channel (set to 0 before
        blooming). Reading it waits for the frame's GPU work.
    """

    def __init__(self) -> None:
        self._reader = None
        self._value: int | None = None

    @property
    def nonfinite_pixels(self) -> int:
        if self._value is None:
            if self._reader is None:
                raise InputError("BloomStats: no bloom pass has recorded into it yet")
            self._value = self._reader()
        return self._value


# -- weights -------------------------------------------------------------------


def binomial_weights() -> np.ndarray:
    """The 5-tap binomial kernel 1-4-6-4-1 / 16, as one-sided weights w[0..2]."""
    return np.array([6.0, 4.0, 1.0]) / 16.0


def gaussian_weights(sigma: float) -> np.ndarray:
    """One-sided weights ``w[0..r]`` of a normalized Gaussian, ``r = ceil(3 sigma)``.

    ``sigma == 0`` gives :func:`binomial_weights`. Weights are the normal
    density at integer offsets, normalized so the full kernel sums to 1.
    """
    if sigma <= 0:
        return binomial_weights()
    r = min(_MAX_TAPS, max(1, math.ceil(3.0 * sigma)))
    x = np.arange(r + 1, dtype=np.float64)
    w = np.exp(-0.5 * (x / sigma) ** 2)
    return w / (w[0] + 2.0 * w[1:].sum())


def bloom_kernel(settings: Bloom) -> np.ndarray:
    """The FFT bloom's ``(H, W, 3)`` kernel, unit sum per channel."""
    if settings.kernel is not None:
        k = load_kernel_image(settings.kernel)
        if max(k.shape[:2]) > _MAX_FFT // 2:
            raise InputError(
                f"bloom kernel {settings.kernel}: {k.shape[1]}x{k.shape[0]} is "
                f"larger than {_MAX_FFT // 2} pixels"
            )
        return k
    return airy_kernel(
        settings.kernel_size,
        aperture_mm=settings.aperture_mm,
        focal_mm=settings.focal_mm,
        pixel_pitch_um=settings.pixel_pitch_um,
        wavelengths_nm=settings.wavelengths_nm,
    )


# -- GPU objects -----------------------------------------------------------------


def _render_pipeline(f, entry: str, fmt: str, tent: bool = False):
    # TENT only changes fs_composite; the other entries share one variant.
    tent = tent and entry == "fs_composite"
    return fullscreen_pipeline(
        f,
        (entry, fmt, tent),
        code=lambda: load_wgsl(_PKG, "bloom.wgsl", {"TENT": tent}),
        label=f"bloom-{entry}",
        entry=entry,
        targets=[fmt],
    )


def _compute_pipeline(f, file: str, entry: str, values: dict | None = None):
    return compute_pipeline(
        f,
        (file, tuple(sorted((values or {}).items()))),
        code=lambda: load_wgsl(_PKG, file, values),
        label=f"bloom-{entry}",
        entry=entry,
    )


def _counter(f):
    return f.cache.get(
        ("bloom-nonfinite-counter",),
        lambda: f.device.create_buffer(
            label="bloom-nonfinite-counter",
            size=16,
            usage=wgpu.BufferUsage.STORAGE
            | wgpu.BufferUsage.COPY_SRC
            | wgpu.BufferUsage.COPY_DST,
        ),
    )


#: ``BloomParams`` of ``bloom.wgsl``.
BLOOM_PARAMS = Struct(
    "BloomParams",
    [
        ("texel", "vec4f"),
        ("bright", "vec4f"),
        ("mix", "vec4f"),
        ("blur", "vec4f"),
        ("weights", "array<vec4f, 16>"),
    ],
    wgsl=(_PKG, "bloom.wgsl"),
)

#: ``FftParams`` of ``fft_io.wgsl``.
FFT_PARAMS = Struct(
    "FftParams",
    [("size", "vec4u"), ("scale", "vec4u"), ("bright", "vec4f")],
    wgsl=(_PKG, "fft_io.wgsl"),
)


def _params(
    texel_a=(0.0, 0.0),
    texel_b=(0.0, 0.0),
    bright=(0.0, 0.0, 0.0, 1.0),
    mix=(0.0, 0.0, 0.0, 1.0),
    blur=(0.0, 0.0, 0.0, 0.0),
    weights=None,
) -> np.ndarray:
    p = BLOOM_PARAMS.pack(texel=(*texel_a, *texel_b), bright=bright, mix=mix, blur=blur)
    if weights is not None:
        p["weights"].reshape(-1)[: len(weights)] = weights
    return p


def _fullscreen_pass(
    f,
    name: str,
    entry: str,
    size,
    a,
    b,
    params: np.ndarray,
    sampler: bool,
    fmt,
    tent: bool = False,
):
    """One full-screen pass writing a new ``size`` texture from ``a`` (and ``b``)."""
    w, h = size
    bindings = {0: a, 2: params}
    if entry in ("fs_downsample", "fs_prefilter", "fs_composite"):
        # the bright pass exposes its threshold by the frame's pre-exposure
        bindings[4] = f.frame_uniforms
    if sampler:
        bindings[1] = f.sampler("linear")
    if b is not None:
        bindings[3] = b
    return add_fullscreen_pass(
        f,
        name,
        pipeline=lambda: _render_pipeline(f, entry, fmt, tent),
        output=TextureDesc(width=w, height=h, format=fmt),
        bindings=bindings,
    )


# -- passes ----------------------------------------------------------------------


def _add_sanitize(f, hdr, name: str, stats: BloomStats | None, fmt: str):
    d = f.desc(hdr)
    w, h = d.width, d.height
    counter = _counter(f)
    staging = f.staging_buffer(f"{name}-nonfinite", 4)
    counter_h = f.graph.import_buffer(
        f"{name}_nonfinite_count", counter, BufferDesc(size=16)
    )

    def setup(b):
        b.read(hdr, "sampled")
        b.write(counter_h, "storage")
        return b.write(
            b.create_texture(
                f"{name}_source", TextureDesc(width=w, height=h, format=fmt)
            ),
            "storage",
        )

    def execute(ctx, out):
        pipe = _compute_pipeline(
            f,
            "sanitize.wgsl",
            "cs_sanitize",
            {"FORMAT": fmt, "LIMIT": _LIMITS[fmt]},
        )
        src = ctx.texture(hdr)
        dst = ctx.texture(out)
        bg = f.bind_group(
            (f"{name}-sanitize", pipe, src, dst, counter),
            lambda: f.device.create_bind_group(
                layout=pipe.get_bind_group_layout(0),
                entries=[
                    {"binding": 0, "resource": ctx.view(hdr)},
                    {"binding": 1, "resource": ctx.view(out)},
                    {"binding": 2, "resource": {"buffer": counter}},
                ],
            ),
        )
        ctx.encoder.clear_buffer(counter, 0, 16)
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, bg)
        cp.dispatch_workgroups((w + 7) // 8, (h + 7) // 8)
        cp.end()
        ctx.encoder.copy_buffer_to_buffer(counter, 0, staging, 0, 4)

    out = f.add_pass(f"{name}_sanitize", setup, execute, kind="compute")

    def read() -> int:
        return int(read_u32(staging)[0])

    holder = stats if stats is not None else BloomStats()
    holder._reader = read
    holder._value = None
    f.after_frame(lambda: {"nonfinite_pixels": holder.nonfinite_pixels})
    return out


def _bright(settings: Bloom) -> tuple[float, float]:
    return float(settings.threshold), float(settings.knee * settings.threshold)


def _add_pyramid(f, src, settings: Bloom, name: str, fmt: str):
    d = f.desc(src)
    w, h = d.width, d.height
    sizes = []
    cw, ch = w, h
    for _ in range(settings.levels):
        if cw < 2 and ch < 2:
            break
        cw, ch = max(1, cw // 2), max(1, ch // 2)
        sizes.append((cw, ch))
    if not sizes:
        sizes = [(1, 1)]
    n = len(sizes)
    weights = settings.weights(n)
    t, knee = _bright(settings)
    downs = []
    prev, prev_size = src, (w, h)
    for i, size in enumerate(sizes):
        first = i == 0
        p = _params(
            texel_a=(1.0 / prev_size[0], 1.0 / prev_size[1]),
            texel_b=(1.0 / size[0], 1.0 / size[1]),
            bright=(t, knee, 1.0 if first else 0.0, 1.0),
            blur=(0, 0, 0, 1.0 if first and settings.karis_average else 0.0),
        )
        prev = _fullscreen_pass(
            f, f"{name}_down_{i}", "fs_downsample", size, prev, None, p, True, fmt
        )
        prev_size = size
        downs.append(prev)
    # Accumulate from the coarsest level up: up_i = w_i down_i + tent(up_{i+1}).
    acc, acc_size, acc_scale = downs[-1], sizes[-1], float(weights[-1])
    for i in range(n - 2, -1, -1):
        p = _params(
            texel_a=(1.0 / sizes[i][0], 1.0 / sizes[i][1]),
            texel_b=(1.0 / acc_size[0], 1.0 / acc_size[1]),
            mix=(float(weights[i]), 0.0, 0.0, acc_scale),
        )
        acc = _fullscreen_pass(
            f,
            f"{name}_up_{i}",
            "fs_upsample",
            sizes[i],
            downs[i],
            acc,
            p,
            True,
            fmt,
        )
        acc_size, acc_scale = sizes[i], 1.0
    return acc, acc_size, acc_scale


def _bloom_size(f, src, scale: int) -> tuple[int, int]:
    d = f.desc(src)
    return (d.width + scale - 1) // scale, (d.height + scale - 1) // scale


def _add_gaussian(f, src, settings: Bloom, name: str, fmt: str):
    s = settings.resolution_scale
    size = _bloom_size(f, src, s)
    t, knee = _bright(settings)
    pre = _fullscreen_pass(
        f,
        f"{name}_prefilter",
        "fs_prefilter",
        size,
        src,
        None,
        _params(bright=(t, knee, 0.0, float(s))),
        False,
        fmt,
    )
    wts = gaussian_weights(settings.blur_sigma)
    r = len(wts) - 1
    out = pre
    for axis, d in (("h", (1.0, 0.0)), ("v", (0.0, 1.0))):
        p = _params(blur=(*d, float(r), 0.0), weights=wts)
        out = _fullscreen_pass(
            f, f"{name}_blur_{axis}", "fs_blur", size, out, None, p, False, fmt
        )
    return out, size


def _next_pow2(n: int) -> int:
    return 1 << max(1, (n - 1).bit_length())


def _spectrum(f, settings: Bloom, nw: int, nh: int):
    if settings.kernel is not None:
        p = Path(settings.kernel)
        ident = ("file", str(p.resolve()), p.stat().st_mtime_ns if p.exists() else 0)
    else:
        ident = (
            "airy",
            settings.kernel_size,
            settings.aperture_mm,
            settings.focal_mm,
            settings.pixel_pitch_um,
            settings.wavelengths_nm,
        )

    def build():
        k = bloom_kernel(settings)
        kh, kw = k.shape[:2]
        pad = np.zeros((nh, nw, 3), np.float64)
        pad[:kh, :kw] = k
        # The kernel's centre goes to the origin: circular convolution then
        # matches a centred ("same") linear convolution.
        pad = np.roll(pad, (-(kh // 2), -(kw // 2)), axis=(0, 1))
        spec = np.fft.fft2(pad, axes=(0, 1)) / (nw * nh)
        packed = np.empty((nh, nw, 3, 2), np.float32)
        packed[..., 0] = spec.real
        packed[..., 1] = spec.imag
        buf = f.device.create_buffer_with_data(
            label="bloom-kernel-spectrum",
            data=packed.tobytes(),
            usage=wgpu.BufferUsage.STORAGE,
        )
        return buf, (kh, kw)

    return f.cache.get(("bloom-spectrum", nw, nh, ident), build)


def _twiddles(f, n: int):
    """``exp(-2 pi i j / n)`` for ``j < n / 2``, computed in float64, cached."""

    def build():
        j = np.arange(n // 2, dtype=np.float64)
        w = np.exp(-2j * np.pi * j / n)
        data = np.stack([w.real, w.imag], -1).astype(np.float32)
        return f.device.create_buffer_with_data(
            label=f"bloom-twiddles-{n}",
            data=data.tobytes(),
            usage=wgpu.BufferUsage.STORAGE,
        )

    return f.cache.get(("bloom-twiddles", n), build)


def _add_fft(f, src, settings: Bloom, name: str, fmt: str):
    s = settings.resolution_scale
    bw, bh = _bloom_size(f, src, s)
    spec_probe = bloom_kernel(settings) if settings.kernel is not None else None
    if spec_probe is not None:
        kh, kw = spec_probe.shape[:2]
    else:
        kh = kw = settings.kernel_size
    nw = _next_pow2(max(bw + kw // 2, kw))
    nh = _next_pow2(max(bh + kh // 2, kh))
    if nw > _MAX_FFT or nh > _MAX_FFT:
        raise InputError(
            f"Bloom FFT size {nw}x{nh} exceeds {_MAX_FFT}: raise "
            f"Bloom.resolution_scale (now {s}) or lower Bloom.kernel_size"
        )
    spectrum, _ = _spectrum(f, settings, nw, nh)
    spec_h = f.graph.import_buffer(
        f"{name}_kernel_spectrum", spectrum, BufferDesc(size=nw * nh * 24)
    )
    t, knee = _bright(settings)
    params = FFT_PARAMS.pack(
        size=(bw, bh, nw, nh), scale=(s, 0, 0, 0), bright=(t, knee, 0, 0)
    )
    pname = f"{name}-fft-params"

    def ubo():
        return f.uniform(pname, params)

    def pack_setup(b):
        b.sample(src)
        return b.write(
            b.create_buffer(f"{name}_fft_data", BufferDesc(size=nw * nh * 24)),
            "storage",
        )

    def pack_exec(ctx, data):
        pipe = _compute_pipeline(f, "fft_io.wgsl", "cs_pack", {"FORMAT": fmt})
        buf, tex, u = ctx.buffer(data), ctx.texture(src), ubo()
        bg = f.bind_group(
            (f"{name}-pack", pipe, tex, buf, u),
            lambda: f.device.create_bind_group(
                layout=pipe.get_bind_group_layout(0),
                entries=[
                    {"binding": 0, "resource": ctx.view(src)},
                    {"binding": 1, "resource": {"buffer": buf}},
                    {"binding": 2, "resource": {"buffer": u}},
                    {"binding": 5, "resource": f.frame_uniforms},
                ],
            ),
        )
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, bg)
        cp.dispatch_workgroups((nw + 7) // 8, (nh + 7) // 8)
        cp.end()

    data = f.add_pass(f"{name}_fft_pack", pack_setup, pack_exec, kind="compute")

    # WebGPU guarantees 16 KiB of workgroup storage; many devices give 32 KiB.
    shared_bytes = int(f.device.limits.get("max-compute-workgroup-storage-size", 16384))

    def lines(
        data, label: str, n: int, stride: int, line_stride: int, count: int, sign
    ):
        values = {
            "N": n,
            "LOG2N": n.bit_length() - 1,
            "STRIDE": stride,
            "LINE_STRIDE": line_stride,
            "WG": min(256, n // 2),
            "SIGN": "-1.0" if sign < 0 else "1.0",
            # Three channels of vec2f per element share the stages when they fit.
            "ALL_CHANNELS": n * 24 <= shared_bytes,
        }

        def setup(b):
            return b.write(data, "storage")

        def execute(ctx, out):
            pipe = _compute_pipeline(f, "fft.wgsl", "cs_fft", values)
            buf, tw = ctx.buffer(out), _twiddles(f, n)
            bg = f.bind_group(
                (f"{name}-fft", pipe, buf, tw),
                lambda: f.device.create_bind_group(
                    layout=pipe.get_bind_group_layout(0),
                    entries=[
                        {"binding": 0, "resource": {"buffer": buf}},
                        {"binding": 1, "resource": {"buffer": tw}},
                    ],
                ),
            )
            cp = ctx.begin_compute_pass()
            cp.set_pipeline(pipe)
            cp.set_bind_group(0, bg)
            cp.dispatch_workgroups(count)
            cp.end()

        return f.add_pass(f"{name}_fft_{label}", setup, execute, kind="compute")

    data = lines(data, "rows", nw, 1, nw, bh, -1)
    data = lines(data, "cols", nh, nw, 1, nw, -1)

    def mul_setup(b):
        b.read(spec_h, "storage")
        return b.write(data, "storage")

    def mul_exec(ctx, out):
        pipe = _compute_pipeline(f, "fft_io.wgsl", "cs_multiply", {"FORMAT": fmt})
        buf, u = ctx.buffer(out), ubo()
        bg = f.bind_group(
            (f"{name}-multiply", pipe, buf, spectrum, u),
            lambda: f.device.create_bind_group(
                layout=pipe.get_bind_group_layout(0),
                entries=[
                    {"binding": 1, "resource": {"buffer": buf}},
                    {"binding": 2, "resource": {"buffer": u}},
                    {"binding": 3, "resource": {"buffer": spectrum}},
                ],
            ),
        )
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, bg)
        cp.dispatch_workgroups((nw * nh + 255) // 256)
        cp.end()

    data = f.add_pass(f"{name}_fft_multiply", mul_setup, mul_exec, kind="compute")
    data = lines(data, "cols_inverse", nh, nw, 1, nw, 1)
    data = lines(data, "rows_inverse", nw, 1, nw, bh, 1)

    def res_setup(b):
        b.read(data, "storage")
        return b.write(
            b.create_texture(
                f"{name}_fft_result",
                TextureDesc(width=bw, height=bh, format=fmt),
            ),
            "storage",
        )

    def res_exec(ctx, out):
        pipe = _compute_pipeline(f, "fft_io.wgsl", "cs_resolve", {"FORMAT": fmt})
        buf, tex, u = ctx.buffer(data), ctx.texture(out), ubo()
        bg = f.bind_group(
            (f"{name}-resolve", pipe, buf, tex, u),
            lambda: f.device.create_bind_group(
                layout=pipe.get_bind_group_layout(0),
                entries=[
                    {"binding": 1, "resource": {"buffer": buf}},
                    {"binding": 2, "resource": {"buffer": u}},
                    {"binding": 4, "resource": ctx.view(out)},
                ],
            ),
        )
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, bg)
        cp.dispatch_workgroups((bw + 7) // 8, (bh + 7) // 8)
        cp.end()

    out = f.add_pass(f"{name}_fft_resolve", res_setup, res_exec, kind="compute")
    return out, (bw, bh)


def add_bloom(
    f,
    hdr,
    settings: Bloom,
    *,
    stats: BloomStats | None = None,
    name: str = "bloom",
    working_format: str = BLOOM_FORMAT,
):
    """Add the bloom passes; return the bloomed HDR image.

    Parameters
    ----------
    f : ember.frame.FrameContext
    hdr : TextureHandle
        Scene-linear HDR image (any float format).
    settings : Bloom
    stats : BloomStats, optional
        Receives the count of NaN/Inf pixels once the frame has run; the count is
        also merged into the renderer's frame stats as ``"nonfinite_pixels"``.
    name : str
        Prefix of the pass and resource names.
    working_format : {"rgba16float", "rgba32float"}
        Format of the intermediate textures and of the output. ``rgba32float``
        (for references and tests) needs the device feature float32-filterable.

    Returns
    -------
    TextureHandle
        The composited image in ``working_format``, the size of ``hdr`` (any
        size: the passes take their sizes from it).
    """
    if not isinstance(settings, Bloom):
        raise InputError(
            f"bloom settings must be a Bloom, got {type(settings).__name__}"
        )
    fmt = working_format
    if fmt not in _LIMITS:
        raise InputError(
            f"bloom working_format must be one of {sorted(_LIMITS)}, got {fmt!r}"
        )
    if fmt == "rgba32float" and "float32-filterable" not in f.gpu.features:
        raise InputError(
            f"bloom working_format rgba32float needs float32-filterable, which "
            f"{f.gpu.name} lacks"
        )
    d = f.desc(hdr)
    w, h = d.width, d.height
    src = _add_sanitize(f, hdr, name, stats, fmt)
    tent = settings.method == "pyramid"  # the composite's tent upsample
    if tent:
        bloom, _, scale = _add_pyramid(f, src, settings, name, fmt)
    elif settings.method == "gaussian":
        bloom, _ = _add_gaussian(f, src, settings, name, fmt)
        scale = 1.0
    else:
        bloom, _ = _add_fft(f, src, settings, name, fmt)
        scale = 1.0
    t, knee = _bright(settings)
    p = _params(
        texel_a=(1.0 / w, 1.0 / h),
        texel_b=(0.0, 0.0),
        bright=(t, knee, 0.0, 1.0),
        mix=(
            float(settings.intensity),
            1.0 if settings.energy_conserving else 0.0,
            0.0,
            scale,
        ),
    )
    if tent:
        desc_size = _pyramid_top_size(w, h)
        p["texel"][0, 2:4] = (1.0 / desc_size[0], 1.0 / desc_size[1])
    return _fullscreen_pass(
        f,
        f"{name}_composite",
        "fs_composite",
        (w, h),
        src,
        bloom,
        p,
        True,
        fmt,
        tent=tent,
    )


def _pyramid_top_size(w: int, h: int) -> tuple[int, int]:
    return max(1, w // 2), max(1, h // 2)
