"""Bloom: blurs and FFT convolution against numpy/scipy, the Airy kernel against
optics, NaN/Inf containment, threshold, energy conservation, Karis average and
settings validation. Small images only (lavapipe)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import correlate1d
from scipy.signal import fftconvolve

from ember.effects.bloom import (
    Bloom,
    BloomStats,
    add_bloom,
    bloom_kernel,
    gaussian_weights,
)
from ember.effects.bloom.kernels import airy_kernel, load_kernel_image
from ember.effects.image import run_on_image
from ember.errors import InputError
from ember.gpu.shaders import load_wgsl
from ember.renderer import Renderer

W, H = 64, 48
F32 = "rgba32float"  # reference comparisons run at full precision
LUMA = np.array([0.2126, 0.7152, 0.0722])


@pytest.fixture(scope="module")
def rc():
    return Renderer(W, H)


def f16(a: np.ndarray) -> np.ndarray:
    """The values the rgba16float working textures hold."""
    return a.astype(np.float16).astype(np.float32)


def image(seed: int = 0, w: int = W, h: int = H) -> np.ndarray:
    return f16(np.random.default_rng(seed).random((h, w, 3)).astype(np.float32))


def bloom(img, settings, rc=None, stats=None, fmt="rgba16float"):
    out = run_on_image(
        img,
        lambda f, h: add_bloom(f, h, settings, stats=stats, working_format=fmt),
        rc=rc,
        output_format=fmt,
    )
    return out[..., :3]


# Threshold 0, energy-conserving, intensity 1: the output is the spread image.
SPREAD = {"threshold": 0.0, "knee": 0.0, "intensity": 1.0, "energy_conserving": True}


def separable(img: np.ndarray, weights: np.ndarray) -> np.ndarray:
    k = np.concatenate([weights[:0:-1], weights])
    out = correlate1d(img.astype(np.float64), k, axis=1, mode="nearest")
    return correlate1d(out, k, axis=0, mode="nearest")


def test_binomial_blur_matches_numpy(rc):
    img = image(1)
    s = Bloom(method="gaussian", blur_sigma=0.0, resolution_scale=1, **SPREAD)
    got = bloom(img, s, rc, fmt=F32)
    k = np.array([1.0, 4.0, 6.0, 4.0, 1.0]) / 16.0
    ref = correlate1d(img.astype(np.float64), k, axis=1, mode="nearest")
    ref = correlate1d(ref, k, axis=0, mode="nearest")
    assert np.abs(got - ref).max() <= 1e-3


def test_sigma_gaussian_matches_numpy(rc):
    img = image(2)
    sigma = 2.5
    s = Bloom(method="gaussian", blur_sigma=sigma, resolution_scale=1, **SPREAD)
    got = bloom(img, s, rc, fmt=F32)
    w = gaussian_weights(sigma)
    assert len(w) == 9  # radius ceil(3 sigma)
    x = np.arange(-8, 9)
    dense = np.exp(-0.5 * (x / sigma) ** 2)
    np.testing.assert_allclose(np.concatenate([w[:0:-1], w]), dense / dense.sum())
    ref = separable(img, w)
    assert np.abs(got - ref).max() <= 1e-3


def test_fft_bloom_matches_fftconvolve(rc):
    img = image(3)
    img[10, 12] = [40.0, 30.0, 20.0]
    s = Bloom(method="fft", resolution_scale=1, kernel_size=21, **SPREAD)
    got = bloom(img, s, rc, fmt=F32)
    k = bloom_kernel(s)
    ref = np.stack(
        [fftconvolve(img[..., c], k[..., c], mode="same") for c in range(3)], -1
    )
    peak = np.abs(ref).max()
    assert np.abs(got - ref).max() <= 1e-3 * peak


def test_fft_bloom_wide_image_matches_fftconvolve():
    # 2048-point rows: one channel at a time in workgroup memory.
    img = image(9, w=1800, h=4)
    img[2, 900] = [30.0, 20.0, 10.0]
    s = Bloom(method="fft", resolution_scale=1, kernel_size=15, **SPREAD)
    got = bloom(img, s, Renderer(1800, 4), fmt=F32)
    k = bloom_kernel(s)
    ref = np.stack(
        [fftconvolve(img[..., c], k[..., c], mode="same") for c in range(3)], -1
    )
    assert np.abs(got - ref).max() <= 1e-3 * np.abs(ref).max()


def test_fft_bloom_user_kernel_png_and_exr(rc, tmp_path):
    import OpenEXR
    from PIL import Image

    y, x = np.mgrid[-4:5, -6:7]
    g = np.exp(-(x * x + y * y) / 8.0)
    png = tmp_path / "k.png"
    Image.fromarray((g / g.max() * 65535).astype(np.uint16)).save(png)
    exr = tmp_path / "k.exr"
    rgb = np.stack([g, g * 0.5 + 0.01, g**2], -1).astype(np.float32)
    OpenEXR.File({"type": OpenEXR.scanlineimage}, {"RGB": rgb}).write(str(exr))
    img = image(4)
    for path in (png, exr):
        s = Bloom(method="fft", resolution_scale=1, kernel=str(path), **SPREAD)
        k = load_kernel_image(path)
        assert k.shape == (9, 13, 3)
        got = bloom(img, s, rc, fmt=F32)
        ref = np.stack(
            [fftconvolve(img[..., c], k[..., c], mode="same") for c in range(3)], -1
        )
        assert np.abs(got - ref).max() <= 1e-3 * np.abs(ref).max()


def test_bad_kernel_files_name_the_file(tmp_path):
    missing = tmp_path / "nope.exr"
    with pytest.raises(InputError, match=r"nope\.exr"):
        load_kernel_image(missing)
    junk = tmp_path / "junk.png"
    junk.write_text("not a png")
    with pytest.raises(InputError, match=r"junk\.png.*cannot read"):
        load_kernel_image(junk)
    other = tmp_path / "kernel.tif"
    other.write_bytes(b"\0")
    with pytest.raises(InputError, match=r"kernel\.tif"):
        load_kernel_image(other)
    import OpenEXR

    neg = tmp_path / "neg.exr"
    data = -np.ones((5, 5, 3), np.float32)
    OpenEXR.File({"type": OpenEXR.scanlineimage}, {"RGB": data}).write(str(neg))
    with pytest.raises(InputError, match=r"neg\.exr.*negative"):
        load_kernel_image(neg)


def first_minimum(profile: np.ndarray) -> int:
    for i in range(1, len(profile) - 1):
        if profile[i] < profile[i - 1] and profile[i] <= profile[i + 1]:
            return i
    raise AssertionError("no minimum")


@pytest.mark.parametrize("wavelength", [450.0, 550.0, 650.0])
def test_airy_first_dark_ring(wavelength):
    aperture_mm, focal_mm, pitch_um = 2.0, 50.0, 1.0
    k = airy_kernel(
        121,
        aperture_mm=aperture_mm,
        focal_mm=focal_mm,
        pixel_pitch_um=pitch_um,
        wavelengths_nm=(wavelength,) * 3,
    )
    np.testing.assert_allclose(k.sum(axis=(0, 1), dtype=np.float64), 1.0, rtol=1e-6)
    centre = 60
    profile = k[centre, centre:, 1]
    expected = 1.22 * wavelength * 1e-9 * focal_mm / aperture_mm / (pitch_um * 1e-6)
    assert abs(first_minimum(profile) - expected) <= 1.0


def test_airy_rings_are_chromatic():
    k = airy_kernel(81, aperture_mm=2.0, focal_mm=50.0, pixel_pitch_um=1.0)
    rings = [first_minimum(k[40, 40:, c]) for c in range(3)]
    assert rings[0] > rings[1] > rings[2]  # red rings are the widest


METHODS = [
    Bloom(method="pyramid", threshold=0.5, intensity=0.5),
    Bloom(method="gaussian", threshold=0.5, intensity=0.5, blur_sigma=3.0),
    Bloom(method="fft", threshold=0.5, intensity=0.5, kernel_size=15),
]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("settings", METHODS, ids=lambda s: s.method)
def test_nonfinite_pixel_does_not_spread_and_is_counted(rc, settings, bad):
    img = image(5)
    img[20, 30, 1] = bad
    stats = BloomStats()
    out = bloom(img, settings, rc, stats)
    assert np.isfinite(out).all()
    assert stats.nonfinite_pixels == 1
    clean = image(5)
    clean[20, 30, 1] = 0.0
    want = bloom(clean, settings, rc, stats)
    assert np.isfinite(want).all()
    assert stats.nonfinite_pixels == 0
    # The bad channel becomes exactly 0: the frame is the one with a 0 there,
    # bit for bit (same passes, same inputs). Any other stand-in (the format's
    # largest value, the neighbours' mean) blooms or dims around the pixel.
    np.testing.assert_array_equal(out, want)


@pytest.mark.parametrize("settings", METHODS, ids=lambda s: s.method)
def test_below_threshold_adds_nothing(rc, settings):
    img = f16(image(6) * 0.9)  # luminance < 0.9 everywhere
    s = Bloom(**{**settings.__dict__, "threshold": 1.0, "knee": 0.0})
    out = bloom(img, s, rc)
    np.testing.assert_allclose(out, f16(img), atol=1e-6)


@pytest.mark.parametrize("method", ["gaussian", "fft"])
def test_threshold_dims_pixels_but_keeps_bright_ones(rc, method):
    spot = np.zeros((H, W, 3), np.float32)
    spot[24, 32] = 20.0
    background = f16(image(7) * 0.9)
    background[24, 32] = 0.0  # the spot's own pixel holds only the spot
    s = Bloom(method=method, threshold=1.0, knee=0.0, intensity=1.0, resolution_scale=1)
    with_bg = bloom(background + spot, s, rc) - f16(background + spot)
    alone = bloom(spot, s, rc) - spot
    assert alone.sum() > 1.0  # the spot does bloom
    np.testing.assert_allclose(with_bg, alone, atol=2e-3, rtol=2e-3)


@pytest.mark.parametrize(
    "settings",
    [
        Bloom(method="pyramid", karis_average=False, levels=5),
        Bloom(method="gaussian", blur_sigma=4.0),
        Bloom(method="fft", kernel_size=31),
    ],
    ids=lambda s: s.method,
)
def test_energy_conserving_composite(settings):
    w, h = 256, 160
    img = np.zeros((h, w, 3), np.float32)
    rng = np.random.default_rng(8)
    img[48:112, 64:192] = rng.random((64, 128, 3)) * 4.0
    img[80, 128] = 200.0
    img = f16(img)
    r = Renderer(w, h)
    base = {**settings.__dict__, "threshold": 0.0, "knee": 0.0, "intensity": 0.8}
    conserved = bloom(img, Bloom(**{**base, "energy_conserving": True}), r)
    added = bloom(img, Bloom(**{**base, "energy_conserving": False}), r)
    e_in = (img @ LUMA).sum()
    assert abs((conserved @ LUMA).sum() / e_in - 1.0) < 0.01
    assert (added @ LUMA).sum() / e_in > 1.7  # adding is not conserving


def test_karis_average_suppresses_firefly(rc):
    background = np.full((H, W, 3), 0.1, np.float32)
    firefly = background.copy()
    firefly[24, 32] = 1000.0

    def firefly_energy(karis: bool) -> float:
        s = Bloom(threshold=0.0, knee=0.0, intensity=1.0, karis_average=karis)
        with_ff = bloom(firefly, s, rc) - f16(firefly)
        without = bloom(background, s, rc) - f16(background)
        return float(((with_ff - without) @ LUMA).sum())

    plain = firefly_energy(False)
    assert plain > 100.0  # the firefly's energy spreads without Karis
    # Partial Karis average (per 2x2 box, as in Jimenez 2014): about 0.29x here.
    assert firefly_energy(True) < 0.35 * plain


def test_presets_are_valid():
    assert Bloom.NATURAL.energy_conserving and Bloom.NATURAL.threshold == 0.0
    assert not Bloom.OLD_SCHOOL.energy_conserving
    assert Bloom.AIRY.method == "fft"
    w = Bloom.NATURAL.weights()
    assert w.sum() == pytest.approx(1.0) and np.all(np.diff(w) > 0)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"method": "blur"}, "Bloom.method"),
        ({"intensity": -0.1}, "Bloom.intensity"),
        ({"intensity": 2.0, "energy_conserving": True}, "Bloom.intensity"),
        ({"threshold": float("nan")}, "Bloom.threshold"),
        ({"knee": 1.5}, "Bloom.knee"),
        ({"levels": 0}, "Bloom.levels"),
        ({"levels": 3, "level_weights": (1.0, 1.0)}, "Bloom.level_weights"),
        ({"levels": 2, "level_weights": (1.0, -1.0)}, r"Bloom.level_weights\[1\]"),
        ({"low_frequency_boost": 9.0}, "Bloom.low_frequency_boost"),
        ({"blur_sigma": 30.0}, "Bloom.blur_sigma"),
        ({"resolution_scale": 3}, "Bloom.resolution_scale"),
        ({"kernel_size": 64}, "Bloom.kernel_size"),
        ({"aperture_mm": 0.0}, "Bloom.aperture_mm"),
        ({"wavelengths_nm": (650.0, 550.0, 100.0)}, r"Bloom.wavelengths_nm\[2\]"),
    ],
)
def test_settings_validation_names_the_field(kwargs, field):
    with pytest.raises(InputError, match=field):
        Bloom(**kwargs)


def test_fft_too_large_is_a_clear_error():
    s = Bloom(method="fft", resolution_scale=1, kernel_size=601)
    with pytest.raises(InputError, match="resolution_scale"):
        run_on_image(
            np.zeros((8, 1800, 3), np.float32),
            lambda f, h: add_bloom(f, h, s),
            output_format="rgba16float",
        )


def test_shaders_compose():
    for tent in (True, False):
        src = load_wgsl("ember.effects.bloom", "bloom.wgsl", {"TENT": tent})
        assert "fn fs_composite" in src
        assert ("var bloom = tent_b(uv);" in src) == tent
    fmt = {"FORMAT": "rgba16float"}
    assert "fn cs_pack" in load_wgsl("ember.effects.bloom", "fft_io.wgsl", fmt)
    src = load_wgsl("ember.effects.bloom", "sanitize.wgsl", {**fmt, "LIMIT": "65504.0"})
    assert "const HALF_MAX = 65504.0;" in src
    values = {"N": 8, "LOG2N": 3, "STRIDE": 1, "LINE_STRIDE": 8, "WG": 4}
    for all_channels in (True, False):
        src = load_wgsl(
            "ember.effects.bloom",
            "fft.wgsl",
            {**values, "SIGN": "-1.0", "ALL_CHANNELS": all_channels},
        )
        assert "const N: u32 = 8u;" in src
        assert ("lane_r" in src) == all_channels
