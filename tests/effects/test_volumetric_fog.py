"""Volumetric fog: transmittance against Beer's law, the lit medium in every
path, temporal reprojection, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from ember.effects.fog import FogVolume, VolumetricFog
from ember.errors import InputError
from ember.view import PATHS, View

from ember.scene.demo import demo_scene

from .test_fog import _camera, _rays, _render, without_glass


@pytest.fixture(scope="module")
def opaque_demo(gpu):
    """The demo without its glass."""
    return without_glass(demo_scene())


@pytest.fixture(scope="module")
def lights_demo(gpu):
    """The demo (without glass) with 24 point lights over the court."""
    return without_glass(demo_scene(point_lights=24))


def _ray_stretch(h: int, w: int, yfov: float) -> np.ndarray:
    """Metres along each pixel's ray per metre of view depth."""
    ty = np.tan(yfov / 2.0)
    x = ((np.arange(w) + 0.5) / w * 2.0 - 1.0) * ty * w / h
    y = (1.0 - (np.arange(h) + 0.5) / h * 2.0) * ty
    return np.sqrt(x[None, :] ** 2 + y[:, None] ** 2 + 1.0)


def test_a_homogeneous_medium_transmits_as_beers_law(opaque_demo):
    """No scattering, no ambient light: each pixel is its clear colour times
    exp(-sigma_t d), d its distance (to the grid's far end on the sky)."""
    sigma = 0.05
    fog = VolumetricFog(
        density=sigma, falloff=0.0, albedo=(0, 0, 0), ambient=0.0, local_lights=False
    )
    cam = _camera()
    clear = _render(opaque_demo, View(aovs=("depth", "hdr")), cam)
    fogged = _render(opaque_demo, View(aovs=("depth", "hdr"), fog=fog), cam)
    depth = clear.depth
    h, w = depth.shape
    _, dist = _rays(depth, cam, 0.0)
    sky = ~np.isfinite(depth)
    dist = np.where(sky, fog.far * _ray_stretch(h, w, cam.camera.yfov), dist)
    want = np.exp(-sigma * dist)
    c = clear.hdr[..., :3]
    lit = c.min(axis=-1) > 0.05  # enough colour to divide by
    got = (fogged.hdr[..., :3] / np.maximum(c, 1e-6)).mean(axis=-1)
    inside = lit & (sky | (depth < fog.far))
    err = np.abs(got - want)[inside]
    rel = err / want[inside]
    seen = want[inside] >= 0.05
    # measured: at most 1.03e-3 absolute, 0.52 % relative where T >= 0.05
    assert err.max() < 2e-3
    assert rel[seen].max() < 0.01 and seen.sum() > 1000


def _lit_fog(**kw):
    return VolumetricFog(
        grid=(80, 45, 32), density=0.04, falloff=0.05, anisotropy=0.5, **kw
    )


@pytest.mark.parametrize("path", [p for p in PATHS if p != "forward"])
def test_every_path_fogs_alike(lights_demo, path):
    """The froxels, lit by the sun and point lights, are the same in every
    path (the clustered lists are built for the fog where a path has none):
    the fogged images differ from the forward path's no more than the clear
    ones do (fog = clear * T + S, with the same T <= 1 and S)."""
    cam = _camera()
    fog = _lit_fog(temporal=False)

    def hdr(p, fog=None):
        return _render(lights_demo, View(path=p, aovs=("hdr",), fog=fog), cam).hdr[
            ..., :3
        ]

    ref, ref_clear = hdr("forward", fog), hdr("forward")
    got, got_clear = hdr(path, fog), hdr(path)
    excess = (np.abs(got - ref) - np.abs(got_clear - ref_clear)) / np.maximum(ref, 0.05)
    # measured: at most 6.8e-4 (half floats; the visibility path's clear image
    # itself differs by 8.8 % at the 99th percentile)
    assert excess.max() < 1.5e-3, path
    assert np.abs(got - got_clear).mean() > 0.05  # the fog is there


# -- settings -------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: VolumetricFog(density=-1.0), r"VolumetricFog.density must be in"),
        (lambda: VolumetricFog(falloff=-1.0), r"VolumetricFog.falloff must be in"),
        (
            lambda: VolumetricFog(grid=(160, 90)),
            "VolumetricFog.grid must be 3 integers",
        ),
        (
            lambda: VolumetricFog(grid=(160, 90, 1)),
            r"VolumetricFog.grid\[2\] must be in",
        ),
        (lambda: VolumetricFog(grid=(4096, 90, 64)), r"VolumetricFog.grid\[0\]"),
        (lambda: VolumetricFog(grid=(2048, 2048, 64)), "more than"),
        (lambda: VolumetricFog(near=10.0, far=5.0), "VolumetricFog.far"),
        (lambda: VolumetricFog(anisotropy=1.0), "VolumetricFog.anisotropy"),
        (lambda: VolumetricFog(albedo=(1.2, 1, 1)), "VolumetricFog.albedo"),
        (lambda: FogVolume(size=(1, 0, 1)), r"FogVolume.size\[1\] .* positive size"),
        (lambda: FogVolume(size=(1, -2, 1)), r"FogVolume.size\[1\]"),
        (lambda: FogVolume(shape="cone"), "FogVolume.shape: 'cone' is not one of"),
        (lambda: FogVolume(density=-0.5), "FogVolume.density"),
        (
            lambda: VolumetricFog(volumes=[{"size": [0, 1, 1]}]),
            r"VolumetricFog.volumes\[0\]: FogVolume.size\[0\]",
        ),
        (lambda: VolumetricFog(volumes=[{"radius": 1}]), r"volumes\[0\]: .*radius"),
    ],
)
def test_bad_volumetric_settings_name_the_field(make, message):
    with pytest.raises(InputError, match=message):
        make()


def test_the_volumetric_table_of_a_config():
    from ember.config import view_from_dict

    view = view_from_dict(
        {
            "fog": {
                "method": "volumetric",
                "grid": [80, 45, 32],
                "volumes": [
                    {"shape": "sphere", "center": [0, 2, 0], "size": [3, 3, 3]}
                ],
            }
        }
    )
    assert view.fog.grid == (80, 45, 32)
    assert view.fog.volumes == (
        FogVolume(shape="sphere", center=(0, 2, 0), size=(3, 3, 3)),
    )


def test_the_froxels_match_a_ray_march_with_shadow_rays(gpu):
    """Light shafts through the gate, with the sun low behind the back wall:
    the froxel fog's display image against a 512-step march with CPU shadow
    rays, at the default grid and at half its resolution on each axis."""
    from ember.reference.shadows import have_ray_caster
    from ember.reference.volumetric import compare_volumetric_fog

    if not have_ray_caster():
        pytest.skip("the ray caster embreex (the reference extra) is not installed")
    scene = demo_scene(sun_elevation=8.0, sun_azimuth=180.0)
    mae = {}
    for grid in ((160, 90, 64), (80, 45, 32)):
        fog = VolumetricFog(grid=grid, density=0.03, falloff=0.05, anisotropy=0.6)
        res = compare_volumetric_fog(scene, View(fog=fog), "main", 128, 72, steps=512)
        mae[grid] = res["mae_8bit"]
    # measured: 0.47/255 at the default grid, 0.60/255 at half of it (the
    # same at 240x135 and 320x180: 0.45 and 0.46, 0.58 and 0.60)
    assert mae[(160, 90, 64)] < 0.7
    assert mae[(80, 45, 32)] > 1.15 * mae[(160, 90, 64)]


def test_light_shafts_through_the_gate_golden(gpu, assert_golden):
    """The demo with the sun low behind the back wall: shafts through the
    gate's arch, forward-scattered toward the camera, after the temporal
    blend has settled."""
    scene = demo_scene(sun_elevation=8.0, sun_azimuth=180.0)
    fog = VolumetricFog(density=0.03, falloff=0.05, anisotropy=0.6)
    from ember.renderer import Renderer

    r = Renderer(320, 180, View(fog=fog, aovs=()))
    for _ in range(12):
        frame = r.render(scene)
    assert_golden("volumetric_fog_shafts", frame.image)


def test_the_history_trails_a_pan_and_a_moving_sun_by_a_bounded_lag(gpu):
    """Reprojection keeps a pan's lag at the jitter's settled offset, and a
    sun sweeping 1 degree a frame is trailed by less than the blend's bound of
    (1 - a) / a frames of its change; the fog settles once the sun stops."""
    from ember.bench.fog import temporal_metrics

    fog = VolumetricFog(grid=(80, 45, 32), density=0.03, falloff=0.05, anisotropy=0.6)
    t = temporal_metrics(96, 54, frames=8, fog=fog)
    # measured: offset 0.45, pan lag 0.54 (a frame's change 2.36), sun lag
    # 5.80 (2.58 a frame: 2.2 frames of it, against 9), flicker 0.11, settled
    # in 22 frames (8-bit steps)
    assert t["pan_lag"] < t["still_offset"] + 0.3
    assert t["light_lag"] < 0.5 * t["lag_bound_frames"] * t["light_step"]
    assert t["still_flicker"] < 0.2
    assert t["settle_frames"] is not None and t["settle_frames"] <= 36


def test_a_grid_beyond_the_devices_3d_textures_is_refused():
    from types import SimpleNamespace

    from ember.effects.fog.volumetric import check_grid

    f = SimpleNamespace(gpu=SimpleNamespace(limits={"max-texture-dimension-3d": 128}))
    with pytest.raises(InputError, match=r"VolumetricFog.grid: 160x90x64 is beyond"):
        check_grid(f, VolumetricFog())
    check_grid(f, VolumetricFog(grid=(128, 72, 64)))


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--size", "4000x4000"], "compare at most"),
        (["--steps", "0"], "--steps must be 1-4096"),
        (["--sun", "high"], "--sun: expected ELEVATION,AZIMUTH"),
        (["--sun", "8,180", "x.glb"], "--sun applies to the built-in demo"),
        (["--json", "/proc/x/fog.json"], "fog.json"),
    ],
)
def test_compare_fog_refuses_bad_input(capsys, argv, message):
    from ember.cli.main import main

    assert main(["compare", "fog", *argv]) == 2
    assert message in capsys.readouterr().err


def test_compare_fog_writes_json_and_an_image(gpu, capsys, tmp_path):
    import json

    from ember.cli.main import main
    from ember.reference.shadows import have_ray_caster

    if not have_ray_caster():
        pytest.skip("the ray caster embreex (the reference extra) is not installed")
    out, png = tmp_path / "fog.json", tmp_path / "fog.png"
    argv = ["compare", "fog", "--size", "48x27", "--steps", "32", "--frames", "2"]
    assert main([*argv, "--sun", "8,180", "--json", str(out), "-o", str(png)]) == 0
    doc = json.loads(out.read_text())
    assert doc["grid"] == [160, 90, 64] and 0.0 < doc["mae_8bit"] < 3.0
    assert png.stat().st_size > 0
    assert "mean absolute error" in capsys.readouterr().out
    # not replaced without --force
    assert main([*argv, "--json", str(out)]) == 2


def test_a_dense_volume_hides_transparent_surfaces_too(gpu):
    """A black medium so dense that nothing a metre away shows: the glass,
    fogged by its own lookup of the froxels in the transparent pass, goes
    as dark as the opaque surfaces and the sky behind it."""
    fog = VolumetricFog(
        grid=(40, 23, 16),
        density=30.0,
        falloff=0.0,
        albedo=(0, 0, 0),
        ambient=0.0,
        local_lights=False,
        temporal=False,
    )
    cam = _camera()
    clear = _render(demo_scene(), View(aovs=("hdr",)), cam).hdr[..., :3]
    fr = _render(demo_scene(), View(aovs=("hdr",), fog=fog), cam).hdr[..., :3]
    assert clear.max() > 1.0
    assert np.abs(fr).max() < 1e-4


def test_a_light_without_a_range_scatters_with_no_bounded_light(opaque_demo):
    """The scene's one light besides the sun is a point light of unbounded
    range: no light grid is built, and the froxels still take its light from
    the light list."""
    import dataclasses

    from ember.scene.model import Light, Node

    lamp = Light(kind="point", intensity=40.0, color=(1.0, 0.6, 0.3), range=None)
    opaque_demo.add(Node(name="lamp", translation=(0.0, 2.0, 6.0), light=lamp))
    try:
        fog = VolumetricFog(grid=(40, 23, 16), density=0.05, temporal=False)
        cam = _camera()
        lit = _render(opaque_demo, View(aovs=("hdr",), fog=fog), cam)
        off = dataclasses.replace(fog, local_lights=False)
        unlit = _render(opaque_demo, View(aovs=("hdr",), fog=off), cam)
        assert "cluster_culling" not in [p["name"] for p in lit.passes]
    finally:
        opaque_demo.nodes.remove(opaque_demo.nodes[-1])
        opaque_demo.touch()
    gain = np.abs(lit.hdr[..., :3] - unlit.hdr[..., :3])
    # measured: 0.049 on average, 0.49 at most (0 before the list was read)
    assert gain.mean() > 0.02 and gain.max() > 0.2


def test_the_reference_lights_the_fog_as_the_froxels_do():
    """The first shadow-casting directional light is the sun, shadowed; the
    others scatter unshadowed only with local_lights; a scene without lights
    gets the renderer's default sun; point lights are refused."""
    from ember.reference.volumetric import _directional_lights
    from ember.scene.model import Light, Node, Scene

    def sun(name, shadows):
        light = Light(kind="directional", intensity=2.0, cast_shadows=shadows)
        return Node(name=name, light=light)

    s = Scene().add(sun("fill", False), sun("key", True))
    lit = _directional_lights(s, VolumetricFog(), True, True)
    assert [x[2] for x in lit] == [True, False]
    alone = _directional_lights(s, VolumetricFog(local_lights=False), True, True)
    assert len(alone) == 1 and alone[0][2]
    assert len(_directional_lights(Scene(), VolumetricFog(), True, True)) == 1
    assert _directional_lights(Scene(), VolumetricFog(), True, False) == []
    s.add(Node(name="lamp", light=Light(kind="point", intensity=1.0)))
    with pytest.raises(InputError, match=r"point light \(node 'lamp'\)"):
        _directional_lights(s, VolumetricFog(), True, True)
    assert len(_directional_lights(s, VolumetricFog(local_lights=False), True, True))
