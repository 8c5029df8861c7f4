"""Procedural primitives: box, plane, UV sphere, cylinder, arch and torus.

Every function returns a :class:`~ember.scene.model.Primitive` with positions,
outward normals, UVs and counter-clockwise triangles seen from outside (the glTF
front face). Tangents are left for :class:`~ember.scene.model.Primitive` to
derive from the UVs, so normal maps work on every shape.

Conventions are glTF's: +Y up, metres, UV origin at the top-left of the image
(``v`` grows downwards). Shapes are centred on the origin unless a docstring says
otherwise.

:func:`look_at_rotation` orients camera and light nodes, :func:`transformed`
bakes a transform into a primitive (to build one mesh out of several parts) and
:func:`with_material` makes a primitive that shares another's geometry arrays.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ember.scene.model import Material, Primitive, trs_matrix

from ..errors import InputError

__all__ = [
    "arch",
    "box",
    "cylinder",
    "look_at_rotation",
    "plane",
    "torus",
    "transformed",
    "uv_sphere",
    "with_material",
]


def _grid_indices(rows: int, cols: int, base: int = 0) -> np.ndarray:
    """Triangles of a ``(rows + 1) x (cols + 1)`` vertex grid, row-major.

    The grid is assumed to run with columns to the right and rows downwards as
    seen from the front, so ``(a, below, right)`` is counter-clockwise from the
    front.
    """
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    a = r * (cols + 1) + c
    right = a + 1
    below = a + cols + 1
    below_right = below + 1
    tri = np.stack([a, below, right, right, below, below_right], axis=-1).reshape(-1, 3)
    return (tri + base).astype(np.uint32).reshape(-1)


def _quad_grid(
    top_left: np.ndarray,
    right: np.ndarray,
    down: np.ndarray,
    nu: int,
    nv: int,
    uv_scale: tuple[float, float],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A flat subdivided rectangle facing ``cross(right, -down)``.

    ``right`` and ``down`` are the full edge vectors as seen from the front, so
    the image appears unmirrored from the side the normal points to.
    """
    u = np.linspace(0.0, 1.0, nu + 1)
    v = np.linspace(0.0, 1.0, nv + 1)
    vv, uu = np.meshgrid(v, u, indexing="ij")
    pos = top_left + uu[..., None] * right + vv[..., None] * down
    normal = np.cross(right, -down)
    normal = normal / np.linalg.norm(normal)
    n = (nu + 1) * (nv + 1)
    uvs = np.stack([uu * uv_scale[0], vv * uv_scale[1]], axis=-1).reshape(n, 2)
    return (
        pos.reshape(n, 3),
        np.broadcast_to(normal, (n, 3)).copy(),
        uvs,
        _grid_indices(nv, nu),
    )


def _concat(
    parts: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    material: Material | None,
) -> Primitive:
    """Join ``(positions, normals, uvs, indices)`` parts into one primitive."""
    pos, nrm, uvs, idx = [], [], [], []
    base = 0
    for p, n, t, i in parts:
        pos.append(p)
        nrm.append(n)
        uvs.append(t)
        idx.append(np.asarray(i, np.int64) + base)
        base += len(p)
    return Primitive(
        positions=np.concatenate(pos).astype(np.float32),
        indices=np.concatenate(idx).astype(np.uint32),
        normals=np.concatenate(nrm).astype(np.float32),
        uvs=np.concatenate(uvs).astype(np.float32),
        material=material,
    )


def _uv_pair(uv_scale: float | Sequence[float]) -> tuple[float, float]:
    if np.ndim(uv_scale) == 0:
        s = float(uv_scale)  # type: ignore[arg-type]
        return s, s
    su, sv = (float(x) for x in uv_scale)  # type: ignore[union-attr]
    return su, sv


def box(
    size: Sequence[float] = (1.0, 1.0, 1.0), *, material: Material | None = None
) -> Primitive:
    """An axis-aligned box centred on the origin.

    Parameters
    ----------
    size
        Edge lengths along X, Y and Z in metres.
    material
        The primitive's material; the model's default when None.

    Returns
    -------
    Primitive
        24 vertices (4 per face, flat normals) and 12 triangles. Each face has
        UVs spanning ``[0, 1]``, upright and unmirrored seen from outside (the
        top and bottom faces have -Z and +Z as their "up").
    """
    hx, hy, hz = (0.5 * float(s) for s in size)
    if min(hx, hy, hz) <= 0:
        raise InputError(f"box size must be positive, got {tuple(size)}")
    X, Y, Z = np.eye(3)
    ext = np.array([hx, hy, hz])
    # (normal, right, up) for each face as seen from outside.
    faces = [
        (X, -Z, Y),
        (-X, Z, Y),
        (Y, X, -Z),
        (-Y, X, Z),
        (Z, X, Y),
        (-Z, -X, Y),
    ]
    parts = []
    for n, r, up in faces:
        centre = n * ext
        r_len = float(np.abs(r) @ ext)
        up_len = float(np.abs(up) @ ext)
        top_left = centre - r * r_len + up * up_len
        parts.append(
            _quad_grid(top_left, 2 * r_len * r, -2 * up_len * up, 1, 1, (1.0, 1.0))
        )
    return _concat(parts, material)


def plane(
    size: Sequence[float] = (1.0, 1.0),
    subdivisions: int | Sequence[int] = 1,
    uv_scale: float | Sequence[float] = 1.0,
    *,
    material: Material | None = None,
) -> Primitive:
    """A flat rectangle in the XZ plane facing +Y, centred on the origin.

    Parameters
    ----------
    size
        Width along X and depth along Z in metres.
    subdivisions
        Quads along X and Z (one number for both, or a pair).
    uv_scale
        UV extent over the whole plane (one number or ``(u, v)``); with a
        repeating sampler this is the number of times a texture tiles.
    material
        The primitive's material; the model's default when None.

    Returns
    -------
    Primitive
        U runs along +X and V along +Z, so seen from above with -Z up the image
        is upright and unmirrored.
    """
    w, d = (float(s) for s in size)
    if w <= 0 or d <= 0:
        raise InputError(f"plane size must be positive, got {tuple(size)}")
    if np.ndim(subdivisions) == 0:
        nu = nv = int(subdivisions)  # type: ignore[arg-type]
    else:
        nu, nv = (int(s) for s in subdivisions)  # type: ignore[union-attr]
    if nu < 1 or nv < 1:
        raise InputError(f"plane subdivisions must be >= 1, got {subdivisions}")
    top_left = np.array([-0.5 * w, 0.0, -0.5 * d])
    part = _quad_grid(
        top_left,
        np.array([w, 0.0, 0.0]),
        np.array([0.0, 0.0, d]),
        nu,
        nv,
        _uv_pair(uv_scale),
    )
    return _concat([part], material)


def uv_sphere(
    radius: float = 0.5,
    segments: int = 32,
    rings: int = 16,
    *,
    material: Material | None = None,
) -> Primitive:
    """A latitude-longitude sphere centred on the origin.

    Parameters
    ----------
    radius
        Radius in metres.
    segments
        Divisions around the Y axis (>= 3).
    rings
        Divisions from pole to pole (>= 2).
    material
        The primitive's material; the model's default when None.

    Returns
    -------
    Primitive
        ``(rings + 1) * (segments + 1)`` vertices (the U seam is duplicated so
        UVs wrap cleanly) and ``2 * segments * (rings - 1)`` triangles; the
        degenerate triangles at the poles are left out. U runs eastwards
        (counter-clockwise seen from +Y) starting at +Z, V from the north pole
        (0) to the south pole (1).
    """
    if radius <= 0 or segments < 3 or rings < 2:
        raise InputError(
            f"uv_sphere needs radius > 0, segments >= 3, rings >= 2; got "
            f"{radius}, {segments}, {rings}"
        )
    phi = np.linspace(0.0, np.pi, rings + 1)
    theta = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    ph, th = np.meshgrid(phi, theta, indexing="ij")
    n = np.stack([np.sin(ph) * np.sin(th), np.cos(ph), np.sin(ph) * np.cos(th)], -1)
    # Snap the seam and poles exactly so that welded copies coincide.
    n[:, -1] = n[:, 0]
    n[0] = (0.0, 1.0, 0.0)
    n[-1] = (0.0, -1.0, 0.0)
    n = n.reshape(-1, 3)
    uvs = np.stack([th / (2 * np.pi), ph / np.pi], -1).reshape(-1, 2)
    tri = _grid_indices(rings, segments).reshape(rings, segments, 2, 3)
    # The first triangle of each top-row quad and the second of each bottom-row
    # quad have two corners on a pole; dropping them keeps the mesh free of zero-area
    # faces, which would otherwise confuse tangent generation.
    keep = np.ones((rings, segments, 2), bool)
    keep[0, :, 0] = False
    keep[-1, :, 1] = False
    idx = tri[keep].reshape(-1)
    return _concat([(n * radius, n, uvs, idx)], material)


def cylinder(
    radius: float = 0.5,
    height: float = 1.0,
    segments: int = 32,
    caps: bool = True,
    *,
    material: Material | None = None,
) -> Primitive:
    """An upright cylinder along Y, centred on the origin.

    Parameters
    ----------
    radius
        Radius in metres.
    height
        Extent along Y in metres (from ``-height / 2`` to ``height / 2``).
    segments
        Divisions around the axis (>= 3).
    caps
        Close the ends with flat discs; without them the tube is open and
        single-sided, so use a double-sided material.
    material
        The primitive's material; the model's default when None.

    Returns
    -------
    Primitive
        The side has smooth normals and UVs with U around (as in
        :func:`uv_sphere`) and V from top (0) to bottom (1); the caps have flat
        normals and planar UVs in ``[0, 1]``.
    """
    if radius <= 0 or height <= 0 or segments < 3:
        raise InputError(
            f"cylinder needs radius > 0, height > 0, segments >= 3; got "
            f"{radius}, {height}, {segments}"
        )
    h = 0.5 * height
    theta = np.linspace(0.0, 2.0 * np.pi, segments + 1)
    ring = np.stack([np.sin(theta), np.zeros_like(theta), np.cos(theta)], -1)
    ring[-1] = ring[0]
    side_pos = np.concatenate([ring * radius + (0, h, 0), ring * radius - (0, h, 0)])
    side_uv = np.concatenate(
        [
            np.stack([theta / (2 * np.pi), np.zeros_like(theta)], -1),
            np.stack([theta / (2 * np.pi), np.ones_like(theta)], -1),
        ]
    )
    parts = [
        (side_pos, np.concatenate([ring, ring]), side_uv, _grid_indices(1, segments))
    ]
    if caps:
        rim = ring[:-1]
        k = np.arange(segments)
        for sign in (1.0, -1.0):
            pos = np.concatenate(
                [[(0.0, sign * h, 0.0)], rim * radius + (0, sign * h, 0)]
            )
            nrm = np.broadcast_to((0.0, sign, 0.0), pos.shape).copy()
            # Top cap seen from above has -Z up, bottom cap seen from below +Z up.
            uv = np.stack(
                [0.5 + 0.5 * pos[:, 0] / radius, 0.5 + sign * 0.5 * pos[:, 2] / radius],
                -1,
            )
            a, b = 1 + k, 1 + (k + 1) % segments
            # Rim order runs counter-clockwise seen from +Y, so the top cap
            # uses it as is and the bottom cap reversed.
            tri = np.stack(
                [np.zeros_like(k), a, b] if sign > 0 else [np.zeros_like(k), b, a], -1
            )
            parts.append((pos, nrm, uv, tri.reshape(-1)))
    return _concat(parts, material)


def arch(
    width: float = 4.0,
    height: float = 3.0,
    thickness: float = 0.4,
    depth: float = 0.6,
    segments: int = 24,
    *,
    material: Material | None = None,
) -> Primitive:
    """A solid block with a semicircular opening, like one bay of an arcade.

    The block spans ``x`` in ``[-width / 2, width / 2]``, ``y`` in
    ``[0, height]`` and ``z`` in ``[-depth / 2, depth / 2]``. The opening is a
    half disc of radius ``width / 2 - thickness`` centred at the origin, so the
    arch stands on two piers ``thickness`` wide whose feet are at ``y = 0``:
    placing arches of the same width side by side on columns spaced ``width``
    apart makes an arcade.

    Parameters
    ----------
    width
        Outer width along X in metres.
    height
        Outer height along Y in metres; must exceed the opening's radius.
    thickness
        Width of each pier at the springing line in metres (> 0).
    depth
        Extent along Z in metres.
    segments
        Divisions of the semicircle (>= 2).
    material
        The primitive's material; the model's default when None.

    Returns
    -------
    Primitive
        A closed solid: front (+Z) and back faces, the curved underside
        (intrados, smooth normals facing into the opening), the flat outer
        sides and top, and the two pier feet. UVs are in metres so that a
        tiling texture has the same scale on every face.
    """
    r = 0.5 * width - thickness
    if not (width > 0 and thickness > 0 and r > 0 and height > r and depth > 0):
        raise InputError(
            "arch needs width > 2 * thickness > 0, height > width / 2 - thickness "
            f"and depth > 0; got {width}, {height}, {thickness}, {depth}"
        )
    if segments < 2:
        raise InputError(f"arch segments must be >= 2, got {segments}")
    hw, hd = 0.5 * width, 0.5 * depth
    # Angles from the left springing point (pi) to the right (0). The outer
    # boundary is the inner semicircle projected radially onto the block's
    # outline; the two top corners are added as angles of their own so the
    # outline keeps its corners.
    corner = np.arctan2(height, hw)
    ang = np.concatenate(
        [np.linspace(np.pi, 0.0, segments + 1), [np.pi - corner, corner]]
    )
    ang = np.unique(np.round(ang, 12))[::-1]
    c, s = np.cos(ang), np.sin(ang)
    inner = np.stack([r * c, r * s], -1)
    with np.errstate(divide="ignore"):
        t_side = np.where(np.abs(c) > 1e-12, hw / np.abs(c), np.inf)
        t_top = np.where(s > 1e-12, height / np.where(s > 1e-12, s, 1.0), np.inf)
    outer = np.stack([c, s], -1) * np.minimum(t_side, t_top)[:, None]
    outer[0] = (-hw, 0.0)
    outer[-1] = (hw, 0.0)
    m = len(ang)
    k = np.arange(m - 1)
    parts = []

    def xyz(p2: np.ndarray, z: float) -> np.ndarray:
        return np.column_stack([p2, np.full(len(p2), z)])

    # Front and back faces: a strip of quads between the inner and outer curves.
    for z, sign in ((hd, 1.0), (-hd, -1.0)):
        pos = np.concatenate([xyz(inner, z), xyz(outer, z)])
        nrm = np.broadcast_to((0.0, 0.0, sign), pos.shape).copy()
        # Seen from the back, +X points left, so mirror U to keep text readable.
        uv = np.column_stack([sign * pos[:, 0] + hw, height - pos[:, 1]])
        i0, i1, o0, o1 = k, k + 1, m + k, m + k + 1
        if sign > 0:
            tri = np.stack([i0, i1, o1, i0, o1, o0], -1)
        else:
            tri = np.stack([i0, o1, i1, i0, o0, o1], -1)
        parts.append((pos, nrm, uv, tri.reshape(-1)))

    # Outer sides and top: one flat quad per outline edge. The outline runs
    # clockwise seen from +Z, so (-dy, dx) points out of the solid.
    e = outer[1:] - outer[:-1]
    length = np.linalg.norm(e, axis=1)
    ok = length > 1e-9
    if np.any(ok):
        a2, b2, e, length = outer[:-1][ok], outer[1:][ok], e[ok], length[ok]
        n2 = np.column_stack([-e[:, 1], e[:, 0]]) / length[:, None]
        q = len(a2)
        pos = np.concatenate([xyz(a2, hd), xyz(b2, hd), xyz(b2, -hd), xyz(a2, -hd)])
        nrm = np.tile(np.column_stack([n2, np.zeros(q)]), (4, 1))
        arc = np.concatenate([[0.0], np.cumsum(length)])
        # V grows towards the front, which is "down" seen from outside.
        uv = np.concatenate(
            [
                np.column_stack([arc[:-1], np.full(q, depth)]),
                np.column_stack([arc[1:], np.full(q, depth)]),
                np.column_stack([arc[1:], np.zeros(q)]),
                np.column_stack([arc[:-1], np.zeros(q)]),
            ]
        )
        j = np.arange(q)
        fa, fb, bb, ba = j, q + j, 2 * q + j, 3 * q + j
        tri = np.stack([fa, fb, bb, fa, bb, ba], -1)
        parts.append((pos, nrm, uv, tri.reshape(-1)))

    # Intrados: smooth normals towards the centre of the opening.
    pos = np.concatenate([xyz(inner, hd), xyz(inner, -hd)])
    n_in = -np.column_stack([c, s, np.zeros(m)])
    arc = r * (np.pi - ang)
    uv = np.concatenate(
        [np.column_stack([arc, np.zeros(m)]), np.column_stack([arc, np.full(m, depth)])]
    )
    f0, f1, b0, b1 = k, k + 1, m + k, m + k + 1
    tri = np.stack([f0, b0, b1, f0, b1, f1], -1)
    parts.append((pos, np.concatenate([n_in, n_in]), uv, tri.reshape(-1)))

    # Pier feet, facing -Y; seen from below +Z is "up", as on a box.
    for x0, x1 in ((-hw, -r), (r, hw)):
        parts.append(
            _quad_grid(
                np.array([x0, 0.0, hd]),
                np.array([x1 - x0, 0.0, 0.0]),
                np.array([0.0, 0.0, -depth]),
                1,
                1,
                (x1 - x0, depth),
            )
        )
    return _concat(parts, material)


def torus(
    major_radius: float = 0.5,
    minor_radius: float = 0.2,
    major_segments: int = 32,
    minor_segments: int = 16,
    *,
    material: Material | None = None,
) -> Primitive:
    """A ring torus around the Y axis, centred on the origin.

    Parameters
    ----------
    major_radius
        Distance from the centre to the middle of the tube in metres.
    minor_radius
        Radius of the tube in metres, smaller than ``major_radius``.
    major_segments, minor_segments
        Divisions around the Y axis and around the tube (each >= 3).
    material
        The primitive's material; the model's default when None.

    Returns
    -------
    Primitive
        U runs around the Y axis and V around the tube; both seams are
        duplicated.
    """
    R, r = float(major_radius), float(minor_radius)
    if not 0 < r < R or major_segments < 3 or minor_segments < 3:
        raise InputError(
            "torus needs 0 < minor_radius < major_radius and segments >= 3; got "
            f"{R}, {r}, {major_segments}, {minor_segments}"
        )
    # Rows run around the tube starting at the top (so V grows "downwards" over
    # the outer side), columns around Y.
    v = np.linspace(0.0, 2.0 * np.pi, minor_segments + 1)
    u = np.linspace(0.0, 2.0 * np.pi, major_segments + 1)
    vv, uu = np.meshgrid(v, u, indexing="ij")
    # Tube angle measured from +Y towards the outside.
    cv, sv = np.cos(vv), np.sin(vv)
    su, cu = np.sin(uu), np.cos(uu)
    nrm = np.stack([sv * su, cv, sv * cu], -1)
    nrm[-1] = nrm[0]
    nrm[:, -1] = nrm[:, 0]
    centre = np.stack([R * su, np.zeros_like(su), R * cu], -1)
    centre[:, -1] = centre[:, 0]
    pos = centre + r * nrm
    uvs = np.stack([uu / (2 * np.pi), vv / (2 * np.pi)], -1)
    return _concat(
        [
            (
                pos.reshape(-1, 3),
                nrm.reshape(-1, 3),
                uvs.reshape(-1, 2),
                _grid_indices(minor_segments, major_segments),
            )
        ],
        material,
    )


def with_material(primitive: Primitive, material: Material | None) -> Primitive:
    """A primitive sharing ``primitive``'s geometry arrays with another material.

    The arrays are not copied (and tangents are not recomputed), so many
    differently coloured copies of one shape cost no extra memory here.

    Parameters
    ----------
    primitive
        The source geometry.
    material
        The new material.

    Returns
    -------
    Primitive
        A new primitive whose arrays share memory with the source's.
    """
    return Primitive(
        positions=primitive.positions,
        indices=primitive.indices,
        normals=primitive.normals,
        tangents=primitive.tangents,
        uvs=primitive.uvs,
        uvs1=primitive.uvs1,
        material=material,
    )


def transformed(
    primitive: Primitive,
    translation: Sequence[float] = (0.0, 0.0, 0.0),
    rotation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    scale: Sequence[float] = (1.0, 1.0, 1.0),
    *,
    material: Material | None = None,
) -> Primitive:
    """A copy of ``primitive`` with a TRS transform baked into its vertices.

    Used to assemble several shapes into one mesh (a column out of a plinth,
    a shaft and a capital). Normals use the inverse transpose, so non-uniform
    scales keep them perpendicular to the surface; a mirroring scale reverses
    the winding so that front faces stay front faces.

    Parameters
    ----------
    primitive
        The source primitive.
    translation, rotation, scale
        The transform, as on a :class:`~ember.scene.model.Node` (quaternion
        ``(x, y, z, w)``).
    material
        The copy's material; the source's when None.

    Returns
    -------
    Primitive
        The transformed copy. Tangents are recomputed from the UVs.
    """
    m = trs_matrix(translation, rotation, scale)
    lin = m[:3, :3]
    pos = primitive.positions.astype(np.float64) @ lin.T + m[:3, 3]
    n = primitive.normals.astype(np.float64) @ np.linalg.inv(lin)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-20)
    idx = primitive.indices
    if np.linalg.det(lin) < 0:
        idx = idx.reshape(-1, 3)[:, ::-1].reshape(-1)
    return Primitive(
        positions=pos.astype(np.float32),
        indices=idx.copy(),
        normals=n.astype(np.float32),
        uvs=primitive.uvs.copy(),
        uvs1=None if primitive.uvs1 is None else primitive.uvs1.copy(),
        material=material if material is not None else primitive.material,
    )


def _matrix_to_quat(m: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion ``(x, y, z, w)`` of a 3x3 rotation matrix (Shepperd)."""
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = (
            (m[2, 1] - m[1, 2]) / s,
            (m[0, 2] - m[2, 0]) / s,
            (m[1, 0] - m[0, 1]) / s,
            0.25 * s,
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (
            0.25 * s,
            (m[0, 1] + m[1, 0]) / s,
            (m[0, 2] + m[2, 0]) / s,
            (m[2, 1] - m[1, 2]) / s,
        )
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = (
            (m[0, 1] + m[1, 0]) / s,
            0.25 * s,
            (m[1, 2] + m[2, 1]) / s,
            (m[0, 2] - m[2, 0]) / s,
        )
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = (
            (m[0, 2] + m[2, 0]) / s,
            (m[1, 2] + m[2, 1]) / s,
            0.25 * s,
            (m[1, 0] - m[0, 1]) / s,
        )
    qa = np.asarray(q, np.float64)
    qa /= np.linalg.norm(qa)
    # A canonical sign (w >= 0) keeps results reproducible.
    if qa[3] < 0:
        qa = -qa
    return tuple(float(x) for x in qa)  # type: ignore[return-value]


def look_at_rotation(
    eye: Sequence[float],
    target: Sequence[float],
    up: Sequence[float] = (0.0, 1.0, 0.0),
) -> tuple[float, float, float, float]:
    """The node rotation that points -Z from ``eye`` towards ``target``.

    Cameras look and lights shine down their node's -Z, so this orients both.
    The node's +Y is as close to ``up`` as the view direction allows.

    Parameters
    ----------
    eye
        Position of the node.
    target
        Point to look at; must differ from ``eye``.
    up
        World up hint. When the view direction is (anti)parallel to it, -Z or
        +Z is used instead so straight-down views still work.

    Returns
    -------
    tuple of float
        Unit quaternion ``(x, y, z, w)`` with ``w >= 0``.
    """
    f = np.asarray(target, np.float64) - np.asarray(eye, np.float64)
    dist = np.linalg.norm(f)
    if dist < 1e-12:
        raise InputError("look_at_rotation: eye and target coincide")
    z = -f / dist
    u = np.asarray(up, np.float64)
    x = np.cross(u, z)
    if np.linalg.norm(x) < 1e-9 * max(np.linalg.norm(u), 1e-300):
        # Looking along the up hint: pick a hint perpendicular to it.
        alt = (
            np.array([0.0, 0.0, -1.0]) if abs(z[1]) > 0.5 else np.array([0.0, 1.0, 0.0])
        )
        x = np.cross(alt, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return _matrix_to_quat(np.column_stack([x, y, z]))
