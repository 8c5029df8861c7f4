"""TOML configs that mirror the settings dataclasses.

Top-level keys are :class:`~ember.View` fields; a table configures a nested
settings dataclass (``[shadows]`` for :class:`~ember.Shadows`) and ``false``
turns an optional feature off::

    path = "forward"
    exposure = 0.5

    [shadows]
    resolution = 4096
    distance = 80.0

Users' passes are ``[[pass]]`` tables, in order: ``wgsl`` (a file, relative to
the TOML file) or ``effect`` (a registered effect's name), ``after`` or
``before`` (a named point), ``params`` (a table of settings), ``inputs`` (for a
``wgsl`` pass; default ``["color"]``) and ``name``::

    [[pass]]
    wgsl = "vignette.wgsl"
    after = "tonemap"
    params = { strength = 0.4 }

Relative paths in the file (``lut``, a pass's ``wgsl``, bloom's ``kernel``)
are resolved next to it. Unknown keys, wrong types and values out of range are
errors that name the file and the key.
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from pathlib import Path

from .errors import InputError
from .effects.bloom import Bloom
from .effects.exposure import AutoExposure, Exposure
from .effects.fog import Fog
from .effects.grading import Grading, Lut3D
from .effects.tonemap import Tonemap
from .environment.settings import Environment
from .view import Clusters, Shadows, Tiles, View

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["load_view", "view_from_dict"]

#: Nested settings tables: View field -> dataclass.
# Names View's annotations use without importing them at run time.
_HINT_NAMES = {
    "Tonemap": Tonemap,
    "Bloom": Bloom,
    "AutoExposure": AutoExposure,
    "Exposure": Exposure,
    "Grading": Grading,
    "Lut3D": Lut3D,
    "Environment": Environment,
    "Fog": Fog,
}

#: Tables whose ``method`` key picks the settings class (``[ao] method =
#: "gtao"``, ``[aa] method = "taa"``, ``[fog] method = "height"``).
_METHOD_TABLES = ("ao", "aa", "fog")

_NESTED = {
    "shadows": Shadows,
    "tiles": Tiles,
    "clusters": Clusters,
    "auto_exposure": AutoExposure,
    "camera_exposure": Exposure,
    "bloom": Bloom,
    "grading": Grading,
    "environment": Environment,
}


#: Settings that name a file: taken relative to the TOML file.
_PATH_KEYS = {(View, "lut"), (Bloom, "kernel"), (Environment, "source")}


def _config_path(value: str, key: str, origin: str, base_dir: Path | None) -> Path:
    """A file a config names: relative to the config's folder; it must exist."""
    from .io import check_readable

    p = Path(value).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    try:
        return check_readable(p)
    except InputError as exc:
        raise InputError(f"{origin}: '{key}' = {value!r}: {exc}") from None


_PASS_KEYS = ("wgsl", "effect", "after", "before", "params", "inputs", "name")


def _pass_from_table(t, i: int, origin: str, base_dir: Path | None):
    """One users' pass from a ``[[pass]]`` table."""
    from .effects import effect_class
    from .frame.user import WgslPass

    where = f"pass[{i}]"
    if not isinstance(t, dict):
        raise InputError(f"{origin}: '{where}' must be a table ([[pass]])")
    for k in t:
        if k not in _PASS_KEYS:
            raise InputError(
                f"{origin}: unknown key '{where}.{k}' (known keys: "
                f"{', '.join(_PASS_KEYS)})"
            )
    if ("wgsl" in t) == ("effect" in t):
        raise InputError(f"{origin}: '{where}' needs exactly one of wgsl and effect")
    if ("after" in t) and ("before" in t):
        raise InputError(f"{origin}: '{where}' has both after and before")
    params = t.get("params", {})
    if not isinstance(params, dict):
        raise InputError(f"{origin}: '{where}.params' must be a table")
    for k in ("after", "before", "name", "wgsl", "effect"):
        if k in t and not isinstance(t[k], str):
            raise InputError(f"{origin}: '{where}.{k}' must be a string")
    try:
        if "effect" in t:
            if "inputs" in t:
                raise InputError(f"'{where}.inputs': an effect declares its own inputs")
            cls = effect_class(t["effect"])
            hints = typing.get_type_hints(cls)
            kwargs = {}
            for k, v in params.items():
                if (
                    hints.get(k) is float
                    and isinstance(v, int)
                    and not isinstance(v, bool)
                ):
                    v = float(v)
                if isinstance(v, list):
                    v = tuple(v)
                kwargs[k] = v
            known = {f.name for f in dataclasses.fields(cls)}
            for k in kwargs:
                if k not in known:
                    raise InputError(
                        f"'{where}.params.{k}': {cls.__name__} has no setting {k!r} "
                        f"(settings: {', '.join(sorted(known))})"
                    )
            effect = cls(**kwargs)
            if "after" in t or "before" in t or "name" in t:
                effect = effect.at(
                    after=t.get("after"), before=t.get("before"), name=t.get("name")
                )
            return effect
        path = _config_path(t["wgsl"], f"{where}.wgsl", origin, base_dir)
        inputs = t.get("inputs", ["color"])
        if not isinstance(inputs, list) or not all(isinstance(x, str) for x in inputs):
            raise InputError(f"'{where}.inputs' must be a list of names")
        at = (
            ("before", t["before"])
            if "before" in t
            else ("after", t.get("after", "tonemap"))
        )
        return WgslPass(
            path=str(path),
            params={
                k: (tuple(v) if isinstance(v, list) else v) for k, v in params.items()
            },
            at=at,
            input_names=tuple(inputs),
            label=t.get("name"),
        )
    except InputError as exc:
        msg = str(exc)
        raise InputError(
            msg if msg.startswith(f"{origin}: ") else f"{origin}: {where}: {msg}"
        ) from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{origin}: {where}: {exc}") from None


def _method_classes(key: str) -> dict:
    """The settings classes of the method tables (:data:`_METHOD_TABLES`)."""
    if key == "aa":
        from .aa import CLASSES

        return CLASSES
    if key == "fog":
        from .effects.fog import METHODS as FOG_METHODS

        return FOG_METHODS
    from .ao import METHODS

    return METHODS


def _ao_from_table(value, dotted: str, origin: str, key: str = "ao"):
    """``[ao]`` with ``method = "gtao"`` and that method's fields (``[aa]``
    with ``method = "taa"`` and ``[fog]`` with ``method = "height"`` alike),
    or false."""
    METHODS = _method_classes(key)

    if value is False:
        return None
    if not isinstance(value, dict):
        raise InputError(f"{origin}: '{dotted}' must be a table [{dotted}] or false")
    data = dict(value)
    method = data.pop("method", None)
    if method not in METHODS:
        raise InputError(
            f"{origin}: '{dotted}.method' must be one of {', '.join(METHODS)}, "
            f"got {method!r}"
        )
    return _build(METHODS[method], data, dotted, origin)


def _build(cls, data: dict, where: str, origin: str, base_dir: Path | None = None):
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    if cls is View and "pass" in data:
        data = dict(data)
        tables = data.pop("pass")
        if not isinstance(tables, list):
            raise InputError(f"{origin}: 'pass' must be [[pass]] tables")
        data["passes"] = tuple(
            _pass_from_table(t, i, origin, base_dir) for i, t in enumerate(tables)
        )
    for key, value in data.items():
        dotted = f"{where}.{key}" if where else key
        if cls is View and key in _METHOD_TABLES:
            kwargs[key] = _ao_from_table(value, dotted, origin, key)
            continue
        if cls is View and key == "tonemap" and isinstance(value, dict):
            kwargs[key] = _build(Tonemap, value, dotted, origin, base_dir)
            continue
        if (cls, key) in _PATH_KEYS and isinstance(value, str) and base_dir:
            kwargs[key] = str(_config_path(value, dotted, origin, base_dir))
            continue
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise InputError(f"{origin}: unknown key '{dotted}' (known keys: {known})")
        if key in _NESTED and cls is View:
            if value is False:
                kwargs[key] = None
                continue
            if value is True:
                kwargs[key] = _NESTED[key]()
                continue
            if not isinstance(value, dict):
                raise InputError(
                    f"{origin}: '{dotted}' must be a table [{dotted}] or false"
                )
            kwargs[key] = _build(_NESTED[key], value, dotted, origin, base_dir)
            continue
        hint = typing.get_type_hints(cls, localns=_HINT_NAMES).get(key)
        if (
            hint is not None
            and typing.get_origin(hint) is tuple
            and isinstance(value, list)
        ):
            value = tuple(value)
        if hint is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if hint is bool and not isinstance(value, bool):
            raise InputError(
                f"{origin}: '{dotted}' must be true or false, got {value!r}"
            )
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except InputError as exc:
        raise InputError(f"{origin}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise InputError(f"{origin}: {exc}") from None


def view_from_dict(
    data: dict,
    *,
    origin: str = "config",
    base: View | None = None,
    base_dir: Path | None = None,
) -> View:
    """A :class:`View` from a dict shaped like the TOML file (over ``base``);
    relative paths are resolved in ``base_dir`` when given."""
    if base is not None:
        merged = {}
        for f in dataclasses.fields(View):
            v = getattr(base, f.name)
            merged[f.name] = dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v
            if f.name in _METHOD_TABLES and v is not None:
                merged[f.name]["method"] = v.method
            if v is None and (f.name in _NESTED or f.name in _METHOD_TABLES):
                merged[f.name] = False
        for k, v in data.items():
            old = merged.get(k)
            if k in _METHOD_TABLES and isinstance(v, dict) and isinstance(old, dict):
                # another method starts from its own defaults
                if v.get("method", old["method"]) != old["method"]:
                    old = {}
            if isinstance(v, dict) and isinstance(old, dict):
                merged[k] = {**old, **v}
            else:
                merged[k] = v
        data = merged
    return _build(View, data, "", origin, base_dir)


def load_view(path, *, base: View | None = None) -> View:
    """Read a TOML config into a :class:`View`."""
    from .io import check_readable

    p = check_readable(path, "config file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: invalid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: not UTF-8 text ({exc.reason})") from None
    return view_from_dict(data, origin=str(p), base=base, base_dir=p.resolve().parent)
