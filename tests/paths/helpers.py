"""Scenes, cameras and metrics the rendering-path tests share."""

from __future__ import annotations

import numpy as np

from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Mesh, Node, Primitive, Scene

#: A 2 m square in the z = 0 plane facing +Z.
QUAD = dict(
    positions=[[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]],
    indices=[0, 1, 2, 0, 2, 3],
)


def facing_camera(distance: float = 1.0, yfov: float = 0.5) -> CameraSpec:
    """A camera on +Z looking at the origin, where :data:`QUAD` lies."""
    return CameraSpec(
        look_at((0, 0, distance), (0, 0, 0)), Camera(yfov=yfov, znear=0.01), "test"
    )


def dark_scene(material, lights=()) -> Scene:
    """:data:`QUAD` with ``material`` under a black sky, plus light nodes."""
    s = Scene(name="exact", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    s.add(Node(name="quad", mesh=Mesh([Primitive(**QUAD, material=material)])))
    for node in lights:
        s.add(node)
    return s


def psnr(
    image: np.ndarray, reference: np.ndarray, *, peak: float | None = None
) -> float:
    """PSNR in dB of ``image`` against ``reference`` over the RGB channels.

    Only pixels where the reference is finite count; a non-finite value in
    ``image`` there gives ``-inf`` (the worst disagreement, not one to leave
    out). ``peak`` defaults to the reference's maximum.
    """
    a = np.asarray(image, np.float64)[..., :3]
    b = np.asarray(reference, np.float64)[..., :3]
    assert a.shape == b.shape, f"shape {a.shape} != reference {b.shape}"
    finite = np.isfinite(b).all(axis=-1)
    if not finite.any():
        raise ValueError("the reference has no finite pixel")
    if not np.isfinite(a[finite]).all():
        return float("-inf")
    peak = float(b[finite].max()) if peak is None else float(peak)
    mse = float(np.mean((a[finite] - b[finite]) ** 2))
    return float("inf") if mse == 0.0 else 10.0 * float(np.log10(peak * peak / mse))


def assert_steady_state(renderer: Renderer, scene, frames: int = 3) -> None:
    """After two warm-up frames, further frames create no texture, view,
    pipeline or bind group."""
    for _ in range(2):
        renderer.render(scene)

    def counters():
        p = renderer.pool
        return (
            p.created_total,
            p.live_textures,
            p.views_created,
            len(renderer.cache),
            renderer.bind_groups_built,
        )

    before = counters()
    for _ in range(frames):
        renderer.render(scene)
    assert counters() == before
