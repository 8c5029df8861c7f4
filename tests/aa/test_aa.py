"""Anti-aliasing: the settings and their errors, the jitter (a sub-pixel
offset moves the image by exactly that much), FXAA on edges it can see,
supersampling's resolve and outputs, TAA's history (a still view settles, a
moved object leaves no ghost, a camera cut forgets), and every method's
display image against the 16x16 supersampled reference of the demo."""

from __future__ import annotations

import math


import numpy as np
import pytest

import ember
from ember.aa import METHODS, Fxaa, Ssaa, Taa, aa_from_name
from ember.aa.fxaa import add_fxaa
from ember.aa.taa import halton, jitter_offset
from ember.effects.image import run_on_image
from ember.errors import InputError
from ember.renderer import Renderer
from ember.view import View

# -- settings ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: Ssaa(factor=0), "Ssaa.factor"),
        (lambda: Ssaa(factor=5), "Ssaa.factor"),
        (lambda: Ssaa(filter="gauss"), "Ssaa.filter"),
        (lambda: Fxaa(quality="ultra"), "Fxaa.quality"),
        (lambda: Fxaa(subpixel=float("nan")), "Fxaa.subpixel"),
        (lambda: Taa(blend=0.0), "Taa.blend"),
        (lambda: Taa(phases=0), "Taa.phases"),
        (lambda: Taa(mip_bias=1.0), "Taa.mip_bias"),
        (lambda: Taa(luma_weight=1), "Taa.luma_weight"),
        (lambda: View(aa="taa"), "View.aa"),
        (lambda: aa_from_name("msaa16"), "msaa16"),
    ],
)
def test_bad_settings_are_named(make, needle):
    with pytest.raises(InputError, match=needle.replace(".", r"\.")):
        make()


def test_every_method_name_makes_its_settings():
    assert aa_from_name("none") is None
    assert aa_from_name("ssaa3") == Ssaa(factor=3)
    assert {type(aa_from_name(m)).__name__ for m in METHODS if m != "none"} == {
        "Fxaa",
        "Msaa",
        "Smaa",
        "Ssaa",
        "Taa",
    }
    assert aa_from_name("msaa8").samples == 8
    assert Taa().still_frames == 32 and Taa(blend=1.0).still_frames == 1
    assert Taa(phases=8, blend=0.1).still_frames == 16


def test_the_halton_sequence():
    assert [halton(i, 2) for i in range(1, 5)] == [0.5, 0.25, 0.75, 0.125]
    assert [round(halton(i, 3), 6) for i in range(1, 4)] == [
        0.333333,
        0.666667,
        0.111111,
    ]
    offsets = np.array([jitter_offset(i, 8) for i in range(8)])
    assert np.all(np.abs(offsets) < 0.5)
    # a full sequence is spread over the pixel: its mean is near the centre
    assert np.all(np.abs(offsets.mean(axis=0)) < 0.06)
    assert jitter_offset(8, 8) == jitter_offset(0, 8)


# -- jitter -----------------------------------------------------------------------


@pytest.mark.parametrize(("dx", "dy"), [(2.0, 0.0), (0.0, 2.0), (0.0, -2.0)])
def test_a_subpixel_offset_moves_the_image_by_that_many_pixels(gpu, dx, dy):
    scene = ember.demo_scene()
    view = View(aovs=("hdr",), shadows=None)
    base = Renderer(96, 54, view).render(scene).hdr[..., :3]
    r = Renderer(96, 54, view)
    r.subpixel_offset = (dx, dy)
    moved = r.render(scene).hdr[..., :3]
    sx, sy = int(dx), int(dy)
    # x right, y down: the content of pixel p is now at p + (dx, dy). Even
    # offsets keep the 2x2 quads the texture derivatives come from.
    h, w = base.shape[:2]
    a = moved[max(sy, 0) : h + min(sy, 0), sx:]
    b = base[max(-sy, 0) : h - max(sy, 0), : w - sx]
    err = np.abs(a - b).mean() / np.abs(b).mean()
    other = np.abs(moved - base).mean() / np.abs(base).mean()
    # measured below 1e-5 (and above 0.1 unshifted)
    assert err < 1e-4 < 0.05 < other


def test_taa_jitters_and_motion_vectors_drop_the_jitter(gpu):
    scene = ember.demo_scene()
    r = Renderer(96, 54, View(aa=Taa(), aovs=("motion",)))
    for _ in range(3):
        frame = r.render(scene)
        # a still camera: no motion though the projection moves every frame
        assert np.abs(frame.motion * (96, 54)).max() < 0.01


# -- FXAA -------------------------------------------------------------------------


def _edge(n: int, angle: float, size: int = 64) -> np.ndarray:
    """The coverage of a half-plane through the centre at ``angle``, sampled
    ``n`` x ``n`` a pixel (1: aliased)."""
    s = (np.arange(n) + 0.5) / n
    ys = (np.arange(size)[:, None] + s[None, :]).reshape(size, 1, n, 1)
    xs = (np.arange(size)[:, None] + s[None, :]).reshape(1, size, 1, n)
    return (ys > np.tan(angle) * (xs - size / 2) + size / 2).mean(axis=(2, 3))


@pytest.mark.parametrize("angle", [0.1, 0.3, 0.7, 1.2])
def test_fxaa_halves_the_error_of_an_aliased_edge(gpu, angle):
    ref, alias = _edge(16, angle), _edge(1, angle)
    img = np.full((64, 64, 4), 255, np.uint8)
    img[..., :3] = (alias * 255)[..., None]
    out = run_on_image(
        img, lambda f, h: add_fxaa(f, Fxaa(), h), input_format="rgba8unorm"
    )
    before = np.abs(alias - ref).mean()
    after = np.abs(out[..., 0] / 255.0 - ref).mean()
    # measured 0.52, 0.42, 0.59 and 0.48 of the aliased error
    assert after < 0.65 * before


def test_fxaa_leaves_flat_and_low_contrast_areas_alone(gpu):
    rng = np.random.default_rng(1)
    img = np.full((32, 48, 4), 255, np.uint8)
    img[..., :3] = 120 + rng.integers(0, 4, (32, 48, 1))  # below the threshold
    out = run_on_image(
        img, lambda f, h: add_fxaa(f, Fxaa(), h), input_format="rgba8unorm"
    )
    assert np.array_equal(out, img)


# -- SSAA -------------------------------------------------------------------------


def test_supersampling_renders_at_k_times_and_returns_the_output_size(gpu):
    scene = ember.demo_scene()
    r = Renderer(80, 45, View(aa=Ssaa(factor=3), aovs=("depth", "normal", "hdr")))
    assert r.render_size == (240, 135)
    frame = r.render(scene)
    assert frame.image.shape == (45, 80, 4)
    for a in (frame.depth, frame.normal, frame.hdr):
        assert a.shape[:2] == (45, 80)
    names = [p["name"] for p in frame.passes]
    assert names.index("ssaa_resolve") < names.index("display_transform")


def test_supersampling_beyond_the_device_is_refused(gpu):
    for w, h in ((8192, 8), (4096, 4096)):
        r = Renderer(w, h, View(aa=Ssaa(factor=4), aovs=()))
        with pytest.raises(InputError, match=r"View\.aa: Ssaa\(factor=4\)"):
            r.render(ember.demo_scene())


def test_supersampling_of_a_smooth_image_is_the_image(gpu):
    # no scene content: the sky and the ground, smooth apart from the horizon,
    # resolve to the 1x render there with every filter (each sums to one)
    from ember.scene.model import Scene

    scene = Scene(name="empty")
    a = Renderer(64, 36, View(aovs=("hdr",))).render(scene).hdr[..., :3]
    step = np.abs(np.diff(a, axis=0)).max(axis=(1, 2))
    horizon = int(np.argmax(step))
    smooth = np.ones(36, bool)
    smooth[max(horizon - 3, 0) : horizon + 5] = False
    for filt in ("box", "tent", "mitchell", "lanczos"):
        b = Renderer(64, 36, View(aa=Ssaa(factor=2, filter=filt), aovs=("hdr",)))
        got = b.render(scene).hdr[..., :3]
        # measured 0.0028 (box, Lanczos) to 0.0044 (tent): the sky's curvature
        # over the filter's width, against a largest value of 0.74
        assert np.abs(got - a)[smooth].max() < 0.006, filt


# -- TAA --------------------------------------------------------------------------


def test_taa_settles_on_a_still_view(gpu):
    scene = ember.demo_scene()
    r = Renderer(128, 72, View(aa=Taa(), aovs=()))
    frames = [r.render(scene).image[..., :3].astype(float) for _ in range(40)]
    plain = Renderer(128, 72, View(aovs=()))
    late = np.mean([np.abs(frames[i] - frames[i - 1]).mean() for i in range(32, 40)])
    jittered = []
    for i in range(8):
        plain.subpixel_offset = jitter_offset(i, 8)
        jittered.append(plain.render(scene).image[..., :3].astype(float))
    raw = np.mean([np.abs(jittered[i] - jittered[i - 1]).mean() for i in range(1, 8)])
    # measured: settled frames change by 0.062 of the raw jittered frames'
    # change (0.87 against 14.1 levels a pixel)
    assert late < 0.09 * raw


def _ghost_scene():
    """A checker floor and wall, and a bright box in front of them."""
    import math

    from ember.paths.common import look_at
    from ember.renderer import CameraSpec
    from ember.scene import shapes
    from ember.scene.demo import checker_texture
    from ember.scene.model import Camera, Material, Mesh, Node, Scene, TextureRef

    checker = Material(name="checker", base_color_texture=TextureRef(checker_texture()))
    s = Scene(name="ghost")
    s.add(
        Node(
            name="floor",
            mesh=Mesh([shapes.plane((20.0, 20.0), uv_scale=8.0, material=checker)]),
        )
    )
    q = math.sin(math.pi / 4)
    s.add(
        Node(
            name="wall",
            mesh=Mesh([shapes.plane((20.0, 20.0), uv_scale=8.0, material=checker)]),
            rotation=(q, 0.0, 0.0, q),
            translation=(0.0, 0.0, -4.0),
        )
    )
    red = Material(name="red", base_color_factor=(0.9, 0.1, 0.05, 1.0))
    box = Node(
        name="box",
        mesh=Mesh([shapes.box((1.0, 1.0, 1.0), material=red)]),
        translation=(0.0, 0.5, -1.0),
    )
    s.add(box)
    cam = CameraSpec(look_at((0.0, 1.2, 3.0), (0.0, 0.5, -1.0)), Camera(yfov=0.8), "c")
    return s, box, cam


def test_a_moved_object_leaves_no_ghost(gpu):
    """A still camera; a box jumps away: where it was, the next frame shows the
    background as this frame samples it (the history there is another
    surface's, told by its depth), not a fading copy of the box. The
    neighbourhood boxes are weak here (``still_gamma`` 8), so the depth alone
    has to find it."""
    scene, node, cam = _ghost_scene()
    start = tuple(node.translation)
    away = (start[0] + 50.0, start[1], start[2])
    ghosts = {}
    for reject in (0.05, 1.0):
        taa = Taa(still_gamma=8.0, clip_gamma=4.0, depth_reject=reject)
        view = View(aa=taa, aovs=("depth",))
        # the background alone, in the same frame's jitter: what a history
        # that restarts shows there
        node.translation = away
        bg = Renderer(128, 72, View(aa=Taa(blend=1.0), aovs=("depth",)))
        bg.subpixel_offset = jitter_offset(16, taa.phases)
        truth = bg.render(scene, cam)
        node.translation = start
        r = Renderer(128, 72, view)
        for _ in range(16):
            before = r.render(scene, cam)
        node.translation = away
        after = r.render(scene, cam)
        node.translation = start
        # where the box was in front of what is there now
        uncovered = before.depth < 0.97 * truth.depth
        diff = np.abs(after.image[..., :3].astype(float) - truth.image[..., :3])
        ghosts[reject] = float(diff.mean(-1)[uncovered].mean())
    assert uncovered.sum() > 500
    # measured: 2.4 levels (of 255) with the depth test, 21.3 without it
    assert ghosts[0.05] < 4.0 < 15.0 < ghosts[1.0]


def test_the_reactive_mask_keeps_a_moving_glass_pane_from_smearing(gpu):
    """A half-transparent pane slides over the still floor and wall: its
    pixels' motion vectors are the background's, so without the reactive
    mask the history drags the pane behind itself; with it the pane's pixels
    take the current frame by the pane's alpha."""
    from ember.scene import shapes
    from ember.scene.model import Material, Mesh, Node

    s, _, cam = _ghost_scene()
    glass = Material(
        name="glass",
        base_color_factor=(0.2, 0.9, 0.3, 0.5),
        alpha_mode="BLEND",
        roughness_factor=0.2,
    )
    pane = Node(
        name="pane",
        mesh=Mesh([shapes.box((0.6, 0.8, 0.05), material=glass)]),
        translation=(-1.5, 0.8, 0.5),
    )
    s.add(pane)

    def run(aa, frames=24, away=False):
        r = Renderer(96, 54, View(aa=aa, aovs=()))
        out = []
        for i in range(frames):
            pane.translation = (100.0 if away else -1.5 + 0.08 * i, 0.8, 0.5)
            out.append(r.render(s, camera=cam).image[..., :3].astype(float))
        return out

    truth = run(None)
    background = run(None, 1, away=True)[0]
    was_there = [np.abs(t - background).max(-1) > 3 for t in truth]

    def trail(seq):
        errs = []
        for i in range(12, 24):
            m = np.any(was_there[i - 6 : i + 1], axis=0)
            errs.append(np.abs(seq[i] - truth[i])[m].mean())
        return float(np.mean(errs))

    with_mask, without = trail(run(Taa())), trail(run(Taa(reactive=0.0)))
    # measured at 96x54: 6.26 levels from the un-anti-aliased frames where the
    # pane is or was in the last 6 frames, 9.70 without the mask
    assert with_mask < 0.75 * without


def test_thin_lines_neither_flicker_nor_vanish_on_a_pan(gpu):
    """Poles a third of a pixel wide in front of a dark wall, the camera
    panning by 0.09 pixels a frame: the jitter draws each pole in a third of
    the frames. Without locks TAA's depth test and clip throw their history
    away in the others: the poles flicker (frame to frame change four times
    the reference's) and most are missing from each frame. With them the
    poles stay, as steady as the reference's own motion."""
    from ember.aa import Ssaa
    from ember.paths.common import look_at
    from ember.renderer import CameraSpec
    from ember.scene import shapes
    from ember.scene.model import Camera, Material, Mesh, Node, Scene

    s = Scene(name="poles")
    dark = Material(name="dark", base_color_factor=(0.05, 0.05, 0.06, 1.0))
    white = Material(
        name="white",
        base_color_factor=(0.9, 0.9, 0.9, 1.0),
        emissive_factor=(1.0, 1.0, 1.0),
        emissive_strength=0.8,
    )
    q = math.sin(math.pi / 4)
    wall = Mesh([shapes.plane((40.0, 40.0), material=dark)])
    s.add(Node(name="wall", mesh=wall, rotation=(q, 0, 0, q), translation=(0, 0, -2)))
    pole = Mesh([shapes.box((0.016, 3.0, 0.016), material=white)])
    for i in range(-10, 11):
        s.add(Node(name=f"pole{i}", mesh=pole, translation=(i * 0.23, 0.0, 0.0)))

    def run(aa, frames=32):
        r = Renderer(96, 54, View(aa=aa, aovs=(), shadows=None))
        out = []
        for i in range(frames):
            eye, at = (0.004 * i, 0.0, 4.0), (0.004 * i, 0.0, 0.0)
            cam = CameraSpec(look_at(eye, at), Camera(yfov=0.8), "c")
            out.append(r.render(s, camera=cam).image[..., :3].astype(float).mean(-1))
        return out

    def linear(d):
        d = d / 255.0
        return np.where(d <= 0.04045, d / 12.92, ((d + 0.055) / 1.055) ** 2.4)

    ref = run(Ssaa(factor=4))

    def stats(seq):
        flicker = np.mean([np.abs(seq[i] - seq[i - 1]).mean() for i in range(17, 32)])
        profile = np.mean(
            [
                np.corrcoef(linear(seq[i]).mean(0), linear(ref[i]).mean(0))[0, 1]
                for i in range(16, 32)
            ]
        )
        return flicker, profile

    ref_flicker, _ = stats(ref)
    locked, unlocked = stats(run(Taa())), stats(run(Taa(lock_frames=0)))
    # measured: frame-to-frame change 6.5 levels with locks, 23.0 without,
    # 5.7 for the reference; the poles' column profile correlates 0.74 with
    # the reference's with locks, 0.43 without (no AA 0.48)
    assert unlocked[0] > 3.0 * ref_flicker
    assert locked[0] < 1.4 * ref_flicker
    assert locked[1] > 0.65 > 0.5 > unlocked[1]


def test_reset_history_forgets_the_previous_frames(gpu):
    scene = ember.demo_scene()
    r = Renderer(96, 54, View(aa=Taa(), aovs=()))
    for _ in range(10):
        r.render(scene)
    r.reset_history()
    first = r.render(scene).image
    # blend 1 keeps no history, with the same texture LOD bias
    plain = Renderer(96, 54, View(aa=Taa(blend=1.0), aovs=()))
    plain.subpixel_offset = jitter_offset(r.frames - 1, Taa().phases)
    assert np.array_equal(first, plain.render(scene).image)


def test_taa_turns_on_gtao_accumulation(gpu):
    from ember.ao import Gtao

    scene = ember.demo_scene()
    frame = Renderer(96, 54, View(aa=Taa(), ao=Gtao(), aovs=())).render(scene)
    names = {p["name"] for p in frame.passes}
    assert "gtao_accumulate" in names and "taa" in names


# -- against the reference ---------------------------------------------------------


@pytest.fixture(scope="module")
def aa_results(gpu):
    pytest.importorskip("flip_evaluator", reason="FLIP needs flip-evaluator")
    from ember.aa.compare import compare_aa

    _, results = compare_aa(
        ember.demo_scene(),
        320,
        180,
        View(),
        methods=("none", "fxaa", "ssaa2", "ssaa3", "msaa4", "taa"),
    )
    return {r.method: r for r in results}


def test_supersampling_and_taa_approach_the_reference(aa_results):
    r = aa_results
    none = r["none"].flip
    # measured at 320x180: none 0.0300, ssaa2 0.0185, ssaa3 0.0143, taa 0.0141
    assert r["ssaa2"].flip < 0.66 * none
    assert r["ssaa3"].flip < 0.52 * none
    assert r["taa"].flip < 0.52 * none
    assert r["taa"].flip < 1.08 * r["ssaa3"].flip
    # and in PSNR: 31.3, 37.0, 40.6 and 39.4 dB
    assert r["ssaa2"].psnr > r["none"].psnr + 5.0
    assert r["taa"].psnr > r["none"].psnr + 5.0


def test_msaa_approaches_the_reference_on_edges_only(aa_results):
    """MSAA x4 smooths the geometric edges; the textures and the shading are
    sampled once a pixel as without AA, and they hold most of the demo's
    error, so MSAA gains less than SSAA 2x2 (which samples them 4 times)."""
    r = aa_results
    # measured at 320x180: none 0.0300 (31.34 dB), msaa4 0.0232 (35.69 dB)
    assert r["msaa4"].flip < 0.82 * r["none"].flip
    assert r["msaa4"].flip > r["ssaa2"].flip
    assert r["msaa4"].psnr > r["none"].psnr + 3.5


def test_taa_on_the_moving_sequence(gpu):
    """The pan and the crossing sphere at 160x90 over 20 frames: TAA is far
    steadier than no AA and leaves no more in the sphere's wake."""
    pytest.importorskip("flip_evaluator", reason="FLIP needs flip-evaluator")
    pytest.importorskip("scipy", reason="the warp needs scipy")
    from ember.aa.compare import compare_motion

    r = compare_motion(ember.demo_scene(), 160, 90, View(), ("none", "taa"), frames=20)
    none, taa = r["none"], r["taa"]
    # measured: instability 0.0028 without AA, -0.0024 with TAA (below the
    # reference's own); ghosting 0.073 and 0.069
    assert taa["instability"] < none["instability"] / 3
    assert taa["ghosting"] < 1.1 * none["ghosting"]


def test_the_reconstruction_filter_undoes_the_jitter(gpu):
    """With no history (blend 1), each frame is its 3x3 samples weighed by
    their jittered distance to the pixel's centre: frames then move less with
    the jitter than the raw samples do (and more, were the offsets taken the
    wrong way)."""
    scene = ember.demo_scene()
    change = {}
    for k in (0.0, 12.0):
        r = Renderer(128, 72, View(aa=Taa(blend=1.0, filter_sharpness=k), aovs=()))
        frames = [r.render(scene).image[..., :3].astype(float) for _ in range(9)]
        change[k] = np.mean(
            [np.abs(frames[i] - frames[i - 1]).mean() for i in range(1, 9)]
        )
    # measured 17.9 against 19.9 levels (20.2 with the offsets reversed)
    assert change[12.0] < 0.94 * change[0.0]


def test_taa_upscaling_reconstructs_the_output_size(gpu):
    """At render scale 0.67 every pass runs at 107x60 for a 160x90 output;
    settled, TAA's output is far closer to native TAA's than the 107x60
    frame enlarged is."""
    scene = ember.demo_scene()
    up = Renderer(160, 90, View(aa=Taa(render_scale=0.67), aovs=("depth",)))
    assert up.render_size == (107, 60)
    native = Renderer(160, 90, View(aa=Taa(), aovs=()))
    for _ in range(32):
        a = up.render(scene)
        b = native.render(scene)
    assert a.image.shape == (90, 160, 4) and a.depth.shape == (90, 160)
    low = Renderer(107, 60, View(aovs=())).render(scene).image
    ys = np.minimum(((np.arange(90) + 0.5) * 60 / 90).astype(int), 59)
    xs = np.minimum(((np.arange(160) + 0.5) * 107 / 160).astype(int), 106)
    enlarged = low[ys][:, xs]
    err_up = np.abs(a.image[..., :3].astype(float) - b.image[..., :3]).mean()
    err_low = np.abs(enlarged[..., :3].astype(float) - b.image[..., :3]).mean()
    # measured 2.6 against 11.9 levels (5.2 with each frame weighed fully
    # wherever its samples fell)
    assert err_up < 0.35 * err_low


def test_taa_can_sharpen_its_output(gpu):
    """``Taa(sharpen=s)`` runs CAS on the display image after TAA: the image
    gains local contrast (measured by the mean absolute Laplacian)."""
    scene = ember.demo_scene()

    def laplacian(img):
        g = img[..., :3].astype(float).mean(-1)
        return np.abs(
            4 * g[1:-1, 1:-1] - g[:-2, 1:-1] - g[2:, 1:-1] - g[1:-1, :-2] - g[1:-1, 2:]
        ).mean()

    out = {}
    for s in (0.0, 1.0):
        r = Renderer(128, 72, View(aa=Taa(sharpen=s), aovs=()))
        for _ in range(4):
            frame = r.render(scene)
        out[s] = (laplacian(frame.image), [p["name"] for p in frame.passes])
    assert "cas" in out[1.0][1] and "cas" not in out[0.0][1]
    # measured 95.2 against 55.4
    assert out[1.0][0] > 1.4 * out[0.0][0]
