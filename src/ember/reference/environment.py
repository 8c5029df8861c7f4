"""CPU ground truths of the environment prefilter (numpy, float64).

:func:`prefiltered_radiance` is the Monte-Carlo GGX integral that the radiance
mips approximate, under the same split-sum assumption N = V = R ("Real Shading
in Unreal Engine 4", Karis 2013), but from the full-resolution equirect with
lobe and luminance sampling combined by multiple importance sampling, instead
of filtered importance sampling of a cube. :func:`irradiance` sums every
texel of the map. :func:`dfg` is the directional albedo table by
Gauss-Legendre quadrature over the half vector. :func:`sh9_irradiance` is
the 9-coefficient spherical-harmonic irradiance (Ramamoorthi and Hanrahan
2001) that the irradiance cube was measured against.
"""

from __future__ import annotations

import numpy as np

from ..environment.equirect import (
    direction_to_equirect,
    equirect_direction,
    texel_directions,
)

__all__ = [
    "bilinear_equirect",
    "dfg",
    "fibonacci_directions",
    "irradiance",
    "prefiltered_radiance",
    "prefiltered_radiance_sum",
    "sh9_irradiance",
]


def fibonacci_directions(n: int) -> np.ndarray:
    """``n`` unit directions spread evenly over the sphere (a Fibonacci
    lattice), ``(n, 3)``."""
    i = np.arange(n) + 0.5
    y = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - y * y)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], axis=-1)


def bilinear_equirect(equirect: np.ndarray, directions) -> np.ndarray:
    """Bilinear reads of ``equirect`` along ``directions`` ``(..., 3)``: texel
    centres at ``(i + 0.5) / W``, u wrapping around and v clamped at the poles."""
    img = np.asarray(equirect, np.float64)
    h, w = img.shape[:2]
    u, v = direction_to_equirect(directions)
    x = u * w - 0.5
    y = v * h - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    x0 = x0.astype(np.int64) % w
    x1 = (x0 + 1) % w
    y1 = np.clip(y0.astype(np.int64) + 1, 0, h - 1)
    y0 = np.clip(y0.astype(np.int64), 0, h - 1)
    top = img[y0, x0] * (1 - fx) + img[y0, x1] * fx
    bottom = img[y1, x0] * (1 - fx) + img[y1, x1] * fx
    return top * (1 - fy) + bottom * fy


def _frame(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    up = np.where(np.abs(n[:, 2:3]) > 0.999, [[1.0, 0, 0]], [[0, 0, 1.0]])
    tx = np.cross(up, n)
    tx /= np.linalg.norm(tx, axis=1, keepdims=True)
    return tx, np.cross(n, tx)


def _luminance_sampler(img: np.ndarray):
    """Texel probabilities proportional to luminance times solid angle, their
    cumulative sum, each texel's solid angle and the rows' cosine edges."""
    h, w = img.shape[:2]
    _, omega = texel_directions(h, w)
    lum = img @ np.array([0.2126, 0.7152, 0.0722])
    weight = (np.maximum(lum, 0.0) * omega).ravel()
    total = weight.sum()
    if not total > 0.0:
        return None
    prob = weight / total
    cdf = np.cumsum(prob)
    cdf[-1] = 1.0
    edges = np.cos(np.arange(h + 1) * np.pi / h)
    return prob, cdf, omega.ravel(), edges


def _texel_of(directions, h: int, w: int) -> np.ndarray:
    u, v = direction_to_equirect(directions)
    i = np.clip((v * h).astype(np.int64), 0, h - 1)
    j = np.clip((u * w).astype(np.int64), 0, w - 1)
    return i * w + j


def prefiltered_radiance(
    equirect: np.ndarray,
    directions,
    roughness: float,
    samples: int = 4096,
    seed: int = 0,
) -> np.ndarray:
    """The GGX-prefiltered radiance along each of ``directions`` ``(N, 3)``, by
    Monte Carlo: the NoL-weighted mean of the map over the GGX lobe (alpha =
    roughness^2) around N = V, the split-sum lobe that the radiance mips
    approximate, from ``samples`` random directions per direction, ``(N, 3)``.

    Half the samples are GGX half vectors from jittered strata (Walter et al.
    2007, eq. 35-36), half are texels drawn in proportion to their luminance
    times solid angle, each at a uniform point of its solid angle; the two
    are combined by multiple importance sampling with the balance heuristic
    (Veach and Guibas 1995). Lobe sampling alone misses a small, bright sun:
    on the 1k Venice map at roughness 1 it lands on it about once in 400,000
    samples, and its error at 4096 samples was about 6%. The map is read as
    one constant per texel, the function :func:`prefiltered_radiance_sum`
    integrates exactly, so the two agree as the samples grow. The ratio of
    the two sums (radiance-weighted over weight) is the lobe's mean.
    """
    img = np.asarray(equirect, np.float64)[..., :3]
    h, w = img.shape[:2]
    n = np.asarray(directions, np.float64).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    if roughness <= 0.0:
        return bilinear_equirect(equirect, n)
    a = roughness * roughness
    a2 = a * a
    rng = np.random.default_rng(seed)
    flat = img.reshape(-1, 3)
    env = _luminance_sampler(img)
    n_env = samples // 2 if env is not None else 0
    n_ggx = samples - n_env
    k = int(np.ceil(np.sqrt(n_ggx)))
    grid = np.stack(np.meshgrid(np.arange(k), np.arange(k)), -1).reshape(-1, 2)
    n_ggx = len(grid)
    tx, ty = _frame(n)
    out = np.empty((len(n), 3))

    def pdf_ggx(nol):
        # pdf of L for N = V: D(N.H) (N.H) / (4 V.H) = D(N.H) / 4
        noh2 = 0.5 * (1.0 + nol)
        return a2 / (np.pi * (noh2 * (a2 - 1.0) + 1.0) ** 2) * 0.25

    def pdf_env(ll):
        if env is None:
            return np.zeros(len(ll))
        t = _texel_of(ll, h, w)
        return env[0][t] / env[2][t]

    for i in range(len(n)):
        xi = (grid + rng.random(grid.shape)) / k
        phi = 2.0 * np.pi * xi[:, 0]
        cos_t = np.sqrt((1.0 - xi[:, 1]) / (1.0 + (a2 - 1.0) * xi[:, 1]))
        sin_t = np.sqrt(np.maximum(1.0 - cos_t * cos_t, 0.0))
        hv = (
            (sin_t * np.cos(phi))[:, None] * tx[i]
            + (sin_t * np.sin(phi))[:, None] * ty[i]
            + cos_t[:, None] * n[i]
        )
        dirs = [2.0 * cos_t[:, None] * hv - n[i]]
        if n_env:
            _, cdf, _, edges = env
            # stratified draws along the cumulative distribution
            r = (np.arange(n_env) + rng.random(n_env)) / n_env
            t = np.minimum(np.searchsorted(cdf, r, side="right"), len(cdf) - 1)
            row, col = np.divmod(t, w)
            y = edges[row] + (edges[row + 1] - edges[row]) * rng.random(n_env)
            u = (col + rng.random(n_env)) / w
            v = np.arccos(np.clip(y, -1.0, 1.0)) / np.pi
            dirs.append(equirect_direction(u, v))
        ll = np.concatenate(dirs)
        ll /= np.linalg.norm(ll, axis=1, keepdims=True)
        nol = ll @ n[i]
        keep = nol > 0.0
        ll, nol = ll[keep], nol[keep]
        pg = pdf_ggx(nol)
        # integrand weight pdf_ggx * NoL, over the balance heuristic's mixture
        wgt = pg * nol / (n_ggx * pg + n_env * pdf_env(ll))
        radiance = flat[_texel_of(ll, h, w)]
        out[i] = (radiance * wgt[:, None]).sum(0) / wgt.sum()
    return out


def prefiltered_radiance_sum(
    equirect: np.ndarray, directions, roughness: float
) -> np.ndarray:
    """The value :func:`prefiltered_radiance` converges to, without its noise:
    the same NoL-weighted GGX mean as a sum over every texel of the map, each
    weighted by the pdf of its direction, NoL and its exact solid angle. With
    N = V the half vector's N.H is sqrt((1 + N.L) / 2) and the pdf of L is
    D(N.H) / 4, so the weight depends on N.L alone. For roughness >= 0.2 on a
    map of 1024 x 512 or finer (the lobe then spans at least a dozen texels).

    The lobe is taken as constant over each texel, which is where it and the
    Monte-Carlo integral part at low roughness.
    """
    img = np.asarray(equirect, np.float64)
    h, w = img.shape[:2]
    d, omega = texel_directions(h, w)
    d = d.reshape(-1, 3)
    om = omega.reshape(-1)
    rad = img.reshape(-1, 3)
    a2 = (roughness * roughness) ** 2
    n = np.asarray(directions, np.float64).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    out = np.empty((len(n), 3))
    for s in range(0, len(n), 16):
        c = n[s : s + 16] @ d.T
        noh2 = 0.5 * (1.0 + c)
        ggx = a2 / (np.pi * (noh2 * (a2 - 1.0) + 1.0) ** 2)
        wgt = ggx * 0.25 * np.maximum(c, 0.0) * om
        out[s : s + 16] = (wgt @ rad) / wgt.sum(axis=1, keepdims=True)
    return out


def irradiance(equirect: np.ndarray, normals) -> np.ndarray:
    """E(n) / pi for each of ``normals`` ``(N, 3)``: the sum over every texel of
    the map of radiance * max(n.d, 0) * its exact solid angle, over pi."""
    img = np.asarray(equirect, np.float64)
    h, w = img.shape[:2]
    d, omega = texel_directions(h, w)
    d = d.reshape(-1, 3)
    weighted = img.reshape(-1, 3) * omega.reshape(-1, 1)
    n = np.asarray(normals, np.float64).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    out = np.empty((len(n), 3))
    for s in range(0, len(n), 16):
        cos = np.maximum(n[s : s + 16] @ d.T, 0.0)
        out[s : s + 16] = cos @ weighted
    return out / np.pi


def _sh9_basis(d: np.ndarray) -> np.ndarray:
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    return np.stack(
        [
            np.full_like(x, 0.282095),
            0.488603 * y,
            0.488603 * z,
            0.488603 * x,
            1.092548 * x * y,
            1.092548 * y * z,
            0.315392 * (3 * z * z - 1),
            1.092548 * x * z,
            0.546274 * (x * x - y * y),
        ],
        axis=-1,
    )


def sh9_irradiance(equirect: np.ndarray, normals) -> np.ndarray:
    """E(n) / pi from the map's 9 spherical-harmonic coefficients, with the
    cosine lobe's band factors pi, 2 pi / 3, pi / 4 (Ramamoorthi and Hanrahan,
    "An Efficient Representation for Irradiance Environment Maps", 2001)."""
    img = np.asarray(equirect, np.float64)
    h, w = img.shape[:2]
    d, omega = texel_directions(h, w)
    basis = _sh9_basis(d.reshape(-1, 3))
    coeffs = basis.T @ (img.reshape(-1, 3) * omega.reshape(-1, 1))
    band = np.array([np.pi] + [2 * np.pi / 3] * 3 + [np.pi / 4] * 5)
    n = np.asarray(normals, np.float64).reshape(-1, 3)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    return _sh9_basis(n) @ (coeffs * band[:, None]) / np.pi


def _v_smith_correlated(nov, nol, a):
    a2 = a * a
    gv = nol * np.sqrt(nov * nov * (1 - a2) + a2)
    gl = nov * np.sqrt(nol * nol * (1 - a2) + a2)
    return 0.5 / (gv + gl)


def dfg(nov: float, roughness: float, nodes: int = 256) -> tuple[float, float]:
    """``(integral of Gv Fc, integral of Gv)`` for one N.V and perceptual
    roughness (see ``dfg.wgsl``), by Gauss-Legendre quadrature over the half
    vector: its polar angle through the GGX distribution's cumulative
    ``xi`` (so the narrow lobes of low roughness get their nodes) and its
    azimuth, ``nodes`` points each."""
    a = roughness * roughness
    g, wg = np.polynomial.legendre.leggauss(nodes)
    xi = 0.5 * (g + 1)
    wxi = 0.5 * wg
    phi = np.pi * (g + 1)
    wphi = np.pi * wg
    cos_t = np.sqrt((1 - xi) / (1 + (a * a - 1) * xi))[:, None]
    sin_t = np.sqrt(np.maximum(1 - cos_t * cos_t, 0))
    hx = sin_t * np.cos(phi)[None, :]
    hz = np.broadcast_to(cos_t, hx.shape)
    sin_v = np.sqrt(1 - nov * nov)
    voh = sin_v * hx + nov * hz
    nol = 2 * voh * hz - nov
    ok = (nol > 0) & (voh > 0)
    # integrand over (xi, phi) with d omega_h = D NoH dxi dphi / (2 pi) ... the
    # pdf of xi and phi is 1 / (2 pi) in these coordinates, so
    # integral f NoL d omega_l = integral (f NoL / pdf_l) dxi dphi / (2 pi)
    nol_c = np.where(ok, nol, 1.0)
    gv = np.where(ok, _v_smith_correlated(nov, nol_c, a) * 4 * voh * nol_c / hz, 0.0)
    fc = np.where(ok, (1 - voh) ** 5, 0.0)
    w = wxi[:, None] * wphi[None, :] / (2 * np.pi)
    return float((gv * fc * w).sum()), float((gv * w).sum())
