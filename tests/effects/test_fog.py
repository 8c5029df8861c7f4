"""Fog: the closed forms against a numeric integral, the shader against its
CPU twin in every path, transparent surfaces and the sky, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

from ember.effects.fog import (
    DepthFog,
    HeightFog,
    depth_fog_amount,
    height_fog_amount,
    sun_lobe,
)
from ember.aa import Msaa
from ember.errors import InputError
from ember.paths.common import look_at
from ember.reference.fog import numeric_height_fog_amount
from ember.renderer import CameraSpec, Renderer
from ember.scene.demo import MAIN_CAMERA_EYE, MAIN_CAMERA_TARGET, demo_scene
from ember.scene.model import Camera
from ember.view import PATHS, View

# -- the closed form ------------------------------------------------------------

#: Layers with falloff, without it (constant density), and two layers with a
#: start distance.
FOGS = (
    HeightFog(density=0.05, falloff=0.3, height=2.0),
    HeightFog(density=0.02, falloff=0.0, height=0.0),
    HeightFog(
        density=0.05,
        falloff=2.0,
        height=1.0,
        start=3.0,
        second_density=0.01,
        second_falloff=0.05,
        second_height=-5.0,
    ),
)


def _directions() -> np.ndarray:
    """Straight down and up, oblique both ways, level and level +-1e-6."""
    out = []
    for dy in (-1.0, -0.5, -1e-6, 0.0, 1e-6, 0.3, 1.0):
        out.append((np.sqrt(max(1.0 - dy * dy, 0.0)), dy, 0.0))
    return np.array(out)


@pytest.mark.parametrize("fog", FOGS, ids=("falloff", "constant", "two_layers"))
def test_height_fog_closed_form_matches_a_10000_step_integral(fog):
    dirs = _directions()
    heights = (-3.0, fog.height, fog.height + 1e-7, fog.height + 4.0, 50.0)
    distances = (0.0, 0.02, 0.5, 10.0, 100.0, 1000.0)
    worst = 0.0
    for cy in heights:
        for dist in distances:
            t = np.full(len(dirs), dist)
            a = height_fog_amount((0.0, cy, 0.0), dirs, t, fog)
            b = numeric_height_fog_amount((0.0, cy, 0.0), dirs, t, fog, steps=10_000)
            assert np.all(np.isfinite(a)), (cy, dist)
            assert np.all((a >= 0.0) & (a <= 1.0))
            rel = np.abs(a - b) / np.where(b > 0.0, b, 1.0)
            worst = max(worst, float(rel.max()))
    # measured: 8.4e-7 at worst (the integral's own error, on long rising rays)
    assert worst <= 1e-4


def test_height_fog_is_finite_for_hostile_rays():
    fog = HeightFog(density=1e3, falloff=1e3, height=-1e7, second_density=1e-3)
    dirs = np.array([[0, 1, 0], [0, -1, 0], [1, 1e-30, 0], [1, 0, 0], [3, -4, 0]])
    for dist in (0.0, 1e-30, 1.0, 1e7):
        for cy in (-1e7, 0.0, 1e7):
            a = height_fog_amount((0.0, cy, 0.0), dirs, np.full(5, dist), fog)
            assert np.all(np.isfinite(a)) and np.all((a >= 0) & (a <= 1))
    with pytest.raises(InputError, match="directions"):
        height_fog_amount((0, 0, 0), [[0, 0, 0]], [1.0], fog)
    for bad in (-1.0, float("inf"), float("nan")):
        with pytest.raises(InputError, match="distances must be finite and >= 0"):
            height_fog_amount((0, 0, 0), [[0, 1, 0]], [bad], fog)
        with pytest.raises(InputError, match="distances must be finite and >= 0"):
            depth_fog_amount([bad], DepthFog())


def test_height_fog_below_its_height_is_constant_density():
    """Below H_s the density is D_max, so a level ray's amount is Beer's law."""
    fog = HeightFog(density=0.04, falloff=0.5, height=10.0)
    a = height_fog_amount((0, 2.0, 0), [[1, 0, 0]], [25.0], fog)
    assert a[0] == pytest.approx(1.0 - np.exp(-0.04 * 25.0), rel=1e-12)


def test_start_cutoff_and_opacity_limit_the_amount():
    fog = HeightFog(density=0.1, falloff=0.0, start=5.0, cutoff=50.0, max_opacity=0.7)
    t = np.array([2.0, 10.0, 40.0, 60.0])
    a = height_fog_amount((0, 0, 0), np.tile([1.0, 0, 0], (4, 1)), t, fog)
    expect = np.minimum(1.0 - np.exp(-0.1 * np.maximum(t - 5.0, 0.0)), 0.7)
    expect[3] = 0.0  # beyond the cutoff
    np.testing.assert_allclose(a, expect, rtol=1e-12)


def test_depth_fog_closed_forms():
    t = np.array([0.0, 5.0, 30.0, 120.0])
    lin = DepthFog(mode="linear", start=10.0, end=60.0)
    np.testing.assert_allclose(depth_fog_amount(t, lin), [0, 0, 0.4, 1.0])
    ex = DepthFog(mode="exp", density=0.05, start=10.0)
    np.testing.assert_allclose(
        depth_fog_amount(t, ex), 1 - np.exp(-0.05 * np.maximum(t - 10, 0))
    )
    e2 = DepthFog(mode="exp2", density=0.05)
    np.testing.assert_allclose(depth_fog_amount(t, e2), 1 - np.exp(-((0.05 * t) ** 2)))
    # Depth fog is height fog without falloff: the same amounts on any ray.
    h = HeightFog(density=0.05, falloff=0.0, start=10.0)
    dirs = np.array([[0, -1, 0], [1, 0.2, 0], [0, 1, 0], [1, 0, 1]])
    np.testing.assert_allclose(
        height_fog_amount((0, 3, 0), dirs, t, h), depth_fog_amount(t, ex), rtol=1e-12
    )


# -- the shader against the twin --------------------------------------------------

W, H = 96, 54
#: A radiance the demo's surfaces do not have, so fogged pixels stand out.
FOG_RGB = (0.9, 0.3, 0.6)


def _camera() -> CameraSpec:
    return CameraSpec(
        look_at(MAIN_CAMERA_EYE, MAIN_CAMERA_TARGET), Camera(yfov=0.9), "fog"
    )


def _rays(depth: np.ndarray, cam: CameraSpec, sky_distance: float):
    """World directions and distances of each pixel's centre, from the depth
    output (view-space distance along -Z, inf for the sky)."""
    h, w = depth.shape
    ty = np.tan(cam.camera.yfov / 2.0)
    x = ((np.arange(w) + 0.5) / w * 2.0 - 1.0) * ty * w / h
    y = (1.0 - (np.arange(h) + 0.5) / h * 2.0) * ty
    v = np.stack(np.broadcast_arrays(x[None, :], y[:, None], -np.ones((h, w))), -1)
    to_world = np.linalg.inv(cam.view)[:3, :3]
    length = np.linalg.norm(v, axis=-1)
    dirs = (v / length[..., None]) @ to_world.T
    dist = np.where(np.isfinite(depth), depth * length, sky_distance)
    return dirs, dist


@pytest.fixture(scope="module")
def demo(gpu):
    return demo_scene()


def without_glass(s):
    """``s`` without its transparent surfaces, whose pixels the depth output
    does not describe."""
    for node, _ in s.walk():
        m = node.mesh
        if m is not None and any(
            p.material.alpha_mode == "BLEND" for p in m.primitives
        ):
            node.mesh = None
    return s


@pytest.fixture(scope="module")
def opaque_demo(gpu):
    """The demo without its glass."""
    return without_glass(demo_scene())


def _render(scene, view, cam):
    r = Renderer(W, H, view)
    fr = r.render(scene, cam)
    return fr


def _predicted(clear, fog, cam):
    dirs, dist = _rays(clear.depth, cam, fog.sky_distance)
    if isinstance(fog, HeightFog):
        a = height_fog_amount(MAIN_CAMERA_EYE, dirs, dist, fog)
    else:
        a = depth_fog_amount(dist, fog)
    c = np.asarray(fog.color)
    return clear.hdr[..., :3] * (1.0 - a[..., None]) + c * a[..., None], a


HEIGHT = HeightFog(density=0.06, falloff=0.35, height=1.0, color=FOG_RGB)


@pytest.mark.parametrize("path", PATHS)
def test_every_path_fogs_opaque_surfaces_and_the_sky_as_the_twin_says(
    opaque_demo, path
):
    cam = _camera()
    clear = _render(opaque_demo, View(path=path, aovs=("depth", "hdr")), cam)
    fogged = _render(
        opaque_demo, View(path=path, aovs=("depth", "hdr"), fog=HEIGHT), cam
    )
    want, a = _predicted(clear, HEIGHT, cam)
    got = fogged.hdr[..., :3]
    opaque = np.isfinite(clear.depth)
    err = np.abs(got - want) / np.maximum(np.abs(want), 0.05)
    # Partly fogged surfaces; the sky fogged to all but white at the horizon,
    # thinner upward, where the fog thins.
    assert 0.1 < a[opaque].mean() < 0.9
    assert a[~opaque].max() > 0.99 and 0.1 < a[~opaque].min() < 0.5
    # measured: at most 9.7e-4 in every path (the half floats' rounding)
    assert err.max() < 1.5e-3, path


def test_depth_fog_and_the_sun_lobe_match_the_twin(opaque_demo):
    demo = opaque_demo
    cam = _camera()
    fog = DepthFog(
        mode="exp2",
        density=0.03,
        start=2.0,
        color=FOG_RGB,
        sun_scattering=0.5,
        sun_exponent=4.0,
    )
    clear = _render(demo, View(aovs=("depth", "hdr")), cam)
    fogged = _render(demo, View(aovs=("depth", "hdr"), fog=fog), cam)
    dirs, dist = _rays(clear.depth, cam, fog.sky_distance)
    _, light, world = next(x for x in demo.lights() if x[1].kind == "directional")
    to_sun = world[:3, 2] / np.linalg.norm(world[:3, 2])
    e_sun = np.asarray(light.color) * light.intensity
    a = depth_fog_amount(dist, fog)
    color = np.asarray(FOG_RGB) + e_sun * sun_lobe(dirs @ to_sun, fog)[..., None]
    want = clear.hdr[..., :3] * (1.0 - a[..., None]) + color * a[..., None]
    err = np.abs(fogged.hdr[..., :3] - want) / np.maximum(np.abs(want), 0.05)
    # measured: at most 9.6e-4
    assert err.max() < 1.5e-3


@pytest.mark.parametrize("aa", [None, Msaa(samples=4)], ids=("1x", "msaa4"))
def test_dense_fog_covers_transparent_surfaces_too(demo, aa):
    """So dense that every ray is all fog: opaque, sky and transparent pixels
    all read the fog's colour (unfogged glass would show through), every
    sample of them under MSAA."""
    cam = _camera()
    fog = HeightFog(density=500.0, falloff=0.0, color=FOG_RGB)
    fr = _render(demo, View(aovs=("hdr",), fog=fog, aa=aa), cam)
    np.testing.assert_allclose(
        fr.hdr[..., :3], np.broadcast_to(FOG_RGB, (H, W, 3)), rtol=2e-3
    )


def test_the_fog_pass_runs_only_with_fog(demo):
    cam = _camera()
    stages = {
        p["name"]: p["stage"]
        for p in _render(demo, View(aovs=(), fog=HEIGHT), cam).passes
    }
    assert stages["fog"] == "before_transparent"
    names = [p["name"] for p in _render(demo, View(aovs=()), cam).passes]
    assert "fog" not in names


# -- settings -------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: HeightFog(density=-0.1), r"HeightFog.density must be in \[0.0"),
        (lambda: HeightFog(falloff=-1.0), r"HeightFog.falloff must be in \[0.0"),
        (lambda: HeightFog(second_falloff=-1.0), "HeightFog.second_falloff"),
        (lambda: HeightFog(density=float("nan")), "HeightFog.density must be a finite"),
        (lambda: HeightFog(start=10.0, cutoff=5.0), "HeightFog.cutoff .* beyond"),
        (lambda: HeightFog(max_opacity=1.5), "HeightFog.max_opacity"),
        (
            lambda: HeightFog(color="blue"),
            'HeightFog.color must be 3 numbers .* or "sky"',
        ),
        (lambda: HeightFog(color=(1, 2)), "HeightFog.color must be 3 numbers, got 2"),
        (lambda: HeightFog(color=(1, -1, 0)), r"HeightFog.color\[1\]"),
        (lambda: HeightFog(color=(1e300, 1, 1)), r"HeightFog.color\[0\] must be in"),
        (lambda: DepthFog(mode="cubic"), "DepthFog.mode: 'cubic' is not one of"),
        (lambda: DepthFog(mode="linear", start=50.0, end=10.0), "DepthFog.end"),
        (lambda: DepthFog(density=-1.0), "DepthFog.density"),
        (lambda: View(fog="height"), "View.fog must be a Fog or None"),
    ],
)
def test_bad_fog_settings_name_the_field(make, message):
    with pytest.raises(InputError, match=message):
        make()


def test_the_fog_table_of_a_config():
    from ember.config import view_from_dict

    view = view_from_dict(
        {"fog": {"method": "height", "density": 0.1, "color": [0.5, 0.5, 0.6]}}
    )
    assert view.fog == HeightFog(density=0.1, color=(0.5, 0.5, 0.6))
    # over a base: the same kind keeps its fields, another starts afresh
    assert view_from_dict({"fog": {"falloff": 1}}, base=view).fog == HeightFog(
        density=0.1, falloff=1.0, color=(0.5, 0.5, 0.6)
    )
    assert view_from_dict({"fog": {"method": "depth"}}, base=view).fog == DepthFog()
    assert view_from_dict({"fog": False}, base=view).fog is None
    with pytest.raises(InputError, match=r"'fog\.method' must be one of depth, height"):
        view_from_dict({"fog": {"method": "smoke"}})
    with pytest.raises(InputError, match=r"unknown key 'fog\.densty'"):
        view_from_dict({"fog": {"method": "height", "densty": 1}})
    with pytest.raises(InputError, match=r"HeightFog\.falloff must be in"):
        view_from_dict({"fog": {"method": "height", "falloff": -2}})


def test_the_fog_flag(gpu, capsys, tmp_path):
    from ember.cli.main import _view, build_parser, main

    cfg = tmp_path / "look.toml"
    cfg.write_text('[fog]\nmethod = "height"\ndensity = 0.2\n')

    def view(*flags):
        argv = ["render", "--config", str(cfg), "-o", "x.png", *flags]
        return _view(build_parser().parse_args(argv))

    # --fog of the config's kind keeps its settings, another kind starts
    # from its defaults, none turns it off
    assert view("--fog", "height").fog == HeightFog(density=0.2)
    assert view("--fog", "depth").fog == DepthFog()
    assert view("--fog", "none").fog is None
    out = tmp_path / "fog.png"
    argv = ["render", "--size", "48x27", "--config", cfg, "--fog", "volumetric"]
    assert main([str(a) for a in [*argv, "-o", out]]) == 0
    assert out.stat().st_size > 0
    assert main([str(a) for a in ["render", "--fog", "smoke", "-o", out]]) == 2
    assert "--fog: invalid choice: 'smoke'" in capsys.readouterr().err
