"""Screen-tile light culling, shared by the tiled-deferred and forward+ paths.

One compute workgroup per ``View.tiles.size`` pixel tile reduces the tile's
opaque depth to a ``[min, max]`` view-depth range and tests every bounded light's
sphere against the tile's four side planes and that range ("Tiled Shading",
Olsson & Assarsson, 2011; "Forward+", Harada, McKee & Yang, 2012). The lists
follow the light-grid conventions of :mod:`ember.paths.lightgrid` (a tile grid
is a cluster grid with one slice), with a second set for transparent surfaces
over ``[camera near, max depth]``.

:func:`tile_lists_reference` computes the same lists on the CPU in float64, the
referee of the GPU pass in the tests.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import wgpu

from ...gpu.shaders import load_wgsl
from ..common import FramePrep
from . import (
    GridSpec,
    LightGridHandles,
    add_grid_buffers,
    add_overflow_readback,
)

__all__ = [
    "add_light_grid_readback",
    "add_tile_culling",
    "tile_grid_spec",
    "tile_lists_reference",
    "tile_planes",
]


def tile_grid_spec(prep: FramePrep, view) -> GridSpec:
    """The tile grid of one frame: ``View.tiles.size`` pixel tiles covering the
    viewport (the last row and column may be partial), one depth slice,
    ``View.tiles.capacity`` lights per list and a transparent list set."""
    size = view.tiles.size
    return GridSpec(
        tiles_x=-(-prep.width // size),
        tiles_y=-(-prep.height // size),
        slices=1,
        capacity=view.tiles.capacity,
        tile_w=float(size),
        tile_h=float(size),
        z_near=float(prep.near),
        z_far=float(prep.far) if prep.far is not None else math.inf,
        transparent_lists=True,
    )


def _culling_pipeline(f):
    return f.cache.compute_set(
        "tile-culling",
        load_wgsl("ember.paths.lightgrid", "tile_culling.wgsl"),
        ["uniform", "depth-texture", "storage", "storage", "storage"],
        ("clear", "cull"),
        groups_before=(f.layouts.frame,),
    )


def add_tile_culling(f, depth) -> LightGridHandles:
    """The tile light-culling compute pass.

    Parameters
    ----------
    f
        The frame context: its scene's bounded lights
        ``[global_light_count, light_count)`` are culled, ``f.view.tiles`` sets
        the tile size and the list capacity.
    depth
        Handle of the reversed-Z opaque depth (prepass or G-buffer), sampled.

    Returns
    -------
    LightGridHandles
        The grid; shading passes declare ``grid.reads`` and bind
        :func:`~ember.paths.lightgrid.grid_bind_group`. Lights beyond the
        capacity are reported as ``frame.stats["light_list_overflow"]``.
    """
    spec = tile_grid_spec(f.prep, f.view)
    spec.check_limits(f.gpu, "View.tiles")
    layout, pipes = _culling_pipeline(f)

    def setup(b):
        b.sample(depth)
        return add_grid_buffers(b, f, spec, "tile_lights")

    def execute(ctx, grid):
        dv = ctx.view(depth)
        counts, lights, overflow = (
            ctx.buffer(grid.counts),
            ctx.buffer(grid.lights),
            ctx.buffer(grid.overflow),
        )
        bg = f.bind_group(
            ("tile-culling", grid.params, dv, counts, lights, overflow),
            lambda: f.device.create_bind_group(
                label="tile-culling",
                layout=layout,
                entries=[
                    {"binding": 0, "resource": {"buffer": grid.params}},
                    {"binding": 1, "resource": dv},
                    {"binding": 2, "resource": {"buffer": counts}},
                    {"binding": 3, "resource": {"buffer": lights}},
                    {"binding": 4, "resource": {"buffer": overflow}},
                ],
            ),
        )
        cp = ctx.begin_compute_pass()
        cp.set_bind_group(0, f.frame_bind_group())
        cp.set_bind_group(1, bg)
        # The pooled counter holds an old frame's value; dispatches in one pass
        # are ordered, so zeroing it in a first dispatch needs no copy usage.
        cp.set_pipeline(pipes["clear"])
        cp.dispatch_workgroups(1)
        cp.set_pipeline(pipes["cull"])
        cp.dispatch_workgroups(spec.tiles_x, spec.tiles_y)
        cp.end()

    grid = f.add_pass("tile_culling", setup, execute, kind="compute")
    add_overflow_readback(f, grid, "View.tiles")
    return grid


def add_light_grid_readback(
    f, grid: LightGridHandles, what: str
) -> Callable[[], tuple[np.ndarray, np.ndarray]]:
    """Copy a light grid's counts and lists out of the frame, for inspection.

    Returns a function to call once the frame has been submitted; it gives
    ``(counts, lights)``: ``(total_cells,)`` uint32 counts (which may exceed the
    capacity) and ``(total_cells, capacity)`` uint32 light indices, of which
    the first ``min(count, capacity)`` of each row are valid.
    """
    spec = grid.spec
    n_counts = 4 * max(spec.total_cells, 1)
    n_lights = 4 * max(spec.total_cells * spec.capacity, 1)
    counts_st = f.staging_buffer(f"{what}-counts", n_counts)
    lights_st = f.staging_buffer(f"{what}-lights", n_lights)

    def setup(b):
        b.read(grid.counts, "copy_src")
        b.read(grid.lights, "copy_src")
        b.side_effect()

    def execute(ctx, _):
        enc = ctx.encoder
        enc.copy_buffer_to_buffer(ctx.buffer(grid.counts), 0, counts_st, 0, n_counts)
        enc.copy_buffer_to_buffer(ctx.buffer(grid.lights), 0, lights_st, 0, n_lights)

    f.add_pass(f"readback_{what}_lists", setup, execute, kind="transfer")

    def read() -> tuple[np.ndarray, np.ndarray]:
        out = []
        for buf, size in ((counts_st, n_counts), (lights_st, n_lights)):
            buf.map_sync(wgpu.MapMode.READ, 0, size)
            try:
                out.append(np.frombuffer(buf.read_mapped(0, size), np.uint32).copy())
            finally:
                buf.unmap()
        counts = out[0][: spec.total_cells]
        lights = out[1][: spec.total_cells * spec.capacity]
        return counts, lights.reshape(spec.total_cells, spec.capacity)

    return read


def tile_planes(
    spec: GridSpec, width: int, height: int, proj: np.ndarray
) -> np.ndarray:
    """The side planes of every tile in view space, float64.

    Returns ``(tiles_y, tiles_x, 4, 4)``: left, right, bottom, top planes
    ``(nx, ny, nz, d)`` with unit normals pointing into the tile's frustum, so
    ``n . c + d`` is the signed distance of a view-space point ``c``. Tile rows
    count from the top of the screen; partial edge tiles end at the viewport.
    """
    p = np.asarray(proj, np.float64)
    tx = np.arange(spec.tiles_x, dtype=np.float64)
    ty = np.arange(spec.tiles_y, dtype=np.float64)
    x0 = tx * spec.tile_w * (2.0 / width) - 1.0
    x1 = np.minimum((tx + 1.0) * spec.tile_w, width) * (2.0 / width) - 1.0
    y_top = 1.0 - ty * spec.tile_h * (2.0 / height)
    y_bottom = 1.0 - np.minimum((ty + 1.0) * spec.tile_h, height) * (2.0 / height)
    shape = (spec.tiles_y, spec.tiles_x, 4)
    planes = np.stack(
        [
            np.broadcast_to(p[0] - x0[None, :, None] * p[3], shape),
            np.broadcast_to(x1[None, :, None] * p[3] - p[0], shape),
            np.broadcast_to(p[1] - y_bottom[:, None, None] * p[3], shape),
            np.broadcast_to(y_top[:, None, None] * p[3] - p[1], shape),
        ],
        axis=2,
    )
    return planes / np.linalg.norm(planes[..., :3], axis=-1, keepdims=True)


def _tile_depth_range(depth_view_z: np.ndarray, spec: GridSpec):
    h, w = depth_view_z.shape
    th, tw = int(spec.tile_h), int(spec.tile_w)
    padded = np.full((spec.tiles_y * th, spec.tiles_x * tw), np.inf)
    padded[:h, :w] = depth_view_z
    tiles = padded.reshape(spec.tiles_y, th, spec.tiles_x, tw).transpose(0, 2, 1, 3)
    tiles = tiles.reshape(spec.tiles_y, spec.tiles_x, th * tw)
    finite = np.isfinite(tiles)
    z_min = np.where(finite, tiles, np.inf).min(axis=-1)
    z_max = np.where(finite, tiles, -np.inf).max(axis=-1)
    return z_min, z_max, finite.any(axis=-1)


def tile_lists_reference(
    depth_view_z: np.ndarray,
    lights: np.ndarray,
    spec: GridSpec,
    view: np.ndarray,
    proj: np.ndarray,
    *,
    first: int = 0,
    tolerance: float = 0.0,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Which lights touch each tile, computed on the CPU in float64.

    The same tests as ``tile_culling.wgsl``: the light sphere (radius = range)
    against the tile's four side planes, and its view-depth span against the
    tile's opaque ``[min, max]`` depth (opaque lists, empty for sky-only tiles)
    or ``[spec.z_near, max]`` (transparent lists, ``[z_near, inf)`` for sky-only
    tiles).

    Parameters
    ----------
    depth_view_z
        ``(H, W)`` view distance along -Z in metres, ``inf`` where nothing was
        drawn (the renderer's depth AOV).
    lights
        ``(N, 4+)`` bounded lights: world position xyz and range (the first four
        floats of the packed ``Light`` structs).
    spec
        The grid (:func:`tile_grid_spec`), with ``transparent_lists``.
    view, proj
        World-to-view and projection matrices of the frame.
    first
        Light-buffer index of ``lights[0]`` (``sg.global_light_count``), added to
        the returned indices.
    tolerance
        Relative slack of every test: a test passes when its margin is at least
        ``-tolerance * (|c| + r)`` (``c`` the light's view-space centre, ``r`` its
        range). Positive values give a superset of the exact lists, negative
        ones a subset; the two bracket the lights that float32 on the GPU may
        decide either way.

    Returns
    -------
    counts : ndarray
        ``(total_cells,)`` list lengths, opaque cells first, uncapped.
    lists : list of ndarray
        Sorted light indices of each cell, in the same order.
    """
    z = np.asarray(depth_view_z, np.float64)
    h, w = z.shape
    pr = np.asarray(lights, np.float64).reshape(-1, np.shape(lights)[-1])[:, :4]
    v = np.asarray(view, np.float64)
    c = pr[:, :3] @ v[:3, :3].T + v[:3, 3]
    r = pr[:, 3]
    slack = tolerance * (np.linalg.norm(c, axis=1) + r)
    planes = tile_planes(spec, w, h, proj)
    dist = planes[..., :3] @ c.T + planes[..., 3:4]  # (ty, tx, 4, N)
    inside = (dist + r + slack >= 0.0).all(axis=2)
    z_min, z_max, has = _tile_depth_range(z, spec)
    reach_near = -c[:, 2] + r + slack
    reach_far = -c[:, 2] - r - slack
    opaque = (
        inside
        & has[..., None]
        & (reach_near >= z_min[..., None])
        & (reach_far <= z_max[..., None])
    )
    transparent = (
        inside
        & (reach_near >= spec.z_near)
        & (~has[..., None] | (reach_far <= z_max[..., None]))
    )
    n = len(pr)
    cells = [*opaque.reshape(-1, n), *transparent.reshape(-1, n)]
    counts = np.array([int(m.sum()) for m in cells], np.int64)
    lists = [first + np.nonzero(m)[0] for m in cells]
    return counts, lists
