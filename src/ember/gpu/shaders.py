"""WGSL loading and composition: the one mechanism every shader goes through.

A shader source is a ``.wgsl`` file inside an ember package, read with
``importlib.resources``. Three directives compose it, and nothing else:

``#include <common/brdf.wgsl>``
    Shared WGSL from ``ember/shaders/``. ``#include "other.wgsl"`` is relative
    to the including file's own package. Each file is included once.
``{{NAME}}``
    A template value (a number, a format, a workgroup size), substituted as text.
``#if NAME`` / ``#else`` / ``#endif``
    Keeps or drops lines by a boolean template value (pipeline variants).

Composition is strict: a ``{{NAME}}`` or ``#if NAME`` without a value, or a
value that nothing uses, raises :class:`ShaderError` naming the file and name.
"""

from __future__ import annotations

import re
from functools import lru_cache
from importlib import resources

from ..errors import EmberError

__all__ = ["ShaderError", "compose", "load_wgsl"]

_INCLUDE = re.compile(r'^\s*#include\s+(?:<([^>]+)>|"([^"]+)")\s*$')
_IF = re.compile(r"^\s*#if\s+(!?)([A-Za-z_][A-Za-z0-9_]*)\s*$")
_ELSE = re.compile(r"^\s*#else\s*$")
_ENDIF = re.compile(r"^\s*#endif\s*$")
_VALUE = re.compile(r"\{\{\s*([A-Za-z_][A-Za-z0-9_]*)\s*\}\}")

_SHARED_PACKAGE = "ember.shaders"


class ShaderError(EmberError):
    """A WGSL source could not be composed or compiled."""


@lru_cache(maxsize=None)
def _read(package: str, name: str) -> str:
    try:
        return resources.files(package).joinpath(name).read_text(encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError) as exc:
        raise ShaderError(f"WGSL file {package}:{name} not found") from exc


def _resolve(
    ref_angle: str | None, ref_quote: str | None, package: str
) -> tuple[str, str]:
    if ref_angle is not None:
        return _SHARED_PACKAGE, ref_angle
    return package, ref_quote  # type: ignore[return-value]


def compose(
    source: str,
    values: dict[str, object] | None = None,
    *,
    origin: str = "<inline>",
    package: str = _SHARED_PACKAGE,
) -> str:
    """Compose WGSL text: expand includes, conditionals and template values.

    Parameters
    ----------
    source
        WGSL text with directives.
    values
        Template values; booleans drive ``#if``, anything else is substituted
        with ``str()`` (``True``/``False`` substitute as ``true``/``false``).
    origin
        Name of the source for messages.
    package
        Package that quoted includes are relative to.

    Returns
    -------
    str
        Plain WGSL.
    """
    values = dict(values or {})
    used: set[str] = set()
    seen: set[tuple[str, str]] = set()
    out: list[str] = []

    def expand(text: str, where: str, pkg: str) -> None:
        stack: list[bool] = []  # is the current branch live?
        for lineno, line in enumerate(text.splitlines(), 1):
            live = all(stack)
            m = _IF.match(line)
            if m:
                neg, name = m.groups()
                if name not in values:
                    raise ShaderError(
                        f"{where}:{lineno}: '#if {name}' has no template value"
                    )
                used.add(name)
                stack.append(bool(values[name]) != bool(neg))
                continue
            if _ELSE.match(line):
                if not stack:
                    raise ShaderError(f"{where}:{lineno}: '#else' without '#if'")
                stack[-1] = not stack[-1]
                continue
            if _ENDIF.match(line):
                if not stack:
                    raise ShaderError(f"{where}:{lineno}: '#endif' without '#if'")
                stack.pop()
                continue
            if not live:
                continue
            m = _INCLUDE.match(line)
            if m:
                ipkg, iname = _resolve(m.group(1), m.group(2), pkg)
                key = (ipkg, iname)
                if key in seen:
                    continue
                seen.add(key)
                expand(_read(ipkg, iname), f"{ipkg}:{iname}", ipkg)
                continue

            def sub_value(mv: re.Match, _where=where, _lineno=lineno) -> str:
                name = mv.group(1)
                if name not in values:
                    raise ShaderError(
                        f"{_where}:{_lineno}: template value {{{{{name}}}}} is unset"
                    )
                used.add(name)
                v = values[name]
                if isinstance(v, bool):
                    return "true" if v else "false"
                return str(v)

            out.append(_VALUE.sub(sub_value, line))
        if stack:
            raise ShaderError(f"{where}: '#if' without '#endif'")

    expand(source, origin, package)
    unused = sorted(set(values) - used)
    if unused:
        raise ShaderError(f"{origin}: template values not used by the shader: {unused}")
    return "\n".join(out) + "\n"


def load_wgsl(package: str, name: str, values: dict[str, object] | None = None) -> str:
    """Read ``name`` from ``package`` and compose it (see :func:`compose`)."""
    return compose(
        _read(package, name), values, origin=f"{package}:{name}", package=package
    )
