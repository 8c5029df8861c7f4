"""SSAO and SSAO+ on scenes with known occlusion, and what every AO method
shares: the settings, the frame plumbing, the output."""

from __future__ import annotations

import numpy as np
import pytest

from ember.ao import Ssao, SsaoPlus
from ember.errors import InputError
from ember.renderer import Renderer
from ember.view import PATHS, View

from .scenes import corner_ao, corner_scene, floating_scene, floor_x, top_camera

W, H = 96, 64


def _ao(settings, scene=None, path="forward", **view):
    spec = top_camera()
    v = View(path=path, aovs=("ao",), ao=settings, shadows=None, **view)
    f = Renderer(W, H, v).render(scene or corner_scene(), spec)
    return f, floor_x(W, H, spec)


@pytest.mark.parametrize("cls", [Ssao, SsaoPlus])
def test_an_open_floor_reads_one(gpu, cls):
    f, x = _ao(cls(), corner_scene(wall=False))
    assert f.ao[x > 0.05].min() >= 0.999


@pytest.mark.parametrize(
    "cls, bound, contrast", [(Ssao, 0.05, 0.03), (SsaoPlus, 0.045, 0.1)]
)
def test_the_corner_against_its_closed_form(gpu, cls, bound, contrast):
    f, x = _ao(cls(radius=0.5))
    floor = x > 0.02
    err = f.ao[floor] - corner_ao(x[floor], 0.5)
    # measured 0.040 (SSAO) and 0.036 (SSAO+), too bright: a kernel point
    # inside the radius is hidden only when the wall is nearer than it, not
    # whenever the wall is within the radius
    print(f"{cls.method}: mae {np.abs(err).mean():.4f} bias {err.mean():.4f}")
    assert np.abs(err).mean() < bound
    # darker toward the wall (SSAO's sphere kernel, half of it under any
    # surface and its open half doubled, sees little of it), open beyond R
    assert f.ao[floor & (x < 0.1)].mean() < f.ao[floor & (x > 0.3)].mean() - contrast
    assert f.ao[floor & (x > 0.55)].min() >= 0.999


@pytest.mark.parametrize("cls", [Ssao, SsaoPlus])
def test_an_occluder_beyond_the_radius_occludes_nothing(gpu, cls):
    spec = top_camera()
    v = View(aovs=("ao", "depth"), ao=cls(radius=0.3), shadows=None)
    f = Renderer(W, H, v).render(floating_scene(), spec)
    floor = np.abs(f.depth - 2.0) < 0.2  # the floor, not the plate
    # the plate is 1.2 m above the floor, 4 radii away
    assert f.ao[floor].min() >= 0.999, f.ao[floor].min()


def test_every_path_gives_the_same_ao(gpu):
    ref = None
    for path in PATHS:
        f, _ = _ao(SsaoPlus(), path=path)
        assert np.isfinite(f.ao).all()
        if ref is None:
            ref = f.ao
        else:
            # the G-buffer's encoded normals turn a kernel sample or two
            d = np.abs(f.ao - ref)
            assert d.mean() < 1e-3 and d.max() < 0.03, (path, d.mean(), d.max())


def test_sky_pixels_are_open_and_half_resolution_is_upsampled(gpu):
    full, x = _ao(SsaoPlus())
    half, _ = _ao(SsaoPlus(resolution="half"))
    assert half.ao.shape == (H, W)
    assert np.isfinite(half.ao).all()
    floor = x > 0.02
    assert np.abs(half.ao[floor] - full.ao[floor]).mean() < 0.02
    names = [p["name"] for p in half.passes]
    assert "ssao_plus_upsample" in names and "ssao_plus_upsample" not in [
        p["name"] for p in full.passes
    ]
    # the demo courtyard has sky: nothing there occludes, at either size
    from ember import demo_scene

    for settings in (SsaoPlus(denoise=False), SsaoPlus(resolution="half")):
        v = View(aovs=("ao", "depth"), ao=settings, shadows=None)
        f = Renderer(W, H, v).render(demo_scene())
        sky = ~np.isfinite(f.depth)
        assert sky.sum() > 100 and (f.ao[sky] == 1.0).all(), settings


def test_params_are_built_once_per_setting():
    from ember.ao.ssao import _params

    s = SsaoPlus(samples=8)
    assert _params(s, True, 1.0) is _params(SsaoPlus(samples=8), True, 1.0)
    assert _params(s, True, 1.0) is not _params(s, True, 2.0)
    assert not _params(s, True, 1.0).flags.writeable


def test_ao_darkens_ambient_light_only(gpu):
    from ember.scene.model import Light, Node
    from ember.scene.shapes import look_at_rotation

    def scene(sky):
        s = corner_scene()
        s.sky_color = s.ground_color = (sky, sky, sky)
        eye = np.array([3.0, 4.0, 1.0])
        s.add(
            Node(
                name="sun",
                translation=tuple(eye),
                rotation=look_at_rotation(eye, (0.0, 0.0, 0.0)),
                light=Light(kind="directional", intensity=2.0, cast_shadows=False),
            )
        )
        return s

    spec = top_camera()

    def image(sky, ao):
        v = View(aovs=("hdr",), ao=ao, shadows=None, default_lights=False)
        return Renderer(W, H, v).render(scene(sky), spec).hdr[..., :3]

    # no ambient light: AO changes nothing
    np.testing.assert_allclose(image(0.0, SsaoPlus()), image(0.0, None), atol=1e-3)
    # ambient light: darker by the occlusion, near the wall only
    x = floor_x(W, H, spec)
    lit, plain = image(1.0, SsaoPlus()), image(1.0, None)
    near, far = (x > 0.02) & (x < 0.1), x > 0.7
    assert (lit[near] < plain[near] - 1e-3).all(axis=-1).mean() > 0.9
    np.testing.assert_allclose(lit[far], plain[far], rtol=2e-3)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Ssao(radius=0), "radius"),
        (lambda: Ssao(radius=float("nan")), "radius"),
        (lambda: Ssao(samples=0), "samples"),
        (lambda: SsaoPlus(resolution="quarter"), "resolution"),
    ],
)
def test_bad_settings_name_the_field(make, field):
    with pytest.raises(InputError, match=field):
        make()


def test_view_takes_only_ao_settings():
    with pytest.raises(InputError, match=r"View\.ao"):
        View(ao="gtao")


def test_toml_ao_table(tmp_path):
    from ember.config import load_view

    p = tmp_path / "v.toml"
    p.write_text('[ao]\nmethod = "ssao_plus"\nradius = 1\nsamples = 8\n')
    v = load_view(p)
    assert isinstance(v.ao, SsaoPlus) and v.ao.radius == 1.0 and v.ao.samples == 8
    p.write_text('[ao]\nmethod = "nope"\n')
    with pytest.raises(InputError, match=r"ao\.method"):
        load_view(p)
    p.write_text('[ao]\nmethod = "ssao"\nslices = 3\n')
    with pytest.raises(InputError, match=r"ao\.slices"):
        load_view(p)


def test_render_writes_the_ao_buffer_linearly(gpu, tmp_path, capsys):
    from PIL import Image

    from ember.cli.main import main

    png = tmp_path / "ao.png"
    args = ["render", "--size", "64x36", "--ao", "ssao_plus", "--ao-radius", "1.5"]
    assert main([*args, "--aov", "ao", "-o", str(png)]) == 0
    raw = png.read_bytes()
    assert raw[24:26] == bytes([16, 0])  # IHDR: 16 bits, grey
    a = np.asarray(Image.open(png), np.float64).reshape(36, 64) / 65535.0
    assert a.max() == pytest.approx(1.0) and a.min() < 0.9
    # the same buffer the Python API returns
    from ember import demo_scene

    v = View(aovs=("ao",), ao=SsaoPlus(radius=1.5))
    want = Renderer(64, 36, v).render(demo_scene()).ao
    assert np.abs(a - want).max() < 2e-3
    # refuses to overwrite, and --ao-radius needs a method
    assert main([*args, "--aov", "ao", "-o", str(png)]) == 2
    assert (
        main(
            [
                "render",
                "--size",
                "64x36",
                "--ao-radius",
                "1",
                "-o",
                str(tmp_path / "b.png"),
            ]
        )
        == 2
    )
    assert "--ao" in capsys.readouterr().err


def test_aov_exr_holds_the_values(gpu, tmp_path):
    exr = pytest.importorskip("OpenEXR")
    from ember.cli.main import main

    out = tmp_path / "d.exr"
    assert main(["render", "--size", "64x36", "--aov", "depth", "-o", str(out)]) == 0
    from ember import demo_scene

    want = Renderer(64, 36, View(aovs=("depth",))).render(demo_scene()).depth
    with exr.File(str(out)) as f:
        got = np.asarray(f.channels()["Y"].pixels, np.float64)
    fin = np.isfinite(want)
    np.testing.assert_allclose(got[fin], want[fin], rtol=1e-5)
