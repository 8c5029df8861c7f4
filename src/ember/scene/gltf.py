"""glTF 2.0 loader: ``.gltf`` (JSON plus ``.bin`` and image files) and ``.glb``.

The JSON is read as it is, through a thin attribute view (:class:`_Obj`), and
everything (the GLB container, buffer and image URIs, accessors, images) is done
here, so that every malformed or hostile input ends in a one-line
:class:`~ember.errors.InputError` that names the file and the glTF object, or in
a logged fallback. A schema library was used before; converting each object
into a dataclass cost about 2 ms a node, 30 s or more for a 100 000-node file.

What is read: triangle meshes (lists, strips and fans), the metallic-roughness
material with its five textures, samplers, node hierarchies (matrix or TRS),
perspective cameras, ``KHR_lights_punctual`` lights and animations of node
transforms (``Scene.animations``). Skins and morph targets are skipped with
one log line; the bind pose is drawn.
"""

from __future__ import annotations

import base64
import binascii
import json
import logging
import math
import os
import struct
import sys
from pathlib import Path
from typing import Any
from urllib.parse import unquote, unquote_to_bytes, urlsplit
from urllib.request import url2pathname

import numpy as np

from ember.errors import InputError
from ember.scene.images import ImageDecodeError, decode_image, placeholder_image
from ember.scene.model import (
    MAX_COORDINATE,
    MAX_INTENSITY,
    Camera,
    Light,
    Material,
    Mesh,
    Node,
    Primitive,
    Sampler,
    Scene,
    Texture,
    TextureRef,
    check_positions,
    repair_normals,
)

__all__ = ["GEOMETRY_BUDGET", "MAX_NODE_DEPTH", "SUPPORTED_EXTENSIONS", "load_gltf"]

log = logging.getLogger("ember")

#: glTF extensions the loader understands. ``KHR_mesh_quantization`` needs no
#: code of its own: accessors of every component type are converted to float.
SUPPORTED_EXTENSIONS = frozenset(
    {
        "KHR_lights_punctual",
        "KHR_materials_clearcoat",
        "KHR_materials_emissive_strength",
        "KHR_materials_ior",
        "KHR_materials_specular",
        "KHR_mesh_quantization",
        "KHR_texture_transform",
    }
)

#: Memory in bytes that loading a file's geometry may take: 4 GiB. Before a
#: primitive's accessors are read, its declared vertex and index counts are
#: charged what the loader keeps (:data:`_KEPT_PER_VERTEX`,
#: :data:`_KEPT_PER_INDEX`) plus what it needs while it builds the primitive
#: (:data:`_PEAK_PER_VERTEX`, :data:`_PEAK_PER_INDEX`); a file whose next
#: primitive would take the total past the budget is refused.
GEOMETRY_BUDGET = 4 << 30

# Kept per vertex: float32 position, normal, tangent and UV (12 + 12 + 16 + 8),
# and 8 more for a second UV set; per index: one uint32.
_KEPT_PER_VERTEX = 48
_KEPT_PER_INDEX = 4
# Peak while loading one primitive whose normals and tangents are generated
# (float64 work arrays in compute_normals and compute_tangents, the file's own
# bytes, the accessors' copies). tracemalloc measured 0.89 to 0.93 of this
# estimate for files of 30 000 to 200 000 vertices, non-indexed, indexed (10
# indices a vertex) and strips; the margin keeps it an upper bound.
_PEAK_PER_VERTEX = 352
_PEAK_PER_INDEX = 64

#: The deepest node hierarchy the loader accepts, in levels (a root is level
#: 1). Real assets nest a few tens of levels; the limit stops files whose chains
#: of nodes would make every world-transform update walk tens of thousands of
#: levels.
MAX_NODE_DEPTH = 1000

_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942

_DTYPES = {
    5120: np.dtype("i1"),
    5121: np.dtype("u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
# Divisors for normalized integers (glTF 2.0 section 3.11, "Animations" table).
_NORM_DIV = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_NCOMP = {
    "SCALAR": 1,
    "VEC2": 2,
    "VEC3": 3,
    "VEC4": 4,
    "MAT2": 4,
    "MAT3": 9,
    "MAT4": 16,
}
_ATTR_TYPES = {
    "POSITION": ("VEC3",),
    "NORMAL": ("VEC3",),
    "TANGENT": ("VEC4",),
    "TEXCOORD_0": ("VEC2",),
    "TEXCOORD_1": ("VEC2",),
}
_INDEX_TYPES = (5121, 5123, 5125)

_WRAP = {10497: "repeat", 33071: "clamp-to-edge", 33648: "mirror-repeat"}
_MAG = {9728: "nearest", 9729: "linear"}
# minFilter -> (min_filter, mipmap_filter); the two plain filters mean no mipmaps.
_MIN = {
    9728: ("nearest", None),
    9729: ("linear", None),
    9984: ("nearest", "nearest"),
    9985: ("linear", "nearest"),
    9986: ("nearest", "linear"),
    9987: ("linear", "linear"),
}
_MODE_NAMES = {0: "points", 1: "lines", 2: "line loop", 3: "line strip"}


def load_gltf(
    path: str | os.PathLike[str],
    *,
    strict: bool = False,
    allow_external: bool = False,
    budget_bytes: int = GEOMETRY_BUDGET,
    max_texture_size: int | None = None,
) -> Scene:
    """Load a glTF 2.0 asset (``.gltf`` or ``.glb``) into a :class:`Scene`.

    Parameters
    ----------
    path
        The ``.gltf`` or ``.glb`` file. Relative URIs inside it resolve against
        its folder.
    strict
        Raise :class:`~ember.errors.InputError` when a texture image is missing
        or cannot be decoded, instead of substituting a magenta/black
        placeholder and logging a warning.
    allow_external
        Allow URIs that leave the asset's folder (``../``, absolute paths,
        ``file:`` URIs, and links inside the folder whose real path is outside
        it). Off by default so that an asset cannot make ember read arbitrary
        files. Network URIs are always refused.
    budget_bytes
        Memory the loader may use for geometry, worked out from the accessors'
        declared counts before any array is allocated (see
        :data:`GEOMETRY_BUDGET`). A primitive that would pass it is refused.
    max_texture_size
        The device's largest texture side (``GpuContext.max_texture_2d``), or
        None. A JPEG texture beyond it is decoded at a reduced size rather than
        decoded whole and halved at upload.

    Returns
    -------
    Scene
        The default scene (``scene``, else scene 0, else every root node), named
        after the file's stem.

    Raises
    ------
    InputError
        The file is missing, not glTF, truncated or inconsistent, needs an
        unsupported extension, or refers to a buffer that cannot be read.

    Notes
    -----
    Warnings and fallbacks go to the ``"ember"`` logger: unsupported optional
    extensions, placeholder textures, clamped material factors, skipped
    point/line primitives and orthographic cameras.
    """
    p = Path(path)
    label = os.fspath(path)
    if not p.exists():
        raise InputError(f"{label}: no such file")
    if p.is_dir():
        raise InputError(f"{label}: is a folder, not a glTF file")
    suffix = p.suffix.lower()
    if suffix not in (".gltf", ".glb"):
        raise InputError(
            f"{label}: not a glTF file (expected a .gltf or .glb extension, "
            f"got {p.suffix or 'none'!r})"
        )
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"{label}: cannot read: {e.strerror or e}") from e

    if suffix == ".glb" or data[:4] == _GLB_MAGIC:
        doc, bin_chunk = _parse_glb(data, label)
    else:
        doc, bin_chunk = _parse_json(data, label, "file"), None

    loader = _Loader(p, label, doc, bin_chunk, strict, allow_external, budget_bytes)
    loader.max_texture_size = max_texture_size
    try:
        return loader.load()
    except InputError:
        raise
    except (TypeError, ValueError, AttributeError, KeyError, IndexError) as e:
        # A field of the wrong JSON type reaches numpy or Python as one of
        # these; report it as bad input rather than as an internal crash.
        raise InputError(f"{label}: malformed glTF: {e}") from e


# --------------------------------------------------------------------------- #
# Container and JSON


def _parse_glb(data: bytes, label: str) -> tuple[dict, memoryview | None]:
    size = len(data)
    if size < 12:
        raise InputError(
            f"{label}: truncated GLB: {size} bytes, shorter than the 12-byte header"
        )
    magic, version, length = struct.unpack_from("<4sII", data, 0)
    if magic != _GLB_MAGIC:
        raise InputError(f"{label}: not a GLB file (magic {magic!r}, expected b'glTF')")
    if version != 2:
        raise InputError(f"{label}: GLB version {version} is not supported (need 2)")
    if length > size:
        raise InputError(
            f"{label}: truncated GLB: header says {length} bytes, file has {size}"
        )
    if length < size:
        raise InputError(
            f"{label}: corrupt GLB: header says {length} bytes, file has {size}"
        )
    view = memoryview(data)
    chunks: list[tuple[int, memoryview]] = []
    offset = 12
    while offset < length:
        if offset + 8 > length:
            raise InputError(
                f"{label}: truncated GLB: chunk {len(chunks)} header at byte {offset} "
                f"runs past the end of the file ({length} bytes)"
            )
        clen, ctype = struct.unpack_from("<II", data, offset)
        start = offset + 8
        if start + clen > length:
            raise InputError(
                f"{label}: truncated GLB: chunk {len(chunks)} says {clen} bytes at "
                f"byte {start}, file has {length}"
            )
        chunks.append((ctype, view[start : start + clen]))
        offset = start + clen
    if not chunks or chunks[0][0] != _CHUNK_JSON:
        raise InputError(f"{label}: corrupt GLB: the first chunk is not JSON")
    bin_chunk = None
    for i, (ctype, payload) in enumerate(chunks[1:], start=1):
        if ctype == _CHUNK_JSON:
            raise InputError(f"{label}: corrupt GLB: more than one JSON chunk")
        if ctype == _CHUNK_BIN:
            if i != 1:
                raise InputError(
                    f"{label}: corrupt GLB: the BIN chunk must follow the JSON chunk"
                )
            bin_chunk = payload
        # Other chunk types are reserved; the spec says to ignore them.
    doc = _parse_json(bytes(chunks[0][1]), label, "GLB JSON chunk")
    return doc, bin_chunk


def _parse_json(raw: bytes, label: str, where: str) -> dict:
    try:
        # utf-8-sig: a BOM is not allowed by the spec but some tools write one.
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(f"{label}: {where} is not UTF-8 (byte {e.start})") from e
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(
            f"{label}: invalid JSON in {where} at line {e.lineno} column {e.colno}: "
            f"{e.msg}"
        ) from e
    except RecursionError:
        # Python's parser recurses once per nesting level; a glTF document
        # needs about six, so this is a broken or hostile file.
        raise InputError(
            f"{label}: {where} nests JSON arrays or objects too deeply to read "
            f"(more than about {sys.getrecursionlimit()} levels)"
        ) from None
    if not isinstance(doc, dict):
        raise InputError(
            f"{label}: {where} must hold a JSON object, got {type(doc).__name__}"
        )
    return doc


def _check_asset(doc: dict, label: str) -> None:
    asset = doc.get("asset")
    if not isinstance(asset, dict) or "version" not in asset:
        raise InputError(f"{label}: not a glTF 2.0 file (no asset.version)")
    version = str(asset["version"])
    if version.split(".")[0] != "2":
        raise InputError(
            f"{label}: glTF version {version} is not supported (ember reads 2.x)"
        )
    min_version = asset.get("minVersion")
    if min_version is not None and str(min_version) not in ("2.0", "2"):
        raise InputError(
            f"{label}: needs glTF {min_version}; ember reads glTF 2.0 assets"
        )


class _Obj:
    """Attribute access to one glTF JSON object: ``acc.count`` reads
    ``{"count": ...}``, and a field that is absent reads as None."""

    __slots__ = ("_d",)

    def __init__(self, d: dict) -> None:
        self._d = d

    def __getattr__(self, name: str) -> Any:
        return self._d.get(name)


#: Top-level arrays of objects that the loader reads.
_ARRAYS = (
    "accessors",
    "animations",
    "bufferViews",
    "buffers",
    "cameras",
    "images",
    "materials",
    "meshes",
    "nodes",
    "samplers",
    "scenes",
    "skins",
    "textures",
)


def _objects(value: Any, where: str, label: str) -> list[_Obj]:
    """``value`` (a JSON array of objects, or absent) as a list of :class:`_Obj`."""
    if value is None:
        return []
    if not isinstance(value, list):
        raise InputError(
            f"{label}: {where} must be a list of JSON objects, got "
            f"{type(value).__name__}"
        )
    for i, item in enumerate(value):
        if not isinstance(item, dict):
            raise InputError(
                f"{label}: {where}[{i}] must be a JSON object, got "
                f"{type(item).__name__}"
            )
        # Names become labels and messages: glTF 2.0 makes them strings.
        name = item.get("name")
        if name is not None and not isinstance(name, str):
            raise InputError(
                f"{label}: {where}[{i}].name must be a string, got "
                f"{type(name).__name__}"
            )
    return [_Obj(item) for item in value]


class _Document:
    """The top level of a glTF document: each array in :data:`_ARRAYS` as a list
    of :class:`_Obj`, ``scene`` and ``extensions`` as they are."""

    def __init__(self, doc: dict, label: str) -> None:
        for key in _ARRAYS:
            setattr(self, key, _objects(doc.get(key), f"'{key}'", label))
        self.scene = doc.get("scene")
        ext = doc.get("extensions")
        if ext is not None and not isinstance(ext, dict):
            raise InputError(f"{label}: 'extensions' must be a JSON object")
        self.extensions = ext


def _get(obj: Any, key: str, default: Any = None) -> Any:
    """Field of an :class:`_Obj` or of a raw dict."""
    if obj is None:
        return default
    value = obj.get(key) if isinstance(obj, dict) else getattr(obj, key, None)
    return default if value is None else value


def _attributes(prim: Any) -> dict[str, int]:
    attrs = prim.attributes
    if attrs is None:
        return {}
    if not isinstance(attrs, dict):
        raise TypeError(f"attributes must be a JSON object, got {attrs!r}")
    return {k: v for k, v in attrs.items() if v is not None}


def _is_index(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _plural(noun: str) -> str:
    """English plural of a glTF array's item name ("mesh" -> "meshes")."""
    return noun + ("es" if noun.endswith(("s", "sh", "ch", "x")) else "s")


def _inside(folder: Path, target: Path, resolve) -> bool:
    """Whether ``target`` lies in ``folder`` once both go through ``resolve``
    (``os.path.abspath`` for the path as written, ``os.path.realpath`` for the
    file it really is)."""
    base = os.path.normpath(resolve(folder))
    full = os.path.normpath(resolve(target))
    return os.path.commonpath([base, full]) == base


def _size(nbytes: int) -> str:
    """A byte count for messages: ``1.5 GiB``, ``12.0 MiB``, ``300 bytes``."""
    for unit, scale in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20)):
        if nbytes >= scale:
            return f"{nbytes / scale:.1f} {unit}"
    return f"{nbytes} bytes"


class _UnreadableError(Exception):
    """A URI's target could not be read (missing file or similar)."""


# --------------------------------------------------------------------------- #
# The loader


class _Loader:
    def __init__(
        self,
        path: Path,
        label: str,
        doc: dict,
        bin_chunk: memoryview | None,
        strict: bool,
        allow_external: bool,
        budget_bytes: int = 0,
    ) -> None:
        self.path = path
        self.label = label
        self.folder = path.parent
        self.doc = doc
        self.bin_chunk = bin_chunk
        self.strict = strict
        self.allow_external = allow_external
        self.budget = budget_bytes
        self.max_texture_size: int | None = None
        # Bytes of geometry the primitives built so far keep (see _charge).
        self._kept = 0

        self._buffers: dict[int, memoryview] = {}
        self._accessors: dict[int, np.ndarray] = {}
        self._images: dict[int, tuple[np.ndarray | None, str, str]] = {}
        self._samplers: dict[int, Sampler] = {}
        self._textures: dict[tuple[int, bool], Texture] = {}
        self._placeholder_reasons: dict[int, str] = {}
        self._materials: dict[int, Material] = {}
        self._meshes: dict[int, Mesh | None] = {}
        self._cameras: dict[int, Camera | None] = {}
        self._lights: dict[int, Light | None] = {}
        self._geometry: dict[tuple, Primitive] = {}
        self._default_material: Material | None = None
        self._default_sampler = Sampler()
        self._warned: set[tuple] = set()
        self._ignored: set[str] = set()

    # -- entry -------------------------------------------------------------- #

    def load(self) -> Scene:
        _check_asset(self.doc, self.label)
        self._check_extensions()
        self.g = g = _Document(self.doc, self.label)
        if g.skins:
            self._ignored.add("skins")

        roots = self._build_nodes()
        animations = self._animations()
        if self._ignored:
            log.info(
                "%s: ignoring %s; the static bind pose is drawn",
                self.label,
                ", ".join(sorted(self._ignored)),
            )
        return Scene(nodes=roots, name=self.path.stem, animations=animations)

    def _animations(self) -> list:
        """The file's animations of node transforms (morph-target weights are
        skipped with the skins)."""
        from .animation import INTERPOLATIONS, PATHS, Animation, Channel

        out = []
        for ai, anim in enumerate(self.g.animations or []):
            what = f"animation {ai}" + (f" ('{anim.name}')" if anim.name else "")
            samplers = _objects(anim.samplers, f"{what} samplers", self.label)
            channels = []
            chans = _objects(anim.channels, f"{what} channels", self.label)
            for ci, ch in enumerate(chans):
                where = f"{what} channel {ci}"
                target = ch.target
                if not isinstance(target, dict):
                    raise InputError(f"{self.label}: {where} has no target")
                path = target.get("path")
                if path == "weights":
                    self._ignored.add("morph-target weights")
                    continue
                if path not in PATHS:
                    raise InputError(
                        f"{self.label}: {where} target path {path!r} is not one of "
                        f"{', '.join(PATHS)} or weights"
                    )
                index = target.get("node")
                if index is None:
                    continue  # an extension's target: not a node's
                self._ref(index, self.g.nodes, "node", where)
                node = self._built.get(index)
                if node is None:
                    continue  # a node outside the scene drawn
                smp = self._ref(ch.sampler, samplers, "sampler", where)
                mode = smp.interpolation or "LINEAR"
                if mode not in INTERPOLATIONS:
                    raise InputError(
                        f"{self.label}: {where} interpolation {mode!r} is not one of "
                        f"{', '.join(INTERPOLATIONS)}"
                    )
                times = self._accessor(smp.input, f"{where} input")
                values = self._accessor(smp.output, f"{where} output")
                try:
                    channels.append(
                        Channel(
                            node,
                            path,
                            np.asarray(times, np.float64).reshape(-1),
                            np.asarray(values, np.float64),
                            mode,
                        )
                    )
                except InputError as exc:
                    raise InputError(f"{self.label}: {where}: {exc}") from None
                node.matrix = None  # glTF: an animated node has TRS, not a matrix
            if channels:
                out.append(Animation(anim.name or f"animation{ai}", channels))
        return out

    def _check_extensions(self) -> None:
        used = self.doc.get("extensionsUsed") or []
        required = self.doc.get("extensionsRequired") or []
        if not isinstance(used, list) or not isinstance(required, list):
            raise InputError(
                f"{self.label}: extensionsUsed and extensionsRequired must be lists"
            )
        for ext in required:
            if ext not in SUPPORTED_EXTENSIONS:
                raise InputError(
                    f"{self.label}: requires unsupported glTF extension '{ext}'"
                )
        for ext in dict.fromkeys(used):
            if ext not in SUPPORTED_EXTENSIONS:
                log.warning(
                    "%s: glTF extension '%s' is not supported; ignoring it, so the "
                    "asset may look different than in other viewers",
                    self.label,
                    ext,
                )

    def _warn_once(self, key: tuple, msg: str, *args: Any) -> None:
        if key not in self._warned:
            self._warned.add(key)
            log.warning(msg, *args)

    def _ref(self, index: Any, items: list | None, kind: str, owner: str) -> Any:
        n = len(items or [])
        if not _is_index(index) or index >= n:
            raise InputError(
                f"{self.label}: {owner} refers to {kind} {index!r}, but the file has "
                f"{n} {kind if n == 1 else _plural(kind)}"
            )
        return items[index]  # type: ignore[index]

    # -- URIs, buffers ------------------------------------------------------ #

    def _uri_bytes(self, uri: str, what: str) -> bytes:
        if not isinstance(uri, str):
            raise InputError(f"{self.label}: {what} has a non-string uri {uri!r}")
        if uri[:5].lower() == "data:":
            return self._data_uri(uri, what)
        parts = urlsplit(uri)
        scheme = parts.scheme.lower()
        if scheme in ("http", "https"):
            raise InputError(
                f"{self.label}: {what} URI '{uri}' is a web address; ember does not "
                "download files (save it next to the asset and use a relative URI)"
            )
        if scheme == "file":
            target = Path(url2pathname(unquote(parts.path)))
            external = True
        elif len(scheme) == 1:
            # "C:/textures/x.png": a Windows drive letter parses as a scheme.
            target = Path(unquote(uri))
            external = True
        elif scheme:
            raise InputError(
                f"{self.label}: {what} URI '{uri}' has unsupported scheme '{scheme}:'"
            )
        else:
            rel = Path(unquote(uri))
            if rel.is_absolute():
                target, external = rel, True
            else:
                target = self.folder / rel
                # Both the path as written and the file it really is (links
                # resolved) must stay inside the folder: a link in an asset
                # folder could otherwise hand out any file on the machine.
                external = not _inside(self.folder, target, os.path.abspath)
                if not external and not _inside(self.folder, target, os.path.realpath):
                    if not self.allow_external:
                        raise InputError(
                            f"{self.label}: {what} URI '{uri}' is a link to "
                            f"'{os.path.realpath(target)}', which is not inside the "
                            "asset's folder; refusing to read it (--allow-external "
                            "or allow_external=True allows it)"
                        )
        if external and not self.allow_external:
            raise InputError(
                f"{self.label}: {what} URI '{uri}' is not inside the asset's folder; "
                "refusing to read it (--allow-external or allow_external=True "
                "allows it)"
            )
        try:
            return target.read_bytes()
        except FileNotFoundError as e:
            raise _UnreadableError(f"file '{target}' not found") from e
        except IsADirectoryError as e:
            raise _UnreadableError(f"'{target}' is a folder") from e
        except OSError as e:
            raise _UnreadableError(f"cannot read '{target}': {e.strerror or e}") from e

    def _data_uri(self, uri: str, what: str) -> bytes:
        header, sep, payload = uri[5:].partition(",")
        if not sep:
            raise InputError(f"{self.label}: {what} has a malformed data URI (no ',')")
        if header.lower().endswith(";base64"):
            try:
                return base64.b64decode(payload)
            except (binascii.Error, ValueError) as e:
                raise InputError(
                    f"{self.label}: {what} has a data URI with invalid base64: {e}"
                ) from e
        return unquote_to_bytes(payload)

    def _buffer(self, index: int, owner: str) -> memoryview:
        if index in self._buffers:
            return self._buffers[index]
        buf = self._ref(index, self.g.buffers, "buffer", owner)
        what = f"buffer {index}"
        if buf.uri is None:
            if self.bin_chunk is None or index != 0:
                raise InputError(
                    f"{self.label}: {what} has no uri and there is no GLB BIN chunk"
                )
            data: memoryview = self.bin_chunk
        else:
            try:
                data = memoryview(self._uri_bytes(buf.uri, what))
            except _UnreadableError as e:
                raise InputError(f"{self.label}: {what}: {e}") from e
        need = buf.byteLength
        if not isinstance(need, int) or need < 0:
            raise InputError(f"{self.label}: {what} has invalid byteLength {need!r}")
        if len(data) < need:
            src = f"'{buf.uri}'" if buf.uri and not buf.uri.startswith("data:") else ""
            raise InputError(
                f"{self.label}: {what} {src}{' ' if src else ''}has {len(data)} bytes, "
                f"but its byteLength is {need} (truncated?)"
            )
        # Views are checked against the declared length: bytes past it (a GLB's
        # padding, or a longer file) are not part of the buffer.
        data = data[:need]
        self._buffers[index] = data
        return data

    def _view(self, index: Any, owner: str) -> tuple[memoryview, int, int, int | None]:
        """``(buffer, byte offset, byte length, byte stride)`` of a bufferView."""
        bv = self._ref(index, self.g.bufferViews, "bufferView", owner)
        buf = self._buffer(bv.buffer, f"bufferView {index}")
        off = bv.byteOffset or 0
        length = bv.byteLength
        if (
            not isinstance(length, int)
            or length < 0
            or not isinstance(off, int)
            or (off < 0)
        ):
            raise InputError(
                f"{self.label}: bufferView {index} has invalid byteOffset/byteLength"
            )
        if off + length > len(buf):
            raise InputError(
                f"{self.label}: bufferView {index} (bytes {off}..{off + length}) runs "
                f"past the end of buffer {bv.buffer} ({len(buf)} bytes)"
            )
        stride = bv.byteStride
        # glTF 2.0 section 5.11: byteStride is 4 to 252.
        if stride is not None and (not _is_index(stride) or not 4 <= stride <= 252):
            raise InputError(
                f"{self.label}: bufferView {index} has invalid byteStride {stride!r} "
                "(glTF allows 4 to 252)"
            )
        return buf, off, length, stride

    def _view_bytes(self, index: Any, owner: str) -> bytes:
        buf, off, length, _ = self._view(index, owner)
        return bytes(buf[off : off + length])

    # -- accessors ---------------------------------------------------------- #

    def _read(
        self,
        view_index: Any,
        byte_offset: Any,
        count: int,
        ncomp: int,
        dtype: np.dtype,
        owner: str,
        strided: bool,
    ) -> np.ndarray:
        buf, off, length, stride = self._view(view_index, owner)
        elem = dtype.itemsize * ncomp
        if not strided or not stride:
            stride = elem
        if not isinstance(byte_offset, int) or byte_offset < 0:
            raise InputError(f"{self.label}: {owner} has invalid byteOffset")
        if stride < elem:
            raise InputError(
                f"{self.label}: {owner}: byteStride {stride} of bufferView "
                f"{view_index} is smaller than one element ({elem} bytes)"
            )
        if count == 0:
            return np.zeros((0, ncomp), dtype)
        need = byte_offset + stride * (count - 1) + elem
        if need > length:
            raise InputError(
                f"{self.label}: {owner} needs {need} bytes of bufferView {view_index}, "
                f"which has {length}"
            )
        start = off + byte_offset
        if stride == elem:
            arr = np.frombuffer(buf, dtype, count * ncomp, start).reshape(count, ncomp)
        else:
            arr = np.ndarray(
                (count, ncomp),
                dtype,
                buffer=buf,
                offset=start,
                strides=(stride, dtype.itemsize),
            )
        # Own the data: views into the file's bytes are read-only and would pin
        # the whole buffer in memory.
        return arr.copy()

    def _accessor(self, index: Any, owner: str) -> np.ndarray:
        """Accessor values as ``(count, ncomp)``; float32 when normalized."""
        if _is_index(index) and index in self._accessors:
            return self._accessors[index]
        acc = self._ref(index, self.g.accessors, "accessor", owner)
        name = f"accessor {index}"
        ctype = acc.componentType
        dtype = _DTYPES.get(ctype)
        if dtype is None:
            raise InputError(
                f"{self.label}: {name} has unknown componentType {ctype!r}"
            )
        ncomp = _NCOMP.get(acc.type)
        if ncomp is None:
            raise InputError(f"{self.label}: {name} has unknown type {acc.type!r}")
        count = acc.count
        if not _is_index(count):
            raise InputError(f"{self.label}: {name} has invalid count {count!r}")
        if acc.bufferView is None:
            arr = np.zeros((count, ncomp), dtype)
        else:
            arr = self._read(
                acc.bufferView, acc.byteOffset or 0, count, ncomp, dtype, name, True
            )
        if acc.sparse is not None:
            arr = self._sparse(arr, acc.sparse, dtype, ncomp, name)
        if acc.normalized:
            if ctype in _NORM_DIV:
                arr = arr.astype(np.float32) / np.float32(_NORM_DIV[ctype])
                if dtype.kind == "i":
                    arr = np.maximum(arr, np.float32(-1.0))
            elif ctype != 5126:
                raise InputError(
                    f"{self.label}: {name} is normalized with componentType {ctype}, "
                    "which glTF does not allow"
                )
        self._accessors[index] = arr
        return arr

    def _sparse(
        self, arr: np.ndarray, sparse: Any, dtype: np.dtype, ncomp: int, name: str
    ) -> np.ndarray:
        n = _get(sparse, "count")
        if not _is_index(n) or n > len(arr):
            raise InputError(
                f"{self.label}: {name} sparse count {n!r} is invalid for {len(arr)} "
                "elements"
            )
        if n == 0:
            return arr
        ind, val = _get(sparse, "indices"), _get(sparse, "values")
        itype = _get(ind, "componentType")
        if itype not in _INDEX_TYPES:
            raise InputError(
                f"{self.label}: {name} sparse indices have componentType {itype!r}"
            )
        idx = self._read(
            _get(ind, "bufferView"),
            _get(ind, "byteOffset", 0),
            n,
            1,
            _DTYPES[itype],
            f"{name} sparse indices",
            False,
        ).reshape(-1)
        values = self._read(
            _get(val, "bufferView"),
            _get(val, "byteOffset", 0),
            n,
            ncomp,
            dtype,
            f"{name} sparse values",
            False,
        )
        if int(idx.max()) >= len(arr):
            raise InputError(
                f"{self.label}: {name} sparse index {int(idx.max())} is out of range "
                f"for {len(arr)} elements"
            )
        out = arr.copy()
        out[idx.astype(np.intp)] = values
        return out

    def _attribute(self, index: Any, attr: str, owner: str) -> np.ndarray:
        acc = self._ref(index, self.g.accessors, "accessor", f"{owner} {attr}")
        allowed = _ATTR_TYPES[attr]
        if acc.type not in allowed:
            raise InputError(
                f"{self.label}: {owner} attribute {attr} uses accessor {index} of type "
                f"{acc.type}, expected {' or '.join(allowed)}"
            )
        arr = self._accessor(index, f"{owner} {attr}").astype(np.float32, copy=False)
        if not np.isfinite(arr).all():
            raise InputError(
                f"{self.label}: {owner} attribute {attr} (accessor {index}) has "
                "NaN or infinite values"
            )
        if attr == "POSITION":
            check_positions(
                arr, f"{self.label}: {owner} attribute POSITION (accessor {index})"
            )
        return arr

    def _indices(self, index: Any, n_vertices: int, owner: str) -> np.ndarray:
        acc = self._ref(index, self.g.accessors, "accessor", f"{owner} indices")
        if (
            acc.type != "SCALAR"
            or acc.componentType not in _INDEX_TYPES
            or (acc.normalized)
        ):
            raise InputError(
                f"{self.label}: {owner} indices (accessor {index}) must be SCALAR "
                f"unsigned byte/short/int, got {acc.type} {acc.componentType}"
            )
        idx = self._accessor(index, f"{owner} indices").reshape(-1)
        if len(idx) and int(idx.max()) >= n_vertices:
            raise InputError(
                f"{self.label}: {owner} index {int(idx.max())} (accessor {index}) is "
                f"out of range for {n_vertices} vertices"
            )
        return idx.astype(np.uint32)

    # -- images, samplers, textures ---------------------------------------- #

    def _image(self, index: int, owner: str) -> tuple[np.ndarray | None, str, str]:
        """``(pixels or None, display name, why it failed)`` for an image."""
        if index in self._images:
            return self._images[index]
        im = self._ref(index, self.g.images, "image", owner)
        what = f"image {index}"
        pixels, reason = None, ""
        data: bytes | None = None
        if im.uri is not None:
            name = (
                f"{what} (data URI)"
                if str(im.uri)[:5].lower() == "data:"
                else unquote(str(im.uri))
            )
            try:
                data = self._uri_bytes(im.uri, what)
            except _UnreadableError as e:
                reason = str(e)
        elif im.bufferView is not None:
            name = im.name or f"{what} (bufferView {im.bufferView})"
            data = self._view_bytes(im.bufferView, what)
        else:
            name = im.name or what
            reason = "it has neither a uri nor a bufferView"
        if data is not None:
            try:
                pixels = decode_image(
                    data, f"{self.label}: {what} '{name}'", self.max_texture_size
                )
            except ImageDecodeError as e:
                reason = f"{what}: {e}"
        result = (pixels, name, reason)
        self._images[index] = result
        return result

    def _sampler(self, index: Any, owner: str) -> Sampler:
        if index is None:
            return self._default_sampler
        if _is_index(index) and index in self._samplers:
            return self._samplers[index]
        s = self._ref(index, self.g.samplers, "sampler", owner)
        where = f"{self.label}: sampler {index}"

        def pick(table: dict, value: Any, default: Any, field: str) -> Any:
            if value is None:
                return default
            if value not in table:
                self._warn_once(
                    ("sampler", index, field),
                    "%s: unknown %s %r; using the default",
                    where,
                    field,
                    value,
                )
                return default
            return table[value]

        min_filter, mip = pick(_MIN, s.minFilter, ("linear", "linear"), "minFilter")
        sampler = Sampler(
            wrap_s=pick(_WRAP, s.wrapS, "repeat", "wrapS"),
            wrap_t=pick(_WRAP, s.wrapT, "repeat", "wrapT"),
            mag_filter=pick(_MAG, s.magFilter, "linear", "magFilter"),
            min_filter=min_filter,
            mipmap_filter=mip,
        )
        self._samplers[index] = sampler
        return sampler

    def _texture(self, index: int, srgb: bool, mat: str) -> Texture:
        key = (index, srgb)
        tex = self._textures.get(key)
        if tex is None:
            t = self._ref(index, self.g.textures, "texture", mat)
            sampler = self._sampler(t.sampler, f"texture {index}")
            if t.source is None:
                pixels, name = None, t.name or f"texture {index}"
                reason = "it has no PNG/JPEG source (only an extension's image)"
            else:
                pixels, name, reason = self._image(t.source, f"texture {index}")
            if pixels is None:
                tex = Texture(
                    placeholder_image(),
                    srgb=srgb,
                    sampler=sampler,
                    name=name,
                    placeholder=True,
                )
                self._placeholder_reasons[tex.id] = reason
            else:
                # Same array for the sRGB and linear views of one image: the
                # pixels are decoded once and only the sampling differs.
                tex = Texture(pixels, srgb=srgb, sampler=sampler, name=name)
            self._textures[key] = tex
        if tex.placeholder:
            reason = self._placeholder_reasons[tex.id]
            if self.strict:
                raise InputError(
                    f"{self.label}: {mat}: cannot read texture image '{tex.name}': "
                    f"{reason}"
                )
            self._warn_once(
                ("placeholder", tex.name, mat),
                "%s: %s: cannot read texture image '%s' (%s); using a placeholder "
                "checkerboard",
                self.label,
                mat,
                tex.name,
                reason,
            )
        return tex

    def _texture_ref(
        self, info: Any, srgb: bool, slot: str, mat: str, scale: float = 1.0
    ) -> TextureRef | None:
        if info is None:
            return None
        index = _get(info, "index")
        texcoord = _get(info, "texCoord", 0)
        xf = (_get(info, "extensions") or {}).get("KHR_texture_transform") or {}
        if not isinstance(xf, dict):
            xf = {}
        # The extension's texCoord overrides the textureInfo's.
        texcoord = xf.get("texCoord", texcoord)
        if texcoord not in (0, 1) or isinstance(texcoord, bool):
            self._warn_once(
                ("texcoord", mat, slot),
                "%s: %s: %s uses TEXCOORD_%s; ember reads TEXCOORD_0 and "
                "TEXCOORD_1 and uses TEXCOORD_0 instead",
                self.label,
                mat,
                slot,
                texcoord,
            )
            texcoord = 0
        where = f"{slot}.extensions.KHR_texture_transform"
        offset = self._vector(
            xf.get("offset"), (0.0, 0.0), f"{where}.offset", mat, None, None
        )
        scale_uv = self._vector(
            xf.get("scale"), (1.0, 1.0), f"{where}.scale", mat, None, None
        )
        rotation = self._number(xf.get("rotation"), 0.0, f"{where}.rotation", mat)
        return TextureRef(
            self._texture(index, srgb, mat),
            texcoord=texcoord,
            scale=scale,
            uv_offset=offset,  # type: ignore[arg-type]
            uv_rotation=rotation,
            uv_scale=scale_uv,  # type: ignore[arg-type]
        )

    # -- materials ---------------------------------------------------------- #

    def _number(
        self,
        value: Any,
        default: float,
        field: str,
        mat: str,
        lo: float | None = None,
        hi: float | None = None,
    ) -> float:
        if value is None:
            return default
        if (
            isinstance(value, bool)
            or not isinstance(value, (int, float))
            or not math.isfinite(value)
        ):
            self._warn_once(
                ("value", mat, field),
                "%s: %s: invalid %s %r; using %s",
                self.label,
                mat,
                field,
                value,
                default,
            )
            return default
        v = float(value)
        clamped = v
        if lo is not None:
            clamped = max(clamped, lo)
        if hi is not None:
            clamped = min(clamped, hi)
        if clamped != v:
            self._warn_once(
                ("value", mat, field),
                "%s: %s: %s %s is out of range; clamped to %s",
                self.label,
                mat,
                field,
                v,
                clamped,
            )
        return clamped

    def _vector(
        self,
        value: Any,
        default: tuple[float, ...],
        field: str,
        mat: str,
        lo: float | None = 0.0,
        hi: float | None = 1.0,
    ) -> tuple[float, ...]:
        if value is None:
            return default
        if not isinstance(value, (list, tuple)) or len(value) != len(default):
            self._warn_once(
                ("value", mat, field),
                "%s: %s: %s needs %d numbers, got %r; using %s",
                self.label,
                mat,
                field,
                len(default),
                value,
                default,
            )
            return default
        return tuple(
            self._number(v, d, f"{field}[{i}]", mat, lo, hi)
            for i, (v, d) in enumerate(zip(value, default, strict=True))
        )

    def _material(self, index: Any, owner: str) -> Material:
        if _is_index(index) and index in self._materials:
            return self._materials[index]
        m = self._ref(index, self.g.materials, "material", owner)
        name = m.name or f"material{index}"
        mat = f"material {index} ('{name}')" if m.name else f"material {index}"
        pbr = m.pbrMetallicRoughness
        base = self._vector(
            _get(pbr, "baseColorFactor"), (1.0, 1.0, 1.0, 1.0), "baseColorFactor", mat
        )
        metallic = self._number(
            _get(pbr, "metallicFactor"), 1.0, "metallicFactor", mat, 0.0, 1.0
        )
        roughness = self._number(
            _get(pbr, "roughnessFactor"), 1.0, "roughnessFactor", mat, 0.0, 1.0
        )
        emissive = self._vector(
            m.emissiveFactor, (0.0, 0.0, 0.0), "emissiveFactor", mat
        )
        ext = (m.extensions or {}).get("KHR_materials_emissive_strength") or {}
        strength = self._number(
            _get(ext, "emissiveStrength"),
            1.0,
            "emissiveStrength",
            mat,
            0.0,
            MAX_INTENSITY,
        )
        ior_ext = (m.extensions or {}).get("KHR_materials_ior") or {}
        ior = self._number(
            _get(ior_ext, "ior"), 1.5, "KHR_materials_ior.ior", mat, 1.0, None
        )
        spec = (m.extensions or {}).get("KHR_materials_specular") or {}
        coat = (m.extensions or {}).get("KHR_materials_clearcoat") or {}
        coat_normal = _get(coat, "clearcoatNormalTexture")
        sp, cc = "KHR_materials_specular", "KHR_materials_clearcoat"
        layers = {
            "specular_factor": self._number(
                _get(spec, "specularFactor"), 1.0, f"{sp}.specularFactor", mat, 0, 1
            ),
            "specular_texture": self._texture_ref(
                _get(spec, "specularTexture"), False, f"{sp}.specularTexture", mat
            ),
            # Not clamped above 1 (the extension allows it); F0 is.
            "specular_color_factor": self._vector(
                _get(spec, "specularColorFactor"),
                (1.0, 1.0, 1.0),
                f"{sp}.specularColorFactor",
                mat,
                0.0,
                None,
            ),
            "specular_color_texture": self._texture_ref(
                _get(spec, "specularColorTexture"),
                True,
                f"{sp}.specularColorTexture",
                mat,
            ),
            "clearcoat_factor": self._number(
                _get(coat, "clearcoatFactor"), 0.0, f"{cc}.clearcoatFactor", mat, 0, 1
            ),
            "clearcoat_texture": self._texture_ref(
                _get(coat, "clearcoatTexture"), False, f"{cc}.clearcoatTexture", mat
            ),
            "clearcoat_roughness_factor": self._number(
                _get(coat, "clearcoatRoughnessFactor"),
                0.0,
                f"{cc}.clearcoatRoughnessFactor",
                mat,
                0,
                1,
            ),
            "clearcoat_roughness_texture": self._texture_ref(
                _get(coat, "clearcoatRoughnessTexture"),
                False,
                f"{cc}.clearcoatRoughnessTexture",
                mat,
            ),
            "clearcoat_normal_texture": self._texture_ref(
                coat_normal,
                False,
                f"{cc}.clearcoatNormalTexture",
                mat,
                self._number(
                    _get(coat_normal, "scale"),
                    1.0,
                    f"{cc}.clearcoatNormalTexture.scale",
                    mat,
                ),
            ),
        }
        alpha_mode = m.alphaMode or "OPAQUE"
        if alpha_mode not in ("OPAQUE", "MASK", "BLEND"):
            self._warn_once(
                ("value", mat, "alphaMode"),
                "%s: %s: unknown alphaMode %r; using OPAQUE",
                self.label,
                mat,
                alpha_mode,
            )
            alpha_mode = "OPAQUE"
        cutoff = self._number(m.alphaCutoff, 0.5, "alphaCutoff", mat, 0.0, 1.0)

        normal = m.normalTexture
        occlusion = m.occlusionTexture
        material = Material(
            name=name,
            base_color_factor=base,  # type: ignore[arg-type]
            base_color_texture=self._texture_ref(
                _get(pbr, "baseColorTexture"), True, "baseColorTexture", mat
            ),
            metallic_factor=metallic,
            roughness_factor=roughness,
            metallic_roughness_texture=self._texture_ref(
                _get(pbr, "metallicRoughnessTexture"),
                False,
                "metallicRoughnessTexture",
                mat,
            ),
            normal_texture=self._texture_ref(
                normal,
                False,
                "normalTexture",
                mat,
                self._number(_get(normal, "scale"), 1.0, "normalTexture.scale", mat),
            ),
            occlusion_texture=self._texture_ref(
                occlusion,
                False,
                "occlusionTexture",
                mat,
                self._number(
                    _get(occlusion, "strength"),
                    1.0,
                    "occlusionTexture.strength",
                    mat,
                    0.0,
                    1.0,
                ),
            ),
            emissive_factor=emissive,  # type: ignore[arg-type]
            emissive_texture=self._texture_ref(
                m.emissiveTexture, True, "emissiveTexture", mat
            ),
            emissive_strength=strength,
            ior=ior,
            alpha_mode=alpha_mode,
            alpha_cutoff=cutoff,
            double_sided=bool(m.doubleSided),
            **layers,  # type: ignore[arg-type]
        )
        self._materials[index] = material
        return material

    def _fallback_material(self) -> Material:
        # One shared object, so primitives without a material batch together.
        if self._default_material is None:
            self._default_material = Material(
                name="default", metallic_factor=0.0, roughness_factor=0.5
            )
        return self._default_material

    # -- meshes ------------------------------------------------------------- #

    def _mesh(self, index: Any, owner: str) -> Mesh | None:
        if _is_index(index) and index in self._meshes:
            return self._meshes[index]
        m = self._ref(index, self.g.meshes, "mesh", owner)
        name = m.name or f"mesh{index}"
        label = f"mesh {index} ('{name}')" if m.name else f"mesh {index}"
        prims = []
        for pi, prim in enumerate(
            _objects(m.primitives, f"{label} primitives", self.label)
        ):
            built = self._primitive(prim, f"{label} primitive {pi}")
            if built is not None:
                prims.append(built)
        mesh = Mesh(prims, name=name) if prims else None
        if mesh is None:
            log.warning(
                "%s: %s has no triangles; nodes using it draw nothing",
                self.label,
                label,
            )
        self._meshes[index] = mesh
        return mesh

    def _primitive(self, prim: Any, owner: str) -> Primitive | None:
        mode = 4 if prim.mode is None else prim.mode
        if mode in _MODE_NAMES:
            log.warning(
                "%s: %s draws %s (mode %d); ember renders triangles only, skipped",
                self.label,
                owner,
                _MODE_NAMES[mode],
                mode,
            )
            return None
        if mode not in (4, 5, 6):
            raise InputError(f"{self.label}: {owner} has unknown mode {mode!r}")
        if prim.targets:
            self._ignored.add("morph targets")
        attrs = _attributes(prim)
        if "POSITION" not in attrs:
            log.warning("%s: %s has no POSITION attribute, skipped", self.label, owner)
            return None
        if "COLOR_0" in attrs:
            log.debug("%s: %s: COLOR_0 is not used", self.label, owner)

        material = (
            self._fallback_material()
            if prim.material is None
            else self._material(prim.material, owner)
        )
        if "TEXCOORD_1" not in attrs:
            for t in material.textures():
                if t.texcoord == 1:
                    self._warn_once(
                        ("no-texcoord1", owner),
                        "%s: %s has no TEXCOORD_1 but its material reads it; "
                        "TEXCOORD_0 is used instead",
                        self.label,
                        owner,
                    )
                    break
        # Meshes that differ only in material often share every accessor
        # (MetalRoughSpheres has 98); reuse the arrays and generated normals
        # and tangents instead of recomputing them per primitive.
        key = (
            mode,
            prim.indices,
            *(
                attrs.get(a)
                for a in ("POSITION", "NORMAL", "TANGENT", "TEXCOORD_0", "TEXCOORD_1")
            ),
        )
        shared = self._geometry.get(key)
        if shared is not None:
            return Primitive(
                positions=shared.positions,
                indices=shared.indices,
                normals=shared.normals,
                tangents=shared.tangents,
                uvs=shared.uvs,
                uvs1=shared.uvs1,
                material=material,
            )

        self._charge(mode, prim.indices, attrs, owner)
        positions = self._attribute(attrs["POSITION"], "POSITION", owner)
        n = len(positions)
        if n == 0:
            log.warning("%s: %s has no vertices, skipped", self.label, owner)
            return None
        arrays: dict[str, np.ndarray | None] = {
            "NORMAL": None,
            "TANGENT": None,
            "TEXCOORD_0": None,
            "TEXCOORD_1": None,
        }
        for attr in arrays:
            if attr in attrs:
                arr = self._attribute(attrs[attr], attr, owner)
                if len(arr) != n:
                    raise InputError(
                        f"{self.label}: {owner} attribute {attr} has {len(arr)} "
                        f"values but POSITION has {n}"
                    )
                arrays[attr] = arr
        if arrays["NORMAL"] is None:
            # The spec: without normals, supplied tangents must be ignored.
            arrays["TANGENT"] = None

        if prim.indices is None:
            indices = np.arange(n, dtype=np.uint32)
        else:
            indices = self._indices(prim.indices, n, owner)
        tris = self._triangulate(indices, mode, owner)
        if len(tris) == 0:
            log.warning("%s: %s has no triangles, skipped", self.label, owner)
            return None
        if arrays["NORMAL"] is not None:
            arrays["NORMAL"], bad = repair_normals(arrays["NORMAL"], positions, tris)
            if bad:
                log.warning(
                    "%s: %s attribute NORMAL (accessor %s): %d of %d normals have "
                    "zero length (or cannot be normalized); replaced by normals of "
                    "the triangles",
                    self.label,
                    owner,
                    attrs["NORMAL"],
                    bad,
                    n,
                )
        try:
            built = Primitive(
                positions=positions,
                indices=tris,
                normals=arrays["NORMAL"],
                tangents=arrays["TANGENT"],
                uvs=arrays["TEXCOORD_0"],
                uvs1=arrays["TEXCOORD_1"],
                material=material,
            )
        except ValueError as e:
            raise InputError(f"{self.label}: {owner}: {e}") from e
        self._geometry[key] = built
        return built

    def _declared(self, index: Any, what: str, owner: str) -> tuple[Any, int]:
        """``(accessor, declared count)``, read from the JSON without its data."""
        acc = self._ref(index, self.g.accessors, "accessor", f"{owner} {what}")
        count = acc.count
        if not _is_index(count):
            raise InputError(
                f"{self.label}: accessor {index} has invalid count {count!r}"
            )
        return acc, count

    def _charge(self, mode: int, indices: Any, attrs: dict, owner: str) -> None:
        """Check a primitive's declared sizes against the budget before any of
        its arrays is allocated, and count what it will keep."""
        _, n = self._declared(attrs["POSITION"], "POSITION", owner)
        for attr in ("NORMAL", "TANGENT", "TEXCOORD_0", "TEXCOORD_1"):
            if attr in attrs:
                _, count = self._declared(attrs[attr], attr, owner)
                if count != n:
                    raise InputError(
                        f"{self.label}: {owner} attribute {attr} has {count} "
                        f"values but POSITION has {n}"
                    )
        if indices is None:
            n_idx, what = n, f"POSITION (accessor {attrs['POSITION']}, {n} vertices)"
        else:
            _, n_idx = self._declared(indices, "indices", owner)
            what = (
                f"POSITION (accessor {attrs['POSITION']}, {n} vertices) and "
                f"indices (accessor {indices}, {n_idx} indices)"
            )
        # Strips and fans become a triangle list of three indices a triangle.
        tri = n_idx if mode == 4 else 3 * max(n_idx - 2, 0)
        peak = n * _PEAK_PER_VERTEX + tri * _PEAK_PER_INDEX
        if self._kept + peak > self.budget:
            before = (
                f" on top of {_size(self._kept)} for the meshes before it"
                if self._kept
                else ""
            )
            raise InputError(
                f"{self.label}: {owner}: {what} would need about {_size(peak)} to "
                f"load{before}, over the {_size(self.budget)} budget for geometry; "
                "refusing it before reading (load_gltf's budget_bytes sets another)"
            )
        uv1 = 8 if "TEXCOORD_1" in attrs else 0
        self._kept += n * (_KEPT_PER_VERTEX + uv1) + tri * _KEPT_PER_INDEX

    def _triangulate(self, idx: np.ndarray, mode: int, owner: str) -> np.ndarray:
        if mode == 4:
            extra = len(idx) % 3
            if extra:
                log.warning(
                    "%s: %s has %d indices, not a multiple of 3; dropping the last %d",
                    self.label,
                    owner,
                    len(idx),
                    extra,
                )
                idx = idx[: len(idx) - extra]
            return idx
        n = len(idx)
        if n < 3:
            return np.zeros(0, np.uint32)
        i = np.arange(n - 2)
        if mode == 5:
            # Odd triangles of a strip swap two vertices to keep the winding.
            odd = i & 1
            a, b, c = idx[i], idx[i + 1 + odd], idx[i + 2 - odd]
        else:
            a, b, c = idx[i + 1], idx[i + 2], np.full(n - 2, idx[0], np.uint32)
        tri = np.stack([a, b, c], axis=1)
        # Repeated indices are how strips restart; those triangles have no area.
        keep = (a != b) & (b != c) & (a != c)
        return np.ascontiguousarray(tri[keep], dtype=np.uint32).reshape(-1)

    # -- cameras, lights ---------------------------------------------------- #

    def _camera(self, index: Any, owner: str) -> Camera | None:
        if _is_index(index) and index in self._cameras:
            return self._cameras[index]
        cam = self._ref(index, self.g.cameras, "camera", owner)
        name = cam.name or f"camera{index}"
        what = f"{self.label}: camera {index} ('{name}')"
        result: Camera | None = None
        kind = cam.type or ("orthographic" if cam.orthographic else "perspective")
        p = cam.perspective
        if kind == "orthographic":
            log.warning(
                "%s is orthographic; ember has perspective cameras only, skipped", what
            )
        elif kind != "perspective" or p is None:
            log.warning("%s has unknown type %r, skipped", what, cam.type)
        else:
            aspect = _get(p, "aspectRatio")
            if aspect is not None and not (
                isinstance(aspect, (int, float)) and aspect > 0
            ):
                log.warning("%s: invalid aspectRatio %r ignored", what, aspect)
                aspect = None
            try:
                zfar = _get(p, "zfar")
                result = Camera(
                    yfov=float(_get(p, "yfov")),
                    znear=float(_get(p, "znear")),
                    zfar=None if zfar is None else float(zfar),
                    aspect=None if aspect is None else float(aspect),
                    name=name,
                )
            except (TypeError, ValueError) as e:
                log.warning("%s is invalid (%s), skipped", what, e)
        self._cameras[index] = result
        return result

    def _light(self, index: Any, owner: str) -> Light | None:
        if _is_index(index) and index in self._lights:
            return self._lights[index]
        top = (self.g.extensions or {}).get("KHR_lights_punctual") or {}
        d = self._ref(index, top.get("lights"), "KHR_lights_punctual light", owner)
        if not isinstance(d, dict):
            raise InputError(f"{self.label}: light {index} is not a JSON object")
        name = d.get("name") or f"light{index}"
        spot = d.get("spot") or {}
        extras = d.get("extras")
        cast = extras.get("cast_shadows", True) if isinstance(extras, dict) else True
        if not isinstance(cast, bool):
            raise InputError(
                f"{self.label}: KHR_lights_punctual light {index} ('{name}') "
                f"extras.cast_shadows must be true or false, got {cast!r}"
            )
        result: Light | None = None
        try:
            rng = d.get("range")
            result = Light(
                kind=d.get("type"),
                color=tuple(float(c) for c in d.get("color", (1.0, 1.0, 1.0))),
                intensity=float(d.get("intensity", 1.0)),
                range=None if rng is None else float(rng),
                inner_cone_angle=float(spot.get("innerConeAngle", 0.0)),
                outer_cone_angle=float(spot.get("outerConeAngle", math.pi / 4)),
                cast_shadows=cast,
                name=name,
            )
            if len(result.color) != 3:
                raise ValueError(f"color needs 3 numbers, got {result.color}")
        except (TypeError, ValueError, AttributeError) as e:
            # A negative intensity or range has no meaning to fall back from:
            # refuse the file and say which light, rather than drop it.
            raise InputError(
                f"{self.label}: KHR_lights_punctual light {index} ('{name}') is "
                f"invalid: {e}"
            ) from None
        self._lights[index] = result
        return result

    # -- nodes -------------------------------------------------------------- #

    def _transform(self, nd: Any, node: Node, what: str) -> None:
        def vec(value: Any, n: int, field: str) -> tuple[float, ...] | None:
            if value is None:
                return None
            arr = np.asarray(value, dtype=np.float64).reshape(-1)
            if arr.shape != (n,) or not np.isfinite(arr).all():
                raise InputError(
                    f"{self.label}: {what} {field} must be {n} finite numbers, "
                    f"got {value!r}"
                )
            if field == "rotation":
                # A unit quaternion (glTF 2.0, 5.25): normalised here, scaled
                # first so that huge components do not overflow to inf / inf.
                big = float(np.abs(arr).max())
                unit = arr / big if big > 0 else arr
                length = float(np.linalg.norm(unit)) * big
                if not big > 0:
                    raise InputError(
                        f"{self.label}: {what} rotation must be a unit quaternion, "
                        f"got {value!r}"
                    )
                if abs(length - 1.0) > 1e-3:
                    log.warning(
                        "%s: %s rotation %r is not a unit quaternion; normalised",
                        self.label,
                        what,
                        value,
                    )
                arr = unit / np.linalg.norm(unit)
            if (
                field in ("matrix", "translation", "scale")
                and np.abs(arr).max() > MAX_COORDINATE
            ):
                raise InputError(
                    f"{self.label}: {what} {field} must stay within "
                    f"+-{MAX_COORDINATE:g} (the GPU squares distances in 32-bit "
                    f"floats), got {value!r}"
                )
            return tuple(float(x) for x in arr)

        matrix = vec(nd.matrix, 16, "matrix")
        if matrix is not None:
            m = np.array(matrix, np.float64).reshape(4, 4).T  # glTF is column-major
            if not np.array_equal(m, np.eye(4)):
                node.matrix = m
                return
        t = vec(nd.translation, 3, "translation")
        r = vec(nd.rotation, 4, "rotation")
        s = vec(nd.scale, 3, "scale")
        if t is not None:
            node.translation = t  # type: ignore[assignment]
        if r is not None:
            node.rotation = r  # type: ignore[assignment]
        if s is not None:
            node.scale = s  # type: ignore[assignment]

    def _build_nodes(self) -> list[Node]:
        g = self.g
        gnodes = g.nodes or []
        count = len(gnodes)
        parent: list[int | None] = [None] * count
        for i, nd in enumerate(gnodes):
            for c in nd.children or []:
                self._ref(c, gnodes, "node", f"node {i} children")
                if c == i or parent[c] is not None:
                    raise InputError(
                        f"{self.label}: node {c} has more than one parent "
                        f"(or is its own child); glTF nodes must form trees"
                    )
                parent[c] = i
        # With one parent each, a cycle is a parent chain that returns to itself.
        # Each chain is walked once (iteratively), which also gives every
        # node's depth below its root.
        state = [0] * count
        depth = [0] * count
        for i in range(count):
            path, j = [], i
            while j is not None and state[j] == 0:
                state[j] = 1
                path.append(j)
                j = parent[j]
            if j is not None and state[j] == 1:
                raise InputError(f"{self.label}: node {j} is its own ancestor")
            d = -1 if j is None else depth[j]
            for k in reversed(path):
                d += 1
                if d >= MAX_NODE_DEPTH:
                    raise InputError(
                        f"{self.label}: node {k} is nested {d + 1} levels deep; "
                        f"ember reads node hierarchies up to {MAX_NODE_DEPTH} "
                        "levels deep"
                    )
                depth[k] = d
                state[k] = 2

        scene_index = g.scene
        if scene_index is None and g.scenes:
            scene_index = 0
        if scene_index is not None:
            sc = self._ref(scene_index, g.scenes, "scene", "the 'scene' field")
            roots = list(sc.nodes or [])
            for r in roots:
                self._ref(r, gnodes, "node", f"scene {scene_index}")
        else:
            roots = [i for i in range(count) if parent[i] is None]

        built: dict[int, Node] = {}

        def build(i: int) -> Node:
            nd = gnodes[i]
            what = f"node {i}" + (f" ('{nd.name}')" if nd.name else "")
            node = Node(name=nd.name or f"node{i}")
            self._transform(nd, node, what)
            if nd.mesh is not None:
                node.mesh = self._mesh(nd.mesh, what)
            if nd.camera is not None:
                node.camera = self._camera(nd.camera, what)
            ext = (nd.extensions or {}).get("KHR_lights_punctual")
            if ext is not None:
                node.light = self._light(_get(ext, "light"), what)
            if nd.skin is not None:
                self._ignored.add("skins")
            built[i] = node
            return node

        self._built = built
        # Iterative, so deep hierarchies do not hit the recursion limit.
        out = []
        expanded: set[int] = set()
        for r in roots:
            out.append(built[r] if r in built else build(r))
            stack = [r]
            while stack:
                i = stack.pop()
                if i in expanded:
                    continue
                expanded.add(i)
                for c in gnodes[i].children or []:
                    if c not in built:
                        build(c)
                    built[i].children.append(built[c])
                    stack.append(c)
        return out
