"""GPU struct layouts from one declaration.

A :class:`Struct` lists a WGSL struct's members by name and WGSL type. From
that one list it computes the byte layout by WGSL's alignment rules (WGSL
specification, "Memory Layout"), packs values into the bytes a buffer holds
(through a numpy structured dtype, so packing costs a few numpy assignments),
writes the WGSL declaration when a shader needs it generated (users' passes),
and checks itself against a struct that a ``.wgsl`` file spells out by hand::

    LIGHT = Struct("Light", [("position_range", "vec4f"), ("color_kind", "vec4f")])
    data = LIGHT.array(3)                 # numpy records laid out as WGSL sees them
    data["position_range"][0] = (1, 2, 3, 0.5)
    queue.write_buffer(buffer, 0, data)

Matrices are column-major in WGSL: assigning ``M.T`` to a ``mat4x4f`` member
stores the columns of ``M``. :meth:`Struct.set_matrix` does that, and pads a
``mat3x3f``'s columns to 16 bytes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import EmberError

__all__ = [
    "DECLARED",
    "LayoutError",
    "Member",
    "Struct",
    "StructWriter",
    "wgsl_structs",
]

#: Every :class:`Struct` declared with ``wgsl=(package, file)``: the WGSL file
#: that spells it out too. A test checks each against its file.
DECLARED: list[Struct] = []


class LayoutError(EmberError):
    """A struct declaration is invalid or does not match its WGSL twin."""


# (numpy base type, components, alignment, size) of WGSL's host-shareable types.
_SCALARS = {"f32": "<f4", "u32": "<u4", "i32": "<i4"}
_SUFFIX = {"f": "f32", "u": "u32", "i": "i32"}


def _normalize(t: str) -> str:
    """``vec4<f32>`` -> ``vec4f``; ``mat4x4<f32>`` -> ``mat4x4f``; spaces removed."""
    t = re.sub(r"\s+", "", t)
    t = re.sub(r"^(vec[234])<(f32|u32|i32)>$", lambda m: m[1] + m[2][0], t)
    t = re.sub(r"^(mat[234]x[234])<f32>$", r"\1f", t)
    return t


@dataclass(frozen=True)
class _TypeInfo:
    base: str  # numpy scalar code
    shape: tuple[int, ...]  # numpy sub-array shape as stored (padded)
    align: int
    size: int
    array_stride: int = 0


def _type_info(t: str, uniform: bool = True) -> _TypeInfo:
    t = _normalize(t)
    if t in _SCALARS:
        return _TypeInfo(_SCALARS[t], (), 4, 4)
    m = re.fullmatch(r"vec([234])([fui])", t)
    if m:
        n = int(m[1])
        align = {2: 8, 3: 16, 4: 16}[n]
        return _TypeInfo(_SCALARS[_SUFFIX[m[2]]], (n,), align, 4 * n)
    m = re.fullmatch(r"mat([234])x([234])f", t)
    if m:
        cols, rows = int(m[1]), int(m[2])
        col_align = {2: 8, 3: 16, 4: 16}[rows]
        # Columns are vecR, stored padded to their alignment.
        return _TypeInfo("<f4", (cols, col_align // 4), col_align, cols * col_align)
    m = re.fullmatch(r"array<(.+),(\d+)u?>", t)
    if m:
        el = _type_info(m[1], uniform)
        n = int(m[2])
        stride = -(-el.size // el.align) * el.align
        if uniform and stride % 16:
            raise LayoutError(
                f"{t}: a uniform array needs a 16-byte element stride, "
                f"{m[1]} has {stride}"
            )
        shape = el.shape
        if stride != el.size:  # vec3 elements: stored padded to vec4
            shape = (*shape[:-1], stride // 4)
        return _TypeInfo(el.base, (n, *shape), el.align, n * stride, stride)
    raise LayoutError(f"unsupported WGSL type {t!r}")


@dataclass(frozen=True)
class Member:
    """One member of a :class:`Struct`: its name, WGSL type and byte offset."""

    name: str
    type: str
    offset: int
    size: int
    align: int


class Struct:
    """A WGSL struct declared once in Python.

    Parameters
    ----------
    name
        The WGSL struct name.
    members
        ``(name, wgsl_type)`` pairs in order. Types: ``f32``, ``u32``, ``i32``,
        ``vec2/3/4`` of them (``vec4f``, ``vec4<u32>``, ...), ``mat3x3f``,
        ``mat4x4f`` and ``array<T, N>`` of 16-byte elements.
    uniform
        Whether the struct is used in the uniform address space, where arrays
        need a 16-byte element stride.
    wgsl
        ``(package, file)`` of a WGSL file that declares the same struct by
        hand; it is then listed in :data:`DECLARED` and checked by the tests.

    Raises
    ------
    LayoutError
        For an unknown type or a repeated member name.
    """

    def __init__(
        self,
        name: str,
        members: list[tuple[str, str]],
        *,
        uniform: bool = True,
        wgsl: tuple[str, str] | None = None,
    ) -> None:
        self.name = name
        self.uniform = uniform
        self.declared_in = wgsl
        seen: set[str] = set()
        out: list[Member] = []
        names, formats, offsets = [], [], []
        offset = 0
        align = 4
        for mname, mtype in members:
            if mname in seen:
                raise LayoutError(f"struct {name}: member {mname!r} declared twice")
            seen.add(mname)
            info = _type_info(mtype, uniform)
            offset = -(-offset // info.align) * info.align
            out.append(Member(mname, _normalize(mtype), offset, info.size, info.align))
            names.append(mname)
            formats.append((info.base, info.shape) if info.shape else info.base)
            offsets.append(offset)
            offset += info.size
            align = max(align, info.align)
        self.align = align
        self.size = -(-offset // align) * align if out else 0
        self.members = tuple(out)
        self.dtype = np.dtype(
            {
                "names": names,
                "formats": formats,
                "offsets": offsets,
                "itemsize": max(self.size, 1),
            }
        )
        if wgsl is not None:
            DECLARED.append(self)

    def __repr__(self) -> str:
        return f"Struct({self.name!r}, {len(self.members)} members, {self.size} B)"

    def __getitem__(self, name: str) -> Member:
        for m in self.members:
            if m.name == name:
                return m
        raise KeyError(f"struct {self.name} has no member {name!r}")

    @property
    def names(self) -> tuple[str, ...]:
        """Member names in order."""
        return tuple(m.name for m in self.members)

    # -- values ----------------------------------------------------------------

    def array(self, n: int = 1) -> np.ndarray:
        """``n`` zeroed records, laid out as a WGSL ``array<name>`` (stride
        :attr:`size`); index a member by name (``a["view"]``)."""
        return np.zeros(max(int(n), 0), self.dtype)

    def zeros(self) -> np.ndarray:
        """One zeroed record (a 0-d view of :meth:`array`)."""
        return self.array(1)[0]

    def pack(self, **values) -> np.ndarray:
        """One record with the named members set; the rest are zero.

        Matrices are given as 4x4 (or 3x3) numpy matrices in the usual row-major
        mathematical layout and stored column-major.
        """
        rec = self.array(1)
        for k, v in values.items():
            m = self[k]
            if m.type.startswith("mat"):
                self.set_matrix(rec, k, v)
            else:
                rec[k] = v
        return rec

    def set_matrix(self, records: np.ndarray, name: str, matrix, index=...) -> None:
        """Store ``matrix`` (rows, columns as usual) column-major in ``name``."""
        m = np.asarray(matrix, np.float64)
        dst = records[name]
        cols = m.shape[-1]
        mt = np.swapaxes(m, -1, -2)
        if index is ...:
            dst[..., :cols, : mt.shape[-1]] = mt
        else:
            dst[index, :cols, : mt.shape[-1]] = mt

    def writer(self) -> StructWriter:
        """A reusable record with its members' views cached, for blocks packed
        every frame (see :class:`StructWriter`)."""
        return StructWriter(self)

    @staticmethod
    def as_bytes(records: np.ndarray) -> np.ndarray:
        """The raw bytes of ``records`` as a uint8 array (for ``write_buffer``)."""
        return np.ascontiguousarray(records).view(np.uint8).reshape(-1)

    # -- WGSL ----------------------------------------------------------------------

    def wgsl(self) -> str:
        """The WGSL declaration of the struct."""
        body = "".join(f"    {m.name}: {m.type},\n" for m in self.members)
        return f"struct {self.name} {{\n{body}}};\n"

    @classmethod
    def from_wgsl(cls, source: str, name: str, *, uniform: bool = True) -> Struct:
        """Parse struct ``name`` out of WGSL ``source`` (comments allowed).

        Raises
        ------
        LayoutError
            When the source has no such struct, or it uses attributes
            (``@align``, ``@size``) or types this module does not model.
        """
        structs = wgsl_structs(source)
        if name not in structs:
            raise LayoutError(f"WGSL source has no struct {name}")
        return cls(name, structs[name], uniform=uniform)

    def check_wgsl(self, source: str, *, origin: str = "WGSL") -> None:
        """Raise :class:`LayoutError` unless ``source`` declares this struct with
        the same members, types, offsets and size."""
        other = Struct.from_wgsl(source, self.name, uniform=self.uniform)
        mine = [(m.name, m.type, m.offset) for m in self.members]
        theirs = [(m.name, m.type, m.offset) for m in other.members]
        if mine != theirs or self.size != other.size:
            lines = [f"{origin}: struct {self.name} does not match its declaration:"]
            for i in range(max(len(mine), len(theirs))):
                a = mine[i] if i < len(mine) else None
                b = theirs[i] if i < len(theirs) else None
                if a != b:
                    lines.append(f"  member {i}: Python {a}, WGSL {b}")
            lines.append(f"  size: Python {self.size}, WGSL {other.size}")
            raise LayoutError("\n".join(lines))


class StructWriter:
    """One record of a :class:`Struct` that is filled again and again.

    ``w["camera_pos"] = (x, y, z, e)`` writes a member in place;
    ``w.matrix("view", m)`` stores a matrix column-major; ``w.record`` is the
    record to upload. Members not written keep their last value (call
    :meth:`clear` to zero them).
    """

    __slots__ = ("_bytes", "_views", "record", "struct")

    def __init__(self, struct: Struct) -> None:
        self.struct = struct
        self.record = struct.array(1)
        self._bytes = self.record.view(np.uint8)
        self._views = {m.name: self.record[m.name][0] for m in struct.members}

    def __setitem__(self, name: str, value) -> None:
        self._views[name][...] = value

    def __getitem__(self, name: str) -> np.ndarray:
        return self._views[name]

    def matrix(self, name: str, m: np.ndarray) -> None:
        """Store ``m`` (rows, columns as usual) column-major."""
        v = self._views[name]
        v[:, : m.shape[0]] = m.T

    def clear(self) -> None:
        """Zero every member."""
        self._bytes.fill(0)


_COMMENT = re.compile(r"//[^\n]*|/\*.*?\*/", re.S)
_STRUCT = re.compile(r"\bstruct\s+([A-Za-z_]\w*)\s*\{(.*?)\}", re.S)


def wgsl_structs(source: str) -> dict[str, list[tuple[str, str]]]:
    """Every struct of a WGSL source as ``{name: [(member, type), ...]}``.

    Members with attributes other than builtins/locations (``@align``,
    ``@size``) are refused, since they change the layout.
    """
    text = _COMMENT.sub("", source)
    out: dict[str, list[tuple[str, str]]] = {}
    for sm in _STRUCT.finditer(text):
        members = []
        body = sm[2]
        # Split on commas that are not inside <...>.
        depth = 0
        cur = ""
        parts = []
        for ch in body:
            if ch == "<":
                depth += 1
            elif ch == ">":
                depth -= 1
            if ch == "," and depth == 0:
                parts.append(cur)
                cur = ""
            else:
                cur += ch
        parts.append(cur)
        for part in parts:
            part = part.strip()
            if not part:
                continue
            if re.search(r"@(align|size)\b", part):
                raise LayoutError(
                    f"struct {sm[1]}: member {part!r} uses @align/@size, which "
                    "this layout does not model"
                )
            part = re.sub(r"@\w+(\([^)]*\))?\s*", "", part)
            mname, _, mtype = part.partition(":")
            members.append((mname.strip(), _normalize(mtype)))
        out[sm[1]] = members
    return out
