"""The ray-traced AO reference against closed forms, and the comparison."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ember.reference.shadows import have_ray_caster
from ember.renderer import Renderer
from ember.view import View

from .scenes import corner_ao, corner_scene, floor_x, top_camera

pytestmark = pytest.mark.skipif(
    not have_ray_caster(), reason="embreex (the reference extra) is not installed"
)

W, H = 96, 64


def _reference(scene, spec, radius, rays=256, **kw):
    from ember.reference.ao import reference_ao

    f = Renderer(W, H, View(aovs=("normal", "depth"), shadows=None)).render(scene, spec)
    return reference_ao(
        scene,
        spec,
        W,
        H,
        radius=radius,
        normals=f.normal,
        depth=f.depth,
        rays=rays,
        **kw,
    )


def test_an_open_floor_is_open(gpu):
    spec = top_camera()
    ref = _reference(corner_scene(wall=False), spec, 0.5, rays=64)
    x = floor_x(W, H, spec)
    # every pixel over the floor (x > 0) but the few at its very edge
    assert ref.valid[x > 0.05].all()
    assert np.nanmin(ref.ao) == 1.0
    assert np.nanmin(ref.screen) == 1.0


@pytest.mark.parametrize("radius", [0.25, 0.6])
def test_the_corner_matches_its_closed_form(gpu, radius):
    spec = top_camera()
    ref = _reference(corner_scene(), spec, radius)
    x = floor_x(W, H, spec)
    floor = ref.valid & (x > 0.02)
    want = corner_ao(x[floor], radius)
    err = np.abs(ref.ao[floor] - want)
    # 256 stratified rays a pixel: measured 0.0006 / 0.0015 mean and 0.03
    # at worst (one pixel's sampling noise)
    print(f"radius {radius}: mean {err.mean():.4f} max {err.max():.4f}")
    assert err.mean() < 0.004
    assert err.max() < 0.06
    # near the wall a third of the cosine-weighted hemisphere is the wall
    # (0.63 open at d = 0.2 R); beyond R it is open
    assert np.nanmean(ref.ao[floor & (x < 0.2 * radius)]) < 0.7
    assert np.nanmin(ref.ao[floor & (x > radius * 1.05)]) == 1.0
    # the wall is in the depth buffer, so its geometry agrees here
    assert np.abs(ref.screen[floor] - ref.ao[floor]).mean() < 0.01


def test_reference_is_deterministic_and_refuses_bad_settings(gpu):
    from ember.errors import InputError

    spec = top_camera()
    a = _reference(corner_scene(), spec, 0.5, rays=16, seed=3)
    b = _reference(corner_scene(), spec, 0.5, rays=16, seed=3)
    np.testing.assert_array_equal(a.ao, b.ao)
    with pytest.raises(InputError, match="radius"):
        _reference(corner_scene(), spec, 0.0)
    with pytest.raises(InputError, match="rays"):
        _reference(corner_scene(), spec, 0.5, rays=0)


def test_compare_ao_writes_the_table_json_and_sheet(gpu, tmp_path, capsys):
    from ember.cli.main import main

    js, png = tmp_path / "ao.json", tmp_path / "sheet.png"
    rc = main(
        [
            "compare", "ao", "--size", "80x45", "--methods", "ssao,ssao_plus",
            "--rays", "32", "--json", str(js), "-o", str(png),
        ]
    )  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    assert "ssao_plus" in out and "MAE" in out
    doc = json.loads(js.read_text())
    assert doc["size"] == [80, 45] and doc["radius"] == 0.5
    assert [r["method"] for r in doc["results"]] == ["ssao", "ssao_plus"]
    for r in doc["results"]:
        assert set(r) >= {"method", "mae", "rmse", "gpu_ms"}
        assert 0.0 <= r["mae"] <= r["rmse"] <= 1.0
    from PIL import Image

    assert Image.open(png).size[0] >= 4 * 80


@pytest.mark.parametrize(
    "flags, what",
    [
        (["--methods", "ssao,nope"], "nope"),
        (["--rays", "0"], "--rays"),
        (["--rays", "1000000"], "--rays"),
        (["--seed", "-1"], "--seed"),
        (["--radius", "5000"], "--radius"),
        (["--radius", "-1"], "--radius"),
        (["--size", "5000x5000"], "--size"),
    ],
)
def test_compare_ao_bad_input(tmp_path, capsys, flags, what):
    from ember.cli.main import main

    assert main(["compare", "ao", "--size", "32x18", *flags]) == 2
    assert what in capsys.readouterr().err
