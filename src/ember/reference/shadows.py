"""A ray-cast ground truth for the renderer's shadows.

The CPU side casts one primary ray per pixel centre from the frame's camera
against the scene's real triangles, then a shadow ray from each hit toward the
light: occluded means in shadow. Rays are cast with Embree through ``embreex``
(the ``reference`` extra). ``MASK`` materials are cut out by their alpha at the
hit's UV (base colour factor times the texture's alpha, nearest texel), the way
the renderer's alpha test does; ``BLEND`` materials cast no shadow, as in the
renderer's shadow pass, and pixels they cover are left out of the comparison.

The GPU side reads the renderer's own shadow test without reimplementing it:
three HDR frames with every other light at zero intensity, one without the
light (``base``), one with it and its shadow off (``unshadowed``), one with
both on (``shadowed``). The light's visibility at a pixel is
``(shadowed - base) / (unshadowed - base)``, which cancels ambient light,
emission and the BRDF; below 0.5 counts as in shadow. Pixels the light hardly
reaches (facing away, sky) are not compared.

The two masks are compared outside a band of :data:`EDGE_BAND` pixels around
the edges of the ray-cast shadow, where filtering and the texel grid legitimately
differ from an exact ray; ``mismatch`` is the fraction of the compared pixels
that disagree. Too little bias (acne) shows as false shadow on lit surfaces,
too much (peter-panning) as light leaking under contact shadows: both raise it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError

log = logging.getLogger("ember")

__all__ = ["EDGE_BAND", "LightResult", "compare_shadows", "have_ray_caster"]

#: Pixels either side of a shadow edge left out of the comparison.
EDGE_BAND = 2

#: Visibility below this counts as "in shadow" on the GPU side.
SHADOW_THRESHOLD = 0.5

#: A pixel is compared when the light adds at least this fraction of its
#: unshadowed value, so that 16-bit HDR rounding cannot flip its class.
MIN_CONTRIBUTION = 0.1

#: The most cut-out (MASK) surfaces one ray passes through.
_MAX_MASK_LAYERS = 16

#: The largest frame ``ember compare shadows`` checks: the CPU side's rays,
#: hits and masks peak at about 430 bytes a pixel (traced at 320x180 and
#: 640x360), so 2048 x 2048 stays under 2 GiB; a reference needs no more.
MAX_COMPARE_PIXELS = 2048 * 2048


def have_ray_caster() -> bool:
    """Whether the ray caster of the ``reference`` extra (embreex) imports."""
    try:
        import embreex.mesh_construction
        import embreex.rtcore_scene  # noqa: F401
    except ImportError:
        return False
    return True


def _embree():
    try:
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh
    except ImportError as exc:
        raise InputError(
            "shadow ground truth needs the ray caster embreex: "
            "pip install 'ember[reference]'"
        ) from exc
    return rtcore_scene, TriangleMesh


@dataclass
class LightResult:
    """The comparison for one light.

    Attributes
    ----------
    light
        The light's name.
    mismatch
        Disagreeing pixels / compared pixels, or None when ``available`` is
        False.
    compared, disagree
        Pixel counts.
    available
        False when the renderer draws no shadow for this light yet.
    reason
        Why it is not available.
    gpu_shadow, cpu_shadow, compared_mask
        ``(H, W)`` bool masks, for inspection.
    """

    light: str
    mismatch: float | None
    compared: int = 0
    disagree: int = 0
    available: bool = True
    reason: str = ""
    gpu_shadow: np.ndarray | None = None
    cpu_shadow: np.ndarray | None = None
    compared_mask: np.ndarray | None = None


class _Geometry:
    """The scene's world-space triangles in three Embree scenes: opaque,
    cut-out (MASK, tested against alpha) and blended."""

    def __init__(self, scene) -> None:
        rtcs, TriangleMesh = _embree()
        self.scenes = {k: rtcs.EmbreeScene() for k in ("opaque", "mask", "blend")}
        self.mask_prims: list[tuple] = []  # per mask geomID: (uvs, indices, mat)
        self.count = dict.fromkeys(self.scenes, 0)
        for node, world in scene.walk():
            if node.mesh is None:
                continue
            for prim in node.mesh.primitives:
                idx = prim.indices.reshape(-1, 3).astype(np.int32)
                if not len(idx):
                    continue
                p = prim.positions.astype(np.float64) @ world[:3, :3].T + world[:3, 3]
                mode = prim.material.alpha_mode
                kind = {"OPAQUE": "opaque", "MASK": "mask", "BLEND": "blend"}[mode]
                TriangleMesh(self.scenes[kind], p.astype(np.float32), idx)
                if kind == "mask":
                    self.mask_prims.append((prim.uvs, idx, prim.material))
                self.count[kind] += 1

    def _alpha(self, geom: np.ndarray, prim: np.ndarray, u, v) -> np.ndarray:
        """Alpha of MASK hits (nearest texel), and each one's cutoff."""
        alpha = np.ones(len(geom))
        cutoff = np.zeros(len(geom))
        for g in np.unique(geom):
            uvs, idx, mat = self.mask_prims[g]
            sel = geom == g
            tri = idx[prim[sel]]
            w0 = 1.0 - u[sel] - v[sel]
            uv = (
                w0[:, None] * uvs[tri[:, 0]]
                + u[sel, None] * uvs[tri[:, 1]]
                + v[sel, None] * uvs[tri[:, 2]]
            )
            a = np.full(len(uv), float(mat.base_color_factor[3]))
            ref = mat.base_color_texture
            if ref is not None:
                img = ref.texture.image
                h, w = img.shape[:2]
                smp = ref.texture.sampler
                x = _wrap(uv[:, 0] * w, w, smp.wrap_s)
                y = _wrap(uv[:, 1] * h, h, smp.wrap_t)
                a = a * img[y, x, 3] / 255.0
            alpha[sel] = a
            cutoff[sel] = mat.alpha_cutoff
        return alpha, cutoff

    def first_hit(self, kinds, origins, dirs, tfar=None):
        """Nearest hit distance (in units of ``dirs``; inf for none) and its
        geometric normal, over the given kinds; MASK hits below their cutoff
        are passed through."""
        n = len(origins)
        t = np.full(n, np.inf)
        ng = np.zeros((n, 3))
        far = np.full(n, 1e30) if tfar is None else np.asarray(tfar, np.float64)
        for kind in kinds:
            if not self.count[kind]:
                continue
            tk, nk = self._hit_one(kind, origins, dirs, far)
            closer = tk < t
            t[closer] = tk[closer]
            ng[closer] = nk[closer]
        return t, ng

    def _hit_one(self, kind, origins, dirs, far):
        s = self.scenes[kind]
        n = len(origins)
        t = np.full(n, np.inf)
        ng = np.zeros((n, 3))
        todo = np.arange(n)
        start = np.zeros(n)
        for _ in range(_MAX_MASK_LAYERS if kind == "mask" else 1):
            if not len(todo):
                break
            o = origins[todo] + start[todo, None] * dirs[todo]
            r = s.run(
                o.astype(np.float32),
                dirs[todo].astype(np.float32),
                dists=(far[todo] - start[todo]).astype(np.float32),
                output=1,
            )
            hit = r["geomID"] >= 0
            tt = start[todo] + r["tfar"].astype(np.float64)
            keep = hit.copy()
            if kind == "mask" and hit.any():
                a, c = self._alpha(
                    r["geomID"][hit], r["primID"][hit], r["u"][hit], r["v"][hit]
                )
                keep[hit] = a >= c
            done = todo[keep]
            t[done] = tt[keep]
            ng[done] = r["Ng"][keep]
            # Pass through cut-out texels: go on just past the hit.
            through = hit & ~keep
            nxt = todo[through]
            start[nxt] = tt[through] * (1.0 + 1e-5) + 1e-5
            todo = nxt
        return t, ng


def _wrap(x: np.ndarray, size: int, mode: str) -> np.ndarray:
    i = np.floor(x).astype(np.int64)
    if mode == "clamp-to-edge":
        return np.clip(i, 0, size - 1)
    if mode == "mirror-repeat":
        m = np.mod(i, 2 * size)
        return np.where(m < size, m, 2 * size - 1 - m)
    return np.mod(i, size)


def _camera_rays(spec, width: int, height: int):
    """Origins and directions through pixel centres; a direction's view-space
    z is -1, so a hit's distance along it is the view depth."""
    cam_world = np.linalg.inv(spec.view)
    f = np.tan(spec.camera.yfov / 2)
    a = width / height
    xs = ((np.arange(width) + 0.5) / width * 2 - 1) * f * a
    ys = (1 - (np.arange(height) + 0.5) / height * 2) * f
    X, Y = np.meshgrid(xs, ys)
    d = np.stack([X, Y, -np.ones_like(X)], -1).reshape(-1, 3)
    dirs = d @ cam_world[:3, :3].T
    origins = np.broadcast_to(cam_world[:3, 3], dirs.shape).copy()
    return origins, dirs


def cpu_shadow(geo: _Geometry, spec, width, height, light, world):
    """Per pixel: in shadow (bool), the hit's view depth (inf on the sky), and
    whether a blended surface lies in front of it."""
    o, d = _camera_rays(spec, width, height)
    t, ng = geo.first_hit(("opaque", "mask"), o, d)
    t_blend, _ = geo.first_hit(("blend",), o, d)
    hit = np.isfinite(t)
    p = o[hit] + t[hit, None] * d[hit]
    n = ng[hit]
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    # Face the normal toward the camera, then step off the surface by a
    # distance that scales with the hit's (float32) magnitude.
    n = np.where((np.einsum("ij,ij->i", n, d[hit]) > 0)[:, None], -n, n)
    eps = 1e-4 * (1.0 + np.abs(p).max(axis=1))
    org = p + n * eps[:, None]
    if light.kind == "directional":
        to = world[:3, 2] / np.linalg.norm(world[:3, 2])
        dirs = np.broadcast_to(to, org.shape)
        far = None
    else:
        to = world[:3, 3] - org
        far = np.linalg.norm(to, axis=1)
        dirs = to / np.maximum(far, 1e-30)[:, None]
        far = far * (1 - 1e-5)
    ts, _ = geo.first_hit(("opaque", "mask"), org, np.ascontiguousarray(dirs), far)
    shadow = np.zeros(width * height, bool)
    shadow[np.flatnonzero(hit)] = np.isfinite(ts)
    return (
        shadow.reshape(height, width),
        t.reshape(height, width),
        (t_blend < t).reshape(height, width),
    )


def _edges(mask: np.ndarray, domain: np.ndarray) -> np.ndarray:
    """Pixels of ``domain`` with a 4-neighbour in ``domain`` of the other class."""
    e = np.zeros_like(mask)
    for axis in (0, 1):
        a = np.take(mask, range(1, mask.shape[axis]), axis=axis)
        b = np.take(mask, range(mask.shape[axis] - 1), axis=axis)
        da = np.take(domain, range(1, mask.shape[axis]), axis=axis)
        db = np.take(domain, range(mask.shape[axis] - 1), axis=axis)
        diff = (a != b) & da & db
        sl_hi = [slice(None)] * 2
        sl_lo = [slice(None)] * 2
        sl_hi[axis] = slice(1, None)
        sl_lo[axis] = slice(None, -1)
        e[tuple(sl_hi)] |= diff
        e[tuple(sl_lo)] |= diff
    return e


def band_mask(truth: np.ndarray, domain: np.ndarray, band: int):
    """Pixels within ``band`` pixels (Chebyshev) of an edge of the true mask.

    The band follows the reference's edges only: taken around the tested
    mask's edges too, it would forgive the speckle of acne (every speckle has
    an edge) and a shadow that has come loose from its caster."""
    from scipy.ndimage import binary_dilation

    e = _edges(truth, domain)
    if band <= 0 or not e.any():
        return e
    return binary_dilation(e, structure=np.ones((3, 3), bool), iterations=band)


def _shadow_lights(scene):
    """``(node, light, world)`` of each light that casts a shadow, in order."""
    return [
        (n, lt, w)
        for n, lt, w in scene.lights()
        if lt.cast_shadows and lt.kind in ("directional", "spot", "point")
    ]


def _gpu_has_shadow(light, sun, view) -> tuple[bool, str]:
    """Whether the renderer draws a shadow for ``light`` with ``view``."""
    if light.kind == "directional":
        if sun is not None and sun[0] is light:
            return True, ""
        return False, "only the first shadow-casting sun has a shadow map"
    if view.shadows is None or not view.shadows.local_shadows:
        return False, "the view's Shadows.local_shadows is off"
    return True, ""


def compare_shadows(
    scene, width: int, height: int, view=None, camera=None, band: int = EDGE_BAND
) -> list[LightResult]:
    """Compare the renderer's shadow test with CPU shadow rays, per light.

    Parameters
    ----------
    scene
        The scene; its lights are changed during the call and restored.
    width, height
        Frame size in pixels.
    view
        The :class:`~ember.View` whose shadow settings are tested (default
        ``View()``), on its rendering path; its outputs are set to HDR and
        depth and its bloom is left out.
    camera
        As for :meth:`~ember.Renderer.render`: None for the scene's first
        camera or an automatic framing.

    Returns
    -------
    list of LightResult
        One per shadow-casting directional, spot or point light, or the
        default sun when the scene has no lights. Each local light is
        rendered alone (the others at zero intensity), so the atlas's budget
        never leaves it out.
    """
    from ..renderer import Renderer
    from ..scene.model import Light, Node
    from ..view import View

    view = view or View()
    view = replace(view, aovs=("hdr", "depth"), gpu_timing=False, bloom=None)
    geo = _Geometry(scene)
    added = None
    if not scene.lights() and view.default_lights:
        # The renderer's default sun, as a real light so it can be switched.
        probe = Renderer(1, 1, view).scene_gpu(scene)
        lt, w = probe.sun
        added = Node(
            name=lt.name,
            matrix=w,
            light=Light(
                kind=lt.kind, color=lt.color, intensity=lt.intensity, name=lt.name
            ),
        )
        scene.nodes.append(added)
    try:
        return _compare(scene, width, height, view, camera, band, geo)
    finally:
        if added is not None:
            scene.nodes.remove(added)


def _compare(scene, width, height, view, camera, band, geo):
    from ..renderer import Renderer, _resolve_camera

    lights = scene.lights()
    saved = [(lt, lt.intensity, lt.cast_shadows) for _, lt, _ in lights]
    renderer = Renderer(width, height, view)
    no_shadows = Renderer(width, height, replace(view, shadows=None))
    results = []
    try:
        sun = renderer.scene_gpu(scene).sun
        spec = _resolve_camera(scene, camera)
        for _node, light, world in _shadow_lights(scene):
            ok, why = _gpu_has_shadow(light, sun, view)
            if not ok:
                results.append(
                    LightResult(light.name, None, available=False, reason=why)
                )
                continue
            for lt, _, _ in saved:
                lt.intensity = 0.0
            base = renderer.render(scene, spec).hdr[..., :3]
            for lt, inten, _ in saved:
                if lt is light:
                    lt.intensity = inten
            lit_on = renderer.render(scene, spec)
            shadowed = lit_on.hdr[..., :3]
            unshadowed = no_shadows.render(scene, spec).hdr[..., :3]
            results.append(
                _classify(
                    light,
                    world,
                    geo,
                    spec,
                    width,
                    height,
                    base,
                    shadowed,
                    unshadowed,
                    lit_on.depth,
                    band,
                )
            )
    finally:
        for lt, inten, cast in saved:
            lt.intensity = inten
            lt.cast_shadows = cast
    return results


def _classify(
    light, world, geo, spec, width, height, base, shadowed, unshadowed, depth, band
):
    c = (unshadowed - base).astype(np.float64).sum(-1)
    v = (shadowed - base).astype(np.float64).sum(-1)
    total = unshadowed.astype(np.float64).sum(-1)
    lit = (c > MIN_CONTRIBUTION * total) & (c > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        vis = np.where(lit, v / c, 1.0)
    gpu = lit & (vis < SHADOW_THRESHOLD)
    cpu, t, blend_front = cpu_shadow(geo, spec, width, height, light, world)
    # The same surface on both sides: the ray's view depth matches the frame's.
    both = np.isfinite(t) & np.isfinite(depth)
    gap = np.abs(np.where(both, t, 0.0) - np.where(both, depth, 0.0))
    same = both & (gap <= 0.01 * np.maximum(t, 1e-6))
    domain = lit & same & ~blend_front
    near_edge = band_mask(cpu & domain, domain, band)
    compared = domain & ~near_edge
    disagree = compared & (gpu != cpu)
    n = int(compared.sum())
    k = int(disagree.sum())
    return LightResult(
        light.name,
        k / n if n else 0.0,
        compared=n,
        disagree=k,
        gpu_shadow=gpu,
        cpu_shadow=cpu,
        compared_mask=compared,
    )


# -- `ember compare shadows` ----------------------------------------------------


def add_compare_command(sub, add_scene_args, add_verbose) -> None:
    """Register ``ember compare`` (``shadows``; ``furnace`` from
    :mod:`ember.reference.furnace`; ``ao`` from :mod:`ember.ao.compare`;
    ``aa`` from :mod:`ember.aa.compare`; ``fog`` from
    :mod:`ember.reference.volumetric`)."""
    from ..options import ArgumentParser

    c = sub.add_parser("compare", help="compare the renderer with a CPU ground truth")
    csub = c.add_subparsers(
        dest="compare_command",
        required=True,
        metavar="WHAT",
        parser_class=ArgumentParser,
    )
    s = csub.add_parser(
        "shadows",
        help="each shadow-casting light's shadow test against CPU shadow rays",
    )
    add_scene_args(s)
    s.add_argument(
        "--json",
        metavar="PATH",
        help='write {"size": [w, h], "results": [{"light", "mismatch"}]}',
    )
    s.add_argument("--force", action="store_true", help="overwrite existing files")
    s.set_defaults(func=cmd_compare_shadows)
    add_verbose(c)
    add_verbose(s)
    from .furnace import add_furnace_command

    add_furnace_command(csub, add_verbose)
    from ..ao.compare import add_compare_ao_command

    add_compare_ao_command(csub, add_scene_args, add_verbose)
    from ..aa.compare import add_compare_aa_command

    add_compare_aa_command(csub, add_scene_args, add_verbose)
    from .volumetric import add_compare_fog_command

    add_compare_fog_command(csub, add_scene_args, add_verbose)


def cmd_compare_shadows(args) -> int:
    from ..cli.main import _check_demo_lights, _check_outputs, _load_scene, _view
    from ..io import write_atomic
    from ..options import parse_size

    import json

    _check_outputs(args, {"--json": (args.json, "comparison", (".json",))})
    w, h = parse_size(args.size)
    if w * h > MAX_COMPARE_PIXELS:
        raise InputError(
            f"--size {args.size}: the CPU reference checks at most "
            f"{MAX_COMPARE_PIXELS:,} pixels (2048x2048)"
        )
    _check_demo_lights(args)
    if not have_ray_caster():
        _embree()  # raises the one-line error naming the extra
    view = _view(args)
    scene = _load_scene(args)
    results = compare_shadows(scene, w, h, view, camera=args.camera)
    if not results:
        print(
            "no shadow-casting sun, spot or point light in the scene: nothing compared"
        )
    for r in results:
        if r.available:
            print(
                f"{r.light}: {100 * r.mismatch:.2f}% of {r.compared} compared pixels "
                f"disagree with CPU shadow rays ({r.disagree}; {EDGE_BAND}-pixel "
                "edge band left out)"
            )
        else:
            print(f"{r.light}: not compared ({r.reason})")
    if args.json:
        doc = {
            "size": [w, h],
            "results": [
                {"light": r.light, "mismatch": r.mismatch}
                for r in results
                if r.available
            ],
        }
        write_atomic(args.json, json.dumps(doc, indent=2) + "\n")
    return 0
