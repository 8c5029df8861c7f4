"""Cluster (froxel) light assignment: a compute pass that fills the light grid's
per-cluster lists, and its CPU reference.

The clusters follow "Clustered Deferred and Forward Shading" (Olsson, Billeter
& Assarsson, HPG 2012) and "Practical Clustered Shading" (Persson, 2013):
``tiles_x * tiles_y`` screen tiles of ``ceil(width / tiles_x)`` by
``ceil(height / tiles_y)`` pixels, each cut into ``slices`` exponential depth
slices between :attr:`Clusters.near` and :attr:`Clusters.far`. The first slice
reaches back to the eye and the last one out to infinity, so fragments nearer
or farther than the slices still find a cluster (and transparent surfaces,
which no depth buffer bounds, can use the same lists).

A bounded light (sphere of radius ``range``) is listed in a cluster when the
sphere is not wholly outside any of the tile's four side planes and touches
the cluster's view-space axis-aligned box, the box of the tile's frustum
corners at the slice's near and far depths. The assignment needs no depth
buffer, so it runs before the prepass finishes and costs the same whatever
the scene's geometry.
"""

from __future__ import annotations

import math

import numpy as np

from ...gpu.layout import Struct
from ...gpu.shaders import load_wgsl
from . import (
    GridSpec,
    LightGridHandles,
    add_grid_buffers,
    add_overflow_readback,
)

__all__ = [
    "FAR",
    "add_cluster_culling",
    "cluster_grid_spec",
    "cluster_lists_reference",
    "tile_slopes",
]

#: View depth (m) standing for the unbounded far end of the last slice; the
#: shader uses the same value, so that the cluster boxes stay finite.
FAR = 1e30

_WG = 64


def cluster_grid_spec(clusters, width: int, height: int) -> GridSpec:
    """The light grid of :class:`~ember.view.Clusters` settings at a frame size.

    Parameters
    ----------
    clusters
        The view's :class:`~ember.view.Clusters`.
    width, height
        Frame size in pixels.

    Returns
    -------
    GridSpec
        Tiles of ``ceil(width / tiles_x)`` x ``ceil(height / tiles_y)`` pixels
        (the tile index :func:`light_cell` computes from a fragment's position)
        and exponential slices from ``clusters.near`` to ``clusters.far``.
    """
    return GridSpec(
        tiles_x=clusters.tiles_x,
        tiles_y=clusters.tiles_y,
        slices=clusters.slices,
        capacity=clusters.capacity,
        tile_w=float(math.ceil(width / clusters.tiles_x)),
        tile_h=float(math.ceil(height / clusters.tiles_y)),
        z_near=float(clusters.near),
        z_far=float(clusters.far),
    )


#: ``ClusterCullParams`` of ``cluster_culling.wgsl``.
CLUSTER_CULL_PARAMS = Struct(
    "ClusterCullParams",
    [("dims", "vec4u"), ("tile", "vec4f"), ("lights", "vec4u")],
    wgsl=("ember.paths.lightgrid", "cluster_culling.wgsl"),
)


def _cull_params(spec: GridSpec, first: int, end: int) -> np.ndarray:
    """The :data:`CLUSTER_CULL_PARAMS` record of a grid and a light range."""
    step = math.log(spec.z_far / spec.z_near) / spec.slices
    return CLUSTER_CULL_PARAMS.pack(
        dims=(spec.tiles_x, spec.tiles_y, spec.slices, spec.capacity),
        tile=(spec.tile_w, spec.tile_h, spec.z_near, step),
        lights=(first, end, 0, 0),
    )


def _pipelines(f):
    """Bind group layout and the two compute pipelines (cached per device)."""
    return f.cache.compute_set(
        "cluster-culling",
        load_wgsl("ember.paths.lightgrid", "cluster_culling.wgsl"),
        ["uniform", "storage", "storage", "storage"],
        ("clear", "assign"),
        groups_before=(f.layouts.frame,),
    )


def add_cluster_culling(f) -> LightGridHandles:
    """Add the cluster light-assignment compute pass and the overflow readback.

    Parameters
    ----------
    f
        The frame context: its scene's bounded lights
        ``[global_light_count, light_count)`` are assigned, ``f.view.clusters``
        shapes the grid (the camera comes from the frame uniforms).

    Returns
    -------
    LightGridHandles
        The grid, for ``common/light_grid.wgsl`` (group 3) in later passes.

    Raises
    ------
    InputError
        When the grid needs more storage or workgroups than the device has
        (the message names ``View.clusters``).
    """
    sg = f.scene
    spec = cluster_grid_spec(f.view.clusters, f.width, f.height)
    spec.check_limits(f.gpu, "View.clusters")
    layout, pipes = _pipelines(f)
    cull_params = f.uniform(
        "cluster-cull-params",
        _cull_params(spec, sg.global_light_count, sg.light_count),
    )

    def setup(b):
        return add_grid_buffers(b, f, spec, "clusters")

    def execute(ctx, grid):
        counts = ctx.buffer(grid.counts)
        lights = ctx.buffer(grid.lights)
        overflow = ctx.buffer(grid.overflow)
        bg = f.bind_group(
            ("cluster-culling", counts, lights, overflow),
            lambda: f.device.create_bind_group(
                label="cluster-culling",
                layout=layout,
                entries=[
                    {"binding": 0, "resource": {"buffer": cull_params}},
                    {"binding": 1, "resource": {"buffer": counts}},
                    {"binding": 2, "resource": {"buffer": lights}},
                    {"binding": 3, "resource": {"buffer": overflow}},
                ],
            ),
        )
        cp = ctx.begin_compute_pass()
        cp.set_bind_group(0, f.frame_bind_group())
        cp.set_bind_group(1, bg)
        # The overflow counter is a pooled buffer with old contents.
        cp.set_pipeline(pipes["clear"])
        cp.dispatch_workgroups(1)
        cp.set_pipeline(pipes["assign"])
        cp.dispatch_workgroups(spec.tiles_x, spec.tiles_y)
        cp.end()

    grid = f.add_pass("cluster_culling", setup, execute, kind="compute")
    add_overflow_readback(f, grid, "clusters")
    return grid


# -- CPU reference ----------------------------------------------------------------


def tile_slopes(spec: GridSpec, proj: np.ndarray, width: int, height: int):
    """View-space edge slopes of every tile: ``(left, right)`` as x / depth per
    column and ``(bottom, top)`` as y / depth per row (row 0 at the top)."""
    p = np.asarray(proj, np.float64)
    tx = np.arange(spec.tiles_x, dtype=np.float64)
    ty = np.arange(spec.tiles_y, dtype=np.float64)
    x0 = np.minimum(tx * spec.tile_w, width)
    x1 = np.minimum((tx + 1) * spec.tile_w, width)
    y0 = np.minimum(ty * spec.tile_h, height)
    y1 = np.minimum((ty + 1) * spec.tile_h, height)
    left = (2.0 * x0 / width - 1.0 + p[0, 2]) / p[0, 0]
    right = (2.0 * x1 / width - 1.0 + p[0, 2]) / p[0, 0]
    top = (1.0 - 2.0 * y0 / height + p[1, 2]) / p[1, 1]
    bottom = (1.0 - 2.0 * y1 / height + p[1, 2]) / p[1, 1]
    return (left, right), (bottom, top)


def cluster_lists_reference(
    lights_view_space: np.ndarray,
    spec: GridSpec,
    proj: np.ndarray,
    width: int,
    height: int,
    *,
    margin: float = 0.0,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """The cluster lists the GPU pass builds, computed in float64 with numpy.

    Parameters
    ----------
    lights_view_space
        ``(N, 4)`` view-space light centres (x, y, z; the camera looks down -Z)
        and ranges (m).
    spec
        The grid (:func:`cluster_grid_spec`).
    proj
        The camera's projection matrix (the shader reads the same one).
    width, height
        Frame size in pixels.
    margin
        Grow (> 0) or shrink (< 0) every radius by ``margin * (range + |centre|)``:
        with ``+eps`` and ``-eps`` the two results bracket any answer that only
        differs on lights within ``eps`` (relative) of a cluster's boundary.

    Returns
    -------
    counts
        ``(cells,)`` int64 lights touching each cluster (may exceed the
        capacity), cells indexed ``(slice * tiles_y + ty) * tiles_x + tx``.
    lists
        Per cell, the indices (into ``lights_view_space``) of the first
        ``capacity`` of them in ascending order, as the GPU stores them.
    """
    lv = np.asarray(lights_view_space, np.float64).reshape(-1, 4)
    c = lv[:, :3]
    r = lv[:, 3] + margin * (lv[:, 3] + np.linalg.norm(c, axis=1))
    (left, right), (bottom, top) = tile_slopes(spec, proj, width, height)
    k = np.arange(spec.slices + 1, dtype=np.float64)
    z = spec.z_near * np.exp(k * (math.log(spec.z_far / spec.z_near) / spec.slices))
    z[0], z[-1] = 0.0, FAR
    za, zb = z[:-1], z[1:]

    def side(nx, ny, nz):
        # Signed distances (lights, planes) of the centres from planes through
        # the eye with normals (nx, ny, nz) per plane.
        d = c[:, 0:1] * nx + c[:, 1:2] * ny + c[:, 2:3] * nz
        return d / np.sqrt(nx * nx + ny * ny + nz * nz)

    one, zero = np.ones_like(left), np.zeros_like(left)
    in_x = (side(one, zero, left) >= -r[:, None]) & (
        side(-one, zero, -right) >= -r[:, None]
    )
    one_y, zero_y = np.ones_like(bottom), np.zeros_like(bottom)
    in_y = (side(zero_y, one_y, bottom) >= -r[:, None]) & (
        side(zero_y, -one_y, -top) >= -r[:, None]
    )
    # Box per (slice, column) in x and (slice, row) in y; z per slice.
    xs = np.stack([np.multiply.outer(z, e) for e in (left, right) for z in (za, zb)])
    ys = np.stack([np.multiply.outer(z, e) for e in (bottom, top) for z in (za, zb)])
    lo_x, hi_x = xs.min(axis=0), xs.max(axis=0)  # (slices, tiles_x)
    lo_y, hi_y = ys.min(axis=0), ys.max(axis=0)  # (slices, tiles_y)
    lo_z, hi_z = -zb, -za

    def axis_gap(v, lo, hi):
        # (lights, slices, tiles) squared distance from v to [lo, hi].
        v = v[:, None, None]
        g = v - np.clip(v, lo[None], hi[None])
        return g * g

    dx = axis_gap(c[:, 0], lo_x, hi_x)  # (N, S, X)
    dy = axis_gap(c[:, 1], lo_y, hi_y)  # (N, S, Y)
    dz = axis_gap(c[:, 2], lo_z[:, None], hi_z[:, None])[:, :, 0]  # (N, S)
    d2 = dz[:, :, None, None] + dy[:, :, :, None] + dx[:, :, None, :]  # (N,S,Y,X)
    hit = d2 <= (r * r)[:, None, None, None]
    hit &= in_y[:, None, :, None] & in_x[:, None, None, :]
    hit = hit.reshape(len(lv), spec.cells)
    counts = hit.sum(axis=0).astype(np.int64)
    lists = [np.nonzero(hit[:, cell])[0][: spec.capacity] for cell in range(spec.cells)]
    return counts, lists
