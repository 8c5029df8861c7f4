"""Image-based lighting through every rendering path: the white furnace, the
environment's controls (intensity, rotation, background), transparent
surfaces, and the command line and TOML that set it."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ember.cli.main import main
from ember.environment import Environment
from ember.imageio import write_hdr
from ember.paths.common import look_at
from ember.reference.furnace import white_furnace
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Material, Mesh, Node, Scene
from ember.scene.shapes import uv_sphere
from ember.view import PATHS, View
from tests.paths.helpers import psnr


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("EMBER_CACHE_DIR", str(tmp_path / "cache"))


def _spot_map(path, direction=(1.0, 0.0, 0.0), width=128):
    """A dim blue-grey sky with one bright warm spot toward ``direction``
    (the equirect convention of ember.environment)."""
    from ember.environment.equirect import texel_directions

    h = width // 2
    d, _ = texel_directions(h, width)
    d = d.reshape(h, width, 3)
    img = np.empty((h, width, 3), np.float32)
    img[...] = (0.2, 0.25, 0.35)
    img[d[..., 1] < 0] = (0.1, 0.08, 0.06)
    spot = np.asarray(direction, np.float64)
    near = d @ (spot / np.linalg.norm(spot)) > math.cos(math.radians(12))
    img[near] = (20.0, 15.0, 10.0)
    write_hdr(path, img)
    return path


def _sphere(roughness=0.3, metallic=1.0, alpha_mode="OPAQUE", alpha=1.0):
    mat = Material(
        name="probe",
        base_color_factor=(0.9, 0.9, 0.9, alpha),
        metallic_factor=metallic,
        roughness_factor=roughness,
        alpha_mode=alpha_mode,
    )
    s = Scene(name="probe", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    return s.add(Node(name="ball", mesh=Mesh([uv_sphere(1.0, 48, 24, material=mat)])))


CAM = CameraSpec(
    look_at(np.array([0.0, 0.0, 4.0]), np.zeros(3)), Camera(yfov=0.6, znear=0.5), "t"
)


def _view(env, path="forward"):
    return View(
        path=path,
        environment=env,
        shadows=None,
        default_lights=False,
        aovs=("hdr", "depth"),
        gpu_timing=False,
    )


def test_white_furnace_returns_what_it_receives_on_every_path(gpu):
    # Measured 0.9996 (dielectric) and 0.9999-1.0000 (metal) on every path:
    # half-float rounding of radiance 1 (a step of 2^-11) is all that is off.
    # 0.2% leaves room for that and fails any loss the 1% would.
    for path in PATHS:
        for r in white_furnace((0.0, 0.5, 1.0), path=path, size=48):
            assert abs(r.value - 1.0) < 2e-3, (path, r)
            assert r.pixels > 600


def test_without_compensation_rough_metals_lose_energy(gpu):
    rs = white_furnace((0.0, 0.5, 1.0), (1.0,), size=48, energy_compensation=False)
    values = [r.value for r in rs]
    # Single-scattering GGX keeps about all of it when smooth and loses over
    # half at roughness 1 (measured 0.9999, 0.881, 0.415 at 96 px).
    assert values[0] > 0.995
    assert 0.84 < values[1] < 0.92
    assert 0.37 < values[2] < 0.46


def test_every_path_lights_an_environment_the_same(gpu, tmp_path):
    env = Environment(_spot_map(tmp_path / "spot.hdr"), size=32)
    scene = _sphere()
    ref = Renderer(64, 64, _view(env)).render(scene, CAM).hdr
    assert float(ref[..., :3].max()) > 1.0  # the spot's reflection
    for path in PATHS[1:]:
        img = Renderer(64, 64, _view(env, path)).render(scene, CAM).hdr
        # The deferred G-buffer's 8-bit base colour and normals: measured
        # 44-60 dB against forward (visibility reshades exactly: inf).
        assert psnr(img, ref) > 40.0, path


def test_intensity_scales_and_rotation_turns_the_map(gpu, tmp_path):
    spot = _spot_map(tmp_path / "spot.hdr", direction=(1.0, 0.0, 0.0))
    scene = _sphere(roughness=0.05)
    base = Renderer(64, 64, _view(Environment(spot, size=32))).render(scene, CAM)
    twice = Renderer(64, 64, _view(Environment(spot, intensity=2.0, size=32)))
    f2 = twice.render(scene, CAM)
    mask = np.isfinite(base.depth)
    ratio = f2.hdr[..., :3][mask].sum() / base.hdr[..., :3][mask].sum()
    assert abs(ratio - 2.0) < 2e-3

    # The spot toward +X lights the sphere's right side; turned 180 degrees
    # about +Y it lights the left.
    def sides(frame):
        lum = frame.hdr[..., :3].mean(axis=-1) * np.isfinite(frame.depth)
        return lum[:, :32].sum(), lum[:, 32:].sum()

    left, right = sides(base)
    assert right > 2 * left  # measured 2.8x
    turned = Renderer(64, 64, _view(Environment(spot, rotation_deg=180.0, size=32)))
    left, right = sides(turned.render(scene, CAM))
    assert left > 2 * right


def test_background_is_the_map_a_blurred_mip_or_a_colour(gpu, tmp_path):
    spot = _spot_map(tmp_path / "spot.hdr", direction=(0.0, 0.0, -1.0))
    empty = Scene(name="empty")
    # Looking down -Z at the spot, 0.6 rad across: the map shows it sharp,
    # the blurred mip spreads it, the colour hides it.
    cam = CameraSpec(
        look_at(np.zeros(3), np.array([0, 0, -1.0])), Camera(yfov=1.2), "t"
    )
    sharp = Renderer(64, 64, _view(Environment(spot, size=32))).render(empty, cam).hdr
    blur = (
        Renderer(
            64,
            64,
            _view(Environment(spot, background="blur", background_blur=0.7, size=32)),
        )
        .render(empty, cam)
        .hdr
    )
    flat = (
        Renderer(
            64, 64, _view(Environment(spot, background=(0.5, 0.25, 0.125), size=32))
        )
        .render(empty, cam)
        .hdr
    )
    assert sharp[32, 32, 0] > 10.0 and sharp[2, 2, 0] < 0.5
    assert blur[32, 32, 0] < 0.5 * sharp[32, 32, 0]
    assert blur[2, 2, 0] > sharp[2, 2, 0]
    # Turned 90 degrees about +Y (right-handed: +X goes to -Z), a spot the map
    # holds toward +X is seen straight ahead down -Z.
    side = _spot_map(tmp_path / "side.hdr", direction=(1.0, 0.0, 0.0))
    turned = Renderer(64, 64, _view(Environment(side, rotation_deg=90.0, size=32)))
    img = turned.render(empty, cam).hdr
    assert img[32, 32, 0] > 10.0 and img[2, 2, 0] < 0.5
    np.testing.assert_allclose(
        flat[..., :3],
        np.broadcast_to((0.5, 0.25, 0.125), flat[..., :3].shape),
        atol=1e-3,
    )


def test_transparent_surfaces_receive_the_environment(gpu, tmp_path):
    env = Environment(_spot_map(tmp_path / "spot.hdr"), background=(0, 0, 0), size=32)
    glass = _sphere(roughness=0.3, metallic=0.0, alpha_mode="BLEND", alpha=0.5)
    lit = Renderer(64, 64, _view(env)).render(glass, CAM).hdr
    dark = Renderer(64, 64, _view(None)).render(glass, CAM).hdr
    assert float(lit[32, 32, :3].mean()) > 0.05
    assert float(dark[32, 32, :3].mean()) < 1e-3


def test_env_flags_and_the_environment_table(gpu, tmp_path, capsys):
    spot = _spot_map(tmp_path / "spot.hdr")
    out = tmp_path / "a.png"
    args = ["render", "--size", "64x36", "--env", str(spot), "-o", str(out)]
    assert main([*args, "--env-intensity", "0.5"]) == 0 and out.exists()
    assert (
        main(
            [
                "render",
                "--size",
                "64x36",
                "--env-intensity",
                "2",
                "-o",
                str(tmp_path / "b.png"),
            ]
        )
        == 2
    )
    assert "--env-intensity needs an environment" in capsys.readouterr().err
    assert (
        main(
            [
                "render",
                "--size",
                "64x36",
                "--env",
                str(tmp_path / "no.hdr"),
                "-o",
                str(tmp_path / "c.png"),
            ]
        )
        == 2
    )
    assert "--env" in capsys.readouterr().err
    # A [environment] table: its source is relative to the TOML file.
    (tmp_path / "v.toml").write_text(
        '[environment]\nsource = "spot.hdr"\nintensity = 2.0\nrotation_deg = 90\n'
    )
    from ember.config import load_view

    v = load_view(tmp_path / "v.toml")
    assert v.environment.intensity == 2.0 and v.environment.rotation_deg == 90.0
    assert str(v.environment.source) == str(spot)
    (tmp_path / "bad.toml").write_text("[environment]\nintensity = -1.0\n")
    with pytest.raises(Exception, match="intensity"):
        load_view(tmp_path / "bad.toml")
    doc = tmp_path / "f.json"
    assert main(["compare", "furnace", "--json", str(doc)]) == 0
    res = json.loads(doc.read_text())["results"]
    assert {(r["roughness"], r["metallic"]) for r in res} >= {(0.0, 0.0), (1.0, 1.0)}
    assert all(abs(r["value"] - 1.0) < 2e-3 for r in res)


def test_the_sky_environment_follows_the_scene_sun_and_its_units(gpu):
    from ember.environment.maps import _sky_scale
    from ember.reference.sky import sun_illuminance
    from ember.scene.model import Light
    from ember.scene.shapes import look_at_rotation

    def scene(lux, toward):
        s = _sphere(roughness=1.0, metallic=0.0)
        eye = 100.0 * np.asarray(toward, np.float64)
        return s.add(
            Node(
                name="sun",
                translation=tuple(eye),
                rotation=look_at_rotation(eye, (0.0, 0.0, 0.0)),
                light=Light(kind="directional", intensity=lux, cast_shadows=False),
            )
        )

    up = np.array([0.0, 0.8, 0.6])
    view = _view(Environment(size=32))
    no_sun = View(**{**view.__dict__, "environment": None})

    # The sky's own light on a white rough sphere, without the sun's: the
    # sun light is the same in both, the hemisphere is black.
    def sky_light(lux):
        s = scene(lux, up)
        a = Renderer(48, 48, view).render(s, CAM).hdr
        b = Renderer(48, 48, no_sun).render(s, CAM).hdr
        return float(np.nanmean((a - b)[..., :3][np.isfinite(a[..., 0])]))

    weak, strong = sky_light(3.0), sky_light(6.0)
    assert weak > 0.0
    # The sky scales with the sun's illuminance (the scene's units).
    assert abs(strong / weak - 2.0) < 0.01
    # A scene lit in lux gets the model's own cd/m^2 (a factor near 1).
    d = up / np.linalg.norm(up)
    y = float(np.asarray(sun_illuminance(d, 2.5)) @ (0.2126, 0.7152, 0.0722))
    assert abs(_sky_scale(d, y, 2.5) - 1.0) < 1e-9
    # The sky is filtered again when the sun moves, not at every frame.
    from ember.environment import prefilter

    r = Renderer(48, 48, view)
    s = scene(3.0, up)
    r.render(s, CAM)
    runs = prefilter.stats.prefilter_runs
    r.render(s, CAM)
    assert prefilter.stats.prefilter_runs == runs
    s.nodes[-1].rotation = look_at_rotation((30.0, 90.0, 0.0), (0.0, 0.0, 0.0))
    r.render(s, CAM)
    assert prefilter.stats.prefilter_runs == runs + 1


def test_render_lights_the_demo_and_light_less_models_by_the_sky(gpu, tmp_path):
    from ember.cli import main as cli

    class Args:
        no_env = False
        config = None
        scene = None

    import ember

    demo = ember.demo_scene()
    assert cli._default_environment(Args, View(), demo).environment == Environment()
    Args.no_env = True
    assert cli._default_environment(Args, View(), demo).environment is None
    Args.no_env, Args.scene = False, "model.glb"
    # A model with lights keeps them, and no sky is added.
    assert cli._default_environment(Args, View(), demo).environment is None
    toml = tmp_path / "v.toml"
    toml.write_text("environment = false\n")
    Args.scene, Args.config = None, str(toml)
    assert cli._default_environment(Args, View(), demo).environment is None


def test_the_sky_background_draws_the_sun_disc_with_its_illuminance(gpu):
    import ember
    from ember.environment.maps import scene_sun

    scene = ember.demo_scene()
    r = Renderer(160, 160, View(environment=Environment(size=32), aovs=("hdr",)))
    d, _, rgb = scene_sun(r.scene_gpu(scene))
    eye = np.array([0.0, 2.0, 0.0])
    yfov = 0.05
    cam = CameraSpec(look_at(eye, eye + d), Camera(yfov=yfov), "sun")
    hdr = r.render(scene, cam).hdr[..., :3].astype(np.float64)
    sky = np.median(hdr, axis=(0, 1))
    pixel = (2.0 * math.tan(yfov / 2) / 160) ** 2  # steradians, near the axis
    e = ((hdr - sky) * pixel).sum(axis=(0, 1))
    # The disc carries the sun light's illuminance: measured 0.2% over (the
    # pixels' solid angle is taken at the axis; half floats).
    np.testing.assert_allclose(e, rgb, rtol=0.01)
    # A map's background has no disc of its own drawn over it.
    cam_up = CameraSpec(look_at(eye, eye + d), Camera(yfov=yfov), "sun")
    blurred = Renderer(
        160,
        160,
        View(environment=Environment(size=32, background="blur"), aovs=("hdr",)),
    ).render(scene, cam_up)
    assert float(blurred.hdr[..., :3].max()) < 100.0
