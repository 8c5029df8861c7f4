"""Tests for the procedural primitives in ember.scene.shapes."""

from __future__ import annotations

import numpy as np
import pytest

from ember.scene import shapes
from ember.scene.model import Material, Primitive, quat_to_matrix

CLOSED = {
    "box": lambda: shapes.box((1.0, 2.0, 3.0)),
    "uv_sphere": lambda: shapes.uv_sphere(1.0, 32, 16),
    "cylinder": lambda: shapes.cylinder(1.0, 2.0, 32),
    "arch": lambda: shapes.arch(4.0, 3.0, 0.4, 0.6, 24),
    "torus": lambda: shapes.torus(1.0, 0.25, 48, 24),
}
ALL = {**CLOSED, "plane": lambda: shapes.plane((2.0, 3.0), (4, 3), (2.0, 3.0))}

VOLUME = {
    "box": 6.0,
    "uv_sphere": 4.0 / 3.0 * np.pi,
    "cylinder": 2.0 * np.pi,
    "arch": (4.0 * 3.0 - 0.5 * np.pi * 1.6**2) * 0.6,
    "torus": 2.0 * np.pi**2 * 0.25**2,
}


def _face_normals(p: Primitive) -> np.ndarray:
    pos = p.positions.astype(np.float64)
    tri = p.indices.reshape(-1, 3)
    return np.cross(pos[tri[:, 1]] - pos[tri[:, 0]], pos[tri[:, 2]] - pos[tri[:, 0]])


def _signed_volume(p: Primitive) -> float:
    pos = p.positions.astype(np.float64)
    tri = p.indices.reshape(-1, 3)
    a, b, c = pos[tri[:, 0]], pos[tri[:, 1]], pos[tri[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _welded_edges(p: Primitive) -> tuple[np.ndarray, set]:
    _, inv = np.unique(np.round(p.positions, 5), axis=0, return_inverse=True)
    t = inv.reshape(-1)[p.indices.reshape(-1, 3)]
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    return e, set(map(tuple, e.tolist()))


@pytest.mark.parametrize("name", sorted(ALL))
def test_arrays_well_formed(name):
    p = ALL[name]()
    n = len(p.positions)
    assert p.positions.dtype == np.float32 and p.positions.shape == (n, 3)
    assert p.indices.dtype == np.uint32 and len(p.indices) % 3 == 0
    assert int(p.indices.max()) < n
    assert p.uvs.shape == (n, 2) and p.tangents.shape == (n, 4)
    assert np.all(np.isfinite(p.positions)) and np.all(np.isfinite(p.uvs))
    np.testing.assert_allclose(np.linalg.norm(p.normals, axis=1), 1.0, atol=1e-5)
    # No zero-area triangles (they break tangent generation).
    assert np.linalg.norm(_face_normals(p), axis=1).min() > 1e-8


@pytest.mark.parametrize("name", sorted(ALL))
def test_winding_matches_normals(name):
    p = ALL[name]()
    fn = _face_normals(p)
    fn /= np.linalg.norm(fn, axis=1, keepdims=True)
    vn = p.normals[p.indices.reshape(-1, 3)].astype(np.float64)
    # Every corner's normal agrees with the counter-clockwise face normal.
    assert np.all(np.einsum("ik,ijk->ij", fn, vn) > 0.1)


@pytest.mark.parametrize("name", sorted(ALL))
def test_uvs_not_mirrored(name):
    # All shapes map textures with the same handedness, so one normal-map
    # convention works everywhere.
    p = ALL[name]()
    used = np.unique(p.indices)
    assert len(np.unique(p.tangents[used, 3])) == 1


@pytest.mark.parametrize("name", sorted(CLOSED))
def test_closed_and_outward(name):
    p = CLOSED[name]()
    edges, edge_set = _welded_edges(p)
    # Watertight and consistently oriented: each directed edge once, and its
    # reverse present.
    assert len(edges) == len(edge_set)
    assert all((b, a) in edge_set for a, b in edge_set)
    # Positive volume close to the analytic one means the faces point out.
    vol = _signed_volume(p)
    assert vol == pytest.approx(VOLUME[name], rel=0.03)


@pytest.mark.parametrize("name", ["box", "uv_sphere", "cylinder"])
def test_normals_point_away_from_centre(name):
    p = CLOSED[name]()
    assert np.all(np.sum(p.normals * p.positions, axis=1) > 0)


def test_box_extent_and_counts():
    p = shapes.box((1.0, 2.0, 3.0))
    lo, hi = p.bounds
    np.testing.assert_allclose(lo, [-0.5, -1.0, -1.5])
    np.testing.assert_allclose(hi, [0.5, 1.0, 1.5])
    assert len(p.positions) == 24 and len(p.indices) == 36


def test_plane_faces_up_with_scaled_uvs():
    p = shapes.plane((4.0, 2.0), subdivisions=(4, 2), uv_scale=(3.0, 5.0))
    assert len(p.positions) == 5 * 3 and len(p.indices) == 4 * 2 * 6
    np.testing.assert_allclose(p.normals, np.tile([0.0, 1.0, 0.0], (15, 1)))
    np.testing.assert_allclose(p.positions[:, 1], 0.0)
    np.testing.assert_allclose(p.uvs.max(axis=0), [3.0, 5.0])
    # U along +X, V along +Z.
    corner = np.argmax(p.positions[:, 0] + p.positions[:, 2])
    np.testing.assert_allclose(p.uvs[corner], [3.0, 5.0])
    assert np.all(_face_normals(p)[:, 1] > 0)


def test_sphere_counts_and_radius():
    p = shapes.uv_sphere(2.0, segments=12, rings=6)
    assert len(p.positions) == 13 * 7
    assert len(p.indices) // 3 == 2 * 12 * (6 - 1)
    np.testing.assert_allclose(np.linalg.norm(p.positions, axis=1), 2.0, rtol=1e-5)


def test_cylinder_without_caps_is_open():
    p = shapes.cylinder(0.5, 1.0, 16, caps=False)
    assert len(p.indices) // 3 == 32
    np.testing.assert_allclose(p.normals[:, 1], 0.0, atol=1e-6)
    lo, hi = p.bounds
    assert lo[1] == pytest.approx(-0.5) and hi[1] == pytest.approx(0.5)


def test_arch_outline_and_opening():
    p = shapes.arch(4.0, 3.0, 0.5, 1.0, 16)
    lo, hi = p.bounds
    np.testing.assert_allclose(lo, [-2.0, 0.0, -0.5], atol=1e-6)
    np.testing.assert_allclose(hi, [2.0, 3.0, 0.5], atol=1e-6)
    # Nothing inside the opening (a half disc of radius 1.5 at the origin).
    r = np.hypot(p.positions[:, 0], p.positions[:, 1])
    assert r.min() == pytest.approx(1.5, abs=1e-5)


@pytest.mark.parametrize(
    "call",
    [
        lambda: shapes.box((1.0, 0.0, 1.0)),
        lambda: shapes.plane((1.0, 1.0), 0),
        lambda: shapes.uv_sphere(1.0, 2, 4),
        lambda: shapes.cylinder(0.0, 1.0),
        lambda: shapes.arch(2.0, 3.0, 1.0, 1.0),
        lambda: shapes.arch(4.0, 1.0, 0.5, 1.0),
        lambda: shapes.torus(0.2, 0.5),
    ],
)
def test_invalid_arguments(call):
    with pytest.raises(ValueError):
        call()


def test_material_is_attached():
    m = Material(name="m")
    for make in (
        lambda: shapes.box(material=m),
        lambda: shapes.plane(material=m),
        lambda: shapes.uv_sphere(material=m),
        lambda: shapes.cylinder(material=m),
        lambda: shapes.arch(material=m),
        lambda: shapes.torus(material=m),
    ):
        assert make().material is m


def test_with_material_shares_geometry():
    base = shapes.uv_sphere(1.0, 16, 8)
    m = Material(name="other")
    copy = shapes.with_material(base, m)
    assert copy.material is m
    for attr in ("positions", "indices", "normals", "tangents", "uvs"):
        assert np.shares_memory(getattr(copy, attr), getattr(base, attr))


def test_transformed_moves_and_keeps_orientation():
    base = shapes.box((1.0, 1.0, 1.0))
    q = shapes.look_at_rotation((0, 0, 0), (1, 0, 0))
    moved = shapes.transformed(base, (0.0, 2.0, 0.0), q, (2.0, 1.0, 1.0))
    assert moved.material is base.material
    assert moved.bounds[0][1] == pytest.approx(1.5)
    assert _signed_volume(moved) == pytest.approx(2.0)
    # A mirroring scale flips the winding back so faces still point out.
    mirrored = shapes.transformed(base, scale=(-1.0, 1.0, 1.0))
    assert _signed_volume(mirrored) == pytest.approx(1.0)
    fn = _face_normals(mirrored)
    vn = mirrored.normals[mirrored.indices.reshape(-1, 3)[:, 0]]
    assert np.all(np.sum(fn * vn, axis=1) > 0)


@pytest.mark.parametrize(
    ("eye", "target"),
    [
        ((0.0, 0.0, 5.0), (0.0, 0.0, 0.0)),
        ((3.0, 2.0, 1.0), (-1.0, 0.5, -4.0)),
        ((0.0, 10.0, 0.0), (0.0, 0.0, 0.0)),
        ((0.0, -3.0, 0.0), (0.0, 0.0, 0.0)),
        ((1.0, 1.0, 1.0), (1.0, 1.0, 2.0)),
    ],
)
def test_look_at_rotation(eye, target):
    q = shapes.look_at_rotation(eye, target)
    assert len(q) == 4 and q[3] >= 0
    assert np.linalg.norm(q) == pytest.approx(1.0)
    r = quat_to_matrix(q)
    forward = -r[:, 2]
    d = np.subtract(target, eye, dtype=np.float64)
    np.testing.assert_allclose(forward, d / np.linalg.norm(d), atol=1e-9)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-9)
    assert np.linalg.det(r) == pytest.approx(1.0)
    # The node's up stays on the upper side unless looking straight up/down.
    if abs(forward[1]) < 0.99:
        assert r[1, 1] > 0
        assert abs(r[1, 0]) < 1e-9  # no roll: the right axis stays horizontal


def test_look_at_identity_for_default_view():
    q = shapes.look_at_rotation((0, 0, 0), (0, 0, -1))
    np.testing.assert_allclose(q, (0.0, 0.0, 0.0, 1.0), atol=1e-12)


def test_look_at_rejects_coincident_points():
    with pytest.raises(ValueError):
        shapes.look_at_rotation((1, 2, 3), (1, 2, 3))
