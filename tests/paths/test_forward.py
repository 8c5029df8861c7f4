"""The forward path: exact values on tiny targets, goldens, reuse and pooling."""

from __future__ import annotations

import numpy as np
import pytest

from ember.renderer import CameraSpec, Renderer
from ember.paths.common import look_at
from ember.scene.model import Camera, Light, Material, Mesh, Node, Primitive, Scene
from ember.view import View

from .helpers import QUAD, dark_scene, facing_camera


def test_emissive_reaches_hdr_exactly(gpu):
    mat = Material(
        name="glow",
        base_color_factor=(0, 0, 0, 1),
        metallic_factor=0,
        emissive_factor=(0.5, 0.25, 1.0),
        emissive_strength=2.0,
    )
    r = Renderer(16, 16, View(shadows=None, default_lights=False))
    f = r.render(dark_scene(mat), facing_camera())
    np.testing.assert_allclose(f.hdr[8, 8, :3], [1.0, 0.5, 2.0], rtol=1e-3)
    # Nothing but the quad: the centre of the depth AOV is the camera distance.
    assert f.depth[8, 8] == pytest.approx(1.0, rel=1e-4)
    np.testing.assert_allclose(f.normal[8, 8], [0, 0, 1], atol=1e-3)


def test_point_light_inverse_square(gpu):
    # A white rough dielectric lit head-on by a point light at distance d.
    d, intensity = 0.5, 2.0
    mat = Material(
        name="white",
        base_color_factor=(1, 1, 1, 1),
        metallic_factor=0.0,
        roughness_factor=1.0,
    )
    light = Node(
        name="lamp",
        translation=(0, 0, d),
        light=Light(kind="point", intensity=intensity),
    )
    r = Renderer(16, 16, View(shadows=None, default_lights=False))
    f = r.render(dark_scene(mat, [light]), facing_camera(1.0, yfov=0.05))
    # At the centre n = v = l = h: D = 1/pi (a = 1), V = 1/4, F = 0.04.
    expected = (1.0 / np.pi + 0.04 / (4 * np.pi)) * intensity / d**2
    np.testing.assert_allclose(f.hdr[8, 8, :3], expected, rtol=2e-3)


def test_range_window_cuts_light_to_zero(gpu):
    mat = Material(name="white", metallic_factor=0.0, roughness_factor=1.0)
    light = Node(
        name="lamp",
        translation=(0, 0, 0.5),
        light=Light(kind="point", intensity=2.0, range=0.45),
    )
    r = Renderer(16, 16, View(shadows=None, default_lights=False))
    f = r.render(dark_scene(mat, [light]), facing_camera(1.0, yfov=0.05))
    assert np.all(f.hdr[8, 8, :3] == 0.0)


@pytest.mark.parametrize(("alpha", "kept"), [(0.2, False), (0.8, True)])
def test_alpha_mask_cuts_out(gpu, alpha, kept):
    mat = Material(
        name="cut",
        base_color_factor=(1, 1, 1, alpha),
        alpha_mode="MASK",
        emissive_factor=(1, 1, 1),
    )
    r = Renderer(8, 8, View(shadows=None, default_lights=False))
    f = r.render(dark_scene(mat), facing_camera())
    # Below the cut-off every fragment is discarded; above it all are kept.
    assert np.isfinite(f.depth).all() == kept
    assert np.isinf(f.depth).all() != kept


def test_spot_cone(gpu):
    # A spot 0.5 m above the quad, pointing at it, with a 0.1-0.2 rad cone.
    d, intensity = 0.5, 2.0
    mat = Material(name="white", metallic_factor=0.0, roughness_factor=1.0)
    spot = Node(
        name="spot",
        translation=(0, 0, d),
        light=Light(
            kind="spot", intensity=intensity, inner_cone_angle=0.1, outer_cone_angle=0.2
        ),
    )
    r = Renderer(32, 32, View(shadows=None, default_lights=False))
    f = r.render(dark_scene(mat, [spot]), facing_camera(1.0, yfov=0.5))
    lum = f.hdr[..., :3].mean(axis=2)
    # Pixel centres map to offsets on the quad; the angle from the spot's axis
    # decides inside (full), the falloff ring, or outside (exactly dark).
    half = np.tan(0.25) * 1.0
    xs = ((np.arange(32) + 0.5) / 16 - 1) * half
    off = np.hypot(xs[None, :], xs[:, None])
    angle = np.arctan2(off, d)
    inside, outside = angle < 0.09, angle > 0.21
    point = (1 / np.pi + 0.04 / (4 * np.pi)) * intensity / d**2
    assert lum[inside].min() > 0.9 * point
    assert np.all(lum[outside] == 0.0)
    ring = (angle > 0.12) & (angle < 0.18)
    assert np.all((lum[ring] > 0) & (lum[ring] < lum[inside].min()))


def test_blended_objects_out_of_view(gpu):
    import ember

    scene = ember.demo_scene()
    cam = CameraSpec(look_at((0, 3, 14), (0, 3, 40)), Camera(yfov=0.6), "away")
    f = Renderer(64, 36).render(scene, cam)  # the glass pane is behind the camera
    assert f.stats["visible_objects"] < f.stats["objects"]


def test_target_aspect_wins_over_camera_aspect(gpu):
    mat = Material(name="m", emissive_factor=(1, 1, 1))
    s = dark_scene(mat)
    wide = CameraSpec(look_at((0, 0, 3), (0, 0, 0)), Camera(yfov=0.8, aspect=4.0), "w")
    plain = CameraSpec(look_at((0, 0, 3), (0, 0, 0)), Camera(yfov=0.8), "p")
    r = Renderer(64, 32, View(shadows=None, default_lights=False))
    a, b = r.render(s, wide).depth, r.render(s, plain).depth
    np.testing.assert_array_equal(np.isfinite(a), np.isfinite(b))


def test_demo_scene_golden(assert_golden):
    import ember

    f = Renderer(320, 180).render(ember.demo_scene())
    assert_golden("demo_320x180", f.image)


def test_default_view_reuses_textures(gpu):
    import ember

    r = Renderer(160, 90)
    f = r.render(ember.demo_scene())
    g = f.graph
    assert g["textures_allocated"] < g["textures_requested"]
    assert g["bytes_allocated"] < g["bytes_requested"]


def test_unused_pass_is_culled(gpu):
    import ember
    from ember.graph import TextureDesc

    r = Renderer(64, 36)
    fg, _ = r.build(ember.demo_scene())
    ran = []

    def setup(b):
        return b.write(
            b.create_texture(
                "debug_view", TextureDesc(width=64, height=36, format="rgba8unorm")
            )
        )

    fg.add_pass("debug_overlay", setup, lambda ctx, out: ran.append(1))
    fg.compile()
    assert fg.stats.passes_culled == 1
    assert [p.name for p in fg.passes if p.culled] == ["debug_overlay"]


def test_frustum_culling_skips_objects_behind(gpu):
    mat = Material(name="m", emissive_factor=(1, 1, 1))
    s = dark_scene(mat)
    s.add(
        Node(
            name="behind",
            translation=(0, 0, 5),
            mesh=Mesh([Primitive(**QUAD, material=mat)]),
        )
    )
    r = Renderer(16, 16, View(shadows=None, default_lights=False))
    f = r.render(s, facing_camera())
    assert f.stats["objects"] == 2
    assert f.stats["visible_objects"] == 1


def test_transparent_sorted_back_to_front(gpu):
    # Two blended quads: red far, green near. Back-to-front gives green on top.
    s = Scene(name="blend", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    for name, z, color in (("green", 0.2, (0, 1, 0)), ("red", -0.2, (1, 0, 0))):
        m = Material(
            name=name,
            base_color_factor=(0, 0, 0, 0.5),
            alpha_mode="BLEND",
            emissive_factor=color,
        )
        s.add(
            Node(
                name=name,
                translation=(0, 0, z),
                mesh=Mesh([Primitive(**QUAD, material=m)]),
            )
        )
    r = Renderer(16, 16, View(shadows=None, default_lights=False))
    f = r.render(s, facing_camera(2.0))
    # over(green, over(red, black)): green 0.5, red 0.25 (premultiplied)
    np.testing.assert_allclose(f.hdr[8, 8, :3], [0.25, 0.5, 0.0], atol=2e-3)


def test_size_limits(gpu):
    from ember.errors import InputError

    with pytest.raises(InputError, match="0x0"):
        Renderer(0, 0)
    with pytest.raises(InputError, match="exceeds"):
        Renderer(gpu.max_texture_2d + 1, 16)


@pytest.mark.parametrize("path", ["forward", "deferred", "visibility", "clustered"])
def test_mirrored_node_is_drawn_like_its_mirror_image(gpu, path):
    # A quad mirrored in x by a negative scale must still be drawn (its winding
    # flips) and look like the plain quad flipped left to right.
    mat = Material(
        name="m",
        base_color_factor=(0.8, 0.2, 0.2, 1),
        metallic_factor=0.0,
        roughness_factor=0.5,
    )
    lamp = Node(
        name="lamp",
        translation=(0.4, 0.2, 0.6),
        light=Light(kind="point", intensity=1.0),
    )

    def scene(sx):
        s = Scene(name="m", sky_color=(0.1, 0.1, 0.1), ground_color=(0, 0, 0))
        s.add(
            Node(
                name="q", scale=(sx, 1, 1), mesh=Mesh([Primitive(**QUAD, material=mat)])
            )
        )
        s.add(Node(name="lamp", translation=(0.4 * sx, 0.2, 0.6), light=lamp.light))
        return s

    r = Renderer(32, 32, View(path=path, shadows=None, default_lights=False))
    plain = r.render(scene(1.0), facing_camera(3.0)).hdr[..., :3]
    mirrored = r.render(scene(-1.0), facing_camera(3.0)).hdr[..., :3]
    assert np.isfinite(r.render(scene(-1.0), facing_camera(3.0)).depth).mean() > 0.2
    np.testing.assert_allclose(mirrored, plain[:, ::-1], atol=2e-3)
