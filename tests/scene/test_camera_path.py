"""Camera paths: an orbit, a dolly and keyframes give the poses worked by
hand, a TOML file drives ``ember render --frames``, and bad paths are named."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ember.cli.main import main
from ember.errors import InputError
from ember.scene.camera_path import CameraKey, CameraPath, camera_path_from_dict


def test_an_orbit_circles_its_centre():
    p = CameraPath(kind="orbit", center=(1, 0, 0), radius=2.0, height=0.5, period=4.0)
    eye, target = p.pose(1.0)  # a quarter turn
    assert np.allclose(eye, (3.0, 0.5, 0.0)) and np.allclose(target, (1, 0, 0))
    eye, _ = p.pose(4.0)
    assert np.allclose(eye, (1.0, 0.5, 2.0))
    # the camera looks at the centre: the view's -Z points there
    spec = p.camera(1.0)
    forward = -np.linalg.inv(spec.view)[:3, 2]
    assert np.allclose(
        forward,
        [-1.0, -0.5 / math.sqrt(4.25), 0.0]
        / np.linalg.norm([-1.0, -0.5 / math.sqrt(4.25), 0.0]),
        atol=0.05,
    )


def test_a_dolly_eases_from_start_to_end():
    p = CameraPath(
        kind="dolly", start=(0, 1, 10), end=(0, 1, 2), target=(0, 1, 0), duration=2.0
    )
    assert np.allclose(p.pose(0.0)[0], (0, 1, 10))
    assert np.allclose(p.pose(1.0)[0], (0, 1, 6))  # half way at half time
    assert np.allclose(p.pose(0.5)[0], (0, 1, 10 - 8 * 0.15625))  # smoothstep(0.25)
    assert np.allclose(p.pose(5.0)[0], (0, 1, 2))


def test_keys_pass_through_every_key():
    keys = (
        CameraKey(0.0, (0, 1, 5), (0, 0, 0)),
        CameraKey(1.0, (5, 1, 0), (0, 0, 0)),
        CameraKey(3.0, (0, 1, -5), (0, 1, 0)),
    )
    p = CameraPath(keys=keys)
    for k in keys:
        eye, target = p.pose(k.time)
        assert np.allclose(eye, k.position) and np.allclose(target, k.target)
    # held at the ends
    assert np.allclose(p.pose(-1.0)[0], keys[0].position)
    assert np.allclose(p.pose(9.0)[1], keys[-1].target)
    # two keys: a straight line
    two = CameraPath(keys=keys[:2])
    assert np.allclose(two.pose(0.5)[0], (2.5, 1, 2.5))


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"kind": "spiral"}, "camera_path.kind: 'spiral'"),
        (
            {"key": [{"time": 0, "position": [0, 0, 1], "target": [0, 0, 0]}]},
            "at least 2 keys",
        ),
        (
            {
                "key": [
                    {"time": 1, "position": [0, 0, 1], "target": [0, 0, 0]},
                    {"time": 1, "position": [0, 0, 2], "target": [0, 0, 0]},
                ]
            },
            "must increase",
        ),
        (
            {"key": [{"time": 0, "position": [0, 0], "target": [0, 0, 0]}] * 2},
            "position must be 3",
        ),
        ({"key": [{"time": 0, "position": [0, 0, 1]}] * 2}, "has no target"),
        ({"kind": "orbit", "radius": -1}, "radius"),
        ({"kind": "orbit", "period": float("inf")}, "period"),
        (
            {"kind": "dolly", "start": [0, 1, 0], "target": [0, 1, 0]},
            "must not be its target",
        ),
        ({"kind": "orbit", "speed": 2}, "unknown key camera_path.speed"),
    ],
)
def test_bad_paths_are_named(data, needle):
    with pytest.raises(
        InputError, match=needle.replace("(", r"\(").replace(".", r"\.")
    ):
        camera_path_from_dict(data, origin="path.toml")


def test_render_along_a_path(gpu, capsys, tmp_path):
    toml = tmp_path / "path.toml"
    toml.write_text(
        "[camera_path]\nkind = 'orbit'\ncenter = [0.0, 1.0, -6.0]\nradius = 8.0\n"
        "height = 3.0\nperiod = 4.0\n"
    )
    pattern = tmp_path / "o_%02d.png"
    code = main(
        [
            "render",
            "--size",
            "64x36",
            "--frames",
            "3",
            "--fps",
            "2",
            "--camera-path",
            str(toml),
            "-o",
            str(pattern),
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "3 frames of 64x36 at 2 fps" in out
    from PIL import Image

    a, b = (np.asarray(Image.open(tmp_path / f"o_{i:02d}.png"), float) for i in (0, 1))
    assert np.abs(a - b).mean() > 10.0  # a quarter turn apart
    bad = tmp_path / "bad.toml"
    bad.write_text("[camera_path]\nkind = 'keys'\n")
    other = str(tmp_path / "p_%02d.png")
    code = main(["render", "--frames", "2", "--camera-path", str(bad), "-o", other])
    assert code == 2 and "at least 2 keys" in capsys.readouterr().err
