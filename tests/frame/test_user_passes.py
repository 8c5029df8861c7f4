"""Users' passes: at every named point in order, their parameters packed from
the dataclass, their inputs bound, their history kept, their WGSL errors
reported with the user's file and line, and the same from TOML."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import ember
from ember.cli.main import main
from ember.config import load_view
from ember.effects.grading import Grade, bake
from ember.errors import InputError
from ember.frame import (
    POINTS,
    Color,
    ComputePass,
    ScreenPass,
    UserPassError,
    WgslPass,
    param,
    run_on_image,
)
from ember.renderer import Renderer
from ember.view import View

COPY = """@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    return load_color(vec2i(in.position.xy));
}
"""


@pytest.fixture(scope="module")
def copy_wgsl(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("wgsl") / "copy.wgsl"
    p.write_text(COPY)
    return p


@pytest.fixture(scope="module")
def demo():
    return ember.demo_scene()


def _order(fg) -> list[str]:
    fg.compile()
    return [
        p.name for p in sorted(fg.passes, key=lambda p: p.order or 0) if not p.culled
    ]


def test_a_pass_at_every_named_point_runs_in_order(gpu, demo, copy_wgsl, tmp_path):
    from ember.effects.bloom import Bloom
    from ember.effects.exposure import AutoExposure

    slots = [("after", "lighting")]
    for p in POINTS[1:]:
        slots += [("before", p), ("after", p)]
    passes = [
        WgslPass(path=str(copy_wgsl), at=slot, label=f"{slot[0]}_{slot[1]}")
        for slot in slots
    ]
    lut = tmp_path / "look.cube"
    bake(Grade(saturation=1.2), size=17).save_cube(lut)
    view = View(
        aovs=(),
        bloom=Bloom.NATURAL,
        auto_exposure=AutoExposure(),
        lut=str(lut),
        passes=passes,
    )
    fg, _ = Renderer(64, 36, view).build(demo)
    order = _order(fg)
    user = [n for n in order if n.startswith(("after_", "before_"))]
    # The colour goes through them one after the other, in the points' order.
    assert user == [p.pass_name for p in passes]
    # Each sits right around its stage's own passes.
    anchors = {
        "lighting": ["forward_opaque"],
        "sky": ["sky"],
        "transparent": ["forward_transparent"],
        "auto_exposure": ["auto_exposure"],
        "bloom": [n for n in order if n.startswith("bloom_")],
        "grading": ["grading"],
        "tonemap": ["display_transform"],
    }
    for point, names in anchors.items():
        first = min(order.index(n) for n in names)
        last = max(order.index(n) for n in names)
        assert order.index(f"after_{point}") > last, point
        if point != "lighting":
            assert order.index(f"before_{point}") < first, point
    # A frame with them all renders; copies change nothing.
    r = Renderer(64, 36, view)
    plain = Renderer(
        64,
        36,
        View(aovs=(), bloom=Bloom.NATURAL, lut=str(lut), auto_exposure=AutoExposure()),
    ).render(demo)
    np.testing.assert_array_equal(r.render(demo).image, plain.image)


@dataclass(frozen=True)
class Probe(ScreenPass):
    """Writes some of its parameters as its colour."""

    wgsl = ""
    after = "tonemap"
    output_format = "rgba32float"
    f: float = 0.25
    i: int = -3
    b: bool = True
    v2: tuple[float, float] = (0.5, 0.75)
    c: Color = (0.1, 0.2, 0.3)
    v4: tuple[float, float, float, float] = (1.0, 2.0, 3.0, 4.0)


def test_parameters_are_packed_from_the_fields(gpu, tmp_path):
    src = tmp_path / "probe.wgsl"
    src.write_text(
        """@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let x = u32(in.position.x);
    if (x == 0u) { return vec4f(params.f, f32(params.i), f32(params.b), params.v2.y); }
    if (x == 1u) { return vec4f(params.c, params.v2.x); }
    return params.v4;
}
"""
    )

    @dataclass(frozen=True)
    class P(Probe):
        wgsl = str(src)

    out = run_on_image(np.zeros((1, 3, 4), np.float32), lambda f, h: P().add(f, h))
    np.testing.assert_allclose(out[0, 0], (0.25, -3.0, 1.0, 0.75), atol=1e-6)
    np.testing.assert_allclose(out[0, 1], (0.1, 0.2, 0.3, 0.5), atol=1e-6)
    np.testing.assert_allclose(out[0, 2], (1, 2, 3, 4), atol=1e-6)
    # The struct follows WGSL alignment: c (vec3f) after v2 (vec2f) sits at 32.
    from ember.frame.user import params_struct

    s = params_struct(P)
    assert [m.offset for m in s.members] == [0, 4, 8, 16, 32, 48]


def test_inputs_are_bound_with_their_formats(gpu, demo, tmp_path):
    src = tmp_path / "inputs.wgsl"
    src.write_text(
        """@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let p = vec2i(in.position.xy);
    let n = load_normal(p);
    return vec4f(min(linear_depth(p), 1000.0), n.x, n.y, n.z + sample_ao(in.uv) - 1.0);
}
"""
    )

    @dataclass(frozen=True)
    class Inputs(ScreenPass):
        wgsl = str(src)
        inputs = ("color", "depth", "normals", "ao")
        output_format = "rgba32float"
        after = "transparent"

    r = Renderer(64, 36, View(aovs=("depth", "normal", "hdr"), passes=[Inputs()]))
    _fg, _info = r.build(demo)
    ref = Renderer(64, 36, View(aovs=("depth", "normal"))).render(demo)
    f = r.render(demo)
    # The pass's output became the scene colour after the transparent stage.
    got = f.hdr
    finite = np.isfinite(ref.depth)
    np.testing.assert_allclose(got[finite, 0], ref.depth[finite], rtol=1e-5)
    assert (got[~finite, 0] == 1000.0).all()
    np.testing.assert_allclose(got[..., 1:4], ref.normal, atol=1e-3)


def test_history_holds_the_previous_output(gpu, tmp_path):
    src = tmp_path / "accumulate.wgsl"
    src.write_text(
        """@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let c = sample_color(in.uv);
    if (pass_info.flags.x == 0u) { return vec4f(0.0, 0.0, 0.0, 1.0); }
    return vec4f(sample_history(in.uv).rgb + c.rgb, 1.0);
}
"""
    )

    @dataclass(frozen=True)
    class Accumulate(ScreenPass):
        wgsl = str(src)
        inputs = ("color", "history")
        output_format = "rgba32float"

    r = Renderer(8, 4)
    img = np.full((4, 8, 4), 0.125, np.float32)
    sums = [
        run_on_image(img, lambda f, h: Accumulate().add(f, h), rc=r)[0, 0, 0]
        for _ in range(4)
    ]
    assert sums == [0.0, 0.125, 0.25, 0.375]


def test_a_compute_pass_writes_what_a_screen_pass_writes(gpu, tmp_path):
    frag = tmp_path / "invert.wgsl"
    frag.write_text(
        """@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let c = load_color(vec2i(in.position.xy));
    return vec4f(params.k - c.rgb, c.a);
}
"""
    )
    comp = tmp_path / "invert_cs.wgsl"
    comp.write_text(
        """@compute @workgroup_size(8, 8)
fn cs_main(@builtin(global_invocation_id) id: vec3u) {
    let size = vec2u(pass_info.size.xy);
    if (any(id.xy >= size)) { return; }
    let c = load_color(vec2i(id.xy));
    textureStore(output, id.xy, vec4f(params.k - c.rgb, c.a));
}
"""
    )

    @dataclass(frozen=True)
    class InvertF(ScreenPass):
        wgsl = str(frag)
        k: float = 1.0

    @dataclass(frozen=True)
    class InvertC(ComputePass):
        wgsl = str(comp)
        k: float = 1.0

    img = np.random.default_rng(2).uniform(0, 1, (13, 21, 4)).astype(np.float32)
    a = run_on_image(img, lambda f, h: InvertF(k=0.8).add(f, h))
    b = run_on_image(img, lambda f, h: InvertC(k=0.8).add(f, h))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a[..., :3], 0.8 - img[..., :3], atol=1e-6)


BROKEN = """@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let c = load_color(vec2i(in.position.xy));
    return c +;
}
"""


def test_a_wgsl_error_names_the_users_file_and_line(gpu, demo, tmp_path, caplog):
    src = tmp_path / "broken.wgsl"
    src.write_text(BROKEN)
    passes = [WgslPass(path=str(src))]
    plain = Renderer(64, 36, View(aovs=())).render(demo).image
    r = Renderer(64, 36, View(aovs=(), passes=passes))
    with caplog.at_level(logging.WARNING, logger="ember"):
        img = r.render(demo).image
        r.render(demo)
    warnings = [m for m in caplog.messages if "broken.wgsl" in m]
    assert len(warnings) == 1, caplog.messages  # once, not every frame
    assert (
        f"{src}:4:" in warnings[0] and "rendering without pass 'broken'" in warnings[0]
    )
    np.testing.assert_array_equal(img, plain)
    with pytest.raises(UserPassError, match=rf"{src}:4:\d+: expected expression"):
        Renderer(64, 36, View(aovs=(), passes=passes), strict=True).render(demo)


def test_cli_reports_a_broken_pass_and_strict_refuses(gpu, tmp_path, capsys):
    (tmp_path / "broken.wgsl").write_text(BROKEN)
    cfg = tmp_path / "look.toml"
    cfg.write_text('[[pass]]\nwgsl = "broken.wgsl"\nafter = "tonemap"\n')
    out = tmp_path / "o.png"
    args = ["render", "--size", "32x18", "--config", str(cfg), "-o", str(out)]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "ember: warning:" in err and "broken.wgsl:4:" in err
    assert main([*args, "--force", "--strict"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ember: error:") and "broken.wgsl:4:" in err


def test_toml_passes(gpu, demo, tmp_path):
    (tmp_path / "shaders").mkdir()
    (tmp_path / "shaders" / "tint.wgsl").write_text(
        """@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4f {
    let c = load_color(vec2i(in.position.xy));
    return vec4f(c.rgb * params.tint * params.gain, c.a);
}
"""
    )
    cfg = tmp_path / "look.toml"
    cfg.write_text(
        """
[[pass]]
wgsl = "shaders/tint.wgsl"
before = "tonemap"
params = { tint = [1.0, 0.5, 0.25], gain = 2 }
name = "tint"

[[pass]]
effect = "vignette"
params = { strength = 0.9, radius = 0 }
"""
    )
    view = load_view(cfg)
    assert [p.pass_name for p in view.passes] == ["tint", "vignette"]
    assert view.passes[0].placement() == ("before", "tonemap")
    f = Renderer(64, 36, view).render(demo)
    names = [p["name"] for p in f.passes]
    assert (
        names.index("tint") < names.index("display_transform") < names.index("vignette")
    )


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        (
            '[[pass]]\nwgsl = "x.wgsl"\nflavour = 1\n',
            r"unknown key 'pass\[0\]\.flavour'",
        ),
        ("[[pass]]\nparams = {}\n", "exactly one of wgsl and effect"),
        ('[[pass]]\neffect = "sparkle"\n', "unknown effect 'sparkle'"),
        (
            '[[pass]]\neffect = "vignette"\nparams = { strenght = 1 }\n',
            "no setting 'strenght'",
        ),
        (
            '[[pass]]\neffect = "vignette"\nparams = { strength = 3 }\n',
            r"Vignette\.strength",
        ),
        (
            '[[pass]]\nwgsl = "x.wgsl"\nparams = { k = "a" }\n',
            "parameter 'k' must be a number",
        ),
        (
            '[[pass]]\nwgsl = "x.wgsl"\nafter = "bloon"\n',
            "'bloon' is not a named point",
        ),
        ('[[pass]]\nwgsl = "x.wgsl"\ninputs = ["colour"]\n', "unknown input 'colour'"),
    ],
)
def test_bad_toml_passes_name_the_key(tmp_path, toml, message):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    # The shader exists, so each case reaches the error it names.
    (tmp_path / "x.wgsl").write_text("// a pass\n")
    with pytest.raises(InputError, match=message) as err:
        v = load_view(cfg)
        for p in v.passes:
            p.declared_inputs()
    assert str(cfg) in str(err.value) or "colour" in message


def test_bad_placements_and_passes(copy_wgsl):
    with pytest.raises(InputError, match="no colour before 'lighting'"):
        View(passes=[WgslPass(path=str(copy_wgsl), at=("before", "lighting"))])
    with pytest.raises(InputError, match=r"View\.passes\[0\] must be"):
        View(passes=["vignette"])
    twice = WgslPass(path=str(copy_wgsl))
    with pytest.raises(InputError, match="two passes are named 'copy'"):
        View(passes=[twice, WgslPass(path=str(copy_wgsl), at=("after", "bloom"))])

    @dataclass(frozen=True)
    class Ranged(ScreenPass):
        wgsl = "x.wgsl"
        k: float = param(0.5, 0.0, 1.0)
        n: int = 2

    with pytest.raises(InputError, match=r"Ranged\.k must be in \[0\.0, 1\.0\]"):
        Ranged(k=1.5)
    with pytest.raises(InputError, match=r"Ranged\.n must be an integer"):
        Ranged(n=1.5)
    with pytest.raises(InputError, match=r"Ranged\.k must be finite"):
        Ranged(k=float("inf"))


def test_a_missing_input_helper_hints_at_the_input(gpu, demo, tmp_path):
    src = tmp_path / "needs_depth.wgsl"
    src.write_text(
        "@fragment fn fs_main(in: FullscreenOut) -> @location(0) vec4f {\n"
        "    return vec4f(load_depth(vec2i(0)));\n}\n"
    )
    with pytest.raises(UserPassError, match="declare 'depth' in the pass's inputs"):
        Renderer(
            32, 18, View(aovs=(), passes=[WgslPass(path=str(src))]), strict=True
        ).render(demo)
