"""WGSL composition: includes, conditionals and strict template values."""

from importlib import resources
from pathlib import Path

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
    """Every .wgsl file in the package, as (package, name) for load_wgsl."""
    base = Path(str(resources.files("ember")))
    for f in sorted(base.rglob("*.wgsl")):
        rel = f.relative_to(base)
        if rel.parts[0] == "shaders":
            yield "ember.shaders", "/".join(rel.parts[1:])
        else:
            yield "ember." + ".".join(rel.parts[:-1]), rel.name


def _template_names(package: str, name: str, seen=None) -> tuple[set, set]:
    """The ``#if`` and ``{{...}}`` names a shader and its includes use."""
    import re

    from ember.gpu.shaders import _read

    seen = set() if seen is None else seen
    if (package, name) in seen:
        return set(), set()
    seen.add((package, name))
    text = _read(package, name)
    flags = set(re.findall(r"^\s*#if\s+!?(\w+)", text, re.M))
    values = set(re.findall(r"\{\{\s*(\w+)\s*\}\}", text))
    for angle, quoted in re.findall(
        r'^\s*#include\s+(?:<([^>]+)>|"([^"]+)")', text, re.M
    ):
        sub = ("ember.shaders", angle) if angle else (package, quoted)
        f, v = _template_names(*sub, seen)
        flags |= f
        values |= v
    return flags, values


def _user_pass_sources() -> dict:
    """The shipped effects written as users' passes: (package, file) -> class.
    Their files are completed by ember's prelude, not by includes."""
    import dataclasses
    import importlib
    import inspect

    from ember.effects import EFFECTS
    from ember.frame.user import _ShaderPass

    found = {}
    for module_name in {target.partition(":")[0] for target in EFFECTS.values()}:
        module = importlib.import_module(module_name)
        for obj in vars(module).values():
            if (
                inspect.isclass(obj)
                and issubclass(obj, _ShaderPass)
                and dataclasses.is_dataclass(obj)
                and obj.__module__ == module_name
                and obj.wgsl
            ):
                found[(module_name, obj.wgsl)] = obj
    return found


@pytest.mark.parametrize(("package", "name"), sorted(set(_shipped())))
def test_every_shipped_shader_compiles(gpu, package, name):
    import itertools

    user_pass = _user_pass_sources().get((package, name))
    if user_pass is not None:
        from ember.frame.user import _prelude

        p = user_pass()
        prelude = _prelude(
            p.struct(), p.declared_inputs(), compute=p._compute, fmt="rgba16float"
        )
        gpu.device.create_shader_module(code=prelude + p._source()[1])
        return

    flags, values = _template_names(package, name)
    if values:
        pytest.skip(
            f"{name} needs template values {sorted(values)}; its path compiles it"
        )
    flags = sorted(flags)
    # A library that another file completes (it calls a function the including
    # shader chooses) says which with a "Completed by:" line.
    import re

    from ember.gpu.shaders import _read

    m = re.search(r"^// Completed by: (\S+)$", _read(package, name), re.M)
    tail = f"\n#include <{m[1]}>\n" if m else ""
    compiled = 0
    for combo in itertools.product((False, True), repeat=len(flags)):
        values = dict(zip(flags, combo, strict=True))
        try:
            if tail:
                code = compose(_read(package, name) + tail, values, package=package)
            else:
                code = load_wgsl(package, name, values)
        except ShaderError as exc:
            # A switch inside a dropped include (IBL_COMPENSATION without
            # IBL) is no variant of its own: composing refuses the value.
            if "not used by the shader" not in str(exc):
                raise
            continue
        gpu.device.create_shader_module(code=code)
        compiled += 1
    assert compiled
