"""HBAO against scenes whose AO is known in closed form.

The definition (see :mod:`ember.ao`): the cosine-weighted fraction of the
hemisphere around the normal that is unoccluded within ``radius`` (a hard
cutoff). Under the cosine weighting, directions project to the unit disc with
uniform density (Malley), so a floor point at distance d from an infinite
wall (a 90-degree corner) sees the wall within R exactly in the directions
whose disc coordinate toward the wall exceeds c = d / R: ray length
d / x < R. That is the disc's segment beyond the chord at c, so

    AO(d) = 1 - (acos(c) - c sqrt(1 - c^2)) / pi   (c < 1; 1 beyond R),

0.5 at the wall. A solid-angle (uniform) weighting gives 0.5 + c / 2 instead
(0.06 to 0.09 above it from c = 0.2 to 0.8), and a method without the
cutoff gives 0.5 wherever it reaches the wall. Renders are 160x90.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import ember
from ember.ao import Hbao, ao_from_name
from ember.bench.soak import resident_bytes
from ember.cli.main import main
from ember.config import view_from_dict
from ember.errors import InputError
from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene import shapes
from ember.scene.model import Camera, Material, Mesh, Node, Scene
from ember.view import PATHS, View

W, H = 160, 90
R = 0.5
YFOV = 0.9
#: The corner's camera: in front of the wall (the plane x = 0, facing -X),
#: above the floor (y = 0, x < 0), looking down at the foot of the wall.
EYE = (-2.2, 1.5, 0.0)
TARGET = (-0.3, 0.0, 0.0)


def _plane(name, size=6.0, **node):
    return Node(
        name=name, mesh=Mesh([shapes.plane((size, size), material=Material())]), **node
    )


def corner() -> Scene:
    """A 6 m floor and a 6 m wall meeting at x = 0 under a black sky."""
    s = Scene(name="corner", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    s.add(_plane("floor", translation=(-3.0, 0.0, 0.0)))
    q = float(np.sin(np.pi / 4))  # +90 degrees about Z: the plane's +Y to -X
    s.add(_plane("wall", rotation=(0.0, 0.0, q, q), translation=(0.0, 3.0, 0.0)))
    return s


def floor_only() -> Scene:
    s = Scene(name="floor", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    s.add(_plane("floor"))
    return s


def camera(eye=EYE, target=TARGET) -> CameraSpec:
    return CameraSpec(look_at(eye, target), Camera(yfov=YFOV, znear=0.05), "c")


def render(settings, scene=None, spec=None, path="forward"):
    view = View(path=path, ao=settings, aovs=("ao", "depth", "normal"))
    return Renderer(W, H, view).render(scene or corner(), spec or camera())


def world_positions(frame, spec: CameraSpec) -> np.ndarray:
    """``(H, W, 3)`` world positions of the pixel centres from the linear
    view depth."""
    h, w = frame.depth.shape
    y, x = np.mgrid[0:h, 0:w] + 0.5
    t = np.tan(YFOV / 2)
    z = frame.depth.astype(np.float64)
    pv = np.stack(
        [(x / w * 2 - 1) * t * w / h * z, (1 - y / h * 2) * t * z, -z, np.ones_like(z)],
        -1,
    )
    return (pv @ np.linalg.inv(spec.view).T)[..., :3]


def corner_ao(d):
    c = np.clip(np.asarray(d, np.float64) / R, 0.0, 1.0)
    return 1.0 - (np.arccos(c) - c * np.sqrt(1.0 - c * c)) / np.pi


def floor_bins(frame, spec, edges):
    """Mean AO and closed form of the corner's floor pixels near the middle
    of the image (|z| < 0.6, away from the sides where the march leaves the
    screen) in bins of distance to the wall."""
    p = world_positions(frame, spec)
    floor = (frame.normal[..., 1] > 0.9) & np.isfinite(frame.depth)
    floor &= np.abs(p[..., 2]) < 0.6
    d = -p[..., 0]
    out = []
    for lo, hi in itertools.pairwise(edges):
        m = floor & (d >= lo) & (d < hi)
        assert m.sum() >= 20, f"too few floor pixels at {lo}-{hi} m: {m.sum()}"
        out.append((lo, float(frame.ao[m].mean()), float(corner_ao(d[m]).mean())))
    return out


#: Bins of distance to the wall, inside the radius (0.1 to 0.45 m): the first
#: 0.1 m is left out, where the blur and the upsample mix floor with wall.
EDGES = np.arange(0.1, 0.451, 0.05)


@pytest.mark.parametrize(
    ("settings", "bound"),
    [
        # measured 0.0224 at most (0.20-0.25 m; the march's last step falls
        # short of the horizon's top at the radius, so HBAO under-occludes a
        # little): 0.035 leaves room for another adapter's noise and fails
        # the uniform weighting (>= 0.06) and a missing cutoff.
        (Hbao(radius=R), 0.035),
        (Hbao(radius=R, denoise=False), 0.035),  # measured 0.0245
        (Hbao(radius=R, directions=16, steps=12, denoise=False), 0.02),  # 0.0126
        # half resolution: the upsample blends across the bins; measured 0.046
        (Hbao(radius=R, resolution="half"), 0.06),
    ],
    ids=["default", "raw", "16x12", "half"],
)
def test_corner_matches_the_closed_form(gpu, settings, bound):
    f = render(settings)
    assert np.isfinite(f.ao).all()
    errors = [(lo, got - want) for lo, got, want in floor_bins(f, camera(), EDGES)]
    worst = max(abs(e) for _, e in errors)
    assert worst <= bound, errors


def test_beyond_the_radius_the_floor_is_open(gpu):
    # the corner's floor from 0.55 m on, where the wall is out of reach
    # (measured 0.99991 raw and 0.99936 blurred: the blur takes in a little
    # of the darker floor inside the radius)
    for settings, lo in (
        (Hbao(radius=R, denoise=False), 0.9995),
        (Hbao(radius=R), 0.998),
    ):
        (_, got, want), *_ = floor_bins(render(settings), camera(), [0.55, 0.8])
        assert want == 1.0
        assert got >= lo


@pytest.mark.parametrize(
    "settings",
    [Hbao(), Hbao(denoise=False), Hbao(resolution="half"), Hbao(attenuation=True)],
    ids=["default", "raw", "half", "attenuation"],
)
def test_open_floor_reads_one_and_the_sky_one(gpu, settings):
    # a floor seen at about 18 degrees to the horizon, the sky above it
    spec = camera(eye=(0.0, 1.0, 3.0), target=(0.0, 0.0, 0.0))
    f = render(settings, floor_only(), spec)
    sky = ~np.isfinite(f.depth)
    assert sky.sum() > 100 and (~sky).sum() > 100
    assert (f.ao[sky] == 1.0).all()
    # measured 0.99951 at the lowest raw (one r16float step below 1), 0.99902
    # blurred and 0.99854 at half resolution: 0.995 fails any systematic
    # self-occlusion of a plane
    assert f.ao[~sky].min() >= 0.995
    assert np.isfinite(f.ao).all()


def test_attenuation_only_lightens_the_corner(gpu):
    # W(r) = 1 - r^2 / R^2 weights each rise of the horizon by less than 1:
    # never darker than the hard cutoff, and much lighter halfway to the
    # radius, where the wall's occluding points are all far (measured 0.11
    # lighter at 0.1 m, 0.10 at 0.2 m, 0.025 at 0.4 m).
    hard = floor_bins(render(Hbao(radius=R)), camera(), EDGES)
    soft = floor_bins(render(Hbao(radius=R, attenuation=True)), camera(), EDGES)
    for (lo, h, _), (_, s, _) in zip(hard, soft, strict=True):
        assert s >= h - 0.005, (lo, h, s)
    assert soft[2][1] - hard[2][1] > 0.05


def test_every_path_gives_the_same_ao(gpu):
    # every path writes the same depth and normals (the deferred ones through
    # their G-buffer's encoding: measured 0.00098, one r16float step near 1)
    base = render(Hbao(radius=R)).ao
    for path in PATHS[1:]:
        ao = render(Hbao(radius=R), path=path).ao
        assert np.abs(ao - base).max() <= 2e-3, path


def test_demo_scene_is_finite_occluded_and_steady(gpu):
    demo = ember.demo_scene()
    r = Renderer(W, H, View(ao=Hbao(), aovs=("ao",)))
    f = r.render(demo)
    assert np.isfinite(f.ao).all()
    assert f.ao.min() >= 0.0 and f.ao.max() <= 1.0
    # the demo's contact shadows (measured minimum 0.11, mean 0.986)
    assert f.ao.min() < 0.5 and f.ao.mean() > 0.9
    try:
        resident_bytes()
    except InputError as exc:
        pytest.skip(str(exc))
    # 10 warm-up frames, then the resident set over 30. A shader recompiled at
    # every bind on lavapipe grows it by hundreds of KiB every frame; after
    # the file's other tests the allocator also grows once in a while (one
    # step of 64 KiB to 1.7 MiB measured in some runs, none in others), so the
    # growth is counted without the largest single step: measured 0 KiB a
    # frame; 30 fails a leak of a tenth of the recompiling one.
    for _ in range(10):
        r.render(demo)
    kib = []
    for _ in range(31):
        r.render(demo)
        kib.append(resident_bytes() / 1024)
    steps = np.diff(kib)
    per_frame = (steps.sum() - steps.max()) / (len(steps) - 1)
    assert per_frame < 30.0, (per_frame, steps)


@pytest.mark.parametrize(
    ("fields", "word"),
    [
        ({"directions": 0}, "directions"),
        ({"directions": 65}, "directions"),
        ({"steps": 0}, "steps"),
        ({"steps": 2.5}, "steps"),
        ({"attenuation": "yes"}, "attenuation"),
        ({"radius": -1.0}, "radius"),
        ({"resolution": "quarter"}, "resolution"),
    ],
)
def test_bad_settings_name_the_field(fields, word):
    with pytest.raises(InputError, match=word):
        Hbao(**fields)
    with pytest.raises(InputError, match=word):
        view_from_dict({"ao": {"method": "hbao", **fields}})


def test_by_name_and_from_a_table():
    assert ao_from_name("hbao", radius=0.25) == Hbao(radius=0.25)
    v = view_from_dict({"ao": {"method": "hbao", "directions": 4, "attenuation": True}})
    assert v.ao == Hbao(directions=4, attenuation=True)


def test_command_line(gpu, tmp_path, capsys):
    out = tmp_path / "ao.png"
    args = ["render", "--size", "64x36", "--ao", "hbao", "--aov", "ao", "-o"]
    assert main([*args, str(out)]) == 0
    assert out.stat().st_size > 0
    assert main([*args, str(tmp_path / "r.png"), "--ao-radius", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("ember: error: ") and "radius" in err[-1]
    cfg = tmp_path / "look.toml"
    cfg.write_text('[ao]\nmethod = "hbao"\ndirections = 0\n')
    assert (
        main(
            [
                "render",
                "--size",
                "64x36",
                "--config",
                str(cfg),
                "-o",
                str(tmp_path / "c.png"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("ember: error: ") and "directions" in err[-1]


def test_demo_scene_against_the_ray_traced_reference(gpu):
    # The bound is 0.07 (mean absolute error at 640x360, measured
    # 0.014 there); at 160x90 with 256 rays a pixel HBAO measured 0.0188
    # (seeds 0 and 1 of the reference alike to 1e-4). 0.03 leaves room for
    # another adapter's rounding and fails a march without the radius cutoff
    # (0.061). The weighting is the corner's to check: the demo is mostly
    # open, and the solid-angle one measured 0.021 here.
    pytest.importorskip("embreex")
    from ember.reference.ao import reference_ao

    demo = ember.demo_scene()
    node, cam, world = demo.cameras()[0]
    spec = CameraSpec(np.linalg.inv(world), cam, node.name)
    view = View(ao=Hbao(radius=R), aovs=("ao", "normal", "depth"))
    f = Renderer(W, H, view).render(demo, spec)
    ref = reference_ao(
        demo, spec, W, H, radius=R, normals=f.normal, depth=f.depth, progress=False
    )
    v = ref.valid
    assert v.sum() > W * H // 2
    mae = float(np.abs(f.ao[v] - ref.ao[v]).mean())
    assert mae <= 0.03, mae
