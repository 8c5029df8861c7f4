"""The glTF loader on the real sample assets in ../shared/assets."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from ember.scene.gltf import load_gltf
from ember.scene.model import Mesh, Primitive, Scene

ASSETS = Path(__file__).resolve().parents[2] / ".." / "shared" / "assets"

pytestmark = pytest.mark.skipif(
    not ASSETS.is_dir(), reason=f"sample assets not found at {ASSETS}"
)

# Unique vertex and triangle counts from the "Load check" table in
# shared/assets/SOURCES.md.
COUNTS = {
    "DamagedHelmet/glTF-Binary/DamagedHelmet.glb": (14_556, 15_452),
    "DamagedHelmet/glTF/DamagedHelmet.gltf": (14_556, 15_452),
    "FlightHelmet/FlightHelmet.gltf": (55_392, 94_722),
    "WaterBottle/glTF/WaterBottle.gltf": (2_549, 4_510),
    "Suzanne/glTF/Suzanne.gltf": (11_808, 3_936),
    "AlphaBlendModeTest/glTF-Binary/AlphaBlendModeTest.glb": (137, 61),
    "AlphaBlendModeTest/glTF/AlphaBlendModeTest.gltf": (137, 61),
    "LightsPunctualLamp/glTF/LightsPunctualLamp.gltf": (4_555, 6_000),
    "Box/glTF-Binary/Box.glb": (24, 12),
    "Box/glTF/Box.gltf": (24, 12),
    "BoxTextured/glTF-Binary/BoxTextured.glb": (24, 12),
    "BoxTextured/glTF/BoxTextured.gltf": (24, 12),
    "MetalRoughSpheresNoTextures/glTF-Binary/MetalRoughSpheresNoTextures.glb": (
        7_013,
        12_209,
    ),
    "MetalRoughSpheresNoTextures/glTF/MetalRoughSpheresNoTextures.gltf": (
        7_013,
        12_209,
    ),
    "NormalTangentTest/glTF-Binary/NormalTangentTest.glb": (3_983, 7_774),
    "EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb": (188, 90),
    "Sponza_lod4_geometry/sponza_s_lod4.glb": (131_941, 187_364),
}


def _all_assets() -> list[str]:
    if not ASSETS.is_dir():
        return []
    found = [*ASSETS.rglob("*.gltf"), *ASSETS.rglob("*.glb")]
    return sorted(p.relative_to(ASSETS).as_posix() for p in found)


def _addr(arr: np.ndarray) -> int:
    return arr.__array_interface__["data"][0]


def _primitives(scene: Scene) -> list[Primitive]:
    return [p for _, mesh, _ in scene.mesh_instances() for p in mesh.primitives]


def _unique_counts(scene: Scene) -> tuple[int, int]:
    """Vertices and triangles, counting arrays shared between primitives once."""
    prims = _primitives(scene)
    verts = {_addr(p.positions): len(p.positions) for p in prims}
    tris = {_addr(p.indices): len(p.indices) // 3 for p in prims}
    return sum(verts.values()), sum(tris.values())


@pytest.fixture(scope="module")
def loaded() -> dict[str, Scene]:
    # Several tests look at the same files; load each once.
    return {}


def _load(cache: dict[str, Scene], rel: str) -> Scene:
    if rel not in cache:
        cache[rel] = load_gltf(ASSETS / rel)
    return cache[rel]


def test_every_listed_asset_is_present():
    assert set(COUNTS) <= set(_all_assets())


@pytest.mark.parametrize("rel", _all_assets())
def test_asset_loads(rel, loaded, caplog):
    with caplog.at_level(logging.WARNING, logger="ember"):
        scene = _load(loaded, rel)
    assert scene.name == Path(rel).stem
    prims = _primitives(scene)
    assert prims, "no geometry"
    for p in prims:
        assert p.positions.dtype == np.float32 and p.positions.shape[1] == 3
        assert len(p.indices) % 3 == 0
        assert int(p.indices.max()) < len(p.positions)
        assert np.isfinite(p.normals).all() and np.isfinite(p.tangents).all()
        for ref in p.material.textures():
            assert not ref.texture.placeholder, ref.texture.name
    # Every image resolves, so no placeholder warnings.
    assert not [r for r in caplog.records if "placeholder" in r.getMessage()]
    lo, hi = scene.bounds()
    assert np.all(hi >= lo) and np.isfinite(lo).all() and np.isfinite(hi).all()


@pytest.mark.parametrize("rel", sorted(COUNTS))
def test_counts_match_sources_table(rel, loaded):
    assert _unique_counts(_load(loaded, rel)) == COUNTS[rel]


def test_metal_rough_spheres_share_geometry(loaded):
    rel = "MetalRoughSpheresNoTextures/glTF-Binary/MetalRoughSpheresNoTextures.glb"
    scene = _load(loaded, rel)
    instances = scene.mesh_instances()
    nodes = list(scene.walk())
    meshes = {id(m): m for _, m, _ in instances}
    # One Mesh per glTF mesh (102) for 119 nodes; the 98 materials reuse one
    # sphere's arrays, so the drawn count is far above the unique count.
    assert len(nodes) == 119
    assert len(instances) == 102
    assert len(meshes) == 102
    drawn = sum(len(p.indices) // 3 for p in _primitives(scene))
    assert drawn == 1_040_409
    # 98 materials, plus the one shared default for the label meshes that have
    # no material.
    mats = {id(p.material): p.material for p in _primitives(scene)}
    assert len(mats) == 99
    assert sum(m.name == "default" for m in mats.values()) == 1


def test_damaged_helmet_textures_and_color_spaces(loaded):
    scene = _load(loaded, "DamagedHelmet/glTF/DamagedHelmet.gltf")
    (mat,) = {id(p.material): p.material for p in _primitives(scene)}.values()
    assert mat.base_color_texture.texture.srgb
    assert mat.emissive_texture.texture.srgb
    assert not mat.metallic_roughness_texture.texture.srgb
    assert not mat.normal_texture.texture.srgb
    assert not mat.occlusion_texture.texture.srgb
    assert mat.base_color_texture.texture.name == "Default_albedo.jpg"
    assert mat.base_color_texture.texture.image.shape == (2048, 2048, 4)
    assert mat.emissive_factor == (1.0, 1.0, 1.0)


def test_damaged_helmet_glb_matches_gltf(loaded):
    a = _primitives(_load(loaded, "DamagedHelmet/glTF/DamagedHelmet.gltf"))[0]
    b = _primitives(_load(loaded, "DamagedHelmet/glTF-Binary/DamagedHelmet.glb"))[0]
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.indices, b.indices)
    np.testing.assert_array_equal(a.uvs, b.uvs)
    ta, tb = (
        a.material.base_color_texture.texture,
        b.material.base_color_texture.texture,
    )
    np.testing.assert_array_equal(ta.image, tb.image)


def test_flight_helmet_texture_sharing(loaded):
    scene = _load(loaded, "FlightHelmet/FlightHelmet.gltf")
    mats = {id(p.material): p.material for p in _primitives(scene)}.values()
    assert len(mats) == 6
    refs = [r for m in mats for r in m.textures()]
    images = {id(r.texture.image) for r in refs}
    assert len(images) == 15
    # OcclusionRoughMetal images serve two linear slots: one Texture for both.
    for m in mats:
        if m.occlusion_texture is not None and m.metallic_roughness_texture:
            assert m.occlusion_texture.texture is m.metallic_roughness_texture.texture


def test_alpha_modes(loaded):
    scene = _load(loaded, "AlphaBlendModeTest/glTF-Binary/AlphaBlendModeTest.glb")
    mats = {p.material.name: p.material for p in _primitives(scene)}
    assert mats["MatBlend"].alpha_mode == "BLEND"
    assert mats["MatOpaque"].alpha_mode == "OPAQUE"
    assert mats["MatBed"].alpha_mode == "OPAQUE"
    assert (mats["MatCutoff25"].alpha_mode, mats["MatCutoff25"].alpha_cutoff) == (
        "MASK",
        0.25,
    )
    assert mats["MatCutoff75"].alpha_cutoff == 0.75
    assert mats["MatCutoffDefault"].alpha_mode == "MASK"
    assert mats["MatCutoffDefault"].alpha_cutoff == 0.5


def test_punctual_lights(loaded, caplog):
    rel = "LightsPunctualLamp/glTF/LightsPunctualLamp.gltf"
    with caplog.at_level(logging.WARNING, logger="ember"):
        scene = load_gltf(ASSETS / rel)
    lights = {light.name: light for _, light, _ in scene.lights()}
    assert len(lights) == 5
    assert all(light.kind == "point" for light in lights.values())
    assert lights["Point"].intensity == 15
    assert lights["Point.004"].intensity == 180
    np.testing.assert_allclose(lights["Point"].color, (1, 0.631875, 0.2390998), 1e-6)
    # No colour in the file: the glTF default white.
    assert lights["Point.002"].color == (1.0, 1.0, 1.0)
    assert all(light.range is None for light in lights.values())
    # The lamp shade uses transmission, which is reported, not silently dropped.
    warned = [r.getMessage() for r in caplog.records]
    assert sum("KHR_materials_transmission" in m for m in warned) == 1


def test_emissive_strength(loaded):
    scene = _load(loaded, "EmissiveStrengthTest/glTF-Binary/EmissiveStrengthTest.glb")
    mats = {p.material.name: p.material for p in _primitives(scene)}
    assert mats["Emit1"].emissive_strength == 1.0
    assert mats["Emit4"].emissive_strength == 4.0
    assert mats["Emit16"].emissive_strength == 16.0
    np.testing.assert_allclose(mats["Emit16"].emissive_factor, (0.1, 0.5, 0.9))


def test_sponza_position_only_gets_normals(loaded):
    scene = _load(loaded, "Sponza_lod4_geometry/sponza_s_lod4.glb")
    (prim,) = _primitives(scene)
    lengths = np.linalg.norm(prim.normals, axis=1)
    np.testing.assert_allclose(lengths, 1.0, atol=1e-4)
    assert prim.material.name == "default"
    np.testing.assert_array_equal(prim.uvs, 0.0)


def test_normal_tangent_test_gets_tangents(loaded):
    scene = _load(loaded, "NormalTangentTest/glTF-Binary/NormalTangentTest.glb")
    prim = _primitives(scene)[0]
    assert set(np.unique(prim.tangents[:, 3])) <= {-1.0, 1.0}
    dots = np.abs(np.sum(prim.tangents[:, :3] * prim.normals, axis=1))
    assert dots.max() < 1e-3
    assert prim.material.normal_texture is not None


def test_box_textured_sampler(loaded):
    scene = _load(loaded, "BoxTextured/glTF/BoxTextured.gltf")
    tex = _primitives(scene)[0].material.base_color_texture.texture
    s = tex.sampler
    assert (s.wrap_s, s.wrap_t) == ("repeat", "repeat")
    # minFilter 9986 is NEAREST_MIPMAP_LINEAR.
    assert (s.mag_filter, s.min_filter, s.mipmap_filter) == (
        "linear",
        "nearest",
        "linear",
    )


def test_lamp_clamp_sampler_and_meshes_are_distinct(loaded):
    scene = _load(loaded, "LightsPunctualLamp/glTF/LightsPunctualLamp.gltf")
    tex = [r.texture for p in _primitives(scene) for r in p.material.textures()]
    assert tex and all(t.sampler.wrap_s == "clamp-to-edge" for t in tex)
    assert all(isinstance(m, Mesh) for _, m, _ in scene.mesh_instances())


def test_suzanne_material_factors(loaded):
    scene = _load(loaded, "Suzanne/glTF/Suzanne.gltf")
    mat = _primitives(scene)[0].material
    assert mat.base_color_texture is not None
    assert 0.0 <= mat.roughness_factor <= 1.0
    assert math.isfinite(mat.metallic_factor)
