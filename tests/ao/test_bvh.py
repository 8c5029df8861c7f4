"""The CPU BVH builder of the ray-traced AO (ember.ao.bvh)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from ember.ao.bvh import LEAF_SIZE, build_bvh, refit, sah_cost


def soup(n: int, seed: int = 3, spread: float = 10.0, size: float = 0.1):
    """``n`` random triangles scattered in a cube, a third of them in a dense
    cluster and of log-normally spread sizes (as real models are), so that
    split choices matter."""
    rng = np.random.default_rng(seed)
    centres = rng.random((n, 1, 3)) * spread
    centres[: n // 3] *= 0.1
    sizes = size * np.exp(rng.normal(size=(n, 1, 1)))
    return centres + rng.normal(size=(n, 3, 3)) * sizes


def check_tree(bvh, tris):
    nodes = bvh.nodes
    n = len(nodes)
    leaf = nodes["count"] > 0
    # every input triangle in exactly one leaf
    seen = np.zeros(len(tris), np.int64)
    for i in np.nonzero(leaf)[0]:
        first, count = int(nodes["link"][i]), int(nodes["count"][i])
        assert 1 <= count <= LEAF_SIZE
        idx = bvh.order[first : first + count]
        seen[idx] += 1
        # the leaf's box holds its triangles (the float32 rounding of both)
        v = tris[idx].reshape(-1, 3).astype(np.float32)
        assert np.all(v >= nodes["lo"][i]) and np.all(v <= nodes["hi"][i])
    assert np.all(seen == 1)
    # the triangles array is the input in leaf order
    np.testing.assert_array_equal(
        bvh.triangles[:, 4:7], tris[bvh.order, 1].astype(np.float32)
    )
    # children inside their parents; depth-first: the left child follows
    parent_of = np.full(n, -1)
    for i in np.nonzero(~leaf)[0]:
        for c in (i + 1, int(nodes["link"][i])):
            assert c > i and parent_of[c] == -1
            parent_of[c] = i
            assert np.all(nodes["lo"][c] >= nodes["lo"][i])
            assert np.all(nodes["hi"][c] <= nodes["hi"][i])
    assert parent_of[0] == -1 and np.all(parent_of[1:] >= 0)


@pytest.mark.parametrize("split", ["sah", "median"])
def test_every_triangle_in_one_leaf_and_children_inside_parents(split):
    tris = soup(3000)
    check_tree(build_bvh(tris, split=split), tris)


def test_sah_tree_costs_less_than_a_median_split():
    tris = soup(20000, size=0.05)
    sah = sah_cost(build_bvh(tris))
    median = sah_cost(build_bvh(tris, split="median"))
    # measured: 68.3 against 81.8 (17% less) on this soup; asking for 10%
    # leaves room for bin-boundary changes and still fails a builder whose
    # splits are no better than the median
    assert sah < 0.9 * median, (sah, median)


def test_degenerate_inputs_build():
    # all centroids at one point: no SAH split separates them; the object
    # median still halves every node down to the leaf size
    same = np.repeat(np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float), 50, 0)
    check_tree(build_bvh(same), same)
    one = same[:1]
    b = build_bvh(one)
    assert len(b.nodes) == 1 and b.nodes["count"][0] == 1
    empty = build_bvh(np.zeros((0, 3, 3)))
    assert len(empty.nodes) == 1 and empty.nodes["count"][0] == 0
    # an empty box (lo > hi) that no ray enters
    assert np.all(empty.nodes["lo"][0] > empty.nodes["hi"][0])


def test_a_helmet_sized_mesh_builds_in_seconds():
    tris = soup(70000, size=0.02)
    t0 = time.perf_counter()
    bvh = build_bvh(tris)
    dt = time.perf_counter() - t0
    # measured about 1 s here on a shared CPU; 6 s leaves room for a busy one
    # while failing a per-triangle Python loop (minutes)
    assert dt < 6.0, dt
    assert bvh.depth < 40
    assert np.all(bvh.nodes["count"] <= LEAF_SIZE)


def test_refit_follows_moved_triangles():
    tris = soup(3000)
    bvh = build_bvh(tris)
    moved = tris.copy()
    # a third of them carried 3 m away, the rest jittered
    rng = np.random.default_rng(5)
    moved[:1000] += np.array([3.0, -1.0, 2.0])
    moved += rng.normal(size=moved.shape) * 0.01
    fit = refit(bvh, moved)
    check_tree(fit, moved)
    np.testing.assert_array_equal(fit.nodes["link"], bvh.nodes["link"])
    # a built tree's boxes are the tightest: refitting to the same triangles
    # changes nothing
    same = refit(bvh, tris)
    np.testing.assert_array_equal(same.nodes, bvh.nodes)
    with pytest.raises(ValueError):
        refit(bvh, tris[:10])
