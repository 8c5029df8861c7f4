"""Tone mapping: GPU pass vs numpy references vs OpenColorIO's ACES 1.3 config."""

from __future__ import annotations

import colorsys

import numpy as np
import pytest

from ember.effects.image import run_on_image
from ember.effects.tonemap import OPERATORS, Tonemap, add_tonemap, shader_source
from ember.errors import InputError
from ember.reference import tonemap as ref

W, H = 320, 37
CONFIG = "cg-config-v2.1.0_aces-v1.3_ocio-v2.3"
SRC = "Linear Rec.709 (sRGB)"
SDR = ("sRGB - Display", "ACES 1.0 - SDR Video")
PQ = ("Rec.2100-PQ - Display", "ACES 1.1 - HDR Video (1000 nits & Rec.2020 lim)")
# Bounds against OpenColorIO, in 8-bit codes (x/255); see the tests below.
SDR_MAX_ERR, SDR_MEAN_ERR = 0.30, 0.002
PQ_MAX_ERR, PQ_MEAN_ERR = 0.27, 0.006


def _sweep() -> np.ndarray:
    """>= 10,000 HDR colours: log2 exposure -8..+8 x hue x saturation, the
    Rec.709 primaries and secondaries scaled over the same range, and random."""
    evs = np.arange(-8.0, 8.0 + 1e-9, 0.25)
    cols = [
        np.array(colorsys.hsv_to_rgb(h, s, 1.0)) * 0.18 * 2.0**e
        for e in evs
        for h in np.linspace(0.0, 1.0, 24, endpoint=False)
        for s in (0.0, 0.3, 0.6, 0.85, 0.95, 1.0)
    ]
    prims = np.array(
        [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 1, 1], [1, 0, 1], [1, 1, 0]], float
    )
    cols += [p * 0.18 * 2.0**e for e in evs for p in prims]
    rng = np.random.default_rng(1234)
    n = W * H - len(cols)
    rand = rng.uniform(0, 1, (n, 3)) ** 2 * 2.0 ** rng.uniform(-8, 8, (n, 1))
    out = np.concatenate([np.array(cols), rand]).reshape(H, W, 3)
    return out.astype(np.float32)


SWEEP = _sweep()


@pytest.fixture(scope="module")
def rc():
    from ember.renderer import Renderer

    return Renderer(W, H)


def _gpu(rc, settings: Tonemap, image=SWEEP) -> np.ndarray:
    out = run_on_image(
        image,
        lambda f, h: add_tonemap(f, h, settings),
        rc=rc,
        output_format=settings.target_format,
    )
    return out[..., :3].astype(np.float64)


def _ocio(view: tuple[str, str], image=SWEEP) -> np.ndarray:
    ocio = pytest.importorskip(
        "PyOpenColorIO", reason="PyOpenColorIO is not installed (optional extra)"
    )
    cfg = ocio.Config.CreateFromBuiltinConfig(CONFIG)
    t = ocio.DisplayViewTransform(src=SRC, display=view[0], view=view[1])
    cpu = cfg.getProcessor(t).getDefaultCPUProcessor()
    a = np.array(
        image.reshape(-1, 3), dtype=np.float32, copy=True
    )  # OCIO works in place
    cpu.applyRGB(a)
    # Display signals are clipped to the code range, as any display does.
    return np.clip(a.reshape(image.shape), 0.0, 1.0).astype(np.float64)


def test_sweep_is_large_and_saturated():
    flat = SWEEP.reshape(-1, 3)
    assert len(flat) >= 10_000
    sat = (flat.max(1) - flat.min(1)) / np.maximum(flat.max(1), 1e-12)
    assert (sat > 0.99).sum() > 1000
    assert flat.max() > 40.0 and flat.min() == 0.0


def test_aces_sdr_matches_ocio(rc):
    expected = _ocio(SDR)
    got = _gpu(rc, Tonemap(operator="aces", output="srgb", format="rgba32float"))
    err = np.abs(got - expected) * 255.0
    print(
        f"\nACES SDR vs OCIO (GPU): max {err.max():.3f}/255, mean {err.mean():.4f}/255"
    )
    # Measured on lavapipe: max 0.220/255, mean 0.0007/255 (the README's
    # figure), the numpy twin the same. The bounds leave about a third on the
    # max and three times the mean for another device's float rounding; the
    # RRT's glow gain at half its value (0.025 for 0.05) gives max 1.02/255 and
    # mean 0.042/255, and 0.95 of it already mean 0.0047/255, so both fail.
    assert err.max() <= SDR_MAX_ERR
    assert err.mean() <= SDR_MEAN_ERR
    cpu = ref.srgb_encode(ref.aces_sdr(SWEEP.astype(np.float64)))
    cerr = np.abs(cpu - expected) * 255.0
    print(f"ACES SDR vs OCIO (numpy): max {cerr.max():.3f}/255, mean {cerr.mean():.4f}")
    assert cerr.max() <= SDR_MAX_ERR
    assert cerr.mean() <= SDR_MEAN_ERR


def test_aces_pq1000_matches_ocio(rc):
    expected = _ocio(PQ)
    got = _gpu(rc, Tonemap(operator="aces", output="pq1000", format="rgba32float"))
    err = np.abs(got - expected) * 255.0
    code10 = np.abs(got - expected) * 1023.0
    print(
        f"\nACES PQ 1000 nits vs OCIO (GPU): max {err.max():.3f}/255 "
        f"({code10.max():.3f} 10-bit codes), mean {err.mean():.4f}/255"
    )
    # Measured: max 0.201/255, mean 0.0021/255 (GPU and numpy alike); half
    # the glow gain gives max 0.62/255 and mean 0.053/255.
    assert err.max() <= PQ_MAX_ERR
    assert err.mean() <= PQ_MEAN_ERR
    cerr = np.abs(ref.aces_hdr_pq1000(SWEEP.astype(np.float64)) - expected) * 255.0
    print(f"ACES PQ vs OCIO (numpy): max {cerr.max():.3f}/255, mean {cerr.mean():.4f}")
    assert cerr.max() <= PQ_MAX_ERR
    assert cerr.mean() <= PQ_MEAN_ERR


def test_aces_fits_are_worse_than_reference(rc):
    expected = _ocio(SDR)
    errs = {}
    for op in ("aces", "aces_hill", "aces_narkowicz"):
        got = _gpu(rc, Tonemap(operator=op, format="rgba32float"))
        errs[op] = np.abs(got - expected) * 255.0
    for op, e in errs.items():
        print(
            f"\n{op} vs OCIO ACES SDR: max {e.max():.2f}/255, mean {e.mean():.3f}/255"
        )
    assert errs["aces_hill"].max() > 4 * errs["aces"].max()
    assert errs["aces_narkowicz"].max() > errs["aces_hill"].max()


def _khronos_pbr_neutral(r: float, g: float, b: float) -> tuple[float, ...]:
    # Transliteration of the Khronos reference GLSL, one colour at a time.
    start_compression = 0.8 - 0.04
    desaturation = 0.15
    x = min(r, min(g, b))
    offset = x - 6.25 * x * x if x < 0.08 else 0.04
    r, g, b = r - offset, g - offset, b - offset
    peak = max(r, max(g, b))
    if peak < start_compression:
        return r, g, b
    d = 1.0 - start_compression
    new_peak = 1.0 - d * d / (peak + d - start_compression)
    r, g, b = (v * new_peak / peak for v in (r, g, b))
    f = 1.0 - 1.0 / (desaturation * (peak - new_peak) + 1.0)
    return tuple(v * (1.0 - f) + new_peak * f for v in (r, g, b))


def test_pbr_neutral_is_the_khronos_formula(rc):
    flat = SWEEP.reshape(-1, 3).astype(np.float64)[::7]
    expected = np.array([_khronos_pbr_neutral(*c) for c in flat])
    np.testing.assert_allclose(ref.pbr_neutral(flat), expected, rtol=0, atol=1e-15)
    img = SWEEP.astype(np.float64)
    want = np.array([_khronos_pbr_neutral(*c) for c in img.reshape(-1, 3)])
    got = _gpu(
        rc, Tonemap(operator="pbr_neutral", output="linear", format="rgba32float")
    )
    assert np.array_equal(got, np.maximum(img, 0))  # linear output: passthrough
    s = Tonemap(operator="pbr_neutral", format="rgba32float")
    got = _gpu(rc, s).reshape(-1, 3)
    err = np.abs(got - ref.srgb_encode(np.clip(want, 0, 1)))
    print(f"\nPBR Neutral GPU vs Khronos formula: max {err.max():.2e}")
    assert err.max() < 2e-6


VARIANTS = [(op, "default") for op in OPERATORS] + [
    ("agx", "punchy"),
    ("agx", "golden"),
]


@pytest.mark.parametrize("output", ["srgb", "pq1000"])
@pytest.mark.parametrize(("operator", "look"), VARIANTS)
def test_gpu_matches_numpy_reference(rc, operator, look, output):
    s = Tonemap(
        operator=operator,
        look=look,
        output=output,
        format="rgba32float",
        exposure_ev=0.5,
        white=6.0,
        hable_white=9.0,
        hable_a=0.22,
    )
    err = np.abs(_gpu(rc, s) - s.reference(SWEEP))
    assert err.max() <= 1e-3, f"{operator}/{look}/{output}: max {err.max():.2e}"


def test_exposure_and_outputs_change_the_result(rc):
    a = _gpu(rc, Tonemap(operator="hable", format="rgba32float"))
    b = _gpu(rc, Tonemap(operator="hable", exposure_ev=1.0, format="rgba32float"))
    assert (b >= a - 1e-7).all() and (b - a).max() > 0.05
    img8 = _gpu(rc, Tonemap(operator="aces"))
    ref8 = ref.srgb_encode(ref.aces_sdr(SWEEP.astype(np.float64))) * 255.0
    assert np.abs(img8 - ref8).max() <= 1.0  # rgba8unorm: rounding only


@pytest.mark.parametrize(("operator", "look"), VARIANTS)
def test_monotonic_along_exposure(rc, operator, look):
    evs = np.linspace(-10.0, 10.0, W)
    hues = [
        colorsys.hsv_to_rgb(h, s, 1.0)
        for h in np.linspace(0, 1, 12)
        for s in (0, 0.5, 0.9)
    ]
    rows = np.array([[np.array(c) * 0.18 * 2.0**e for e in evs] for c in hues])
    img = np.zeros((H, W, 3), np.float32)
    img[: len(rows)] = rows
    s = Tonemap(operator=operator, look=look, format="rgba32float")
    out = _gpu(rc, s, img)[: len(rows)]
    luma = ref.srgb_encode(out) @ np.array([0.2126, 0.7152, 0.0722])
    steps = np.diff(luma, axis=1)
    assert steps.min() >= -1e-4, f"{operator}: luma falls by {-steps.min():.2e}"
    assert (luma[:, -1] - luma[:, 0]).min() > 0.3


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"operator": "filmic"}, "operator"),
        ({"output": "hdr10"}, "output"),
        ({"output": "pq1000", "format": "rgba8unorm"}, "format"),
        ({"look": "sepia"}, "look"),
        ({"exposure_ev": 40.0}, "exposure_ev"),
        ({"exposure_ev": float("nan")}, "exposure_ev"),
        ({"white": 0.0}, "white"),
        ({"hable_f": -1.0}, "hable_f"),
        ({"hable_white": "x"}, "hable_white"),
    ],
)
def test_settings_validation_names_the_field(kwargs, field):
    with pytest.raises(InputError, match=rf"Tonemap\.{field}\b"):
        Tonemap(**kwargs)


def test_settings_are_frozen_and_keyword_only():
    with pytest.raises(TypeError):
        Tonemap("aces")  # type: ignore[misc]
    s = Tonemap()
    with pytest.raises(AttributeError):
        s.operator = "agx"  # type: ignore[misc]
    assert s.target_format == "rgba8unorm"
    assert Tonemap(output="pq1000").target_format == "rgba16float"


def test_every_variant_composes():
    for op in OPERATORS:
        for out in ("srgb", "pq1000", "linear"):
            src = shader_source(op, out)
            assert f"const OPERATOR: i32 = {OPERATORS.index(op)};" in src
            assert "{{" not in src
