"""The scene on the GPU, shared by every rendering path.

One vertex and one index buffer hold every primitive; one storage buffer holds
every instance transform; each material has one bind group. Primitives that
several nodes reference are drawn instanced.

The upload follows the scene in place (:meth:`SceneGpu.sync`): moving nodes
rewrites the instance transforms (keeping the previous frame's for motion
vectors), the culling bounds and the lights attached to them; changing lights
or material factors rewrites their records. Meshes and textures are uploaded
again only when the scene's structure changes.
"""

from __future__ import annotations

import itertools
import logging
import operator
import weakref
from dataclasses import dataclass

import numpy as np
import wgpu

from ..errors import InputError
from ..frame.uniforms import pack_lights
from ..gpu.context import GpuContext
from ..gpu.layout import Struct
from ..scene.model import MAX_COORDINATE, Light, Material, Scene, Texture
from ..scene.transforms import live_groups
from .culling import PLANE_COMBOS

log = logging.getLogger("ember")

#: position 12 + normal 12 + tangent 16 + uv 16 (TEXCOORD_0 in xy, TEXCOORD_1
#: in zw).
VERTEX_STRIDE = 56

#: One drawn instance (``Instance`` in ``common/mesh.wgsl``).
INSTANCE = Struct(
    "Instance",
    [
        ("model", "mat4x4f"),
        ("normal0", "vec4f"),
        ("normal1", "vec4f"),
        ("normal2", "vec4f"),
        ("prev_model", "mat4x4f"),
    ],
    uniform=False,
    wgsl=("ember.shaders", "common/mesh.wgsl"),
)


def _floats(name: str) -> slice:
    """The float32 columns of INSTANCE member ``name`` in a record's row."""
    m = INSTANCE[name]
    return slice(m.offset // 4, (m.offset + m.size) // 4)


_MODEL, _PREV_MODEL = _floats("model"), _floats("prev_model")
# normal0..2 are consecutive vec4s: one (3, 4) block per record.
_NORMALS = slice(_floats("normal0").start, _floats("normal2").stop)
assert _NORMALS.stop - _NORMALS.start == 12

#: A material's uniform block (``MaterialUniforms`` in ``common/mesh.wgsl``).
MATERIAL = Struct(
    "MaterialUniforms",
    [
        ("base_color", "vec4f"),
        ("emissive", "vec4f"),
        ("params", "vec4f"),
        ("alpha", "vec4f"),
        ("specular", "vec4f"),
        ("clearcoat", "vec4f"),
        ("uv_transform", "array<vec4f, 20>"),
    ],
    wgsl=("ember.shaders", "common/mesh.wgsl"),
)

VERTEX_BUFFERS = [
    {
        "array_stride": VERTEX_STRIDE,
        "step_mode": "vertex",
        "attributes": [
            {"format": "float32x3", "offset": 0, "shader_location": 0},
            {"format": "float32x3", "offset": 12, "shader_location": 1},
            {"format": "float32x4", "offset": 24, "shader_location": 2},
            {"format": "float32x4", "offset": 40, "shader_location": 3},
        ],
    }
]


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
    clearcoat: bool = False  # the material has a coat: the coated variant


#: The material's texture slots in bind-group order, with the default texture
#: of an unset slot. Slot i's texture is binding :func:`slot_binding` (i) and
#: its sampler :func:`slot_sampler_binding` (i).
MATERIAL_SLOTS: tuple[tuple[str, str], ...] = (
    ("base_color_texture", "white_srgb"),
    ("metallic_roughness_texture", "white"),
    ("normal_texture", "normal"),
    ("occlusion_texture", "white"),
    ("emissive_texture", "white_srgb"),
    ("specular_texture", "white"),
    ("specular_color_texture", "white_srgb"),
    ("clearcoat_texture", "white"),
    ("clearcoat_roughness_texture", "white"),
    ("clearcoat_normal_texture", "normal"),
)
# The first five slots keep bindings 1-5 (textures) and 6-10 (samplers); the
# KHR_materials_specular and _clearcoat slots follow at 11-15 and 16-20. With
# the lit frame group's six textures (shadow map, AO, the environment's three,
# the local-light atlas) and the visibility resolve's ID target, a stage sees
# 17 sampled textures: one over WebGPU's default
# maxSampledTexturesPerShaderStage of 16, so the device asks for the
# adapter's own limit (lavapipe: 37; desktop drivers report far more).
_FIRST_SLOTS = 5


def slot_binding(i: int) -> int:
    """The material bind group's binding of texture slot ``i``."""
    return i + 1 if i < _FIRST_SLOTS else i + 1 + _FIRST_SLOTS


def slot_sampler_binding(i: int) -> int:
    """The material bind group's binding of texture slot ``i``'s sampler."""
    return slot_binding(i) + _FIRST_SLOTS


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
        """An isotropic sampler for ``(wrap_s, wrap_t, mag, min, mipmap)``: the
        material shaders filter trilinear textures anisotropically themselves
        (:func:`shader_anisotropic`, ``texture_grad`` in ``common/mesh.wgsl``)."""
        s = self._samplers.get(key)
        if s is None:
            ws, wt, mag, mn, mip = key
            s = self.ctx.device.create_sampler(
                address_mode_u=ws,
                address_mode_v=wt,
                mag_filter=mag,
                min_filter=mn,
                mipmap_filter=mip or "nearest",
                lod_max_clamp=32.0 if mip else 0.0,
            )
            self._samplers[key] = s
        return s


def default_sun() -> tuple:
    """``(light, world matrix)`` of the sun a scene without lights gets
    (``View.default_lights``)."""
    from ..scene.model import trs_matrix
    from ..scene.shapes import look_at_rotation

    q = look_at_rotation((0.0, 0.0, 0.0), (-0.45, -0.75, -0.5))
    light = Light(
        kind="directional", intensity=3.0, color=(1.0, 0.96, 0.9), name="default-sun"
    )
    return light, trs_matrix((0, 0, 0), q, (1, 1, 1))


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
        #: The lit passes' group 0 entries (frame, lights, shadows, AO, the
        #: environment, the local-light atlas, the volumetric fog).
        self.frame_lit_entries = [
            *frame_entries,
            {
                "binding": 2,
                "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                "texture": {"sample_type": "depth", "view_dimension": "2d-array"},
            },
            {
                "binding": 3,
                "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                "sampler": {"type": "comparison"},
            },
            {
                "binding": 4,
                "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                "texture": {
                    "sample_type": "unfilterable-float",
                    "view_dimension": "2d",
                },
            },
            # The environment: prefiltered radiance, irradiance (cubes),
            # the DFG table and their trilinear sampler.
            *(
                {
                    "binding": b,
                    "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                    "texture": {"sample_type": "float", "view_dimension": dim},
                }
                for b, dim in ((5, "cube"), (6, "cube"), (7, "2d"))
            ),
            {
                "binding": 8,
                "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                "sampler": {"type": "filtering"},
            },
            # The local lights' shadow atlas, its tile records and sampler
            # (common/local_shadow.wgsl).
            {
                "binding": 9,
                "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                "texture": {"sample_type": "depth", "view_dimension": "2d"},
            },
            {
                "binding": 10,
                "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                "buffer": {"type": "read-only-storage"},
            },
            {
                "binding": 11,
                "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                "sampler": {"type": "comparison"},
            },
            # Volumetric fog's integrated froxels and their sampler
            # (common/fog.wgsl).
            {
                "binding": 12,
                "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                "texture": {"sample_type": "float", "view_dimension": "3d"},
            },
            {
                "binding": 13,
                "visibility": wgpu.ShaderStage.FRAGMENT | wgpu.ShaderStage.COMPUTE,
                "sampler": {"type": "filtering"},
            },
        ]
        self.frame_lit = dev.create_bind_group_layout(
            label="frame-lit", entries=self.frame_lit_entries
        )
        mat = [{"binding": 0, "visibility": vf, "buffer": {"type": "uniform"}}]
        for i in range(len(MATERIAL_SLOTS)):
            mat.append(
                {
                    "binding": slot_binding(i),
                    "visibility": wgpu.ShaderStage.FRAGMENT,
                    "texture": {"sample_type": "float", "view_dimension": "2d"},
                }
            )
            mat.append(
                {
                    "binding": slot_sampler_binding(i),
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
        self.sky_basic = dev.create_pipeline_layout(
            label="sky-basic", bind_group_layouts=[self.frame]
        )


def shader_anisotropic(sampler_key: tuple) -> bool:
    """Whether a texture with this sampler key is filtered anisotropically (in
    the shader): the trilinear ones."""
    _ws, _wt, mag, mn, mip = sampler_key
    return mag == mn == "linear" and mip == "linear"


def material_uniforms(m: Material) -> np.ndarray:
    """The :data:`MATERIAL` record (``MaterialUniforms`` of ``common/mesh.wgsl``)
    of ``m``."""
    u = MATERIAL.array(1)
    u["base_color"] = m.base_color_factor
    u["emissive"][0, :3] = np.asarray(m.emissive_factor) * m.emissive_strength
    # A dielectric's reflectance at normal incidence from its index of
    # refraction (KHR_materials_ior: ((ior - 1) / (ior + 1))^2).
    u["emissive"][0, 3] = ((m.ior - 1.0) / (m.ior + 1.0)) ** 2
    # Without a normal map the scale is 0, so the flat default texel (128/255)
    # cannot tilt the normal.
    u["params"] = (
        m.metallic_factor,
        m.roughness_factor,
        m.normal_texture.scale if m.normal_texture else 0.0,
        m.occlusion_texture.scale if m.occlusion_texture else 0.0,
    )
    u["alpha"][0, :3] = (
        m.alpha_cutoff,
        1.0 if m.alpha_mode == "BLEND" else 0.0,
        1.0 if m.double_sided else 0.0,
    )
    # KHR_materials_specular: the F0 tint (rgb) and strength (w);
    # KHR_materials_clearcoat: strength, roughness and the coat's normal scale
    # (0 without its map, as the base's).
    u["specular"][0, :3] = m.specular_color_factor
    u["specular"][0, 3] = m.specular_factor
    u["clearcoat"][0, :3] = (
        m.clearcoat_factor,
        m.clearcoat_roughness_factor,
        m.clearcoat_normal_texture.scale if m.clearcoat_normal_texture else 0.0,
    )
    # Bit i: texture slot i (MATERIAL_SLOTS) is filtered anisotropically.
    slots = tuple(getattr(m, name) for name, _default in MATERIAL_SLOTS)
    u["alpha"][0, 3] = sum(
        1 << i
        for i, ref in enumerate(slots)
        if ref is not None and shader_anisotropic(ref.texture.sampler.key())
    )
    # Two rows per slot: the KHR_texture_transform affine map (rows of
    # TextureRef.uv_matrix), and in the first row's w the UV set (0 or 1).
    for i, ref in enumerate(slots):
        rows = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
        if ref is not None:
            rows[:, :3] = ref.uv_matrix()
            rows[0, 3] = float(ref.texcoord)
        u["uv_transform"][0, 2 * i : 2 * i + 2] = rows
    return u


class StructureChangedError(Exception):
    """Raised by :meth:`SceneGpu.sync` when the scene's structure changed and
    the upload must be rebuilt."""


def _trs_batch(t: np.ndarray, q: np.ndarray, sc: np.ndarray) -> np.ndarray:
    """``(N, 4, 4)`` T * R * S matrices (float64) from ``(N, 3)`` translations,
    ``(N, 4)`` quaternions ``(x, y, z, w)`` and ``(N, 3)`` scales: the
    vectorised :func:`~ember.scene.model.trs_matrix` (a zero quaternion is no
    rotation). Computed component by component on length-N rows (numpy's
    loops over an axis of 3 or 4 cost far more than over N) and returned as a
    transposed view."""
    n = len(q)
    x, y, z, w = np.ascontiguousarray(q.T)
    n2 = x * x + y * y + z * z + w * w
    s2 = np.divide(2.0, n2, out=np.zeros(n), where=n2 >= 1e-12)
    xs, ys, zs = x * s2, y * s2, z * s2
    xx, yy, zz = x * xs, y * ys, z * zs
    xy, xz, yz = x * ys, x * zs, y * zs
    wx, wy, wz = w * xs, w * ys, w * zs
    sx, sy, sz = np.ascontiguousarray(sc.T)
    m = np.empty((4, 4, n))
    m[0, 0] = (1 - (yy + zz)) * sx
    m[0, 1] = (xy - wz) * sy
    m[0, 2] = (xz + wy) * sz
    m[1, 0] = (xy + wz) * sx
    m[1, 1] = (1 - (xx + zz)) * sy
    m[1, 2] = (yz - wx) * sz
    m[2, 0] = (xz - wy) * sx
    m[2, 1] = (yz + wx) * sy
    m[2, 2] = (1 - (xx + yy)) * sz
    m[:3, 3] = t.T
    m[3, :3] = 0.0
    m[3, 3] = 1.0
    return m.transpose(2, 0, 1)


def _check_transforms(m: np.ndarray, rows: np.ndarray, nodes: list) -> None:
    """Raise :class:`InputError` naming the node when one of the local
    matrices ``m`` (of nodes ``rows``) holds NaN, an infinity, or an entry
    beyond :data:`~ember.scene.model.MAX_COORDINATE` (the GPU takes them in
    32-bit floats)."""
    with np.errstate(invalid="ignore"):
        if np.abs(m[:, :3]).max(initial=0.0) <= MAX_COORDINATE:
            return  # (NaN fails the comparison)
        bad = ~(np.abs(m[:, :3]).max(axis=(1, 2)) <= MAX_COORDINATE)
    k = int(np.argmax(bad))
    node = nodes[int(rows[k])]
    raise InputError(
        f"node {node.name!r}: its transform must be finite and within "
        f"+-{MAX_COORDINATE:g}, got translation {node.translation}, "
        f"rotation {node.rotation}, scale {node.scale}"
        + (
            ""
            if node.matrix is None
            else f" and matrix {np.asarray(node.matrix).tolist()}"
        )
    )


def normal_rows(m3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of the inverse-transpose of each ``(N, 3, 3)`` matrix (the normal
    matrices, by cofactors) and their determinants; a singular matrix gets the
    identity's rows. Computed on length-N rows like :func:`_trs_batch`."""
    n = len(m3)
    a, b, c, d, e, f, g, h, i = np.ascontiguousarray(m3.reshape(n, 9).T)
    out = np.empty((3, 3, n))
    # Cofactor rows: row1 x row2, row2 x row0, row0 x row1.
    out[0, 0] = e * i - f * h
    out[0, 1] = f * g - d * i
    out[0, 2] = d * h - e * g
    out[1, 0] = h * c - i * b
    out[1, 1] = i * a - g * c
    out[1, 2] = g * b - h * a
    out[2, 0] = b * f - c * e
    out[2, 1] = c * d - a * f
    out[2, 2] = a * e - b * d
    det = a * out[0, 0] + b * out[0, 1] + c * out[0, 2]
    ok = np.abs(det) > 1e-30
    if ok.all():
        out /= det
    else:
        out[:, :, ok] /= det[ok]
        out[:, :, ~ok] = np.eye(3)[:, :, None]
    return out.transpose(2, 0, 1), det


_EYE4 = np.eye(4)
_EYE4.flags.writeable = False

_TRS = operator.attrgetter("translation", "rotation", "scale")
_REV = operator.attrgetter("_rev_transform")
_MATRIX = operator.attrgetter("matrix")


class SceneGpu:
    """Everything a path needs to draw one scene.

    Built once per scene structure; :meth:`sync` brings it up to date with the
    scene's transforms, lights, cameras and material factors in place, and
    steady frames write only the visible-instance list and the uniforms.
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
        from ..scene import model

        self.ctx = ctx
        self.scene = scene
        self.version = scene.version
        self._counts = model.change_counts()
        self._default_lights = default_lights
        dev = ctx.device

        # The node table: every node in walk order (parents first), its parent's
        # row and its world matrix, walked exactly as Scene.walk does.
        self._nodes: list = []
        parents: list[int] = []
        worlds: list[np.ndarray] = []
        locals_: list[np.ndarray] = []
        stack = [(n, -1) for n in reversed(scene.nodes)]
        # A non-finite transform is named by the check below, not warned about.
        with np.errstate(invalid="ignore", over="ignore"):
            while stack:
                node, parent = stack.pop()
                row = len(self._nodes)
                pw = worlds[parent] if parent >= 0 else np.eye(4)
                local = node.local_matrix()
                locals_.append(local)
                worlds.append(pw @ local)
                self._nodes.append(node)
                parents.append(parent)
                for c in reversed(node.children):
                    stack.append((c, row))
        self._parent = np.array(parents, np.int64)
        self._worlds = np.array(worlds, np.float64).reshape(-1, 4, 4)
        self._locals = np.array(locals_, np.float64).reshape(-1, 4, 4)
        _check_transforms(self._locals, np.arange(len(self._nodes)), self._nodes)
        # Rows of TransformGroups' nodes in this upload (built on first use).
        self._row_of_id: dict[int, int] | None = None
        self._group_rows: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        depth = np.zeros(len(self._nodes), np.int64)
        for i, p in enumerate(parents):
            if p >= 0:
                depth[i] = depth[p] + 1
        # Rows of each depth of the hierarchy, to update worlds level by level.
        # One stable sort, split by the count of each depth: linear in the
        # nodes however deep the hierarchy is.
        order = np.argsort(depth, kind="stable")
        counts = np.bincount(depth, minlength=int(depth.max(initial=-1)) + 1)
        self._levels = np.split(order, np.cumsum(counts)[:-1]) if len(depth) else []
        # Parents whose world is exactly the identity (a scene's root groups,
        # typically): their children's worlds are their locals, no product.
        self._has_children = np.zeros(len(self._nodes), bool)
        self._has_children[self._parent[self._parent >= 0]] = True
        self._identity_world = np.all(self._worlds == np.eye(4), axis=(1, 2))
        self._moved_rows = np.zeros(len(self._nodes), bool)
        self._transform_revs = np.array(
            [model.revision(n, "transform") for n in self._nodes], np.int64
        )
        self._structure_revs = self._structure_snapshot()

        items = []  # (primitive, node row)
        for row, node in enumerate(self._nodes):
            if node.mesh is not None:
                for prim in node.mesh.primitives:
                    items.append((prim, row))
        item_worlds = [self._worlds[row] for _, row in items]

        # A world transform with a negative determinant mirrors the mesh and so
        # reverses its triangles' winding (glTF 2.0, 3.7.4). Such instances get
        # their own batch whose index range holds the triangles reversed, so every
        # pipeline keeps one front-face rule.
        item_mirrored = [bool(np.linalg.det(w[:3, :3]) < 0) for w in item_worlds]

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
        verts = np.zeros((max(vcount, 1), VERTEX_STRIDE // 4), np.float32)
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
            verts[vo : vo + n, 12:14] = p.uvs if p.uvs1 is None else p.uvs1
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
                    m.has_clearcoat,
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
        self.item_node = np.array([row for _, row in items], np.int64)[order]
        self._item_mirrored = np.array(item_mirrored, bool)[order]
        # Object-space bounds of each item (centre/extent form).
        lo = np.array([p.bounds[0] for p, _ in items], np.float64).reshape(-1, 3)[order]
        hi = np.array([p.bounds[1] for p, _ in items], np.float64).reshape(-1, 3)[order]
        self._c_local = 0.5 * (lo + hi)
        self._e_local = 0.5 * (hi - lo)
        self.n_items = n_items
        self.instance_data = INSTANCE.array(max(n_items, 1))
        #: The same records as float32 rows (every INSTANCE member is float).
        self._instance_floats = self.instance_data.view(np.float32).reshape(
            len(self.instance_data), INSTANCE.size // 4
        )
        self.centers = np.zeros((n_items, 3))
        self.extents = np.zeros((n_items, 3))
        self._fill_instances(np.arange(n_items))
        self.instance_data["prev_model"] = self.instance_data["model"]
        self.instance_buffer = dev.create_buffer_with_data(
            label="scene-instances",
            data=self.instance_data,
            usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST,
        )
        self._moved_last_frame = False
        blend = np.array([b.blend for b in self.batches], bool)
        self.item_blend = blend[self.item_batch] if n_items else np.zeros(0, bool)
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

        # Materials: one uniform buffer and bind group each.
        self.material_bind_groups = []
        self._material_buffers = []
        self._material_revs = [model.revision(m, "material") for m in self.materials]
        for m in self.materials:
            ub = dev.create_buffer_with_data(
                label=f"material-{m.name}",
                data=material_uniforms(m),
                usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
            )
            self._material_buffers.append(ub)
            entries = [{"binding": 0, "resource": {"buffer": ub}}]
            for i, (name, default) in enumerate(MATERIAL_SLOTS):
                ref = getattr(m, name)
                view = textures.view(ref.texture) if ref else textures.defaults[default]
                smp = (
                    textures.sampler(ref.texture.sampler.key())
                    if ref
                    else textures.default_sampler
                )
                entries.append({"binding": slot_binding(i), "resource": view})
                entries.append({"binding": slot_sampler_binding(i), "resource": smp})
            self.material_bind_groups.append(
                dev.create_bind_group(
                    layout=layouts.material, entries=entries, label=f"material-{m.name}"
                )
            )

        # Lights: rows of the node table that hold one, in walk order.
        self._light_rows = [i for i, n in enumerate(self._nodes) if n.light is not None]
        self._light_revs = self._light_snapshot()
        self._pack_lights()
        self.light_buffer = dev.create_buffer_with_data(
            label="scene-lights",
            data=self.light_data,
            usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST,
        )
        self.bounds = scene.bounds()
        self._bounds_rev = 0
        self._camera_rows = [
            i for i, n in enumerate(self._nodes) if n.camera is not None
        ]
        self._camera_revs = self._camera_snapshot()
        self._refresh_cameras()
        self._sun_frame_cache: tuple | None = None
        self._gpu_culling = None
        self._extensions: dict[str, object] = {}
        self._memo: dict[str, tuple] = {}
        #: Counts in-place material updates (the visibility path's copies follow).
        self.material_version = 0
        #: Frames in which transforms changed (for tests and stats).
        self.transform_updates = 0
        #: Node transforms taken from TransformGroups' arrays (not the nodes).
        self.transforms_from_groups = 0

    # -- derived per-item data ---------------------------------------------------

    def _fill_instances(self, items: np.ndarray, m3=None, normals=None) -> None:
        """Instance records, centres and extents of ``items`` from the node
        worlds (``m3`` and ``normals``: their 3x3 parts and
        :func:`normal_rows`, when the caller has them)."""
        k = len(items)
        if not k:
            return
        # Every item at once (objects all moving) writes through slices, which
        # numpy does much faster than through an index array.
        sel = slice(None) if k == self.n_items else items
        worlds = self._worlds[self.item_node[items]]
        flat = self._instance_floats
        # Column-major model matrices, then the normal rows (see INSTANCE).
        flat[sel, _MODEL] = worlds.transpose(0, 2, 1).reshape(k, 16)
        if m3 is None:
            m3 = worlds[:, :3, :3]
        nm, det = normal_rows(m3) if normals is None else normals
        rows = flat[:, _NORMALS].reshape(-1, 3, 4)
        rows[sel, :, :3] = nm
        # Mirroring also flips the bitangent: w carries the sign for the tangent
        # frame (mesh.wgsl multiplies the tangent's w by it).
        rows[sel, 0, 3] = np.where(det < 0, -1.0, 1.0)
        self.centers[sel] = (
            np.einsum("nij,nj->ni", m3, self._c_local[sel]) + worlds[:, :3, 3]
        )
        self.extents[sel] = np.einsum("nij,nj->ni", np.abs(m3), self._e_local[sel])

    def _pack_lights(self) -> None:
        """The light list: the first shadow-casting directional light is the sun;
        unbounded lights (directional, or without a range) come first, then the
        bounded ones the light grids cull."""
        lights = [(self._nodes[i].light, self._worlds[i]) for i in self._light_rows]
        self.sun = None
        for lt, w in lights:
            if lt.kind == "directional" and lt.cast_shadows:
                self.sun = (lt, w)
                break
        if not lights and self._default_lights:
            log.info("scene %r has no lights: adding a default sun", self.scene.name)
            self.sun = default_sun()
        others = [
            (lt, w) for lt, w in lights if self.sun is None or lt is not self.sun[0]
        ]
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

    def _refresh_cameras(self) -> None:
        self.cameras = [
            (self._nodes[i], self._nodes[i].camera, self._worlds[i])
            for i in self._camera_rows
        ]
        self.camera_specs: dict = {}

    # -- following the scene -------------------------------------------------------

    def _structure_snapshot(self) -> tuple:
        from ..scene.model import revision

        revs = [revision(self.scene, "structure"), len(self.scene.nodes)]
        for n in self._nodes:
            revs.append(revision(n, "structure"))
            revs.append(len(n.children))
            if n.mesh is not None:
                revs.append(revision(n.mesh, "structure"))
                revs.append(len(n.mesh.primitives))
                for p in n.mesh.primitives:
                    revs.append(revision(p, "structure"))
                    revs.append(revision(p.material, "structure"))
        return tuple(revs)

    def _light_snapshot(self) -> list[int]:
        from ..scene.model import revision

        return [revision(self._nodes[i].light, "light") for i in self._light_rows]

    def _camera_snapshot(self) -> list[int]:
        from ..scene.model import revision

        return [revision(self._nodes[i].camera, "camera") for i in self._camera_rows]

    def sync(self) -> bool:
        """Bring the upload up to date with the scene; True if anything changed.

        Raises
        ------
        StructureChangedError
            When the scene's structure changed (the caller uploads it again).
        """
        from ..scene import model

        counts = model.change_counts()
        moved = False
        if counts != self._counts:
            old = self._counts
            self._counts = counts
            kinds = dict(
                zip(model.CHANGE_KINDS, zip(old, counts, strict=True), strict=True)
            )
            changed = {k for k, (a, b) in kinds.items() if a != b}
            if (
                "structure" in changed
                and self._structure_snapshot() != self._structure_revs
            ):
                raise StructureChangedError
            if "transform" in changed:
                try:
                    moved = self._update_transforms()
                except InputError:
                    self._counts = old  # looked at again next frame
                    raise
            lights_moved = moved and bool(self._moved_rows[self._light_rows].any())
            cameras_moved = moved and bool(self._moved_rows[self._camera_rows].any())
            if "light" in changed or lights_moved:
                revs = self._light_snapshot()
                if lights_moved or revs != self._light_revs:
                    self._light_revs = revs
                    self._pack_lights()
                    self.ctx.device.queue.write_buffer(
                        self.light_buffer, 0, self.light_data
                    )
            if "camera" in changed or cameras_moved:
                revs = self._camera_snapshot()
                if cameras_moved or revs != self._camera_revs:
                    self._camera_revs = revs
                    self._refresh_cameras()
            if "material" in changed:
                self._update_materials()
        if not moved and self._moved_last_frame:
            # Still this frame: the previous transforms become the current ones.
            self.instance_data["prev_model"] = self.instance_data["model"]
            self.ctx.device.queue.write_buffer(
                self.instance_buffer, 0, self.instance_data
            )
        self._moved_last_frame = moved
        return moved

    def _update_transforms(self) -> bool:
        nodes = self._nodes
        n = len(nodes)
        revs = np.fromiter(map(_REV, nodes), np.int64, n)
        changed = revs != self._transform_revs
        dirty = np.nonzero(changed)[0]
        if not len(dirty):
            return False
        # New locals of the moved nodes (T * R * S, vectorised; matrices as
        # given), then the worlds level by level below them: a moved parent
        # moves its whole subtree. Nodes last set by a TransformGroup are read
        # from its arrays; the others from the nodes.
        new_rows, new_locals = self._group_locals(revs, changed)
        if new_rows:
            rest = np.ones(n, bool)
            for rows in new_rows:
                rest[rows] = False
            dirty_nodes = dirty[rest[dirty]]
        else:
            dirty_nodes = dirty
        if len(dirty_nodes):
            dnodes = list(map(nodes.__getitem__, dirty_nodes.tolist()))
            given = list(map(_MATRIX, dnodes))
            if given.count(None) == len(given):
                trs, rows = dnodes, dirty_nodes
            else:
                keep = [k for k, m in enumerate(given) if m is None]
                trs, rows = [dnodes[k] for k in keep], dirty_nodes[keep]
                for k, m in enumerate(given):
                    if m is not None:
                        new_rows.append(dirty_nodes[k : k + 1])
                        new_locals.append(dnodes[k].local_matrix()[None])
            if trs:
                flat = np.fromiter(
                    itertools.chain.from_iterable(
                        itertools.chain.from_iterable(map(_TRS, trs))
                    ),
                    np.float64,
                    10 * len(trs),
                ).reshape(-1, 10)
                new_rows.append(rows)
                new_locals.append(_trs_batch(flat[:, :3], flat[:, 3:7], flat[:, 7:]))
        # Nothing is kept until every new transform is known to be usable: a
        # rejected one is rejected again at the next frame.
        for rows, m in zip(new_rows, new_locals, strict=True):
            _check_transforms(m, rows, nodes)
        for rows, m in zip(new_rows, new_locals, strict=True):
            self._locals[rows] = m
        self._transform_revs = revs
        moved = np.zeros(n, bool)
        moved[dirty] = True
        parent = self._parent
        for rows in self._levels[1:]:
            moved[rows] |= moved[parent[rows]]
        worlds = self._worlds
        identity = self._identity_world
        for depth, rows in enumerate(self._levels):
            at = rows[moved[rows]]
            if not len(at):
                continue
            if depth == 0:
                worlds[at] = self._locals[at]  # the identity's product, exactly
            else:
                plain = identity[parent[at]]
                if plain.all():
                    worlds[at] = self._locals[at]
                else:
                    worlds[at[plain]] = self._locals[at[plain]]
                    at_ = at[~plain]
                    worlds[at_] = worlds[parent[at_]] @ self._locals[at_]
            parents = at[self._has_children[at]]
            if len(parents):
                identity[parents] = np.all(worlds[parents] == _EYE4, axis=(1, 2))
        self._moved_rows = moved
        items = np.nonzero(moved[self.item_node])[0]
        m3 = self._worlds[self.item_node[items], :3, :3]
        normals = normal_rows(m3)
        if np.any((normals[1] < 0) != self._item_mirrored[items]):
            # A mirror flip changes the winding batch: a structural change.
            raise StructureChangedError
        rec = self.instance_data
        flat = self._instance_floats
        flat[:, _PREV_MODEL] = flat[:, _MODEL]
        self._fill_instances(items, m3, normals)
        self.ctx.device.queue.write_buffer(self.instance_buffer, 0, rec)
        if self._gpu_culling is not None:
            self._gpu_culling.write_items(self)
        if self.n_items:
            # Reduced along contiguous rows: numpy's min over the long axis of
            # an (N, 3) array is eight times slower.
            lo = np.ascontiguousarray((self.centers - self.extents).T).min(axis=1)
            hi = np.ascontiguousarray((self.centers + self.extents).T).max(axis=1)
            self.bounds = (lo, hi)
            self._bounds_rev += 1
        self.transform_updates += 1
        return True

    def _group_locals(
        self, revs: np.ndarray, changed: np.ndarray
    ) -> tuple[list[np.ndarray], list[np.ndarray]]:
        """``(rows, locals)`` lists for the changed nodes whose transform was
        last set by a live :class:`~ember.scene.transforms.TransformGroup`
        (their change counters equal the ones the group recorded), computed
        from the group's arrays."""
        out_rows: list[np.ndarray] = []
        out_locals: list[np.ndarray] = []
        groups = live_groups()
        if not groups:
            return out_rows, out_locals
        if self._row_of_id is None:
            self._row_of_id = {node.id: row for row, node in enumerate(self._nodes)}
        taken = np.zeros(len(revs), bool) if len(groups) > 1 else None
        for g in groups:
            where = self._group_rows.get(g)
            if where is None:
                get = self._row_of_id.get
                found = [(k, get(i)) for k, i in enumerate(g.node_ids.tolist())]
                sel = np.array([k for k, r in found if r is not None], np.int64)
                rows = np.array([r for _, r in found if r is not None], np.int64)
                # None: every node of the group, in its order.
                where = (None if len(sel) == len(g) else sel, rows)
                self._group_rows[g] = where
            sel, rows = where
            if not len(rows):
                continue
            grevs = g.revisions if sel is None else g.revisions[sel]
            ok = changed[rows] & (revs[rows] == grevs)
            if taken is not None:
                ok &= ~taken[rows]
            if ok.all():
                t, q, sc = g.translation, g.rotation, g.scale
                if sel is not None:
                    t, q, sc = t[sel], q[sel], sc[sel]
            elif ok.any():
                at = np.nonzero(ok)[0] if sel is None else sel[ok]
                rows = rows[ok]
                t, q, sc = g.translation[at], g.rotation[at], g.scale[at]
            else:
                continue
            if taken is not None:
                taken[rows] = True
            out_rows.append(rows)
            out_locals.append(_trs_batch(t, q, sc))
            self.transforms_from_groups += len(rows)
        return out_rows, out_locals

    def _update_materials(self) -> None:
        from ..scene.model import revision

        coated = {b.material_index: b.clearcoat for b in self.batches}
        for k, m in enumerate(self.materials):
            rev = revision(m, "material")
            if rev != self._material_revs[k]:
                if m.has_clearcoat != coated.get(k, m.has_clearcoat):
                    # A coat put on or taken off changes the material's
                    # pipelines (the coated variant), not just its uniform.
                    raise StructureChangedError
                self._material_revs[k] = rev
                self.ctx.device.queue.write_buffer(
                    self._material_buffers[k], 0, material_uniforms(m)
                )
                self.material_version += 1

    @property
    def moved(self) -> bool:
        """Whether the last :meth:`sync` (this frame's) moved a node."""
        return self._moved_last_frame

    @property
    def bounds_rev(self) -> int:
        """Counts changes of :attr:`bounds` (objects moved)."""
        return self._bounds_rev

    def memo(self, name: str, inputs: tuple, compute):
        """``compute()``, reused while ``inputs`` (numbers and numpy arrays,
        compared by value) stay the same as on the last call for ``name``: a
        still camera's matrices and shadow fit cost nothing."""
        key = tuple(x.tobytes() if isinstance(x, np.ndarray) else x for x in inputs)
        hit = self._memo.get(name)
        if hit is not None and hit[0] == key:
            return hit[1]
        value = compute()
        self._memo[name] = (key, value)
        return value

    def extension(self, key: str, make):
        """Per-scene data a path adds to this upload (made by ``make()`` once,
        kept as long as the upload)."""
        data = self._extensions.get(key)
        if data is None:
            data = make()
            self._extensions[key] = data
        return data

    def sun_frame(self, sun_dir: np.ndarray) -> tuple[np.ndarray, float, float]:
        """Light view anchored at the world origin (cached per direction) and
        the depth range that holds every caster in the scene bounds."""
        key = np.asarray(sun_dir, np.float64).tobytes()
        if self._sun_frame_cache is None or self._sun_frame_cache[0] != key:
            from .common import look_at

            self._sun_frame_cache = (key, look_at(sun_dir, np.zeros(3)))
        light_view = self._sun_frame_cache[1]
        # The view depth's extremes over the bounds' corners: the centre's depth
        # plus or minus the half size along |the view's z row|.
        d0, d1, d2, d3 = light_view[2].tolist()
        (lx, ly, lz), (hx, hy, hz) = (b.tolist() for b in self.bounds)
        mid = d0 * 0.5 * (lx + hx) + d1 * 0.5 * (ly + hy) + d2 * 0.5 * (lz + hz) + d3
        half = 0.5 * (abs(d0) * (hx - lx) + abs(d1) * (hy - ly) + abs(d2) * (hz - lz))
        return light_view, -(mid + half) - 0.1, -(mid - half) + 0.1

    # -- per frame -----------------------------------------------------------

    def gpu_culling(self, f):
        """The culling pass's buffers for this scene (made on first use)."""
        if self._gpu_culling is None:
            from .culling import GpuCulling

            self._gpu_culling = GpuCulling(f, self)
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
