"""The GPU prefilter against the CPU ground truths of
ember.reference.environment: cube orientation, the GGX mips, the irradiance
cube, and uniform maps (a furnace: every level must return the map's value)."""

from __future__ import annotations

import numpy as np
import pytest

from ember.environment import (
    direction_to_equirect,
    equirect_direction,
    load_equirect,
    mip_count_for,
    prefilter_environment,
    sample_cube,
)
from ember.reference import environment as ref

from ..conftest import asset
from .maps import synthetic_sky

VENICE = "envmap_venice_sunset_1k/venice_sunset_1k.hdr"


def test_equirect_helpers_follow_the_convention():
    # v = 0 is the zenith, u = 0.5 looks toward -Z, u = 0.75 toward +X
    np.testing.assert_allclose(equirect_direction(0.3, 0.0), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(equirect_direction(0.5, 0.5), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(equirect_direction(0.75, 0.5), [1, 0, 0], atol=1e-12)
    d = ref.fibonacci_directions(50)
    u, v = direction_to_equirect(d)
    np.testing.assert_allclose(equirect_direction(u, v), d, atol=1e-12)


def test_mip_count():
    assert [mip_count_for(s) for s in (16, 128, 256, 2048)] == [2, 5, 6, 9]


@pytest.mark.parametrize(
    "direction",
    [
        (1, 0, 0),
        (-1, 0, 0),
        (0, 1, 0),
        (0, -1, 0),
        (0, 0, 1),
        (0, 0, -1),
        (0.48, 0.6, -0.64),
    ],
)
def test_a_bright_spot_comes_back_along_its_direction(gpu, direction):
    # a bright disc 3 degrees in radius on a black map (a disc, not a texel, so
    # that it is one at the poles too); the cube read along every direction of
    # a dense lattice must peak at the disc's centre
    w = 256
    h = w // 2
    spot = np.asarray(direction, np.float64)
    spot /= np.linalg.norm(spot)
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    texels = equirect_direction(u[None, :], v[:, None])
    inside = texels @ spot > np.cos(np.radians(3.0))
    img = np.zeros((h, w, 3), np.float32)
    img[inside] = 1000.0
    maps = prefilter_environment(gpu, img, size=32, cache=False)
    dirs = ref.fibonacci_directions(4000)
    got = sample_cube(gpu, maps.radiance_view, dirs, 0.0)[:, 0]
    peak = dirs[np.argmax(got)]
    # the lattice's points are about 3.2 degrees apart: the peak must be within
    # 4 degrees of the centre
    angle = np.degrees(np.arccos(np.clip(peak @ spot, -1, 1)))
    assert angle < 4.0, f"spot toward {spot} came back toward {peak}"
    # and nothing arrives from the opposite side (a mirrored face)
    assert got[dirs @ spot < 0].max() == 0.0


def test_a_uniform_map_is_uniform_on_every_level(gpu):
    # furnace: a 1 x 1 map is a uniform environment; every roughness and the
    # irradiance (E / pi of a uniform radiance is the radiance) return it
    img = np.full((1, 1, 3), (0.25, 1.0, 4.0), np.float32)
    maps = prefilter_environment(gpu, img, size=32, cache=False)
    dirs = ref.fibonacci_directions(64)
    for lod in np.linspace(0, maps.mip_count - 1, 7):
        got = sample_cube(gpu, maps.radiance_view, dirs, lod)[:, :3]
        # half floats hold 1 part in 2048
        np.testing.assert_allclose(
            got, np.broadcast_to(img[0, 0], got.shape), rtol=2e-3
        )
    irr = sample_cube(gpu, maps.irradiance_view, dirs, 0.0)[:, :3]
    # the solid angles of 6 x 32 x 32 texels sum to 4 pi to 1e-6; the rest is
    # half-float rounding of the sum
    np.testing.assert_allclose(irr, np.broadcast_to(img[0, 0], irr.shape), rtol=3e-3)


def _relative(gpu_values, reference):
    rel = np.abs(gpu_values - reference) / np.maximum(reference, 1e-6)
    return rel.mean(), rel.max()


def test_synthetic_sky_against_the_references(gpu):
    img = synthetic_sky(512)
    maps = prefilter_environment(gpu, img, size=64, cache=False)
    assert maps.mip_count == 4  # roughness 0, 1/3, 2/3, 1
    dirs = ref.fibonacci_directions(96)
    for m in range(1, maps.mip_count):
        rough = m / (maps.mip_count - 1)
        want = ref.prefiltered_radiance_sum(img, dirs, rough)
        got = sample_cube(gpu, maps.radiance_view, dirs, maps.lod(rough))[:, :3]
        mean, worst = _relative(got, want)
        print(f"synthetic roughness {rough:.2f}: mean {mean:.4f} max {worst:.4f}")
        assert mean < 0.02
        # the Monte-Carlo integral agrees with the texel sum on a map whose
        # sun is a few degrees wide (4096 stratified samples: about 0.3%)
        mc = ref.prefiltered_radiance(img, dirs[:24], rough, samples=4096)
        assert _relative(mc, want[:24])[0] < 0.01
        # and the GPU's mips against the Monte-Carlo integral itself, as the
        # issue states the proof (4096 samples a direction): mean under 2%
        mc_mean, mc_worst = _relative(got[:24], mc)
        print(f"  against Monte Carlo (4096): mean {mc_mean:.4f} max {mc_worst:.4f}")
        assert mc_mean < 0.02
    want = ref.irradiance(img, dirs)
    got = sample_cube(gpu, maps.irradiance_view, dirs, 0.0)[:, :3]
    mean, worst = _relative(got, want)
    print(f"synthetic irradiance: mean {mean:.4f} max {worst:.4f}")
    assert mean < 0.01


@pytest.fixture(scope="module")
def venice(gpu):
    img = load_equirect(asset(VENICE))
    return img, prefilter_environment(gpu, img, size=256, cache=False)


def test_venice_specular_mips_match_the_ground_truth(gpu, venice):
    img, maps = venice
    assert maps.mip_count == 6  # mip m is roughness m / 5: 0.2 ... 1.0 exactly
    dirs = ref.fibonacci_directions(128)
    means, mc_means = {}, {}
    for rough in (0.2, 0.4, 0.6, 0.8, 1.0):
        want = ref.prefiltered_radiance_sum(img, dirs, rough)
        got = sample_cube(gpu, maps.radiance_view, dirs, maps.lod(rough))[:, :3]
        means[rough], worst = _relative(got, want)
        # the proof as the issue states it: the CPU Monte-Carlo GGX integral
        # of the same map, 4096 samples per direction
        mc = ref.prefiltered_radiance(img, dirs, rough, samples=4096)
        mc_means[rough], mc_worst = _relative(got, mc)
        print(
            f"venice roughness {rough:.1f}: texel sum mean {means[rough]:.4f} "
            f"max {worst:.4f}; Monte Carlo (4096) mean {mc_means[rough]:.4f} "
            f"max {mc_worst:.4f}"
        )
    # measured 0.2-1.0% against either (1.0% at roughness 1, where the 8 x 8
    # mip is coarsest)
    assert max(means.values()) < 0.015
    assert max(mc_means.values()) < 0.015


def test_venice_between_mips_is_trilinear(gpu, venice):
    # a roughness between two mips blends their lobes, as the shading will;
    # that is not the lobe of the roughness in between, and the figures say by
    # how much (measured 0.6-2.5%, worst next to the sharp mip 0)
    img, maps = venice
    dirs = ref.fibonacci_directions(64)
    worst_mean = 0.0
    for rough in (0.3, 0.5, 0.7, 0.9):
        want = ref.prefiltered_radiance_sum(img, dirs, rough)
        got = sample_cube(gpu, maps.radiance_view, dirs, maps.lod(rough))[:, :3]
        mean, worst = _relative(got, want)
        worst_mean = max(worst_mean, mean)
        print(
            f"venice roughness {rough:.1f} (lod {maps.lod(rough)}): mean "
            f"{mean:.4f} max {worst:.4f}"
        )
    # 2.5% measured at roughness 0.3; the margin is for other drivers' filtering
    assert worst_mean < 0.04


def test_venice_irradiance_matches_the_brute_force_integral(gpu, venice):
    img, maps = venice
    dirs = ref.fibonacci_directions(128)
    want = ref.irradiance(img, dirs)
    got = sample_cube(gpu, maps.irradiance_view, dirs, 0.0)[:, :3]
    mean, worst = _relative(got, want)
    sh_mean, sh_worst = _relative(ref.sh9_irradiance(img, dirs), want)
    print(
        f"venice irradiance cube: mean {mean:.4f} max {worst:.4f}; "
        f"SH9: mean {sh_mean:.4f} max {sh_worst:.4f}"
    )
    # measured 0.16% mean, 1.4% at worst (normals at which the sun sets)
    assert mean < 0.01
    assert worst < 0.03


def test_a_sun_smaller_than_a_cube_texel_keeps_its_energy(gpu):
    # a 0.6-degree sun on a 1024 x 512 map and a 32-texel cube (2.8-degree
    # texels): one read per cube texel would hit or miss it; the supersampled
    # conversion keeps its energy, which the irradiance shows
    w, h = 1024, 512
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    d = equirect_direction(u[None, :], v[:, None])
    sun = np.array([0.3, 0.4, -0.866])
    sun /= np.linalg.norm(sun)
    img = np.full((h, w, 3), 0.05, np.float32)
    img[d @ sun > np.cos(np.radians(0.6))] = 5000.0
    maps = prefilter_environment(gpu, img, size=32, cache=False)
    dirs = ref.fibonacci_directions(64)
    want = ref.irradiance(img, dirs)
    got = sample_cube(gpu, maps.irradiance_view, dirs, 0.0)[:, :3]
    mean, worst = _relative(got, want)
    print(f"small sun irradiance: mean {mean:.4f} max {worst:.4f}")
    # measured 0.55% (the rest is the 32-texel source's quadrature near the
    # terminator); reading each map texel once measured 1.8%, twice 1.0%
    assert mean < 0.01


def test_venice_monte_carlo_converges_to_the_texel_sum(venice):
    # the texel sum is the value the Monte-Carlo integral converges to. Lobe
    # samples alone hit the small, bright sun rarely (about 6% off at
    # roughness 1 with 4096); sampling texels by luminance as well, combined
    # by multiple importance sampling, measured 0.2-0.6% mean at every level
    img, _ = venice
    dirs = ref.fibonacci_directions(48)
    for rough in (0.2, 0.4, 0.6, 0.8, 1.0):
        mc = ref.prefiltered_radiance(img, dirs, rough, samples=4096)
        mean, worst = _relative(mc, ref.prefiltered_radiance_sum(img, dirs, rough))
        print(
            f"venice Monte Carlo (4096) vs texel sum, roughness {rough}: mean "
            f"{mean:.4f} max {worst:.4f}"
        )
        assert mean < 0.01
    # and more samples get closer: the integral converges, not just agrees
    coarse = ref.prefiltered_radiance(img, dirs[:16], 1.0, samples=256, seed=1)
    fine = ref.prefiltered_radiance(img, dirs[:16], 1.0, samples=16384, seed=1)
    want = ref.prefiltered_radiance_sum(img, dirs[:16], 1.0)
    assert _relative(fine, want)[0] < 0.5 * _relative(coarse, want)[0]


def test_a_large_filter_shows_its_progress_and_filters_the_same(
    gpu, monkeypatch, capfd
):
    # from PROGRESS_FROM_SIZE the filter goes one face of one mip at a time,
    # waiting for each, under a progress bar; the result is the same
    from ember.environment import prefilter

    img = synthetic_sky(256)
    whole = prefilter_environment(gpu, img, size=32, cache=False)
    capfd.readouterr()
    monkeypatch.setattr(prefilter, "PROGRESS_FROM_SIZE", 32)
    split = prefilter_environment(gpu, img, size=32, cache=False)
    assert "environment prefilter 32" in capfd.readouterr().err
    dirs = ref.fibonacci_directions(256)
    for lod in range(whole.mip_count):
        a = sample_cube(gpu, whole.radiance_view, dirs, float(lod))
        b = sample_cube(gpu, split.radiance_view, dirs, float(lod))
        np.testing.assert_array_equal(a, b)
