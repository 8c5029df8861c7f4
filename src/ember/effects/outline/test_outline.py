"""Outline on rendered frames: silhouettes and creases where they belong, the
thresholds, against its numpy twin, its place in the frame, its settings."""

from __future__ import annotations

import numpy as np
import pytest

import ember
from ember.effects.outline import Outline, outline_mask, outline_reference
from ember.errors import InputError
from ember.paths.common import look_at
from ember.renderer import CameraSpec
from ember.scene.model import Camera, Mesh, Node, Primitive, Scene
from ember.scene.shapes import box

W, H = 96, 54


def _quad(size: float, z: float) -> Primitive:
    s = size / 2
    return Primitive(
        positions=[[-s, -s, z], [s, -s, z], [s, s, z], [-s, s, z]],
        indices=[0, 1, 2, 0, 2, 3],
    )


def _facing(zfar: float | None = None) -> CameraSpec:
    """On +Z, 4 m from the origin, looking down -Z."""
    cam = Camera(yfov=0.8, znear=0.1, zfar=zfar)
    return CameraSpec(look_at((0, 0, 4), (0, 0, 0)), cam, "c")


def _quad_scene(*sizes_and_z) -> Scene:
    s = Scene(name="quads")
    for k, (size, z) in enumerate(sizes_and_z):
        s.add(Node(name=f"quad{k}", mesh=Mesh([_quad(size, z)])))
    return s


def _box_scene() -> tuple[Scene, CameraSpec]:
    s = Scene(name="box")
    s.add(
        Node(
            name="box",
            mesh=Mesh([box((1.2, 1.2, 1.2))]),
            rotation=(0.2, 0.35, 0.0, 0.915),
        )
    )
    cam = look_at((0.6, 0.9, 3.2), (0, 0, 0))
    return s, CameraSpec(cam, Camera(yfov=0.7, znear=0.1), "c")


def _render(scene, camera, outline: Outline):
    """(outlined frame with depth and normals, the same frame without it)."""
    view = ember.View(aovs=("depth", "normal"), passes=[outline])
    frame = ember.Renderer(W, H, view, strict=True).render(scene, camera)
    plain = ember.Renderer(W, H, ember.View(aovs=())).render(scene, camera)
    return frame, plain


def _drawn(frame, plain) -> np.ndarray:
    """Pixels the pass changed."""
    return np.any(frame.image[..., :3] != plain.image[..., :3], axis=-1)


@pytest.mark.parametrize(
    "thickness, thresholds, zfar",
    [
        (1, {}, None),
        (3, {}, None),
        # With a far plane 4.4 m away the sky is only 10 % farther than the
        # quad: the silhouette is still drawn, as the sky counts as far.
        (2, {"depth_threshold": 100.0, "normal_threshold": 2.0}, 4.4),
    ],
)
def test_a_quads_silhouette_is_outlined_not_its_interior(
    gpu, thickness, thresholds, zfar
):
    o = Outline(thickness=thickness, **thresholds)
    frame, plain = _render(_quad_scene((2.0, 0.0)), _facing(zfar), o)
    quad = np.isfinite(frame.depth)
    ys, xs = np.nonzero(quad)
    assert (ys.min(), ys.max(), xs.min(), xs.max()) == (11, 42, 32, 63)
    t = thickness
    interior = np.zeros_like(quad)
    interior[11 + t : 43 - t, 32 + t : 64 - t] = True
    drawn = _drawn(frame, plain)
    # A ring `thickness` pixels wide on the quad; nothing inside, nothing on the sky.
    np.testing.assert_array_equal(drawn, quad & ~interior)
    assert drawn.sum() == 2 * (32 + 32) * t - 4 * t * t
    assert (frame.image[drawn][:, :3] == 0).all()  # black, fully opaque


def test_depth_jumps_over_the_threshold_are_outlined(gpu):
    # A 1 m quad 1 m in front of a 2 m one: seen from 4 m, the far one is
    # (4 - 3) / 3 = 33 % farther. Same normals, so only depth can draw.
    scene = _quad_scene((2.0, 0.0), (1.0, 1.0))
    near = None
    for threshold, lines in ((0.25, True), (0.4, False)):
        o = Outline(depth_threshold=threshold, normal_threshold=2.0)
        frame, plain = _render(scene, _facing(), o)
        drawn = _drawn(frame, plain)
        near = np.isclose(frame.depth, 3.0, rtol=1e-3)
        far = np.isclose(frame.depth, 4.0, rtol=1e-3)
        assert near.sum() > 200 and far.sum() > 500
        # The far quad's silhouette against the sky is drawn either way.
        sky = ~np.isfinite(frame.depth)
        assert (drawn == (outline_mask(frame.depth, frame.normal, o))).all()
        assert drawn[far].sum() == 2 * (32 + 32) - 4
        assert not drawn[sky].any()
        # The jump is drawn on the near quad's border only, never on the far side.
        ys, xs = np.nonzero(near)
        border = near.copy()
        border[ys.min() + 1 : ys.max(), xs.min() + 1 : xs.max()] = False
        if lines:
            np.testing.assert_array_equal(drawn[near], border[near])
        else:
            assert not drawn[near].any()


def test_creases_are_outlined_by_the_normal_threshold(gpu):
    scene, cam = _box_scene()
    counts = {}
    for threshold in (0.3, 2.0):
        o = Outline(depth_threshold=100.0, normal_threshold=threshold)
        frame, plain = _render(scene, cam, o)
        drawn = _drawn(frame, plain)
        solid = np.isfinite(frame.depth)
        # Inside: pixels of the box with no sky within one pixel.
        inside = solid.copy()
        for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            inside &= np.roll(solid, (dy, dx), axis=(0, 1))
        counts[threshold] = int(drawn[inside].sum())
        assert drawn[solid & ~inside].all()  # the silhouette, whatever the thresholds
    # Measured: 70 crease pixels (three visible faces meeting in a Y).
    assert 55 <= counts[0.3] <= 85
    assert counts[2.0] == 0


@pytest.mark.parametrize("which", ["box", "demo"])
def test_matches_the_numpy_twin(gpu, which):
    if which == "box":
        scene, cam = _box_scene()
    else:
        scene, cam = ember.demo_scene(), None
    o = Outline(
        color=(1.0, 0.2, 0.0),
        opacity=0.75,
        thickness=2,
        depth_threshold=0.05,
        normal_threshold=0.2,
    )
    frame, plain = _render(scene, cam, o)
    drawn = _drawn(frame, plain)
    # The GPU reconstructs depth in f32: its mask must lie between the twin's
    # masks at thresholds 0.01 % either side (measured: identical to the twin's).
    eps = 1e-4
    looser = Outline(
        thickness=2, depth_threshold=0.05 * (1 - eps), normal_threshold=0.2 - eps
    )
    stricter = Outline(
        thickness=2, depth_threshold=0.05 * (1 + eps), normal_threshold=0.2 + eps
    )
    lo = outline_mask(frame.depth, frame.normal, stricter)
    hi = outline_mask(frame.depth, frame.normal, looser)
    assert lo.sum() > 100
    assert not (drawn & ~hi).any() and not (lo & ~drawn).any()
    assert (hi & ~lo).sum() <= 0.02 * lo.sum()
    # Where the threshold is not in doubt, the image matches to the 8-bit step.
    want = outline_reference(plain.image / 255.0, frame.depth, frame.normal, o)
    sure = hi == lo
    diff = np.abs(want[..., :3] * 255.0 - frame.image[..., :3])[sure]
    assert diff.max() <= 0.6
    np.testing.assert_array_equal(frame.image[..., 3], plain.image[..., 3])


def test_runs_after_the_display_transform(gpu):
    view = ember.View(aovs=(), passes=[Outline()])
    frame = ember.Renderer(W, H, view, strict=True).render(
        _quad_scene((2.0, 0.0)), _facing()
    )
    names = [p["name"] for p in frame.passes]
    assert names.index("outline") == names.index("display_transform") + 1


@pytest.mark.parametrize(
    "kwargs",
    [
        {"thickness": 0},
        {"thickness": 5},
        {"thickness": 1.5},
        {"depth_threshold": -0.1},
        {"normal_threshold": 2.5},
        {"opacity": float("nan")},
        {"color": (1.0, 2.0)},
        {"color": (0.0, 0.0, 1.5)},
    ],
)
def test_bad_settings_name_the_field(kwargs):
    with pytest.raises(InputError, match=rf"Outline\.{next(iter(kwargs))}"):
        Outline(**kwargs)
