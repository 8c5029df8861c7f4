"""The scene on the GPU, shared by every rendering path.

One vertex and one index buffer hold every primitive; one storage buffer holds
every instance transform; each material has one bind group. Primitives that
several nodes reference are drawn instanced. Per frame only two small things
change: the frame uniforms and the list of visible instances (frustum culled
on the CPU with numpy, grouped per draw), each written in one call.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import wgpu

from ..gpu.context import GpuContext
from ..scene.model import Light, Material, Scene, Texture
from .culling import PLANE_COMBOS

log = logging.getLogger("ember")

VERTEX_STRIDE = 48  # position 12 + normal 12 + tangent 16 + uv 8
INSTANCE_FLOATS = 28  # mat4 + 3 x vec4 normal-matrix rows
LIGHT_FLOATS = 16

VERTEX_BUFFERS = [
    {
        "array_stride": VERTEX_STRIDE,
        "step_mode": "vertex",
        "attributes": [
            {"format": "float32x3", "offset": 0, "shader_location": 0},
            {"format": "float32x3", "offset": 12, "shader_location": 1},
            {"format": "float32x4", "offset": 24, "shader_location": 2},
            {"format": "float32x2", "offset": 40, "shader_location": 3},
        ],
    }
]

KIND_CODE = {"directional": 0, "point": 1, "spot": 2}


@dataclass
class Batch:
    """Instances of one primitive (so one material) drawn in one call."""

    index_count: int
    first_index: int
    base_vertex: int
    material_index: int
    alpha_mask: bool
    double_sided: bool
    blend: bool


def _srgb_to_linear(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(x: np.ndarray) -> np.ndarray:
    return np.where(x <= 0.0031308, x * 12.92, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def mip_chain(image: np.ndarray, srgb: bool) -> list[np.ndarray]:
    """Box-filtered mip levels down to 1x1; sRGB images are averaged in linear light."""
    levels = [image]
    cur = image.astype(np.float32) / 255.0
    if srgb:
        cur[..., :3] = _srgb_to_linear(cur[..., :3])
    while cur.shape[0] > 1 or cur.shape[1] > 1:
        h, w = cur.shape[:2]
        if h > 1:
            cur = cur[: h - h % 2]
            cur = 0.5 * (cur[0::2] + cur[1::2])
        if w > 1:
            cur = cur[:, : w - w % 2]
            cur = 0.5 * (cur[:, 0::2] + cur[:, 1::2])
        out = cur.copy()
        if srgb:
            out[..., :3] = _linear_to_srgb(out[..., :3])
        levels.append(np.clip(out * 255.0 + 0.5, 0, 255).astype(np.uint8))
    return levels


class GpuTextures:
    """Uploaded textures and samplers, shared between scenes on one device."""

    def __init__(self, ctx: GpuContext) -> None:
        self.ctx = ctx
        self._textures: dict[tuple[int, bool], object] = {}
        self._samplers: dict[tuple, object] = {}
        self.defaults: dict[str, object] = {}
        for name, rgba, srgb in (
            ("white_srgb", (255, 255, 255, 255), True),
            ("white", (255, 255, 255, 255), False),
            ("normal", (128, 128, 255, 255), False),
        ):
            img = np.array(rgba, np.uint8).reshape(1, 1, 4)
            self.defaults[name] = self._upload(img, srgb, f"default-{name}")
        self.default_sampler = self.sampler(
            ("repeat", "repeat", "linear", "linear", None)
        )

    def _upload(self, image: np.ndarray, srgb: bool, label: str, mips: bool = False):
        dev = self.ctx.device
        limit = self.ctx.max_texture_2d
        if max(image.shape[:2]) > limit:
            # Larger than the device can hold: halve until it fits, and say so.
            h0, w0 = image.shape[:2]
            while max(image.shape[:2]) > limit:
                image = mip_chain(image, srgb)[1]
            log.warning(
                "texture %r is %dx%d, beyond this device's %d limit: using %dx%d",
                label,
                w0,
                h0,
                limit,
                image.shape[1],
                image.shape[0],
            )
        levels = mip_chain(image, srgb) if mips else [image]
        h, w = image.shape[:2]
        tex = dev.create_texture(
            label=label,
            size=(w, h, 1),
            format="rgba8unorm-srgb" if srgb else "rgba8unorm",
            usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
            mip_level_count=len(levels),
        )
        for lvl, img in enumerate(levels):
            lh, lw = img.shape[:2]
            dev.queue.write_texture(
                {"texture": tex, "mip_level": lvl, "origin": (0, 0, 0)},
                np.ascontiguousarray(img),
                {"offset": 0, "bytes_per_row": lw * 4, "rows_per_image": lh},
                (lw, lh, 1),
            )
        return tex.create_view()

    def begin_scene(self) -> None:
        """Start tracking which textures the next scene upload uses."""
        self._used: set = set()

    def end_scene(self) -> None:
        """Release the textures the last uploaded scene no longer uses, so a
        renderer that moves from scene to scene does not keep them all."""
        used = getattr(self, "_used", None)
        if used is None:
            return
        for key in [k for k in self._textures if k not in used]:
            del self._textures[key]
        self._used = None

    def view(self, texture: Texture):
        """The GPU view of ``texture`` (uploaded with mips on first use)."""
        key = (texture.id, texture.srgb)
        if getattr(self, "_used", None) is not None:
            self._used.add(key)
        v = self._textures.get(key)
        if v is None:
            mips = texture.sampler.mipmap_filter is not None
            v = self._upload(
                texture.image, texture.srgb, texture.name or "texture", mips
            )
            self._textures[key] = v
        return v

    def sampler(self, key: tuple):
        """A sampler for ``(wrap_s, wrap_t, mag, min, mipmap)``."""
        s = self._samplers.get(key)
        if s is None:
            ws, wt, mag, mn, mip = key
            aniso = 8 if (mag == mn == "linear" and mip == "linear") else 1
            s = self.ctx.device.create_sampler(
                address_mode_u=ws,
                address_mode_v=wt,
                mag_filter=mag,
                min_filter=mn,
                mipmap_filter=mip or "nearest",
                lod_max_clamp=32.0 if mip else 0.0,
                max_anisotropy=aniso,
            )
            self._samplers[key] = s
        return s


class Layouts:
    """Bind group layouts shared by every path's mesh pipelines."""

    def __init__(self, ctx: GpuContext) -> None:
        dev = ctx.device
        vf = wgpu.ShaderStage.VERTEX | wgpu.ShaderStage.FRAGMENT
        vfc = vf | wgpu.ShaderStage.COMPUTE
        frame_entries = [
            {"binding": 0, "visibility": vfc, "buffer": {"type": "uniform"}},
            {"binding": 1, "visibility": vfc, "buffer": {"type": "read-only-storage"}},
        ]
        self.frame = dev.create_bind_group_layout(label="frame", entries=frame_entries)
        self.frame_lit = dev.create_bind_group_layout(
            label="frame-lit",
            entries=[
                *frame_entries,
                {
                    "binding": 2,
                    "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                    "texture": {"sample_type": "depth", "view_dimension": "2d"},
                },
                {
                    "binding": 3,
                    "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                    "sampler": {"type": "comparison"},
                },
            ],
        )
        mat = [{"binding": 0, "visibility": vf, "buffer": {"type": "uniform"}}]
        for b in range(1, 6):
            mat.append(
                {
                    "binding": b,
                    "visibility": wgpu.ShaderStage.FRAGMENT,
                    "texture": {"sample_type": "float", "view_dimension": "2d"},
                }
            )
        for b in range(6, 11):
            mat.append(
                {
                    "binding": b,
                    "visibility": wgpu.ShaderStage.FRAGMENT,
                    "sampler": {"type": "filtering"},
                }
            )
        self.material = dev.create_bind_group_layout(label="material", entries=mat)
        self.instances = dev.create_bind_group_layout(
            label="instances",
            entries=[
                {
                    "binding": 0,
                    "visibility": wgpu.ShaderStage.VERTEX,
                    "buffer": {"type": "read-only-storage"},
                },
                {
                    "binding": 1,
                    "visibility": wgpu.ShaderStage.VERTEX,
                    "buffer": {"type": "read-only-storage"},
                },
            ],
        )
        self.mesh_basic = dev.create_pipeline_layout(
            label="mesh-basic",
            bind_group_layouts=[self.frame, self.material, self.instances],
        )
        self.mesh_lit = dev.create_pipeline_layout(
            label="mesh-lit",
            bind_group_layouts=[self.frame_lit, self.material, self.instances],
        )
        self.sky = dev.create_pipeline_layout(
            label="sky", bind_group_layouts=[self.frame_lit]
        )


def material_uniforms(m: Material) -> np.ndarray:
    """The MaterialUniforms block of ``common/mesh.wgsl`` for ``m``."""
    u = np.zeros(16, np.float32)
    u[0:4] = m.base_color_factor
    u[4:7] = np.asarray(m.emissive_factor) * m.emissive_strength
    u[8] = m.metallic_factor
    u[9] = m.roughness_factor
    # Without a normal map the scale is 0, so the flat default texel (128/255)
    # cannot tilt the normal.
    u[10] = m.normal_texture.scale if m.normal_texture else 0.0
    u[11] = m.occlusion_texture.scale if m.occlusion_texture else 0.0
    u[12] = m.alpha_cutoff
    u[13] = 1.0 if m.alpha_mode == "BLEND" else 0.0
    u[14] = 1.0 if m.double_sided else 0.0
    return u


def pack_lights(lights: list[tuple[Light, np.ndarray]]) -> np.ndarray:
    """The ``Light`` array of ``common/frame.wgsl`` (at least one element)."""
    out = np.zeros((max(len(lights), 1), LIGHT_FLOATS), np.float32)
    for i, (light, world) in enumerate(lights):
        pos = world[:3, 3]
        d = -world[:3, 2]
        d = d / max(np.linalg.norm(d), 1e-12)
        out[i, 0:3] = pos
        out[i, 3] = light.range or 0.0
        out[i, 4:7] = np.asarray(light.color) * light.intensity
        out[i, 7] = KIND_CODE[light.kind]
        out[i, 8:11] = d
        if light.kind == "spot":
            # KHR_lights_punctual's angular attenuation as a scale and offset.
            cos_outer = np.cos(light.outer_cone_angle)
            cos_inner = np.cos(light.inner_cone_angle)
            scale = 1.0 / max(1e-4, cos_inner - cos_outer)
            out[i, 11] = scale
            out[i, 12] = -cos_outer * scale
    return out


class SceneGpu:
    """Everything a path needs to draw one scene version.

    Rebuilt when ``scene.version`` changes; steady-state frames only write the
    visible-instance list and the uniforms.
    """

    def __init__(
        self,
        ctx: GpuContext,
        scene: Scene,
        textures: GpuTextures,
        layouts: Layouts,
        *,
        default_lights: bool = True,
    ) -> None:
        self.ctx = ctx
        self.scene = scene
        self.version = scene.version
        dev = ctx.device
        items = []  # (primitive, world)
        for _node, mesh, world in scene.mesh_instances():
            for prim in mesh.primitives:
                items.append((prim, world))

        # A world transform with a negative determinant mirrors the mesh and so
        # reverses its triangles' winding (glTF 2.0, 3.7.4). Such instances get
        # their own batch whose index range holds the triangles reversed, so every
        # pipeline keeps one front-face rule.
        item_mirrored = [bool(np.linalg.det(w[:3, :3]) < 0) for _, w in items]

        # Geometry pool: each distinct primitive's vertices once; its indices once
        # per winding in use.
        batch_index: dict[tuple[int, bool], int] = {}
        keys: list[tuple] = []
        for (prim, _), mirrored in zip(items, item_mirrored, strict=True):
            key = (prim.id, mirrored)
            if key not in batch_index:
                batch_index[key] = len(keys)
                keys.append((prim, mirrored))
        prims = list({p.id: p for p, _ in keys}.values())
        vcount = sum(len(p.positions) for p in prims)
        icount = sum(len(p.indices) for p, _ in keys)
        verts = np.zeros((max(vcount, 1), 12), np.float32)
        idx = np.zeros(max(icount, 3), np.uint32)
        self.batches: list[Batch] = []
        materials: dict[int, int] = {}
        self.materials: list[Material] = []
        base_vertex: dict[int, int] = {}
        vo = 0
        for p in prims:
            n = len(p.positions)
            verts[vo : vo + n, 0:3] = p.positions
            verts[vo : vo + n, 3:6] = p.normals
            verts[vo : vo + n, 6:10] = p.tangents
            verts[vo : vo + n, 10:12] = p.uvs
            base_vertex[p.id] = vo
            vo += n
        io = 0
        for p, mirrored in keys:
            k = len(p.indices)
            tri = p.indices.reshape(-1, 3)
            idx[io : io + k] = (tri[:, [0, 2, 1]] if mirrored else tri).reshape(-1)
            m = p.material
            if m.id not in materials:
                materials[m.id] = len(self.materials)
                self.materials.append(m)
            self.batches.append(
                Batch(
                    k,
                    io,
                    base_vertex[p.id],
                    materials[m.id],
                    m.alpha_mode == "MASK",
                    m.double_sided,
                    m.alpha_mode == "BLEND",
                )
            )
            io += k
        self.static_args = np.array(
            [[b.index_count, 0, b.first_index, b.base_vertex, 0] for b in self.batches],
            np.uint32,
        ).reshape(-1, 5)
        self.indirect_buffer = dev.create_buffer(
            label="indirect-draws",
            size=max(2 * len(self.batches), 1) * 20,
            usage=wgpu.BufferUsage.INDIRECT
            | wgpu.BufferUsage.COPY_DST
            | wgpu.BufferUsage.COPY_SRC
            | wgpu.BufferUsage.STORAGE,
        )
        self.triangles = sum(len(p.indices) // 3 for p, _ in items)
        self.vertex_buffer = dev.create_buffer_with_data(
            label="scene-vertices",
            data=verts,
            usage=wgpu.BufferUsage.VERTEX | wgpu.BufferUsage.STORAGE,
        )
        self.index_buffer = dev.create_buffer_with_data(
            label="scene-indices",
            data=idx,
            usage=wgpu.BufferUsage.INDEX | wgpu.BufferUsage.STORAGE,
        )

        # Instances, sorted by batch so a batch's visible instances are contiguous.
        n_items = len(items)
        batch_of = np.array(
            [
                batch_index[(p.id, m)]
                for (p, _), m in zip(items, item_mirrored, strict=True)
            ],
            np.int64,
        )
        order = np.argsort(batch_of, kind="stable")
        self.item_batch = batch_of[order]
        worlds = np.array([w for _, w in items], np.float64).reshape(-1, 4, 4)[order]
        inst = np.zeros((max(n_items, 1), INSTANCE_FLOATS), np.float32)
        if n_items:
            inst[:, 0:16] = worlds.transpose(0, 2, 1).reshape(-1, 16)
            m3 = worlds[:, :3, :3]
            det = np.linalg.det(m3)
            safe = np.where(np.abs(det)[:, None, None] > 1e-30, m3, np.eye(3))
            nm = np.linalg.inv(safe).transpose(0, 2, 1)
            inst[:, 16:19] = nm[:, 0]
            inst[:, 20:23] = nm[:, 1]
            inst[:, 24:27] = nm[:, 2]
            # Mirroring also flips the bitangent: w carries the sign for the
            # tangent frame (mesh.wgsl multiplies the tangent's w by it).
            inst[:, 19] = np.where(det < 0, -1.0, 1.0)
        self.instance_buffer = dev.create_buffer_with_data(
            label="scene-instances", data=inst, usage=wgpu.BufferUsage.STORAGE
        )
        # World bounds per item (centre/extent form, for vectorized culling).
        lo = np.array([p.bounds[0] for p, _ in items], np.float64).reshape(-1, 3)[order]
        hi = np.array([p.bounds[1] for p, _ in items], np.float64).reshape(-1, 3)[order]
        c_local = 0.5 * (lo + hi)
        e_local = 0.5 * (hi - lo)
        self.centers = (
            np.einsum("nij,nj->ni", worlds[:, :3, :3], c_local) + worlds[:, :3, 3]
        )
        self.extents = np.einsum("nij,nj->ni", np.abs(worlds[:, :3, :3]), e_local)
        blend = np.array([b.blend for b in self.batches], bool)
        self.item_blend = blend[self.item_batch] if n_items else np.zeros(0, bool)
        self.n_items = n_items
        # Visible-instance list: camera + shadow segments + sorted transparent.
        # Camera and shadow lists take up to n_items each; blended instances
        # (sorted on the CPU) follow at a fixed base.
        self.blend_items = np.nonzero(self.item_blend)[0]
        self.transparent_base = 2 * n_items
        self.visible_capacity = max(2 * n_items + len(self.blend_items), 1)
        self.visible_buffer = dev.create_buffer(
            label="visible-instances",
            size=4 * self.visible_capacity,
            usage=wgpu.BufferUsage.STORAGE
            | wgpu.BufferUsage.COPY_DST
            | wgpu.BufferUsage.COPY_SRC,
        )
        self.instances_bind_group = dev.create_bind_group(
            layout=layouts.instances,
            entries=[
                {"binding": 0, "resource": {"buffer": self.instance_buffer}},
                {"binding": 1, "resource": {"buffer": self.visible_buffer}},
            ],
        )

        # Materials.
        self.material_bind_groups = []
        for m in self.materials:
            ub = dev.create_buffer_with_data(
                label=f"material-{m.name}",
                data=material_uniforms(m),
                usage=wgpu.BufferUsage.UNIFORM,
            )
            entries = [{"binding": 0, "resource": {"buffer": ub}}]
            slots = (
                (m.base_color_texture, "white_srgb"),
                (m.metallic_roughness_texture, "white"),
                (m.normal_texture, "normal"),
                (m.occlusion_texture, "white"),
                (m.emissive_texture, "white_srgb"),
            )
            for b, (ref, default) in enumerate(slots, start=1):
                view = textures.view(ref.texture) if ref else textures.defaults[default]
                entries.append({"binding": b, "resource": view})
            for b, (ref, _default) in enumerate(slots, start=6):
                smp = (
                    textures.sampler(ref.texture.sampler.key())
                    if ref
                    else textures.default_sampler
                )
                entries.append({"binding": b, "resource": smp})
            self.material_bind_groups.append(
                dev.create_bind_group(
                    layout=layouts.material, entries=entries, label=f"material-{m.name}"
                )
            )

        # Lights: the first shadow-casting directional light is the sun.
        lights = [(lt, w) for _n, lt, w in scene.lights()]
        self.sun: tuple[Light, np.ndarray] | None = None
        for lt, w in lights:
            if lt.kind == "directional" and lt.cast_shadows:
                self.sun = (lt, w)
                break
        if not lights and default_lights:
            from ..scene.model import trs_matrix

            log.info("scene %r has no lights: adding a default sun", scene.name)
            from ..scene.shapes import look_at_rotation

            q = look_at_rotation((0.0, 0.0, 0.0), (-0.45, -0.75, -0.5))
            self.sun = (
                Light(
                    kind="directional",
                    intensity=3.0,
                    color=(1.0, 0.96, 0.9),
                    name="default-sun",
                ),
                trs_matrix((0, 0, 0), q, (1, 1, 1)),
            )
        others = [
            (lt, w) for lt, w in lights if self.sun is None or lt is not self.sun[0]
        ]
        # Lights without a finite range (directional, or point/spot with no
        # range) reach every pixel and cannot be culled: they come first, and
        # every path loops over them; the bounded ones follow for the light
        # grids of the tiled and clustered paths to cull.
        unbounded = [
            (lt, w) for lt, w in others if lt.kind == "directional" or lt.range is None
        ]
        bounded = [
            (lt, w)
            for lt, w in others
            if not (lt.kind == "directional" or lt.range is None)
        ]
        self.lights = unbounded + bounded
        self.light_count = len(self.lights)
        self.global_light_count = len(unbounded)
        self.light_data = pack_lights(self.lights)
        self.light_buffer = dev.create_buffer_with_data(
            label="scene-lights",
            data=self.light_data,
            usage=wgpu.BufferUsage.STORAGE,
        )
        self.bounds = scene.bounds()
        # Walking the node tree is the costliest thing a frame could do in
        # Python; camera transforms only change with the scene version.
        self.cameras = scene.cameras()
        self.camera_specs: dict = {}
        self._gpu_culling = None

    # -- per frame -----------------------------------------------------------

    def gpu_culling(self, rc):
        """The culling pass's buffers for this scene (made on first use)."""
        if self._gpu_culling is None:
            from .culling import GpuCulling

            self._gpu_culling = GpuCulling(rc, self)
        return self._gpu_culling

    def cull(
        self,
        view_proj: np.ndarray,
        enabled: bool = True,
        subset: np.ndarray | None = None,
    ) -> np.ndarray:
        """Boolean mask of items (or of ``subset``) inside the clip volume."""
        centers = self.centers if subset is None else self.centers[subset]
        extents = self.extents if subset is None else self.extents[subset]
        if not enabled or len(centers) == 0:
            return np.ones(len(centers), bool)
        # Clip planes (Gribb & Hartmann 2001) for WebGPU's 0 <= z <= w, as one
        # matrix product: rows are left, right, bottom, top, near, far. An
        # infinite far plane has a zero normal and passes everything, so it
        # needs no special case; the test is scale-free, so no normalisation.
        planes = PLANE_COMBOS @ view_proj
        d = centers @ planes[:, :3].T + planes[:, 3]
        r = extents @ np.abs(planes[:, :3]).T
        return ((d + r) >= 0.0).all(axis=1)
