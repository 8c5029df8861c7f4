"""The renderer's sun and local-light shadows against CPU shadow rays
(ember.reference.shadows)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip(
    "embreex", reason="the shadow ground truth needs embreex (ember[reference])"
)

import ember
import ember.paths.common as common
from ember.cli.main import main
from ember.reference.shadows import compare_shadows
from ember.scene.model import Light, Node
from ember.view import Shadows, View

ASSETS = Path(__file__).resolve().parents[2] / ".." / "shared" / "assets"
W, H = 160, 90

#: On lavapipe the demo scene's sun disagrees on 0 of 5772 compared pixels at
#: 160x90 (the two assets below: 0 of 1961 and 0 of 554). The bound allows
#: ~17 pixels for another rasterizer's rounding on near-tangent surfaces; the
#: issue's own limit is 1%, looser than the breaks below need.
BOUND = 0.003


def _sun(results):
    (r,) = [r for r in results if r.available and r.light != "probe-spot"]
    return r


@pytest.fixture(scope="module")
def demo(gpu):
    scene = ember.demo_scene()
    spot = Light(kind="spot", intensity=50.0, name="probe-spot")
    scene.add(Node(name="probe-spot", translation=(0.0, 4.0, 2.0), light=spot))
    return scene


def test_demo_sun_matches_rays(demo):
    before = [(lt.name, lt.intensity, lt.cast_shadows) for _, lt, _ in demo.lights()]
    results = compare_shadows(demo, W, H)
    sun = _sun(results)
    assert sun.light == "sun"
    # Most of the frame is compared: the lit surfaces beyond the edge band.
    assert sun.compared > 0.3 * W * H
    assert sun.mismatch <= BOUND
    # The spot light (pointing along -z, over the paving) is compared too.
    (spot,) = [r for r in results if r.light == "probe-spot"]
    assert spot.available and spot.mismatch <= BOUND
    # The lights the comparison switched are restored.
    after = [(lt.name, lt.intensity, lt.cast_shadows) for _, lt, _ in demo.lights()]
    assert after == before


def test_no_shadow_is_caught(demo):
    # Measured 14.5%: every ray-cast shadow outside the band.
    assert _sun(compare_shadows(demo, W, H, View(shadows=None))).mismatch > 0.1


def test_peter_panning_is_caught(demo):
    # The largest biases lift shadows off their casters: measured 0.66%
    # (38 of 5772 pixels), twice the bound.
    view = View(shadows=Shadows(depth_bias=20.0, normal_bias=10.0))
    assert _sun(compare_shadows(demo, W, H, view)).mismatch > BOUND


def test_acne_is_caught(demo, monkeypatch):
    # No bias at all, the shadow pass's slope-scaled one included, so that the
    # map's own surfaces shadow themselves: measured 41%.
    depth_test = common.depth_test

    class NoSlopeBias(dict):
        def update(self, *args, **kwargs):
            kwargs["depth_bias_slope_scale"] = 0.0
            super().update(*args, **kwargs)

    monkeypatch.setattr(
        common, "depth_test", lambda *a, **k: NoSlopeBias(depth_test(*a, **k))
    )
    view = View(shadows=Shadows(depth_bias=0.0, normal_bias=0.0))
    assert _sun(compare_shadows(ember.demo_scene(), W, H, view)).mismatch > 0.1


@pytest.mark.parametrize(
    "rel",
    ["Sponza_lod4_geometry/sponza_s_lod4.glb", "FlightHelmet/FlightHelmet.gltf"],
)
def test_assets_default_sun(gpu, rel):
    path = ASSETS / rel
    if not path.exists():
        pytest.skip(f"shared test asset {rel} not found at {ASSETS}")
    (r,) = compare_shadows(ember.load(path), W, H)
    assert r.light == "default-sun"
    assert r.compared > 0
    assert r.mismatch <= BOUND


def test_cli_json(gpu, tmp_path, capsys):
    out = tmp_path / "shadows.json"
    assert main(["compare", "shadows", "--size", "64x36", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc) == {"size", "results"}
    assert doc["size"] == [64, 36]
    assert [set(r) for r in doc["results"]] == [{"light", "mismatch"}]
    assert doc["results"][0]["light"] == "sun"
    assert 0.0 <= doc["results"][0]["mismatch"] <= 1.0
    assert "sun:" in capsys.readouterr().out
    # An existing file is kept without --force.
    assert main(["compare", "shadows", "--size", "64x36", "--json", str(out)]) == 2
    assert "--json" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["missing.glb", "--size", "64x36"], "missing.glb"),
        (["--size", "64"], "--size"),
        (["--size", "0x36"], "--size"),
        (["--size", "4096x2048"], "at most 4,194,304 pixels"),
    ],
)
def test_cli_bad_input(gpu, tmp_path, capsys, args, needle):
    args = [str(tmp_path / a) if a.endswith(".glb") else a for a in args]
    assert main(["compare", "shadows", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ember: error:") and needle in err and "\n" not in err


def _cutout_scene():
    """A ground under a horizontal MASK panel of wide bars, seen from above:
    the bars' shadows are striped, the cut-out gaps let the sun through."""
    from ember.scene import shapes
    from ember.scene.demo import grille_texture
    from ember.scene.model import Camera, Material, Mesh, Scene, TextureRef

    ground = Material(name="ground", metallic_factor=0.0, roughness_factor=0.8)
    cut = Material(
        name="bars",
        base_color_texture=TextureRef(grille_texture(size=64, bars=1, bar_px=32)),
        metallic_factor=0.0,
        alpha_mode="MASK",
        double_sided=True,
    )
    eye, sun = (0.0, 5.0, 4.0), (1.0, 1.2, 0.0)
    return Scene(name="cutout").add(
        Node(name="ground", mesh=Mesh([shapes.plane((12, 12), material=ground)])),
        Node(
            name="bars",
            translation=(-0.8, 1.2, 0.0),
            mesh=Mesh([shapes.plane((4, 4), 1, 2.0, material=cut)]),
        ),
        Node(
            name="camera",
            translation=eye,
            rotation=shapes.look_at_rotation(eye, (0, 0, 0)),
            camera=Camera(),
        ),
        Node(
            name="sun",
            rotation=shapes.look_at_rotation(sun, (0, 0, 0)),
            light=Light(kind="directional", intensity=3.0, name="sun"),
        ),
    )


def test_cutout_shadow_follows_alpha(gpu):
    # The ray caster cuts MASK surfaces by their texture's alpha as the
    # renderer's alpha test does: measured 0 of 12283 compared pixels
    # disagree; with the panel taken as solid, 2.2% (246 pixels) do.
    r = _sun(compare_shadows(_cutout_scene(), W, H))
    assert r.compared > 0.3 * W * H
    assert r.mismatch <= BOUND


def test_cli_compare_needs_what(capsys):
    assert main(["compare"]) == 2
    assert "WHAT" in capsys.readouterr().err


@pytest.mark.parametrize("cascades", [2, 3, 4])
def test_every_cascade_count_matches_rays(demo, cascades):
    # Measured on lavapipe at 160x90: 0 disagreeing pixels for 1-4 cascades at
    # the default 2048 texels (at 320x180 with 256 texels: 1.15%, 0.90%
    # (3 cascades) and 0.46% (4), so cascades do sharpen the map).
    view = View(shadows=Shadows(cascades=cascades))
    sun = _sun(compare_shadows(demo, W, H, view=view))
    assert sun.compared > 0.3 * W * H
    assert sun.mismatch <= BOUND


# -- local lights ----------------------------------------------------------------

#: Where the probe light of the local-light checks stands and looks, and its
#: intensity: over a slab floating 2 m above the demo's paving, in front of
#: the camera, so that the slab's shadow falls on the paving in view.
_PROBE = ((1.5, 5.0, 8.0), (0.5, 0.0, 6.5), 3000.0)


def _probe(kind: str, pos, target, intensity: float, cone: float = 0.8) -> Node:
    from ember.scene.shapes import look_at_rotation

    light = Light(
        kind=kind,
        intensity=intensity,
        range=20.0,
        inner_cone_angle=0.5 * cone,
        outer_cone_angle=cone,
        name="probe",
    )
    return Node(
        name="probe",
        translation=pos,
        rotation=look_at_rotation(pos, target),
        light=light,
    )


def _probe_result(results):
    (r,) = [r for r in results if r.light == "probe"]
    assert r.available
    return r


def _demo_with_slab(kind: str):
    from ember.scene.shapes import box
    from ember.scene.model import Material, Mesh

    scene = ember.demo_scene()
    slab = Material(name="slab", metallic_factor=0.0, roughness_factor=0.7)
    scene.add(
        Node(
            name="slab",
            translation=(0.5, 2.0, 7.0),
            mesh=Mesh([box((1.5, 0.3, 1.5), material=slab)]),
        )
    )
    return scene.add(_probe(kind, *_PROBE))


@pytest.mark.parametrize("kind", ["spot", "point"])
def test_demo_local_light_matches_rays(gpu, kind):
    # Measured on lavapipe at 160x90: 0 of 2729 compared pixels disagree for
    # the spot light (171 of them in its shadow), 0 of 5005 for the point
    # light (201 in shadow); the sun's bound applies.
    r = _probe_result(compare_shadows(_demo_with_slab(kind), W, H))
    assert r.compared > 2000
    assert (r.cpu_shadow & r.compared_mask).sum() > 150  # a real shadow is tested
    assert r.mismatch <= BOUND


def test_local_shadow_off_is_caught(gpu):
    # Without the atlas the slab's shadow is lost: measured 6.3% (171 of
    # 2729 pixels).
    view = View(shadows=Shadows(local_shadows=False))
    results = compare_shadows(_demo_with_slab("spot"), W, H, view)
    (r,) = [r for r in results if r.light == "probe"]
    assert not r.available
    # Forced through the comparison, the unshadowed light disagrees.
    import ember.reference.shadows as ref

    original = ref._gpu_has_shadow
    try:
        ref._gpu_has_shadow = lambda light, sun, view: (True, "")
        r = _probe_result(compare_shadows(_demo_with_slab("spot"), W, H, view))
    finally:
        ref._gpu_has_shadow = original
    assert r.mismatch > 0.03


def test_local_acne_is_caught(gpu, monkeypatch):
    # No bias at all, the caster pass's slope-scaled one included: the lit
    # paving shadows itself, measured 46.6% (1272 of 2729 pixels).
    import ember.paths.local_shadows as local

    mesh_pipeline = local.mesh_pipeline

    def no_slope(*args, **kwargs):
        kwargs["depth"] = {**kwargs["depth"], "depth_bias_slope_scale": 0.0}
        return mesh_pipeline(*args, **kwargs)

    monkeypatch.setattr(local, "mesh_pipeline", no_slope)
    view = View(shadows=Shadows(depth_bias=0.0, normal_bias=0.0))
    r = _probe_result(compare_shadows(_demo_with_slab("spot"), W, H, view))
    assert r.mismatch > BOUND


@pytest.mark.parametrize(
    "rel",
    ["DamagedHelmet/glTF-Binary/DamagedHelmet.glb", "FlightHelmet/FlightHelmet.gltf"],
)
@pytest.mark.parametrize("kind", ["spot", "point"])
def test_assets_local_light_matches_rays(gpu, rel, kind):
    # The model on a ground, lit from above one side. At 320x180 (the
    # shadow needs pixels beyond the edge band) lavapipe measures, spot /
    # point: DamagedHelmet 0 of 3363 / 1 of 3811 pixels, FlightHelmet 0 of
    # 3241 / 0 of 3626; 235 and 274 compared pixels are in shadow.
    from ember.scene.model import Material, Mesh
    from ember.scene.shapes import plane

    path = ASSETS / rel
    if not path.exists():
        pytest.skip(f"shared test asset {rel} not found at {ASSETS}")
    scene = ember.load(path)
    lo, hi = ember.Renderer(1, 1).scene_gpu(scene).bounds
    c = (lo + hi) / 2
    ext = float(np.linalg.norm(hi - lo))
    ground = Material(name="ground", metallic_factor=0.0, roughness_factor=0.8)
    scene.add(
        Node(
            name="ground",
            translation=(float(c[0]), float(lo[1]) - 0.01 * ext, float(c[2])),
            mesh=Mesh([plane((1.5 * ext, 1.5 * ext), material=ground)]),
        )
    )
    off = np.array([0.6, 0.9, 0.3])
    pos = c + off * ext
    target = c - np.array([0.3, 0.5, 0.15]) * ext
    scene.add(
        _probe(kind, tuple(pos.tolist()), tuple(target.tolist()), 200 * ext**2, 0.7)
    )
    r = _probe_result(compare_shadows(scene, 320, 180))
    assert r.compared > 3000
    assert (r.cpu_shadow & r.compared_mask).sum() > 200
    assert r.mismatch <= BOUND
