"""Float64 numpy model of the clear daylight sky: the ground truth that
``ember/sky/sky.wgsl`` is tested against, and the CPU half of
:func:`ember.sky.render_sky` (the sun's illuminance, the sky's irradiance on
the ground and the sun disc's normalisation are integrals, done here once per
render rather than per texel).

Units are physical: radiance in cd/m^2 per Rec.709 channel, illuminance in lux
per channel, so that a channel triple's Rec.709 luminance (0.2126 R + 0.7152 G
+ 0.0722 B) is the photometric quantity.

Sources
-------
- Preetham, Shirley & Smits, "A Practical Analytic Model for Daylight",
  SIGGRAPH 1999: the Perez distribution of Y, x and y with coefficients linear
  in turbidity (their appendix A.2), the zenith luminance in kcd/m^2 and the
  zenith chromaticity polynomials; the Rayleigh and Angstrom aerosol optical
  depths of their appendix A.3 (the aerosol after Angstrom with alpha = 1.3 and
  beta = 0.04608 T - 0.04586; Rayleigh after Leckner, Solar Energy 20, 1978).
- Perez, Seals & Michalsky, "All-weather model for sky luminance
  distribution", Solar Energy 50, 1993: the distribution function F.
- Kasten & Young, "Revised optical air mass tables and approximation formula",
  Applied Optics 28, 1989: the relative air mass.
- Darula, Kittler & Gueymard, "Reference luminous solar constant and solar
  luminance for illuminance calculations", Solar Energy 79, 2005: the sun's
  illuminance outside the atmosphere, 133.3 klux.
- Wyman, Sloan & Shirley, "Simple Analytic Approximations to the CIE XYZ Color
  Matching Functions", JCGT 2(2), 2013: the multi-lobe fit of the CIE 1931 2
  degree observer used to turn the sun's spectrum into XYZ.
- IEC 61966-2-1 / ITU-R BT.709: the Rec.709 primaries and D65 white.

White point: the model's chromaticities are absolute CIE 1931 xy. They go to
linear Rec.709 through the matrix built from the Rec.709 primaries and D65
white, without chromatic adaptation: a colour of D65's chromaticity (0.3127,
0.3290) comes out neutral (R = G = B), so the sky is bluish and the high sun
slightly warm, as the eye sees them under a D65-balanced display.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from ..errors import InputError
from ..settings import check_number, check_vector

log = logging.getLogger("ember")

__all__ = [
    "EXTRATERRESTRIAL_LUX",
    "HORIZON_BLEND_DEG",
    "SUN_ANGULAR_RADIUS",
    "TURBIDITY_RANGE",
    "TWILIGHT_DEG",
    "XYZ_TO_REC709",
    "air_mass",
    "cmf_xyz",
    "disc_kernel",
    "ground_radiance",
    "perez_coefficients",
    "sky_irradiance",
    "sky_model_sun",
    "sky_radiance_numpy",
    "sun_disc_radiance",
    "sun_disc_solid_angle",
    "sun_illuminance",
    "sun_spectral_transmittance",
    "unit_vector",
    "warn_below_horizon",
    "zenith_chromaticity",
    "zenith_luminance",
]

#: Turbidities the model is used over. Preetham et al.'s coefficients are
#: usually quoted for 1.7-10, but the zenith normalisation 1 + A_Y e^(B_Y)
#: goes to zero at T = 1.65: it is 0.029 at T = 1.7 (horizontal sky
#: illuminance 47 klux with the sun 60 deg up, twice that at T = 2, the
#: clearer sky the brighter), 0.077 at 1.8 and 0.167 at 2. The range starts
#: at 2, where the sky's brightness has left that pole.
TURBIDITY_RANGE = (2.0, 10.0)
#: Angular radius of the sun's disc seen from the earth (radians, 0.2655 deg).
SUN_ANGULAR_RADIUS = math.radians(0.2655)
#: The sun's illuminance at normal incidence outside the atmosphere, lux
#: (Darula, Kittler & Gueymard 2005).
EXTRATERRESTRIAL_LUX = 133.3e3
#: Below the horizon the sky hands over to the ground over this many degrees
#: (a smoothstep), so that the step between them is a ramp a prefilter can
#: resolve rather than an edge that rings.
HORIZON_BLEND_DEG = 3.0
#: The model is fitted for a sun above the horizon. Below it the sky is that of
#: a sun on the horizon, faded out smoothly until the sun is this many degrees
#: down (the end of civil twilight); the direct sun is zero.
TWILIGHT_DEG = 6.0
#: Where the texture's disc kernel is wider than the disc, its radius is this
#: many texels (the larger of a texel's height and its width at the equator).
DISC_KERNEL_TEXELS = 1.5
#: Colour temperature of the blackbody that shapes the sun's spectrum outside
#: the atmosphere (the sun's effective temperature).
SUN_TEMPERATURE_K = 5778.0
#: The view direction's cosine is kept above this in the Perez gradation term,
#: whose exp(B / cos) is already zero in float32 there.
MIN_COS = 1e-3

# --- Preetham et al. 1999, appendix A.2 -----------------------------------------
# Perez coefficients A..E for (Y, x, y), each slope * T + offset.
_PEREZ_SLOPE = np.array(
    [
        [0.1787, -0.3554, -0.0227, 0.1206, -0.0670],
        [-0.0193, -0.0665, -0.0004, -0.0641, -0.0033],
        [-0.0167, -0.0950, -0.0079, -0.0441, -0.0109],
    ]
)
_PEREZ_OFFSET = np.array(
    [
        [-1.4630, 0.4275, 5.3251, -2.5771, 0.3703],
        [-0.2592, 0.0008, 0.2125, -0.8989, 0.0452],
        [-0.2608, 0.0092, 0.2102, -1.6537, 0.0529],
    ]
)
# Zenith chromaticity: [T^2, T, 1] @ M @ [theta_s^3, theta_s^2, theta_s, 1].
_ZENITH_X = np.array(
    [
        [0.00166, -0.00375, 0.00209, 0.0],
        [-0.02903, 0.06377, -0.03202, 0.00394],
        [0.11693, -0.21196, 0.06052, 0.25886],
    ]
)
_ZENITH_Y = np.array(
    [
        [0.00275, -0.00610, 0.00317, 0.0],
        [-0.04214, 0.08970, -0.04153, 0.00516],
        [0.15346, -0.26756, 0.06670, 0.26688],
    ]
)


def _rgb_matrix() -> np.ndarray:
    """XYZ -> linear Rec.709 from the primaries and D65 (no adaptation)."""
    prim = np.array([[0.64, 0.33], [0.30, 0.60], [0.15, 0.06]])
    white_xy = np.array([0.3127, 0.3290])

    def xyz(xy):
        return np.array([xy[0] / xy[1], 1.0, (1.0 - xy[0] - xy[1]) / xy[1]])

    p = np.stack([xyz(c) for c in prim], axis=1)  # columns: R, G, B primaries
    s = np.linalg.solve(p, xyz(white_xy))  # scale each so they add to white
    return np.linalg.inv(p * s)


#: CIE XYZ -> linear Rec.709 (sRGB primaries), D65 white, no adaptation.
XYZ_TO_REC709 = _rgb_matrix()
_REC709_TO_XYZ = np.linalg.inv(XYZ_TO_REC709)


def unit_vector(owner: str, name: str, value) -> np.ndarray:
    """``value`` as a float64 unit 3-vector; InputError for anything that is not
    three finite numbers of non-zero length, naming ``owner.name``. numpy
    scalars and arrays (a float32 ``sun_dir`` from a uniform block) count as
    numbers."""
    if isinstance(value, np.ndarray) or (
        isinstance(value, (tuple, list))
        and any(isinstance(c, (np.floating, np.integer)) for c in value)
    ):
        value = [c.item() if isinstance(c, np.generic) else c for c in value]
    v = np.array(check_vector(owner, name, value, 3), np.float64)
    n = float(np.linalg.norm(v))
    if not (n > 1e-12 and math.isfinite(n)):
        raise InputError(f"{owner}.{name} must have a non-zero length, got {value!r}")
    return v / n


def _check_turbidity(owner: str, turbidity) -> float:
    check_number(owner, "turbidity", turbidity, *TURBIDITY_RANGE)
    return float(turbidity)


def perez_coefficients(turbidity: float) -> np.ndarray:
    """``(3, 5)``: Perez A..E for Y, x and y at ``turbidity``."""
    return _PEREZ_SLOPE * turbidity + _PEREZ_OFFSET


def zenith_luminance(turbidity: float, theta_s: float) -> float:
    """Preetham's zenith luminance Yz in cd/m^2 (the paper's is in kcd/m^2) for
    a sun ``theta_s`` radians from the zenith."""
    chi = (4.0 / 9.0 - turbidity / 120.0) * (math.pi - 2.0 * theta_s)
    kcd = (4.0453 * turbidity - 4.9710) * math.tan(chi) - 0.2155 * turbidity + 2.4192
    return 1000.0 * kcd


def zenith_chromaticity(turbidity: float, theta_s: float) -> tuple[float, float]:
    """Preetham's zenith chromaticity (x, y)."""
    t = np.array([turbidity * turbidity, turbidity, 1.0])
    th = np.array([theta_s**3, theta_s**2, theta_s, 1.0])
    return float(t @ _ZENITH_X @ th), float(t @ _ZENITH_Y @ th)


def _perez(coef: np.ndarray, cos_theta, gamma, cos_gamma):
    """Perez et al.'s F(theta, gamma) for each row of ``coef``; broadcasts."""
    a, b, c, d, e = (coef[:, i][:, None] for i in range(5))
    ct = np.maximum(cos_theta, MIN_COS)[None, :]
    return (1.0 + a * np.exp(b / ct)) * (
        1.0 + c * np.exp(d * gamma[None, :]) + e * (cos_gamma * cos_gamma)[None, :]
    )


def sky_model_sun(sun_dir: np.ndarray) -> tuple[np.ndarray, float]:
    """The sun direction the sky model is evaluated for and the sky's fade.

    Above the horizon that is the sun itself and 1. Below it the model (fitted
    only for a sun in the sky) takes the sun on the horizon at the same
    azimuth, faded by a smoothstep to 0 at ``TWILIGHT_DEG`` below.
    """
    s = np.asarray(sun_dir, np.float64)
    if s[1] >= 0.0:
        return s, 1.0
    flat = np.array([s[0], 0.0, s[2]])
    n = float(np.linalg.norm(flat))
    flat = flat / n if n > 1e-9 else np.array([0.0, 0.0, -1.0])
    el = math.degrees(math.asin(max(-1.0, s[1])))
    t = min(max(1.0 + el / TWILIGHT_DEG, 0.0), 1.0)
    return flat, t * t * (3.0 - 2.0 * t)


#: Whether the below-the-horizon warning was given (it is given once).
_warned = [False]


def warn_below_horizon(sun: np.ndarray) -> None:
    """Log, once, that a sun below the horizon is outside the model."""
    if sun[1] < 0.0 and not _warned[0]:
        _warned[0] = True
        log.warning(
            "ember: sky: the sun is %.1f deg below the horizon, outside the "
            "daylight model; using the sky of a sun on the horizon, faded out "
            "by %.0f deg below, and no direct sun",
            -math.degrees(math.asin(max(-1.0, float(sun[1])))),
            TWILIGHT_DEG,
        )


def _sky_rgb(turbidity: float, sun: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Sky radiance (N, 3) cd/m^2 for unit directions ``dirs`` in the upper
    hemisphere (their y is clamped at MIN_COS), no sun disc."""
    model_sun, fade = sky_model_sun(sun)
    theta_s = math.acos(min(1.0, max(-1.0, model_sun[1])))
    coef = perez_coefficients(turbidity)
    cos_g = dirs @ model_sun
    sin_g = np.linalg.norm(np.cross(dirs, model_sun), axis=1)
    gamma = np.arctan2(sin_g, cos_g)
    f = _perez(coef, dirs[:, 1], gamma, cos_g)
    f0 = _perez(
        coef, np.array([1.0]), np.array([theta_s]), np.array([math.cos(theta_s)])
    )
    zx, zy = zenith_chromaticity(turbidity, theta_s)
    zen = np.array([zenith_luminance(turbidity, theta_s), zx, zy])[:, None]
    big_y, x, y = zen * f / f0
    xyz = np.stack([x / y * big_y, big_y, (1.0 - x - y) / y * big_y], axis=1)
    # Out-of-gamut chromaticities would give negative channels, which a
    # prefilter would turn into negative light: clip them at zero.
    return np.maximum(xyz @ XYZ_TO_REC709.T, 0.0) * fade


# --- the sun --------------------------------------------------------------------


def air_mass(elevation: float) -> float:
    """Relative optical air mass at a sun ``elevation`` radians above the
    horizon (Kasten & Young 1989; 1 at the zenith, about 38 at the horizon)."""
    z = 90.0 - math.degrees(elevation)
    return 1.0 / (math.cos(math.radians(z)) + 0.50572 * (96.07995 - z) ** -1.6364)


def _lobe(lam, mu, s1, s2):
    s = np.where(lam < mu, s1, s2)
    return np.exp(-0.5 * ((lam - mu) / s) ** 2)


def cmf_xyz(lam_nm: np.ndarray) -> np.ndarray:
    """``(N, 3)`` CIE 1931 2 degree colour matching functions at ``lam_nm``, by
    Wyman, Sloan & Shirley's multi-lobe fit (2013)."""
    lam = np.asarray(lam_nm, np.float64)
    x = (
        1.056 * _lobe(lam, 599.8, 37.9, 31.0)
        + 0.362 * _lobe(lam, 442.0, 16.0, 26.7)
        - 0.065 * _lobe(lam, 501.1, 20.4, 26.2)
    )
    y = 0.821 * _lobe(lam, 568.8, 46.9, 40.5) + 0.286 * _lobe(lam, 530.9, 16.3, 31.1)
    z = 1.217 * _lobe(lam, 437.0, 11.8, 36.0) + 0.681 * _lobe(lam, 459.0, 26.0, 13.8)
    return np.stack([x, y, z], axis=1)


#: Wavelengths (nm) the sun's spectrum is integrated over.
WAVELENGTHS_NM = np.arange(380.0, 781.0, 5.0)


def _planck(lam_nm: np.ndarray, temperature: float) -> np.ndarray:
    """Blackbody spectral shape (relative) at ``temperature`` kelvin."""
    lam = lam_nm * 1e-9
    c2 = 1.438776877e-2  # second radiation constant, m K
    return lam**-5 / np.expm1(c2 / (lam * temperature))


def sun_spectral_transmittance(
    lam_nm: np.ndarray, turbidity: float, elevation: float
) -> np.ndarray:
    """Direct-beam transmittance of the atmosphere at ``lam_nm``: Rayleigh and
    aerosol extinction along the air mass (Preetham et al. appendix A.3).
    Ozone, mixed gases and water vapour, which absorb a few percent in the
    visible, are left out."""
    lam_um = np.asarray(lam_nm, np.float64) / 1000.0
    m = air_mass(elevation)
    beta = 0.04608 * turbidity - 0.04586
    tau = 0.008735 * lam_um**-4.08 + beta * lam_um**-1.3
    return np.exp(-m * tau)


def sun_illuminance(sun_dir, turbidity: float = 2.5) -> np.ndarray:
    """The direct sun's illuminance at normal incidence, ``(r, g, b)`` lux.

    The sun's spectrum outside the atmosphere is a 5778 K blackbody scaled to
    the luminous solar constant (133.3 klux), attenuated by Rayleigh and
    aerosol extinction along the air mass at the sun's elevation, turned into
    XYZ with the CIE 1931 observer and into linear Rec.709. Zero when the sun
    is below the horizon. This is what ember's ``sun_color`` (colour times
    illuminance in lux) should be for a sky of ``turbidity``.

    Parameters
    ----------
    sun_dir
        Unit vector toward the sun (world +Y up); normalised here.
    turbidity
        Atmospheric turbidity, 1.7-10.
    """
    s = unit_vector("sun_illuminance", "sun_dir", sun_dir)
    t = _check_turbidity("sun_illuminance", turbidity)
    if s[1] <= 0.0:
        return np.zeros(3)
    el = math.asin(min(1.0, float(s[1])))
    lam = WAVELENGTHS_NM
    cmf = cmf_xyz(lam)
    etr = _planck(lam, SUN_TEMPERATURE_K)
    scale = EXTRATERRESTRIAL_LUX / float(etr @ cmf[:, 1])
    xyz = scale * ((etr * sun_spectral_transmittance(lam, t, el)) @ cmf)
    return XYZ_TO_REC709 @ xyz


def sun_disc_solid_angle() -> float:
    """Solid angle of the sun's disc, steradians (about 6.7e-5)."""
    return 2.0 * math.pi * (1.0 - math.cos(SUN_ANGULAR_RADIUS))


def sun_disc_radiance(sun_dir, turbidity: float = 2.5) -> np.ndarray:
    """Radiance of the sun's disc, ``(r, g, b)`` cd/m^2: the illuminance over
    the disc's solid angle (a uniform disc, no limb darkening), for a
    background pass that draws the disc itself."""
    return sun_illuminance(sun_dir, turbidity) / sun_disc_solid_angle()


def disc_kernel(sun: np.ndarray, width: int, height: int) -> tuple[float, float]:
    """The sun disc's footprint in a ``width`` x ``height`` equirect texture.

    The disc (0.27 deg) is smaller than a texel, so the texture draws it as the
    bump ``w = (1 - c^2 / rc^2)^2`` of the chord ``c = |d - sun|``, with an
    angular radius of ``DISC_KERNEL_TEXELS`` texels (or the disc's own where
    that is larger), scaled so that the sum over the texture's texel centres of
    ``w * texel solid angle`` is 1. Returns ``(rc^2, that sum)``; a texel's
    radiance is then the illuminance times ``w / sum``, and the texture carries
    exactly the sun's illuminance.
    """
    texel = max(math.pi / height, 2.0 * math.pi / width)
    radius = max(SUN_ANGULAR_RADIUS, DISC_KERNEL_TEXELS * texel)
    rc2 = (2.0 * math.sin(0.5 * radius)) ** 2
    theta_s = math.acos(min(1.0, max(-1.0, float(sun[1]))))
    rows = np.arange(height)
    theta = (rows + 0.5) / height * math.pi
    near = rows[np.abs(theta - theta_s) <= radius + math.pi / height]
    u = (np.arange(width) + 0.5) / width
    v = (near + 0.5) / height
    d = equirect_directions(u[None, :], v[:, None]).reshape(-1, 3)
    c2 = ((d - sun[None, :]) ** 2).sum(axis=1)
    w = np.maximum(1.0 - c2 / rc2, 0.0) ** 2
    band = np.cos(near / height * math.pi) - np.cos((near + 1) / height * math.pi)
    omega = np.repeat(band * 2.0 * math.pi / width, width)
    return rc2, float((w * omega).sum())


def equirect_directions(u, v) -> np.ndarray:
    """Directions of equirect coordinates (see :func:`ember.sky.equirect_direction`)."""
    u = np.asarray(u, np.float64)
    v = np.asarray(v, np.float64)
    phi = (u - 0.5) * 2.0 * math.pi
    theta = v * math.pi
    st = np.sin(theta)
    return np.stack(
        np.broadcast_arrays(st * np.sin(phi), np.cos(theta), -st * np.cos(phi)),
        axis=-1,
    )


# --- the whole environment ------------------------------------------------------

#: Quadrature of the sky's irradiance: midpoint rule in (theta, phi).
_IRR_THETA, _IRR_PHI = 96, 192


def sky_irradiance(turbidity: float, sun: np.ndarray) -> np.ndarray:
    """Illuminance on a horizontal plane from the sky alone (no sun disc),
    ``(r, g, b)`` lux: the integral of radiance times cos(theta) over the upper
    hemisphere, by the midpoint rule (96 x 192; converged to 1e-4 here)."""
    th = (np.arange(_IRR_THETA) + 0.5) / _IRR_THETA * (0.5 * math.pi)
    ph = (np.arange(_IRR_PHI) + 0.5) / _IRR_PHI * (2.0 * math.pi)
    tt, pp = np.meshgrid(th, ph, indexing="ij")
    st = np.sin(tt)
    dirs = np.stack([st * np.sin(pp), np.cos(tt), -st * np.cos(pp)], -1).reshape(-1, 3)
    w = (np.cos(tt) * st).reshape(-1) * (0.5 * math.pi / _IRR_THETA)
    w *= 2.0 * math.pi / _IRR_PHI
    return w @ _sky_rgb(turbidity, sun, dirs)


def ground_radiance(sky, sun: np.ndarray) -> np.ndarray:
    """The ground's radiance, ``(r, g, b)`` cd/m^2: a Lambertian plane of the
    sky's albedo lit by the direct sun and the sky,
    ``albedo * (E_sun * max(sin elevation, 0) + E_sky) / pi``."""
    e_sun = sun_illuminance(sun, sky.turbidity) * max(float(sun[1]), 0.0)
    e_sky = sky_irradiance(sky.turbidity, sun)
    return sky.ground_albedo * (e_sun + e_sky) / math.pi


def sky_radiance_numpy(sky, sun_dir, directions, *, size=None) -> np.ndarray:
    """Radiance of the sky, the ground and the sun disc toward ``directions``.

    Parameters
    ----------
    sky
        A :class:`ember.sky.Sky`.
    sun_dir
        The scene's sun (unit vector toward it, +Y up); ``sky.sun_dir`` wins
        when set.
    directions
        ``(N, 3)`` directions (normalised here).
    size
        ``(width, height)`` of an equirect texture: the sun disc is then the
        texture's energy-preserving bump (see :func:`disc_kernel`), as
        :func:`ember.sky.render_sky` draws it. None (default): the physical
        disc, a uniform 0.2655 deg disc of radiance :func:`sun_disc_radiance`.

    Returns
    -------
    numpy.ndarray
        ``(N, 3)`` float64 radiance, cd/m^2 per Rec.709 channel.
    """
    sun = sky.sun(sun_dir)
    warn_below_horizon(sun)
    d = np.asarray(directions, np.float64).reshape(-1, 3)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    # Below the horizon: the sky at the horizon straight above, blended into
    # the ground by a smoothstep of depth below it.
    flat = d * np.array([1.0, 0.0, 1.0])
    n = np.linalg.norm(flat, axis=1, keepdims=True)
    flat = np.where(n > 1e-6, flat / np.maximum(n, 1e-6), np.array([0.0, 0.0, -1.0]))
    look = np.where(d[:, 1:2] >= 0.0, d, flat)
    out = _sky_rgb(sky.turbidity, sun, look)
    t = np.clip(-d[:, 1] / math.sin(math.radians(HORIZON_BLEND_DEG)), 0.0, 1.0)
    t = t * t * (3.0 - 2.0 * t)
    out = out + t[:, None] * (ground_radiance(sky, sun)[None, :] - out)
    if sky.sun_disc:
        e = sun_illuminance(sun, sky.turbidity)
        if size is None:
            cos_r = math.cos(SUN_ANGULAR_RADIUS)
            inside = (d @ sun) >= cos_r
            out = out + inside[:, None] * (e / sun_disc_solid_angle())[None, :]
        else:
            rc2, norm = disc_kernel(sun, int(size[0]), int(size[1]))
            c2 = ((d - sun[None, :]) ** 2).sum(axis=1)
            w = np.maximum(1.0 - c2 / rc2, 0.0) ** 2
            out = out + w[:, None] * (e / norm)[None, :]
    return out
