"""Shadows for the local (spot and point) lights, packed into one depth atlas.

Every frame, the lights that may shadow something visible are chosen and
given tiles of one ``depth32float`` atlas of ``Shadows.atlas_size`` texels:

* **Candidates**: spot and point lights with ``cast_shadows`` that emit light
  and whose range sphere reaches into the camera's frustum (an unbounded light
  always does). Lights whose sphere is off-screen light nothing visible and
  need no shadow: they are skipped, not counted.
* **Budget**: at most ``Shadows.local_budget`` candidates, the ones nearest
  the camera (distance from the camera to the light's range sphere, light
  order breaking ties). The rest are counted in the frame stats
  (``local_shadows_dropped``) and logged once per scene upload, and lit
  without a shadow.
* **Tiles**: a spot light takes one tile, a point light six (the faces of a
  cube, which keeps every tile a plain perspective map that the hardware
  comparison taps filter like the sun's; dual paraboloids would halve the
  tiles but bend straight edges between texels and need finely tessellated
  casters). A spot light whose cone is wider than :data:`CUBE_SPOT_ANGLE`
  takes a cube too, as one perspective map would spread its texels too thin
  near the rim. The atlas is cut into the smallest square grid of equal tiles
  that holds them all, so tiles are ``atlas_size // ceil(sqrt(tiles))``
  texels wide, at most :data:`MAX_TILE`: 1024 for sixteen spot lights in a
  4096 atlas, 409 for sixteen point lights, 2048 for one spot light (whose
  frame then makes a 2048-texel atlas).
* **Guard band**: each tile's projection is widened so that its outer
  :func:`guard_texels` texels lie beyond the face or cone it covers; the
  filter's taps next to a face's edge then read that face's own depths.
* **Depth range**: the far plane is the light's range or, when nearer (or the
  light is unbounded), the farthest corner of the scene's bounds; the near
  plane is :data:`NEAR_FRACTION` of it, which keeps depth32float's error near
  the far plane below 1e-4 of the distance.
* **Culling**: each tile draws only the opaque and cut-out instances inside
  its own frustum, and a tile whose frustum lies wholly outside the camera's
  (a point light's face toward what is off-screen) draws nothing: no pixel
  the camera sees reads it.

Per light, the ``Light`` record's ``spot_offset.y`` holds the index of its
first tile record (``-1``: no shadow) and ``spot_offset.z`` is 1 for a cube;
the records (:data:`LOCAL_SHADOW`) are in a storage buffer that
``common/local_shadow.wgsl`` reads.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import wgpu

from ..errors import InputError
from ..gpu.layout import Struct
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from .common import SHADOW_FORMAT, draws_for, look_at, mesh_pipeline, record_draws
from .culling import PLANE_COMBOS

log = logging.getLogger("ember")

__all__ = [
    "CUBE_SPOT_ANGLE",
    "LOCAL_SHADOW",
    "MAX_TILE",
    "NEAR_FRACTION",
    "LocalShadowAtlas",
    "ShadowPlan",
    "add_local_shadows",
    "check_atlas_size",
    "guard_texels",
    "plan_local_shadows",
]

#: One atlas tile (``LocalShadow`` in ``common/local_shadow_types.wgsl``).
LOCAL_SHADOW = Struct(
    "LocalShadow",
    [("view_proj", "mat4x4f"), ("rect", "vec4f"), ("params", "vec4f")],
    uniform=False,
    wgsl=("ember.shaders", "common/local_shadow_types.wgsl"),
)

#: Spot lights with a wider outer cone (radians) are shadowed with a cube.
CUBE_SPOT_ANGLE = math.radians(60.0)

#: Largest tile side in texels (the sun's default map): a frame with few
#: shadowed lights uses only the part of the atlas its tiles need.
MAX_TILE = 2048

#: Near plane of a tile as a fraction of its far plane.
NEAR_FRACTION = 1.0 / 400.0

#: Cube faces in the order the shader picks them (+X, -X, +Y, -Y, +Z, -Z).
_CUBE_DIRS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64
)


def guard_texels(pcf_radius: float) -> int:
    """Texels at each side of a tile beyond the face or cone it covers: the
    filter's reach (``pcf_radius`` texels) plus one for the bilinear
    footprint and one for rounding."""
    return math.ceil(pcf_radius) + 2


def check_atlas_size(shadows, gpu) -> None:
    """Refuse a ``Shadows.atlas_size`` beyond the device's largest 2D texture."""
    if shadows is None or not shadows.local_shadows:
        return
    limit = gpu.max_texture_2d
    if shadows.atlas_size > limit:
        raise InputError(
            f"Shadows.atlas_size {shadows.atlas_size} exceeds this device's largest "
            f"2D texture ({limit} on {gpu.name}); use at most {limit}"
        )


@dataclass
class ShadowPlan:
    """The frame's local shadows, computed on the CPU.

    Attributes
    ----------
    lights
        Indices (into the scene's light list) of the shadowed lights, nearest
        first.
    dropped
        Indices of the candidates beyond the budget.
    tile
        Tile side in texels.
    size
        Side of the atlas texture this frame, texels: the tiles' grid, at
        most ``Shadows.atlas_size``.
    tiles
        Per tile: ``(light index, x, y)`` of its corner in texels.
    view_projs
        Per tile: world to the tile's clip space (float64 4x4).
    seen
        Per tile: whether its frustum reaches into the camera's; the others
        (a point light's faces toward what is off-screen) are not drawn.
    records
        :data:`LOCAL_SHADOW` records, one per tile.
    first, cube
        Per scene light: its first record (-1 for none), and 1 for a cube.
    """

    lights: list[int]
    dropped: list[int]
    tile: int = 0
    size: int = 0
    tiles: list[tuple[int, int, int]] = field(default_factory=list)
    view_projs: list[np.ndarray] = field(default_factory=list)
    seen: list[bool] = field(default_factory=list)
    records: np.ndarray | None = None
    first: np.ndarray | None = None
    cube: np.ndarray | None = None


def _perspective(tan_half: float, near: float, far: float) -> np.ndarray:
    """A square perspective projection to WebGPU's clip space (depth 0 at
    ``near``, 1 at ``far``: conventional, as the sun's map)."""
    s = 1.0 / tan_half
    return np.array(
        [
            [s, 0.0, 0.0, 0.0],
            [0.0, s, 0.0, 0.0],
            [0.0, 0.0, far / (near - far), near * far / (near - far)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )


def _farthest_corner(bounds, p: np.ndarray) -> float:
    lo, hi = (np.asarray(b, np.float64) for b in bounds)
    far = np.maximum(np.abs(p - lo), np.abs(p - hi))
    return float(np.linalg.norm(far))


def _camera_planes(prep) -> np.ndarray:
    """The camera frustum's planes, normalised (rows ``a, b, c, d``: inside
    where ``a x + b y + c z + d >= 0``)."""
    planes = PLANE_COMBOS @ prep.view_proj
    norms = np.linalg.norm(planes[:, :3], axis=1)
    # A zero normal is an infinite far plane: it passes everything.
    live = norms > 1e-12
    return planes[live] / norms[live, None]


_NDC_CORNERS = np.array(
    [[x, y, z, 1.0] for x in (-1, 1) for y in (-1, 1) for z in (0, 1)], np.float64
)


def _tile_seen(unit: np.ndarray, view_proj: np.ndarray, far: float) -> bool:
    """Whether a tile's frustum may reach into the camera's: False only when
    all its corners lie beyond one camera plane (by a margin of 1% of its
    depth, for the lookup's normal offset). A surface the camera sees lies
    in the frustum of the tile it reads, so a tile that fails is never read."""
    c = _NDC_CORNERS @ np.linalg.inv(view_proj).T
    pts = c[:, :3] / c[:, 3:]
    d = pts @ unit[:, :3].T + unit[:, 3]
    return not (d < -0.01 * far).all(axis=0).any()


def _candidates(sg, prep) -> list[int]:
    """Shadow-casting local lights whose range reaches the view, nearest the
    camera first."""
    unit = _camera_planes(prep)
    cam = np.asarray(prep.camera_pos, np.float64)
    keys = []
    for i, (lt, world) in enumerate(sg.lights):
        if lt.kind not in ("spot", "point") or not lt.cast_shadows:
            continue
        if not lt.intensity * max(lt.color) > 0.0:
            continue
        p = world[:3, 3]
        if lt.range is not None:
            if ((unit[:, :3] @ p + unit[:, 3]) < -lt.range).any():
                continue
            d = max(0.0, float(np.linalg.norm(p - cam)) - lt.range)
        else:
            d = float(np.linalg.norm(p - cam))
        keys.append((d, i))
    keys.sort()
    return [i for _, i in keys]


def plan_local_shadows(sg, prep, shadows) -> ShadowPlan:
    """Choose the shadowed local lights and lay out their atlas tiles (see the
    module's notes for the rules)."""
    order = _candidates(sg, prep)
    budget = shadows.local_budget
    plan = ShadowPlan(lights=order[:budget], dropped=order[budget:])
    n_lights = len(sg.lights)
    plan.first = np.full(n_lights, -1.0, np.float32)
    plan.cube = np.zeros(n_lights, np.float32)
    if not plan.lights:
        return plan
    cubes = []
    for i in plan.lights:
        lt = sg.lights[i][0]
        cubes.append(lt.kind == "point" or lt.outer_cone_angle > CUBE_SPOT_ANGLE)
    count = sum(6 if c else 1 for c in cubes)
    grid = math.ceil(math.sqrt(count))
    tile = min(shadows.atlas_size // grid, MAX_TILE)
    size = tile * grid
    plan.tile = tile
    plan.size = size
    guard = min(guard_texels(shadows.pcf_radius), max(tile // 4, 1))
    widen = tile / max(tile - 2 * guard, 1)
    plan.records = LOCAL_SHADOW.array(count)
    unit = _camera_planes(prep)
    k = 0
    for i, is_cube in zip(plan.lights, cubes, strict=True):
        lt, world = sg.lights[i]
        p = world[:3, 3].astype(np.float64)
        far = _farthest_corner(sg.bounds, p)
        if lt.range is not None:
            far = min(far, lt.range)
        far = max(far, 1e-3)
        near = far * NEAR_FRACTION
        if is_cube:
            dirs = _CUBE_DIRS
            tan_half = widen  # tan(45 degrees) widened by the guard band
        else:
            d = -world[:3, 2].astype(np.float64)
            dirs = (d / max(np.linalg.norm(d), 1e-12))[None]
            tan_half = math.tan(lt.outer_cone_angle) * widen
        proj = _perspective(tan_half, near, far)
        texel_per_m = 2.0 * tan_half / tile
        # depth_bias texels of world depth at view depth z, in NDC, is this
        # numerator over z (d ndc / d z = near * far / ((far - near) z^2)).
        bias = shadows.depth_bias * texel_per_m * near * far / (far - near)
        plan.first[i] = k
        plan.cube[i] = 1.0 if is_cube else 0.0
        for dvec in dirs:
            vp = proj @ look_at(p, p + dvec)
            x, y = (k % grid) * tile, (k // grid) * tile
            plan.tiles.append((i, x, y))
            plan.view_projs.append(vp)
            plan.seen.append(_tile_seen(unit, vp, far))
            LOCAL_SHADOW.set_matrix(plan.records, "view_proj", vp, k)
            plan.records["rect"][k] = (x / size, y / size, tile / size, tile / size)
            plan.records["params"][k] = (
                texel_per_m,
                bias,
                shadows.normal_bias,
                shadows.pcf_radius,
            )
            k += 1
    return plan


@dataclass
class LocalShadowAtlas:
    """The frame's local-light shadow atlas (:attr:`FrameResources.local_shadows`).

    Attributes
    ----------
    texture
        ``depth32float`` handle, conventional depth (0 near each light).
    records
        The storage buffer of :data:`LOCAL_SHADOW` tile records.
    plan
        The :class:`ShadowPlan` it was drawn from.
    """

    texture: object
    records: object
    plan: ShadowPlan


class _State:
    """Buffers and bookkeeping kept with one scene upload."""

    def __init__(self, device) -> None:
        self.device = device
        self.buffers: dict[str, object] = {}
        self.written: dict[str, bytes] = {}
        self.light_data = None
        self.light_marks: bytes | None = None
        self.warned = False

    def buffer(self, name: str, data: np.ndarray):
        """A storage buffer ``name`` holding ``data`` (grown by doubling,
        written only when the bytes change)."""
        raw = np.ascontiguousarray(data).tobytes()
        buf = self.buffers.get(name)
        if buf is None or buf.size < len(raw):
            size = max(256, 1 << (len(raw) - 1).bit_length())
            buf = self.device.create_buffer(
                label=f"local-shadow-{name}",
                size=size,
                usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST,
            )
            self.buffers[name] = buf
            self.written.pop(name, None)
        if self.written.get(name) != raw:
            self.device.queue.write_buffer(buf, 0, raw)
            self.written[name] = raw
        return buf


def _mark_lights(sg, state: _State, plan: ShadowPlan) -> None:
    """Write each light's shadow record index into the light buffer when it
    changed (or the scene repacked its lights)."""
    data = sg.light_data
    marks = plan.first.tobytes() + plan.cube.tobytes()
    if state.light_data is data and state.light_marks == marks:
        return
    n = len(plan.first)
    if n:
        data["spot_offset"][:n, 1] = plan.first
        data["spot_offset"][:n, 2] = plan.cube
        sg.ctx.device.queue.write_buffer(sg.light_buffer, 0, data)
    state.light_data = data
    state.light_marks = marks


def _caster_layout(f):
    def build():
        ro = {"type": "read-only-storage"}
        return f.device.create_bind_group_layout(
            label="local-shadow-casters",
            entries=[
                {"binding": b, "visibility": wgpu.ShaderStage.VERTEX, "buffer": ro}
                for b in (0, 1)
            ],
        )

    return f.cache.get(("layout", "local-shadow-casters"), build)


def _caster_pipeline(f, *, alpha_mask: bool):
    def build():
        code = load_wgsl(
            "ember.shaders",
            "common/local_shadow_caster.wgsl",
            {"ALPHA_MASK": alpha_mask, "WRITE_NORMALS": False, "ALPHA_COVERAGE": False},
        )
        layout = f.device.create_pipeline_layout(
            label="local-shadow-casters",
            bind_group_layouts=[
                f.layouts.frame,
                f.layouts.material,
                f.layouts.instances,
                _caster_layout(f),
            ],
        )
        return mesh_pipeline(
            f,
            label="local-shadow-casters",
            module=f.cache.module(code, "local-shadow-casters"),
            layout=layout,
            vertex="vs_local_shadow",
            fragment="fs_prepass",
            targets=[],
            # Both faces cast, as for the sun: a closed mesh's back faces
            # then hold the depth, which keeps acne off lit front faces.
            double_sided=True,
            depth={
                "format": SHADOW_FORMAT,
                "depth_write_enabled": True,
                "depth_compare": "less",
                "depth_bias": 0,
                "depth_bias_slope_scale": 1.5,
            },
        )

    return f.cache.get(("local-shadow-casters", alpha_mask), build)


def _caster_lists(sg, plan: ShadowPlan, culling: bool):
    """Per tile, its draws; and the visible-instance list with each entry's tile."""
    opaque = ~sg.item_blend
    per_tile = []
    ids, owner = [], []
    offset = 0
    for t, (vp, seen) in enumerate(zip(plan.view_projs, plan.seen, strict=True)):
        mask = (sg.cull(vp, culling) & opaque) if seen else np.zeros_like(opaque)
        draws, tile_ids = draws_for(sg, mask, offset)
        per_tile.append(draws)
        ids.append(tile_ids)
        owner.append(np.full(len(tile_ids), t, np.uint32))
        offset += len(tile_ids)
    visible = np.concatenate(ids) if ids else np.zeros(0, np.uint32)
    tiles = np.concatenate(owner) if owner else np.zeros(0, np.uint32)
    return per_tile, visible.astype(np.uint32), tiles


def add_local_shadows(f) -> None:
    """The local lights' shadow atlas (see the module's notes), when the view
    has shadows; sets ``FrameResources.local_shadows`` and the frame stats
    ``local_shadows`` and ``local_shadows_dropped``."""
    r = f.resources
    sg = f.scene
    sh = f.view.shadows if f.view is not None else None
    r.local_shadows = None
    state = sg.extension("local-shadows", lambda: _State(f.device))
    if sh is None or not sh.local_shadows:
        plan = ShadowPlan(lights=[], dropped=[])
        plan.first = np.full(len(sg.lights), -1.0, np.float32)
        plan.cube = np.zeros(len(sg.lights), np.float32)
    else:
        check_atlas_size(sh, f.gpu)
        plan = plan_local_shadows(sg, f.prep, sh)
    _mark_lights(sg, state, plan)
    stats = {
        "local_shadows": len(plan.lights),
        "local_shadows_dropped": len(plan.dropped),
    }
    f.after_frame(lambda: stats)
    if plan.dropped and not state.warned:
        state.warned = True
        names = ", ".join(repr(sg.lights[i][0].name) for i in plan.dropped[:8])
        more = "" if len(plan.dropped) <= 8 else f" and {len(plan.dropped) - 8} more"
        log.warning(
            "%d shadow-casting local lights are beyond Shadows.local_budget=%d and "
            "are lit without shadows (the nearest to the camera keep theirs): "
            "%s%s; counted in the frame stats as local_shadows_dropped",
            len(plan.dropped),
            sh.local_budget,
            names,
            more,
        )
    if not plan.lights:
        return
    per_tile, visible, owner = _caster_lists(sg, plan, f.view.frustum_culling)
    records = state.buffer("records", plan.records)
    vis_buf = state.buffer(
        "visible", visible if len(visible) else np.zeros(1, np.uint32)
    )
    owner_buf = state.buffer("tiles", owner if len(owner) else np.zeros(1, np.uint32))
    size = plan.size

    def setup(b):
        t = b.create_texture(
            "local_shadow_atlas",
            TextureDesc(width=size, height=size, format=SHADOW_FORMAT),
        )
        return b.write(t)

    def execute(ctx, atlas):
        inst = f.bind_group(
            ("local-shadow-instances", sg, vis_buf),
            lambda: f.device.create_bind_group(
                label="local-shadow-instances",
                layout=f.layouts.instances,
                entries=[
                    {"binding": 0, "resource": {"buffer": sg.instance_buffer}},
                    {"binding": 1, "resource": {"buffer": vis_buf}},
                ],
            ),
        )
        casters = f.bind_group(
            ("local-shadow-casters", owner_buf, records),
            lambda: f.device.create_bind_group(
                label="local-shadow-casters",
                layout=_caster_layout(f),
                entries=[
                    {"binding": 0, "resource": {"buffer": owner_buf}},
                    {"binding": 1, "resource": {"buffer": records}},
                ],
            ),
        )
        rp = ctx.begin_render_pass(
            color_attachments=[],
            depth_stencil_attachment={
                "view": ctx.view(atlas),
                "depth_clear_value": 1.0,
                "depth_load_op": "clear",
                "depth_store_op": "store",
            },
        )
        rp.set_bind_group(0, f.frame_bind_group())
        rp.set_bind_group(3, casters)
        tile = plan.tile
        for (_, x, y), draws in zip(plan.tiles, per_tile, strict=True):
            if not draws:
                continue
            rp.set_viewport(x, y, tile, tile, 0.0, 1.0)
            rp.set_scissor_rect(x, y, tile, tile)
            record_draws(
                rp,
                sg,
                draws,
                lambda bt: _caster_pipeline(f, alpha_mask=bt.alpha_mask),
                instances=inst,
            )
        rp.end()

    tex = f.add_pass("local_shadow_atlas", setup, execute)
    r.local_shadows = LocalShadowAtlas(tex, records, plan)
