"""The scene model: nodes, meshes, glTF metallic-roughness materials, lights, cameras.

Everything here is plain Python and numpy; nothing touches the GPU. The renderer
uploads what it needs and tracks changes through :attr:`Scene.version`.

Conventions (those of glTF 2.0): right-handed, +Y up, cameras look down -Z,
metres, quaternions as ``(x, y, z, w)``, light intensities in candela (point,
spot) and lux (directional) as in ``KHR_lights_punctual``.

Changes are tracked: setting a node's transform, a light's or a camera's
fields, or a material's factors counts as a change of that kind
(:func:`change_counts`), and the renderer updates its GPU copy in place.
Changing what the scene holds (a node's mesh, light or camera, its children,
the root nodes, a primitive's arrays, a material's textures, alpha mode or
sidedness) counts as a change of structure and makes the renderer upload the
scene again. Arrays changed element by element in place are not seen: assign
a new array, or call :meth:`Scene.touch`.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np

from ..errors import InputError

__all__ = [
    "MAX_COORDINATE",
    "MAX_INTENSITY",
    "AlphaMode",
    "Camera",
    "Light",
    "Material",
    "Mesh",
    "Node",
    "Primitive",
    "Sampler",
    "Scene",
    "Texture",
    "TextureRef",
    "check_positions",
    "compute_normals",
    "compute_tangents",
    "quat_to_matrix",
    "repair_normals",
    "trs_matrix",
]

AlphaMode = Literal["OPAQUE", "MASK", "BLEND"]
WrapMode = Literal["repeat", "clamp-to-edge", "mirror-repeat"]
FilterMode = Literal["nearest", "linear"]

log = logging.getLogger("ember")

_ids = itertools.count(1)

#: Largest coordinate a position may have, in metres. The GPU works in 32-bit
#: floats (largest 3.4e38) and squares distances, so coordinates must stay
#: below its square root (1.8e19); beyond this, lighting and the automatic
#: camera overflow.
MAX_COORDINATE = 1e18

#: Largest light intensity (cd or lux) and emissive strength kept; larger
#: values are clamped with a warning. Shading multiplies them by the BRDF, up to
#: about 1e5 for a smooth surface, and a directional light of 1e38 lux left
#: 1912 of 2304 pixels NaN on lavapipe while 1e35 left none; 1e30 keeps that
#: margin and is still 25 orders of magnitude brighter than the sun (1e5 lux).
MAX_INTENSITY = 1e30

# Normals shorter than this (or longer than its inverse) cannot be normalized in
# 32-bit floats: the squared length underflows (or overflows).
_MIN_NORMAL_LENGTH = 1e-15

#: Kinds of change, each with its own counter (see :func:`change_counts`).
CHANGE_KINDS = ("structure", "transform", "light", "material", "camera")
_STRUCTURE, _TRANSFORM, _LIGHT, _MATERIAL, _CAMERA = range(len(CHANGE_KINDS))
_counts = [0] * len(CHANGE_KINDS)


def change_counts() -> tuple[int, ...]:
    """How many tracked changes of each kind (:data:`CHANGE_KINDS`) any scene
    object has seen in this process; a renderer compares them with the last
    frame's to know what to update."""
    return tuple(_counts)


def revision(obj, kind: str) -> int:
    """How many changes of ``kind`` (one of :data:`CHANGE_KINDS`) ``obj`` has
    seen."""
    return obj.__dict__.get(f"_rev_{kind}", 0)


class _Tracked:
    """Counts assignments to the fields listed in ``_TRACK`` (field -> kind)."""

    # Revisions read before any assignment (instances shadow them).
    _rev_structure = _rev_transform = _rev_light = _rev_material = _rev_camera = 0

    _TRACK: ClassVar[dict[str, int]] = {}

    # Fields whose values ``_check`` validates (and may clamp): checked when
    # constructed and again at every later assignment, so a value set on a
    # live scene meets the same rules as one given to the constructor.
    _CHECKED: ClassVar[frozenset[str]] = frozenset()

    def __setattr__(self, name: str, value) -> None:
        kind = self._TRACK.get(name)
        if kind is not None and isinstance(value, list) and name in self._LISTS:
            value = _TrackedList(value)
        d = self.__dict__
        recheck = name in self._CHECKED and d.get("_checked") and not d.get("_checking")
        if recheck:
            old = d.get(name)
        object.__setattr__(self, name, value)
        if recheck:
            d["_checking"] = True
            try:
                self._check()
            except InputError:
                object.__setattr__(self, name, old)  # the scene stays valid
                raise
            finally:
                d["_checking"] = False
        if kind is not None:
            key = f"_rev_{CHANGE_KINDS[kind]}"
            d[key] = d.get(key, 0) + 1
            _counts[kind] += 1

    def __post_init__(self) -> None:
        self.__dict__["_checking"] = True
        try:
            self._check()
        finally:
            self.__dict__["_checking"] = False
        self.__dict__["_checked"] = True

    def _check(self) -> None:
        """Validate the ``_CHECKED`` fields; raise InputError or clamp."""

    _LISTS: ClassVar[frozenset[str]] = frozenset()


def _counted(name: str):
    method = getattr(list, name)

    def changed(self, *args, **kwargs):
        out = method(self, *args, **kwargs)
        _counts[_STRUCTURE] += 1
        return out

    changed.__name__ = name
    return changed


class _TrackedList(list):
    """A list whose changes count as changes of structure (children, nodes,
    primitives)."""

    __slots__ = ()
    append = _counted("append")
    extend = _counted("extend")
    insert = _counted("insert")
    remove = _counted("remove")
    pop = _counted("pop")
    clear = _counted("clear")
    sort = _counted("sort")
    reverse = _counted("reverse")
    __setitem__ = _counted("__setitem__")
    __delitem__ = _counted("__delitem__")
    __iadd__ = _counted("__iadd__")
    __imul__ = _counted("__imul__")


@dataclass(eq=False)
class Sampler:
    """Texture sampling state, as in a glTF sampler.

    Attributes
    ----------
    wrap_s, wrap_t
        Addressing along U and V: ``"repeat"`` (default), ``"clamp-to-edge"`` or
        ``"mirror-repeat"``.
    mag_filter, min_filter
        ``"linear"`` (default) or ``"nearest"``.
    mipmap_filter
        ``"linear"`` (default), ``"nearest"``, or ``None`` for no mipmaps.
    """

    wrap_s: WrapMode = "repeat"
    wrap_t: WrapMode = "repeat"
    mag_filter: FilterMode = "linear"
    min_filter: FilterMode = "linear"
    mipmap_filter: FilterMode | None = "linear"

    def key(self) -> tuple:
        """Hashable identity used to share GPU samplers."""
        return (
            self.wrap_s,
            self.wrap_t,
            self.mag_filter,
            self.min_filter,
            self.mipmap_filter,
        )


@dataclass(eq=False)
class Texture:
    """An RGBA8 image used by materials.

    Attributes
    ----------
    image
        ``(height, width, 4)`` uint8 array, rows top to bottom.
    srgb
        True for colour data (base colour, emissive), decoded from sRGB by the
        sampler; False for data (normal, metallic-roughness, occlusion).
    sampler
        How the texture is filtered and wrapped.
    name
        Where the texture came from (a file name or a label), used in messages.
    placeholder
        True when this stands in for an image that could not be read.
    """

    image: np.ndarray
    srgb: bool = True
    sampler: Sampler = field(default_factory=Sampler)
    name: str = ""
    placeholder: bool = False
    id: int = field(default_factory=lambda: next(_ids), init=False)

    def __post_init__(self) -> None:
        img = np.asarray(self.image)
        if img.ndim != 3 or img.shape[2] != 4 or img.dtype != np.uint8:
            raise InputError(
                f"texture {self.name!r}: image must be (H, W, 4) uint8, "
                f"got shape {img.shape} dtype {img.dtype}"
            )
        if img.shape[0] < 1 or img.shape[1] < 1:
            raise InputError(f"texture {self.name!r}: image is empty")
        self.image = np.ascontiguousarray(img)


@dataclass(eq=False)
class TextureRef:
    """A material's use of a texture.

    Attributes
    ----------
    texture
        The texture.
    texcoord
        Which UV set: 0 (``Primitive.uvs``) or 1 (``Primitive.uvs1``).
    scale
        Normal-map scale or occlusion strength; unused for other slots.
    uv_offset, uv_rotation, uv_scale
        ``KHR_texture_transform``: the UVs are scaled, then rotated by
        ``uv_rotation`` radians, then offset, before the texture is read.
    """

    texture: Texture
    texcoord: int = 0
    scale: float = 1.0
    uv_offset: tuple[float, float] = (0.0, 0.0)
    uv_rotation: float = 0.0
    uv_scale: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        if self.texcoord not in (0, 1):
            raise InputError(
                f"texture {self.texture.name!r}: texcoord must be 0 or 1, "
                f"got {self.texcoord!r}"
            )
        vals = (*self.uv_offset, self.uv_rotation, *self.uv_scale)
        if len(vals) != 5 or not all(math.isfinite(float(v)) for v in vals):
            raise InputError(
                f"texture {self.texture.name!r}: uv_offset and uv_scale need 2 "
                "finite numbers each and uv_rotation 1"
            )

    def uv_matrix(self) -> np.ndarray:
        """The ``(2, 3)`` affine map from mesh UVs to texture UVs: translation
        * rotation * scale, as the KHR_texture_transform specification writes it
        (github.com/KhronosGroup/glTF, extensions/2.0/Khronos/
        KHR_texture_transform)."""
        c, s = math.cos(self.uv_rotation), math.sin(self.uv_rotation)
        sx, sy = self.uv_scale
        ox, oy = self.uv_offset
        # Rows (cos, sin) and (-sin, cos): the rotation the Khronos sample
        # model TextureTransformTest checks (its arrow meets the green marker;
        # the opposite sign meets the red one) and the Khronos sample viewer
        # applies.
        return np.array([[c * sx, s * sy, ox], [-s * sx, c * sy, oy]], np.float64)


@dataclass(eq=False)
class Material(_Tracked):
    """A glTF 2.0 metallic-roughness material.

    Attributes
    ----------
    name
        Name used in messages.
    base_color_factor
        Linear RGBA multiplier, each in [0, 1]. Default white.
    base_color_texture
        sRGB RGBA texture, multiplied by the factor.
    metallic_factor, roughness_factor
        In [0, 1]; defaults 1 and 1 as in glTF.
    metallic_roughness_texture
        Linear texture: roughness in G, metallic in B.
    normal_texture
        Tangent-space normal map; ``scale`` is the normal scale.
    occlusion_texture
        Ambient occlusion in R; ``scale`` is the strength in [0, 1].
    emissive_factor
        Linear RGB, each in [0, 1].
    emissive_texture
        sRGB texture, multiplied by the factor.
    emissive_strength
        ``KHR_materials_emissive_strength`` multiplier, finite and >= 0; clamped
        to :data:`MAX_INTENSITY` with a warning when constructed. Default 1.
    ior
        ``KHR_materials_ior`` index of refraction, finite and >= 1. Default
        1.5. A dielectric reflects ((ior - 1) / (ior + 1))^2 of the light at
        normal incidence (0.04 at 1.5).
    specular_factor, specular_texture
        ``KHR_materials_specular`` strength in [0, 1] (default 1), times the
        texture's alpha (linear): it scales the dielectric's reflectance at
        normal incidence and at grazing angles (F90). 0 reflects nothing.
    specular_color_factor, specular_color_texture
        ``KHR_materials_specular`` linear RGB tint of the dielectric's F0,
        each finite and >= 0 (values above 1 let a low ior reach a higher F0;
        F0 is clamped to 1), times the sRGB texture's RGB. Default white.
    clearcoat_factor, clearcoat_texture
        ``KHR_materials_clearcoat`` coat strength in [0, 1] (default 0: no
        coat), times the texture's R (linear).
    clearcoat_roughness_factor, clearcoat_roughness_texture
        The coat's perceptual roughness in [0, 1] (default 0), times the
        texture's G (linear).
    clearcoat_normal_texture
        The coat's tangent-space normal map (``scale`` is its normal scale);
        without it the coat follows the geometric normal, not the base's map.
    alpha_mode
        ``"OPAQUE"``, ``"MASK"`` (cut out below ``alpha_cutoff``) or ``"BLEND"``.
    alpha_cutoff
        Threshold in [0, 1] for ``MASK``. Default 0.5.
    double_sided
        Render back faces, with flipped normals.
    """

    name: str = "material"
    base_color_factor: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    base_color_texture: TextureRef | None = None
    metallic_factor: float = 1.0
    roughness_factor: float = 1.0
    metallic_roughness_texture: TextureRef | None = None
    normal_texture: TextureRef | None = None
    occlusion_texture: TextureRef | None = None
    emissive_factor: tuple[float, float, float] = (0.0, 0.0, 0.0)
    emissive_texture: TextureRef | None = None
    emissive_strength: float = 1.0
    alpha_mode: AlphaMode = "OPAQUE"
    ior: float = 1.5
    alpha_cutoff: float = 0.5
    double_sided: bool = False
    specular_factor: float = 1.0
    specular_texture: TextureRef | None = None
    specular_color_factor: tuple[float, float, float] = (1.0, 1.0, 1.0)
    specular_color_texture: TextureRef | None = None
    clearcoat_factor: float = 0.0
    clearcoat_texture: TextureRef | None = None
    clearcoat_roughness_factor: float = 0.0
    clearcoat_roughness_texture: TextureRef | None = None
    clearcoat_normal_texture: TextureRef | None = None
    id: int = field(default_factory=lambda: next(_ids), init=False)

    _TRACK: ClassVar[dict[str, int]] = {
        **{
            f: _MATERIAL
            for f in (
                "base_color_factor",
                "metallic_factor",
                "roughness_factor",
                "emissive_factor",
                "emissive_strength",
                "alpha_cutoff",
                "ior",
                "specular_factor",
                "specular_color_factor",
                "clearcoat_factor",
                "clearcoat_roughness_factor",
            )
        },
        **{
            f: _STRUCTURE
            for f in (
                "base_color_texture",
                "metallic_roughness_texture",
                "normal_texture",
                "occlusion_texture",
                "emissive_texture",
                "alpha_mode",
                "double_sided",
                "specular_texture",
                "specular_color_texture",
                "clearcoat_texture",
                "clearcoat_roughness_texture",
                "clearcoat_normal_texture",
            )
        },
    }

    # Every value field is checked again when assigned (the texture slots are
    # checked by their own types).
    _CHECKED: ClassVar[frozenset[str]] = frozenset(
        k for k, kind in _TRACK.items() if kind == _MATERIAL
    ) | {"alpha_mode"}

    def _check(self) -> None:
        if self.alpha_mode not in ("OPAQUE", "MASK", "BLEND"):
            raise InputError(
                f"material {self.name!r}: alpha_mode must be OPAQUE, MASK or BLEND, "
                f"got {self.alpha_mode!r}"
            )
        for fname in (
            "metallic_factor",
            "roughness_factor",
            "alpha_cutoff",
            "specular_factor",
            "clearcoat_factor",
            "clearcoat_roughness_factor",
        ):
            v = getattr(self, fname)
            if not 0.0 <= v <= 1.0:
                raise InputError(
                    f"material {self.name!r}: {fname} must be in [0, 1], got {v}"
                )
        if not 0 <= self.emissive_strength < math.inf:
            raise InputError(
                f"material {self.name!r}: emissive_strength must be finite and "
                f">= 0, got {self.emissive_strength}"
            )
        if not 1.0 <= self.ior < math.inf:
            raise InputError(
                f"material {self.name!r}: ior must be finite and >= 1, got {self.ior}"
            )
        if self.emissive_strength > MAX_INTENSITY:
            log.warning(
                "material %r: emissive_strength %g is beyond %g, which the GPU's "
                "32-bit shading cannot hold; clamped to %g",
                self.name,
                self.emissive_strength,
                MAX_INTENSITY,
                MAX_INTENSITY,
            )
            self.emissive_strength = MAX_INTENSITY
        self.base_color_factor = tuple(float(x) for x in self.base_color_factor)
        self.emissive_factor = tuple(float(x) for x in self.emissive_factor)
        if len(self.base_color_factor) != 4 or len(self.emissive_factor) != 3:
            raise InputError(
                f"material {self.name!r}: base_color_factor needs 4 values and "
                "emissive_factor 3"
            )
        color = tuple(float(x) for x in self.specular_color_factor)
        if len(color) != 3 or not all(0.0 <= c < math.inf for c in color):
            raise InputError(
                f"material {self.name!r}: specular_color_factor needs 3 finite "
                f"values >= 0, got {self.specular_color_factor!r}"
            )
        self.specular_color_factor = color

    @property
    def has_clearcoat(self) -> bool:
        """Whether the material has a coat (``clearcoat_factor`` > 0): its
        pipelines are the coated variant."""
        return self.clearcoat_factor > 0.0

    def textures(self) -> list[TextureRef]:
        """The texture slots that are set."""
        return [
            t
            for t in (
                self.base_color_texture,
                self.metallic_roughness_texture,
                self.normal_texture,
                self.occlusion_texture,
                self.emissive_texture,
                self.specular_texture,
                self.specular_color_texture,
                self.clearcoat_texture,
                self.clearcoat_roughness_texture,
                self.clearcoat_normal_texture,
            )
            if t is not None
        ]


@dataclass(eq=False)
class Primitive(_Tracked):
    """Indexed triangles with one material.

    Attributes
    ----------
    positions
        ``(N, 3)`` float32 object-space positions, finite and within
        :data:`MAX_COORDINATE`.
    indices
        ``(3T,)`` uint32 triangle-list indices.
    normals
        ``(N, 3)`` float32, computed (area-weighted) when None. Given normals
        of zero length (or too short or long to normalize in 32-bit floats) are
        replaced by computed ones, with a warning.
    tangents
        ``(N, 4)`` float32 with handedness in w, computed from UVs when None.
    uvs
        ``(N, 2)`` float32 UV set 0; zeros when None.
    uvs1
        ``(N, 2)`` float32 UV set 1 (``TEXCOORD_1``), read by textures whose
        ``texcoord`` is 1; when None those read set 0.
    material
        The material; a default grey one when None.
    """

    positions: np.ndarray
    indices: np.ndarray | None = None
    normals: np.ndarray | None = None
    tangents: np.ndarray | None = None
    uvs: np.ndarray | None = None
    material: Material | None = None
    uvs1: np.ndarray | None = None
    id: int = field(default_factory=lambda: next(_ids), init=False)

    _TRACK: ClassVar[dict[str, int]] = {
        f: _STRUCTURE
        for f in (
            "positions",
            "indices",
            "normals",
            "tangents",
            "uvs",
            "uvs1",
            "material",
        )
    }

    def __post_init__(self) -> None:
        p = np.ascontiguousarray(self.positions, dtype=np.float32)
        if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
            raise InputError(f"primitive positions must be (N, 3), got {p.shape}")
        check_positions(p, "primitive positions")
        self.positions = p
        n = len(p)
        if self.indices is None:
            if n % 3:
                raise InputError("non-indexed primitive needs a multiple of 3 vertices")
            self.indices = np.arange(n, dtype=np.uint32)
        idx = np.ascontiguousarray(self.indices, dtype=np.uint32).reshape(-1)
        if len(idx) % 3:
            raise InputError(f"index count {len(idx)} is not a multiple of 3")
        if len(idx) and int(idx.max()) >= n:
            raise InputError(f"index {int(idx.max())} out of range for {n} vertices")
        self.indices = idx
        if self.uvs is None:
            self.uvs = np.zeros((n, 2), np.float32)
        self.uvs = np.ascontiguousarray(self.uvs, dtype=np.float32).reshape(n, 2)
        if self.uvs1 is not None:
            self.uvs1 = np.ascontiguousarray(self.uvs1, dtype=np.float32).reshape(n, 2)
        supplied = self.normals is not None
        if not supplied:
            self.normals = compute_normals(p, idx)
        self.normals = np.ascontiguousarray(self.normals, dtype=np.float32).reshape(
            n, 3
        )
        bad = 0
        if supplied:
            self.normals, bad = repair_normals(self.normals, p, idx)
        if bad:
            log.warning(
                "primitive with material %r: %d of %d normals have zero length "
                "(or cannot be normalized); replaced by normals of its triangles",
                self.material.name if self.material is not None else "default",
                bad,
                n,
            )
        if self.tangents is None:
            self.tangents = compute_tangents(p, self.normals, self.uvs, idx)
        self.tangents = np.ascontiguousarray(self.tangents, dtype=np.float32).reshape(
            n, 4
        )
        if self.material is None:
            self.material = Material(
                name="default", metallic_factor=0.0, roughness_factor=0.5
            )

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Object-space axis-aligned bounds ``(min, max)``."""
        return self.positions.min(axis=0), self.positions.max(axis=0)


@dataclass(eq=False)
class Mesh(_Tracked):
    """A list of primitives, shared by every node that references it."""

    primitives: list[Primitive]
    name: str = "mesh"
    id: int = field(default_factory=lambda: next(_ids), init=False)

    _TRACK: ClassVar[dict[str, int]] = {"primitives": _STRUCTURE}
    _LISTS: ClassVar[frozenset[str]] = frozenset({"primitives"})

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Object-space bounds over all primitives."""
        lo = np.min([p.bounds[0] for p in self.primitives], axis=0)
        hi = np.max([p.bounds[1] for p in self.primitives], axis=0)
        return lo, hi


@dataclass(eq=False)
class Light(_Tracked):
    """A punctual light (``KHR_lights_punctual``). It shines down the node's -Z.

    Attributes
    ----------
    kind
        ``"directional"``, ``"point"`` or ``"spot"``.
    color
        Linear RGB, each >= 0.
    intensity
        Candela for point and spot, lux for directional; finite and >= 0. When
        constructed, an intensity whose product with the brightest colour
        channel passes :data:`MAX_INTENSITY` is clamped with a warning, when
        constructed and when assigned later.
    range
        Distance in metres where a point/spot light's influence reaches zero
        (smoothly); None for unbounded (inverse-square only).
    inner_cone_angle, outer_cone_angle
        Spot cone angles in radians, 0 <= inner < outer <= pi/2.
    cast_shadows
        Whether the light casts shadows: the first such directional light is
        the sun, with its own map; spot and point lights share an atlas
        (:class:`~ember.Shadows` ``local_budget`` of them a frame). From glTF,
        the light's ``extras.cast_shadows``.
    """

    kind: Literal["directional", "point", "spot"] = "point"
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    range: float | None = None
    inner_cone_angle: float = 0.0
    outer_cone_angle: float = np.pi / 4
    cast_shadows: bool = True
    name: str = "light"

    _TRACK: ClassVar[dict[str, int]] = {
        f: _LIGHT
        for f in (
            "kind",
            "color",
            "intensity",
            "range",
            "inner_cone_angle",
            "outer_cone_angle",
            "cast_shadows",
        )
    }

    _CHECKED: ClassVar[frozenset[str]] = frozenset(_TRACK) - {"cast_shadows"}

    def _check(self) -> None:
        if self.kind not in ("directional", "point", "spot"):
            raise InputError(
                f"light {self.name!r}: kind must be directional, point or spot, "
                f"got {self.kind!r}"
            )
        if not 0 <= self.intensity < math.inf:
            raise InputError(
                f"light {self.name!r}: intensity must be finite and >= 0, got "
                f"{self.intensity}"
            )
        if self.range is not None and not self.range > 0:
            raise InputError(
                f"light {self.name!r}: range must be > 0 (or None), got {self.range}"
            )
        if any(not 0 <= c < math.inf for c in self.color):
            raise InputError(
                f"light {self.name!r}: color must be finite and >= 0, got {self.color}"
            )
        if self.kind == "spot" and not (
            0 <= self.inner_cone_angle < self.outer_cone_angle <= np.pi / 2 + 1e-6
        ):
            raise InputError(
                f"light {self.name!r}: need 0 <= inner_cone_angle < outer_cone_angle "
                f"<= pi/2, got {self.inner_cone_angle}, {self.outer_cone_angle}"
            )
        self.color = tuple(float(c) for c in self.color)
        # What the shader multiplies: the brightest channel times the intensity.
        peak = max(self.color) * self.intensity
        if peak > MAX_INTENSITY:
            clamped = self.intensity * (MAX_INTENSITY / peak)
            log.warning(
                "light %r: intensity %g times color %s is beyond %g, which the "
                "GPU's 32-bit shading cannot hold; clamped the intensity to %g",
                self.name,
                self.intensity,
                self.color,
                MAX_INTENSITY,
                clamped,
            )
            self.intensity = clamped


@dataclass(eq=False)
class Camera(_Tracked):
    """A perspective camera looking down the node's -Z.

    Attributes
    ----------
    yfov
        Vertical field of view in radians, in (0, pi). Default 0.8 (~46 deg).
    znear
        Near plane distance in metres, > 0. Default 0.05.
    zfar
        Far plane in metres, or None for an infinite far plane (the default).
    aspect
        Width / height the camera was authored for (glTF ``aspectRatio``), or
        None. Images always use the render target's aspect with this vertical
        field of view, so nothing is stretched; the value is kept for tools that
        pick an output size.
    """

    yfov: float = 0.8
    znear: float = 0.05
    zfar: float | None = None
    aspect: float | None = None
    name: str = "camera"

    _TRACK: ClassVar[dict[str, int]] = {
        f: _CAMERA for f in ("yfov", "znear", "zfar", "aspect")
    }

    def __post_init__(self) -> None:
        if not 0 < self.yfov < np.pi:
            raise InputError(
                f"camera {self.name!r}: yfov must be in (0, pi), got {self.yfov}"
            )
        if not self.znear > 0:
            raise InputError(
                f"camera {self.name!r}: znear must be > 0, got {self.znear}"
            )
        if self.zfar is not None and not self.zfar > self.znear:
            raise InputError(
                f"camera {self.name!r}: zfar must be > znear, got {self.zfar}"
            )

    def projection(self, aspect: float) -> np.ndarray:
        """Reversed-Z perspective matrix (near -> depth 1, far -> depth 0), WebGPU
        clip space (depth in [0, 1])."""
        a = aspect
        f = 1.0 / np.tan(self.yfov / 2)
        n = self.znear
        m = np.zeros((4, 4), np.float64)
        m[0, 0] = f / a
        m[1, 1] = f
        m[3, 2] = -1.0
        if self.zfar is None:
            m[2, 2] = 0.0
            m[2, 3] = n
        else:
            fa = self.zfar
            m[2, 2] = n / (fa - n)
            m[2, 3] = fa * n / (fa - n)
        return m


@dataclass(eq=False)
class Node(_Tracked):
    """A transform in the hierarchy, optionally holding a mesh, light or camera.

    The local transform is ``matrix`` when given, else T * R * S. Setting
    ``translation``, ``rotation``, ``scale`` or ``matrix`` moves the node (the
    renderer updates its instances in place); changing ``mesh``, ``light``,
    ``camera`` or ``children`` changes the scene's structure.
    """

    name: str = "node"
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    matrix: np.ndarray | None = None
    children: list[Node] = field(default_factory=list)
    mesh: Mesh | None = None
    light: Light | None = None
    camera: Camera | None = None
    id: int = field(default_factory=lambda: next(_ids), init=False)

    _TRACK: ClassVar[dict[str, int]] = {
        **{f: _TRANSFORM for f in ("translation", "rotation", "scale", "matrix")},
        **{f: _STRUCTURE for f in ("children", "mesh", "light", "camera")},
    }
    _LISTS: ClassVar[frozenset[str]] = frozenset({"children"})

    def local_matrix(self) -> np.ndarray:
        """The local 4x4 transform (float64)."""
        if self.matrix is not None:
            return np.asarray(self.matrix, np.float64).reshape(4, 4)
        return trs_matrix(self.translation, self.rotation, self.scale)

    def add(self, *children: Node) -> Node:
        """Append children; returns self."""
        self.children.extend(children)
        return self


@dataclass(eq=False)
class Scene(_Tracked):
    """Root nodes plus scene-wide lighting defaults.

    Attributes
    ----------
    nodes
        Root nodes.
    name
        Name used in messages.
    sky_color, ground_color
        Linear RGB radiance of the ambient hemisphere (zenith and nadir), used for
        the ambient term and the sky background.
    animations
        :class:`~ember.scene.animation.Animation` objects (a glTF file's
        animations); :meth:`animate` poses them.
    """

    nodes: list[Node] = field(default_factory=list)
    name: str = "scene"
    sky_color: tuple[float, float, float] = (0.35, 0.45, 0.65)
    ground_color: tuple[float, float, float] = (0.12, 0.11, 0.10)
    version: int = 0
    animations: list = field(default_factory=list)

    _TRACK: ClassVar[dict[str, int]] = {"nodes": _STRUCTURE}
    _LISTS: ClassVar[frozenset[str]] = frozenset({"nodes"})

    def add(self, *nodes: Node) -> Scene:
        """Append root nodes; returns self."""
        self.nodes.extend(nodes)
        self.touch()
        return self

    def touch(self) -> None:
        """Mark the scene changed so the renderer re-uploads it."""
        self.version += 1

    def animate(self, t: float, *, loop: bool = True) -> None:
        """Pose every animation at ``t`` seconds (each looping over its own
        length when ``loop``): its nodes' translation, rotation and scale
        change, which the renderer follows in place."""
        for a in self.animations:
            a.apply(t, loop=loop)

    def walk(self) -> Iterator[tuple[Node, np.ndarray]]:
        """Every node with its world matrix, depth first."""
        stack = [(n, np.eye(4)) for n in reversed(self.nodes)]
        while stack:
            node, parent = stack.pop()
            world = parent @ node.local_matrix()
            yield node, world
            for c in reversed(node.children):
                stack.append((c, world))

    def mesh_instances(self) -> list[tuple[Node, Mesh, np.ndarray]]:
        """``(node, mesh, world)`` for every node with a mesh."""
        return [(n, n.mesh, w) for n, w in self.walk() if n.mesh is not None]

    def lights(self) -> list[tuple[Node, Light, np.ndarray]]:
        """``(node, light, world)`` for every node with a light."""
        return [(n, n.light, w) for n, w in self.walk() if n.light is not None]

    def cameras(self) -> list[tuple[Node, Camera, np.ndarray]]:
        """``(node, camera, world)`` for every node with a camera."""
        return [(n, n.camera, w) for n, w in self.walk() if n.camera is not None]

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """World-space bounds of all meshes; a unit box around the origin if none."""
        los, his = [], []
        for _, mesh, world in self.mesh_instances():
            lo, hi = mesh.bounds
            corners = np.array(
                [
                    [x, y, z, 1.0]
                    for x in (lo[0], hi[0])
                    for y in (lo[1], hi[1])
                    for z in (lo[2], hi[2])
                ]
            )
            wc = corners @ world.T
            los.append(wc[:, :3].min(axis=0))
            his.append(wc[:, :3].max(axis=0))
        if not los:
            return -np.ones(3), np.ones(3)
        return np.min(los, axis=0), np.max(his, axis=0)


def quat_to_matrix(q) -> np.ndarray:
    """3x3 rotation matrix from a unit quaternion ``(x, y, z, w)``."""
    x, y, z, w = (float(v) for v in q)
    n = x * x + y * y + z * z + w * w
    if n < 1e-12:
        return np.eye(3)
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def trs_matrix(t, r, s) -> np.ndarray:
    """4x4 matrix from translation, quaternion ``(x, y, z, w)`` and scale."""
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(r) * np.asarray(s, np.float64)[None, :]
    m[:3, 3] = t
    return m


def check_positions(positions: np.ndarray, what: str) -> None:
    """Raise :class:`InputError` naming ``what`` when a coordinate is NaN,
    infinite or beyond :data:`MAX_COORDINATE`."""
    if not len(positions):
        return
    with np.errstate(invalid="ignore"):
        big = float(np.max(np.abs(positions)))
    if not big <= MAX_COORDINATE:
        got = "NaN or infinite values" if not math.isfinite(big) else f"{big:g}"
        raise InputError(
            f"{what}: coordinates must be finite and within +-{MAX_COORDINATE:g} "
            f"(the GPU squares them in 32-bit floats), got {got}"
        )


def repair_normals(
    normals: np.ndarray, positions: np.ndarray, indices: np.ndarray
) -> tuple[np.ndarray, int]:
    """``(normals, how many were replaced)``: normals of zero length, or too
    short or long to normalize in 32-bit floats, or not finite, replaced by the
    area-weighted normals of the triangles (:func:`compute_normals`)."""
    with np.errstate(over="ignore", invalid="ignore"):
        length = np.linalg.norm(normals.astype(np.float64), axis=1)
    bad = ~((length > _MIN_NORMAL_LENGTH) & (length < 1.0 / _MIN_NORMAL_LENGTH))
    count = int(bad.sum())
    if not count:
        return normals, 0
    out = normals.copy()
    out[bad] = compute_normals(positions, indices)[bad]
    return out, count


def compute_normals(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """Area-weighted smooth vertex normals."""
    p = positions.astype(np.float64)
    tri = indices.reshape(-1, 3)
    fn = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    n = np.zeros_like(p)
    for k in range(3):
        np.add.at(n, tri[:, k], fn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(length > 1e-20, n / np.maximum(length, 1e-20), [0.0, 1.0, 0.0])
    return n.astype(np.float32)


def compute_tangents(
    positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray, indices: np.ndarray
) -> np.ndarray:
    """Per-vertex tangents from UV gradients (Lengyel 2001), Gram-Schmidt
    orthogonalised against the normal, handedness in w. Vertices whose UVs are
    degenerate get an arbitrary tangent perpendicular to the normal."""
    p = positions.astype(np.float64)
    uv = uvs.astype(np.float64)
    nrm = normals.astype(np.float64)
    tri = indices.reshape(-1, 3)
    e1 = p[tri[:, 1]] - p[tri[:, 0]]
    e2 = p[tri[:, 2]] - p[tri[:, 0]]
    d1 = uv[tri[:, 1]] - uv[tri[:, 0]]
    d2 = uv[tri[:, 2]] - uv[tri[:, 0]]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    ok = np.abs(det) > 1e-20
    r = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)[:, None]
    sdir = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * r
    tdir = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * r
    tan1 = np.zeros_like(p)
    tan2 = np.zeros_like(p)
    for k in range(3):
        np.add.at(tan1, tri[:, k], sdir)
        np.add.at(tan2, tri[:, k], tdir)
    t = tan1 - nrm * np.sum(nrm * tan1, axis=1, keepdims=True)
    length = np.linalg.norm(t, axis=1, keepdims=True)
    # Fallback: any vector perpendicular to the normal.
    helper = np.where(np.abs(nrm[:, 0:1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    alt = np.cross(helper, nrm)
    alt /= np.maximum(np.linalg.norm(alt, axis=1, keepdims=True), 1e-20)
    t = np.where(length > 1e-12, t / np.maximum(length, 1e-20), alt)
    w = np.where(np.sum(np.cross(nrm, t) * tan2, axis=1) < 0.0, -1.0, 1.0)
    return np.concatenate([t, w[:, None]], axis=1).astype(np.float32)
