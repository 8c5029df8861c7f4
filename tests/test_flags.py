"""Every documented View setting and flag of `ember render` / `ember post`
changes the output the way its documentation says.

Where an independent reference exists the output is held to it (the display
image is the tone-map reference of the HDR image it was made from, a channel-
swap LUT swaps the channels); elsewhere the flag's output must equal what the
Python API gives for the setting the flag names, and differ from the default.
Renders are small (160x90) to keep the suite quick on a software adapter.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from PIL import Image

import ember
from ember.cli.main import main
from ember.effects.bloom import Bloom
from ember.effects.exposure import AutoExposure, exposure_scale
from ember.effects.grading import Grading, Lut3D
from ember.effects.grading.lut import identity_table
from ember.effects.tonemap import DEFAULT_OPERATOR, Tonemap
from ember.imageio import read_image, write_exr
from ember.environment import Environment
from ember.postprocess import post
from ember.renderer import Renderer
from ember.scene.model import Camera, Material, Mesh, Node, Primitive, Scene
from ember.scene.shapes import look_at_rotation
from ember.view import Shadows, View

W, H = 160, 90
SIZE = f"{W}x{H}"
# The display image is rgba8unorm: the reference's value rounded to the nearest
# code, so at most 0.5/255 off (measured 0.5005 with float32 shading against
# the float64 reference); 0.6 leaves room for the rounding of the HDR readback.
ROUNDING = 0.6


@pytest.fixture(scope="module")
def demo():
    return ember.demo_scene()


def _render(view: View, scene, camera=None):
    return Renderer(W, H, view).render(scene, camera)


def _swap_lut(size: int = 17) -> Lut3D:
    """(r, g, b) -> (b, g, r): linear, so both interpolations reproduce it exactly."""
    return Lut3D(identity_table(size)[..., ::-1], title="swap red and blue")


def _png(path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im.convert("RGB")).astype(np.int16)


# -- View ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("exposure", "tonemap"),
    [
        (0.0, DEFAULT_OPERATOR),
        (1.5, "agx"),
        (-1.0, "reinhard"),
        (0.7, Tonemap(operator="agx", look="punchy")),
        (-0.5, Tonemap(operator="reinhard_extended", white=2.0)),
    ],
    ids=["default", "agx+1.5", "reinhard-1", "agx-punchy", "reinhard-white2"],
)
def test_exposure_and_tonemap_make_the_display_image(gpu, demo, exposure, tonemap):
    # View.exposure scales by 2**exposure before View.tonemap's operator: the
    # display image is the numpy reference of that, applied to the frame's own
    # HDR output (the image the display transform read).
    f = _render(View(aovs=("hdr",), exposure=exposure, tonemap=tonemap), demo)
    t = tonemap if isinstance(tonemap, Tonemap) else Tonemap(operator=tonemap)
    t = dataclasses.replace(t, exposure_ev=exposure)
    want = t.reference(f.hdr[..., :3].astype(np.float64)) * 255.0
    err = np.abs(f.image[..., :3] - want)
    assert err.max() <= ROUNDING, f"max {err.max():.3f}/255 from the reference"


def test_the_display_reference_tells_the_settings_apart(gpu, demo):
    # The comparison above can fail: the reference of other settings misses by
    # far more than rounding (so an ignored setting cannot pass it).
    f = _render(View(aovs=("hdr",), exposure=1.5, tonemap="agx"), demo)
    hdr = f.hdr[..., :3].astype(np.float64)
    for other in (Tonemap(operator="agx"), Tonemap(exposure_ev=1.5)):
        err = np.abs(f.image[..., :3] - other.reference(hdr) * 255.0)
        assert err.max() > 20.0


@pytest.mark.parametrize("strength", [1.0, 0.5])
def test_display_space_lut_applies_to_the_display_image(gpu, demo, strength):
    lut = _swap_lut()
    plain = _render(View(aovs=()), demo).image[..., :3].astype(np.float64)
    grading = Grading(space="display", strength=strength)
    graded = _render(View(aovs=(), lut=lut, grading=grading), demo).image[..., :3]
    want = (1.0 - strength) * plain + strength * plain[..., ::-1]
    # The tone map writes a float16 image for the LUT, the plain image is
    # rounded to 8 bits: one code apart at most (strength 0.5 adds a half).
    err = np.abs(graded - want)
    assert err.max() <= 1.0 + 0.5 * (strength < 1)
    assert np.abs(plain - plain[..., ::-1]).max() > 50  # the swap shows


def test_acescct_lut_grades_before_the_tone_map(gpu, demo):
    lut = _swap_lut()
    plain = _render(View(aovs=()), demo).image[..., :3].astype(int)
    before = _render(View(aovs=(), lut=lut), demo).image[..., :3].astype(int)
    after = (
        _render(View(aovs=(), lut=lut, grading=Grading(space="display")), demo)
        .image[..., :3]
        .astype(int)
    )
    # Swapping AP1 channels in ACEScct before the tone map is a different
    # image from swapping the display's channels after it, and from no LUT.
    assert np.abs(before - plain).mean() > 10
    assert np.abs(before - after).mean() > 2
    # Red and blue trade places in both.
    red, blue = plain[..., 0].mean(), plain[..., 2].mean()
    assert (before[..., 0].mean() - before[..., 2].mean()) * (red - blue) < 0


def test_shadows_off_only_brightens(gpu, demo):
    lit = _render(View(aovs=("hdr",)), demo).hdr[..., :3]
    flat = _render(View(aovs=("hdr",), shadows=None), demo).hdr[..., :3]
    # Without the shadow map no pixel gets darker and the shaded ground does
    # get brighter (the sun's share comes back).
    assert (flat >= lit - 1e-3 * np.maximum(lit, 1.0)).all()
    assert (flat - lit).max() > 0.5
    assert (flat > lit + 0.05).mean() > 0.02


def test_shadow_resolution_changes_the_shadow_edges(gpu, demo):
    fine = _render(View(aovs=("hdr",), shadows=Shadows(resolution=4096)), demo)
    coarse = _render(View(aovs=("hdr",), shadows=Shadows(resolution=256)), demo)
    d = np.abs(fine.hdr[..., :3] - coarse.hdr[..., :3])
    assert d.max() > 0.05


def _grey_quad_scene() -> Scene:
    s = Scene(name="unlit", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    quad = Primitive(
        positions=[[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]],
        indices=[0, 1, 2, 0, 2, 3],
        material=Material(base_color_factor=(0.8, 0.8, 0.8, 1.0)),
    )
    s.add(Node(name="quad", mesh=Mesh([quad]), rotation=(-0.38268343, 0, 0, 0.9238795)))
    cam = Camera(yfov=0.9, znear=0.05, name="front")
    s.add(
        Node(
            name="front",
            camera=cam,
            translation=(0.0, 0.0, 3.0),
            rotation=look_at_rotation((0.0, 0.0, 3.0), (0.0, 0.0, 0.0)),
        )
    )
    return s


def test_default_lights_add_a_sun_to_an_unlit_scene(gpu):
    scene = _grey_quad_scene()
    on = _render(View(aovs=("hdr",)), scene).hdr[..., :3]
    off = _render(View(aovs=("hdr",), default_lights=False), scene).hdr[..., :3]
    centre = (slice(H // 2 - 5, H // 2 + 5), slice(W // 2 - 5, W // 2 + 5))
    # The sun lights the quad; with no lights it is black (the sky is black).
    assert on[centre].min() > 0.1
    assert off[centre].max() < 1e-3


def test_frustum_culling_skips_objects_but_not_pixels(gpu, demo):
    culled = _render(View(aovs=()), demo)
    every = _render(View(aovs=(), frustum_culling=False), demo)
    assert culled.stats["visible_objects"] < culled.stats["objects"]
    assert every.stats["visible_objects"] == every.stats["objects"]
    assert np.array_equal(culled.image, every.image)


def test_aovs_choose_what_is_read_back(gpu, demo):
    f = _render(View(aovs=("depth", "motion")), demo)
    assert f.hdr is None and f.normal is None
    assert f.depth.shape == (H, W) and f.motion.shape == (H, W, 2)
    g = _render(View(aovs=("hdr", "normal")), demo)
    assert g.depth is None and g.motion is None
    assert g.hdr.shape == (H, W, 4) and g.normal.shape == (H, W, 3)


# -- ember render -----------------------------------------------------------------

# Three emissive quads (red, green, blue), each in front of its own camera; the
# first camera in the file is "red", so only a named camera shows another one.
# (The sky is the glTF default: .glb files hold no sky colour.)
_QUADS = {"red": (-6.0, (1, 0, 0)), "green": (0.0, (0, 1, 0)), "blue": (6.0, (0, 0, 1))}


def _three_cameras(path) -> None:
    from ember.scene.export import write_glb

    s = Scene(name="three", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    for name, (x, colour) in _QUADS.items():
        quad = Primitive(
            positions=[[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]],
            indices=[0, 1, 2, 0, 2, 3],
            material=Material(base_color_factor=(0, 0, 0, 1), emissive_factor=colour),
        )
        s.add(Node(name=f"{name}-quad", mesh=Mesh([quad]), translation=(x, 0, 0)))
        eye = (x, 0.0, 2.0)
        s.add(
            Node(
                name=name,
                camera=Camera(yfov=0.6, znear=0.05, name=f"{name}-lens"),
                translation=eye,
                rotation=look_at_rotation(eye, (x, 0.0, 0.0)),
            )
        )
    write_glb(s, path)


@pytest.mark.parametrize("camera", [None, "red", "green", "blue", "blue-lens"])
def test_camera_flag_renders_from_the_named_camera(gpu, tmp_path, capsys, camera):
    scene = tmp_path / "three.glb"
    _three_cameras(scene)
    out = tmp_path / "out.png"
    argv = ["render", str(scene), "--size", SIZE, "-o", str(out)]
    if camera is not None:
        argv += ["--camera", camera]
    assert main(argv) == 0, capsys.readouterr().err
    name = (camera or "red").split("-")[0]
    assert f"camera {name!r}" in capsys.readouterr().out
    img = _png(out)
    # The quad fills the middle of the view; the other two are out of frame.
    mid = img[H // 2 - 10 : H // 2 + 10, W // 2 - 10 : W // 2 + 10].mean(axis=(0, 1))
    # The tone map's hue shift leaves the others some (pure green emission
    # shows as about (90, 207, 47)); the quad's own channel leads by far.
    k = _QUADS[name][1].index(1)
    others = np.delete(mid, k)
    assert mid[k] > 150 and mid[k] > 2.0 * others.max(), mid


@pytest.fixture(scope="module")
def default_png(gpu, tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "default.png"
    assert main(["render", "--size", SIZE, "-o", str(out)]) == 0
    return _png(out)


def _cli_render(tmp_path, *flags) -> tuple[np.ndarray, dict]:
    out, stats = tmp_path / "out.png", tmp_path / "stats.json"
    argv = ["render", "--size", SIZE, "-o", str(out), "--stats-json", str(stats)]
    assert main([*argv, *flags]) == 0
    return _png(out), json.loads(stats.read_text())


#: `ember render` lights the demo (and scenes without lights) by the procedural
#: sky: the View it renders is the default one with that environment.
SKY = Environment()


def test_no_env_renders_the_sky_hemisphere(gpu, tmp_path, demo, default_png):
    img, _ = _cli_render(tmp_path, "--no-env")
    assert np.array_equal(img, _render(View(), demo).image[..., :3].astype(np.int16))
    assert np.abs(img - default_png).mean() > 1


def test_default_render_is_the_default_view(gpu, demo, default_png):
    api = _render(View(environment=SKY), demo).image[..., :3].astype(np.int16)
    assert default_png.shape == (H, W, 3)  # --size WIDTHxHEIGHT
    assert np.array_equal(default_png, api)


def test_size_flag_sets_the_image_size(gpu, tmp_path):
    img, _ = _cli_render(tmp_path, "--size", "64x48")
    assert img.shape == (48, 64, 3)


def test_exposure_flag_is_view_exposure(gpu, tmp_path, demo, default_png):
    img, _ = _cli_render(tmp_path, "--exposure", "1.5")
    api = _render(View(exposure=1.5, environment=SKY), demo).image[..., :3]
    api = api.astype(np.int16)
    assert np.array_equal(img, api)
    assert (img - default_png).mean() > 10  # 1.5 stops brighter


def test_config_flag_sets_the_view(gpu, tmp_path, demo, default_png):
    cfg = tmp_path / "look.toml"
    cfg.write_text('tonemap = "agx"\nexposure = -1.0\n[shadows]\nresolution = 512\n')
    img, _ = _cli_render(tmp_path, "--config", str(cfg))
    view = View(
        tonemap="agx",
        exposure=-1.0,
        shadows=Shadows(resolution=512),
        environment=SKY,
    )
    assert np.array_equal(img, _render(view, demo).image[..., :3].astype(np.int16))
    assert np.abs(img - default_png).mean() > 10
    # A flag overrides the file's value.
    img2, _ = _cli_render(tmp_path, "--force", "--config", str(cfg), "--exposure", "0")
    view0 = dataclasses.replace(view, exposure=0.0)
    assert np.array_equal(img2, _render(view0, demo).image[..., :3].astype(np.int16))


def test_path_flag_selects_the_path(gpu, tmp_path):
    _, stats = _cli_render(tmp_path, "--path", "clustered")
    names = [p["name"] for p in stats["passes"]]
    assert "cluster_culling" in names and "clustered_opaque" in names
    _, stats = _cli_render(tmp_path, "--force", "--path", "deferred")
    assert "cluster_culling" not in [p["name"] for p in stats["passes"]]


def test_demo_lights_flag_switches_on_point_lights(gpu, tmp_path, default_png):
    img, _ = _cli_render(tmp_path, "--demo-lights", "64")
    api = _render(View(environment=SKY), ember.demo_scene(point_lights=64))
    assert np.array_equal(img, api.image[..., :3].astype(np.int16))
    assert (img - default_png).mean() > 1  # 64 more lights only add light
    assert (img - default_png).min() >= -2


# -- ember post -------------------------------------------------------------------


@pytest.fixture(scope="module")
def hdr_exr(tmp_path_factory):
    rng = np.random.default_rng(11)
    img = (2.0 ** rng.uniform(-6, 4, (24, 40, 3))).astype(np.float32)
    img[10:14, 18:22] = 60.0  # a bright patch for bloom
    path = tmp_path_factory.mktemp("post") / "in.exr"
    write_exr(path, img)
    return path, read_image(path).astype(np.float64)  # the half-float values


def _cli_post(tmp_path, src, *flags, name="out.exr") -> np.ndarray:
    out = tmp_path / name
    assert main(["post", str(src), "-o", str(out), "--force", *flags]) == 0
    return read_image(out).astype(np.float64)


# Display code values written to a half-float EXR: 2**-11 relative, so 5e-4 at
# 1.0; the GPU's float32 against the float64 reference adds about 1e-5.
CODE_ATOL = 1e-3


@pytest.mark.parametrize(
    ("flags", "settings"),
    [
        ((), {}),
        (("--exposure", "1.5"), {"exposure_ev": 1.5}),
        (("--tonemap", "agx"), {"operator": "agx"}),
        (
            ("--tonemap", "aces", "--exposure", "-2"),
            {"operator": "aces", "exposure_ev": -2.0},
        ),
        (("--ev100", "3"), {"exposure_ev": math.log2(exposure_scale(3.0))}),
    ],
    ids=["default", "exposure", "tonemap", "tonemap+exposure", "ev100"],
)
def test_post_exposure_and_tonemap_flags(gpu, tmp_path, hdr_exr, flags, settings):
    src, img = hdr_exr
    got = _cli_post(tmp_path, src, *flags)
    want = Tonemap(**settings).reference(img)
    err = np.abs(got - want)
    assert err.max() <= CODE_ATOL, f"{flags}: max {err.max():.2e}"


def test_post_linear_output_is_the_exposed_input(gpu, tmp_path, hdr_exr):
    src, img = hdr_exr
    got = _cli_post(tmp_path, src, "--output-space", "linear", "--exposure", "1")
    np.testing.assert_allclose(got, 2.0 * img, rtol=1e-3)  # half-float file


def test_post_png_is_the_rounded_display_image(gpu, tmp_path, hdr_exr):
    src, img = hdr_exr
    out = tmp_path / "out.png"
    assert main(["post", str(src), "-o", str(out), "--tonemap", "hable"]) == 0
    want = Tonemap(operator="hable").reference(img) * 255.0
    assert np.abs(_png(out) - want).max() <= ROUNDING


def test_post_input_space_srgb_decodes_first(gpu, tmp_path):
    rng = np.random.default_rng(12)
    codes = rng.integers(0, 256, (16, 24, 3), dtype=np.uint8)
    src = tmp_path / "in.png"
    Image.fromarray(codes).save(src)
    got = _cli_post(tmp_path, src, "--input-space", "srgb", "--output-space", "linear")
    c = codes / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(got, lin, rtol=1e-3, atol=1e-6)
    raw = _cli_post(tmp_path, src, "--output-space", "linear", name="raw.exr")
    assert np.abs(raw - got).max() > 0.1  # without the flag it is not decoded


def test_post_lut_flags(gpu, tmp_path, hdr_exr):
    src, img = hdr_exr
    cube = tmp_path / "swap.cube"
    _swap_lut().save_cube(cube)
    plain = _cli_post(tmp_path, src, name="plain.exr")
    display = _cli_post(tmp_path, src, "--lut", str(cube), "--lut-space", "display")
    # After the tone map: the display image with red and blue swapped.
    assert np.abs(display - plain[..., ::-1]).max() <= CODE_ATOL
    before = _cli_post(tmp_path, src, "--lut", str(cube), name="acescct.exr")
    api = post(img.astype(np.float32), lut=_swap_lut(), grading=Grading(), bits=16)
    assert np.abs(before - api).max() <= CODE_ATOL  # --lut-space acescct default
    assert (
        np.abs(before - plain).mean() > 0.05 and np.abs(before - display).mean() > 0.01
    )


def test_post_bloom_flag(gpu, tmp_path, hdr_exr):
    src, img = hdr_exr
    plain = _cli_post(tmp_path, src, "--output-space", "linear", name="plain.exr")
    got = _cli_post(tmp_path, src, "--output-space", "linear", "--bloom", "natural")
    api = post(img.astype(np.float32), bloom=Bloom.NATURAL, output_space="linear")
    np.testing.assert_allclose(got, api, rtol=1e-3, atol=1e-6)
    assert np.abs(got - plain).max() > 0.1  # the bright patch spreads


def test_post_auto_exposure_flag(gpu, tmp_path, hdr_exr):
    src, img = hdr_exr
    bright = tmp_path / "bright.exr"
    write_exr(bright, img * 16.0)
    a = _cli_post(tmp_path, src, "--auto-exposure", "--output-space", "linear")
    b = _cli_post(
        tmp_path, bright, "--auto-exposure", "--output-space", "linear", name="b.exr"
    )
    # The histogram exposure takes the factor of 16 back out.
    ratio = np.median(b / np.maximum(a, 1e-6))
    assert abs(ratio - 1.0) < 0.05, ratio
    stats: dict = {}
    api = post(
        img.astype(np.float32),
        auto_exposure=AutoExposure(),
        output_space="linear",
        stats=stats,
    )
    np.testing.assert_allclose(a, api, rtol=1e-3, atol=1e-6)
    assert abs(np.median(a / img) - 1.0) > 0.05  # it did expose the input
