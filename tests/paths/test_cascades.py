"""Cascaded sun shadows: splits, stable fitting, every path, the debug view.

The scenes are those of ``test_shadows`` (a 1 m square 2 m above a grey plane)
and, for the stability check, a camera looking straight down at a large plane
with the occluder out of view, so that the only thing in the image that a
sub-texel camera move could change is where the shadow's edges fall.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from ember.errors import InputError
from ember.paths.common import cascade_splits, look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.model import Camera, Light, Material, Scene, Node
from ember.scene.shapes import look_at_rotation
from ember.view import PATHS, Shadows, View

from .test_shadows import (
    EDGE_X,
    EYE,
    HEIGHT,
    TARGET,
    YFOV,
    _quad,
    _scene,
    _world_positions,
)

SIZE = (160, 90)


def test_splits_follow_the_practical_scheme():
    near, far = 0.1, 100.0
    for lam in (0.0, 0.5, 0.75, 1.0):
        got = cascade_splits(near, far, 4, lam)
        # Zhang et al. 2006: C_i = lam * n (f/n)^(i/N) + (1 - lam) (n + (f-n) i/N).
        want = [
            lam * near * (far / near) ** (i / 4)
            + (1 - lam) * (near + (far - near) * i / 4)
            for i in range(1, 5)
        ]
        np.testing.assert_allclose(got, want, rtol=1e-12)
    # The two ends of the scheme: uniform and logarithmic.
    np.testing.assert_allclose(
        cascade_splits(1.0, 16.0, 4, 0.0), [4.75, 8.5, 12.25, 16]
    )
    np.testing.assert_allclose(cascade_splits(1.0, 16.0, 4, 1.0), [2, 4, 8, 16])
    assert cascade_splits(0.1, 60.0, 1, 0.75) == [60.0]


@pytest.mark.parametrize("bad", [0, 5, -1, 2.5, "3", None])
def test_bad_cascade_count_names_the_setting(bad):
    with pytest.raises(InputError, match=r"Shadows\.cascades"):
        Shadows(cascades=bad)


@pytest.mark.parametrize(
    "field, bad", [("split_lambda", 1.5), ("blend", 0.7), ("debug_cascades", 1)]
)
def test_bad_cascade_settings_name_the_setting(field, bad):
    with pytest.raises(InputError, match=rf"Shadows\.{field}"):
        Shadows(**{field: bad})


def _shadow_factor(path: str, shadows: Shadows, scene_fn, cam: CameraSpec):
    """Sun visibility ``t = (hdr - unlit) / (lit - unlit)`` of each pixel, as in
    ``test_shadows``, and the shadowed frame."""
    view = View(path=path, aovs=("hdr", "depth"), default_lights=False, shadows=shadows)
    got = Renderer(*SIZE, view).render(scene_fn(True), cam)
    lit = Renderer(*SIZE, replace(view, shadows=None)).render(scene_fn(True), cam)
    unlit = Renderer(*SIZE, view).render(scene_fn(False), cam)

    def lum(f):
        return f.hdr[..., :3].astype(np.float64).mean(axis=-1)

    den = lum(lit) - lum(unlit)
    ok = den > 0.1
    return np.where(ok, (lum(got) - lum(unlit)) / np.where(ok, den, 1.0), np.nan), got


@pytest.mark.parametrize("path", PATHS)
def test_every_cascade_count_shadows_every_path(gpu, path):
    cam = CameraSpec(look_at(EYE, TARGET), Camera(yfov=YFOV, znear=0.05), "above")
    for n in (1, 2, 3, 4):
        t, f = _shadow_factor(path, Shadows(resolution=256, cascades=n), _scene, cam)
        x, y, z = np.moveaxis(_world_positions(f.depth), -1, 0)
        plane = np.isfinite(f.depth) & (np.abs(y) < 0.01) & (x < -0.5) & np.isfinite(t)
        d = x - EDGE_X
        # 0.3 m clears the penumbra of the coarsest cascade here (the scene's
        # 11.5 m sphere over 256 texels: 2 texels of PCF reach are 13 cm on the
        # plane, plus about a texel of bias).
        umbra = plane & (np.abs(z) < 0.2) & (d > 0.3) & (d < 0.7)
        light = plane & ((d < -0.3) | (np.abs(z) > 0.8))
        assert umbra.sum() > 30 and light.sum() > 1000, (n, umbra.sum(), light.sum())
        # Measured: exactly 0 in the umbra and 1 in the light, every count.
        assert np.nanmax(t[umbra]) < 0.005, f"{path}, {n} cascades: light in the umbra"
        assert np.nanmin(t[light]) > 0.995, f"{path}, {n} cascades: stray shadow"


# --- stability: a camera looking straight down, moved by one screen pixel ---

DOWN_HEIGHT = 6.0  # m, camera above the plane
DOWN_YFOV = 0.6
OCC_HEIGHT = 3.0  # the occluder's shadow falls 3 m toward -x, under the camera
PIXEL = 2 * DOWN_HEIGHT * math.tan(DOWN_YFOV / 2) / SIZE[1]  # m on the plane


def _down_scene(sun: bool) -> Scene:
    grey = Material(
        name="grey",
        base_color_factor=(0.8, 0.8, 0.8, 1),
        metallic_factor=0,
        roughness_factor=1.0,
        double_sided=True,
    )
    s = Scene(name="down", sky_color=(0.2, 0.2, 0.2), ground_color=(0.2, 0.2, 0.2))
    # Far larger than any cascade, so each map follows the camera (a map
    # fitted to the scene's bounds would not move at all).
    s.add(_quad(200.0, 0.0, grey, "plane"))
    occ = _quad(0.6, OCC_HEIGHT, grey, "occluder")
    occ.translation = (OCC_HEIGHT, 0.0, 0.0)  # out of view, at x = 2.4..3.6
    s.add(occ)
    if sun:
        q = look_at_rotation((0, 0, 0), (-1.0, -1.0, 0.2))
        s.add(
            Node(
                name="sun",
                rotation=q,
                light=Light(kind="directional", intensity=3.0, cast_shadows=True),
            )
        )
    return s


def _down_camera(dx: float) -> CameraSpec:
    eye = (dx, DOWN_HEIGHT, 0.0)
    m = look_at(eye, (dx, 0.0, 0.0))
    return CameraSpec(m, Camera(yfov=DOWN_YFOV, znear=0.05), "down")


@pytest.mark.parametrize("cascades", [1, 3])
def test_sub_texel_camera_moves_do_not_move_shadow_edges(gpu, cascades):
    sh = Shadows(resolution=256, distance=20.0, cascades=cascades)
    # The camera's screen x axis (world +-x here, look_at picking up = +z): a
    # move of one pixel along it shifts the plane's image by one whole pixel.
    right = look_at((0, DOWN_HEIGHT, 0), (0, 0, 0))[0, :3]
    assert abs(abs(right[0]) - 1) < 1e-9
    step = PIXEL * float(right[0])
    # The move is a fraction of a texel of the cascade that covers the plane:
    # a slice's bounding sphere reaches its far corners from its mid depth.
    splits = [0.05, *cascade_splits(0.05, sh.distance, cascades, sh.split_lambda)]
    c = int(np.searchsorted(splits, DOWN_HEIGHT)) - 1
    lo, hi = splits[c], splits[c + 1]
    ty = math.tan(DOWN_YFOV / 2)
    tx = ty * SIZE[0] / SIZE[1]
    radius = max(
        math.sqrt((tx * z) ** 2 + (ty * z) ** 2 + (z - (lo + hi) / 2) ** 2)
        for z in (lo, hi)
    )
    texel = 2 * radius / sh.resolution
    assert 0.1 < PIXEL / texel < 0.9, (PIXEL, texel)
    t0, _ = _shadow_factor("forward", sh, _down_scene, _down_camera(0.0))
    t1, _ = _shadow_factor("forward", sh, _down_scene, _down_camera(step))
    a, b = t0[:, 1:], t1[:, :-1]  # the same plane points before and after
    both = np.isfinite(a) & np.isfinite(b)
    edge = both & (np.minimum(a, b) < 0.98) & (np.maximum(a, b) > 0.02)
    assert edge.sum() > 40, edge.sum()  # the shadow's edges are in view
    assert (a[both] < 0.02).sum() > 100  # and its umbra
    diff = np.abs(a - b)[both]
    print(
        f"\n{cascades} cascades: move {PIXEL / texel:.2f} texel, "
        f"edge px {edge.sum()}, max |dt| {diff.max():.4f}"
    )
    # Measured on lavapipe: 0.0009, float rounding (the maps move by whole
    # texels, so every lookup reads the same texels at the same offsets);
    # without the snapping the penumbra moves by a third of a texel and t
    # changes by 0.16-0.17.
    assert diff.max() < 0.01


def test_debug_view_tints_each_cascade(gpu):
    cam = CameraSpec(look_at(EYE, TARGET), Camera(yfov=YFOV, znear=0.05), "above")
    # Uniform splits to 8.4 m put the plane (seen at 3.8-7.3 m) in three.
    sh = Shadows(
        resolution=256, cascades=4, debug_cascades=True, distance=8.4, split_lambda=0
    )
    view = View(path="forward", aovs=("hdr", "depth"), default_lights=False, shadows=sh)
    f = Renderer(*SIZE, view).render(_scene(True), cam)
    plain = Renderer(*SIZE, replace(view, shadows=replace(sh, debug_cascades=False)))
    g = plain.render(_scene(True), cam)
    splits = cascade_splits(0.05, sh.distance, 4, sh.split_lambda)
    depth = f.depth
    seen = np.isfinite(depth)
    which = np.searchsorted(splits, depth)  # the cascade of each pixel's depth
    ratio = f.hdr[..., :3].astype(np.float64) / np.maximum(g.hdr[..., :3], 1e-6)
    tints = np.array([[1, 0.25, 0.25], [0.25, 1, 0.25], [0.25, 0.25, 1], [1, 1, 0.25]])
    found = set()
    for c in range(4):
        # Away from the splits, where a pixel's depth could round either way.
        near = np.abs(depth[..., None] - np.array(splits)[None, None]).min(-1) < 0.05
        px = seen & (which == c) & ~near & (g.hdr[..., :3].min(-1) > 0.01)
        if px.sum() < 20:
            continue
        found.add(c)
        # Measured: the ratio is the tint to float16 precision.
        np.testing.assert_allclose(np.median(ratio[px], axis=0), tints[c], atol=0.01)
    assert len(found) >= 3, found  # the view spans at least three cascades


@pytest.mark.parametrize("bad", [0, 2, 11, 1.5])
def test_bad_pcf_kernel_names_the_setting(bad):
    with pytest.raises(InputError, match=r"Shadows\.pcf_kernel"):
        Shadows(pcf_kernel=bad)


def _penumbra_width(path: str, shadows: Shadows) -> float:
    """Distance across the shadow's far edge over which t goes 0.9 to 0.1."""
    cam = CameraSpec(look_at(EYE, TARGET), Camera(yfov=YFOV, znear=0.05), "above")
    t, f = _shadow_factor(path, shadows, _scene, cam)
    x, y, z = np.moveaxis(_world_positions(f.depth), -1, 0)
    d = x - EDGE_X
    edge = np.isfinite(t) & (np.abs(y) < 0.01) & (np.abs(z) < 0.3) & (np.abs(d) < 0.6)
    order = np.argsort(d[edge])
    dd, tt = d[edge][order], t[edge][order]
    return float(
        np.interp(0.1, tt[::-1], dd[::-1]) - np.interp(0.9, tt[::-1], dd[::-1])
    )


def test_pcf_kernel_widens_the_penumbra(gpu):
    widths = [
        _penumbra_width("forward", Shadows(resolution=256, pcf_kernel=k))
        for k in (1, 3, 7)
    ]
    print(f"\npenumbra 0.9-0.1 for kernels 1, 3, 7: {widths}")
    # A texel is 4.5 cm, 6.3 cm on the plane at 45 degrees. Each tap more on
    # each side widens the filter's support by 2 texels (0.127 m): 1 -> 3
    # adds that, 3 -> 7 twice that; the 0.9-0.1 part of the ramp grows by a
    # bit less. Measured: 0.051, 0.152, 0.356 m.
    assert 0.07 < widths[1] - widths[0] < 0.13
    assert 0.15 < widths[2] - widths[1] < 0.26


def _height_scene(height: float):
    def make(sun: bool) -> Scene:
        s = _scene(sun)
        (occluder,) = [n for n in s.nodes if n.name == "occluder"]
        occluder.translation = (0.0, height - HEIGHT, 0.0)
        return s

    return make


@pytest.mark.parametrize("bad", [0.0, 20.0])
def test_bad_sun_angle_names_the_setting(bad):
    with pytest.raises(InputError, match=r"Shadows\.sun_angle"):
        Shadows(sun_angle=bad)


def test_pcss_penumbra_grows_with_the_blocker_distance(gpu):
    """Contact hardening: the occluder at 0.5 m and 2 m above the plane, a
    10-degree sun. The penumbra on the plane is about d * 2 tan(5 deg) /
    cos(45 deg) for a blocker d = h * sqrt(2) away along the light: 0.18 m
    at 0.5 m, 0.7 m at 2 m (11 texels of 4.5 cm across the light)."""
    widths = {}
    for h in (0.5, 2.0):
        cam = CameraSpec(look_at(EYE, TARGET), Camera(yfov=YFOV, znear=0.05), "above")
        sh = Shadows(
            resolution=256, pcf_kernel=5, pcf_radius=0.5, pcss=True, sun_angle=10.0
        )
        t, f = _shadow_factor("forward", sh, _height_scene(h), cam)
        x, y, z = np.moveaxis(_world_positions(f.depth), -1, 0)
        d = x - (-0.5 - h)
        edge = np.isfinite(t) & (np.abs(y) < 0.01) & (np.abs(z) < 0.2)
        edge &= np.abs(d) < 0.6
        order = np.argsort(d[edge])
        dd, tt = d[edge][order], t[edge][order]
        lo, hi = np.interp(0.9, tt[::-1], dd[::-1]), np.interp(0.1, tt[::-1], dd[::-1])
        widths[h] = float(hi - lo)
    print(f"\nPCSS penumbra 0.9-0.1 by occluder height: {widths}")
    for h, got in widths.items():
        # The filter's ramp is close to linear, so its 0.9-0.1 part is 80%
        # of the full width. Measured: 0.140 and 0.554 m, within 2%; 20%
        # leaves room for the 5 x 5 blocker search's sampling.
        want = 0.8 * 4 * h * math.tan(math.radians(5.0))
        assert abs(got - want) < 0.2 * want, (h, got, want)


def test_toml_cascades_are_checked(tmp_path):
    from ember.config import load_view

    cfg = tmp_path / "view.toml"
    cfg.write_text("[shadows]\ncascades = 3\npcss = true\n")
    assert load_view(cfg).shadows == Shadows(cascades=3, pcss=True)
    cfg.write_text("[shadows]\ncascades = 7\n")
    with pytest.raises(InputError, match=r"view\.toml.*Shadows\.cascades"):
        load_view(cfg)


def test_cascades_blend_only_within_the_band(gpu):
    """Two cascades split at 5.275 m (uniform splits to 10.5 m) with the
    shadow's far edge seen at about 4.7 m. With ``blend = 0.5`` the first
    cascade fades into the second from 2.66 m on, so the edge's penumbra
    (where the two maps' texel grids differ) changes against ``blend = 0``;
    beyond the split, where only the second cascade shades, nothing does."""
    cam = CameraSpec(look_at(EYE, TARGET), Camera(yfov=YFOV, znear=0.05), "above")
    base = Shadows(resolution=256, cascades=2, split_lambda=0.0, distance=10.5)
    t0, f = _shadow_factor("forward", replace(base, blend=0.0), _scene, cam)
    t1, _ = _shadow_factor("forward", replace(base, blend=0.5), _scene, cam)
    split = cascade_splits(0.05, 10.5, 2, 0.0)[0]
    diff = np.abs(t1 - t0)
    both = np.isfinite(diff)
    band = both & (f.depth > split - 0.5 * (split - 0.05)) & (f.depth < split - 0.05)
    beyond = both & (f.depth > split + 0.05)
    print(
        f"\nblend: max |dt| in the band {diff[band].max():.4f}, "
        f"beyond the split {diff[beyond].max():.4f}"
    )
    assert beyond.sum() > 1000 and band.sum() > 1000
    # Measured: 0 beyond the split, 0.118 in the band (0 without blending).
    assert diff[beyond].max() < 1e-3
    assert diff[band].max() > 0.05
