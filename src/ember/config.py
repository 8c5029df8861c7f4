"""TOML configs that mirror the settings dataclasses.

Top-level keys are :class:`~ember.View` fields; a table configures a nested
settings dataclass (``[shadows]`` for :class:`~ember.Shadows`) and ``false``
turns an optional feature off::

    path = "forward"
    exposure = 0.5

    [shadows]
    resolution = 4096
    distance = 80.0

Unknown keys, wrong types and values out of range are errors that name the file
and the key.
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from pathlib import Path

from .errors import InputError
from .effects.bloom import Bloom
from .effects.exposure import AutoExposure, Exposure
from .effects.grading import Grading
from .effects.tonemap import Tonemap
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
}

_NESTED = {
    "shadows": Shadows,
    "tiles": Tiles,
    "clusters": Clusters,
    "auto_exposure": AutoExposure,
    "camera_exposure": Exposure,
    "bloom": Bloom,
    "grading": Grading,
}


def _build(cls, data: dict, where: str, origin: str):
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in data.items():
        dotted = f"{where}.{key}" if where else key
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
            kwargs[key] = _build(_NESTED[key], value, dotted, origin)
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
    data: dict, *, origin: str = "config", base: View | None = None
) -> View:
    """A :class:`View` from a dict shaped like the TOML file (over ``base``)."""
    if base is not None:
        merged = {}
        for f in dataclasses.fields(View):
            v = getattr(base, f.name)
            merged[f.name] = dataclasses.asdict(v) if dataclasses.is_dataclass(v) else v
            if v is None and f.name in _NESTED:
                merged[f.name] = False
        for k, v in data.items():
            if isinstance(v, dict) and isinstance(merged.get(k), dict):
                merged[k] = {**merged[k], **v}
            else:
                merged[k] = v
        data = merged
    return _build(View, data, "", origin)


def load_view(path, *, base: View | None = None) -> View:
    """Read a TOML config into a :class:`View`."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such config file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: invalid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: not UTF-8 text ({exc.reason})") from None
    return view_from_dict(data, origin=str(p), base=base)
