"""Ray-traced AO: rays from the G-buffer against a BVH of the scene's
triangles (:mod:`ember.ao.bvh`), then temporal accumulation and the shared
blur.

The BVH holds every opaque and alpha-masked triangle in world space (masked
ones occlude as if opaque: the traversal reads no textures); blended ones are
left out, as they are of the depth buffer. It is built once per scene upload;
when a node moves (the instance transforms change) its boxes are refitted in
place, and it is built again once the refitted tree's SAH cost exceeds
:data:`REBUILD_COST` times the cost it was built with. It must fit the
device's storage-buffer binding size, or the frame is refused with an
:class:`~ember.errors.InputError` naming the sizes.
"""

from __future__ import annotations

import hashlib
import logging
import time
import weakref

import numpy as np

from ..errors import InputError
from ..gpu.layout import Struct
from ..gpu.shaders import load_wgsl
from .bvh import Bvh, build_bvh, refit, sah_cost
from .common import add_ao_pass, ao_size, finish
from .history import finish_accumulated

#: The history-aware denoiser's taps each side and its Gaussian sigma (texels)
#: before the history narrows it: wider than the screen-space methods' blur,
#: as one or two rays a pixel are noisier than their slices.
DENOISE_RADIUS = 4
DENOISE_SIGMA = 2.5

__all__ = ["BvhBuffers", "add", "scene_bvh", "scene_triangles", "trace_rays"]

log = logging.getLogger("ember")

_PKG = "ember.ao"

#: The ray origin's offset along the normal: this fraction of the distance to
#: the camera (about 30 times a 32-bit float's resolution there, what the
#: reconstruction from depth loses), and no less than ORIGIN_MIN metres.
ORIGIN_SCALE = 4e-6
ORIGIN_MIN = 1e-5
#: Hits nearer than this many origin offsets are the ray's own surface.
TMIN_OFFSETS = 2.0
#: Refitted trees are built again past this multiple of their built SAH cost.
REBUILD_COST = 1.5
RTAO_PARAMS = Struct("RtaoParams", [("ao", "vec4f")], wgsl=(_PKG, "rtao.wgsl"))


class BvhBuffers:
    """A BVH uploaded as two storage buffers.

    Attributes
    ----------
    bvh
        The :class:`~ember.ao.bvh.Bvh`.
    nodes, triangles
        The wgpu buffers (``BvhNode`` and ``BvhTriangle`` arrays).
    stack
        The traversal stack's size (``STACK``): the depth plus one, rounded up.
    built_cost
        The SAH cost of the tree as built (refits keep it).
    """

    def __init__(self, device, bvh: Bvh) -> None:
        import wgpu

        self.bvh = bvh
        self.built_cost = sah_cost(bvh)
        self.stack = int(-(-(bvh.depth + 2) // 4) * 4)
        usage = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST
        self.nodes = device.create_buffer_with_data(
            label="rtao-bvh-nodes", data=bvh.nodes.tobytes(), usage=usage
        )
        tris = bvh.triangles if len(bvh.triangles) else np.zeros((1, 12), np.float32)
        self.triangles = device.create_buffer_with_data(
            label="rtao-bvh-triangles", data=tris.tobytes(), usage=usage
        )

    def update(self, device, bvh: Bvh) -> None:
        """Write ``bvh``, a refit of this tree (the same sizes), in place."""
        self.bvh = bvh
        device.queue.write_buffer(self.nodes, 0, bvh.nodes.tobytes())
        if len(bvh.triangles):
            device.queue.write_buffer(self.triangles, 0, bvh.triangles.tobytes())

    def destroy(self) -> None:
        self.nodes.destroy()
        self.triangles.destroy()


def scene_triangles(scene) -> np.ndarray:
    """``(T, 3, 3)`` world-space triangles of ``scene``'s (a
    :class:`~ember.scene.model.Scene`) opaque and alpha-masked primitives."""
    parts = []
    for _node, mesh, world in scene.mesh_instances():
        for prim in mesh.primitives:
            if prim.material is not None and prim.material.alpha_mode == "BLEND":
                continue
            pos = prim.positions.astype(np.float64) @ world[:3, :3].T + world[:3, 3]
            parts.append(pos[np.asarray(prim.indices, np.int64).reshape(-1, 3)])
    if not parts:
        return np.zeros((0, 3, 3))
    return np.concatenate(parts)


def check_fits(name: str, bvh: Bvh, limits: dict) -> None:
    """Raise :class:`InputError` when a buffer of ``bvh`` is larger than the
    device binds (``max-storage-buffer-binding-size``, ``max-buffer-size``)."""
    binding = int(limits.get("max-storage-buffer-binding-size", 128 << 20))
    buffer = int(limits.get("max-buffer-size", 256 << 20))
    limit = min(binding, buffer)
    worst = max(bvh.node_bytes, bvh.triangle_bytes)
    if worst > limit:
        mib = 1 << 20
        raise InputError(
            f"scene {name!r}: ray-traced AO needs a BVH of {len(bvh.nodes)} nodes "
            f"({bvh.node_bytes / mib:.1f} MiB) and {len(bvh.triangles)} triangles "
            f"({bvh.triangle_bytes / mib:.1f} MiB), but this device binds at most "
            f"{limit / mib:.1f} MiB a storage buffer (max-storage-buffer-binding-size "
            f"{binding}, max-buffer-size {buffer}); use a screen-space AO method "
            "such as gtao"
        )


def _transforms_key(scene_gpu) -> str:
    """A digest of the uploaded instance transforms: it changes when a node
    moves."""
    models = np.ascontiguousarray(scene_gpu.instance_data["model"])
    return hashlib.blake2b(models.tobytes(), digest_size=16).hexdigest()


#: SceneGpu -> (transforms key, BvhBuffers); an upload's BVH goes with it.
_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def scene_bvh(f) -> tuple[BvhBuffers, bool]:
    """The frame's scene BVH, built when the scene was uploaded and refitted
    (or built again) when it moved since the last call; returns ``(buffers,
    changed)``."""
    sg = f.scene
    if sg is None:  # an image with no scene: nothing occludes
        cached = _CACHE.get(f.services)
        if cached is None:
            cached = (None, BvhBuffers(f.device, build_bvh(np.zeros((0, 3, 3)))))
            _CACHE[f.services] = cached
        return cached[1], False
    key = _transforms_key(sg)
    cached = _CACHE.get(sg)
    if cached is not None and cached[0] == key:
        return cached[1], False
    t0 = time.perf_counter()
    tris = scene_triangles(sg.scene)
    if cached is not None and len(tris) == len(cached[1].bvh.order):
        old = cached[1]
        fit = refit(old.bvh, tris)
        if sah_cost(fit) <= REBUILD_COST * old.built_cost:
            old.update(f.device, fit)
            _CACHE[sg] = (key, old)
            return old, True
    bvh = build_bvh(tris)
    check_fits(sg.scene.name, bvh, f.gpu.limits)
    if cached is not None:
        cached[1].destroy()
    buffers = BvhBuffers(f.device, bvh)
    _CACHE[sg] = (key, buffers)
    log.debug(
        "rtao: BVH of %d triangles, %d nodes, depth %d in %.2f s",
        len(tris),
        len(bvh.nodes),
        bvh.depth,
        time.perf_counter() - t0,
    )
    return buffers, True


def trace_rays(device, buffers: BvhBuffers, origins, directions, tmax) -> np.ndarray:
    """Any-hit queries on the GPU: for each ray ``origins[i] + t *
    directions[i]`` (unit), ``0 < t < tmax[i]``, whether it meets a triangle
    of the BVH. Returns ``(N,)`` bool."""
    import wgpu

    o = np.asarray(origins, np.float32).reshape(-1, 3)
    d = np.asarray(directions, np.float32).reshape(-1, 3)
    n = len(o)
    rays = np.zeros((max(n, 1), 8), np.float32)
    rays[:n, :3] = o
    rays[:n, 3] = np.broadcast_to(np.asarray(tmax, np.float32), (n,))
    rays[:n, 4:7] = d
    code = load_wgsl(
        _PKG,
        "rtao_rays.wgsl",
        {"BVH_NODES": 0, "BVH_TRIANGLES": 1, "STACK": buffers.stack},
    )
    mod = device.create_shader_module(label="rtao-rays", code=code)
    pipe = device.create_compute_pipeline(
        label="rtao-rays",
        layout="auto",
        compute={"module": mod, "entry_point": "cs_main"},
    )
    ray_buf = device.create_buffer_with_data(
        data=rays[:n].tobytes() if n else rays.tobytes(),
        usage=wgpu.BufferUsage.STORAGE,
    )
    out = device.create_buffer(
        size=4 * max(n, 1),
        usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC,
    )
    bg = device.create_bind_group(
        layout=pipe.get_bind_group_layout(0),
        entries=[
            {"binding": 0, "resource": {"buffer": buffers.nodes}},
            {"binding": 1, "resource": {"buffer": buffers.triangles}},
            {"binding": 2, "resource": {"buffer": ray_buf}},
            {"binding": 3, "resource": {"buffer": out}},
        ],
    )
    enc = device.create_command_encoder()
    cp = enc.begin_compute_pass()
    cp.set_pipeline(pipe)
    cp.set_bind_group(0, bg)
    cp.dispatch_workgroups(-(-max(n, 1) // 64), 1, 1)
    cp.end()
    device.queue.submit([enc.finish()])
    hits = np.frombuffer(device.queue.read_buffer(out), np.uint32)[:n]
    ray_buf.destroy()
    out.destroy()
    return hits.astype(bool)


def add(f, settings, depth, normals):
    """Ray-traced AO at the settings' resolution, accumulated, blurred and
    upsampled: the AO texture handle."""
    size = ao_size(f, settings)
    buffers, moved = scene_bvh(f)
    params = RTAO_PARAMS.pack(
        ao=(settings.radius, f.width / size[0], ORIGIN_SCALE, ORIGIN_MIN)
    )
    ao = add_ao_pass(
        f,
        "rtao",
        file="rtao.wgsl",
        params=params,
        depth=depth,
        normals=normals,
        size=size,
        values={
            "RAYS": settings.rays,
            "TMIN_OFFSETS": float(TMIN_OFFSETS),
            "STACK": buffers.stack,
            "BVH_NODES": 4,
            "BVH_TRIANGLES": 5,
        },
        extra={4: {"buffer": buffers.nodes}, 5: {"buffer": buffers.triangles}},
    )
    if not settings.accumulate:
        return finish(f, settings, ao, depth, normals, name="rtao")
    return finish_accumulated(
        f,
        settings,
        ao,
        depth,
        normals,
        name="rtao",
        fresh=moved,
        radius=DENOISE_RADIUS,
        sigma=DENOISE_SIGMA,
    )
