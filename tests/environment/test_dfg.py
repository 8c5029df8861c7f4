"""The DFG table against a numpy quadrature, and the furnace products the
shading relies on."""

from __future__ import annotations

import numpy as np
import pytest

from ember.environment import dfg_lut
from ember.environment.prefilter import gpu_state
from ember.gpu.resources import read_texture
from ember.reference.environment import dfg as dfg_reference

SIZE = 64


@pytest.fixture(scope="module")
def lut(gpu):
    dfg_lut(gpu, SIZE)
    tex = gpu_state(gpu).dfg[SIZE][0]
    return read_texture(gpu, tex, SIZE, SIZE, "rgba16float").astype(np.float64)


def test_dfg_is_computed_once_per_device_and_size(gpu):
    assert dfg_lut(gpu, SIZE) is dfg_lut(gpu, SIZE)


def test_dfg_matches_a_numpy_quadrature(lut):
    # every 7th texel of both axes: 100 texels from grazing to normal incidence
    # and from mirror to fully rough
    errs_g, errs_r, errs_albedo = [], [], []
    for i in range(3, SIZE, 7):
        for j in range(3, SIZE, 7):
            nov = (i + 0.5) / SIZE
            rough = (j + 0.5) / SIZE
            r_ref, g_ref = dfg_reference(nov, rough)
            r, g = lut[j, i, 0], lut[j, i, 1]
            errs_g.append(abs(g - g_ref) / g_ref)
            errs_r.append(abs(r - r_ref))
            # single-scatter directional albedo for f0 = 0.04 (a dielectric)
            alb_ref = r_ref + 0.04 * (g_ref - r_ref)
            errs_albedo.append(abs(r + 0.04 * (g - r) - alb_ref) / alb_ref)
    print(
        f"DFG g (albedo at f0=1): mean rel {np.mean(errs_g):.5f} max "
        f"{np.max(errs_g):.5f}; r: max abs {np.max(errs_r):.5f}; albedo at "
        f"f0=0.04: max rel {np.max(errs_albedo):.5f}"
    )
    # 4096 samples a texel measure about 0.1% against the quadrature; half
    # floats round to 0.05%: 1% is the bar asked of the table
    assert np.max(errs_g) < 0.01
    assert np.max(errs_r) < 0.005
    assert np.max(errs_albedo) < 0.01


def test_white_furnace_over_the_whole_table(lut):
    # a white metal (f0 = 1) in a uniform white environment reflects all of
    # it: single scattering mix(r, g, 1) = g, times the compensation 1 / g
    r, g = lut[..., 0], lut[..., 1]
    f0 = 1.0
    e = r + (g - r) * f0
    compensated = e * (1.0 + f0 * (1.0 / g - 1.0))
    print(f"furnace f0=1: worst {np.abs(compensated - 1).max():.5f}")
    assert np.abs(compensated - 1.0).max() < 0.005
    # and the table's own energy loss is what a numpy integral says, so the
    # compensation is right, not merely consistent: 1 / g against the
    # quadrature's 1 / g at every 9th texel
    for i in range(4, SIZE, 9):
        for j in range(4, SIZE, 9):
            _, g_ref = dfg_reference((i + 0.5) / SIZE, (j + 0.5) / SIZE)
            assert g_ref / g[j, i] == pytest.approx(1.0, abs=0.005)


def test_dfg_size_is_checked(gpu):
    from ember.errors import InputError

    with pytest.raises(InputError, match="DFG table size"):
        dfg_lut(gpu, 3)
