"""The sky pass on the GPU against its float64 twin, the energy of its sun
disc, and the reuse of its pipelines and texture as the sun moves."""

from __future__ import annotations

import math

import numpy as np
import pytest
import wgpu

from ember.bench.soak import resident_bytes
from ember.errors import InputError
from ember.gpu.resources import read_texture
from ember.sky import (
    SKY_FORMAT,
    Sky,
    equirect_direction,
    render_sky,
    sky_radiance_numpy,
    sun_illuminance,
)

from .test_sky_model import sun_at

W, H = 128, 64


def texel_directions(w: int, h: int) -> np.ndarray:
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    return equirect_direction(u[None, :], v[:, None]).reshape(-1, 3)


def texel_solid_angles(w: int, h: int) -> np.ndarray:
    """Exact solid angle of each texel (rows of equal polar band)."""
    j = np.arange(h)
    band = np.cos(j / h * math.pi) - np.cos((j + 1) / h * math.pi)
    return np.repeat(band * 2.0 * math.pi / w, w)


def render(gpu, sky, sun, w=W, h=H) -> np.ndarray:
    tex = render_sky(gpu, sky, sun, w, h)
    return read_texture(gpu, tex, w, h, SKY_FORMAT)[..., :3].reshape(-1, 3)


CASES = [
    # (turbidity, sun elevation deg, azimuth deg, disc)
    (2.5, 30.0, 20.0, True),
    (2.0, 80.0, -140.0, True),
    (6.0, 8.0, 95.0, False),
    (10.0, 55.0, 180.0, True),
    (3.0, -3.0, 10.0, True),  # below the horizon: the faded twilight sky
]


@pytest.mark.parametrize(("turbidity", "elevation", "azimuth", "disc"), CASES)
def test_gpu_sky_matches_the_reference(gpu, turbidity, elevation, azimuth, disc):
    sky = Sky(turbidity=turbidity, ground_albedo=0.3, sun_disc=disc)
    sun = sun_at(elevation, azimuth)
    got = render(gpu, sky, sun).astype(np.float64)
    want = sky_radiance_numpy(sky, sun, texel_directions(W, H), size=(W, H))
    # Relative to each texel's brightest channel, so that a channel the gamut
    # clip has set to zero is compared on the texel's scale.
    scale = np.maximum(want.max(axis=1, keepdims=True), 1e-30)
    err = float((np.abs(got - want) / scale).max())
    # float32 on lavapipe, measured: 6.1e-5, 1.8e-5, 4.2e-4, 4.5e-5 and 3.6e-6
    # for these cases. The largest, turbidity 6 with a low sun, is a uniform
    # 3-4e-4 over the bright band above the sun, the float32 exp, tan and
    # atan2 of the Perez terms and the zenith luminance; 1e-3 leaves room for
    # another driver's transcendentals, and is 10x tighter than half floats'
    # 1%. Swapping x and y in the shader or dropping the normalisation
    # misses by tens of percent.
    assert err < 1e-3, err
    assert np.isfinite(got).all()


@pytest.mark.parametrize(
    "sun", [(0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.001, -1.0)]
)
def test_extreme_suns_stay_finite(gpu, sun):
    # The zenith (gamma = theta), the nadir (no horizon point to fade from),
    # the horizon (theta_s = 90 deg, chi = 0) and a grazing sun.
    got = render(gpu, Sky(turbidity=4.0), sun)
    assert np.isfinite(got).all() and (got >= 0).all()
    want = sky_radiance_numpy(
        Sky(turbidity=4.0), sun, texel_directions(W, H), size=(W, H)
    )
    scale = np.maximum(want.max(axis=1, keepdims=True), 1e-30)
    assert float((np.abs(got - want) / scale).max()) < 1e-3


def test_texture_is_what_the_prefilter_expects(gpu):
    tex = render_sky(gpu, Sky(), sun_at(30.0), W, H)
    assert tex.format == SKY_FORMAT == "rgba32float"
    assert tex.dimension == "2d"
    assert (tex.width, tex.height) == (W, H)
    want = (
        wgpu.TextureUsage.TEXTURE_BINDING
        | wgpu.TextureUsage.STORAGE_BINDING
        | wgpu.TextureUsage.COPY_SRC
    )
    assert tex.usage == want
    alpha = read_texture(gpu, tex, W, H, SKY_FORMAT)[..., 3]
    assert np.all(alpha == 1.0)


@pytest.mark.parametrize("elevation", [2.0, 45.0, 87.0])
def test_gpu_disc_carries_the_suns_illuminance(gpu, elevation):
    # The texture's integral (texel radiance times texel solid angle) with the
    # disc less that without it is the sun's illuminance.
    w, h = 512, 256
    sun = sun_at(elevation, -60.0)
    on = render(gpu, Sky(turbidity=2.5, sun_disc=True), sun, w, h).astype(np.float64)
    off = render(gpu, Sky(turbidity=2.5, sun_disc=False), sun, w, h).astype(np.float64)
    e = ((on - off) * texel_solid_angles(w, h)[:, None]).sum(axis=0)
    # float32 texels of 1e7-3e8 cd/m^2 on a ~1e4 sky: measured 1.3e-7 to
    # 3.2e-6 relative error (the sky's own rounding, differenced); 1e-5
    # allows other rounding, and a disc normalised by its kernel's analytic
    # area (pi r^2 / 3) instead of the texel sum misses by 0.05-1%.
    np.testing.assert_allclose(e, sun_illuminance(sun, 2.5), rtol=1e-5)


def test_moving_sun_reuses_pipelines_and_texture(gpu):
    from wgpu import diagnostics

    sky = Sky(turbidity=2.5)

    def counts():
        # Earlier tests' objects are collected first: the counts are the
        # whole process's, and a collection during the renders would make
        # them fall (seen in the full suite).
        import gc

        gc.collect()
        c = diagnostics.object_counts.get_dict()
        return {
            k: c[k]["count"]
            for k in (
                "Texture",
                "BindGroup",
                "Buffer",
                "ComputePipeline",
                "ShaderModule",
            )
        }

    first = render_sky(gpu, sky, sun_at(10.0), W, H)
    renderer = gpu._caches["ember.sky"]
    rng = np.random.default_rng(7)

    def renders(n):
        for i in range(n):
            el, az = rng.uniform(-5.0, 89.0), rng.uniform(-180.0, 180.0)
            tex = render_sky(gpu, Sky(sun_disc=bool(i % 2)), sun_at(el, az), W, H)
            assert tex is first
        read_texture(gpu, first, W, H, SKY_FORMAT)

    # Warm up both variants: lavapipe's first dispatches of a pipeline grow
    # the resident set by ~10 MiB once (measured).
    renders(20)
    before, pipes, compiles = counts(), len(renderer.cache), renderer.cache.compiles
    rss0 = resident_bytes()
    renders(100)
    rss1 = resident_bytes()
    assert (len(renderer.cache), renderer.cache.compiles) == (pipes, compiles) == (2, 2)
    after = counts()
    # read_texture makes a staging buffer per call, released with it.
    assert after == before, (before, after)
    # Resident memory: measured +16 to +32 KiB over 100 renders after the
    # warm-up, three times over; a
    # pipeline recompiled per render grows it by hundreds of KiB each time,
    # tens of MiB in all. 1 MiB allows the allocator's page-sized noise.
    assert rss1 - rss0 < 2**20, (rss1 - rss0) / 2**20


def test_render_sky_bad_input_names_the_setting(gpu):
    with pytest.raises(InputError, match=r"Sky\.sun_dir"):
        render_sky(gpu, Sky(), None, W, H)
    with pytest.raises(InputError, match=r"Sky\.sun_dir"):
        render_sky(gpu, Sky(), (0.0, 0.0, 0.0), W, H)
    with pytest.raises(InputError, match=r"render_sky\.width"):
        render_sky(gpu, Sky(), sun_at(30.0), 0, H)
    with pytest.raises(InputError, match=r"render_sky\.height"):
        render_sky(gpu, Sky(), sun_at(30.0), W, 1.5)
    with pytest.raises(InputError, match=r"render_sky\.sky"):
        render_sky(gpu, {"turbidity": 2.5}, sun_at(30.0), W, H)
    # Sky.sun_dir, when set, wins over the scene's sun.
    fixed = Sky(sun_dir=tuple(sun_at(40.0)), sun_disc=False)
    a = render(gpu, fixed, sun_at(10.0))
    b = render(gpu, Sky(sun_disc=False), sun_at(40.0))
    np.testing.assert_array_equal(a, b)


def test_sizes_kept_are_bounded(gpu):
    renderer_sizes = []
    for k in range(6):
        render_sky(gpu, Sky(), sun_at(30.0), 16 + 8 * k, 8 + 4 * k)
        renderer_sizes.append(len(gpu._caches["ember.sky"]._targets))
    # One texture per recent size, at most MAX_SIZES of them; the same size
    # again is the same texture.
    assert max(renderer_sizes) == gpu._caches["ember.sky"].MAX_SIZES
    a = render_sky(gpu, Sky(), sun_at(30.0), 56, 28)
    assert render_sky(gpu, Sky(sun_disc=False), sun_at(50.0), 56, 28) is a
