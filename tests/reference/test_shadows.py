"""The renderer's sun shadow against CPU shadow rays (ember.reference.shadows)."""

from __future__ import annotations

import json
from pathlib import Path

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
    (r,) = [r for r in results if r.available]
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
    # Spot lights have no shadow map yet: reported, not compared.
    (spot,) = [r for r in results if r.light == "probe-spot"]
    assert not spot.available and spot.mismatch is None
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
