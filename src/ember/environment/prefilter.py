"""Prefiltering an environment map on the GPU for image-based lighting.

The equirect becomes a cube (``equirect_to_cube.wgsl``), a mip chain of that
cube is the source of every filter (``downsample.wgsl``), the radiance cube's
mip ``m`` holds the GGX-prefiltered radiance for perceptual roughness
``m / (mip_count - 1)`` (``prefilter.wgsl``) and a small cube holds the
irradiance over pi (``irradiance.wgsl``). A map read from a file (an array) is
kept in a disk cache (:mod:`ember.environment.cache`); a map already on the GPU
(the procedural sky) is filtered where it is, without a readback, and can be
filtered again into the same textures when it changes.

Layout and costs, measured on lavapipe (2 cores): see README.md, "Environment
lighting: preprocessing".
"""

from __future__ import annotations

import hashlib
import logging
import math
from dataclasses import dataclass

import numpy as np
import wgpu

from ..errors import InputError
from ..gpu.layout import Struct
from ..gpu.resources import PipelineCache
from ..gpu.shaders import load_wgsl
from .equirect import equirect_from_array

log = logging.getLogger("ember")

__all__ = [
    "ALGORITHM_VERSION",
    "IRRADIANCE_SIZE",
    "EnvironmentMaps",
    "PrefilterStats",
    "mip_count_for",
    "prefilter_environment",
    "stats",
]

_PKG = "ember.environment"

#: Changes whenever the filters change what they write: part of the disk
#: cache's key, so an old cache file is never taken for a new result.
ALGORITHM_VERSION = 1
#: Face size of the irradiance cube. Irradiance is smooth (a cosine lobe
#: convolution), so 32 x 32 faces read bilinearly are far inside the 1% bar.
IRRADIANCE_SIZE = 32
#: Face size of the source mip the irradiance integrates over (or the map's own
#: size if smaller): every texel of it, 6 x 32 x 32, for every output texel.
IRRADIANCE_SOURCE = 32
#: GGX samples per texel of prefiltered mip m (m >= 1; one pipeline each).
#: Measured on the Venice sunset map at size 256 against the texel sum of
#: ember.reference.environment: 1024 samples on every mip keep the mean error
#: under 1%, but mip 1 (a quarter of the cube's texels) then takes three
#: quarters of the time. Its lobe is narrow, so 256 samples there and 512 on
#: mip 2 do nearly as well (mean error 0.5% instead of 0.2% at roughness 0.2,
#: the worst texel 2.3% instead of 9%) in under half the time.
PREFILTER_SAMPLES = {1: 256, 2: 512}
#: Samples per texel on the mips after those.
PREFILTER_SAMPLES_ROUGH = 1024
#: Filtered importance sampling's lod bias. Colbert and Krivanek add 1 to hide
#: the sample pattern when samples are few; with 1024 samples no bias was the
#: most accurate (a bias of 1 raised every mip's mean error by 0.2-1% at size 128).
LOD_BIAS = 0.0
#: The last radiance mip is this many texels a side: at 4 x 4 a face is too
#: coarse for the broad lobes (2.4% mean error at roughness 1, against 1.0% at
#: 8 x 8).
SMALLEST_MIP = 8

_FORMAT = "rgba16float"
_INPUT_FORMATS = ("rgba16float", "rgba32float")

CUBE_PARAMS = Struct(
    "CubeParams", [("size", "vec4u")], wgsl=(_PKG, "equirect_to_cube.wgsl")
)
PREFILTER_PARAMS = Struct(
    "PrefilterParams",
    [("lobe", "vec4f"), ("face", "vec4u")],
    wgsl=(_PKG, "prefilter.wgsl"),
)


@dataclass
class PrefilterStats:
    """Counters of what :func:`prefilter_environment` did in this process."""

    #: GPU prefilters run (cache misses and GPU-texture inputs).
    prefilter_runs: int = 0
    #: Maps uploaded from the disk cache instead.
    cache_hits: int = 0
    #: Cache files written.
    cache_writes: int = 0
    #: Cache files found corrupt or unreadable and discarded.
    cache_discards: int = 0

    def reset(self) -> None:
        """Zero every counter."""
        self.prefilter_runs = self.cache_hits = 0
        self.cache_writes = self.cache_discards = 0


#: This process's counters.
stats = PrefilterStats()


def mip_count_for(size: int) -> int:
    """Mips of a radiance cube of face ``size``: down to 8 x 8 texels."""
    return int(math.log2(size)) - int(math.log2(SMALLEST_MIP)) + 1


@dataclass(eq=False)
class EnvironmentMaps:
    """The prefiltered maps of one environment, on the GPU.

    Attributes
    ----------
    radiance
        Texture ``size x size`` with 6 array layers (+X, -X, +Y, -Y, +Z, -Z),
        rgba16float, ``mip_count`` mips. Mip ``m`` holds the GGX-prefiltered
        radiance for perceptual roughness ``m / (mip_count - 1)`` (a linear
        mapping; mip 0 is the map itself, roughness 0), so a shader samples
        ``textureSampleLevel(radiance_view, s, r, roughness * (mip_count - 1))``.
    radiance_view
        Its cube view over all mips.
    mip_count
        Number of mips, down to 8 x 8 texels (6 at size 256).
    irradiance
        Cube texture (6 layers of ``IRRADIANCE_SIZE`` squared, rgba16float)
        holding E(n) / pi: a Lambert surface of albedo rho reflects
        ``rho * textureSampleLevel(irradiance_view, s, n, 0)``.
    irradiance_view
        Its cube view.
    size
        Face size of mip 0.
    source_key
        The disk-cache key of the map (a content hash and the settings), or
        ``gpu-texture:...`` for a map given as a GPU texture.
    """

    radiance: object
    radiance_view: object
    mip_count: int
    irradiance: object
    irradiance_view: object
    size: int
    source_key: str

    def lod(self, roughness: float) -> float:
        """The radiance mip level (fractional) for a perceptual roughness."""
        return min(max(float(roughness), 0.0), 1.0) * (self.mip_count - 1)

    def destroy(self) -> None:
        """Free the textures now instead of at garbage collection."""
        self.radiance.destroy()
        self.irradiance.destroy()


class _EnvironmentGpu:
    """Per-device state: pipelines, the sampler and scratch source chains."""

    def __init__(self, ctx) -> None:
        self.ctx = ctx
        self.cache = PipelineCache(ctx)
        self.sampler = ctx.device.create_sampler(
            label="environment-trilinear",
            mag_filter="linear",
            min_filter="linear",
            mipmap_filter="linear",
            address_mode_u="clamp-to-edge",
            address_mode_v="clamp-to-edge",
            address_mode_w="clamp-to-edge",
        )
        self.sources: dict[int, object] = {}
        self.dfg: dict[int, tuple] = {}

    def source(self, size: int):
        """The source chain of face ``size`` (down to 1 x 1), kept for re-use."""
        tex = self.sources.get(size)
        if tex is None:
            tex = self.ctx.device.create_texture(
                label=f"environment-source-{size}",
                size=(size, size, 6),
                format=_FORMAT,
                mip_level_count=int(math.log2(size)) + 1,
                usage=wgpu.TextureUsage.TEXTURE_BINDING
                | wgpu.TextureUsage.STORAGE_BINDING
                | wgpu.TextureUsage.COPY_SRC,
            )
            self.sources[size] = tex
        return tex


def gpu_state(ctx) -> _EnvironmentGpu:
    """The environment passes' per-device state (created on first use)."""
    st = ctx._caches.get("environment")
    if st is None:
        st = ctx._caches["environment"] = _EnvironmentGpu(ctx)
    return st


def _storage(view_dimension: str = "2d-array") -> dict:
    return {
        "storage_texture": {
            "access": "write-only",
            "format": _FORMAT,
            "view_dimension": view_dimension,
        }
    }


def _texture(view_dimension: str, sample_type: str = "unfilterable-float") -> dict:
    return {"texture": {"sample_type": sample_type, "view_dimension": view_dimension}}


def _mip_view(tex, mip: int, dimension: str = "2d-array"):
    return tex.create_view(
        dimension=dimension,
        base_mip_level=mip,
        mip_level_count=1,
        base_array_layer=0,
        array_layer_count=6,
    )


def _groups(n: int) -> int:
    return (n + 7) // 8


def _new_maps(ctx, size: int, key: str) -> EnvironmentMaps:
    dev = ctx.device
    usage = (
        wgpu.TextureUsage.TEXTURE_BINDING
        | wgpu.TextureUsage.STORAGE_BINDING
        | wgpu.TextureUsage.COPY_DST
        | wgpu.TextureUsage.COPY_SRC
    )
    mips = mip_count_for(size)
    rad = dev.create_texture(
        label="environment-radiance",
        size=(size, size, 6),
        format=_FORMAT,
        mip_level_count=mips,
        usage=usage,
    )
    irr = dev.create_texture(
        label="environment-irradiance",
        size=(IRRADIANCE_SIZE, IRRADIANCE_SIZE, 6),
        format=_FORMAT,
        usage=usage,
    )
    return EnvironmentMaps(
        radiance=rad,
        radiance_view=rad.create_view(dimension="cube"),
        mip_count=mips,
        irradiance=irr,
        irradiance_view=irr.create_view(dimension="cube"),
        size=size,
        source_key=key,
    )


def _check_size(size) -> int:
    if isinstance(size, bool) or not isinstance(size, int):
        raise InputError(f"environment size must be an integer, got {size!r}")
    if size < 16 or size > 2048 or size & (size - 1):
        raise InputError(
            f"environment size must be a power of two in [16, 2048], got {size}"
        )
    return size


def _fit_to_device(ctx, a: np.ndarray, name: str) -> np.ndarray:
    """Halve a map wider than the device's largest texture until it fits."""
    limit = ctx.max_texture_2d
    while a.shape[1] > limit or a.shape[0] > limit:
        h, w = a.shape[0] // 2 * 2, a.shape[1] // 2 * 2
        log.warning(
            "%s: %dx%d is larger than this GPU's largest texture (%d); halved",
            name,
            a.shape[1],
            a.shape[0],
            limit,
        )
        a = a[:h, :w].reshape(h // 2, 2, w // 2, 2, 3).mean(axis=(1, 3))
    return np.ascontiguousarray(a, np.float32)


def _upload_equirect(ctx, a: np.ndarray):
    from ..gpu.resources import upload_texture

    h, w = a.shape[:2]
    rgba = np.ones((h, w, 4), np.float16)
    rgba[..., :3] = a
    return upload_texture(ctx.device, rgba, "rgba16float", "environment-equirect")


def _check_texture(tex) -> tuple[int, int]:
    fmt = str(getattr(tex, "format", ""))
    dim = str(getattr(tex, "dimension", ""))
    if dim != "2d" or fmt not in _INPUT_FORMATS:
        raise InputError(
            f"environment texture {getattr(tex, 'label', '') or ''!r}: an equirect "
            f"texture must be 2d rgba16float or rgba32float, got {dim} {fmt}"
        )
    if not tex.usage & wgpu.TextureUsage.TEXTURE_BINDING:
        raise InputError(
            f"environment texture {tex.label!r}: needs TEXTURE_BINDING usage"
        )
    w, h, _ = tex.size
    return w, h


def array_key(a: np.ndarray, size: int) -> str:
    """The cache key of a checked equirect: its content hash and the settings
    that change the result."""
    h = hashlib.sha256()
    h.update(f"{a.shape}{a.dtype}".encode())
    h.update(memoryview(np.ascontiguousarray(a)).cast("B"))
    return f"{h.hexdigest()[:40]}-s{size}-i{IRRADIANCE_SIZE}-v{ALGORITHM_VERSION}"


#: Cube sizes from which a prefilter shows its progress on the terminal: on a
#: software adapter a 512 cube takes about 5 s, 1024 about 20 s, 2048 over a
#: minute (most of it the first radiance mips).
PROGRESS_FROM_SIZE = 512


def _radiance_work(size: int, mip_count: int) -> list[int]:
    """Texel-samples of each radiance mip's filter (mips 1 ..)."""
    return [
        6 * (size >> m) ** 2 * PREFILTER_SAMPLES.get(m, PREFILTER_SAMPLES_ROUGH)
        for m in range(1, mip_count)
    ]


class _Progress:
    """Submits the filter mip by mip and waits for each, with a bar."""

    def __init__(self, ctx, maps: EnvironmentMaps) -> None:
        from tqdm import tqdm

        self.ctx = ctx
        self.work = _radiance_work(maps.size, maps.mip_count)
        self.bar = tqdm(
            total=sum(self.work),
            desc=f"environment prefilter {maps.size}",
            unit=" samples",
            unit_scale=True,
            leave=False,
            mininterval=0.5,
        )

    def step(self, encoder, mip: int, part: float = 1.0):
        """Submit ``encoder``, wait for the GPU and advance by ``part`` of
        ``mip``'s work; returns a new encoder."""
        dev = self.ctx.device
        fence = dev.create_buffer(
            size=4, usage=wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.MAP_READ
        )
        encoder.clear_buffer(fence, 0, 4)
        dev.queue.submit([encoder.finish()])
        fence.map_sync(wgpu.MapMode.READ)  # done once every earlier submit is
        fence.unmap()
        fence.destroy()
        self.bar.update(self.work[mip - 1] * part)
        return dev.create_command_encoder(label="environment-prefilter")

    def close(self) -> None:
        self.bar.close()


def _record_filters(
    ctx, encoder, equirect_tex, eq_size, maps: EnvironmentMaps, progress=None
):
    """Record every pass that turns an equirect texture into ``maps``; with a
    ``progress`` (:class:`_Progress`), submit each radiance mip as it goes.
    Returns the encoder holding what is left to submit."""
    st = gpu_state(ctx)
    dev = ctx.device
    size = maps.size
    src = st.source(size)
    src_mips = src.mip_level_count
    w, h = eq_size

    # 1. equirect -> source mip 0 with SS x SS reads a cube texel, about four
    # per equirect texel along each axis (a cube face spans a quarter of the
    # map's width): measured on a 9-texel sun, two per texel lose 1.8% of its
    # energy to aliasing and four keep it within 0.2%. That is about 6 w^2
    # reads whatever the cube's size (6 million for a 1k map).
    ss = max(1, min(32, math.ceil(w / size)))
    layout, pipes = st.cache.compute_set(
        f"environment-cube-ss{ss}",
        load_wgsl(_PKG, "equirect_to_cube.wgsl", {"SS": ss}),
        [_texture("2d"), _storage(), "uniform"],
        ("main",),
    )
    ubo = dev.create_buffer_with_data(
        data=CUBE_PARAMS.pack(size=(size, w, h, 0)).tobytes(),
        usage=wgpu.BufferUsage.UNIFORM,
    )
    bg = dev.create_bind_group(
        layout=layout,
        entries=[
            {"binding": 0, "resource": equirect_tex.create_view()},
            {"binding": 1, "resource": _mip_view(src, 0)},
            {"binding": 2, "resource": {"buffer": ubo}},
        ],
    )
    cp = encoder.begin_compute_pass(label="environment-cube")
    cp.set_pipeline(pipes["main"])
    cp.set_bind_group(0, bg)
    cp.dispatch_workgroups(_groups(size), _groups(size), 6)
    cp.end()

    # 2. the source chain
    layout, pipes = st.cache.compute_set(
        "environment-downsample",
        load_wgsl(_PKG, "downsample.wgsl"),
        [_texture("2d-array"), _storage()],
        ("main",),
    )
    cp = encoder.begin_compute_pass(label="environment-downsample")
    cp.set_pipeline(pipes["main"])
    for m in range(1, src_mips):
        s = size >> m
        bg = dev.create_bind_group(
            layout=layout,
            entries=[
                {"binding": 0, "resource": _mip_view(src, m - 1)},
                {"binding": 1, "resource": _mip_view(src, m)},
            ],
        )
        cp.set_bind_group(0, bg)
        cp.dispatch_workgroups(_groups(s), _groups(s), 6)
    cp.end()

    # 3. radiance: mip 0 is the map, the others GGX prefiltered
    encoder.copy_texture_to_texture(
        {"texture": src, "mip_level": 0, "origin": (0, 0, 0)},
        {"texture": maps.radiance, "mip_level": 0, "origin": (0, 0, 0)},
        (size, size, 6),
    )
    src_cube = src.create_view(dimension="cube")
    omega_p = 4.0 * math.pi / (6.0 * size * size)
    for m in range(1, maps.mip_count):
        n = PREFILTER_SAMPLES.get(m, PREFILTER_SAMPLES_ROUGH)
        layout, pipes = st.cache.compute_set(
            f"environment-prefilter-n{n}",
            load_wgsl(_PKG, "prefilter.wgsl", {"SAMPLES": n}),
            [
                _texture("cube", "float"),
                {"sampler": {"type": "filtering"}},
                _storage(),
                "uniform",
            ],
            ("main",),
        )
        s = size >> m
        rough = m / (maps.mip_count - 1)
        # one dispatch of all six faces, or one a face when showing progress
        batches = [(0, 6)] if progress is None else [(f, 1) for f in range(6)]
        for first, faces in batches:
            ubo = dev.create_buffer_with_data(
                data=PREFILTER_PARAMS.pack(
                    lobe=(rough, omega_p, LOD_BIAS, src_mips - 1),
                    face=(first, 0, 0, 0),
                ).tobytes(),
                usage=wgpu.BufferUsage.UNIFORM,
            )
            bg = dev.create_bind_group(
                layout=layout,
                entries=[
                    {"binding": 0, "resource": src_cube},
                    {"binding": 1, "resource": st.sampler},
                    {"binding": 2, "resource": _mip_view(maps.radiance, m)},
                    {"binding": 3, "resource": {"buffer": ubo}},
                ],
            )
            cp = encoder.begin_compute_pass(label=f"environment-prefilter-{m}")
            cp.set_pipeline(pipes["main"])
            cp.set_bind_group(0, bg)
            cp.dispatch_workgroups(_groups(s), _groups(s), faces)
            cp.end()
            if progress is not None:
                encoder = progress.step(encoder, m, faces / 6)

    # 4. irradiance from one small mip of the source chain
    src_face = min(IRRADIANCE_SOURCE, size)
    src_mip = int(math.log2(size // src_face))
    layout, pipes = st.cache.compute_set(
        f"environment-irradiance-{src_face}",
        load_wgsl(_PKG, "irradiance.wgsl", {"SRC": src_face}),
        [_texture("2d-array"), _storage()],
        ("main",),
    )
    bg = dev.create_bind_group(
        layout=layout,
        entries=[
            {"binding": 0, "resource": _mip_view(src, src_mip)},
            {"binding": 1, "resource": _mip_view(maps.irradiance, 0)},
        ],
    )
    cp = encoder.begin_compute_pass(label="environment-irradiance")
    cp.set_pipeline(pipes["main"])
    cp.set_bind_group(0, bg)
    cp.dispatch_workgroups(_groups(IRRADIANCE_SIZE), _groups(IRRADIANCE_SIZE), 6)
    cp.end()
    return encoder


def prefilter_environment(
    ctx,
    equirect,
    *,
    size: int = 256,
    cache: bool = True,
    maps: EnvironmentMaps | None = None,
) -> EnvironmentMaps:
    """Prefilter an equirectangular environment for image-based lighting.

    Parameters
    ----------
    ctx
        The :class:`~ember.gpu.context.GpuContext`.
    equirect
        An ``(H, W, 3)`` float32 array of linear radiance (from
        :func:`~ember.environment.load_equirect`), or a 2D rgba16float /
        rgba32float wgpu texture in equirect layout already on the GPU (with
        TEXTURE_BINDING usage); a texture is filtered without a readback and
        never disk-cached.
    size
        Face size of the radiance cube, a power of two 16-2048.
    cache
        Use the disk cache (:mod:`ember.environment.cache`) for array inputs.
    maps
        Maps of the same ``size`` to write into instead of new textures (to
        filter a changing sky again without reallocating).

    Returns
    -------
    EnvironmentMaps
    """
    from . import cache as disk

    size = _check_size(size)
    if maps is not None and maps.size != size:
        raise InputError(
            f"environment maps of size {maps.size} cannot hold a size-{size} filter"
        )
    if isinstance(equirect, wgpu.GPUTexture):
        eq_size = _check_texture(equirect)
        key = f"gpu-texture:{equirect.label or 'unnamed'}-s{size}"
        tex, owned = equirect, False
    else:
        a = equirect_from_array(equirect)
        key = array_key(a, size)
        if cache:
            hit = disk.load(ctx, key, size, maps)
            if hit is not None:
                stats.cache_hits += 1
                return hit
        a = _fit_to_device(ctx, a, "environment map")
        tex, owned = _upload_equirect(ctx, a), True
        eq_size = (a.shape[1], a.shape[0])
    if maps is None:
        maps = _new_maps(ctx, size, key)
    else:
        maps.source_key = key
    enc = ctx.device.create_command_encoder(label="environment-prefilter")
    progress = _Progress(ctx, maps) if size >= PROGRESS_FROM_SIZE else None
    try:
        enc = _record_filters(ctx, enc, tex, eq_size, maps, progress)
        ctx.device.queue.submit([enc.finish()])
    finally:
        if progress is not None:
            progress.close()
    stats.prefilter_runs += 1
    if owned:
        # a map from a file is filtered once: its upload and source chain go
        # (freed once the submitted work is done with them); a GPU texture's
        # chain stays for the next filter of the same, changed texture
        del tex
        gpu_state(ctx).sources.pop(size, None)
        if cache:
            disk.store(ctx, key, maps)
    return maps
