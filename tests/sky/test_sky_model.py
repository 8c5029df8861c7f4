"""The daylight model on the CPU (ember.reference.sky): the paper's formulas,
physical plausibility against published daylight figures, the sun disc's
energy, the ground and the horizon, and bad input."""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from ember.errors import InputError
from ember.reference import sky as ref
from ember.sky import (
    Sky,
    equirect_direction,
    sky_radiance_numpy,
    sun_disc_radiance,
    sun_illuminance,
)

#: Luminance of linear Rec.709 rgb: the Y row of the model's own RGB -> XYZ
#: (0.2126, 0.7152, 0.0722 to four places).
LUMA = np.linalg.inv(ref.XYZ_TO_REC709)[1]


def sun_at(elevation_deg: float, azimuth_deg: float = 20.0) -> np.ndarray:
    """Toward the sun; azimuth from -Z toward +X."""
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    return np.array(
        [math.cos(el) * math.sin(az), math.sin(el), -math.cos(el) * math.cos(az)]
    )


def hemisphere(n_theta: int = 128, n_phi: int = 256):
    """Midpoint directions over the upper hemisphere and their solid angles."""
    th = (np.arange(n_theta) + 0.5) / n_theta * (0.5 * math.pi)
    ph = (np.arange(n_phi) + 0.5) / n_phi * (2.0 * math.pi)
    tt, pp = np.meshgrid(th, ph, indexing="ij")
    d = np.stack(
        [np.sin(tt) * np.sin(pp), np.cos(tt), -np.sin(tt) * np.cos(pp)], -1
    ).reshape(-1, 3)
    omega = (np.sin(tt) * (0.5 * math.pi / n_theta) * (2.0 * math.pi / n_phi)).ravel()
    return d, omega


# --- the paper's formulas --------------------------------------------------------


def test_zenith_luminance_is_the_papers_formula_by_hand():
    # T = 2, sun 30 deg from the zenith (theta_s = pi/3), by hand:
    #   chi = (4/9 - 2/120) * (pi - 2 pi/3) = 0.427778 * 1.047198 = 0.4479678
    #   tan(chi) = 0.4805512
    #   Yz = (4.0453*2 - 4.9710) * 0.4805512 - 0.2155*2 + 2.4192
    #      = 3.1196 * 0.4805512 + 1.9882 = 3.487327 kcd/m^2
    assert ref.zenith_luminance(2.0, math.pi / 3) == pytest.approx(3487.327, abs=0.01)


@pytest.mark.parametrize("turbidity", [2.0, 3.0, 4.0, 6.0])
@pytest.mark.parametrize("elevation", [10.0, 30.0, 45.0, 60.0])
def test_zenith_of_the_sky_has_the_papers_luminance(turbidity, elevation):
    # The Perez distribution is normalised by its value at the zenith, so the
    # radiance straight up has exactly the paper's zenith luminance.
    sky = Sky(turbidity=turbidity, sun_disc=False)
    rgb = sky_radiance_numpy(sky, sun_at(elevation), [(0.0, 1.0, 0.0)])[0]
    theta_s = math.radians(90.0 - elevation)
    expected = ref.zenith_luminance(turbidity, theta_s)
    assert float(LUMA @ rgb) == pytest.approx(expected, rel=1e-9)
    # And the chromaticity: back to XYZ and xy.
    xyz = np.linalg.inv(ref.XYZ_TO_REC709) @ rgb
    assert xyz[0] / xyz.sum() == pytest.approx(
        ref.zenith_chromaticity(turbidity, theta_s)[0], rel=1e-9
    )
    assert xyz[1] / xyz.sum() == pytest.approx(
        ref.zenith_chromaticity(turbidity, theta_s)[1], rel=1e-9
    )
    # Over this grid the formula gives 2.5-22 kcd/m^2; the band catches a
    # kcd/cd slip or a sign error in chi.
    assert 2000.0 < expected < 25000.0


def test_zenith_chromaticity_is_the_papers_polynomial_by_hand():
    # T = 2, theta_s = 1 rad: xz = [4, 2, 1] . M_x . [1, 1, 1, 1]
    #   row sums of M_x: 0.00000, 0.00666, 0.22435 -> 0.01332 + 0.22435
    # yz: row sums of M_y: -0.00018, 0.01119, 0.21948 -> -0.00072 + 0.02238 + 0.21948
    x, y = ref.zenith_chromaticity(2.0, 1.0)
    assert x == pytest.approx(0.23767, abs=1e-5)
    assert y == pytest.approx(0.24114, abs=1e-5)


def test_rgb_matrix_is_rec709_d65():
    colour = pytest.importorskip("colour")
    space = colour.RGB_COLOURSPACES["ITU-R BT.709"]
    npm = colour.normalised_primary_matrix(space.primaries, space.whitepoint)
    np.testing.assert_allclose(ref.XYZ_TO_REC709, np.linalg.inv(npm), atol=1e-9)
    # D65's chromaticity comes out neutral: no chromatic adaptation.
    d65 = np.array([0.3127 / 0.3290, 1.0, (1 - 0.3127 - 0.3290) / 0.3290])
    np.testing.assert_allclose(ref.XYZ_TO_REC709 @ d65, [1.0, 1.0, 1.0], atol=1e-9)


# --- physical plausibility -----------------------------------------------------


@pytest.mark.parametrize("turbidity", [2.0, 2.5])
@pytest.mark.parametrize("elevation", [45.0, 60.0])
def test_horizontal_sky_illuminance_is_that_of_clear_skies(turbidity, elevation):
    # Daylight without the direct sun is 10-25 klux on a horizontal plane in
    # the usual table of typical illuminances (Schlyter, "Radiometry and
    # photometry in astronomy", as tabulated in Wikipedia's "Lux" article).
    # Preetham's model runs brighter than measured skies (Zotti, Wilkie &
    # Purgathofer, "A Critical Review of the Preetham Skylight Model", WSCG
    # 2007): it gives 24.4-27.2 klux here (31.5 at T = 3), so the upper bound
    # is 30 klux for these clear skies. Dropping the Perez normalisation or
    # the kcd -> cd factor lands far outside.
    sky = Sky(turbidity=turbidity, sun_disc=False)
    d, omega = hemisphere()
    lum = sky_radiance_numpy(sky, sun_at(elevation), d) @ LUMA
    e_h = float((lum * d[:, 1] * omega).sum())
    assert 10e3 < e_h < 30e3
    # The sky's irradiance quadrature that lights the ground agrees with this
    # independent one (a finer grid, other midpoints): 96 x 192 against
    # 128 x 256 differ by 2.0e-5 to 2.8e-5 here.
    e_ref = float(LUMA @ ref.sky_irradiance(turbidity, sun_at(elevation)))
    assert e_ref == pytest.approx(e_h, rel=1e-4)


@pytest.mark.parametrize("elevation", [60.0, 75.0, 90.0])
def test_sun_illuminance_near_100_klux_at_high_sun(elevation):
    # Direct sunlight is 32-100 klux in the same table of typical
    # illuminances (Schlyter; Wikipedia's "Lux"), its top for a high sun in
    # clear air; 133.3 klux outside the atmosphere (Darula, Kittler & Gueymard
    # 2005) less a clear atmosphere's ~20% is ~105 klux. This model gives
    # 106.1-109.4 klux at T = 2 (no ozone or water vapour absorption, a few
    # percent); the band is 100 klux -10% / +15%.
    e = float(LUMA @ sun_illuminance(sun_at(elevation), 2.0))
    assert 90e3 < e < 115e3


def test_sun_weakens_and_reddens_lower_and_hazier():
    lux = [float(LUMA @ sun_illuminance(sun_at(el), 2.5)) for el in (5, 20, 45, 80)]
    assert lux == sorted(lux)
    clear = sun_illuminance(sun_at(30.0), 2.0)
    hazy = sun_illuminance(sun_at(30.0), 8.0)
    assert LUMA @ hazy < LUMA @ clear
    assert hazy[2] / hazy[0] < clear[2] / clear[0]  # less blue left: redder
    low = sun_illuminance(sun_at(5.0), 2.5)
    assert low[2] / low[0] < clear[2] / clear[0]
    assert np.all(sun_illuminance(sun_at(-2.0), 2.5) == 0.0)  # below the horizon


def test_sun_colour_matches_the_cie_observer():
    # The sun's XYZ uses Wyman, Sloan & Shirley's fit of the CIE 1931 observer;
    # against the tabulated observer the measured deviation is 0.06% (high
    # sun) to 0.4% (low, turbid sun): bound 0.5%.
    colour = pytest.importorskip("colour")
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    lam = ref.WAVELENGTHS_NM
    for turbidity, el in ((2.0, 60.0), (6.0, 10.0)):
        spec = ref._planck(lam, ref.SUN_TEMPERATURE_K)
        spec = spec * ref.sun_spectral_transmittance(lam, turbidity, math.radians(el))
        fit = spec @ ref.cmf_xyz(lam)
        table = spec @ cmfs[lam]
        np.testing.assert_allclose(fit, table, rtol=5e-3)


def test_turbidity_starts_where_the_model_is_well_behaved():
    # Below T = 2 the zenith normalisation 1 + A e^B of the luminance tends to
    # zero and the whole sky brightens as the air clears: 47 klux on the
    # ground at T = 1.7 against 24 klux at T = 2 (sun 60 deg up).
    def norm(t):
        a, b = ref.perez_coefficients(t)[0][:2]
        return 1.0 + a * math.exp(b)

    assert norm(1.7) < 0.03
    assert norm(ref.TURBIDITY_RANGE[0]) > 0.16
    sun = sun_at(60.0)
    e17, e2 = (float(LUMA @ ref.sky_irradiance(t, sun)) for t in (1.7, 2.0))
    assert e17 > 1.8 * e2
    assert ref.TURBIDITY_RANGE[0] == 2.0
    with pytest.raises(InputError, match=r"Sky\.turbidity must be in \[2\.0, 10\.0\]"):
        Sky(turbidity=1.7)


def test_sunny_16_exposes_the_sky_sensibly():
    # EV100 15 is "sunny 16" (f/16, 1/100 s, ISO 100), the exposure for a
    # sunlit scene; ember scales by 1 / (1.2 * 2**EV100). A clear sky should
    # then sit above mid grey (an 18% card in ~95 klux of sun and sky exposes
    # to 0.18 * 95e3 / pi / 39322 = 0.14) but well below clipping: 0.1-0.5 of
    # the exposed range. Measured 0.233 (T 2.5, sun 45 deg).
    from ember.effects.exposure import exposure_scale

    sky = Sky(turbidity=2.5, sun_disc=False)
    d, omega = hemisphere()
    lum = sky_radiance_numpy(sky, sun_at(45.0), d) @ LUMA
    mean = float((lum * omega).sum() / omega.sum())
    assert 0.1 < mean * exposure_scale(15.0) < 0.5


# --- the sun disc ------------------------------------------------------------------


def test_physical_disc_carries_the_suns_illuminance():
    sun = sun_at(40.0)
    sky = Sky(turbidity=3.0, sun_disc=True)
    no_disc = Sky(turbidity=3.0, sun_disc=False)
    # A fine polar grid about the sun out to 1.5 disc radii; the disc's
    # uniform radiance integrated over it is the illuminance.
    r = np.linspace(0.0, 1.5 * ref.SUN_ANGULAR_RADIUS, 3001)
    r = 0.5 * (r[1:] + r[:-1])
    dr = r[1] - r[0]
    a = np.linspace(0.0, 2 * math.pi, 64, endpoint=False)
    e1 = np.cross(sun, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(sun, e1)
    rr, aa = np.meshgrid(r, a, indexing="ij")
    d = (
        np.cos(rr)[..., None] * sun
        + (np.sin(rr) * np.cos(aa))[..., None] * e1
        + (np.sin(rr) * np.sin(aa))[..., None] * e2
    ).reshape(-1, 3)
    omega = (np.sin(rr) * dr * (2 * math.pi / len(a))).ravel()
    disc = sky_radiance_numpy(sky, sun, d) - sky_radiance_numpy(no_disc, sun, d)
    e = (disc * omega[:, None]).sum(axis=0)
    # The radial grid resolves the disc's edge to 1/2000 of its radius.
    np.testing.assert_allclose(e, sun_illuminance(sun, 3.0), rtol=2e-3)
    np.testing.assert_allclose(
        sun_disc_radiance(sun, 3.0),
        sun_illuminance(sun, 3.0)
        / (2 * math.pi * (1 - math.cos(ref.SUN_ANGULAR_RADIUS))),
        rtol=1e-12,
    )


@pytest.mark.parametrize("elevation", [3.0, 40.0, 88.0])
def test_texture_disc_kernel_carries_the_suns_illuminance(elevation):
    # Summed over texel centres with each texel's exact solid angle, as any
    # integral over the texture would be (here on the CPU model; the GPU's
    # texture is checked the same way in test_sky_gpu.py).
    w, h = 256, 128
    sun = sun_at(elevation, 33.0)
    sky = Sky(turbidity=2.5, sun_disc=True)
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    d = equirect_direction(u[None, :], v[:, None]).reshape(-1, 3)
    disc = sky_radiance_numpy(sky, sun, d, size=(w, h)) - sky_radiance_numpy(
        Sky(turbidity=2.5, sun_disc=False), sun, d, size=(w, h)
    )
    band = np.cos(np.arange(h) / h * math.pi) - np.cos((np.arange(h) + 1) / h * math.pi)
    omega = np.repeat(band * 2 * math.pi / w, w)
    e = (disc * omega[:, None]).sum(axis=0)
    np.testing.assert_allclose(e, sun_illuminance(sun, 2.5), rtol=1e-9)
    # It is a compact bump around the sun, not a smear.
    lit = disc @ LUMA > 0
    cos_max = float((d[lit] @ sun).min())
    assert math.degrees(math.acos(cos_max)) <= 1.5 * 180.0 / h + 1e-6


# --- the ground and the horizon ---------------------------------------------------


def test_ground_is_lambertian_under_the_sun_and_sky():
    sun = sun_at(35.0)
    sky = Sky(turbidity=3.0, ground_albedo=0.25, sun_disc=False)
    d, omega = hemisphere(160, 320)
    e_sky = (sky_radiance_numpy(sky, sun, d) * (d[:, 1] * omega)[:, None]).sum(0)
    e_sun = sun_illuminance(sun, 3.0) * sun[1]
    expected = 0.25 * (e_sun + e_sky) / math.pi
    nadir = sky_radiance_numpy(sky, sun, [(0.0, -1.0, 0.0), (0.3, -0.5, 0.1)])
    # The two quadratures of the sky's irradiance (the model's 96 x 192, this
    # 160 x 320) differ by 1.3e-5.
    np.testing.assert_allclose(nadir, [expected, expected], rtol=1e-4)


def test_horizon_is_a_smooth_ramp():
    sun = sun_at(25.0, 60.0)
    sky = Sky(turbidity=2.5, ground_albedo=0.05, sun_disc=False)
    el = np.radians(np.linspace(5.0, -5.0, 2001))  # 0.005 deg steps
    d = np.stack([np.zeros_like(el), np.sin(el), -np.cos(el)], -1)
    lum = sky_radiance_numpy(sky, sun, d) @ LUMA
    steps = np.abs(np.diff(lum))
    total = abs(lum[0] - lum[-1])
    # Sky and a dark ground differ by ~90% of the horizon's luminance; spread
    # over 3 deg (600 steps), the steepest step of the smoothstep is 1.5/600 of
    # it, 0.0023 of the horizon's luminance (measured 0.00225). The bound
    # leaves room for the sky's own slope; a hard edge would put the whole
    # difference, 0.93, in one step.
    assert total > 0.9 * lum.max()
    assert steps.max() < 0.004 * lum.max()
    assert lum[-1] == pytest.approx(
        float(LUMA @ ref.ground_radiance(sky, sun)), rel=1e-9
    )


def test_sun_below_the_horizon_fades_and_warns(caplog):
    sky = Sky(turbidity=2.5, sun_disc=True)
    up = [(0.0, 1.0, 0.0)]
    at_horizon = float(sky_radiance_numpy(sky, sun_at(0.0), up)[0] @ LUMA)
    ref._warned[0] = False
    with caplog.at_level(logging.WARNING, logger="ember"):
        dusk = float(sky_radiance_numpy(sky, sun_at(-3.0), up)[0] @ LUMA)
    assert "below the horizon" in caplog.text
    night = sky_radiance_numpy(sky, sun_at(-7.0), up)[0]
    assert dusk == pytest.approx(0.5 * at_horizon, rel=1e-9)  # smoothstep(0.5)
    assert np.all(night == 0.0)


# --- the convention ------------------------------------------------------------------


def test_equirect_convention():
    np.testing.assert_allclose(equirect_direction(0.5, 0.5), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(equirect_direction(0.75, 0.5), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(equirect_direction(0.25, 0.5), [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(equirect_direction(0.0, 0.5), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(equirect_direction(0.3, 0.0), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(equirect_direction(0.3, 1.0), [0, -1, 0], atol=1e-12)
    d = equirect_direction(np.random.default_rng(1).random((5, 7)), 0.3)
    assert d.shape == (5, 7, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)


# --- bad input -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"turbidity": 1.9}, "Sky.turbidity"),
        ({"turbidity": 10.5}, "Sky.turbidity"),
        ({"turbidity": float("nan")}, "Sky.turbidity"),
        ({"turbidity": "2"}, "Sky.turbidity"),
        ({"sun_dir": (0.0, 0.0, 0.0)}, "Sky.sun_dir"),
        ({"sun_dir": (float("nan"), 1.0, 0.0)}, "Sky.sun_dir"),
        ({"sun_dir": (0.0, float("inf"), 0.0)}, "Sky.sun_dir"),
        ({"sun_dir": (0.0, 1.0)}, "Sky.sun_dir"),
        ({"sun_dir": 3.0}, "Sky.sun_dir"),
        ({"ground_albedo": -0.1}, "Sky.ground_albedo"),
        ({"ground_albedo": 1.2}, "Sky.ground_albedo"),
        ({"sun_disc": "yes"}, "Sky.sun_disc"),
    ],
)
def test_bad_sky_settings_name_the_setting(kwargs, needle):
    with pytest.raises(InputError, match=needle.replace(".", r"\.")):
        Sky(**kwargs)


def test_bad_sun_directions_name_the_setting():
    with pytest.raises(InputError, match=r"Sky\.sun_dir"):
        sky_radiance_numpy(Sky(), None, [(0, 1, 0)])
    with pytest.raises(InputError, match=r"Sky\.sun_dir"):
        sky_radiance_numpy(Sky(), (0, 0, 0), [(0, 1, 0)])
    with pytest.raises(InputError, match=r"sun_illuminance\.sun_dir"):
        sun_illuminance((0.0, float("nan"), 1.0))
    with pytest.raises(InputError, match=r"sun_illuminance\.turbidity"):
        sun_illuminance((0.0, 1.0, 0.0), 12.0)


def test_sun_dir_may_be_numpy():
    # The scene's sun often arrives as float32 from a uniform block.
    sun = np.array([0.0, 0.6, -0.8], np.float32)
    np.testing.assert_allclose(Sky().sun(sun), [0.0, 0.6, -0.8], atol=1e-7)
    assert Sky(sun_dir=tuple(sun)).sun_dir == pytest.approx((0.0, 0.6, -0.8))
    np.testing.assert_allclose(
        sun_illuminance(sun), sun_illuminance((0.0, 0.6, -0.8)), rtol=1e-6
    )
    with pytest.raises(InputError, match=r"Sky\.sun_dir"):
        Sky(sun_dir=np.array([0.0, np.nan, 1.0]))


def test_sky_normalises_its_sun_and_wins_over_the_scenes():
    sky = Sky(sun_dir=(0.0, 2.0, -2.0))
    assert sky.sun_dir == pytest.approx((0.0, math.sqrt(0.5), -math.sqrt(0.5)))
    np.testing.assert_allclose(sky.sun((1.0, 0.0, 0.0)), sky.sun_dir)
    np.testing.assert_allclose(Sky().sun((0.0, 0.0, -3.0)), [0.0, 0.0, -1.0])
