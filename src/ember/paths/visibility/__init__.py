"""Visibility-buffer path: rasterize triangle IDs, then shade each pixel once.

1. **Visibility** — the opaque and alpha-masked batches are drawn into an ID
   target and a reversed-Z depth buffer. A pixel's ID packs the visible-instance
   slot (the draw's ``instance_index``, which indexes the visible list) and the
   triangle within its batch into one ``r32uint``; the split between the two is
   chosen per scene from its largest triangle count and its instance capacity
   (:func:`id_layout`). When both do not fit in 32 bits the target is
   ``rg32uint``, one word each. The triangle comes from
   ``@builtin(primitive_index)`` where the device has ``primitive-index``;
   elsewhere the draws read an identity index buffer and pull their vertices
   from the pool, so that ``vertex_index`` gives the triangle.
2. **Classification** — a compute pass lists, for every material, the 16x16
   screen tiles that show it, with the indirect draw arguments that shade them
   (six vertices per tile, addressed by ``vertex_index``, so that the draws
   need no ``indirect-first-instance``).
3. **Resolve** — each material draws its tiles with its own material bind
   group (WGSL has no bindless texture arrays); a fragment of another material
   is discarded. A fragment fetches its instance and triangle, rebuilds the
   barycentrics and their screen-space derivatives analytically, evaluates the
   glTF material with explicit gradients (the shared material bind groups and
   the same shader filtering as every path, ``texture_grad`` in
   ``common/mesh.wgsl``) and shades with the same BRDF, shadow, ambient and
   cluster light lists as every path, then the sky fills the pixels that hold
   no ID.

Transparent surfaces are shaded forward afterwards over the visibility depth.
At 4 bytes of ID and 4 of depth a pixel costs 8 bytes, against about 20 for a
G-buffer (:func:`visibility_bytes_per_pixel`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import wgpu

from ...errors import InputError
from ...gpu.layout import Struct
from ...gpu.shaders import load_wgsl
from ...graph import BufferDesc, TextureDesc
from ...graph.resources import FORMAT_BYTES
from ...scene.model import Scene
from .. import RenderPath
from ...frame.passes import fullscreen_pipeline
from ..common import (
    DEPTH_FORMAT,
    HDR_FORMAT,
    depth_test,
    record_geometry_pass,
    mesh_pipeline,
    shading_key,
    shading_variant,
)
from ..lightgrid import grid_bind_group, grid_layout
from ..lightgrid.clusters import add_cluster_culling
from ..scene_gpu import VERTEX_BUFFERS, SceneGpu
from ..stages import add_mesh_normals

__all__ = [
    "PATH",
    "TILE",
    "IdLayout",
    "id_layout",
    "pack_ids",
    "scene_id_layout",
    "unpack_ids",
    "visibility_bytes_per_pixel",
]

#: Side of a classification tile in pixels.
TILE = 16

_PKG = "ember.paths.visibility"
_DEPTH_BYTES = FORMAT_BYTES[DEPTH_FORMAT]


# -- ID layout -------------------------------------------------------------------


@dataclass(frozen=True)
class IdLayout:
    """How one pixel's visibility ID is stored.

    Attributes
    ----------
    triangle_bits
        Low bits of a packed ID that hold the triangle within its batch, 1-31
        (unused when ``wide``).
    wide
        True when the slot and the triangle do not fit one 32-bit word together:
        the target is then ``rg32uint`` with one word each.
    """

    triangle_bits: int
    wide: bool = False

    @property
    def slot_bits(self) -> int:
        """Bits that hold ``slot + 1`` (0 marks a pixel where nothing was drawn)."""
        return 32 if self.wide else 32 - self.triangle_bits

    @property
    def format(self) -> str:
        """Texture format of the ID target."""
        return "rg32uint" if self.wide else "r32uint"

    @property
    def id_bytes(self) -> int:
        """Bytes of ID per pixel."""
        return FORMAT_BYTES[self.format]

    @property
    def bytes_per_pixel(self) -> int:
        """Bytes per pixel of the visibility pass: ID plus depth."""
        return self.id_bytes + _DEPTH_BYTES

    def params(self) -> tuple[int, int]:
        """The ``ids.xy`` words of ``VisParams`` in ``geometry.wgsl``."""
        return self.triangle_bits, int(self.wide)


def id_layout(instances: int, max_triangles: int) -> IdLayout:
    """The ID layout for a scene of ``instances`` visible-list slots whose
    largest batch has ``max_triangles`` triangles.

    The triangle takes the fewest bits that count ``max_triangles`` values and
    ``slot + 1`` the rest; when ``instances`` does not fit those, the layout is
    wide (``rg32uint``).

    Raises
    ------
    InputError
        For a negative count, or more than 2**32 - 1 of either.
    """
    for name, v in (("instances", instances), ("max_triangles", max_triangles)):
        if v < 0 or v > 0xFFFFFFFF:
            raise InputError(f"id_layout: {name} must be in [0, 2**32 - 1], got {v}")
    tri_bits = max(1, (max(int(max_triangles), 1) - 1).bit_length())
    if tri_bits <= 31 and int(instances) <= (1 << (32 - tri_bits)) - 1:
        return IdLayout(tri_bits, False)
    return IdLayout(min(tri_bits, 31), True)


def pack_ids(slot, triangle, layout: IdLayout) -> np.ndarray:
    """IDs as the visibility pass writes them: ``(..., 2)`` uint32 words (the
    second is 0 for a packed layout). Mirrors ``pack_id`` in ``geometry.wgsl``."""
    s = np.asarray(slot, np.uint64) + 1
    t = np.asarray(triangle, np.uint64)
    s, t = np.broadcast_arrays(s, t)
    out = np.zeros((*s.shape, 2), np.uint32)
    if layout.wide:
        out[..., 0] = s
        out[..., 1] = t
    else:
        out[..., 0] = (s << np.uint64(layout.triangle_bits)) | t
    return out


def unpack_ids(words, layout: IdLayout) -> tuple[np.ndarray, np.ndarray]:
    """``(slot, triangle)`` from ``(..., 2)`` (or packed ``(...)``) uint32 IDs;
    the slot is -1 where nothing was drawn. Mirrors ``unpack_id``."""
    w = np.asarray(words, np.uint32)
    if w.ndim == 0 or w.shape[-1] != 2 or (not layout.wide and w.ndim == 1):
        w = np.stack([w, np.zeros_like(w)], axis=-1)
    w0 = w[..., 0].astype(np.int64)
    if layout.wide:
        slot, tri = w0 - 1, w[..., 1].astype(np.int64)
    else:
        slot = (w0 >> layout.triangle_bits) - 1
        tri = w0 & ((1 << layout.triangle_bits) - 1)
    empty = w0 == 0
    return np.where(empty, -1, slot), np.where(empty, 0, tri)


def scene_id_layout(scene: SceneGpu | Scene) -> IdLayout:
    """The ID layout of a scene (uploaded or not): its instance capacity is the
    number of scene items (primitive instances), its triangle count the largest
    primitive's."""
    if isinstance(scene, SceneGpu):
        tris = max((b.index_count // 3 for b in scene.batches), default=1)
        return id_layout(scene.n_items, tris)
    if isinstance(scene, Scene):
        items, tris = 0, 1
        for _node, mesh, _world in scene.mesh_instances():
            for prim in mesh.primitives:
                items += 1
                tris = max(tris, len(prim.indices) // 3)
        return id_layout(items, tris)
    raise InputError(f"scene_id_layout: expected a Scene or SceneGpu, got {scene!r}")


def visibility_bytes_per_pixel(ctx_or_scene=None) -> int:
    """Bytes per pixel of the visibility pass (ID target plus depth).

    Parameters
    ----------
    ctx_or_scene
        A :class:`~ember.scene.model.Scene` or an uploaded scene: its own ID
        layout (8 bytes packed, 12 wide). Anything else (a GPU context, a
        renderer, None): the packed layout every scene of fewer than about
        2**32 / triangles-per-primitive instances gets, 8 bytes.
    """
    if isinstance(ctx_or_scene, (Scene, SceneGpu)):
        return scene_id_layout(ctx_or_scene).bytes_per_pixel
    return IdLayout(16).bytes_per_pixel


# -- per-scene GPU data ----------------------------------------------------------


def _use_primitive_index(f) -> bool:
    return "primitive-index" in f.gpu.features


class _SceneData:
    """What the visibility passes add to one uploaded scene."""

    def __init__(self, f, sg: SceneGpu) -> None:
        dev = f.device
        self.layout = scene_id_layout(sg)
        self.n_materials = len(sg.materials)
        # Opaque materials are the only ones the resolve draws.
        self.materials = sorted({b.material_index for b in sg.batches if not b.blend})
        self.mask_words = max(1, (self.n_materials + 31) // 32)
        info = np.zeros((max(sg.n_items, 1), 4), np.uint32)
        for i, bi in enumerate(sg.item_batch):
            b = sg.batches[int(bi)]
            info[i] = (
                b.first_index,
                b.base_vertex,
                b.material_index,
                int(b.double_sided) | (int(b.alpha_mask) << 1),
            )
        self.item_info = dev.create_buffer_with_data(
            label="visibility-items", data=info, usage=wgpu.BufferUsage.STORAGE
        )
        self.params = f.services.uniform_buffer("visibility-params", VIS_PARAMS.size)
        self.index_buffer = sg.index_buffer
        self.draw_scene = sg
        if not _use_primitive_index(f):
            # The identity index buffer turns each indexed draw into a walk over
            # its own index range: vertex_index = pool position + base vertex.
            n = max(int(sg.index_buffer.size) // 4, 3)
            self.draw_scene = _WithIndices(
                sg,
                dev.create_buffer_with_data(
                    label="visibility-identity-indices",
                    data=np.arange(n, dtype=np.uint32),
                    usage=wgpu.BufferUsage.INDEX,
                ),
            )
        self.geometry_group = dev.create_bind_group(
            label="visibility-geometry",
            layout=_geometry_layout(f),
            entries=[
                {"binding": 2, "resource": {"buffer": sg.vertex_buffer}},
                {"binding": 3, "resource": {"buffer": sg.index_buffer}},
                {"binding": 4, "resource": {"buffer": self.item_info}},
                {"binding": 7, "resource": {"buffer": self.params}},
            ],
        )


class _WithIndices:
    """A scene seen through another index buffer (the vertex-pulling draws)."""

    def __init__(self, sg: SceneGpu, index_buffer) -> None:
        self._sg = sg
        self.index_buffer = index_buffer

    def __getattr__(self, name):
        return getattr(self._sg, name)


def _scene_data(f, sg: SceneGpu) -> _SceneData:
    return sg.extension("visibility", lambda: _SceneData(f, sg))


#: ``VisParams`` of ``geometry.wgsl``.
VIS_PARAMS = Struct(
    "VisParams", [("ids", "vec4u"), ("size", "vec4u")], wgsl=(_PKG, "geometry.wgsl")
)


def _frame_params(data: _SceneData, width: int, height: int) -> np.ndarray:
    tiles_x = -(-width // TILE)
    tiles_y = -(-height // TILE)
    tri_bits, wide = data.layout.params()
    return VIS_PARAMS.pack(
        ids=(tri_bits, wide, tiles_x, tiles_x * tiles_y),
        size=(width, height, TILE, data.n_materials),
    )


# -- layouts and pipelines -------------------------------------------------------


def _buffer_entry(binding: int, visibility: int, kind: str = "read-only-storage"):
    return {"binding": binding, "visibility": visibility, "buffer": {"type": kind}}


def _uint_texture_entry(binding: int, visibility: int):
    return {
        "binding": binding,
        "visibility": visibility,
        "texture": {"sample_type": "uint", "view_dimension": "2d"},
    }


def _geometry_layout(f):
    """Group 3 of the visibility pass: geometry pool, item table, parameters."""

    def build():
        v = wgpu.ShaderStage.VERTEX
        return f.device.create_bind_group_layout(
            label="visibility-geometry",
            entries=[
                _buffer_entry(2, v),
                _buffer_entry(3, v),
                _buffer_entry(4, v),
                _buffer_entry(7, v | wgpu.ShaderStage.FRAGMENT, "uniform"),
            ],
        )

    return f.cache.get(("layout", "visibility-geometry"), build)


def _classify_layout(f):
    def build():
        c = wgpu.ShaderStage.COMPUTE
        return f.device.create_bind_group_layout(
            label="visibility-classify",
            entries=[
                _uint_texture_entry(1, c),
                _buffer_entry(4, c),
                _buffer_entry(5, c, "storage"),
                _buffer_entry(6, c, "storage"),
                _buffer_entry(7, c, "uniform"),
                _buffer_entry(8, c),
            ],
        )

    return f.cache.get(("layout", "visibility-classify"), build)


def _resolve_layout(f):
    """Group 2 of the resolve: instances, geometry, tile lists, IDs, parameters."""

    def build():
        frag = wgpu.ShaderStage.FRAGMENT
        v = wgpu.ShaderStage.VERTEX
        return f.device.create_bind_group_layout(
            label="visibility-resolve",
            entries=[
                *[_buffer_entry(b, frag) for b in (0, 1, 2, 3, 4)],
                _buffer_entry(5, v),
                _uint_texture_entry(6, frag),
                _buffer_entry(7, v | frag, "uniform"),
            ],
        )

    return f.cache.get(("layout", "visibility-resolve"), build)


def visibility_pipeline(
    f, *, alpha_mask: bool, double_sided: bool, wide: bool, primitive_index: bool
):
    """The ID pipeline of the visibility pass for one batch kind."""
    key = ("visibility", alpha_mask, double_sided, wide, primitive_index)

    def build():
        code = load_wgsl(
            _PKG,
            "visibility.wgsl",
            {
                "PRIMITIVE_INDEX": primitive_index,
                "ALPHA_MASK": alpha_mask,
                "WIDE_IDS": wide,
                "ID_TYPE": "vec2u" if wide else "u32",
                "GEOMETRY_GROUP": 3,
            },
        )
        mod = f.cache.module(code, "visibility")
        fmt = "rg32uint" if wide else "r32uint"
        layout = f.cache.get(
            ("layout", "visibility-pass"),
            lambda: f.device.create_pipeline_layout(
                label="visibility-pass",
                bind_group_layouts=[
                    f.layouts.frame,
                    f.layouts.material,
                    f.layouts.instances,
                    _geometry_layout(f),
                ],
            ),
        )
        return mesh_pipeline(
            f,
            label="visibility-ids",
            module=mod,
            layout=layout,
            vertex="vs_vis",
            buffers=VERTEX_BUFFERS if primitive_index else [],
            fragment="fs_vis",
            targets=[fmt],
            double_sided=double_sided,
            depth=depth_test("greater", write=True),
        )

    return f.cache.get(key, build)


def _classify_pipelines(f, mask_words: int):
    """The clearing and the classifying compute pipelines."""

    def build():
        code = load_wgsl(
            _PKG,
            "classify.wgsl",
            {"TILE": TILE, "MASK_WORDS": mask_words, "GEOMETRY_GROUP": 0},
        )
        mod = f.cache.module(code, "visibility-classify")
        dev = f.device
        layout = dev.create_pipeline_layout(
            label="visibility-classify", bind_group_layouts=[_classify_layout(f)]
        )
        return tuple(
            dev.create_compute_pipeline(
                label=f"visibility-{name}",
                layout=layout,
                compute={"module": mod, "entry_point": f"cs_{name}"},
            )
            for name in ("clear", "classify")
        )

    return f.cache.get(("visibility-classify", mask_words), build)


def _resolve_pipeline(f, clearcoat: bool):
    """The resolve of the materials with a coat (``clearcoat``) or without."""
    return fullscreen_pipeline(
        f,
        shading_key(f.view, clearcoat),
        code=lambda: load_wgsl(
            _PKG,
            "resolve.wgsl",
            {
                "ALPHA_MASK": False,
                "GEOMETRY_GROUP": 2,
                **shading_variant(f.view, clearcoat),
            },
        ),
        label="visibility-resolve",
        layout=[
            f.layouts.frame_lit,
            f.layouts.material,
            _resolve_layout(f),
            grid_layout(f),
        ],
        vertex="vs_tile",
        entry="fs_resolve",
        targets=[HDR_FORMAT],
        # Tiles lie on the far plane (0): covered pixels pass, sky fails.
        depth=depth_test("less"),
    )


# -- passes ----------------------------------------------------------------------


def add_visibility_pass(f) -> None:
    """Draw the opaque batches' IDs and depth into ``f.resources.visibility``
    and ``f.resources.depth``."""
    sg = f.scene
    data = _scene_data(f, sg)
    lay = data.layout
    w, h = f.size
    prim = _use_primitive_index(f)

    def setup(b):
        f.read_draw_lists(b)
        ids = b.write(
            b.create_texture(
                "visibility_ids", TextureDesc(width=w, height=h, format=lay.format)
            )
        )
        depth = b.write(
            b.create_texture(
                "depth", TextureDesc(width=w, height=h, format=DEPTH_FORMAT)
            )
        )
        return ids, depth

    def execute(ctx, res):
        ids, depth = res
        record_geometry_pass(
            f,
            ctx,
            depth,
            [
                {
                    "view": ctx.view(ids),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0, 0, 0, 0),
                }
            ],
            lambda bt: visibility_pipeline(
                f,
                alpha_mask=bt.alpha_mask,
                double_sided=bt.double_sided,
                wide=lay.wide,
                primitive_index=prim,
            ),
            key=("visibility", lay.wide, prim),
            color_formats=[lay.format],
            bind3=data.geometry_group,
            scene=data.draw_scene,
        )

    ids, depth = f.add_pass("visibility", setup, execute)
    f.resources.visibility = ids
    f.resources.depth = depth


def add_classify_pass(f, ids):
    """Per material, the tiles that show it and their indirect draw arguments;
    returns ``(tile_lists, material_draws)`` buffer handles."""
    sg = f.scene
    data = _scene_data(f, sg)
    w, h = f.size
    tiles_x, tiles_y = -(-w // TILE), -(-h // TILE)
    n_mat = max(data.n_materials, 1)
    list_bytes = 4 * n_mat * tiles_x * tiles_y
    limit = int(f.gpu.limits.get("max-storage-buffer-binding-size", 1 << 27))
    if list_bytes > limit:
        raise InputError(
            f"visibility path: {data.n_materials} materials x {tiles_x * tiles_y} "
            f"tiles of {TILE} px need {list_bytes:,} bytes of tile lists, beyond "
            f"this device's storage-buffer limit of {limit:,}; render smaller or "
            "use another View.path"
        )
    f.uniform("visibility-params", _frame_params(data, w, h))

    def setup(b):
        b.sample(ids)
        f.read_draw_lists(b)
        lists = b.write(
            b.create_buffer("visibility_tile_lists", BufferDesc(size=list_bytes)),
            "storage",
        )
        draws = b.create_buffer(
            "visibility_material_draws", BufferDesc(size=16 * n_mat)
        )
        draws = b.write(draws, "storage")
        return lists, draws

    def execute(ctx, res):
        lists, draws = res
        lbuf, dbuf = ctx.buffer(lists), ctx.buffer(draws)
        ids_view = ctx.view(ids)
        group = f.bind_group(
            ("visibility-classify", sg, lbuf, dbuf, ids_view),
            lambda: f.device.create_bind_group(
                label="visibility-classify",
                layout=_classify_layout(f),
                entries=[
                    {"binding": 1, "resource": ids_view},
                    {"binding": 4, "resource": {"buffer": data.item_info}},
                    {"binding": 5, "resource": {"buffer": lbuf}},
                    {"binding": 6, "resource": {"buffer": dbuf}},
                    {"binding": 7, "resource": {"buffer": data.params}},
                    {"binding": 8, "resource": {"buffer": sg.visible_buffer}},
                ],
            ),
        )
        clear, classify = _classify_pipelines(f, data.mask_words)
        cp = ctx.begin_compute_pass()
        cp.set_bind_group(0, group)
        cp.set_pipeline(clear)
        cp.dispatch_workgroups(-(-4 * n_mat // 64))
        cp.set_pipeline(classify)
        cp.dispatch_workgroups(tiles_x, tiles_y)
        cp.end()

    return f.add_pass("visibility_classify", setup, execute, kind="compute")


def add_resolve_pass(f, tiles) -> None:
    """Shade every covered pixel from its ID, material by material, with the
    frame's cluster lists, into a new ``f.resources.hdr``."""
    sg = f.scene
    r = f.resources
    data = _scene_data(f, sg)
    w, h = f.size
    lists, draws = tiles
    ids, depth, grid = r.visibility, r.depth, r.light_grid

    def setup(b):
        hdr = b.write(
            b.create_texture(
                "hdr_color", TextureDesc(width=w, height=h, format=HDR_FORMAT)
            )
        )
        b.read(depth, "attachment")
        b.sample(ids)
        b.read(lists, "storage")
        b.read(draws, "indirect")
        f.read_draw_lists(b)
        f.read_lighting_inputs(b)
        for g in grid.reads:
            b.read(g, "storage")
        return hdr

    def execute(ctx, hdr):
        lit = f.lit_bind_group(ctx)
        lbuf, dbuf = ctx.buffer(lists), ctx.buffer(draws)
        ids_view = ctx.view(ids)
        g2 = f.bind_group(
            ("visibility-resolve", sg, lbuf, ids_view),
            lambda: f.device.create_bind_group(
                label="visibility-resolve",
                layout=_resolve_layout(f),
                entries=[
                    {"binding": 0, "resource": {"buffer": sg.instance_buffer}},
                    {"binding": 1, "resource": {"buffer": sg.visible_buffer}},
                    {"binding": 2, "resource": {"buffer": sg.vertex_buffer}},
                    {"binding": 3, "resource": {"buffer": sg.index_buffer}},
                    {"binding": 4, "resource": {"buffer": data.item_info}},
                    {"binding": 5, "resource": {"buffer": lbuf}},
                    {"binding": 6, "resource": ids_view},
                    {"binding": 7, "resource": {"buffer": data.params}},
                ],
            ),
        )
        g3 = grid_bind_group(f, ctx, grid)
        groups = tuple(sg.material_bind_groups)

        def build_bundle():
            enc = f.device.create_render_bundle_encoder(
                label="bundle-visibility-resolve",
                color_formats=[HDR_FORMAT],
                depth_stencil_format=DEPTH_FORMAT,
                depth_read_only=True,
                stencil_read_only=True,
            )
            enc.set_bind_group(0, lit)
            enc.set_bind_group(2, g2)
            enc.set_bind_group(3, g3)
            last = None
            coats = {b.material_index for b in sg.batches if b.clearcoat}
            for m in data.materials:
                coated = m in coats
                if coated is not last:
                    enc.set_pipeline(_resolve_pipeline(f, coated))
                    last = coated
                enc.set_bind_group(1, groups[m])
                enc.draw_indirect(dbuf, 16 * m)
            return enc.finish()

        bundle = f.bind_group(
            ("bundle", "visibility-resolve", sg, dbuf, lit, g2, g3, groups),
            build_bundle,
        )
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": ctx.view(hdr),
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0, 0, 0, 1),
                }
            ],
            depth_stencil_attachment={"view": ctx.view(depth), "depth_read_only": True},
        )
        rp.execute_bundles([bundle])
        rp.end()

    r.hdr = f.add_pass("visibility_resolve", setup, execute)


def add_geometry(f) -> None:
    """The ID target and depth, and normals drawn against that depth (when
    something reads them)."""
    add_visibility_pass(f)
    add_mesh_normals(f)


def add_lighting(f) -> None:
    """Classify the tiles per material, assign the lights to clusters, then
    resolve every pixel."""
    tiles = add_classify_pass(f, f.resources.visibility)
    f.resources.light_grid = add_cluster_culling(f)
    add_resolve_pass(f, tiles)


PATH = RenderPath("visibility", add_geometry, add_lighting)
