"""Passes users (and ember's own example effects) add to a frame.

An :class:`Effect` is a frozen settings dataclass with an ``add(f, color) ->
color`` method and a place in the frame (``after="tonemap"`` or
``before="bloom"``, one of :data:`~ember.frame.builder.POINTS`). Put instances
in ``View(passes=[...])``.

:class:`ScreenPass` writes ``add`` for you: name a WGSL file with a fragment
``fs_main`` and declare the settings as dataclass fields; ember packs the fields
into a ``params`` uniform (float -> f32, int -> i32, bool -> u32, 2/3/4-tuples
of floats -> vec2f/vec3f/vec4f, :data:`Color` -> vec3f), binds the inputs the
pass names (``color``, ``depth``, ``normals``, ``ao``, ``motion``, its own
``history``) and writes the result like its ``color`` input::

    @dataclass(frozen=True)
    class Vignette(ScreenPass):
        wgsl = "vignette.wgsl"
        after = "tonemap"
        strength: float = param(0.4, 0.0, 1.0)

:class:`ComputePass` does the same for a compute ``cs_main`` that writes
``output`` with ``textureStore``. :class:`WgslPass` is a ScreenPass made from a
file and a dict of parameters (what a TOML ``[[pass]]`` table gives).

A pass whose WGSL does not compile is reported with the user's file, line and
the compiler's message; by default the frame renders without it (a warning,
once), with ``strict`` it is an error.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import logging
import math
import numbers
import re
import typing
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..errors import InputError
from ..gpu.layout import Struct
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc

log = logging.getLogger("ember")

__all__ = [
    "INPUTS",
    "Color",
    "ComputePass",
    "Effect",
    "ScreenPass",
    "UserPassError",
    "WgslPass",
    "param",
]

#: What a user's pass may read, in binding order.
INPUTS = ("color", "depth", "normals", "ao", "motion", "history")

#: A linear RGB colour parameter (packed as a ``vec3f``).
Color = tuple[float, float, float]

_WGSL_TYPES = {float: "f32", int: "i32", bool: "u32"}

#: ``PassInfo`` of ``common/user_pass.wgsl``.
PASS_INFO = Struct(
    "PassInfo",
    [("size", "vec4f"), ("flags", "vec4u")],
    wgsl=("ember.shaders", "common/user_pass.wgsl"),
)


class UserPassError(InputError):
    """A user's pass does not compile or is declared wrongly."""


def param(default, lo: float | None = None, hi: float | None = None, doc: str = ""):
    """A settings field with an allowed range, checked when the pass is made:
    ``strength: float = param(0.4, 0.0, 1.0)``."""
    return dataclasses.field(default=default, metadata={"range": (lo, hi), "doc": doc})


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


class Effect:
    """Base of everything ``View(passes=[...])`` takes.

    Subclasses are frozen dataclasses of settings. Class attributes:

    ``after`` / ``before``
        The named point the pass sits at (set exactly one); default
        ``after = "tonemap"``.
    ``name``
        The pass's name in the frame graph (default: the class name in
        snake_case).

    and one method, ``add(f, color) -> color``, which adds the passes to the
    :class:`~ember.frame.FrameContext` and returns the new colour handle.
    """

    after: ClassVar[str | None] = "tonemap"
    before: ClassVar[str | None] = None

    @property
    def pass_name(self) -> str:
        """The name of the (first) pass in the frame graph."""
        own = self.__dict__.get("_name")
        if own is not None:
            return own
        return getattr(type(self), "name", None) or _snake(type(self).__name__)

    def at(
        self,
        *,
        after: str | None = None,
        before: str | None = None,
        name: str | None = None,
    ):
        """A copy of this effect placed ``after`` or ``before`` another point,
        or under another pass ``name`` (two of one effect in a frame need two
        names): ``Vignette(strength=0.4).at(after="bloom")``."""
        import copy

        if after is not None and before is not None:
            raise InputError(
                f"{type(self).__name__}.at: give after or before, not both"
            )
        out = copy.copy(self)
        if after is not None or before is not None:
            object.__setattr__(
                out,
                "_at",
                ("after", after) if after is not None else ("before", before),
            )
        if name is not None:
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
                raise InputError(
                    f"{type(self).__name__}.at: name {name!r} is not a name"
                )
            object.__setattr__(out, "_name", name)
        return out

    def placement(self) -> tuple[str, str]:
        """``("after" | "before", point)``."""
        own = self.__dict__.get("_at")
        if own is not None:
            return own
        after, before = self.after, self.before
        if (after is None) == (before is None):
            raise InputError(
                f"{type(self).__name__}: set exactly one of 'after' and 'before' "
                f"(got after={after!r}, before={before!r})"
            )
        return ("after", after) if after is not None else ("before", before)

    def add(self, f, color):  # pragma: no cover - the interface
        raise NotImplementedError(f"{type(self).__name__}.add(f, color)")

    def check(self) -> None:
        """Validate the settings fields (finite numbers, declared ranges)."""
        if not dataclasses.is_dataclass(self):
            raise InputError(f"{type(self).__name__} must be a dataclass")
        hints = typing.get_type_hints(type(self))
        for fld in dataclasses.fields(self):
            _check_field(
                type(self).__name__, fld, hints.get(fld.name), getattr(self, fld.name)
            )

    def __post_init__(self) -> None:
        self.check()


def _check_field(owner: str, fld, hint, value) -> None:
    where = f"{owner}.{fld.name}"
    wgsl = _wgsl_type(hint)
    if wgsl is None:
        return
    if wgsl in ("f32", "i32"):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise InputError(f"{where} must be a number, got {value!r}")
        if wgsl == "i32" and not float(value).is_integer():
            raise InputError(f"{where} must be an integer, got {value!r}")
        if not math.isfinite(value):
            raise InputError(f"{where} must be finite, got {value!r}")
        lo, hi = fld.metadata.get("range", (None, None))
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            raise InputError(f"{where} must be in [{lo}, {hi}], got {value}")
    elif wgsl == "u32":
        if not isinstance(value, (bool, np.bool_)):
            raise InputError(f"{where} must be True or False, got {value!r}")
    else:
        n = int(wgsl[3])
        try:
            items = [float(v) for v in value]
        except (TypeError, ValueError):
            raise InputError(f"{where} must be {n} numbers, got {value!r}") from None
        if len(items) != n or not all(math.isfinite(v) for v in items):
            raise InputError(f"{where} must be {n} finite numbers, got {value!r}")
        lo, hi = fld.metadata.get("range", (None, None))
        for v in items:
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                raise InputError(f"{where} values must be in [{lo}, {hi}], got {value}")


def _wgsl_type(hint) -> str | None:
    if hint in _WGSL_TYPES:
        return _WGSL_TYPES[hint]
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        if 2 <= len(args) <= 4 and all(a in (float, int) for a in args):
            return f"vec{len(args)}f"
    return None


def params_struct(cls) -> Struct:
    """The ``Params`` uniform struct of a settings dataclass: one member per
    field of a supported type, in field order."""
    hints = typing.get_type_hints(cls)
    members = []
    for fld in dataclasses.fields(cls):
        t = _wgsl_type(hints.get(fld.name))
        if t is None:
            raise InputError(
                f"{cls.__name__}.{fld.name}: type {hints.get(fld.name)!r} cannot be a "
                "shader parameter (use float, int, bool or a 2/3/4-tuple of floats)"
            )
        members.append((fld.name, t))
    if not members:
        members = [("unused", "f32")]
    return Struct("Params", members)


def pack_params(struct: Struct, values: dict) -> np.ndarray:
    """One ``Params`` record from field values."""
    rec = struct.array(1)
    for name, v in values.items():
        if struct[name].type == "u32":
            v = int(bool(v))
        rec[name] = v
    return rec


# -- the shader ---------------------------------------------------------------------


def _prelude(struct: Struct, inputs: tuple[str, ...], *, compute: bool, fmt: str):
    values = {
        "PARAMS": struct.wgsl(),
        "FRAGMENT": not compute,
        "COMPUTE": compute,
        "COLOR": "color" in inputs,
        "DEPTH": "depth" in inputs,
        "NORMALS": "normals" in inputs,
        "AO": "ao" in inputs,
        "MOTION": "motion" in inputs,
        "HISTORY": "history" in inputs,
    }
    if compute:
        values["OUTPUT_FORMAT"] = fmt
    return load_wgsl("ember.shaders", "common/user_pass.wgsl", values)


_LOCATION = re.compile(r"wgsl:(\d+):(\d+)")

#: Names the prelude defines only when the pass declares an input.
_HELPERS = {
    **dict.fromkeys(("color", "sample_color", "load_color"), "color"),
    **dict.fromkeys(("depth", "load_depth", "linear_depth"), "depth"),
    **dict.fromkeys(("normals", "load_normal"), "normals"),
    **dict.fromkeys(("ao", "sample_ao"), "ao"),
    **dict.fromkeys(("motion", "load_motion"), "motion"),
    **dict.fromkeys(("history", "sample_history"), "history"),
}


def _explain(message: str, source: str, prelude_lines: int) -> str:
    """The compiler's (or pipeline validation's) message on one line, starting
    with the user's ``file:line:column`` (or ember's prelude)."""

    def where(line: int, col: int) -> str:
        if line > prelude_lines:
            return f"{source}:{line - prelude_lines}:{col}"
        return f"<ember prelude of {source}>:{line}:{col}"

    lines = [ln.strip() for ln in message.splitlines() if ln.strip()]
    body = [
        ln
        for ln in lines
        if not ln.startswith(("Validation Error", "Caused by", "In wgpu"))
        and not re.match(r"^[┌│|^\d\s]", ln)
    ]
    m = _LOCATION.search(message)
    if m:
        head = next((ln for ln in body if "error" in ln), body[0] if body else "")
        head = re.sub(r"^Shader '[^']*' (parsing |validation )?error:\s*", "", head)
        missing = re.search(r"identifier: `(\w+)`", head)
        if missing and missing[1] in _HELPERS:
            head += f" (declare {_HELPERS[missing[1]]!r} in the pass's inputs)"
        return f"{where(int(m[1]), int(m[2]))}: {head or 'compile error'}"
    detail = "; ".join(body[-2:]) if body else "does not build"
    return f"{source}: {detail}"


class _ShaderPass(Effect):
    """What ScreenPass and ComputePass share: the file, inputs and packing."""

    wgsl: ClassVar[str] = ""
    inputs: ClassVar[tuple[str, ...]] = ("color",)
    #: Output format; None writes the colour input's format.
    output_format: ClassVar[str | None] = None
    _compute: ClassVar[bool] = False

    def add(self, f, color):
        d = f.desc(color)
        fmt = self.output_format or d.format
        self._check_format(fmt)
        out_desc = TextureDesc(width=d.width, height=d.height, format=fmt)
        filterable = self._filterable(f, color)
        pipe = self.build(f, fmt, filterable)
        history = None
        if "history" in self.declared_inputs():
            history = f.history.import_texture(
                f.graph, f"pass-{self.pass_name}", out_desc
            )
        bindings = self._bindings(f, color, out_desc, history, filterable)
        out = self._add_pass(f, pipe, out_desc, bindings)
        if history is not None:
            out = _keep_history(f, self.pass_name, out, history)
        return out

    def _check_format(self, fmt: str) -> None:
        """Raise :class:`UserPassError` if the pass cannot write ``fmt``."""

    def _add_pass(self, f, pipe, out_desc, bindings):  # pragma: no cover
        raise NotImplementedError

    def wgsl_path(self) -> Path:
        """The WGSL file: ``wgsl`` relative to the file defining the class (the
        working directory for a class defined at a prompt or in a notebook)."""
        p = Path(self.wgsl)
        if not self.wgsl:
            raise UserPassError(f"{type(self).__name__}: no 'wgsl' file named")
        if not p.is_absolute():
            try:
                here = Path(inspect.getfile(type(self))).resolve().parent
            except (TypeError, OSError):  # defined in a notebook or a prompt
                here = Path.cwd()
            p = here / p
        return p

    def declared_inputs(self) -> tuple[str, ...]:
        ins = tuple(self.inputs)
        for name in ins:
            if name not in INPUTS:
                raise UserPassError(
                    f"{type(self).__name__}: unknown input {name!r} "
                    f"(choose from {', '.join(INPUTS)})"
                )
        return ins

    def struct(self) -> Struct:
        return params_struct(type(self))

    def values(self) -> dict:
        return {fl.name: getattr(self, fl.name) for fl in dataclasses.fields(self)}

    def _source(self) -> tuple[str, str]:
        p = self.wgsl_path()
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise UserPassError(
                f"{type(self).__name__}: WGSL file {p} not found"
            ) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise UserPassError(f"{p}: cannot read ({exc})") from None
        return str(p), text

    def _layout(self, f, filterable: bool):
        """The explicit bind group layout of the prelude's bindings (so that
        bindings the user's code does not use still match)."""
        import wgpu

        stage = wgpu.ShaderStage.COMPUTE if self._compute else wgpu.ShaderStage.FRAGMENT
        sample = "float" if filterable else "unfilterable-float"
        entries = [
            {"binding": b, "visibility": stage, "buffer": {"type": "uniform"}}
            for b in (0, 1, 2)
        ]
        entries.append(
            {
                "binding": 3,
                "visibility": stage,
                "sampler": {"type": "filtering" if filterable else "non-filtering"},
            }
        )
        inputs = self.declared_inputs()
        for i, name in enumerate(INPUTS):
            if name in inputs:
                t = {"sample_type": "depth" if name == "depth" else sample}
                entries.append({"binding": 4 + i, "visibility": stage, "texture": t})
        if self._compute:
            entries.append(
                {
                    "binding": 10,
                    "visibility": stage,
                    "storage_texture": {"access": "write-only", "format": self._fmt},
                }
            )
        return f.device.create_bind_group_layout(label=self.pass_name, entries=entries)

    def build(self, f, fmt: str, filterable: bool = True):
        """The pass's pipeline (cached per source and format); raises
        :class:`UserPassError` with the user's file and line when the WGSL
        does not compile."""
        source, text = self._source()
        inputs = self.declared_inputs()
        struct = self.struct()
        prelude = _prelude(struct, inputs, compute=self._compute, fmt=fmt)
        code = prelude + text
        digest = hashlib.sha1(code.encode()).hexdigest()
        key = ("user-pass", digest, fmt, self._compute, filterable)
        cached = f.cache.lookup(key)
        if cached is not None:
            return cached
        failed = f.services.failed_passes.get(key)
        if failed is not None:
            raise UserPassError(failed)
        prelude_lines = prelude.count("\n")
        object.__setattr__(self, "_fmt", fmt)
        try:
            mod = f.device.create_shader_module(label=source, code=code)
            layout = f.device.create_pipeline_layout(
                label=self.pass_name, bind_group_layouts=[self._layout(f, filterable)]
            )
            if self._compute:
                pipe = f.device.create_compute_pipeline(
                    label=self.pass_name,
                    layout=layout,
                    compute={"module": mod, "entry_point": "cs_main"},
                )
            else:
                pipe = f.device.create_render_pipeline(
                    label=self.pass_name,
                    layout=layout,
                    vertex={
                        "module": mod,
                        "entry_point": "vs_fullscreen",
                        "buffers": [],
                    },
                    primitive={"topology": "triangle-list"},
                    fragment={
                        "module": mod,
                        "entry_point": "fs_main",
                        "targets": [{"format": fmt}],
                    },
                )
        except Exception as exc:  # the compiler's or the validation's message
            msg = _explain(str(exc), source, prelude_lines)
            f.services.failed_passes[key] = msg
            raise UserPassError(msg) from None
        f.cache.get(key, lambda: pipe)
        return pipe

    def _filterable(self, f, color) -> bool:
        """Whether every input can be sampled with a filtering sampler (32-bit
        float textures need the device's float32-filterable)."""
        if "float32-filterable" in f.gpu.features:
            return True
        r = f.resources
        fmts = [f.desc(color).format]
        for name, h in (("normals", r.normals), ("motion", r.motion), ("ao", r.ao)):
            if name in self.declared_inputs() and h is not None:
                fmts.append(f.desc(h).format)
        return not any("32float" in x for x in fmts)

    def _bindings(self, f, color, out_desc, history, filterable=True) -> dict:
        r = f.resources
        inputs = self.declared_inputs()
        info = PASS_INFO.pack(
            size=(
                out_desc.width,
                out_desc.height,
                1.0 / out_desc.width,
                1.0 / out_desc.height,
            ),
            flags=(int(history is not None and history[1].valid), 0, 0, 0),
        )
        b: dict[int, Any] = {
            0: f.frame_uniforms,
            1: pack_params(self.struct(), self.values()),
            2: info,
            3: f.sampler("linear" if filterable else "nearest"),
        }
        sources = {
            "color": color,
            "depth": r.depth,
            "normals": r.normals,
            "ao": r.ao,
            "motion": r.motion,
            "history": history[0] if history is not None else None,
        }
        for i, name in enumerate(INPUTS):
            if name in inputs:
                h = sources[name]
                if h is None:
                    raise UserPassError(
                        f"{type(self).__name__}: input {name!r} is not available "
                        "at this point of the frame (or in this frame)"
                    )
                b[4 + i] = h
        return b


class ScreenPass(_ShaderPass):
    """A full-screen fragment pass from a WGSL file (see the module docs).

    The file defines ``fn fs_main(in: FullscreenOut) -> @location(0) vec4f``;
    ``in.uv`` is the pixel's uv (0, 0 top left), ``in.position.xy`` its pixel
    centre. Class attributes: ``wgsl`` (path, relative to the module of the
    class), ``inputs`` (default ``("color",)``), ``after``/``before``.
    """

    def _add_pass(self, f, pipe, out_desc, bindings):
        from .passes import add_fullscreen_pass

        return add_fullscreen_pass(
            f, self.pass_name, pipeline=pipe, output=out_desc, bindings=bindings
        )


class ComputePass(_ShaderPass):
    """A compute pass from a WGSL file: ``@compute @workgroup_size(8, 8) fn
    cs_main(@builtin(global_invocation_id) id: vec3u)`` writing ``output``
    (a storage texture the size and format of ``color``) with
    ``textureStore``. Dispatched in 8x8 groups over the output."""

    _compute: ClassVar[bool] = True

    def _check_format(self, fmt: str) -> None:
        if fmt.endswith("-srgb"):
            raise UserPassError(
                f"{type(self).__name__}: {fmt} cannot be a storage texture"
            )

    def _add_pass(self, f, pipe, out_desc, bindings):
        from .passes import add_compute_pass

        return add_compute_pass(
            f,
            self.pass_name,
            pipeline=pipe,
            outputs={10: out_desc},
            output_names={10: self.pass_name},
            bindings=bindings,
            workgroups=lambda desc: ((desc.width + 7) // 8, (desc.height + 7) // 8, 1),
        )


def _keep_history(f, name: str, out, history):
    """Copy ``out`` into the pass's history texture after the pass; returns
    ``out`` (the copy is a root of the graph)."""
    h, hist = history

    def setup(b):
        b.read(out, "copy_src")
        return b.write(h, "copy_dst")

    def execute(ctx, dst):
        d = ctx.desc(out)
        ctx.encoder.copy_texture_to_texture(
            {"texture": ctx.texture(out)},
            {"texture": ctx.texture(dst)},
            (d.width, d.height, 1),
        )
        hist.valid = True

    f.add_pass(f"{name}_history", setup, execute, kind="transfer")
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class WgslPass(ScreenPass):
    """A :class:`ScreenPass` made from a WGSL file and a dict of parameters
    (each a number, packed as ``f32`` however it is written; a boolean, packed
    as ``u32``; or a list of 2-4 numbers, a ``vec2f``-``vec4f``), as a TOML
    ``[[pass]]`` table gives them.

    Attributes
    ----------
    path
        The WGSL file.
    params
        Parameter values by name, packed in the order given.
    at
        ``("after" | "before", point)``.
    input_names
        The inputs it reads (default color only).
    label
        The pass's name (default: the file's stem).
    """

    path: str = ""
    params: dict = dataclasses.field(default_factory=dict)
    at: tuple[str, str] = ("after", "tonemap")
    input_names: tuple[str, ...] = ("color",)
    label: str | None = None

    def check(self) -> None:
        for k, v in self.params.items():
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", str(k)):
                raise InputError(
                    f"pass {self.path}: parameter name {k!r} is not a WGSL name"
                )
            ok = isinstance(v, (bool, int, float)) or (
                isinstance(v, (list, tuple))
                and 2 <= len(v) <= 4
                and all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
                )
            )
            if not ok:
                raise InputError(
                    f"pass {self.path}: parameter {k!r} must be a number, a boolean "
                    f"or 2-4 numbers, got {v!r}"
                )
            vals = v if isinstance(v, (list, tuple)) else [v]
            if not all(math.isfinite(float(x)) for x in vals):
                raise InputError(f"pass {self.path}: parameter {k!r} must be finite")
        if self.at[0] not in ("after", "before"):
            raise InputError(f"pass {self.path}: placement {self.at!r}")

    @property
    def pass_name(self) -> str:
        return self.label or Path(self.path).stem.replace("-", "_") or "wgsl_pass"

    def placement(self) -> tuple[str, str]:
        return self.at

    def wgsl_path(self) -> Path:
        return Path(self.path)

    def declared_inputs(self) -> tuple[str, ...]:
        for name in self.input_names:
            if name not in INPUTS:
                raise UserPassError(
                    f"pass {self.path}: unknown input {name!r} "
                    f"(choose from {', '.join(INPUTS)})"
                )
        return tuple(self.input_names)

    def struct(self) -> Struct:
        members = []
        for k, v in self.params.items():
            # Numbers are f32 whether written 2 or 2.0 (convert in WGSL for an
            # integer); booleans are u32.
            if isinstance(v, bool):
                t = "u32"
            elif isinstance(v, (int, float)):
                t = "f32"
            else:
                t = f"vec{len(v)}f"
            members.append((k, t))
        return Struct("Params", members or [("unused", "f32")])

    def values(self) -> dict:
        return dict(self.params)
