"""WGSL composition: includes, conditionals and strict template values."""

from importlib import resources

import pytest

from ember.gpu.shaders import ShaderError, compose, load_wgsl


def test_include_once_and_values():
    src = "#include <common/color.wgsl>\n#include <common/color.wgsl>\nconst N = {{N}};"
    out = compose(src, {"N": 7})
    assert out.count("fn srgb_encode") == 1
    assert "const N = 7;" in out


def test_if_else_selects_lines():
    src = "#if A\nyes\n#else\nno\n#endif\n#if !A\nneg\n#endif"
    assert compose(src, {"A": True}).split() == ["yes"]
    assert compose(src, {"A": False}).split() == ["no", "neg"]


def test_bool_values_render_as_wgsl_literals():
    assert compose("let x = {{B}};", {"B": False}).strip() == "let x = false;"


@pytest.mark.parametrize(
    ("src", "values", "message"),
    [
        ("x = {{MISSING}};", {}, "MISSING"),
        ("#if FLAG\n#endif", {}, "FLAG"),
        ("plain", {"UNUSED": 1}, "UNUSED"),
        ("#if A\nx", {"A": True}, "#endif"),
        ("#endif", {}, "without"),
        ('#include "nope.wgsl"', {}, "nope.wgsl"),
    ],
)
def test_strict_errors_name_the_problem(src, values, message):
    with pytest.raises(ShaderError, match=message):
        compose(src, values, origin="test.wgsl")


def _shipped():
    root = resources.files("ember")
    for pkg_dir in ("shaders/common", "paths/forward", "effects/display"):
        for f in root.joinpath(pkg_dir).iterdir():
            if f.name.endswith(".wgsl"):
                pkg = "ember." + pkg_dir.replace("/", ".")
                if pkg_dir.startswith("shaders/"):
                    yield "ember.shaders", f"common/{f.name}"
                else:
                    yield pkg, f.name


VARIANTS = {
    "common/mesh.wgsl": [{"ALPHA_MASK": False}, {"ALPHA_MASK": True}],
    "common/prepass.wgsl": [
        {"ALPHA_MASK": a, "WRITE_NORMALS": n}
        for a in (False, True)
        for n in (False, True)
    ],
    "forward.wgsl": [{"ALPHA_MASK": False}, {"ALPHA_MASK": True}],
}


@pytest.mark.parametrize(("package", "name"), sorted(set(_shipped())))
def test_every_shipped_shader_compiles(gpu, package, name):
    for values in VARIANTS.get(name, [{}]):
        code = load_wgsl(package, name, values)
        gpu.device.create_shader_module(code=code)
