"""A TransformGroup moves many nodes from arrays: the nodes read back what was
set, the renderer updates their instances from the group's arrays and renders
exactly what a fresh upload (or setting each node) renders, and a node changed
on its own afterwards is followed from the node."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ember
from ember import TransformGroup
from ember.errors import InputError
from ember.renderer import Renderer
from ember.scene.model import Node
from ember.view import View


def _fresh(scene, view):
    return Renderer(96, 54, view).render(scene).image


def _movers(scene):
    # Mesh nodes of the demo, and groups with children (their subtrees move).
    meshes = [n for n, _ in scene.walk() if n.mesh is not None and n.matrix is None]
    parents = [n for n, _ in scene.walk() if n.children and n.mesh is None]
    return meshes[3:60:4] + parents[:1]


def _arrays(nodes, k):
    t = np.array([n.translation for n in nodes], float)
    t += 0.15 * np.stack(
        [
            np.cos(k + np.arange(len(nodes))),
            np.full(len(nodes), 0.1),
            np.sin(k + np.arange(len(nodes))),
        ],
        axis=1,
    )
    a = 0.3 * k + np.arange(len(nodes))
    q = np.stack([np.zeros_like(a), np.sin(a / 2), np.zeros_like(a), np.cos(a / 2)], 1)
    return t, q


@pytest.mark.parametrize("path", ["forward", "visibility"])
def test_a_group_renders_what_a_fresh_upload_renders(gpu, path):
    scene = ember.demo_scene(point_lights=8)
    nodes = _movers(scene)
    group = TransformGroup(nodes)
    view = View(path=path, aovs=())
    r = Renderer(96, 54, view)
    r.render(scene)
    sg = r.scene_gpu(scene)
    for k in range(3):
        t, q = _arrays(nodes, k)
        group.set(translation=t, rotation=q)
        img = r.render(scene).image
    assert r.scene_gpu(scene) is sg
    # The nodes hold what was set (exactly), and the frame equals a new upload.
    assert nodes[0].translation == tuple(t[0].tolist())
    assert nodes[-1].rotation == tuple(q[-1].tolist())
    np.testing.assert_array_equal(img, _fresh(scene, view))


def test_a_group_and_node_by_node_give_the_same_instances(gpu):
    a, b = ember.demo_scene(), ember.demo_scene()
    na, nb = _movers(a), _movers(b)
    group = TransformGroup(na)
    ra, rb = Renderer(64, 36, View(aovs=())), Renderer(64, 36, View(aovs=()))
    ra.render(a)
    rb.render(b)
    t, q = _arrays(na, 2)
    group.set(translation=t, rotation=q)
    for n, tr, qr in zip(nb, t.tolist(), q.tolist(), strict=True):
        n.translation, n.rotation = tuple(tr), tuple(qr)
    ia, ib = ra.render(a).image, rb.render(b).image
    sa, sb = ra.scene_gpu(a), rb.scene_gpu(b)
    np.testing.assert_array_equal(sa.instance_data, sb.instance_data)
    np.testing.assert_array_equal(ia, ib)


def test_a_node_changed_on_its_own_is_followed(gpu):
    scene = ember.demo_scene()
    nodes = _movers(scene)
    group = TransformGroup(nodes)
    view = View(aovs=())
    r = Renderer(96, 54, view)
    r.render(scene)
    t, q = _arrays(nodes, 1)
    group.set(translation=t, rotation=q)
    # After the group set it, one node moves by itself: the frame shows it
    # where the node says, not where the group's arrays said.
    nodes[2].translation = (0.0, 1.5, 0.0)
    img = r.render(scene).image
    np.testing.assert_array_equal(img, _fresh(scene, view))


def test_fields_not_given_keep_each_nodes_own_value(gpu):
    scene = ember.demo_scene()
    nodes = _movers(scene)
    group = TransformGroup(nodes)
    t, q = _arrays(nodes, 0)
    group.set(translation=t, rotation=q)
    turned = (0.0, math.sin(0.6), 0.0, math.cos(0.6))
    nodes[1].rotation = turned
    nodes[4].scale = (2.0, 2.0, 2.0)
    group.set(translation=t + 0.1)
    assert nodes[1].rotation == turned and nodes[4].scale == (2.0, 2.0, 2.0)
    np.testing.assert_array_equal(group.rotation[1], turned)
    np.testing.assert_array_equal(group.scale[4], (2.0, 2.0, 2.0))
    view = View(aovs=())
    r = Renderer(96, 54, view)
    r.render(scene)
    group.set(translation=t)
    np.testing.assert_array_equal(r.render(scene).image, _fresh(scene, view))


def test_bad_arrays_and_nodes_are_refused_before_any_node_changes():
    scene = ember.demo_scene()
    nodes = _movers(scene)
    group = TransformGroup(nodes)
    before = [n.translation for n in nodes]
    t, q = _arrays(nodes, 0)
    with pytest.raises(
        InputError, match=rf"translation must have shape \({len(nodes)}, 3\)"
    ):
        group.set(translation=t[:-1])
    bad = t.copy()
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match=rf"node {nodes[3].name!r} \(row 3\)"):
        group.set(translation=bad, rotation=q)
    q2 = q.copy()
    q2[5, 0] = np.inf
    with pytest.raises(InputError, match="rotation of node"):
        group.set(rotation=q2)
    with pytest.raises(InputError, match=r"rotation of node .* within \+-1e\+18"):
        group.set(rotation=np.full((len(nodes), 4), 1e300))  # squares overflow
    with pytest.raises(InputError, match="must be numbers"):
        group.set(scale=[["a", "b", "c"]] * len(nodes))
    assert [n.translation for n in nodes] == before
    with pytest.raises(InputError, match="listed twice"):
        TransformGroup([nodes[0], nodes[1], nodes[0]])
    with pytest.raises(InputError, match="item 1 is a str"):
        TransformGroup([nodes[0], "cube"])
    odd = Node(name="odd", translation=(1.0, 2.0))  # two numbers, not three
    with pytest.raises(InputError, match=r"'odd' \(item 1\) has translation"):
        TransformGroup([nodes[0], odd])
    m = Node(name="fixed", matrix=np.eye(4))
    with pytest.raises(InputError, match=r"'fixed' .* has a matrix"):
        TransformGroup([nodes[0], m])


def test_a_non_finite_node_transform_is_refused_every_frame(gpu):
    scene = ember.demo_scene()
    r = Renderer(64, 36, View(aovs=()))
    r.render(scene)
    node = [n for n, _ in scene.walk() if n.mesh is not None][4]
    good = node.translation
    node.translation = (float("nan"), 0.0, 0.0)
    for _ in range(2):  # not only the frame in which it changed
        with pytest.raises(InputError, match=rf"node {node.name!r}: its transform"):
            r.render(scene)
    node.translation = good
    r.render(scene)
    node.translation = (2e18, 0.0, 0.0)
    with pytest.raises(InputError, match="within"):
        r.render(scene)
    node.translation = good
    node.scale = (1e300, 1.0, 1.0)  # finite, but not in 32-bit floats
    with pytest.raises(InputError, match=r"scale \(1e\+300"):
        r.render(scene)
    node.scale = (1.0, 1.0, 1.0)
    # A scene that starts out broken is refused at its upload.
    node.translation = (0.0, float("inf"), 0.0)
    with pytest.raises(InputError, match=rf"node {node.name!r}"):
        Renderer(64, 36, View(aovs=())).render(scene)


def test_group_nodes_are_read_from_the_arrays_and_others_from_the_nodes(gpu):
    scene = ember.demo_scene()
    nodes = _movers(scene)
    group = TransformGroup(nodes)
    r = Renderer(64, 36, View(aovs=()))
    r.render(scene)
    sg = r.scene_gpu(scene)
    t, q = _arrays(nodes, 1)
    group.set(translation=t, rotation=q)
    r.render(scene)
    assert sg.transforms_from_groups == len(nodes)
    group.set(translation=t + 0.05)
    nodes[0].translation = (0.0, 2.0, 0.0)  # by itself, after the group
    r.render(scene)
    assert sg.transforms_from_groups == 2 * len(nodes) - 1


def test_the_moving_benchmark_moves_every_object_either_way(gpu):
    from ember.bench.frame import moving_objects
    from ember.scene.demo import many_objects_scene

    frames = []
    for per_node in (False, True):
        scene = many_objects_scene()
        step = moving_objects(scene, per_node=per_node)
        r = Renderer(64, 36, View(aovs=()))
        r.render(scene)
        sg = r.scene_gpu(scene)
        step(3)
        r.render(scene)  # (asking for the upload now would begin the next frame)
        assert sg.transforms_from_groups == (0 if per_node else step.nodes)
        assert step.nodes >= 1000
        frames.append(sg.instance_data.copy())
    np.testing.assert_array_equal(frames[0], frames[1])
    assert not np.array_equal(frames[0]["model"], frames[0]["prev_model"])
