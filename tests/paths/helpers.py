"""Scenes, cameras and metrics the rendering-path tests share."""

from __future__ import annotations

import numpy as np

from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Mesh, Node, Primitive, Scene
from ember.view import View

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
    image: np.ndarray, reference: np.ndarray, *, peak: float | None = 1.0
) -> float:
    """PSNR in dB of ``image`` against ``reference`` over the RGB channels.

    Only pixels where the reference is finite count; a non-finite value in
    ``image`` there gives ``-inf`` (the worst disagreement, not one to leave
    out). ``peak`` is display white, 1.0, by default: the images are HDR, and
    their maximum (the sun disc, the emissive panels, ~40) would make any bound
    lenient; None takes the reference's maximum.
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


class _TileCamera(Camera):
    """``camera``'s frustum cut into ``tiles`` x ``tiles`` and narrowed to tile
    ``(i, j)`` (column, row from the top): an off-centre projection whose NDC
    square is that tile's part of the full one."""

    def __init__(self, camera: Camera, aspect: float, tiles: int, i: int, j: int):
        super().__init__(yfov=camera.yfov, znear=camera.znear, zfar=camera.zfar)
        self._full = camera.projection(aspect)
        self._tiles, self._i, self._j = tiles, i, j

    def projection(self, aspect: float) -> np.ndarray:
        full, t = self._full, self._tiles
        m = full.copy()
        # x' = t x + (t - 1 - 2 i) and y' = t y - (t - 1 - 2 j) in NDC, written on
        # the clip rows (clip w is row 3).
        m[0] = t * full[0] + (t - 1 - 2 * self._i) * full[3]
        m[1] = t * full[1] - (t - 1 - 2 * self._j) * full[3]
        return m


def supersampled_hdr(
    path: str,
    scene: Scene,
    camera: CameraSpec,
    size: tuple[int, int],
    *,
    samples: int = 16,
    tiles: int = 4,
    **view,
) -> np.ndarray:
    """The linear HDR image of ``camera`` at ``size``, each pixel the box mean of
    ``samples`` x ``samples`` sub-pixels: the frame rendered ``samples`` times
    larger, as ``tiles`` x ``tiles`` off-centre renders of ``size * samples /
    tiles`` each, then averaged per pixel. For scenes without sun shadows (whose
    fit follows the frustum) and screen-space effects."""
    w, h = size
    assert (w * samples) % tiles == 0 and (h * samples) % tiles == 0
    assert w % tiles == 0 and h % tiles == 0
    tw, th = w * samples // tiles, h * samples // tiles
    r = Renderer(tw, th, View(path=path, aovs=("hdr",), **view))
    out = np.empty((h, w, 3), np.float64)
    bw, bh = w // tiles, h // tiles
    for j in range(tiles):
        for i in range(tiles):
            cam = _TileCamera(camera.camera, w / h, tiles, i, j)
            hdr = r.render(scene, CameraSpec(camera.view, cam, camera.name)).hdr
            block = hdr[..., :3].astype(np.float64).reshape(bh, samples, bw, samples, 3)
            out[j * bh : (j + 1) * bh, i * bw : (i + 1) * bw] = block.mean(axis=(1, 3))
    return out
