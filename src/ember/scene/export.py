"""Write a :class:`~ember.scene.model.Scene` as a binary glTF 2.0 file (``.glb``).

The JSON is built by hand so the output contains exactly what the scene holds:
one glTF mesh per :class:`Mesh` object (nodes that share a mesh keep sharing it),
textures embedded as PNG, lights as ``KHR_lights_punctual`` and perspective
cameras. Reading the file back with :func:`ember.scene.gltf.load_gltf` gives the
same geometry, materials, lights, cameras and node transforms.
"""

from __future__ import annotations

import json
import os
import struct
from typing import Any

import numpy as np

from ember.errors import EmberError
from ember.scene.images import encode_png
from ember.scene.model import (
    Camera,
    Light,
    Material,
    Mesh,
    Node,
    Primitive,
    Sampler,
    Scene,
    Texture,
    TextureRef,
)

__all__ = ["write_glb"]

_ARRAY_BUFFER = 34962
_ELEMENT_ARRAY_BUFFER = 34963
_FLOAT = 5126
_UINT = 5125

_WRAP = {"repeat": 10497, "clamp-to-edge": 33071, "mirror-repeat": 33648}
_MAG = {"nearest": 9728, "linear": 9729}
_MIN = {
    ("nearest", None): 9728,
    ("linear", None): 9729,
    ("nearest", "nearest"): 9984,
    ("linear", "nearest"): 9985,
    ("nearest", "linear"): 9986,
    ("linear", "linear"): 9987,
}


def write_glb(
    scene: Scene, path: str | os.PathLike[str], *, overwrite: bool = False
) -> None:
    """Write ``scene`` to ``path`` as a ``.glb`` file.

    Parameters
    ----------
    scene
        The scene to write. Nodes with a ``matrix`` keep it; others are written
        as translation/rotation/scale.
    path
        Destination; must end in ``.glb``.
    overwrite
        Replace an existing file. Without it an existing file is an error.

    Raises
    ------
    InputError
        The file exists (and ``overwrite`` is False), the name does not end in
        ``.glb`` or its folder does not exist.

    Notes
    -----
    glTF has no place for a few model fields, so they do not survive a round
    trip: ``Texture.srgb`` (a reader infers it from the material slot) and
    the scene's sky and ground colours. ``Light.cast_shadows`` is written as
    the light's ``extras.cast_shadows`` when false.
    """
    from ..io import check_writable, write_atomic

    p = check_writable(path, overwrite=overwrite, what="scene", suffixes=(".glb",))
    data = _GlbWriter(scene).build()
    # Beside the target and renamed: a failed write never leaves a
    # half-written file under the final name.
    write_atomic(p, data)


def _floats(values: Any) -> list[float]:
    return [float(v) for v in values]


class _GlbWriter:
    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.bin = bytearray()
        self.doc: dict[str, Any] = {
            "asset": {"version": "2.0", "generator": "ember"},
        }
        self.nodes: list[dict] = []
        self.meshes: list[dict] = []
        self.accessors: list[dict] = []
        self.views: list[dict] = []
        self.materials: list[dict] = []
        self.textures: list[dict] = []
        self.images: list[dict] = []
        self.samplers: list[dict] = []
        self.cameras: list[dict] = []
        self.lights: list[dict] = []
        self.extensions_used: set[str] = set()
        self._mesh_ids: dict[int, int] = {}
        self._material_ids: dict[int, int] = {}
        self._texture_ids: dict[int, int] = {}
        self._image_ids: dict[int, int] = {}
        self._sampler_ids: dict[tuple, int] = {}
        self._camera_ids: dict[int, int] = {}
        self._light_ids: dict[int, int] = {}
        self._array_ids: dict[tuple, int] = {}
        self._arrays: list[np.ndarray] = []

    # -- output ------------------------------------------------------------- #

    def build(self) -> bytes:
        roots = [self._node(n) for n in self.scene.nodes]
        scene_def: dict[str, Any] = {"name": self.scene.name}
        if roots:
            scene_def["nodes"] = roots
        doc = self.doc
        doc["scene"] = 0
        doc["scenes"] = [scene_def]
        for key, items in (
            ("nodes", self.nodes),
            ("meshes", self.meshes),
            ("materials", self.materials),
            ("textures", self.textures),
            ("images", self.images),
            ("samplers", self.samplers),
            ("cameras", self.cameras),
            ("accessors", self.accessors),
            ("bufferViews", self.views),
        ):
            if items:
                doc[key] = items
        if self.lights:
            doc["extensions"] = {"KHR_lights_punctual": {"lights": self.lights}}
            self.extensions_used.add("KHR_lights_punctual")
        if self.extensions_used:
            doc["extensionsUsed"] = sorted(self.extensions_used)
        if self.bin:
            doc["buffers"] = [{"byteLength": len(self.bin)}]

        js = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
        js += b" " * (-len(js) % 4)  # JSON chunk is padded with spaces
        binary = bytes(self.bin) + b"\0" * (-len(self.bin) % 4)
        total = 12 + 8 + len(js) + (8 + len(binary) if binary else 0)
        out = bytearray(struct.pack("<4sII", b"glTF", 2, total))
        out += struct.pack("<II", len(js), 0x4E4F534A) + js
        if binary:
            out += struct.pack("<II", len(binary), 0x004E4942) + binary
        return bytes(out)

    def _blob(self, data: bytes, target: int | None = None) -> int:
        # Every view starts 4-byte aligned, which satisfies all component types.
        self.bin += b"\0" * (-len(self.bin) % 4)
        view: dict[str, Any] = {
            "buffer": 0,
            "byteOffset": len(self.bin),
            "byteLength": len(data),
        }
        if target is not None:
            view["target"] = target
        self.bin += data
        self.views.append(view)
        return len(self.views) - 1

    def _accessor(
        self,
        arr: np.ndarray,
        kind: str,
        ctype: int,
        target: int,
        bounds: bool = False,
    ) -> int:
        # Primitives that share arrays (as the loader makes them) share accessors.
        key = (arr.__array_interface__["data"][0], arr.shape, arr.dtype.str, kind)
        if key in self._array_ids:
            return self._array_ids[key]
        view = self._blob(np.ascontiguousarray(arr).tobytes(), target)
        acc: dict[str, Any] = {
            "bufferView": view,
            "componentType": ctype,
            "count": int(arr.shape[0]),
            "type": kind,
        }
        if bounds:
            acc["min"] = _floats(arr.min(axis=0))
            acc["max"] = _floats(arr.max(axis=0))
        self.accessors.append(acc)
        # Hold the array so its address cannot be reused by another one while
        # the address is a cache key.
        self._arrays.append(arr)
        self._array_ids[key] = len(self.accessors) - 1
        return self._array_ids[key]

    # -- nodes -------------------------------------------------------------- #

    def _node(self, root: Node) -> int:
        """Write ``root`` and everything below it, parents before children.

        Iterative, with the nodes of the current path in a set, so that a deep
        hierarchy neither hits the recursion limit nor costs its depth squared.
        """
        index = len(self.nodes)
        on_path: set[int] = set()
        # ("enter", node, parent's JSON or None) and ("leave", node, None).
        stack: list[tuple[str, Node, dict | None]] = [("enter", root, None)]
        while stack:
            step, node, parent = stack.pop()
            if step == "leave":
                on_path.discard(id(node))
                continue
            if id(node) in on_path:
                raise EmberError(f"node {node.name!r} is its own ancestor")
            on_path.add(id(node))
            out = self._node_json(node)
            # glTF nodes have one parent, so a Node object placed twice in the
            # tree is written twice; what it holds (mesh, camera, light) stays
            # shared.
            self.nodes.append(out)
            if parent is not None:
                parent.setdefault("children", []).append(len(self.nodes) - 1)
            stack.append(("leave", node, None))
            stack.extend(("enter", c, out) for c in reversed(node.children))
        return index

    def _node_json(self, node: Node) -> dict[str, Any]:
        out: dict[str, Any] = {"name": node.name}
        if node.matrix is not None:
            m = np.asarray(node.matrix, np.float64).reshape(4, 4)
            out["matrix"] = _floats(m.T.reshape(-1))  # glTF is column-major
        else:
            if tuple(node.translation) != (0.0, 0.0, 0.0):
                out["translation"] = _floats(node.translation)
            if tuple(node.rotation) != (0.0, 0.0, 0.0, 1.0):
                out["rotation"] = _floats(node.rotation)
            if tuple(node.scale) != (1.0, 1.0, 1.0):
                out["scale"] = _floats(node.scale)
        if node.mesh is not None:
            out["mesh"] = self._mesh(node.mesh)
        if node.camera is not None:
            out["camera"] = self._camera(node.camera)
        if node.light is not None:
            light = self._light(node.light)
            out["extensions"] = {"KHR_lights_punctual": {"light": light}}
        return out

    def _mesh(self, mesh: Mesh) -> int:
        if id(mesh) not in self._mesh_ids:
            prims = [self._primitive(p) for p in mesh.primitives]
            self.meshes.append({"name": mesh.name, "primitives": prims})
            self._mesh_ids[id(mesh)] = len(self.meshes) - 1
        return self._mesh_ids[id(mesh)]

    def _primitive(self, prim: Primitive) -> dict:
        f32 = np.float32
        attrs = {
            "POSITION": self._accessor(
                prim.positions.astype(f32, copy=False),
                "VEC3",
                _FLOAT,
                _ARRAY_BUFFER,
                bounds=True,
            ),
            "NORMAL": self._accessor(
                prim.normals.astype(f32, copy=False), "VEC3", _FLOAT, _ARRAY_BUFFER
            ),
            "TANGENT": self._accessor(
                prim.tangents.astype(f32, copy=False), "VEC4", _FLOAT, _ARRAY_BUFFER
            ),
            "TEXCOORD_0": self._accessor(
                prim.uvs.astype(f32, copy=False), "VEC2", _FLOAT, _ARRAY_BUFFER
            ),
        }
        if prim.uvs1 is not None:
            attrs["TEXCOORD_1"] = self._accessor(
                prim.uvs1.astype(f32, copy=False), "VEC2", _FLOAT, _ARRAY_BUFFER
            )
        indices = self._accessor(
            prim.indices.astype(np.uint32, copy=False).reshape(-1, 1),
            "SCALAR",
            _UINT,
            _ELEMENT_ARRAY_BUFFER,
        )
        return {
            "attributes": attrs,
            "indices": indices,
            "material": self._material(prim.material),
            "mode": 4,
        }

    # -- materials and textures -------------------------------------------- #

    def _material(self, mat: Material) -> int:
        if id(mat) in self._material_ids:
            return self._material_ids[id(mat)]
        pbr: dict[str, Any] = {
            "baseColorFactor": _floats(mat.base_color_factor),
            "metallicFactor": float(mat.metallic_factor),
            "roughnessFactor": float(mat.roughness_factor),
        }
        if mat.base_color_texture is not None:
            pbr["baseColorTexture"] = self._texture_info(mat.base_color_texture)
        if mat.metallic_roughness_texture is not None:
            pbr["metallicRoughnessTexture"] = self._texture_info(
                mat.metallic_roughness_texture
            )
        out: dict[str, Any] = {"name": mat.name, "pbrMetallicRoughness": pbr}
        if mat.normal_texture is not None:
            info = self._texture_info(mat.normal_texture)
            info["scale"] = float(mat.normal_texture.scale)
            out["normalTexture"] = info
        if mat.occlusion_texture is not None:
            info = self._texture_info(mat.occlusion_texture)
            info["strength"] = float(mat.occlusion_texture.scale)
            out["occlusionTexture"] = info
        if any(mat.emissive_factor):
            out["emissiveFactor"] = _floats(mat.emissive_factor)
        if mat.emissive_texture is not None:
            out["emissiveTexture"] = self._texture_info(mat.emissive_texture)
        if mat.emissive_strength != 1.0:
            out["extensions"] = {
                "KHR_materials_emissive_strength": {
                    "emissiveStrength": float(mat.emissive_strength)
                }
            }
            self.extensions_used.add("KHR_materials_emissive_strength")
        if mat.ior != 1.5:
            out.setdefault("extensions", {})["KHR_materials_ior"] = {
                "ior": float(mat.ior)
            }
            self.extensions_used.add("KHR_materials_ior")
        spec = self._specular(mat)
        if spec:
            out.setdefault("extensions", {})["KHR_materials_specular"] = spec
            self.extensions_used.add("KHR_materials_specular")
        coat = self._clearcoat(mat)
        if coat:
            out.setdefault("extensions", {})["KHR_materials_clearcoat"] = coat
            self.extensions_used.add("KHR_materials_clearcoat")
        if mat.alpha_mode != "OPAQUE":
            out["alphaMode"] = mat.alpha_mode
        if mat.alpha_mode == "MASK":
            out["alphaCutoff"] = float(mat.alpha_cutoff)
        if mat.double_sided:
            out["doubleSided"] = True
        self.materials.append(out)
        self._material_ids[id(mat)] = len(self.materials) - 1
        return self._material_ids[id(mat)]

    def _specular(self, mat: Material) -> dict[str, Any]:
        """``KHR_materials_specular`` of ``mat``: only what differs from the
        defaults (empty when nothing does)."""
        out: dict[str, Any] = {}
        if mat.specular_factor != 1.0:
            out["specularFactor"] = float(mat.specular_factor)
        if tuple(mat.specular_color_factor) != (1.0, 1.0, 1.0):
            out["specularColorFactor"] = _floats(mat.specular_color_factor)
        if mat.specular_texture is not None:
            out["specularTexture"] = self._texture_info(mat.specular_texture)
        if mat.specular_color_texture is not None:
            out["specularColorTexture"] = self._texture_info(mat.specular_color_texture)
        return out

    def _clearcoat(self, mat: Material) -> dict[str, Any]:
        """``KHR_materials_clearcoat`` of ``mat``: only what differs from the
        defaults (empty when nothing does)."""
        out: dict[str, Any] = {}
        if mat.clearcoat_factor != 0.0:
            out["clearcoatFactor"] = float(mat.clearcoat_factor)
        if mat.clearcoat_roughness_factor != 0.0:
            out["clearcoatRoughnessFactor"] = float(mat.clearcoat_roughness_factor)
        for key, ref in (
            ("clearcoatTexture", mat.clearcoat_texture),
            ("clearcoatRoughnessTexture", mat.clearcoat_roughness_texture),
            ("clearcoatNormalTexture", mat.clearcoat_normal_texture),
        ):
            if ref is not None:
                out[key] = self._texture_info(ref)
        if mat.clearcoat_normal_texture is not None:
            out["clearcoatNormalTexture"]["scale"] = float(
                mat.clearcoat_normal_texture.scale
            )
        return out

    def _texture_info(self, ref: TextureRef) -> dict[str, Any]:
        info: dict[str, Any] = {"index": self._texture(ref.texture)}
        if ref.texcoord:
            info["texCoord"] = int(ref.texcoord)
        xf: dict[str, Any] = {}
        if tuple(ref.uv_offset) != (0.0, 0.0):
            xf["offset"] = _floats(ref.uv_offset)
        if ref.uv_rotation != 0.0:
            xf["rotation"] = float(ref.uv_rotation)
        if tuple(ref.uv_scale) != (1.0, 1.0):
            xf["scale"] = _floats(ref.uv_scale)
        if xf:
            info["extensions"] = {"KHR_texture_transform": xf}
            self.extensions_used.add("KHR_texture_transform")
        return info

    def _texture(self, tex: Texture) -> int:
        if id(tex) in self._texture_ids:
            return self._texture_ids[id(tex)]
        # The sRGB and linear views of one image share its array; embed it once.
        img_key = id(tex.image)
        if img_key not in self._image_ids:
            view = self._blob(encode_png(tex.image))
            image: dict[str, Any] = {"bufferView": view, "mimeType": "image/png"}
            if tex.name:
                image["name"] = tex.name
            self.images.append(image)
            self._image_ids[img_key] = len(self.images) - 1
        out: dict[str, Any] = {
            "source": self._image_ids[img_key],
            "sampler": self._sampler(tex.sampler),
        }
        if tex.name:
            out["name"] = tex.name
        self.textures.append(out)
        self._texture_ids[id(tex)] = len(self.textures) - 1
        return self._texture_ids[id(tex)]

    def _sampler(self, s: Sampler) -> int:
        key = s.key()
        if key not in self._sampler_ids:
            self.samplers.append(
                {
                    "magFilter": _MAG[s.mag_filter],
                    "minFilter": _MIN[(s.min_filter, s.mipmap_filter)],
                    "wrapS": _WRAP[s.wrap_s],
                    "wrapT": _WRAP[s.wrap_t],
                }
            )
            self._sampler_ids[key] = len(self.samplers) - 1
        return self._sampler_ids[key]

    # -- cameras and lights ------------------------------------------------- #

    def _camera(self, cam: Camera) -> int:
        if id(cam) not in self._camera_ids:
            persp: dict[str, Any] = {"yfov": float(cam.yfov), "znear": float(cam.znear)}
            if cam.zfar is not None:
                persp["zfar"] = float(cam.zfar)
            if cam.aspect is not None:
                persp["aspectRatio"] = float(cam.aspect)
            self.cameras.append(
                {"name": cam.name, "type": "perspective", "perspective": persp}
            )
            self._camera_ids[id(cam)] = len(self.cameras) - 1
        return self._camera_ids[id(cam)]

    def _light(self, light: Light) -> int:
        if id(light) not in self._light_ids:
            out: dict[str, Any] = {
                "name": light.name,
                "type": light.kind,
                "color": _floats(light.color),
                "intensity": float(light.intensity),
            }
            if light.range is not None and light.kind != "directional":
                out["range"] = float(light.range)
            if light.kind == "spot":
                out["spot"] = {
                    "innerConeAngle": float(light.inner_cone_angle),
                    "outerConeAngle": float(light.outer_cone_angle),
                }
            if not light.cast_shadows:
                # Read back by the loader; casting is the default.
                out["extras"] = {"cast_shadows": False}
            self.lights.append(out)
            self._light_ids[id(light)] = len(self.lights) - 1
        return self._light_ids[id(light)]
