"""A ray-traced ground truth for ambient occlusion.

AO here means what every method of :mod:`ember.ao` approximates: the
cosine-weighted fraction of the hemisphere around the shading normal that is
unoccluded within the world-space distance ``radius`` (a hard cutoff), 1 open.

:func:`reference_ao` finds each pixel's surface with a primary ray through its
centre against the scene's real triangles (Embree through ``embreex``, the
``reference`` extra, as :mod:`ember.reference.shadows` does), orients the
hemisphere by the renderer's own normals (the ``normal`` output) so that both
sides integrate the same hemisphere, and casts ``rays`` cosine-distributed
rays a pixel (stratified, rotated per pixel) no farther than ``radius``. A ray
that leaves below the geometric surface (a shading normal tilted past it) is
occluded. Cut-out (MASK) surfaces occlude where their alpha passes; blended
ones, which are not in the depth buffer, neither occlude nor receive.

The same rays are also cast against the depth buffer as a height field: a
mesh through every pixel's surface point, neighbours joined, so that
everything behind a visible surface is solid (the assumption screen-space
methods make; XeGTAO's "matched" reference). The difference between the two
is what screen space cannot see (off-screen and hidden occluders, thin
objects); a method's error against the height field is the rest.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .shadows import _camera_rays, _embree, _Geometry

log = logging.getLogger("ember")

__all__ = ["AoReference", "cosine_directions", "reference_ao"]

#: Pixels whose ray-cast view depth differs from the renderer's by more than
#: this fraction are left out (silhouette pixels the rasterizer and the ray
#: through the pixel centre resolve differently).
DEPTH_TOLERANCE = 0.01

#: The most rays a pixel: 4096 put the reference's own noise near 0.005 at
#: AO 0.5; more only makes a run take hours.
MAX_RAYS = 4096

#: Rays cast per Embree call (bounds the memory of one batch).
_BATCH = 1 << 20


@dataclass
class AoReference:
    """A frame's reference AO.

    Attributes
    ----------
    ao
        ``(H, W)`` float64 AO against the scene's triangles; NaN where not
        defined (sky, blended surfaces, silhouettes the renderer disagrees on).
    screen
        ``(H, W)`` the same rays against the depth buffer as a height field.
    valid
        ``(H, W)`` bool, where both are defined.
    rays, radius
        Rays a pixel and the cutoff distance.
    """

    ao: np.ndarray
    screen: np.ndarray
    valid: np.ndarray
    rays: int
    radius: float


def cosine_directions(normals: np.ndarray, rays: int, rng) -> np.ndarray:
    """``(N, rays, 3)`` cosine-distributed unit directions about each of
    ``normals`` ``(N, 3)``: jittered strata of the unit square mapped to the
    disc (Malley's method) and lifted, rotated by a random angle a pixel."""
    n = len(normals)
    k = int(np.ceil(np.sqrt(rays)))
    gy, gx = np.divmod(np.arange(rays), k)
    kk = -(-rays // k)
    u1 = (gx[None, :] + rng.random((n, rays))) / k
    u2 = (gy[None, :] + rng.random((n, rays))) / kk
    phi = 2.0 * np.pi * u2 + 2.0 * np.pi * rng.random((n, 1))
    r = np.sqrt(u1)
    local = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1.0 - u1)], -1)
    up = np.where(np.abs(normals[:, 2:3]) > 0.9, [[1.0, 0, 0]], [[0, 0, 1.0]])
    tx = np.cross(up, normals)
    tx /= np.linalg.norm(tx, axis=1, keepdims=True)
    ty = np.cross(normals, tx)
    return (
        local[..., :1] * tx[:, None]
        + local[..., 1:2] * ty[:, None]
        + local[..., 2:3] * normals[:, None]
    )


#: A depth-buffer triangle seen this close to edge-on (the cosine between its
#: normal and the view ray) spans a silhouette, not a surface, and is left out.
EDGE_ON = 0.03


def _height_field(points: np.ndarray, ok: np.ndarray, eye: np.ndarray):
    """An Embree scene of the depth buffer: two triangles between every 2x2
    block of defined pixels, except those seen edge-on, which join a
    silhouette to what lies behind it rather than sample a surface; so the
    scene holds the visible surfaces and nothing behind them."""
    rtcs, TriangleMesh = _embree()
    h, w = ok.shape
    idx = np.arange(h * w).reshape(h, w)
    a, b = idx[:-1, :-1], idx[:-1, 1:]
    c, d = idx[1:, :-1], idx[1:, 1:]
    okq = ok[:-1, :-1] & ok[:-1, 1:] & ok[1:, :-1] & ok[1:, 1:]
    tris = np.concatenate([np.stack([a, c, b], -1)[okq], np.stack([b, c, d], -1)[okq]])
    scene = rtcs.EmbreeScene()
    verts = np.where(ok.reshape(-1, 1), points.reshape(-1, 3), 0.0)
    if len(tris):
        v0, v1, v2 = verts[tris[:, 0]], verts[tris[:, 1]], verts[tris[:, 2]]
        nrm = np.cross(v1 - v0, v2 - v0)
        ray = (v0 + v1 + v2) / 3.0 - eye
        cos = np.abs(np.sum(nrm * ray, 1)) / np.maximum(
            np.linalg.norm(nrm, axis=1) * np.linalg.norm(ray, axis=1), 1e-30
        )
        tris = tris[cos > EDGE_ON]
    if len(tris):
        TriangleMesh(scene, verts.astype(np.float32), tris.astype(np.int32))
    return scene, len(tris)


def _occluded(scene, origins, dirs, tfar) -> np.ndarray:
    r = scene.run(
        origins.astype(np.float32),
        dirs.astype(np.float32),
        dists=np.full(len(origins), tfar, np.float32),
        output=1,
    )
    return r["geomID"] >= 0


def reference_ao(
    scene,
    spec,
    width: int,
    height: int,
    *,
    radius: float,
    normals: np.ndarray,
    depth: np.ndarray | None = None,
    rays: int = 256,
    seed: int = 0,
    progress: bool = True,
) -> AoReference:
    """The reference AO of ``scene`` from camera ``spec`` at ``width`` x
    ``height``.

    Parameters
    ----------
    normals
        The renderer's ``(H, W, 3)`` world-space normals (``Frame.normal``):
        the hemisphere of each pixel; zero where nothing was drawn.
    depth
        The renderer's linear view depth (``Frame.depth``), to leave out
        pixels whose surface the ray through the centre does not find.
    rays
        Cosine-distributed rays a pixel, 1 to :data:`MAX_RAYS`.
    """
    if not (np.isfinite(radius) and radius > 0):
        raise InputError(f"AO reference: radius must be > 0, got {radius}")
    if isinstance(rays, bool) or not isinstance(rays, int) or not 1 <= rays <= MAX_RAYS:
        raise InputError(f"AO reference: rays must be 1-{MAX_RAYS}, got {rays!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"AO reference: seed must be an integer >= 0, got {seed!r}")
    nrm = np.asarray(normals, np.float64).reshape(height, width, 3)
    geo = _Geometry(scene)
    origins, dirs = _camera_rays(spec, width, height)
    t, ng = geo.first_hit(("opaque", "mask", "blend"), origins, dirs)
    t_solid, _ = geo.first_hit(("opaque", "mask"), origins, dirs)
    # pixels whose first surface is opaque or cut-out (blended ones are not
    # in the depth buffer)
    hit = np.isfinite(t_solid) & (t_solid <= t * (1 + 1e-6))
    n = nrm.reshape(-1, 3)
    nlen = np.linalg.norm(n, axis=1)
    ok = hit & (nlen > 0.5)
    if depth is not None:
        z = np.asarray(depth, np.float64).reshape(-1)
        both = np.isfinite(z) & np.isfinite(t_solid)
        gap = np.abs(np.where(both, z, 0.0) - np.where(both, t_solid, 0.0))
        ok &= both & (gap <= DEPTH_TOLERANCE * np.where(both, t_solid, 0.0))
    p = origins + np.where(np.isfinite(t_solid), t_solid, 0.0)[:, None] * dirs
    n = n / np.maximum(nlen, 1e-12)[:, None]
    ng = ng / np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-12)
    # the geometric normal on the camera's side
    ng = np.where((np.sum(ng * dirs, axis=1) > 0)[:, None], -ng, ng)
    scale = max(float(np.abs(p[ok]).max()) if ok.any() else 1.0, 1.0)
    eps = 1e-4 * scale + 1e-4 * radius
    hf, _count = _height_field(
        p.reshape(height, width, 3), ok.reshape(height, width), origins[0]
    )
    ao = np.full(width * height, np.nan)
    screen = np.full(width * height, np.nan)
    todo = np.flatnonzero(ok)
    rng = np.random.default_rng(seed)
    per = max(1, _BATCH // rays)
    chunks = range(0, len(todo), per)
    if progress and len(todo) * rays >= 4_000_000:
        from tqdm import tqdm

        chunks = tqdm(chunks, desc="AO reference rays", unit=" batches", leave=False)
    for s in chunks:
        px = todo[s : s + per]
        d = cosine_directions(n[px], rays, rng)
        below = np.einsum("nrk,nk->nr", d, ng[px]) <= 0.0
        o = np.broadcast_to((p[px] + eps * ng[px])[:, None], d.shape)
        flat_o, flat_d = o.reshape(-1, 3), d.reshape(-1, 3)
        far = np.full(len(flat_o), radius)
        t_hit, _ = geo.first_hit(("opaque", "mask"), flat_o, flat_d, tfar=far)
        blocked = below | np.isfinite(t_hit).reshape(below.shape)
        ao[px] = 1.0 - blocked.mean(axis=1)
        hf_blocked = below | _occluded(hf, flat_o, flat_d, radius).reshape(below.shape)
        screen[px] = 1.0 - hf_blocked.mean(axis=1)
    valid = ok.reshape(height, width)
    return AoReference(
        ao=ao.reshape(height, width),
        screen=screen.reshape(height, width),
        valid=valid,
        rays=int(rays),
        radius=float(radius),
    )
