"""Spot and point light shadows from the local-light atlas, in every path.

The scene of test_shadows.py (a 1 m square 2 m above a grey plane) lit from
4 m straight above the square's centre by one local light: the shadow on the
plane is the square scaled by 4 / (4 - 2) = 2, |x|, |z| < 1. Visibility is
the ratio of the frame with ``cast_shadows`` on to the same frame with it off.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest

from ember.errors import InputError
from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Light, Node
from ember.scene.shapes import look_at_rotation
from ember.view import PATHS, Shadows, View

from .test_shadows import EYE, TARGET, YFOV, _scene, _world_positions

SIZE = (160, 90)
CAM = CameraSpec(look_at(EYE, TARGET), Camera(yfov=YFOV, znear=0.05), "above")


def _lit_scene(kind: str, cast: bool = True, count: int = 1):
    s = _scene(False)
    for i in range(count):
        x = 0.25 * i
        pos = (x, 4.0, 0.0)
        light = Light(
            kind=kind,
            intensity=40.0,
            range=12.0,
            outer_cone_angle=0.9,
            cast_shadows=cast,
            name=f"lamp{i}",
        )
        rot = look_at_rotation(pos, (x, 0.0, 0.0))
        s.add(Node(name=f"lamp{i}", translation=pos, rotation=rot, light=light))
    return s


def _plan(r, scene):
    """The shadow plan a renderer's next frame of ``scene`` would draw."""
    _, info = r.build(scene, CAM)
    return info["context"].resources.local_shadows.plan


def _view(path="forward", **shadows):
    shadows.setdefault("atlas_size", 1024)
    return View(
        path=path,
        aovs=("hdr", "depth"),
        default_lights=False,
        shadows=Shadows(**shadows),
    )


def _visibility(path: str, kind: str):
    view = _view(path)
    on = Renderer(*SIZE, view).render(_lit_scene(kind, True), CAM)
    off = Renderer(*SIZE, view).render(_lit_scene(kind, False), CAM)
    x, y, z = np.moveaxis(_world_positions(on.depth), -1, 0)
    plane = np.isfinite(on.depth) & (np.abs(y) < 0.01)
    lum_on = on.hdr[..., :3].astype(np.float64).mean(-1)
    lum_off = off.hdr[..., :3].astype(np.float64).mean(-1)
    return on, lum_on / np.where(plane, lum_off, 1.0), plane, x, z


@pytest.mark.parametrize("kind", ["spot", "point"])
def test_shadow_is_visible_and_paths_agree(gpu, kind):
    ref = None
    for path in PATHS:
        frame, ratio, plane, x, z = _visibility(path, kind)
        assert frame.stats["local_shadows"] == 1
        assert frame.stats["local_shadows_dropped"] == 0
        # Well inside the shadow (|x|, |z| < 1 on the plane) only the ambient
        # light is left: measured at most 0.248 (spot) and 0.220 (point) of
        # the unshadowed value, the grey sky's share; 0.3 allows another
        # device's rounding.
        umbra = plane & (np.abs(x) < 0.7) & (np.abs(z) < 0.7)
        assert umbra.sum() > 100
        assert ratio[umbra].max() < 0.3, f"{path} {kind}: light in the umbra"
        # Well outside it the light is untouched (measured exactly 1).
        light = plane & ((np.abs(x) > 1.3) | (np.abs(z) > 1.3))
        assert light.sum() > 1000
        assert ratio[light].min() > 0.995, f"{path} {kind}: shadow outside it"
        if ref is None:
            ref = ratio
        else:
            # Every path reads the same atlas through the same function: the
            # ratios agree to half-float rounding (measured <= 1.02e-3, the
            # G-buffer paths; forward+ and clustered equal forward).
            both = plane & np.isfinite(ref)
            assert np.abs(ratio[both] - ref[both]).max() < 0.01, path


def test_budget_keeps_the_nearest_and_counts_the_rest(gpu, caplog):
    scene = _lit_scene("spot", True, count=20)
    r = Renderer(*SIZE, _view(local_budget=16))
    with caplog.at_level(logging.WARNING, logger="ember"):
        first = r.render(scene, CAM)
        second = r.render(scene, CAM)
    for frame in (first, second):
        assert frame.stats["local_shadows"] == 16
        assert frame.stats["local_shadows_dropped"] == 4
    warned = [m for m in caplog.messages if "local_budget=16" in m]
    assert len(warned) == 1, "logged once, not every frame"
    # The camera looks from -x: the four lights farthest along +x go.
    assert all(f"'lamp{i}'" in warned[0] for i in range(16, 20))
    plan = _plan(r, scene)
    names = {r.scene_gpu(scene).lights[i][0].name for i in plan.dropped}
    assert names == {f"lamp{i}" for i in range(16, 20)}
    # 16 spot tiles: a 4 x 4 grid of 256-texel tiles in the 1024 atlas.
    assert plan.tile == 256 and len(plan.tiles) == 16


def test_point_lights_take_six_tiles(gpu):
    r = Renderer(*SIZE, _view(local_budget=3))
    plan = _plan(r, _lit_scene("point", True, count=3))
    # 18 tiles: a 5 x 5 grid of 204-texel tiles.
    assert len(plan.tiles) == 18 and plan.tile == 1024 // 5
    assert list(plan.first[plan.lights]) == [0.0, 6.0, 12.0]
    # The camera looks down from 4 m, so each light's +Y face (the third)
    # lies above its frustum's top plane and is not drawn; the others are.
    assert plan.seen == [True, True, False, True, True, True] * 3


def test_few_lights_use_part_of_the_atlas(gpu):
    # One spot light: one tile of at most 2048 texels, and an atlas of just
    # that, whatever atlas_size allows.
    plan = _plan(Renderer(*SIZE, _view(atlas_size=4096)), _lit_scene("spot"))
    assert (plan.tile, plan.size, len(plan.tiles)) == (2048, 2048, 1)
    plan = _plan(Renderer(*SIZE, _view(atlas_size=1500)), _lit_scene("spot"))
    assert (plan.tile, plan.size) == (1500, 1500)


def test_lights_off_screen_and_not_casting_are_skipped(gpu):
    scene = _lit_scene("spot", False, count=2)
    # Behind the camera (at -5, 4, 0.5 looking toward +x), out of range of
    # anything it sees.
    behind = Light(kind="spot", range=1.0, cast_shadows=True, name="behind")
    scene.add(Node(name="behind", translation=(-12.0, 4.0, 0.5), light=behind))
    frame = Renderer(*SIZE, _view()).render(scene, CAM)
    assert frame.stats["local_shadows"] == 0
    assert frame.stats["local_shadows_dropped"] == 0
    names = [p["name"] for p in frame.passes]
    assert "local_shadow_atlas" not in names


def test_local_shadows_can_be_turned_off(gpu):
    frame = Renderer(*SIZE, _view(local_shadows=False)).render(_lit_scene("spot"), CAM)
    assert frame.stats["local_shadows"] == 0
    assert "local_shadow_atlas" not in [p["name"] for p in frame.passes]


def test_demo_point_lights_cast_none(gpu):
    import ember

    # The demo's point lights have cast_shadows=False: its images keep them
    # unshadowed.
    frame = Renderer(64, 36).render(ember.demo_scene())
    assert frame.stats["local_shadows"] == 0
    assert frame.stats["local_shadows_dropped"] == 0


def test_budget_of_zero_is_refused():
    with pytest.raises(InputError, match=r"Shadows\.local_budget.*local_shadows=False"):
        Shadows(local_budget=0)
    with pytest.raises(InputError, match=r"Shadows\.local_budget"):
        Shadows(local_budget=257)
    with pytest.raises(InputError, match=r"Shadows\.local_shadows"):
        Shadows(local_shadows="yes")
    with pytest.raises(InputError, match=r"Shadows\.atlas_size"):
        Shadows(atlas_size=100)


def test_atlas_beyond_the_device_is_refused(gpu):
    limit = gpu.max_texture_2d
    view = _view(atlas_size=limit * 2)
    with pytest.raises(InputError, match=rf"Shadows\.atlas_size {limit * 2}.*{limit}"):
        Renderer(*SIZE, view)
    # Also when a renderer's view is replaced later.
    r = Renderer(*SIZE, _view())
    r.view = view
    with pytest.raises(InputError, match=r"Shadows\.atlas_size"):
        r.render(_lit_scene("spot"), CAM)
    # Without local shadows the atlas is never made, so its size is moot.
    Renderer(*SIZE, replace(view, shadows=replace(view.shadows, local_shadows=False)))
