"""MSAA: the sample counts the adapter offers, the paths that refuse it, the
same image from every forward-family path, the resolve in a tone-compressed
space, alpha to coverage, the stages that read depth as a texture, a user's
pass at a scene point, and the passes the graph keeps."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ember
from ember.aa import MSAA_PATHS, Msaa, Ssaa
from ember.aa.msaa import supported_samples
from ember.errors import InputError
from ember.renderer import Renderer
from ember.view import View


def _render(view, scene=None, size=(160, 90), camera=None):
    r = Renderer(*size, view)
    return r, r.render(scene or ember.demo_scene(), camera=camera)


def _img(frame):
    return np.asarray(frame.image)[..., :3].astype(float)


# -- settings and refusals ----------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "needle"),
    [
        (lambda: Msaa(samples=0), r"Msaa\.samples"),
        (lambda: Msaa(samples=3), r"Msaa\.samples"),
        (lambda: Msaa(samples=4.0), r"Msaa\.samples"),
        (lambda: Msaa(compress="yes"), r"Msaa\.compress"),
        (lambda: Msaa(alpha_to_coverage=None), r"Msaa\.alpha_to_coverage"),
    ],
)
def test_bad_settings_are_named(make, needle):
    with pytest.raises(InputError, match=needle):
        make()


def test_the_adapter_is_asked_which_sample_counts_it_renders(gpu):
    have = supported_samples(gpu)
    # WebGPU guarantees 1 and 4 for both formats.
    assert have[0] == 1 and 4 in have
    assert set(have) <= {1, 2, 4, 8}


def test_a_sample_count_the_adapter_lacks_is_refused_with_what_it_has(gpu):
    have = supported_samples(gpu)
    missing = [n for n in (2, 8) if n not in have]
    if not missing:
        pytest.skip(f"this adapter renders every sample count ({have})")
    with pytest.raises(InputError, match=rf"samples={missing[0]}.*renders 4"):
        Renderer(64, 36, View(aa=Msaa(samples=missing[0])))


@pytest.mark.parametrize("path", ["deferred", "tiled", "visibility"])
def test_the_deferred_paths_refuse_msaa_and_name_those_that_take_it(gpu, path):
    with pytest.raises(InputError, match=r"forward-family path.*clustered") as e:
        Renderer(64, 36, View(path=path, aa=Msaa()))
    assert repr(path) in str(e.value)
    # also when the view is swapped on an existing renderer
    r = Renderer(64, 36, View(path=path))
    r.view = View(path=path, aa=Msaa())
    with pytest.raises(InputError, match="forward-family"):
        r.render(ember.demo_scene())


def test_more_samples_than_ember_keeps_are_refused_before_any_allocation(gpu):
    # 4096 x 4096 x 4 is 8192^2 samples: allowed; one row more is not
    r = Renderer(4096, 4097, View(aa=Msaa(), aovs=()))
    with pytest.raises(InputError, match=r"Msaa\(samples=4\) at 4096x4097"):
        r.render(ember.demo_scene())


# -- the image ----------------------------------------------------------------------


def test_every_forward_family_path_draws_the_same_multisampled_image(gpu):
    none = _img(_render(View(aovs=()))[1])
    images = {p: _img(_render(View(path=p, aa=Msaa(), aovs=()))[1]) for p in MSAA_PATHS}
    first = images["forward"]
    changed = np.abs(first - none).max(-1) > 8
    # measured at 160x90: MSAA changes 8.7 % of the pixels (the edges) by
    # more than 8 levels
    assert 0.05 < changed.mean() < 0.13
    for p, img in images.items():
        # measured: identical in all three paths
        assert np.abs(img - first).max() == 0.0, p


def _edge_scene(strength):
    """An emissive square seen at an angle on the dark sky's horizon: straight,
    slanted edges whose brightness is ``strength``."""
    from ember.paths.common import look_at
    from ember.renderer import CameraSpec
    from ember.scene import shapes
    from ember.scene.model import Camera, Material, Mesh, Node, Scene

    mat = Material(
        name="panel",
        base_color_factor=(0.0, 0.0, 0.0, 1.0),
        emissive_factor=(1.0, 1.0, 1.0),
        emissive_strength=strength,
    )
    s = Scene(name="edge")
    q = math.sin(math.pi / 4)
    s.add(
        Node(
            name="panel",
            mesh=Mesh([shapes.plane((1.0, 1.0), material=mat)]),
            rotation=(q * math.cos(0.2), q * math.sin(0.2), 0.0, q),
        )
    )
    cam = CameraSpec(look_at((0.0, 0.0, 2.0), (0.0, 0.0, 0.0)), Camera(yfov=0.8), "c")
    return s, cam


def test_the_resolve_is_tone_compressed_so_bright_edges_stay_smooth(gpu):
    """On an edge 40 times brighter than the display's white, the linear mean
    of the samples shows white wherever one sample is on the panel (the
    edge as stepped as without MSAA); the compressed resolve keeps the steps
    of coverage. Within the display range the two are the same."""
    seen = {}
    for strength in (1.0, 40.0):
        s, cam = _edge_scene(strength)
        none, tone, lin = (
            _img(_render(View(aa=aa, aovs=(), shadows=None), s, (96, 96), cam)[1])
            for aa in (None, Msaa(), Msaa(compress=False))
        )
        edge = (np.abs(tone - none).max(-1) > 8) | (np.abs(lin - none).max(-1) > 8)
        white = none.max()
        near_white = [
            float((v[edge].mean(-1) > white - 10).mean()) for v in (tone, lin)
        ]
        seen[strength] = (edge.sum(), np.abs(tone - lin).max(), *near_white)
    # measured at 96x96: 135 edge pixels, identical; at strength 40, 177
    # edge pixels, none near white compressed and all of them linear
    count, diff, _, _ = seen[1.0]
    assert count > 100 and diff == 0.0
    count, diff, tone_white, lin_white = seen[40.0]
    assert count > 100 and diff > 40
    assert tone_white < 0.1 and lin_white > 0.9


def _disc_scene():
    """A white, alpha-masked disc whose alpha falls off softly to its rim."""
    from ember.paths.common import look_at
    from ember.renderer import CameraSpec
    from ember.scene import shapes
    from ember.scene.model import (
        Camera,
        Material,
        Mesh,
        Node,
        Sampler,
        Scene,
        Texture,
        TextureRef,
    )

    n = 64
    yy, xx = np.mgrid[0:n, 0:n]
    rad = np.hypot(xx - n / 2 + 0.5, yy - n / 2 + 0.5) / (n / 2)
    img = np.full((n, n, 4), 255, np.uint8)
    img[..., 3] = np.clip((1.2 - rad) * 255 / 0.4, 0, 255).astype(np.uint8)
    tex = Texture(image=img, srgb=True, sampler=Sampler(), name="disc")
    mat = Material(
        name="disc",
        base_color_texture=TextureRef(tex),
        alpha_mode="MASK",
        alpha_cutoff=0.5,
        emissive_factor=(1.0, 1.0, 1.0),
        emissive_strength=1.0,
    )
    s = Scene(name="disc")
    q = math.sin(math.pi / 4)
    s.add(
        Node(
            name="disc",
            mesh=Mesh([shapes.plane((2.0, 2.0), material=mat)]),
            rotation=(q, 0.0, 0.0, q),
        )
    )
    cam = CameraSpec(look_at((0.0, 0.0, 3.0), (0.0, 0.0, 0.0)), Camera(yfov=0.8), "c")
    return s, cam


def test_alpha_to_coverage_smooths_the_edge_of_a_masked_material(gpu):
    """The disc's rim is where its alpha crosses the cutoff, inside one
    triangle: plain MSAA cuts it whole pixels at a time, as no AA does, and
    alpha to coverage keeps the covered samples. Against SSAA 4x4 (16 alpha
    tests a pixel) on the rim."""
    s, cam = _disc_scene()
    size = (96, 96)

    def rim(aa):
        return _img(_render(View(aa=aa, aovs=(), shadows=None), s, size, cam)[1])

    ref = rim(Ssaa(factor=4))
    a2c = rim(Msaa())
    cut = rim(Msaa(alpha_to_coverage=False))
    none = rim(None)
    edge = np.abs(ref - none).max(-1) > 4
    err = {k: np.abs(v - ref)[edge].mean() for k, v in (("a2c", a2c), ("cut", cut))}
    err["none"] = np.abs(none - ref)[edge].mean()
    # measured at 96x96, 224 rim pixels: mean error 9.1 levels with alpha to
    # coverage, 21.0 without, 23.2 without AA
    assert edge.sum() > 150
    assert err["a2c"] < 0.5 * err["cut"]
    assert err["cut"] > 0.8 * err["none"]


# -- the frame around it ------------------------------------------------------------


def test_depth_and_normals_stay_single_sampled_and_exact(gpu):
    """The stages that read the depth and normals as textures get the same
    ones as without MSAA (a single-sampled prepass of their own)."""
    view = View(aovs=("depth", "normal"))
    _, plain = _render(view)
    _, ms = _render(View(aa=Msaa(), aovs=("depth", "normal")))
    assert np.array_equal(plain.depth, ms.depth)
    assert np.array_equal(plain.normal, ms.normal)


def test_the_single_sampled_prepass_is_culled_when_nothing_reads_it(gpu):
    r = Renderer(64, 36, View(aa=Msaa(), aovs=()))
    fg, _ = r.build(ember.demo_scene())
    fg.compile()
    kept = {p.name for p in fg.passes if not p.culled}
    assert {"depth_prepass_msaa", "msaa_resolve", "forward_opaque"} <= kept
    assert "depth_prepass" not in kept
    r = Renderer(64, 36, View(aa=Msaa(), aovs=("depth",)))
    fg, _ = r.build(ember.demo_scene())
    fg.compile()
    assert "depth_prepass" in {p.name for p in fg.passes if not p.culled}


def test_screen_space_ao_and_the_light_tiles_work_under_msaa(gpu):
    """GTAO reads the single-sampled depth and normals and darkens the
    multisampled image as it darkens the plain one (forward+ also culls its
    light tiles from that depth)."""
    from ember.ao import Gtao

    def img(**kw):
        return _img(_render(View(path="forward_plus", aovs=(), **kw))[1])

    plain, plain_ao = img(), img(ao=Gtao())
    ms, ms_ao = img(aa=Msaa()), img(aa=Msaa(), ao=Gtao())
    with_ao, without = ms_ao - ms, plain_ao - plain
    # measured at 160x90: mean darkening 0.56 and 0.52 levels, maps
    # correlated 0.97
    assert with_ao.mean() < -0.3
    assert with_ao.mean() == pytest.approx(without.mean(), rel=0.2)
    assert np.corrcoef(with_ao.ravel(), without.ravel())[0, 1] > 0.9


COPY = """@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    return load_color(vec2i(in.position.xy));
}
"""


def test_a_users_pass_at_a_scene_point_gets_the_resolved_colour(gpu, tmp_path):
    """A pass after the sky reads a plain texture: the colour is resolved
    before it and the transparent surfaces are drawn single-sampled after."""
    from ember.frame.user import WgslPass

    src = tmp_path / "copy.wgsl"
    src.write_text(COPY)
    copy = WgslPass(path=str(src), at=("after", "sky"), label="passthrough")
    plain = _img(_render(View(aa=Msaa(), aovs=()))[1])
    r, frame = _render(View(aa=Msaa(), aovs=(), passes=[copy]))
    img = _img(frame)
    fg, _ = r.build(ember.demo_scene())
    fg.compile()
    order = [p.name for p in fg.passes if not p.culled]
    assert order.index("msaa_resolve") < order.index("passthrough")
    assert order.index("passthrough") < order.index("forward_transparent")
    # the same image but for the transparent surfaces' edges (measured: mean
    # 0.011 levels)
    assert np.abs(img - plain).mean() < 0.05


def test_steady_msaa_frames_create_nothing(gpu):
    r = Renderer(64, 36, View(aa=Msaa(), aovs=()))
    scene = ember.demo_scene()
    for _ in range(2):
        r.render(scene)
    before = r.services.bind_groups_built
    r.render(scene)
    assert r.services.bind_groups_built == before
