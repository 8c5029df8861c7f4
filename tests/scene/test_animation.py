"""Keyframe animation: each interpolation against values worked by hand,
rotations on the shorter arc, the glTF sample models' animations played, the
renderer following them with motion vectors, and hostile channels refused."""

from __future__ import annotations

import copy
import json
import struct

import numpy as np
import pytest

import ember
from conftest import asset
from ember.errors import InputError
from ember.renderer import Renderer
from ember.scene.animation import Animation, Channel
from ember.scene.model import Node
from ember.view import View


def _node():
    return Node(name="n")


def test_step_linear_and_cubic_spline_by_hand():
    times = [0.0, 1.0, 3.0]
    vals = [[0, 0, 0], [2, 0, 0], [2, 4, 0]]
    step = Channel(_node(), "translation", times, vals, "STEP")
    lin = Channel(_node(), "translation", times, vals, "LINEAR")
    assert step.sample(0.5).tolist() == [0, 0, 0]
    assert step.sample(1.0).tolist() == [2, 0, 0]
    assert lin.sample(0.25).tolist() == [0.5, 0, 0]
    assert lin.sample(2.0).tolist() == [2, 2, 0]
    # clamped outside the keys
    assert lin.sample(-1.0).tolist() == [0, 0, 0] and lin.sample(9.0).tolist() == [
        2,
        4,
        0,
    ]
    # Hermite: values 0 and 1, tangents 0 -> smoothstep; out-tangent m0 = 1
    # per second over a 2 s interval adds (s^3 - 2 s^2 + s) * 2 at s
    cubic = Channel(
        _node(),
        "scale",
        [0.0, 2.0],
        [[0, 0, 0], [0, 0, 0], [1, 0, 0], [0, 0, 0], [1, 1, 1], [0, 0, 0]],
        "CUBICSPLINE",
    )
    s = 0.25
    h01, h10 = 3 * s**2 - 2 * s**3, s**3 - 2 * s**2 + s
    want = h01 * np.array([1, 1, 1]) + h10 * 2.0 * np.array([1, 0, 0])
    assert np.allclose(cubic.sample(0.5), want)
    assert np.allclose(cubic.sample(2.0), [1, 1, 1])


def test_rotations_take_the_shorter_arc_and_stay_unit():
    half = np.sin(np.pi / 4)
    # 0 and 90 degrees about Y; the second key written as -q (the same turn)
    q0 = [0.0, 0.0, 0.0, 1.0]
    q1 = [0.0, -np.sin(np.pi / 4), 0.0, -np.cos(np.pi / 4)]
    c = Channel(_node(), "rotation", [0.0, 1.0], [q0, q1], "LINEAR")
    mid = c.sample(0.5)
    assert np.isclose(np.linalg.norm(mid), 1.0)
    # 45 degrees about +Y (up to sign), not the long way round
    want = np.array([0.0, np.sin(np.pi / 8), 0.0, np.cos(np.pi / 8)])
    assert np.allclose(np.abs(mid), np.abs(want), atol=1e-9)
    cubic = Channel(
        _node(),
        "rotation",
        [0.0, 1.0],
        [[0] * 4, q0, [0] * 4, [0] * 4, [0, half, 0, half], [0] * 4],
        "CUBICSPLINE",
    )
    assert np.isclose(np.linalg.norm(cubic.sample(0.3)), 1.0)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"times": [0.0, 0.0], "values": [[0] * 3] * 2}, "strictly increasing"),
        (
            {"times": [0.0, float("nan")], "values": [[0] * 3] * 2},
            "strictly increasing",
        ),
        ({"times": [0.0, 1.0], "values": [[0] * 3] * 3}, "need 2 values"),
        ({"times": [0.0, 1.0], "values": [[0, 0, float("inf")]] * 2}, "finite"),
        ({"times": [], "values": []}, "no keyframes"),
        ({"path": "weights"}, "path 'weights'"),
        ({"interpolation": "BEZIER"}, "interpolation 'BEZIER'"),
    ],
)
def test_bad_channels_are_refused(kwargs, needle):
    args = {
        "path": "translation",
        "times": [0.0, 1.0],
        "values": [[0] * 3] * 2,
        "interpolation": "LINEAR",
    } | kwargs
    with pytest.raises(InputError, match=needle):
        Channel(
            _node(), args["path"], args["times"], args["values"], args["interpolation"]
        )


def test_an_animation_loops_over_its_length():
    n = _node()
    a = Animation("a", [Channel(n, "translation", [0.0, 2.0], [[0, 0, 0], [4, 0, 0]])])
    a.apply(2.5)  # 0.5 s into the second loop
    assert n.translation == (1.0, 0.0, 0.0)
    a.apply(2.5, loop=False)
    assert n.translation == (4.0, 0.0, 0.0)


def test_interpolation_test_plays_its_three_modes():
    scene = ember.load(asset("InterpolationTest/glTF-Binary/InterpolationTest.glb"))
    by_name = {a.name: a for a in scene.animations}
    assert len(by_name) == 9
    for path in ("Translation", "Rotation", "Scale"):
        modes = {
            by_name[f"{m} {path}"].channels[0].interpolation
            for m in ("Step", "Linear", "CubicSpline")
        }
        assert modes == {"STEP", "LINEAR", "CUBICSPLINE"}
    step = by_name["Step Translation"].channels[0]
    lin = by_name["Linear Translation"].channels[0]
    cub = by_name["CubicSpline Translation"].channels[0]
    t0, t1 = lin.times[0], lin.times[1]
    mid = 0.5 * (t0 + t1)
    # the keys themselves are hit by every mode; between them they differ
    for c in (step, lin, cub):
        k = c.values[1] if c.interpolation == "CUBICSPLINE" else c.values[0]
        assert np.allclose(c.sample(c.times[0]), k)
    assert np.allclose(lin.sample(mid), 0.5 * (lin.values[0] + lin.values[1]))
    assert np.allclose(step.sample(step.times[0] + 1e-6), step.values[0])
    scene.animate(mid)
    assert lin.node.translation == pytest.approx(tuple(lin.sample(mid)))


def test_box_animated_renders_in_motion(gpu):
    scene = ember.load(asset("BoxAnimated/glTF-Binary/BoxAnimated.glb"))
    assert scene.animations and scene.animations[0].duration == pytest.approx(
        3.708, abs=1e-3
    )
    r = Renderer(96, 54, View(aovs=("motion",)))
    frames = list(r.sequence(scene, 6, fps=8.0))
    images = [f.image.astype(float) for f in frames]
    # the box moves up from the first frame and turns after 1.25 s, with
    # motion vectors (measured: 0.85 levels between the first two frames)
    assert np.abs(images[1] - images[0]).mean() > 0.4
    assert np.abs(images[5] - images[0]).mean() > 1.0
    assert max(np.abs(f.motion).max() for f in frames[1:]) > 0.1


def _animated_doc(channel: dict, sampler: dict | None = None):
    """A node animated by one channel over a tiny buffer (times 0, 1 and two
    translations)."""
    times = np.array([0.0, 1.0], np.float32)
    vals = np.array([[0, 0, 0], [1, 0, 0]], np.float32)
    blob = times.tobytes() + vals.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 8},
            {"buffer": 0, "byteOffset": 8, "byteLength": 24},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 2, "type": "SCALAR"},
            {"bufferView": 1, "componentType": 5126, "count": 2, "type": "VEC3"},
        ],
        "nodes": [{"name": "mover"}],
        "scenes": [{"nodes": [0]}],
        "animations": [
            {
                "name": "slide",
                "samplers": [sampler or {"input": 0, "output": 1}],
                "channels": [channel],
            }
        ],
    }
    return doc, blob


def _glb(doc, blob) -> bytes:
    doc = copy.deepcopy(doc)
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    b = blob + b"\0" * (-len(blob) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    body += struct.pack("<II", len(b), 0x004E4942) + b
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def test_a_glb_animation_loads(tmp_path):
    doc, blob = _animated_doc(
        {"sampler": 0, "target": {"node": 0, "path": "translation"}}
    )
    p = tmp_path / "a.glb"
    p.write_bytes(_glb(doc, blob))
    scene = ember.load(p)
    scene.animate(0.25)
    assert scene.nodes[0].translation == pytest.approx((0.25, 0.0, 0.0))


@pytest.mark.parametrize(
    ("channel", "sampler", "needle"),
    [
        (
            {"sampler": 0, "target": {"node": 7, "path": "translation"}},
            None,
            "refers to node 7",
        ),
        (
            {"sampler": 3, "target": {"node": 0, "path": "translation"}},
            None,
            "refers to sampler 3",
        ),
        (
            {"sampler": 0, "target": {"node": 0, "path": "colour"}},
            None,
            "path 'colour'",
        ),
        ({"sampler": 0}, None, "has no target"),
        (
            {"sampler": 0, "target": {"node": 0, "path": "translation"}},
            {"input": 0, "output": 1, "interpolation": "SMOOTH"},
            "interpolation 'SMOOTH'",
        ),
        (
            {"sampler": 0, "target": {"node": 0, "path": "rotation"}},
            None,
            "need 2 values of 4",
        ),
    ],
)
def test_bad_glb_animations_name_the_channel(tmp_path, channel, sampler, needle):
    doc, blob = _animated_doc(channel, sampler)
    p = tmp_path / "bad.glb"
    p.write_bytes(_glb(doc, blob))
    with pytest.raises(InputError, match=needle) as exc:
        ember.load(p)
    assert "bad.glb" in str(exc.value) and "animation 0 ('slide')" in str(exc.value)
