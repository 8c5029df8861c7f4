"""A bounding volume hierarchy over world-space triangles, built on the CPU
for the ray-traced AO's traversal in WGSL (:mod:`ember.ao.rtao`).

The build is the binned surface area heuristic of Wald, "On fast
construction of SAH-based bounding volume hierarchies" (IEEE Symposium on
Interactive Ray Tracing, 2007): each node's triangles are binned by centroid
into :data:`BINS` slabs along each axis, and the split between two bins that
minimises ``area(left) * count(left) + area(right) * count(right)`` wins.
Every node of one depth is split at once with array operations (a level of
the tree is a handful of numpy calls however many nodes it holds), so a
70 000-triangle mesh builds in a second or two.

When only the triangles' positions change (nodes moving), :func:`refit`
keeps the tree and recomputes its boxes bottom up, a few array operations.

The tree is flattened depth first: an interior node's left child is the next
node, its right child is named by the node; a leaf names its first triangle
and holds at most :data:`LEAF_SIZE`. ``nodes`` and ``triangles`` are the
storage-buffer arrays ``rtao_trace.wgsl`` reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "BINS",
    "LEAF_SIZE",
    "NODE_DTYPE",
    "TRIANGLE_BYTES",
    "Bvh",
    "build_bvh",
    "refit",
    "sah_cost",
]

#: Centroid bins along each axis (Wald 2007 finds 8-16 as good as a full sweep).
BINS = 12
#: The most triangles a leaf holds; a node with more is always split.
LEAF_SIZE = 4
#: Below this depth nodes split at the object median instead (half their
#: triangles each side), which bounds the tree's depth, and so the traversal
#: stack, to about this plus log2 of the triangle count on any input.
SAH_DEPTH = 40
#: The relative costs of a node visit and a triangle test in :func:`sah_cost`.
COST_TRAVERSE = 1.0
COST_INTERSECT = 1.0

#: One flattened node: bounds, and ``link`` (interior: the right child's index;
#: leaf: the first triangle's) and ``count`` (triangles; 0 for interior nodes).
#: 32 bytes, laid out as WGSL's ``BvhNode`` (a vec3f then a u32, twice).
NODE_DTYPE = np.dtype(
    [("lo", "<f4", 3), ("link", "<u4"), ("hi", "<f4", 3), ("count", "<u4")]
)
#: One triangle: three vertices, each a vec4f with w unused.
TRIANGLE_BYTES = 48


@dataclass
class Bvh:
    """A flattened BVH.

    Attributes
    ----------
    nodes
        ``NODE_DTYPE`` records in depth-first order (the root first).
    triangles
        ``(T, 12)`` float32: each triangle's vertices as padded vec4s, in leaf
        order.
    order
        ``(T,)`` index of each of ``triangles`` in the builder's input.
    depth
        Edges from the root to the deepest leaf.
    """

    nodes: np.ndarray
    triangles: np.ndarray
    order: np.ndarray
    depth: int

    @property
    def node_bytes(self) -> int:
        return int(self.nodes.nbytes)

    @property
    def triangle_bytes(self) -> int:
        return int(len(self.triangles) * TRIANGLE_BYTES)

    def leaves(self) -> np.ndarray:
        """Indices of the leaf nodes."""
        return np.nonzero(self.nodes["count"] > 0)[0]


def _area(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Surface area of boxes (0 for empty ones, whose lo > hi)."""
    d = np.maximum(hi - lo, 0.0)
    return 2.0 * (d[..., 0] * d[..., 1] + d[..., 1] * d[..., 2] + d[..., 2] * d[..., 0])


def _segments(starts: np.ndarray, counts: np.ndarray):
    """For contiguous ranges ``[start, start + count)``: each element's range
    number, its position, and the ranges' offsets in the concatenation."""
    offsets = np.zeros(len(counts), np.int64)
    np.cumsum(counts[:-1], out=offsets[1:])
    seg = np.repeat(np.arange(len(counts)), counts)
    pos = starts[seg] + (np.arange(len(seg)) - offsets[seg])
    return seg, pos, offsets


def _sah_splits(seg, c, tlo, thi, cmin, cmax):
    """The best binned-SAH split of each node: ``(cost, axis, bin)`` with the
    left side holding bins ``<= bin``; cost is inf where no split separates
    the centroids (all in one bin on every axis)."""
    k = len(cmin)
    ext = cmax - cmin
    scale = np.where(ext > 0, BINS / np.where(ext > 0, ext, 1.0), 0.0)
    b = ((c - cmin[seg]) * scale[seg]).astype(np.int64)
    np.clip(b, 0, BINS - 1, out=b)
    # One key a (node, axis, bin); each triangle lands in three of them.
    keys = ((seg[:, None] * 3 + np.arange(3)) * BINS + b).reshape(-1)
    n = k * 3 * BINS
    count = np.bincount(keys, minlength=n).reshape(k, 3, BINS)
    # Each bin's bounds: the keys sorted, then one reduction a run of equal
    # keys (several times faster than np.minimum.at on rows).
    by = np.argsort(keys, kind="stable")
    sk = keys[by]
    runs = np.flatnonzero(np.concatenate(([True], sk[1:] != sk[:-1])))
    src = by // 3  # the triangle of each sorted key
    blo = np.full((n, 3), np.inf)
    bhi = np.full((n, 3), -np.inf)
    blo[sk[runs]] = np.minimum.reduceat(tlo[src], runs)
    bhi[sk[runs]] = np.maximum.reduceat(thi[src], runs)
    blo = blo.reshape(k, 3, BINS, 3)
    bhi = bhi.reshape(k, 3, BINS, 3)
    # Sweep from the left and from the right (Wald 2007, section 3.2).
    lcount = np.cumsum(count, axis=2)[:, :, :-1]
    llo = np.minimum.accumulate(blo, axis=2)[:, :, :-1]
    lhi = np.maximum.accumulate(bhi, axis=2)[:, :, :-1]
    rcount = np.cumsum(count[:, :, ::-1], axis=2)[:, :, ::-1][:, :, 1:]
    rlo = np.minimum.accumulate(blo[:, :, ::-1], axis=2)[:, :, ::-1][:, :, 1:]
    rhi = np.maximum.accumulate(bhi[:, :, ::-1], axis=2)[:, :, ::-1][:, :, 1:]
    with np.errstate(invalid="ignore"):
        cost = _area(llo, lhi) * lcount + _area(rlo, rhi) * rcount
    cost = np.where((lcount > 0) & (rcount > 0), cost, np.inf).reshape(k, -1)
    best = np.argmin(cost, axis=1)
    return cost[np.arange(k), best], best // (BINS - 1), best % (BINS - 1), b


def build_bvh(triangles: np.ndarray, *, split: str = "sah") -> Bvh:
    """The BVH of ``triangles`` (``(T, 3, 3)``, world space).

    ``split`` is ``"sah"`` (binned SAH, the default) or ``"median"`` (every
    node halved at the object median along its centroids' longest axis: the
    baseline the SAH is measured against)."""
    tris = np.asarray(triangles, np.float64).reshape(-1, 3, 3)
    t = len(tris)
    tlo = tris.min(axis=1)
    thi = tris.max(axis=1)
    cen = 0.5 * (tlo + thi)
    order = np.arange(t, dtype=np.int64)
    cap = max(2 * t, 1)
    n_start = np.zeros(cap, np.int64)
    n_count = np.zeros(cap, np.int64)
    n_left = np.full(cap, -1, np.int64)
    n_lo = np.zeros((cap, 3))
    n_hi = np.zeros((cap, 3))
    n_count[0] = t
    if t:
        n_lo[0], n_hi[0] = tlo.min(axis=0), thi.max(axis=0)
    else:  # an empty box no ray enters
        n_lo[0], n_hi[0] = 1.0, -1.0
    used = 1
    frontier = np.array([0], np.int64)
    depth = 0
    while True:
        frontier = frontier[n_count[frontier] > LEAF_SIZE]
        if not len(frontier):
            break
        starts, counts = n_start[frontier], n_count[frontier]
        seg, pos, offsets = _segments(starts, counts)
        p = order[pos]
        c = cen[p]
        cmin = np.minimum.reduceat(c, offsets)
        cmax = np.maximum.reduceat(c, offsets)
        k = len(frontier)
        if split == "sah" and depth < SAH_DEPTH:
            cost, axis, cut, bins = _sah_splits(seg, c, tlo[p], thi[p], cmin, cmax)
        else:
            cost = np.full(k, np.inf)
            axis = np.argmax(cmax - cmin, axis=1)
            cut = bins = None
        median = ~np.isfinite(cost)
        # Reorder each node's triangles: the SAH's by side (stable), the
        # median's by centroid along the axis, then halved.
        ax = axis[seg]
        key = c[np.arange(len(seg)), ax]
        nleft = counts // 2
        if bins is not None and not median.all():
            side = (bins[np.arange(len(seg)), ax] > cut[seg]).astype(np.float64)
            key = np.where(median[seg], key, side)
            sah = ~median
            right = np.bincount(seg, weights=side, minlength=k).astype(np.int64)
            nleft[sah] = counts[sah] - right[sah]
        perm = np.lexsort((key, seg))
        order[pos] = p[perm]
        # The children, left then right, in the next free slots.
        left = np.arange(used, used + 2 * k, 2)
        right = left + 1
        used += 2 * k
        n_left[frontier] = left
        n_start[left], n_count[left] = starts, nleft
        n_start[right], n_count[right] = starts + nleft, counts - nleft
        bounds_at = np.empty(2 * k, np.int64)
        bounds_at[0::2] = offsets
        bounds_at[1::2] = offsets + nleft
        q = p[perm]
        lo = np.minimum.reduceat(tlo[q], bounds_at)
        hi = np.maximum.reduceat(thi[q], bounds_at)
        n_lo[left], n_hi[left] = lo[0::2], hi[0::2]
        n_lo[right], n_hi[right] = lo[1::2], hi[1::2]
        frontier = np.concatenate([left, right])
        depth += 1
    return _flatten(tris, order, used, n_start, n_count, n_left, n_lo, n_hi, depth)


def _flatten(tris, order, used, n_start, n_count, n_left, n_lo, n_hi, depth) -> Bvh:
    """Depth-first order: each interior node is followed by its left subtree,
    then its right one."""
    left = n_left[:used].tolist()
    flat = np.empty(used, np.int64)  # flat index -> build index
    where = np.empty(used, np.int64)  # build index -> flat index
    stack = [0]
    i = 0
    while stack:
        b = stack.pop()
        flat[i] = b
        where[b] = i
        i += 1
        lb = left[b]
        if lb >= 0:
            stack.append(lb + 1)
            stack.append(lb)
    nodes = np.zeros(used, NODE_DTYPE)
    nodes["lo"] = n_lo[flat]
    nodes["hi"] = n_hi[flat]
    lc = n_left[flat]
    leaf = lc < 0
    nodes["count"] = np.where(leaf, n_count[flat], 0)
    nodes["link"] = np.where(leaf, n_start[flat], where[np.where(leaf, 0, lc + 1)])
    out = np.zeros((len(order), 12), np.float32)
    v = tris[order].astype(np.float32)
    for j in range(3):
        out[:, 4 * j : 4 * j + 3] = v[:, j]
    return Bvh(nodes=nodes, triangles=out, order=order, depth=depth)


def sah_cost(bvh: Bvh) -> float:
    """The tree's SAH cost (Wald 2007, eq. 1): the expected cost of a ray
    through the root's box, each node weighted by its area over the root's."""
    n = bvh.nodes
    area = _area(n["lo"].astype(np.float64), n["hi"].astype(np.float64))
    root = area[0]
    if root <= 0:
        return 0.0
    leaf = n["count"] > 0
    cost = (
        COST_TRAVERSE * area[~leaf].sum()
        + COST_INTERSECT * (area[leaf] * n["count"][leaf]).sum()
    )
    return float(cost / root)


def _levels(nodes: np.ndarray) -> list[np.ndarray]:
    """The interior nodes by depth (the root's first)."""
    n = len(nodes)
    depth = np.zeros(n, np.int64)
    interior = np.nonzero(nodes["count"] == 0)[0]
    link = nodes["link"].astype(np.int64)
    # parents precede their children in the depth-first order
    for i in interior.tolist():
        depth[i + 1] = depth[link[i]] = depth[i] + 1
    if n == 1 or not len(interior):
        return []
    d = depth[interior]
    return [interior[d == k] for k in range(int(d.max()) + 1)]


def refit(bvh: Bvh, triangles: np.ndarray) -> Bvh:
    """``bvh``'s tree over ``triangles`` moved (the same triangles, in the
    order :func:`build_bvh` was given them): each leaf's box from its
    triangles, then each interior box from its children's, deepest first."""
    tris = np.asarray(triangles, np.float64).reshape(-1, 3, 3)
    if len(tris) != len(bvh.order):
        raise ValueError(f"refit: {len(tris)} triangles, the tree has {len(bvh.order)}")
    nodes = bvh.nodes.copy()
    t = tris[bvh.order]
    leaf = np.nonzero(nodes["count"] > 0)[0]
    if len(leaf):
        # the leaves' ranges partition the triangles: one reduction a range
        start = nodes["link"][leaf].astype(np.int64)
        by = np.argsort(start)
        lo = np.minimum.reduceat(t.min(axis=1), start[by])
        hi = np.maximum.reduceat(t.max(axis=1), start[by])
        nodes["lo"][leaf[by]] = lo
        nodes["hi"][leaf[by]] = hi
    levels = _levels(nodes)
    link = nodes["link"].astype(np.int64)
    for rows in reversed(levels):
        nodes["lo"][rows] = np.minimum(nodes["lo"][rows + 1], nodes["lo"][link[rows]])
        nodes["hi"][rows] = np.maximum(nodes["hi"][rows + 1], nodes["hi"][link[rows]])
    out = np.zeros_like(bvh.triangles)
    v = t.astype(np.float32)
    for j in range(3):
        out[:, 4 * j : 4 * j + 3] = v[:, j]
    return Bvh(nodes=nodes, triangles=out, order=bvh.order, depth=bvh.depth)
