"""Scene changes update the GPU copy in place: moved nodes, lights, cameras and
material factors render exactly what a fresh upload of the changed scene
renders, without uploading meshes again; changes of structure upload again."""

from __future__ import annotations

import numpy as np
import pytest

import ember
from ember.renderer import Renderer
from ember.scene.model import Light, Material, Mesh, Node, Scene
from ember.scene import shapes
from ember.view import View


def _scene():
    s = ember.demo_scene(point_lights=16)
    return s


def _fresh(scene, view, camera=None):
    return Renderer(96, 54, view).render(scene, camera).image


def _named(scene, name):
    for n, _ in scene.walk():
        if n.name == name:
            return n
    raise KeyError(name)


def _movable(scene):
    # A few mesh nodes of the demo, with and without children.
    return [n for n, _ in scene.walk() if n.mesh is not None][5:40:7]


@pytest.mark.parametrize("path", ["forward", "deferred", "visibility"])
def test_moving_nodes_matches_a_fresh_upload(gpu, path):
    scene = _scene()
    view = View(path=path, aovs=())
    r = Renderer(96, 54, view)
    r.render(scene)
    sg = r.scene_gpu(scene)
    vbuf = sg.vertex_buffer
    for k, n in enumerate(_movable(scene)):
        t = np.add(n.translation, (0.3 * (k % 3 - 1), 0.2, -0.1 * k))
        n.translation = tuple(t)
        n.rotation = tuple(shapes.look_at_rotation((0, 0, 0), (1.0, 0.2, -1.0 - k)))
    moved = r.render(scene).image
    assert r.scene_gpu(scene) is sg and sg.vertex_buffer is vbuf
    assert sg.transform_updates >= 1
    np.testing.assert_array_equal(moved, _fresh(scene, view))


def test_moving_a_parent_moves_its_subtree(gpu):
    scene = _scene()
    view = View(aovs=())
    parents = [n for n, _ in scene.walk() if n.children and n.mesh is None]
    assert parents, "the demo has groups"
    r = Renderer(96, 54, view)
    before = r.render(scene).image
    parents[0].translation = tuple(np.add(parents[0].translation, (0.0, 0.5, 0.0)))
    after = r.render(scene).image
    assert not np.array_equal(before, after)
    np.testing.assert_array_equal(after, _fresh(scene, view))


def test_lights_and_material_factors_update_in_place(gpu):
    scene = _scene()
    for path in ("forward", "visibility"):
        view = View(path=path, aovs=())
        r = Renderer(96, 54, view)
        r.render(scene)
        sg = r.scene_gpu(scene)
        light_buf = sg.light_buffer
        lights = [lt for _, lt, _ in scene.lights()]
        lights[0].intensity *= 0.5
        lights[-1].color = (1.0, 0.2, 0.1)
        mats = {m.id: m for m in sg.materials}
        for m in list(mats.values())[:4]:
            m.base_color_factor = (0.9, 0.1, 0.1, 1.0)
            m.roughness_factor = 0.2
        img = r.render(scene).image
        assert r.scene_gpu(scene) is sg and sg.light_buffer is light_buf
        np.testing.assert_array_equal(img, _fresh(scene, view))


def test_a_moved_camera_is_used(gpu):
    scene = _scene()
    cam = next(n for n, _c, _w in scene.cameras())
    r = Renderer(96, 54, View(aovs=()))
    first = r.render(scene).image
    cam.translation = tuple(np.add(cam.translation, (1.0, 0.0, 0.0)))
    second = r.render(scene).image
    assert not np.array_equal(first, second)
    np.testing.assert_array_equal(second, _fresh(scene, View(aovs=())))


def test_changes_of_structure_upload_again(gpu):
    scene = _scene()
    r = Renderer(96, 54, View(aovs=()))
    r.render(scene)
    sg = r.scene_gpu(scene)
    box = Node(
        name="new-box",
        translation=(0, 1, 0),
        mesh=Mesh([shapes.box((0.6, 0.6, 0.6), material=Material(name="new"))]),
    )
    scene.nodes[0].children.append(box)  # a list change, not an assignment
    img = r.render(scene).image
    assert r.scene_gpu(scene) is not sg
    np.testing.assert_array_equal(img, _fresh(scene, View(aovs=())))
    # A material's alpha mode changes its pipelines: also a new upload.
    sg = r.scene_gpu(scene)
    box.mesh.primitives[0].material.alpha_mode = "MASK"
    r.render(scene)
    assert r.scene_gpu(scene) is not sg


def test_a_mirroring_move_uploads_again(gpu):
    # Mirrored instances draw from reversed-winding batches.
    scene = _scene()
    node = _movable(scene)[0]
    r = Renderer(96, 54, View(aovs=()))
    r.render(scene)
    sg = r.scene_gpu(scene)
    node.scale = (-1.0, 1.0, 1.0)
    img = r.render(scene).image
    assert r.scene_gpu(scene) is not sg
    np.testing.assert_array_equal(img, _fresh(scene, View(aovs=())))


def test_previous_transforms_are_kept_for_one_frame(gpu):
    scene = _scene()
    node = _movable(scene)[1]
    r = Renderer(32, 18, View(aovs=()))
    r.render(scene)
    sg = r.scene_gpu(scene)
    item = int(np.nonzero(sg.item_node == sg._nodes.index(node))[0][0])
    model0 = sg.instance_data["model"][item].copy()
    node.translation = tuple(np.add(node.translation, (1.0, 0.0, 0.0)))
    r.render(scene)
    np.testing.assert_array_equal(sg.instance_data["prev_model"][item], model0)
    assert sg.instance_data["model"][item][3, 0] == pytest.approx(model0[3, 0] + 1.0)
    model1 = sg.instance_data["model"][item].copy()
    node.translation = tuple(np.add(node.translation, (1.0, 0.0, 0.0)))
    r.render(scene)  # moving on: the previous frame's is the last one's
    np.testing.assert_array_equal(sg.instance_data["prev_model"][item], model1)
    r.render(scene)  # still: the previous transform catches up
    np.testing.assert_array_equal(
        sg.instance_data["prev_model"][item], sg.instance_data["model"][item]
    )


def test_in_place_arrays_are_documented_as_unseen_until_touched(gpu):
    scene = Scene(name="s")
    prim = shapes.box(material=Material(name="m"))
    scene.add(Node(name="box", mesh=Mesh([prim])))
    r = Renderer(32, 18, View(aovs=()))
    r.render(scene)
    sg = r.scene_gpu(scene)
    prim.positions[:] *= 2.0  # element by element: not tracked
    r.render(scene)
    assert r.scene_gpu(scene) is sg
    scene.touch()
    r.render(scene)
    assert r.scene_gpu(scene) is not sg


def test_light_node_moved_moves_the_light(gpu):
    scene = Scene(name="lit", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    floor = shapes.plane((4.0, 4.0), material=Material(name="f", metallic_factor=0.0))
    scene.add(Node(name="floor", mesh=Mesh([floor])))
    lamp = Node(
        name="lamp",
        translation=(0, 0.5, 0),
        light=Light(kind="point", intensity=2.0, range=2.0),
    )
    scene.add(lamp)
    view = View(aovs=(), shadows=None)
    r = Renderer(96, 54, view)
    a = r.render(scene).image
    lamp.translation = (1.0, 0.5, 0.0)
    b = r.render(scene).image
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(b, _fresh(scene, view))


def test_batched_transforms_match_the_per_node_ones():
    from ember.paths.scene_gpu import _trs_batch, normal_rows
    from ember.scene.model import trs_matrix

    rng = np.random.default_rng(7)
    t = rng.normal(size=(40, 3))
    q = rng.normal(size=(40, 4))
    s = rng.uniform(-3.0, 3.0, size=(40, 3))  # negative: mirroring
    q[3] = 0.0  # no rotation
    s[5] = (1.0, 0.0, 1.0)  # singular
    m = _trs_batch(t, q, s)
    ref = np.array([trs_matrix(*a) for a in zip(t, q, s, strict=True)])
    np.testing.assert_allclose(m, ref, rtol=0, atol=1e-14)
    nm, det = normal_rows(np.ascontiguousarray(m[:, :3, :3]))
    np.testing.assert_allclose(det, np.linalg.det(ref[:, :3, :3]), atol=1e-12)
    ok = np.arange(40) != 5
    inv_t = np.linalg.inv(ref[ok, :3, :3]).transpose(0, 2, 1)
    np.testing.assert_allclose(nm[ok], inv_t, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(nm[5], np.eye(3))
