"""Tests for the procedural demo and benchmark scenes."""

from __future__ import annotations

import numpy as np
import pytest

from ember.scene.demo import demo_scene, many_objects_scene
from ember.scene.model import Scene


def _by_name(scene: Scene, name: str):
    found = [(n, w) for n, w in scene.walk() if n.name == name]
    assert len(found) == 1, f"expected one node named {name!r}, got {len(found)}"
    return found[0]


def _materials(scene: Scene):
    seen = {}
    for _, mesh, _ in scene.mesh_instances():
        for p in mesh.primitives:
            seen[id(p.material)] = p.material
    return list(seen.values())


def _fingerprint(scene: Scene) -> list:
    """Everything that must repeat exactly between two builds."""
    out = [scene.sky_color, scene.ground_color]
    for node, world in scene.walk():
        out.append((node.name, world.tobytes()))
        if node.mesh is not None:
            for p in node.mesh.primitives:
                m = p.material
                tex = m.base_color_texture
                out.append(
                    (
                        p.positions.tobytes(),
                        p.indices.tobytes(),
                        p.normals.tobytes(),
                        p.uvs.tobytes(),
                        p.tangents.tobytes(),
                        m.name,
                        m.base_color_factor,
                        m.metallic_factor,
                        m.roughness_factor,
                        m.emissive_factor,
                        m.emissive_strength,
                        m.alpha_mode,
                        None if tex is None else tex.texture.image.tobytes(),
                    )
                )
        if node.light is not None:
            li = node.light
            out.append((li.kind, li.color, li.intensity, li.range, li.cast_shadows))
        if node.camera is not None:
            out.append((node.camera.yfov, node.camera.znear, node.camera.zfar))
    return out


@pytest.fixture(scope="module")
def demo():
    return demo_scene(point_lights=256)


def test_demo_is_deterministic():
    assert _fingerprint(demo_scene(point_lights=32, seed=3)) == _fingerprint(
        demo_scene(point_lights=32, seed=3)
    )


def test_demo_seed_changes_point_lights():
    def positions(scene):
        return [
            w[:3, 3].tolist() for n, _, w in scene.lights() if n.light.kind == "point"
        ]

    assert positions(demo_scene(point_lights=16, seed=0)) != positions(
        demo_scene(point_lights=16, seed=1)
    )


def test_point_light_prefix_is_stable():
    small = demo_scene(point_lights=8).lights()
    large = demo_scene(point_lights=64).lights()

    def data(lights):
        return {
            n.name: (w[:3, 3].tolist(), li.color, li.intensity, li.range)
            for n, li, w in lights
            if li.kind == "point"
        }

    big = data(large)
    for name, value in data(small).items():
        assert big[name] == value


@pytest.mark.parametrize("count", [0, 1, 256])
def test_point_light_count(count):
    scene = demo_scene(point_lights=count)
    group, _ = _by_name(scene, "point_lights")
    assert len(group.children) == count
    assert [c.name for c in group.children] == [
        f"point_light_{i}" for i in range(count)
    ]
    points = [li for _, li, _ in scene.lights() if li.kind == "point"]
    assert len(points) == count
    for li in points:
        assert 1.5 <= li.range <= 4.0
        assert 0 < li.intensity < 10
        assert max(li.color) == pytest.approx(1.0)
        assert min(li.color) < 0.3  # saturated


def test_many_point_lights_build():
    scene = demo_scene(point_lights=4096)
    assert sum(1 for _, li, _ in scene.lights() if li.kind == "point") == 4096


def test_point_lights_are_in_the_courtyard(demo):
    pos = np.array([w[:3, 3] for _, li, w in demo.lights() if li.kind == "point"])
    assert np.all(np.abs(pos[:, 0]) < 13.5)
    assert np.all((pos[:, 1] > 0.2) & (pos[:, 1] < 2.0))
    assert np.all((pos[:, 2] > -22.0) & (pos[:, 2] < 10.0))


def test_negative_point_lights_rejected():
    with pytest.raises(ValueError):
        demo_scene(point_lights=-1)


def test_sun(demo):
    suns = [(n, li, w) for n, li, w in demo.lights() if li.kind == "directional"]
    assert len(suns) == 1
    node, sun, world = suns[0]
    assert node.name == "sun" and sun.cast_shadows
    assert 1.0 <= sun.intensity <= 10.0
    travel = -world[:3, 2]
    elevation = np.degrees(np.arcsin(-travel[1]))
    assert 30.0 <= elevation <= 50.0
    r, g, b = sun.color
    assert r >= g >= b > 0.7  # warm white


def test_sky_and_ground_colours(demo):
    assert demo.sky_color[2] > demo.sky_color[0]
    assert sum(demo.ground_color) < sum(demo.sky_color)


def test_cameras(demo):
    cams = {n.name: (c, w) for n, c, w in demo.cameras()}
    assert {"main", "overview", "spheres"} <= set(cams)
    cam, world = cams["main"]
    assert cam.yfov == pytest.approx(0.9)
    forward = -world[:3, 2]
    assert forward[2] < -0.9  # looking down the sight line (-Z)


def _visible(world: np.ndarray, cam, point, aspect=16 / 9) -> bool:
    view = np.linalg.inv(world)
    clip = cam.projection(aspect) @ view @ np.append(point, 1.0)
    if clip[3] <= 0:
        return False
    ndc = clip[:3] / clip[3]
    return bool(np.all(np.abs(ndc[:2]) < 1.0))


def test_main_camera_sees_the_key_features(demo):
    cam, world = next((c, w) for n, c, w in demo.cameras() if n.name == "main")
    for name in (
        "glass",
        "sphere_r0_m0",
        "sphere_r4_m2",
        "emissive_panel_red",
        "emissive_panel_blue",
        "grille",
        "gate_arch",
        "obelisk",
    ):
        _, w = _by_name(demo, name)
        assert _visible(world, cam, w[:3, 3]), name


def test_materials_needed_by_effects(demo):
    mats = _materials(demo)
    blend = [m for m in mats if m.alpha_mode == "BLEND"]
    assert blend and all(m.base_color_factor[3] <= 0.5 for m in blend)
    assert min(m.roughness_factor for m in blend) <= 0.1
    mask = [m for m in mats if m.alpha_mode == "MASK"]
    assert mask and mask[0].base_color_texture is not None
    alpha = mask[0].base_color_texture.texture.image[..., 3]
    assert alpha.min() == 0 and alpha.max() == 255
    emissive = [
        m for m in mats if m.emissive_strength > 1 and max(m.emissive_factor) > 0
    ]
    assert len(emissive) >= 3
    assert len({m.emissive_factor for m in emissive}) >= 3


def test_sphere_grid_spans_roughness_and_metalness(demo):
    group, _ = _by_name(demo, "sphere_grid")
    mats = [
        c.mesh.primitives[0].material
        for c in group.children
        if c.name.startswith("sphere_") and c.mesh is not None
    ]
    assert len(mats) >= 10
    rough = {round(m.roughness_factor, 3) for m in mats}
    metal = {m.metallic_factor for m in mats}
    assert len(rough) >= 5 and min(rough) <= 0.1 and max(rough) == 1.0
    assert {0.0, 1.0} <= metal
    # Shared sphere geometry, one mesh per material.
    prims = [
        c.mesh.primitives[0] for c in group.children if c.name.startswith("sphere_")
    ]
    assert len(
        {id(c.mesh) for c in group.children if c.name.startswith("sphere_")}
    ) == len(prims)
    assert all(np.shares_memory(p.positions, prims[0].positions) for p in prims)


def test_paving_texture(demo):
    node, _ = _by_name(demo, "paving")
    ref = node.mesh.primitives[0].material.base_color_texture
    assert ref is not None
    tex = ref.texture
    assert (
        tex.srgb and tex.sampler.wrap_s == "repeat" and tex.sampler.wrap_t == "repeat"
    )
    assert tex.image.shape == (256, 256, 4)
    lum = tex.image[..., :3].mean(axis=2)
    assert lum.max() - lum.min() > 180  # high contrast
    # Tiled several times over the courtyard.
    assert node.mesh.primitives[0].uvs.max() > 4


def test_columns_share_one_mesh(demo):
    columns = [n for n, _ in demo.walk() if n.name.startswith("column_")]
    assert len(columns) >= 16
    assert len({id(n.mesh) for n in columns}) == 1
    arches = [n for n, _ in demo.walk() if n.name.startswith("arch_")]
    assert len(arches) >= 12 and len({id(n.mesh) for n in arches}) == 1


def test_long_sight_line(demo):
    lo, hi = demo.bounds()
    assert np.max(hi - lo) > 100.0
    avenue = [w[2, 3] for n, w in demo.walk() if n.name.startswith("avenue_column_")]
    assert min(avenue) < -100.0


def test_thin_geometry_present(demo):
    poles = [n for n, _ in demo.walk() if n.name.startswith("railing_pole_")]
    assert len(poles) >= 20
    lo, hi = poles[0].mesh.bounds
    assert (hi - lo)[0] < 0.06


def test_demo_triangle_budget(demo):
    tris = sum(
        len(p.indices) // 3 for _, m, _ in demo.mesh_instances() for p in m.primitives
    )
    assert 5_000 < tris < 500_000


def test_many_objects_counts():
    scene = many_objects_scene()
    group, _ = _by_name(scene, "objects")
    nodes = [c for c in group.children if c.mesh is not None]
    assert len(nodes) == 1000
    meshes = {id(c.mesh): c.mesh for c in nodes}
    assert len(meshes) == 50
    mats = {id(p.material) for m in meshes.values() for p in m.primitives}
    assert len(mats) == 20
    by_index = {int(m.name.split("_")[1]): m for m in meshes.values()}
    for i, m in by_index.items():
        assert m.primitives[0].material.name == f"material_{i % 20}"
    tris = sum(
        len(p.indices) // 3 for _, m, _ in scene.mesh_instances() for p in m.primitives
    )
    assert tris < 1_000_000
    assert any(n.name == "main" for n, _, _ in scene.cameras())
    assert any(li.kind == "directional" for _, li, _ in scene.lights())


def test_many_objects_custom_counts():
    scene = many_objects_scene(objects=37, meshes=7, materials=3, seed=5)
    group, _ = _by_name(scene, "objects")
    assert len(group.children) == 37
    assert len({id(c.mesh) for c in group.children}) == 7
    assert len({id(c.mesh.primitives[0].material) for c in group.children}) == 3


def test_many_objects_deterministic():
    assert _fingerprint(many_objects_scene(objects=200, seed=2)) == _fingerprint(
        many_objects_scene(objects=200, seed=2)
    )


def test_many_objects_rest_on_ground():
    scene = many_objects_scene(objects=300)
    group, _ = _by_name(scene, "objects")
    for node, mesh, world in scene.mesh_instances():
        if node in group.children:
            lo = mesh.bounds[0]
            # Uniform scale and yaw only, so the lowest point maps directly.
            y = world[1, 3] + world[1, 1] * lo[1]
            assert y == pytest.approx(0.0, abs=1e-5)


def test_many_objects_camera_sees_most():
    scene = many_objects_scene()
    cam, world = next((c, w) for n, c, w in scene.cameras() if n.name == "main")
    group, _ = _by_name(scene, "objects")
    seen = sum(_visible(world, cam, np.asarray(c.translation)) for c in group.children)
    assert seen >= 0.8 * len(group.children)
