"""Grade operations, their bake into a LUT, and colour transfer from a reference."""

from __future__ import annotations

import colour
import numpy as np
import pytest

from ember.effects.grading import Grade, Grading, Lut3D, add_grading, bake, lut_match
from ember.effects.grading import identity_table
from ember.effects.grading import ops
from ember.effects.image import run_on_image
from ember.errors import InputError

RNG = np.random.default_rng(42)
COLOURS = RNG.uniform(0.0, 1.0, (500, 3))
HDR = 2.0 ** RNG.uniform(-6, 5, (500, 3))


@pytest.mark.parametrize("space", ["acescct", "display"])
@pytest.mark.parametrize("size", [17, 33])
def test_identity_grade_bakes_to_identity(space, size):
    lut = bake(Grade(), size=size, space=space)
    assert np.abs(lut.table - identity_table(size).astype(np.float32)).max() <= 6e-8


def test_rec709_to_ap1_matches_aces_reference():
    # ACES/OpenColorIO's published Rec.709 -> ACEScg (Bradford) matrix.
    want = [
        [0.6130974024, 0.3395231462, 0.0473794514],
        [0.0701937225, 0.9163538791, 0.0134523985],
        [0.0206155929, 0.1095697729, 0.8698146342],
    ]
    assert np.abs(ops.REC709_TO_AP1 - want).max() < 1e-6


def test_acescct_matches_colour_science():
    lin = np.concatenate([HDR.ravel(), [0.0, 0.001, 0.0078125, -0.001]])
    cct = ops.acescct_encode(lin)
    with np.errstate(divide="ignore", invalid="ignore"):  # colour's unused branch
        ref = colour.models.log_encoding_ACEScct(lin)
    assert np.abs(cct - ref).max() < 1e-9
    assert np.abs(ops.acescct_decode(cct) - lin).max() < 1e-9


def test_saturation_zero_gives_grey_with_rec709_luma():
    out = ops.saturation(COLOURS, 0.0)
    luma = COLOURS @ [0.2126, 0.7152, 0.0722]
    assert np.abs(out - luma[:, None]).max() < 1e-12
    assert np.abs(ops.saturation(COLOURS, 1.0) - COLOURS).max() < 1e-15


def test_exposure_plus_one_doubles_linear_values():
    assert np.array_equal(ops.exposure(HDR, 1.0), 2 * HDR)
    assert np.allclose(ops.exposure(HDR, -2.0), HDR / 4)


def test_contrast_keeps_pivot_and_is_a_log_slope():
    v = np.array([0.18, 0.36, 0.09])
    out = ops.contrast(v[None], 2.0, pivot=0.18)[0]
    assert np.allclose(out, [0.18, 0.72, 0.045])
    assert np.array_equal(ops.contrast(HDR, 1.0), HDR)


def test_vibrance_boosts_muted_colours_more():
    muted = np.array([[0.5, 0.45, 0.4]])
    vivid = np.array([[0.9, 0.1, 0.05]])

    def chroma_gain(c):
        out = ops.vibrance(c, 0.5)
        return np.ptp(out) / np.ptp(c)

    assert chroma_gain(muted) > chroma_gain(vivid) > 1.0
    assert np.array_equal(ops.vibrance(COLOURS, 0.0), COLOURS)


def test_lift_gamma_gain_known_values():
    v = np.array([[0.0, 0.25, 1.0]])
    assert np.allclose(ops.lift_gamma_gain(v, 0.1, 1, 1), [[0.1, 0.325, 1.0]])
    assert np.allclose(ops.lift_gamma_gain(v, 0, 2, 1), [[0.0, 0.5, 1.0]])
    assert np.allclose(ops.lift_gamma_gain(v, 0, 1, 2), [[0.0, 0.5, 2.0]])
    assert np.array_equal(ops.lift_gamma_gain(COLOURS, 0, 1, 1), COLOURS)


def test_cdl_matches_spec_formula_and_opencolorio():
    slope, offset, power, sat = (1.2, 1.0, 0.8), (0.01, 0.0, -0.02), (1.1, 1, 0.9), 0.8
    rgb = np.array([[0.18, 0.5, 0.7]])
    v = (rgb * slope + offset) ** power
    luma = v @ [0.2126, 0.7152, 0.0722]
    want = luma[:, None] + sat * (v - luma[:, None])
    got = ops.asc_cdl(rgb, slope, offset, power, sat)
    assert np.abs(got - want).max() < 1e-12
    ocio = pytest.importorskip("PyOpenColorIO")
    t = ocio.CDLTransform()
    t.setSlope(list(slope))
    t.setOffset(list(offset))
    t.setPower(list(power))
    t.setSat(sat)
    t.setStyle(ocio.CDL_NO_CLAMP)
    cpu = ocio.Config.CreateRaw().getProcessor(t).getDefaultCPUProcessor()
    for c in COLOURS[:50]:
        ref = cpu.applyRGB([float(x) for x in c])
        assert (
            np.abs(ops.asc_cdl(c[None], slope, offset, power, sat)[0] - ref).max()
            < 1e-5
        )


def test_white_balance_at_reference_white_is_identity():
    assert np.array_equal(ops.white_balance_matrix(6500.0, 0.0), np.eye(3))
    assert np.array_equal(ops.white_balance(HDR, 6500.0, 0.0), HDR)


def test_white_balance_neutralises_the_light():
    to_rgb = np.linalg.inv(ops.REC709_TO_XYZ)
    ref = to_rgb @ ops._xy_to_xyz(*ops.cct_white_xy(6500))
    for t, tint in ((3200.0, 0.0), (9000.0, 10.0), (5000.0, -20.0)):
        light = to_rgb @ ops._xy_to_xyz(*ops.cct_white_xy(t, tint))
        out = ops.white_balance(light[None], t, tint)[0]
        assert np.allclose(out / out[1], ref / ref[1], atol=1e-9)
    warm = ops.white_balance(np.array([[0.5, 0.5, 0.5]]), 3200.0)[0]
    assert warm[2] > warm[0]  # a tungsten light is neutralised: greys turn blue


def test_white_balance_bradford_matches_colour_science():
    src = ops.cct_white_xy(4000, 5.0)
    dst = ops.cct_white_xy(6500)
    xyz = COLOURS @ ops.REC709_TO_XYZ.T
    want = colour.adaptation.chromatic_adaptation_VonKries(
        xyz, colour.xy_to_XYZ(src), colour.xy_to_XYZ(dst), transform="Bradford"
    )
    got = ops.white_balance(COLOURS, 4000, 5.0) @ ops.REC709_TO_XYZ.T
    assert np.abs(got - want).max() < 1e-4  # colour rounds Bradford differently
    # The locus follows Kim et al. 2002, as colour-science's Kang 2002.
    k = colour.temperature.CCT_to_xy_Kang2002(4000.0)
    assert np.abs(np.array(ops.cct_white_xy(4000.0)) - k).max() < 1e-9


def test_split_toning_tints_shadows_and_highlights():
    assert np.array_equal(ops.split_toning(HDR, 210, 0, 40, 0), HDR)
    dark, bright = np.array([[0.02] * 3]), np.array([[2.0] * 3])
    d = ops.split_toning(dark, 240.0, 0.8, 0.0, 0.8)[0]
    b = ops.split_toning(bright, 240.0, 0.8, 0.0, 0.8)[0]
    assert d[2] > d[0]  # shadows blue
    assert b[0] > b[2]  # highlights red
    assert np.array_equal(
        ops.split_toning(np.zeros((1, 3)), 240, 1, 0, 1), np.zeros((1, 3))
    )


def test_curves_identity_and_monotone():
    x = np.linspace(-0.5, 1.5, 1001)
    assert np.abs(ops.curve(x, [(0, 0), (1, 1)]) - x).max() < 1e-12
    assert np.abs(ops.curve(x, [(0, 0), (0.3, 0.3), (1, 1)]) - x).max() < 1e-12
    pts = [(0.0, 0.0), (0.2, 0.05), (0.5, 0.5), (0.6, 0.95), (1.0, 1.0)]
    y = ops.curve(x, pts)
    assert np.all(np.diff(y) >= -1e-12)  # a cubic spline would overshoot here
    assert np.allclose(
        ops.curve(np.array([p[0] for p in pts]), pts), [p[1] for p in pts]
    )
    inside = (x >= 0) & (x <= 1)
    assert y[inside].min() >= 0 and y[inside].max() <= 1


def test_hue_vs_saturation():
    assert (
        np.abs(ops.hue_vs_saturation(COLOURS, [(0, 1.0), (180, 1.0)]) - COLOURS).max()
        < 1e-12
    )
    grey = ops.hue_vs_saturation(COLOURS, [(0, 0.0), (180, 0.0)])
    assert np.abs(grey - grey[:, :1]).max() < 1e-12
    red, cyan = np.array([[0.8, 0.1, 0.1]]), np.array([[0.1, 0.8, 0.8]])
    pts = [(0.0, 0.0), (180.0, 1.0)]
    assert np.ptp(ops.hue_vs_saturation(red, pts)) < 1e-12
    assert np.allclose(ops.hue_vs_saturation(cyan, pts), cyan)


def test_grade_validation_names_the_field():
    with pytest.raises(InputError, match=r"Grade\.saturation"):
        Grade(saturation=-1)
    with pytest.raises(InputError, match=r"Grade\.temperature"):
        Grade(temperature=100)
    with pytest.raises(InputError, match=r"Grade\.lift"):
        Grade(lift=(0.0, 0.0))
    with pytest.raises(InputError, match=r"Grade\.curve_red"):
        Grade(curve_red=[(0.5, 0), (0.2, 1)])
    with pytest.raises(InputError, match="size"):
        bake(Grade(), size=8)
    assert Grade(gain=[1, 2, 1]).gain == (1, 2, 1)


def test_baked_exposure_is_a_shift_in_acescct():
    lut = bake(Grade(exposure=1.0), size=33)
    lin = np.array([[0.18, 0.18, 0.18], [1.0, 0.5, 0.25], [10.0, 3.0, 1.0]])
    cct = ops.acescct_encode(lin @ ops.REC709_TO_AP1.T)
    out = ops.acescct_decode(lut.apply_cpu(cct, "tetrahedral")) @ ops.AP1_TO_REC709.T
    assert np.abs(out / (2 * lin) - 1).max() < 1e-4


def test_baked_display_saturation_zero_is_grey():
    lut = bake(Grade(saturation=0.0), size=17, space="display")
    assert np.ptp(lut.table, axis=-1).max() < 1e-6


def test_baked_grade_on_gpu_matches_the_ops(gpu):
    grade = Grade(
        temperature=5000.0,
        exposure=0.5,
        contrast=1.2,
        saturation=1.1,
        cdl_slope=(1.1, 1.0, 0.9),
        cdl_power=(1.0, 1.1, 1.0),
        curve_master=((0.0, 0.0), (0.5, 0.55), (1.0, 1.0)),
    )
    lut = bake(grade, size=65)
    hdr = 2.0 ** RNG.uniform(-4, 3, (16, 16, 3)) * RNG.uniform(0.6, 1, (16, 16, 3))
    cct = ops.acescct_encode(hdr @ ops.REC709_TO_AP1.T)
    # The bake: the grade evaluated directly, in ACEScct, against the lattice.
    lin = grade.scene_stage(hdr)
    direct = grade.log_stage(ops.acescct_encode(lin @ ops.REC709_TO_AP1.T))
    baked = lut.apply_cpu(cct, "tetrahedral")
    assert np.abs(baked - direct).max() < 2e-3  # lattice error of a 65^3 bake
    # The GPU: the same LUT applied by the pass.
    want = ops.acescct_decode(baked) @ ops.AP1_TO_REC709.T
    out = run_on_image(
        hdr.astype(np.float32),
        lambda f, h: add_grading(f, h, lut, Grading(), output_format="rgba32float"),
    )[..., :3]
    assert (np.abs(out - want) / want.max(axis=-1, keepdims=True)).max() < 1e-4


def test_lut_match_to_itself_is_identity():
    ref = RNG.uniform(0.05, 1.0, (32, 32, 3))
    lut = lut_match(ref, ref, size=17)
    grid = identity_table(17)
    assert np.abs(lut.table - grid).max() < 2e-3


def test_lut_match_transfers_mean_and_is_smooth():
    warm = np.clip(RNG.normal([0.7, 0.5, 0.3], 0.1, (40, 40, 3)), 0, 1)
    src = RNG.uniform(0, 1, (40, 40, 3))
    lut = lut_match((warm * 255).astype(np.uint8), src, size=33)
    out = lut.apply_cpu(src)
    lab_out = ops._to_lab(out.reshape(-1, 3))
    lab_ref = ops._to_lab(warm.reshape(-1, 3))
    assert np.abs(lab_out.mean(0) - lab_ref.mean(0)).max() < 0.05
    ramp = np.linspace(0, 1, 1024)[:, None].repeat(3, axis=1)
    y = lut.apply_cpu(ramp) @ [0.2126, 0.7152, 0.0722]
    assert np.all(np.diff(y) >= 0)  # monotonic grey ramp: no inversions
    grey = lut.apply_cpu(np.array([0.5, 0.5, 0.5]))
    assert grey[0] > grey[2]  # the look is warm
    # No banding: the 33-point lattice already agrees with a 65-point one, and
    # every step of a 1024-step ramp still moves (no flat quantised runs).
    fine = lut_match((warm * 255).astype(np.uint8), src, size=65)
    assert np.abs(fine.apply_cpu(ramp) - lut.apply_cpu(ramp)).max() < 2e-3
    assert np.diff(y).min() > 0.1 * np.median(np.diff(y))
    with pytest.raises(InputError, match="reference"):
        lut_match(np.zeros((0, 0, 3)))
    assert isinstance(lut_match(warm), Lut3D)


@pytest.mark.parametrize("space", ["acescct", "display"])
def test_baked_and_matched_luts_record_their_space(space):
    assert bake(Grade(exposure=1.0), size=17, space=space).space == space
    photo = (RNG.uniform(0, 1, (8, 8, 3)) * 255).astype(np.uint8)
    assert lut_match(photo, size=17).space == "display"
