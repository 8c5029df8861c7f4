"""write_glb: structure of the file and a round trip through load_gltf."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from ember.errors import InputError
from ember.scene.export import write_glb
from ember.scene.gltf import load_gltf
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

ASSETS = Path(__file__).resolve().parents[2] / ".." / "shared" / "assets"


def _scene() -> Scene:
    rng = np.random.default_rng(7)
    image = rng.integers(0, 256, (4, 6, 4), dtype=np.uint8)
    sampler = Sampler(
        wrap_s="clamp-to-edge",
        wrap_t="mirror-repeat",
        mag_filter="nearest",
        min_filter="linear",
        mipmap_filter="nearest",
    )
    color = Texture(image, srgb=True, sampler=sampler, name="albedo")
    data = Texture(image, srgb=False, name="data")
    mat = Material(
        name="Painted",
        base_color_factor=(0.9, 0.5, 0.25, 0.8),
        base_color_texture=TextureRef(color),
        metallic_factor=0.3,
        roughness_factor=0.6,
        metallic_roughness_texture=TextureRef(data),
        normal_texture=TextureRef(data, scale=0.7),
        occlusion_texture=TextureRef(data, scale=0.4),
        emissive_factor=(0.2, 0.4, 0.6),
        emissive_texture=TextureRef(color),
        emissive_strength=3.0,
        alpha_mode="MASK",
        alpha_cutoff=0.35,
        double_sided=True,
    )
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.5]], np.float32)
    uvs = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float32)
    prim = Primitive(positions, np.array([0, 1, 2, 2, 1, 3]), uvs=uvs, material=mat)
    plain = Primitive(positions[:3] + 2, material=Material(name="Plain"))
    mesh = Mesh([prim, plain], name="Quad")

    matrix = np.eye(4)
    matrix[:3, 3] = (4, 5, 6)
    matrix[0, 1] = 0.5
    child = Node(name="instance", matrix=matrix, mesh=mesh)
    root = Node(
        name="root",
        translation=(1.0, 2.0, 3.0),
        rotation=(0.0, math.sin(0.3), 0.0, math.cos(0.3)),
        scale=(1.0, 2.0, 1.0),
        mesh=mesh,
        children=[child],
    )
    lights = Node(name="lights").add(
        Node(name="sun", light=Light("directional", (1, 0.9, 0.8), 4.0, name="Sun")),
        Node(
            name="bulb",
            light=Light(
                "point", intensity=20, range=8.0, cast_shadows=False, name="Bulb"
            ),
        ),
        Node(
            name="cone",
            translation=(0, 3, 0),
            light=Light(
                "spot",
                (0.5, 0.5, 1),
                100,
                inner_cone_angle=0.1,
                outer_cone_angle=0.6,
                name="Spot",
            ),
        ),
    )
    cams = [
        Node(name="cam", camera=Camera(yfov=0.9, znear=0.1, zfar=80, aspect=1.5)),
        Node(name="cam2", camera=Camera(yfov=0.6, znear=0.02, name="wide")),
    ]
    return Scene(nodes=[root, lights, *cams], name="demo")


def _glb_json(path: Path) -> dict:
    data = path.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    jlen, jtype = struct.unpack_from("<II", data, 12)
    assert jtype == 0x4E4F534A and jlen % 4 == 0
    blen, btype = struct.unpack_from("<II", data, 20 + jlen)
    assert btype == 0x004E4942 and blen % 4 == 0
    assert 28 + jlen + blen == len(data)
    return json.loads(data[20 : 20 + jlen])


def test_file_structure(tmp_path):
    path = tmp_path / "demo.glb"
    write_glb(_scene(), path)
    doc = _glb_json(path)
    assert doc["asset"]["version"] == "2.0"
    assert sorted(doc["extensionsUsed"]) == [
        "KHR_lights_punctual",
        "KHR_materials_emissive_strength",
    ]
    assert len(doc["meshes"]) == 1  # shared by two nodes, written once
    assert len(doc["images"]) == 1  # both textures share one array
    assert len(doc["textures"]) == 2
    for view in doc["bufferViews"]:
        assert view["byteOffset"] % 4 == 0
    pos = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    assert pos["min"] == [0, 0, 0] and pos["max"] == [1, 1, 0.5]
    idx = doc["accessors"][doc["meshes"][0]["primitives"][0]["indices"]]
    assert idx["componentType"] == 5125
    mats = {m["name"]: m for m in doc["materials"]}
    assert "extensions" not in mats["Plain"]


def test_round_trip(tmp_path):
    scene = _scene()
    path = tmp_path / "demo.glb"
    write_glb(scene, path)
    back = load_gltf(path, strict=True)

    assert back.name == "demo"
    a_nodes = list(scene.walk())
    b_nodes = list(back.walk())
    assert [n.name for n, _ in a_nodes] == [n.name for n, _ in b_nodes]
    for (_, wa), (_, wb) in zip(a_nodes, b_nodes, strict=True):
        np.testing.assert_allclose(wb, wa, atol=1e-12)

    root = back.nodes[0]
    assert root.mesh is root.children[0].mesh
    (src_mesh,) = {id(m): m for _, m, _ in scene.mesh_instances()}.values()
    for pa, pb in zip(src_mesh.primitives, root.mesh.primitives, strict=True):
        np.testing.assert_array_equal(pb.positions, pa.positions)
        np.testing.assert_array_equal(pb.indices, pa.indices)
        np.testing.assert_array_equal(pb.normals, pa.normals)
        np.testing.assert_array_equal(pb.tangents, pa.tangents)
        np.testing.assert_array_equal(pb.uvs, pa.uvs)

    ma = src_mesh.primitives[0].material
    mb = root.mesh.primitives[0].material
    for field in (
        "name",
        "metallic_factor",
        "roughness_factor",
        "emissive_strength",
        "alpha_mode",
        "alpha_cutoff",
        "double_sided",
    ):
        assert getattr(mb, field) == pytest.approx(getattr(ma, field)), field
    np.testing.assert_allclose(mb.base_color_factor, ma.base_color_factor)
    np.testing.assert_allclose(mb.emissive_factor, ma.emissive_factor)
    assert mb.normal_texture.scale == pytest.approx(0.7)
    assert mb.occlusion_texture.scale == pytest.approx(0.4)
    tb = mb.base_color_texture.texture
    np.testing.assert_array_equal(tb.image, ma.base_color_texture.texture.image)
    assert tb.srgb and not mb.normal_texture.texture.srgb
    assert tb.sampler.key() == ma.base_color_texture.texture.sampler.key()
    assert mb.normal_texture.texture.sampler.key() == Sampler().key()
    assert mb.normal_texture.texture.image is tb.image

    plain = root.mesh.primitives[1].material
    assert plain.name == "Plain" and plain.emissive_strength == 1.0

    la = {light.name: light for _, light, _ in scene.lights()}
    lb = {light.name: light for _, light, _ in back.lights()}
    assert la.keys() == lb.keys()
    for name, light in la.items():
        other = lb[name]
        assert other.kind == light.kind
        np.testing.assert_allclose(other.color, light.color)
        assert other.intensity == pytest.approx(light.intensity)
        assert other.range == light.range
        assert other.cast_shadows == light.cast_shadows
        if light.kind == "spot":
            assert other.inner_cone_angle == pytest.approx(light.inner_cone_angle)
            assert other.outer_cone_angle == pytest.approx(light.outer_cone_angle)

    ca = [c for _, c, _ in scene.cameras()]
    cb = [c for _, c, _ in back.cameras()]
    assert [(c.name, c.yfov, c.znear, c.zfar, c.aspect) for c in cb] == [
        (c.name, c.yfov, c.znear, c.zfar, c.aspect) for c in ca
    ]


def test_refuses_to_overwrite(tmp_path):
    path = tmp_path / "demo.glb"
    path.write_bytes(b"keep me")
    with pytest.raises(
        InputError, match=r"demo\.glb: scene file exists \(pass overwrite=True"
    ):
        write_glb(_scene(), path)
    assert path.read_bytes() == b"keep me"
    write_glb(_scene(), path, overwrite=True)
    assert path.read_bytes()[:4] == b"glTF"
    assert [p.name for p in tmp_path.iterdir()] == ["demo.glb"]


def test_bad_destination(tmp_path):
    with pytest.raises(InputError, match=r"demo\.gltf: .*written as \.glb"):
        write_glb(_scene(), tmp_path / "demo.gltf")
    with pytest.raises(InputError, match="does not exist"):
        write_glb(_scene(), tmp_path / "missing" / "demo.glb")


def test_empty_scene(tmp_path):
    path = tmp_path / "empty.glb"
    write_glb(Scene(name="empty"), path)
    back = load_gltf(path)
    assert back.nodes == [] and back.name == "empty"


def test_real_asset_round_trip(tmp_path):
    src = ASSETS / "BoxTextured" / "glTF-Binary" / "BoxTextured.glb"
    if not src.is_file():
        pytest.skip(f"sample asset not found at {src}")
    scene = load_gltf(src)
    out = tmp_path / "BoxTextured.glb"
    write_glb(scene, out)
    back = load_gltf(out, strict=True)
    a = [p for _, m, _ in scene.mesh_instances() for p in m.primitives]
    b = [p for _, m, _ in back.mesh_instances() for p in m.primitives]
    assert len(a) == len(b)
    for pa, pb in zip(a, b, strict=True):
        np.testing.assert_array_equal(pa.positions, pb.positions)
        np.testing.assert_array_equal(pa.indices, pb.indices)
        ta, tb = pa.material.base_color_texture, pb.material.base_color_texture
        np.testing.assert_array_equal(ta.texture.image, tb.texture.image)
    for (_, wa), (_, wb) in zip(scene.walk(), back.walk(), strict=True):
        np.testing.assert_allclose(wa, wb)
