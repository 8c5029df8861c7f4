"""Ambient occlusion baked on the CPU into the materials' occlusion textures.

For every opaque or cut-out mesh primitive of a scene (every node that draws
it counts as its own surface), the texels of an occlusion texture are laid
over the primitive's UVs: each texel centre inside a triangle gives, through
its barycentric coordinates, a world-space point and the interpolated normal.
From each point ``rays`` cosine-distributed rays are cast with Embree
(``embreex``, the ``reference`` extra) against the scene's opaque and cut-out
triangles, the same geometry the shadow ground truth casts against; a ray
that meets nothing within ``radius`` is open. The texel holds the open
fraction: the cosine-weighted fraction of the hemisphere that is unoccluded
within ``radius``, the quantity every AO method of :mod:`ember.ao` estimates.

The occlusion lives in the UV set it is baked on. UV set 0 is used when it
can hold a unique bake (inside [0, 1], no overlapping triangles); else an
existing UV set 1 that can; else a new set 1 is generated with ``xatlas``
(the ``reference`` extra) and the occlusion texture reads it (glTF
``texCoord`` 1). The texture replaces any occlusion texture the material
had, and each baked primitive gets its own copy of its material.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError
from ..scene.model import Mesh, Primitive, Sampler, Scene, Texture, TextureRef
from ..settings import check_number

log = logging.getLogger("ember")

__all__ = [
    "DEFAULT_RAYS",
    "DEFAULT_SIZE",
    "BakeResult",
    "bake_ao",
]

#: Texture side (texels) of each primitive's occlusion map by default.
DEFAULT_SIZE = 512
#: Rays a texel by default: with these stratified directions the floor of a
#: corner came within 0.01 of an 8192-ray estimate at every texel checked
#: (0.3 of a 256-ray binomial standard deviation; tests/ao/test_baked.py).
DEFAULT_RAYS = 256
#: Most rays a texel.
MAX_RAYS = 65536
#: Texture sides allowed: rasterizing one primitive's texels holds 20 bytes
#: a texel (335 MiB at 4096), and its RGBA texture 4 more.
MIN_SIZE, MAX_SIZE = 8, 4096

#: Texels past the edge of every UV island filled from their neighbours, so
#: that bilinear filtering and the first mip level never read an empty
#: texel; xatlas leaves as many between the charts it packs.
DILATE_TEXELS = 2

#: Texel densities xatlas is asked for before a generated UV set is given up.
_PACK_TRIES = 16

#: Fraction of a UV set's covered texels that may lie under two triangles
#: before the set is taken as overlapping (a few texels of slack for UV
#: islands that touch along a seam with rounding).
OVERLAP_TOLERANCE = 1e-3

#: How far outside [0, 1] a UV may lie and still count as inside.
_UV_SLACK = 1e-4

#: Rays traced in one call to Embree (about 100 bytes a ray in flight).
_RAY_CHUNK = 1 << 19

#: Candidate texels tested at once while rasterizing.
_RASTER_CHUNK = 1 << 22


def _need(module: str):
    try:
        return __import__(module)
    except ImportError as exc:
        raise InputError(
            f"baking ambient occlusion needs {module}: pip install 'ember[reference]'"
        ) from exc


@dataclass
class BakeResult:
    """What :func:`bake_ao` did.

    Attributes
    ----------
    scene
        The scene, changed in place.
    primitives
        Primitives (per drawing node) baked.
    texels
        Texels that got rays (inside a triangle's UVs).
    rays
        Rays cast.
    generated_uvs
        Primitives that got a generated UV set 1.
    seconds
        Wall-clock time.
    """

    scene: Scene
    primitives: int = 0
    texels: int = 0
    rays: int = 0
    generated_uvs: int = 0
    seconds: float = 0.0


@dataclass
class _Raster:
    """Texel centres inside a primitive's triangles in UV space."""

    tri: np.ndarray  # (H, W) triangle index, -1 outside every triangle
    bary: np.ndarray  # (H, W, 3) barycentric weights of the texel centre
    overlap: int  # texels strictly inside two or more triangles

    @property
    def covered(self) -> np.ndarray:
        return self.tri >= 0


def _rasterize(uv: np.ndarray, width: int, height: int) -> _Raster:
    """The texel centres ``((i + 0.5) / width, (j + 0.5) / height)`` inside each
    UV triangle ``uv`` (``(T, 3, 2)``); where triangles overlap, the later
    one. Triangles are tested in groups whose texel bounds round up to the
    same power-of-two box, so each group is one array operation."""
    p = uv.astype(np.float64) * (width, height) - 0.5  # texel centre (i, j) at (i, j)
    x0, y0 = p[:, 0, 0], p[:, 0, 1]
    ex1, ey1 = p[:, 1, 0] - x0, p[:, 1, 1] - y0
    ex2, ey2 = p[:, 2, 0] - x0, p[:, 2, 1] - y0
    det = ex1 * ey2 - ex2 * ey1
    lo = np.maximum(np.ceil(p.min(axis=1) - 1e-9), 0).astype(np.int64)
    hi = np.minimum(np.floor(p.max(axis=1) + 1e-9), (width - 1, height - 1)).astype(
        np.int64
    )
    ext = hi - lo + 1
    live = (ext > 0).all(axis=1) & (np.abs(det) > 1e-12)
    tri = np.full(height * width, -1, np.int32)
    bary = np.zeros((height * width, 3), np.float32)
    count = np.zeros(height * width, np.int32)
    ids = np.flatnonzero(live)
    if not len(ids):
        return _Raster(tri.reshape(height, width), bary.reshape(height, width, 3), 0)
    box = 1 << np.ceil(np.log2(ext[ids])).astype(np.int64)
    keys = box[:, 0] * (MAX_SIZE * 2) + box[:, 1]
    for key in np.unique(keys):
        group = ids[keys == key]
        bx, by = int(key // (MAX_SIZE * 2)), int(key % (MAX_SIZE * 2))
        gy, gx = np.divmod(np.arange(bx * by), bx)
        step = max(1, _RASTER_CHUNK // (bx * by))
        for s in range(0, len(group), step):
            t = group[s : s + step]
            X = lo[t, 0, None] + gx
            Y = lo[t, 1, None] + gy
            valid = (X <= hi[t, 0, None]) & (Y <= hi[t, 1, None])
            dx, dy = X - x0[t, None], Y - y0[t, None]
            inv = 1.0 / det[t, None]
            w1 = (dx * ey2[t, None] - ex2[t, None] * dy) * inv
            w2 = (ex1[t, None] * dy - dx * ey1[t, None]) * inv
            w0 = 1.0 - w1 - w2
            ins = valid & (w0 >= -1e-7) & (w1 >= -1e-7) & (w2 >= -1e-7)
            strict = valid & (w0 > 1e-4) & (w1 > 1e-4) & (w2 > 1e-4)
            flat = Y * width + X
            count += np.bincount(flat[strict], minlength=height * width)
            sel = flat[ins]
            tri[sel] = np.broadcast_to(t[:, None], ins.shape)[ins]
            bary[sel] = np.stack([w0[ins], w1[ins], w2[ins]], axis=1)
    return _Raster(
        tri.reshape(height, width),
        bary.reshape(height, width, 3),
        int((count > 1).sum()),
    )


def _uv_problem(
    uvs: np.ndarray, idx: np.ndarray, size: int
) -> tuple[str, _Raster | None, bool]:
    """Why ``uvs`` cannot hold a unique bake ("" if they can); when they can,
    their raster at ``size`` and whether they lie in a unit tile other than
    [0, 1] (read through a repeating sampler, as the same texels)."""
    if not np.isfinite(uvs).all():
        return "has non-finite UVs", None, False
    shift = np.floor(uvs.min(axis=0) + _UV_SLACK)
    local = uvs - shift
    if (local < -_UV_SLACK).any() or (local > 1 + _UV_SLACK).any():
        return "has UVs outside one unit square", None, False
    r = _rasterize(local[idx.reshape(-1, 3)], size, size)
    covered = int(r.covered.sum())
    if covered == 0:
        return "has UVs that cover no texel", None, False
    if r.overlap > OVERLAP_TOLERANCE * covered:
        return f"has overlapping UVs ({r.overlap} of {covered} texels)", None, False
    return "", r, bool(shift.any())


def _generate_uvs(prim: Primitive, size: int, label: str) -> Primitive:
    """``prim`` with a UV set 1 from xatlas, packed into one ``size`` texture:
    its vertices split along the new seams, every other attribute kept. The
    texel density starts where the charts would fill half the texture and
    drops until xatlas packs them all into one."""
    xatlas = _need("xatlas")
    tri = prim.indices.reshape(-1, 3)
    p = prim.positions.astype(np.float64)[tri]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    tpu = math.sqrt(0.5 * size * size / max(float(area.sum()), 1e-30))
    for _ in range(_PACK_TRIES):
        atlas = xatlas.Atlas()
        atlas.add_mesh(
            np.ascontiguousarray(prim.positions, np.float32),
            np.ascontiguousarray(tri, np.uint32),
            np.ascontiguousarray(prim.normals, np.float32),
        )
        pack = xatlas.PackOptions()
        pack.resolution = size
        pack.texels_per_unit = float(tpu)
        pack.padding = DILATE_TEXELS
        pack.bilinear = True
        atlas.generate(pack_options=pack)
        if atlas.atlas_count == 1:
            break
        tpu *= 0.85
    else:
        raise InputError(
            f"{label}: its generated UV charts do not fit one {size}-texel "
            "texture; bake with a larger size (--size)"
        )
    vmap, faces, uv1 = atlas[0]
    vmap = np.asarray(vmap, np.int64)
    return Primitive(
        positions=prim.positions[vmap],
        indices=np.asarray(faces, np.uint32).reshape(-1),
        normals=prim.normals[vmap],
        tangents=prim.tangents[vmap],
        uvs=prim.uvs[vmap],
        uvs1=np.asarray(uv1, np.float32),
        material=prim.material,
    )


def _radical_inverse(i: np.ndarray) -> np.ndarray:
    """Van der Corput radical inverse in base 2 of 32-bit ``i``."""
    b = i.astype(np.uint64)
    b = ((b << 16) | (b >> 16)) & 0xFFFFFFFF
    b = ((b & 0x55555555) << 1) | ((b & 0xAAAAAAAA) >> 1)
    b = ((b & 0x33333333) << 2) | ((b & 0xCCCCCCCC) >> 2)
    b = ((b & 0x0F0F0F0F) << 4) | ((b & 0xF0F0F0F0) >> 4)
    b = ((b & 0x00FF00FF) << 8) | ((b & 0xFF00FF00) >> 8)
    return b.astype(np.float64) / 4294967296.0


def _cosine_directions(
    n: np.ndarray, ng: np.ndarray, rays: int, shift: np.ndarray
) -> np.ndarray:
    """``(len(n), rays, 3)`` cosine-distributed directions around the normals
    ``n``: the Hammersley set (Pharr, Jakob and Humphreys, Physically Based
    Rendering, 4th ed., 8.6) rotated per texel by ``shift`` (Cranley and
    Patterson 1976), mapped to the disc and lifted to the hemisphere
    (Malley's method, PBR 4th ed., A.5.3), in the frame of Duff et al. 2017
    ("Building an orthonormal basis, revisited"). Directions below the
    geometric surface ``ng`` are mirrored above it: they would meet the
    surface's own back."""
    i = np.arange(rays)
    u = np.mod((i + 0.5) / rays + shift[:, 0:1], 1.0)
    v = np.mod(_radical_inverse(i)[None, :] + shift[:, 1:2], 1.0)
    r = np.sqrt(u)
    phi = 2.0 * math.pi * v
    lx, ly, lz = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(1.0 - u, 0.0))
    sign = np.where(n[:, 2] >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + sign * n[:, 0] ** 2 * a, sign * b, -sign * n[:, 0]], axis=1)
    bt = np.stack([b, sign + n[:, 1] ** 2 * a, -n[:, 1]], axis=1)
    d = (
        lx[..., None] * t[:, None, :]
        + ly[..., None] * bt[:, None, :]
        + lz[..., None] * n[:, None, :]
    )
    below = np.einsum("trk,tk->tr", d, ng)
    return d - 2.0 * np.minimum(below, 0.0)[..., None] * ng[:, None, :]


def _dilate(ao: np.ndarray, covered: np.ndarray, steps: int) -> np.ndarray:
    """Fill ``steps`` rings of empty texels around the covered ones, each with
    the mean of its covered 8-neighbours; the rest with the mean of the
    covered texels (what the coarse mip levels blend toward)."""
    ao = np.where(covered, ao, 0.0)
    have = covered.copy()
    for _ in range(steps):
        pa = np.pad(ao, 1)
        ph = np.pad(have.astype(np.float64), 1)
        h, w = ao.shape
        s = np.zeros_like(ao)
        c = np.zeros_like(ao)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                if dx or dy:
                    s += pa[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
                    c += ph[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]
        ring = ~have & (c > 0)
        if not ring.any():
            break
        ao[ring] = s[ring] / c[ring]
        have |= ring
    ao[~have] = float(ao[covered].mean()) if covered.any() else 1.0
    return ao


def _surface(prim: Primitive, world: np.ndarray, r: _Raster):
    """World-space points, shading normals and geometric normals of the
    covered texels of ``r``."""
    tri_idx = prim.indices.reshape(-1, 3).astype(np.int64)
    cov = r.covered
    t = tri_idx[r.tri[cov]]
    w = r.bary[cov]
    m3 = world[:3, :3]
    p = prim.positions.astype(np.float64) @ m3.T + world[:3, 3]
    nm = np.linalg.inv(m3)  # rows of the normal matrix's transpose
    nrm = prim.normals.astype(np.float64) @ nm
    pts = np.einsum("tk,tkc->tc", w, p[t])
    n = np.einsum("tk,tkc->tc", w, nrm[t])
    ng = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    ng /= np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-300)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(ln > 1e-12, n / np.maximum(ln, 1e-300), ng)
    # The geometric normal on the side the shading normal faces (a mirroring
    # transform or a double-sided winding flips the triangle's own).
    ng = np.where((np.einsum("tc,tc->t", ng, n) < 0)[:, None], -ng, ng)
    return pts, n, ng


def _texture_ref(ao: np.ndarray, texcoord: int, repeat: bool, name: str) -> TextureRef:
    v = np.clip(np.rint(ao * 255.0), 0, 255).astype(np.uint8)
    img = np.empty((*ao.shape, 4), np.uint8)
    img[..., :3] = v[..., None]
    img[..., 3] = 255
    # Clamped unless the UVs lie in another unit tile, which repeating maps
    # onto the baked one.
    wrap = "repeat" if repeat else "clamp-to-edge"
    tex = Texture(
        image=img,
        srgb=False,
        sampler=Sampler(wrap_s=wrap, wrap_t=wrap),
        name=name,
    )
    return TextureRef(texture=tex, texcoord=texcoord, scale=1.0)


def _check(radius, rays, seed, size) -> None:
    check_number("bake_ao", "radius", radius, 0.0, 1000.0, lo_open=True)
    check_number("bake_ao", "rays", rays, 1, MAX_RAYS, integer=True)
    check_number("bake_ao", "seed", seed, 0, 2**63 - 1, integer=True)
    check_number("bake_ao", "size", size, MIN_SIZE, MAX_SIZE, integer=True)


def _instances(scene: Scene):
    """``(node, primitive index, world)`` of every mesh primitive a node
    draws; a mesh (or primitive) that a second node draws is copied for it,
    since each place it stands is occluded differently."""
    seen_meshes: set[int] = set()
    seen_prims: set[int] = set()
    out = []
    for node, world in scene.walk():
        mesh = node.mesh
        if mesh is None:
            continue
        if mesh.id in seen_meshes or any(p.id in seen_prims for p in mesh.primitives):
            mesh = Mesh(
                primitives=[replace(p) for p in mesh.primitives],
                name=mesh.name,
            )
            log.info("mesh %r: copied for node %r, baked apart", mesh.name, node.name)
            node.mesh = mesh
        seen_meshes.add(mesh.id)
        seen_prims.update(p.id for p in mesh.primitives)
        out.extend((node, k, world) for k in range(len(mesh.primitives)))
    return out


def bake_ao(
    scene: Scene,
    *,
    radius: float,
    rays: int = DEFAULT_RAYS,
    seed: int = 0,
    size: int = DEFAULT_SIZE,
    progress: bool = True,
) -> BakeResult:
    """Bake ambient occlusion into the occlusion textures of ``scene``'s
    opaque and cut-out primitives, changing the scene in place.

    Parameters
    ----------
    scene
        The scene. Blended primitives occlude nothing and are not baked;
        cut-out ones occlude where their alpha passes the cutoff.
    radius
        World-space distance within which geometry occludes (> 0).
    rays
        Rays a texel (1 to :data:`MAX_RAYS`).
    seed
        Seed of the per-texel rotation of the ray set; the same seed gives
        the same textures, byte for byte.
    size
        Side of each primitive's occlusion texture in texels.
    progress
        Show a progress bar over the texels.

    Raises
    ------
    InputError
        A setting is out of range, or embreex (or xatlas, when UVs must be
        generated) is not installed.
    """
    _check(radius, rays, seed, size)
    from ..reference.shadows import _Geometry, have_ray_caster

    if not have_ray_caster():
        _need("embreex")
        raise InputError(
            "baking ambient occlusion needs embreex: pip install 'ember[reference]'"
        )
    start = time.perf_counter()
    result = BakeResult(scene=scene)
    geo = _Geometry(scene)
    jobs = []
    for node, k, world in _instances(scene):
        mesh = node.mesh
        prim = mesh.primitives[k]
        mat = prim.material
        label = f"mesh {mesh.name!r} primitive {k}"
        if abs(np.linalg.det(world[:3, :3])) < 1e-30:
            log.warning("%s: node %r is scaled to nothing; not baked", label, node.name)
            continue
        if mat.alpha_mode == "BLEND":
            log.info("%s: blended (material %r), not baked", label, mat.name)
            continue
        if not len(prim.indices):
            continue
        prim, texcoord, raster, repeat = _choose_uvs(prim, size, label)
        if prim is None:
            continue
        if prim is not mesh.primitives[k]:
            mesh.primitives[k] = prim
            result.generated_uvs += 1
        jobs.append((label, mesh, k, world, texcoord, raster, repeat))
    total = sum(int(j[5].covered.sum()) for j in jobs)
    from tqdm import tqdm

    bar = tqdm(
        total=total,
        desc="bake-ao",
        unit=" texels",
        disable=not progress,
        leave=False,
        mininterval=0.5,
    )
    with bar:
        for ordinal, job in enumerate(jobs):
            label, mesh, k, world, texcoord, raster, repeat = job
            prim = mesh.primitives[k]
            ao = _trace(geo, prim, world, raster, radius, rays, seed, ordinal, bar)
            mat = prim.material
            if mat.occlusion_texture is not None:
                log.warning(
                    "%s: material %r: its occlusion texture %r is replaced by the bake",
                    label,
                    mat.name,
                    mat.occlusion_texture.texture.name,
                )
            ref = _texture_ref(ao, texcoord, repeat, f"ao-{mesh.name}-{k}")
            prim.material = replace(mat, occlusion_texture=ref)
            result.primitives += 1
            result.texels += int(raster.covered.sum())
    result.rays = result.texels * rays
    result.seconds = time.perf_counter() - start
    return result


def _choose_uvs(prim: Primitive, size: int, label: str):
    """``(primitive, texcoord, raster, repeat)``: the primitive (a new one
    when UVs were generated), the UV set the bake lives in, its raster and
    whether its sampler repeats; ``(None, 0, None, False)`` when it cannot be
    baked."""
    why0, r, rep = _uv_problem(prim.uvs, prim.indices, size)
    if not why0:
        return prim, 0, r, rep
    if prim.uvs1 is not None:
        why1, r, rep = _uv_problem(prim.uvs1, prim.indices, size)
        if not why1:
            log.info("%s: UV set 0 %s; baked on UV set 1", label, why0)
            return prim, 1, r, rep
        readers = [
            t.texture.name
            for t in prim.material.textures()
            if t.texcoord == 1 and t is not prim.material.occlusion_texture
        ]
        if readers:
            log.warning(
                "%s: UV set 0 %s and UV set 1 %s, and textures %s read set 1, so "
                "no UV set can be generated for it; not baked",
                label,
                why0,
                why1,
                ", ".join(map(repr, readers)),
            )
            return None, 0, None, False
    log.info("%s: UV set 0 %s; UV set 1 generated", label, why0)
    new = _generate_uvs(prim, size, label)
    why, r, rep = _uv_problem(new.uvs1, new.indices, size)
    if why:
        log.warning("%s: the generated UV set %s; not baked", label, why)
        return None, 0, None, False
    return new, 1, r, rep


def _trace(geo, prim, world, raster, radius, rays, seed, ordinal, bar) -> np.ndarray:
    """The open fraction of every texel of ``raster``, dilated past the UV
    islands."""
    pts, n, ng = _surface(prim, world, raster)
    rng = np.random.default_rng([seed, ordinal])
    shift = rng.random((len(pts), 2))
    eps = 1e-4 * (1.0 + np.abs(pts).max(axis=1))
    org = pts + ng * eps[:, None]
    open_frac = np.empty(len(pts))
    step = max(1, _RAY_CHUNK // rays)
    for s in range(0, len(pts), step):
        e = min(s + step, len(pts))
        d = _cosine_directions(n[s:e], ng[s:e], rays, shift[s:e])
        o = np.repeat(org[s:e], rays, axis=0)
        t, _ = geo.first_hit(
            ("opaque", "mask"),
            o,
            np.ascontiguousarray(d.reshape(-1, 3)),
            np.full(len(o), radius),
        )
        open_frac[s:e] = (~np.isfinite(t)).reshape(e - s, rays).mean(axis=1)
        bar.update(e - s)
    ao = np.zeros(raster.tri.shape)
    ao[raster.covered] = open_frac
    return _dilate(ao, raster.covered, DILATE_TEXELS)


def check_bakeable(path) -> None:
    """Refuse a glTF file whose meshes hold primitives the loader leaves out
    (no ``POSITION``, or points and lines): baking writes the scene back, and
    they would be lost from it."""
    from pathlib import Path

    from ..io import read_input
    from ..scene.gltf import _parse_glb, _parse_json

    p = Path(path)
    if p.suffix.lower() not in (".glb", ".gltf"):
        return  # not glTF: the loader says so
    data = read_input(p)
    if data[:4] == b"glTF":
        doc, _ = _parse_glb(data, str(p))
    else:
        doc = _parse_json(data, str(p), "file")
    meshes = doc.get("meshes")
    for m, mesh in enumerate(meshes if isinstance(meshes, list) else []):
        if not isinstance(mesh, dict):
            continue
        name = mesh.get("name") or f"mesh {m}"
        prims = mesh.get("primitives")
        for k, prim in enumerate(prims if isinstance(prims, list) else []):
            if not isinstance(prim, dict):
                continue
            attrs = prim.get("attributes")
            where = f"{p}: mesh {name!r} (mesh {m}) primitive {k}"
            if not isinstance(attrs, dict) or "POSITION" not in attrs:
                raise InputError(
                    f"{where} has no POSITION attribute; it cannot be baked or "
                    "written back"
                )
            if prim.get("mode", 4) not in (4, 5, 6):
                raise InputError(
                    f"{where} draws points or lines (mode {prim.get('mode')}), "
                    "which ember does not read; baking would drop it"
                )
