"""KHR_materials_specular and KHR_materials_clearcoat: read, checked, written
back, and shaded the same way by every path (the dielectric's F0 and F90, and a
coat lobe over the base for the sun, punctual lights and the ambient)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ember
from ember.bench.soak import resident_bytes
from ember.environment import Environment
from ember.errors import InputError
from ember.paths.common import look_at
from ember.paths.scene_gpu import MATERIAL_SLOTS, slot_binding, slot_sampler_binding
from ember.renderer import CameraSpec, Renderer
from ember.scene.export import write_glb
from ember.scene.model import (
    Camera,
    Light,
    Material,
    Node,
    Texture,
    TextureRef,
)
from ember.view import PATHS, View
from tests.conftest import asset
from tests.paths.helpers import dark_scene, facing_camera, psnr
from tests.paths.test_agreement import bad_fraction
from tests.scene.test_gltf_uv import CELLS, _quad

#: Paths that keep the surface in the G-buffer (8-bit sqrt F0, 10-bit coat
#: roughness) rather than shading it where it is rasterized.
GBUFFER_PATHS = ("deferred", "tiled")

# -- the material model (no GPU) ---------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("clearcoat_factor", -1.0),
        ("clearcoat_factor", 1.5),
        ("clearcoat_roughness_factor", float("nan")),
        ("specular_factor", float("nan")),
        ("specular_factor", -0.1),
    ],
)
def test_material_refuses_bad_layer_values(field, value):
    with pytest.raises(InputError, match=f"material 'coat': {field} must be in"):
        Material(name="coat", **{field: value})


@pytest.mark.parametrize("color", [(-1.0, 0.0, 0.0), (float("nan"), 1, 1), (1, 1)])
def test_material_refuses_bad_specular_color(color):
    with pytest.raises(InputError, match="'tint': specular_color_factor needs 3"):
        Material(name="tint", specular_color_factor=color)


def test_assigned_layer_values_are_checked_and_kept_valid():
    m = Material(name="live", clearcoat_factor=0.5)
    with pytest.raises(InputError, match="clearcoat_factor must be in"):
        m.clearcoat_factor = -1.0
    assert m.clearcoat_factor == 0.5
    with pytest.raises(InputError, match="specular_color_factor"):
        m.specular_color_factor = (1.0, float("inf"), 1.0)
    assert m.specular_color_factor == (1.0, 1.0, 1.0)
    # Above 1 is allowed (a low ior may reach a higher F0); F0 is clamped.
    m.specular_color_factor = (25, 25, 25)
    assert m.specular_color_factor == (25.0, 25.0, 25.0)


def test_layer_textures_have_bindings_within_the_default_limit():
    # Ten slots: textures at 1-5 and 11-15, samplers at 6-10 and 16-20.
    textures = [slot_binding(i) for i in range(len(MATERIAL_SLOTS))]
    samplers = [slot_sampler_binding(i) for i in range(len(MATERIAL_SLOTS))]
    assert textures == [1, 2, 3, 4, 5, 11, 12, 13, 14, 15]
    assert samplers == [6, 7, 8, 9, 10, 16, 17, 18, 19, 20]


def test_the_visibility_resolve_stays_within_the_device_sampled_texture_limit(gpu):
    # A stage of the visibility resolve sees the lit frame group's textures,
    # the material's and the ID target.
    from ember.paths.scene_gpu import Layouts

    lit = Layouts(gpu).frame_lit_entries
    frame_textures = sum(1 for e in lit if "texture" in e)
    needed = frame_textures + len(MATERIAL_SLOTS) + 1
    assert needed == 18  # with the volumetric fog's 3D texture
    assert needed <= gpu.device.limits["max-sampled-textures-per-shader-stage"]


# -- glTF reading and writing --------------------------------------------------


def _layered_quad(folder, spec: dict | None = None, coat: dict | None = None):
    """The test quad of test_gltf_uv with the two extensions on its material
    (``CELLS`` is texture 0 for texture references)."""
    path = _quad(folder, np.ascontiguousarray(CELLS))
    doc = json.loads(path.read_text())
    ext = {}
    if spec is not None:
        ext["KHR_materials_specular"] = spec
    if coat is not None:
        ext["KHR_materials_clearcoat"] = coat
    doc["extensionsUsed"] = sorted(ext)
    doc["materials"][0]["name"] = "layered"
    doc["materials"][0]["extensions"] = ext
    path.write_text(json.dumps(doc))
    return path


def _material(scene) -> Material:
    return scene.nodes[0].mesh.primitives[0].material


def test_loader_reads_both_extensions_and_export_keeps_them(tmp_path, caplog):
    spec = {
        "specularFactor": 0.25,
        "specularColorFactor": [2.0, 0.5, 0.0],
        "specularTexture": {"index": 0},
        "specularColorTexture": {"index": 0, "texCoord": 0},
    }
    coat = {
        "clearcoatFactor": 0.75,
        "clearcoatRoughnessFactor": 0.125,
        "clearcoatTexture": {"index": 0},
        "clearcoatRoughnessTexture": {"index": 0},
        "clearcoatNormalTexture": {"index": 0, "scale": 0.5},
    }
    m = _material(ember.load(_layered_quad(tmp_path / "a", spec, coat)))
    assert "KHR_materials" not in caplog.text  # understood, nothing skipped
    assert m.specular_factor == 0.25
    assert m.specular_color_factor == (2.0, 0.5, 0.0)
    assert m.clearcoat_factor == 0.75
    assert m.clearcoat_roughness_factor == 0.125
    assert m.clearcoat_normal_texture.scale == 0.5
    # The colour is sRGB; strength, coat and roughness maps are data.
    assert m.specular_color_texture.texture.srgb
    for ref in (m.specular_texture, m.clearcoat_texture, m.clearcoat_normal_texture):
        assert not ref.texture.srgb
    assert m.has_clearcoat

    out = tmp_path / "out.glb"
    write_glb(ember.load(_layered_quad(tmp_path / "b", spec, coat)), out)
    back = _material(ember.load(out))
    for name in (
        "specular_factor",
        "specular_color_factor",
        "clearcoat_factor",
        "clearcoat_roughness_factor",
    ):
        assert getattr(back, name) == getattr(m, name), name
    for name, _default in MATERIAL_SLOTS[5:]:
        ref = getattr(back, name)
        assert ref is not None, name
        assert ref.texture.srgb == getattr(m, name).texture.srgb, name
        np.testing.assert_array_equal(ref.texture.image, getattr(m, name).texture.image)
    assert back.clearcoat_normal_texture.scale == 0.5


def test_default_layers_are_not_written(tmp_path):
    scene = ember.load(_layered_quad(tmp_path / "a", {}, {}))
    assert not _material(scene).has_clearcoat
    out = tmp_path / "out.glb"
    write_glb(scene, out)
    raw = out.read_bytes()
    assert b"KHR_materials_specular" not in raw
    assert b"KHR_materials_clearcoat" not in raw


def test_loader_clamps_bad_values_naming_material_and_field(tmp_path, caplog):
    path = _layered_quad(
        tmp_path,
        {"specularFactor": "NaN", "specularColorFactor": [-1, 1, 1]},
        {"clearcoatFactor": -1, "clearcoatRoughnessFactor": 2},
    )
    m = _material(ember.load(path))
    assert m.specular_factor == 1.0 and m.specular_color_factor == (0.0, 1.0, 1.0)
    assert m.clearcoat_factor == 0.0 and m.clearcoat_roughness_factor == 1.0
    text = caplog.text
    assert "material 0 ('layered'): invalid KHR_materials_specular.specularFactor" in (
        text
    )
    assert "KHR_materials_specular.specularColorFactor[0] -1.0 is out of range" in text
    assert "KHR_materials_clearcoat.clearcoatFactor -1.0 is out of range" in text
    assert "KHR_materials_clearcoat.clearcoatRoughnessFactor 2.0 is out of" in text


# -- shading: analytic checks in every path ---------------------------------------


def _head_on(path: str, mat: Material, *, intensity: float = 2.0, sky=None):
    # A quad lit head-on by a point light at 0.5 m: at the centre n = v = l = h,
    # so a GGX lobe of roughness a gives D = 1 / (pi a^2), V = 1/4 and
    # Schlick's F = F0 exactly.
    light = Node(
        name="lamp",
        translation=(0, 0, 0.5),
        light=Light(kind="point", intensity=intensity),
    )
    scene = dark_scene(mat, [light] if intensity else [])
    if sky is not None:
        scene.sky_color = scene.ground_color = sky
    r = Renderer(16, 16, View(path=path, shadows=None, default_lights=False))
    return r.render(scene, facing_camera(1.0, yfov=0.05)).hdr[8, 8, :3]


def _gbuffer_f0(f0: np.ndarray) -> np.ndarray:
    """F0 as the G-buffer keeps it: its square root in 8 bits."""
    return (np.round(np.sqrt(f0) * 255) / 255) ** 2


def _black(**layers) -> Material:
    return Material(
        name="black",
        base_color_factor=(0, 0, 0, 1),
        metallic_factor=0.0,
        roughness_factor=1.0,
        **layers,
    )


@pytest.mark.parametrize(
    ("color", "factor"),
    [((0.5, 1.0, 2.0), 0.5), ((40.0, 10.0, 1.0), 1.0)],
    ids=["scaled", "clamped"],
)
@pytest.mark.parametrize("path", PATHS)
def test_specular_color_and_factor_scale_f0(path, color, factor, gpu):
    # F0 = min(0.04 * colour, 1) * factor (KHR_materials_specular), in each
    # channel; a rough black dielectric reflects F0 / (4 pi) * E head-on. A
    # colour of 40 reaches F0 1, and no more.
    color = np.array(color)
    got = _head_on(path, _black(specular_color_factor=color, specular_factor=factor))
    f0 = np.minimum(0.04 * color, 1.0) * factor
    if path in GBUFFER_PATHS:
        f0 = _gbuffer_f0(f0)
    # The forward tolerance of the ior test (2e-3); the G-buffer's rounding is
    # in the expected value.
    np.testing.assert_allclose(got, f0 / (4 * np.pi) * 2.0 / 0.5**2, rtol=2e-3)


@pytest.mark.parametrize("path", PATHS)
def test_specular_textures_use_alpha_and_srgb_colour(path, gpu):
    # Strength from the alpha channel only (its purple RGB must not tint the
    # highlight, the SpecularTest model's warning), colour from sRGB RGB.
    strength = Texture(
        image=np.full((2, 2, 4), (200, 0, 200, 128), np.uint8),
        srgb=False,
        name="strength",
    )
    tint = Texture(image=np.full((2, 2, 4), (255, 188, 0, 255), np.uint8), name="tint")
    mat = _black(
        specular_texture=TextureRef(strength),
        specular_color_texture=TextureRef(tint),
    )
    got = _head_on(path, mat)
    linear = np.array([1.0, ((188 / 255 + 0.055) / 1.055) ** 2.4, 0.0])
    f0 = 0.04 * linear * (128 / 255)
    if path in GBUFFER_PATHS:
        f0 = _gbuffer_f0(f0)
    # Filtering of the 8-bit texels: within 1/255 of the code, 3e-3 relative.
    np.testing.assert_allclose(got, f0 / (4 * np.pi) * 2.0 / 0.5**2, rtol=3e-3)


@pytest.mark.parametrize("ambient", ["sky", "venice"])
@pytest.mark.parametrize("path", PATHS)
def test_specular_factor_zero_reflects_nothing(path, ambient, request, gpu):
    # F0 = F90 = 0: black in direct light and in the ambient (a bright sky or
    # the Venice map), even at grazing angles. The colour alone leaves F90 at
    # 1: light shows at grazing angles, so the lights and the ambient really
    # take F90.
    sky = (2.0, 2.0, 2.0)
    view = {}
    if ambient == "venice":
        view["environment"] = request.getfixturevalue("venice")
    off = _head_on(path, _black(specular_factor=0.0), sky=sky)
    assert np.all(off == 0.0), off
    grazing = CameraSpec(
        look_at((0, -0.2, 0.05), (0, 0.2, 0)), Camera(yfov=0.3, znear=0.01), "g"
    )
    # A lamp beyond the quad, where the grazing view's mirror direction goes.
    lamp = Node(
        name="lamp",
        translation=(0, 0.6, 0.15),
        light=Light(kind="point", intensity=1.0),
    )
    for factor, color, lit in ((0.0, (1, 1, 1), False), (1.0, (0, 0, 0), True)):
        mat = _black(specular_factor=factor, specular_color_factor=color)
        mat.roughness_factor = 0.2  # the sky's reflection, not its irradiance
        for lights in ([], [lamp]):
            scene = dark_scene(mat, lights)
            if not lights:
                scene.sky_color = scene.ground_color = sky
            r = Renderer(
                16, 16, View(path=path, shadows=None, default_lights=False, **view)
            )
            f = r.render(scene, grazing)
            hdr = f.hdr[..., :3][np.isfinite(f.depth)]
            assert hdr.size
            if lit:
                # F90 = 1 at about 80 degrees: measured on average 0.64 (sky
                # of radiance 2), 3.7 (the lamp), 0.17 (Venice) and 3.9 (Venice
                # and the lamp) in every path; half of that is asked.
                floor = {("sky", 0): 0.32, ("sky", 1): 1.85}.get(
                    (ambient, len(lights)), 0.08 if not lights else 1.95
                )
                assert hdr.mean() > floor, (lights, hdr.mean())
            else:
                assert np.all(hdr == 0.0), (lights, hdr.max())


def _coat_head_on(a2: float, coat_transmit: float) -> float:
    # The base (rough black dielectric, F0 0.04) under the coat, plus the
    # coat's GGX lobe: D = 1 / (pi a^2), V = 1/4, F = 0.04; times E = 2 / 0.5^2.
    base = 0.04 / (4 * np.pi) * coat_transmit
    coat = 0.04 / (4 * np.pi * a2)
    return (base + coat) * 2.0 / 0.5**2


@pytest.mark.parametrize("path", PATHS)
def test_clearcoat_adds_a_sharp_highlight_over_a_rough_base(path, gpu):
    bare = _head_on(path, _black())
    coated_mat = _black(clearcoat_factor=1.0, clearcoat_roughness_factor=0.5)
    coated = _head_on(path, coated_mat)
    r = 0.5
    if path in GBUFFER_PATHS:
        r = round(r * 1023) / 1023  # the coat's roughness in 10 bits
    # The coat lets 1 - Fc(n.v = 1) = 0.96 of the base through.
    expected = _coat_head_on(r**4, 0.96)
    np.testing.assert_allclose(coated, expected, rtol=2e-3)
    # The coat's lobe is far sharper than the base's: 17 times brighter here.
    assert coated.mean() > 10 * bare.mean()


@pytest.mark.parametrize("path", PATHS)
def test_clearcoat_strength_and_coat_over_emission(path, gpu):
    # Emission lies under the coat: 1 - factor * 0.04 of it comes through
    # head-on (no light, black sky, so the coat reflects nothing).
    mat = Material(
        name="glow",
        base_color_factor=(0, 0, 0, 1),
        metallic_factor=0.0,
        emissive_factor=(1.0, 0.5, 0.25),
        clearcoat_factor=0.5,
    )
    got = _head_on(path, mat, intensity=0.0)
    # Exact values in rg11b10 too; the coat strength 0.5 rounds to 128/255.
    # The HDR target is half float: 2^-11 relative, so 1e-3.
    factor = 128 / 255 if path in GBUFFER_PATHS else 0.5
    np.testing.assert_allclose(
        got, np.array([1.0, 0.5, 0.25]) * (1 - factor * 0.04), rtol=1e-3
    )


def test_putting_a_coat_on_a_live_scene_switches_variant(gpu):
    # The coat is a pipeline variant: setting clearcoat_factor on a shown
    # material re-uploads the scene with the coated pipelines.
    mat = _black()
    light = Node(
        name="lamp", translation=(0, 0, 0.5), light=Light(kind="point", intensity=2.0)
    )
    scene = dark_scene(mat, [light])
    r = Renderer(16, 16, View(shadows=None, default_lights=False))
    cam = facing_camera(1.0, yfov=0.05)
    before = r.render(scene, cam).hdr[8, 8, :3].copy()
    mat.clearcoat_factor = 1.0
    mat.clearcoat_roughness_factor = 0.5
    after = r.render(scene, cam).hdr[8, 8, :3]
    np.testing.assert_allclose(after, _coat_head_on(0.5**4, 0.96), rtol=2e-3)
    mat.clearcoat_factor = 0.0
    np.testing.assert_array_equal(r.render(scene, cam).hdr[8, 8, :3], before)


# -- the Khronos sample models -----------------------------------------------------

VENICE = "envmap_venice_sunset_1k/venice_sunset_1k.hdr"

#: Head-on framings of the sample models (they bring no camera), 320x180.
FRAMINGS = {
    "specular_test": (
        "SpecularTest/glTF-Binary/SpecularTest.glb",
        (-0.19, 0.0, 1.15),
    ),
    "clear_coat_test": (
        "ClearCoatTest/glTF-Binary/ClearCoatTest.glb",
        (-1.6, 0.3, 17.5),
    ),
}


def _framed(name: str):
    rel, (x, y, z) = FRAMINGS[name]
    camera = CameraSpec(look_at((x, y, z), (x, y, 0)), Camera(yfov=0.8), name)
    return ember.load(asset(rel)), camera


@pytest.fixture(scope="module")
def venice():
    return Environment(asset(VENICE))


@pytest.mark.parametrize("name", sorted(FRAMINGS))
def test_layer_model_golden(name, venice, assert_golden, lavapipe):
    scene, camera = _framed(name)
    frame = Renderer(320, 180, View(environment=venice)).render(scene, camera)
    assert_golden(f"{name}_venice", frame.image)


#: HDR PSNR floors (peak 1.0) against forward, dB: 1 dB under lavapipe's
#: measurements (the G-buffer's 8-bit coat strength and F0, 10-bit coat normal
#: and roughness; the visibility path's analytic uv derivatives), as in
#: test_agreement.
MIN_PSNR_DB = {
    ("deferred", "clear_coat_test", "sky"): 57.9,  # measured 58.9
    ("deferred", "clear_coat_test", "venice"): 54.8,  # 55.8
    ("deferred", "specular_test", "sky"): 58.2,  # 59.2
    ("deferred", "specular_test", "venice"): 53.7,  # 54.7
    ("visibility", "clear_coat_test", "sky"): 52.0,  # 53.0
    ("visibility", "clear_coat_test", "venice"): 43.8,  # 44.8
    ("visibility", "specular_test", "sky"): 42.5,  # 43.5
    ("visibility", "specular_test", "venice"): 50.3,  # 51.3
}
#: Share of display pixels over the golden tolerance: the golden's 0.1 %,
#: except for the visibility path on SpecularTest, measured 0.86 % with the sky
#: and 0.82 % with Venice, every one of them in the label text on the left (a
#: minified base-colour texture, whose mips the analytic and the quad's uv
#: derivatives pick differently: no layer is involved). The spheres, right of
#: column 160, keep the golden's 0.1 %.
MAX_BAD = {("visibility", "specular_test"): 0.011}
LABELS_END = {"specular_test": 160, "clear_coat_test": 0}


@pytest.mark.parametrize("environment", ["sky", "venice"])
@pytest.mark.parametrize("name", sorted(FRAMINGS))
def test_every_path_agrees_on_the_layer_models(name, environment, venice, gpu):
    scene, camera = _framed(name)
    view = {"environment": venice} if environment == "venice" else {}
    frames = {
        p: Renderer(320, 180, View(path=p, **view)).render(scene, camera) for p in PATHS
    }
    ref = frames["forward"]
    for p in ("forward_plus", "clustered"):
        np.testing.assert_array_equal(frames[p].hdr, ref.hdr)
    np.testing.assert_array_equal(frames["tiled"].hdr, frames["deferred"].hdr)
    x0 = LABELS_END[name]
    for p in ("deferred", "visibility"):
        db = psnr(frames[p].hdr, ref.hdr)
        bad = bad_fraction(frames[p].image, ref.image)
        right = bad_fraction(frames[p].image[:, x0:], ref.image[:, x0:])
        print(
            f"{name} {environment} {p}: {db:.1f} dB, {bad:.3%} of pixels over "
            f"the golden tolerance ({right:.3%} right of column {x0})"
        )
        assert db >= MIN_PSNR_DB[(p, name, environment)]
        assert bad <= MAX_BAD.get((p, name), 0.001)
        assert right <= 0.001


def test_layer_model_keeps_resident_memory_flat(gpu):
    # ClearCoatTest's 19 materials, some with trilinear textures, in the
    # deferred path: its G-buffer pass once chose anisotropic filtering with a
    # branch on a material bit alone, which lavapipe inlined and compiled again
    # at every material's bind, 15.8 MB a frame. Measured now: 0 after the
    # first 40 frames (one step of 7 MB within them).
    try:
        assert resident_bytes() > 0
    except InputError as exc:  # neither /proc/self/statm nor psutil
        pytest.skip(str(exc))
    scene, camera = _framed("clear_coat_test")
    r = Renderer(64, 36, View(path="deferred", shadows=None))
    mb = []
    for _ in range(100):
        r.render(scene, camera)
        mb.append(resident_bytes() / 2**20)
    growth = min(mb[80:]) - min(mb[40:60])
    print(f"resident growth over 40 frames after warm-up: {growth:.1f} MiB")
    # 8 MiB: above one such step; the leak added 630 MiB over these frames.
    assert growth < 8.0
