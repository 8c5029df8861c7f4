"""A deterministic fuzz run of ember's input readers through the ``ember`` command.

Every case is a small valid file made in code (a GLB and a glTF written by
ember's own exporter, ``.cube`` and ``.3dl`` LUTs, ``.hdr``, EXR and PNG images
and a LUT strip PNG) with one mutation applied: byte flips, truncation, chunk
and length-field corruption, huge numbers, NaN and Inf, swapped types, deep
nesting in the JSON, bad header fields in the images, decompression bombs.
The mutated file goes through ``ember.cli.main.main`` exactly as a user would
give it (a 32x18 render, ``ember post`` at the image's own size, ``ember post
--lut`` for LUTs, ``ember lut import`` for strips). Each outcome is one of

* ``rendered``: exit 0;
* ``clean``: exit 2 with exactly one ``ember: error:`` line, not an internal one;
* ``internal``: exit 1 (``ember: error: internal: ...``);
* ``traceback``: an exception out of ``main``, another exit status, or exit 2
  without exactly one error line;
* ``crash``: the process died (a signal, an abort in native code);
* ``hang``: the case ran past its time limit;
* ``memory``: a ``MemoryError`` under the worker's address-space limit.

Only the first two are acceptable. Cases run in worker processes (``spawn``, so
a GPU context of the calling process is never forked), each with its own wgpu
device that is set up once and reused for all its cases; a worker's address
space is capped with ``RLIMIT_AS`` so that a bomb fails one case instead of the
machine, and a worker past the per-case time limit is killed and replaced.

Case ``i`` of kind ``k`` under seed ``s`` depends on ``(s, k, i)`` only, so any
case can be rebuilt alone: ``python benchmarks/fuzz.py --seed s --kinds k
--case i --keep DIR`` writes it out and runs it again.
"""

from __future__ import annotations

import base64
import contextlib
import functools
import io
import json
import math
import multiprocessing as mp
import os
import random
import re
import resource
import shutil
import struct
import sys
import tempfile
import time
import traceback
import zlib
from collections import Counter
from dataclasses import dataclass, field
from multiprocessing.connection import wait as wait_conns
from pathlib import Path

KINDS = ("glb", "gltf", "cube", "3dl", "hdr", "exr", "png", "strip")
OUTCOMES = ("rendered", "clean", "internal", "traceback", "crash", "hang", "memory")
FAILURES = frozenset(OUTCOMES[2:])

#: Size of every render and of the images that are post-processed.
WIDTH, HEIGHT = 32, 18
#: Extra address space a worker may map for one case on top of what it maps once
#: warmed up (its GPU device, compiled pipelines and libraries: about 1.7 GB).
MEMORY_BUDGET = 4 << 30
#: A case hangs when its worker has used the per-case limit in CPU seconds (so
#: that a busy machine, which slows every case, does not turn slow cases into
#: hangs), or this many times the limit on the wall clock.
WALL_FACTOR = 5
#: How often (seconds) running workers are checked against the limits.
POLL = 0.25


# -- seed files ---------------------------------------------------------------


@dataclass
class Seed:
    """A valid input file and the files it refers to (kept unchanged)."""

    name: str
    data: bytes
    sidecars: dict[str, bytes] = field(default_factory=dict)


def _tiny_scene():
    """A scene touching every part of the glTF reader that a render uses: a
    textured box with a normal map, a metallic-roughness plane, a child node with
    a matrix, directional, point and spot lights and a camera."""
    import numpy as np

    from ember.scene import shapes
    from ember.scene.demo import checker_texture
    from ember.scene.model import (
        Camera,
        Light,
        Material,
        Mesh,
        Node,
        Sampler,
        Scene,
        Texture,
        TextureRef,
    )

    checker = checker_texture(size=8, checks=2, grout=1)
    flat = np.zeros((4, 4, 4), np.uint8)
    flat[...] = (128, 128, 255, 255)
    normal = Texture(image=flat, srgb=False, sampler=Sampler(), name="flat_normal")
    boxy = Material(
        name="checker",
        base_color_texture=TextureRef(checker),
        normal_texture=TextureRef(normal),
    )
    ground = Material(name="ground", metallic_factor=0.2, roughness_factor=0.7)
    box = Mesh(name="box", primitives=[shapes.box((1, 1, 1), material=boxy)])
    plane = Mesh(name="plane", primitives=[shapes.plane((4, 4), material=ground)])
    child = Node(name="child", mesh=box, matrix=np.diag([0.5, 0.5, 0.5, 1.0]))
    child.matrix[:3, 3] = (1.0, 0.25, 0.0)
    eye, target = (2.5, 2.0, 3.0), (0.0, 0.3, 0.0)
    return Scene(
        name="fuzz",
        nodes=[
            Node(name="box", mesh=box, translation=(0, 0.5, 0), children=[child]),
            Node(name="ground", mesh=plane),
            Node(
                name="sun",
                rotation=shapes.look_at_rotation((1, 2, 1), (0, 0, 0)),
                light=Light(kind="directional", intensity=3.0, name="sun"),
            ),
            Node(
                name="lamp",
                translation=(-1, 1.5, 1),
                light=Light(kind="point", intensity=5.0, range=4.0, name="lamp"),
            ),
            Node(
                name="spot",
                translation=(0, 2.5, 0),
                rotation=shapes.look_at_rotation((0, 2.5, 0), (0, 0, 0)),
                light=Light(
                    kind="spot",
                    intensity=8.0,
                    inner_cone_angle=0.2,
                    outer_cone_angle=0.5,
                    name="spot",
                ),
            ),
            Node(
                name="main",
                translation=eye,
                rotation=shapes.look_at_rotation(eye, target),
                camera=Camera(yfov=0.8, name="main"),
            ),
        ],
    )


def _split_glb(data: bytes) -> tuple[dict, bytes]:
    n = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + n])
    m = struct.unpack_from("<I", data, 20 + n)[0]
    return doc, data[28 + n : 28 + n + m]


def pack_glb(json_bytes: bytes, bin_bytes: bytes | None) -> bytes:
    """A GLB container with correct lengths and padding (glTF 2.0, section 4.4)."""
    js = json_bytes + b" " * (-len(json_bytes) % 4)
    out = struct.pack("<II", len(js), 0x4E4F534A) + js
    if bin_bytes is not None:
        bb = bin_bytes + b"\0" * (-len(bin_bytes) % 4)
        out += struct.pack("<II", len(bb), 0x004E4942) + bb
    return struct.pack("<III", 0x46546C67, 2, 12 + len(out)) + out


def rle_rgbe_bytes(rgbe) -> bytes:
    """New-style run-length RGBE (Radiance's format, as in Ward's rgbe.c).

    Each scanline: 2, 2, width (16-bit), then each of the 4 channels as runs
    (count | 128, value) of repeats and literal dumps (count, values...).
    """
    h, w, _ = rgbe.shape
    out = [f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode()]
    for y in range(h):
        out.append(bytes([2, 2, w >> 8, w & 0xFF]))
        for c in range(4):
            row = rgbe[y, :, c].tobytes()
            x = 0
            while x < w:
                run = 1
                while x + run < w and run < 127 and row[x + run] == row[x]:
                    run += 1
                if run >= 3:
                    out.append(bytes([128 + run, row[x]]))
                    x += run
                else:
                    n = min(128, w - x)
                    out.append(bytes([n]) + row[x : x + n])
                    x += n
    return b"".join(out)


def _hdr_rle(image) -> bytes:
    """A new-style run-length encoded Radiance file (flat files come from
    ``write_hdr``), so that the reader's run decoder is reached too. The
    encoding follows Greg Ward's description in Graphics Gems II, "Real Pixels":
    per scanline ``2 2 W_hi W_lo``, then each of R, G, B, E as runs (count + 128,
    then the byte) and literal dumps (count <= 128, then the bytes)."""
    import numpy as np

    rgb = np.asarray(image, np.float64)
    m = rgb.max(axis=2)
    mant, exp = np.frexp(m)
    ok = m > 1e-32
    scale = np.where(ok, mant * 256.0 / np.where(ok, m, 1.0), 0.0)
    rgbe = np.zeros((*m.shape, 4), np.uint8)
    rgbe[..., :3] = np.clip(rgb * scale[..., None], 0, 255).astype(np.uint8)
    rgbe[..., 3] = np.where(ok, exp + 128, 0).astype(np.uint8)
    return rle_rgbe_bytes(rgbe)


@functools.cache
def build_seeds() -> dict[str, list[Seed]]:
    """The valid files every case starts from, by kind (made once a process;
    cases copy before they change anything)."""
    import numpy as np

    from ember.effects.grading.lut import Lut3D, format_cube, identity_table
    from ember.effects.grading.lut import write_3dl, write_strip
    from ember.imageio import write_exr, write_hdr, write_png16
    from ember.io import save_png
    from ember.scene.export import write_glb

    seeds: dict[str, list[Seed]] = {k: [] for k in KINDS}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_glb(_tiny_scene(), d / "s.glb")
        glb = (d / "s.glb").read_bytes()
        seeds["glb"].append(Seed("scene.glb", glb))

        doc, binary = _split_glb(glb)
        inline = json.loads(json.dumps(doc))
        inline["buffers"][0]["uri"] = (
            "data:application/octet-stream;base64," + base64.b64encode(binary).decode()
        )
        seeds["gltf"].append(Seed("inline.gltf", json.dumps(inline).encode()))
        external = json.loads(json.dumps(doc))
        external["buffers"][0]["uri"] = "scene.bin"
        seeds["gltf"].append(
            Seed(
                "external.gltf",
                json.dumps(external, indent=1).encode(),
                {"scene.bin": binary},
            )
        )

        x = np.linspace(0.0, 1.0, 16)
        graded = identity_table(16) ** 1.1
        seeds["cube"].append(Seed("look.cube", format_cube(Lut3D(graded)).encode()))
        shaper = np.stack([np.sqrt(x)] * 3, axis=1)
        shaped = Lut3D(graded, shaper=shaper, shaper_min=0.0, shaper_max=2.0)
        seeds["cube"].append(Seed("shaper.cube", format_cube(shaped).encode()))
        write_3dl(Lut3D(identity_table(17) ** 0.9), d / "look.3dl")
        seeds["3dl"].append(Seed("look.3dl", (d / "look.3dl").read_bytes()))

        yy, xx = np.mgrid[0:HEIGHT, 0:WIDTH]
        img = np.stack(
            [xx / WIDTH * 4.0, yy / HEIGHT * 2.0, np.full(xx.shape, 0.5)], -1
        ).astype(np.float32)
        write_hdr(d / "flat.hdr", img)
        seeds["hdr"].append(Seed("flat.hdr", (d / "flat.hdr").read_bytes()))
        seeds["hdr"].append(Seed("rle.hdr", _hdr_rle(img)))
        write_exr(d / "i.exr", img)
        seeds["exr"].append(Seed("image.exr", (d / "i.exr").read_bytes()))
        write_png16(d / "i16.png", img / 4.0, cicp=(1, 13, 0, 1))
        seeds["png"].append(Seed("image16.png", (d / "i16.png").read_bytes()))
        save_png((np.clip(img / 4.0, 0, 1) * 255).astype(np.uint8), d / "i8.png")
        seeds["png"].append(Seed("image8.png", (d / "i8.png").read_bytes()))
        write_strip(Lut3D(graded), d / "strip.png")
        seeds["strip"].append(Seed("strip.png", (d / "strip.png").read_bytes()))
        # The base image for LUT cases.
        seeds["_base"] = [Seed("base.hdr", (d / "flat.hdr").read_bytes())]
    return seeds


# -- mutations ----------------------------------------------------------------

HUGE_INTS = (-1, 0, 1, 3, 255, 65536, 2**31 - 1, 2**31, 2**32 + 1, 2**53 + 1, 2**64)
HUGE_FLOATS = (math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-320, -0.0, 0.5)
WRONG_TYPES = ("x", "", [], {}, None, True, [1, 2, 3], {"a": 1}, 3.5, [[]])
INDEX_KEYS = frozenset(
    "buffer bufferView index source sampler mesh camera scene material indices "
    "light POSITION NORMAL TANGENT TEXCOORD_0 TEXCOORD_1 COLOR_0".split()
)
SIZE_KEYS = frozenset("count byteOffset byteLength byteStride".split())
ENUMS = {
    "componentType": (5120, 5121, 5122, 5123, 5125, 5126, 0, 5124, 9999),
    "type": ("SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT3", "MAT4", "VEC5"),
    "mode": (0, 1, 2, 3, 4, 5, 6, 7, -1),
    "target": (34962, 34963, 0, 1),
    "magFilter": (9728, 9729, 0),
    "minFilter": (9984, 9987, 1),
    "wrapS": (10497, 33071, 33648, 7),
    "alphaMode": ("OPAQUE", "MASK", "BLEND", "GLASS"),
}


def _paths(obj, prefix=()):
    """Every (path, value) in a JSON document, containers included."""
    yield prefix, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


def _set(doc, path, value):
    if not path:
        return value
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    parent[path[-1]] = value
    return doc


def _where(path) -> str:
    return "/".join(str(p) for p in path) or "<root>"


def mutate_json(doc, rng: random.Random) -> tuple[str, bytes]:
    """One structural mutation of a glTF document; returns (description, text)."""
    doc = json.loads(json.dumps(doc))
    entries = list(_paths(doc))
    leaves = [(p, v) for p, v in entries if p and not isinstance(v, (dict, list))]
    ops = "number number type delete index index size size enum nest cycle uri "
    op = rng.choice((ops + "extension sparse empty").split())
    placeholder = None
    if op == "number":
        nums = [(p, v) for p, v in leaves if isinstance(v, (int, float))]
        p, _ = rng.choice(nums)
        value = rng.choice(HUGE_INTS + HUGE_FLOATS)
        desc = f"{_where(p)} = {value!r}"
        doc = _set(doc, p, value)
    elif op == "type":
        p, _ = rng.choice([e for e in entries if e[0]])
        value = rng.choice(WRONG_TYPES)
        desc = f"{_where(p)} = {value!r} (type swap)"
        doc = _set(doc, p, value)
    elif op == "delete":
        dicts = [(p, v) for p, v in entries if isinstance(v, dict) and v]
        p, d = rng.choice(dicts)
        key = rng.choice(sorted(d))
        del d[key]
        desc = f"delete {_where((*p, key))}"
    elif op in ("index", "size"):
        keys = INDEX_KEYS if op == "index" else SIZE_KEYS
        cands = [(p, v) for p, v in leaves if p[-1] in keys]
        if op == "index":
            cands += [(p, v) for p, v in leaves if len(p) > 1 and p[-2] == "children"]
            cands += [(p, v) for p, v in leaves if len(p) > 1 and p[-2] == "nodes"]
        p, v = rng.choice(cands)
        value = rng.choice(
            (v + 1, v - 1, v + 1000, -1, 2**31 - 1, 2**32, 10**30, v * 2 + 7, 1.5)
        )
        desc = f"{_where(p)} = {value!r} (was {v!r})"
        doc = _set(doc, p, value)
    elif op == "enum":
        cands = [(p, v) for p, v in leaves if p[-1] in ENUMS]
        p, v = rng.choice(cands)
        value = rng.choice(ENUMS[p[-1]])
        desc = f"{_where(p)} = {value!r} (was {v!r})"
        doc = _set(doc, p, value)
    elif op == "nest":
        p, _ = rng.choice([e for e in entries if e[0]])
        depth = rng.choice((64, 5000, 200_000))
        kind = rng.choice("[{")
        placeholder = (
            "[" * depth + "]" * depth
            if kind == "["
            else '{"a":' * depth + "1" + "}" * depth
        )
        desc = f"{_where(p)} = {kind}x{depth} nesting"
        doc = _set(doc, p, "\0NEST\0")
    elif op == "cycle":
        nodes = doc.get("nodes", [])
        parents = [i for i, n in enumerate(nodes) if n.get("children")]
        i = rng.choice(parents)
        if rng.random() < 0.5:
            nodes[i]["children"].append(i)
            desc = f"nodes/{i} is its own child"
        else:
            child = nodes[i]["children"][0]
            nodes[child].setdefault("children", []).append(i)
            nodes.append({"name": "second parent", "children": [child]})
            desc = f"nodes/{i} and nodes/{child} form a cycle"
    elif op == "uri":
        owners = [("buffers", 0)] + [("images", i) for i in range(len(doc["images"]))]
        group, i = rng.choice(owners)
        value = rng.choice(
            (
                "data:application/octet-stream;base64,!!!!",
                "data:application/octet-stream;base64," + "A" * 10,
                "data:image/png;base64,iVBORw0KGgo=",
                "data:;base64,",
                "/etc/passwd",
                "../../../../../etc/hostname",
                "missing.bin",
                "http://example.invalid/x.bin",
                "%ZZ",
                "",
                ".",
                "a" * 5000,
            )
        )
        if group == "images":
            doc["images"][i].pop("bufferView", None)
            doc["images"][i].pop("mimeType", None)
        doc[group][i]["uri"] = value
        desc = f"{group}/{i}/uri = {value[:48]!r}"
    elif op == "extension":
        ext = rng.choice(("KHR_draco_mesh_compression", "EXT_meshopt", "X_unknown", 7))
        doc.setdefault("extensionsRequired", []).append(ext)
        doc.setdefault("extensionsUsed", []).append(ext)
        desc = f"extensionsRequired += {ext!r}"
    elif op == "sparse":
        i = rng.randrange(len(doc["accessors"]))
        count = rng.choice((1, 3, 2**31 - 1, 10**9))
        doc["accessors"][i]["sparse"] = {
            "count": count,
            "indices": {"bufferView": 0, "componentType": 5125},
            "values": {"bufferView": 0},
        }
        desc = f"accessors/{i}/sparse with count {count}"
    else:
        lists = [(p, v) for p, v in entries if isinstance(v, list) and v and p]
        p, _ = rng.choice(lists)
        doc = _set(doc, p, [])
        desc = f"{_where(p)} = []"
    text = json.dumps(doc, allow_nan=True)
    if placeholder is not None:
        text = text.replace('"\\u0000NEST\\u0000"', placeholder)
    return desc, text.encode()


def mutate_bytes(
    data: bytes, rng: random.Random, *, head: int = 0
) -> tuple[str, bytes]:
    """A generic byte-level mutation; ``head`` > 0 aims half of them at the first
    ``head`` bytes, where the headers are."""
    b = bytearray(data)
    n = len(b)

    def pos() -> int:
        if head and rng.random() < 0.5:
            return rng.randrange(min(head, n))
        return rng.randrange(n)

    op = rng.choice(("flip", "flip", "truncate", "truncate", "insert", "delete", "dup"))
    if op == "flip":
        k = rng.choice((1, 1, 2, 4, 16))
        where = sorted(pos() for _ in range(k))
        for i in where:
            b[i] ^= 1 << rng.randrange(8)
        return f"flip {k} bit(s) at {where[:4]}", bytes(b)
    if op == "truncate":
        i = pos()
        return f"truncate at {i} of {n}", bytes(b[:i])
    if op == "insert":
        i = pos()
        junk = bytes(rng.randrange(256) for _ in range(rng.choice((1, 4, 64))))
        return f"insert {len(junk)} bytes at {i}", bytes(b[:i] + junk + b[i:])
    if op == "delete":
        i = pos()
        k = rng.choice((1, 4, 64))
        return f"delete {k} bytes at {i}", bytes(b[:i] + b[i + k :])
    i = pos()
    k = rng.choice((4, 64, 1024))
    return f"duplicate {k} bytes at {i}", bytes(b[: i + k] + b[i : i + k] + b[i + k :])


def mutate_glb(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    doc, binary = _split_glb(data)
    r = rng.random()
    if r < 0.45:
        desc, js = mutate_json(doc, rng)
        return "JSON chunk: " + desc, pack_glb(js, binary)
    if r < 0.7:
        b = bytearray(data)
        json_len = struct.unpack_from("<I", data, 12)[0]
        fields = {
            "magic": 0,
            "version": 4,
            "total length": 8,
            "JSON chunk length": 12,
            "JSON chunk type": 16,
            "BIN chunk length": 20 + json_len,
            "BIN chunk type": 24 + json_len,
        }
        name = rng.choice(sorted(fields))
        old = struct.unpack_from("<I", data, fields[name])[0]
        value = rng.choice((0, 1, old - 1, old + 1, old + 4, old * 2, 2**31, 2**32 - 1))
        value %= 2**32
        struct.pack_into("<I", b, fields[name], value)
        return f"{name} = {value} (was {old})", bytes(b)
    if r < 0.8:
        # Binary chunk cut short, lengths kept consistent: accessors overrun it.
        keep = rng.randrange(len(binary))
        return f"BIN chunk cut to {keep} bytes", pack_glb(
            json.dumps(doc).encode(), binary[:keep]
        )
    if r < 0.85:
        return "no BIN chunk", pack_glb(json.dumps(doc).encode(), None)
    return mutate_bytes(data, rng, head=64)


def mutate_gltf(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    if rng.random() < 0.75:
        return mutate_json(json.loads(data), rng)
    if rng.random() < 0.3:
        return "invalid UTF-8", data[:40] + b"\xff\xfe\xc3" + data[40:]
    return mutate_bytes(data, rng)


_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
LUT_NUMBERS = (
    b"nan", b"NaN", b"inf", b"-inf", b"Infinity", b"1e309", b"-1e309", b"1e38",
    b"-0", b"1e-45", b"99999999999999999999", b"0x10", b"1,5", b"abc", b"",
    b"4294967297", b"-2147483649", b"1.5.5",
)  # fmt: skip


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


def mutate_lut_text(data: bytes, rng: random.Random, kind: str) -> tuple[str, bytes]:
    lines = _lines(data)
    r = rng.random()
    if r < 0.3:
        # A number replaced with NaN, Inf, a huge value or junk.
        m = _NUMBER.search(data, rng.randrange(len(data))) or _NUMBER.search(data)
        value = rng.choice(LUT_NUMBERS)
        line = data.count(b"\n", 0, m.start()) + 1
        desc = f"line {line}: {m.group().decode()} -> {value.decode()!r}"
        return desc, data[: m.start()] + value + data[m.end() :]
    if r < 0.5:
        # A keyword line with another value.
        if kind == "cube":
            key = rng.choice(
                (b"LUT_3D_SIZE", b"LUT_1D_SIZE", b"DOMAIN_MIN", b"DOMAIN_MAX",
                 b"LUT_3D_INPUT_RANGE", b"LUT_1D_INPUT_RANGE", b"TITLE")
            )  # fmt: skip
            value = rng.choice(
                (b"0", b"1", b"2", b"15", b"66", b"65", b"1000000", b"-1", b"2.5",
                 b"x", b"", b"0 0", b"1 1 1", b"nan nan nan", b"1 0", b"inf 0 0",
                 b'"' + b"t" * 100_000, b"1e308 1e308 1e308", b"2 2 2")
            )  # fmt: skip
            idx = [i for i, ln in enumerate(lines) if ln.startswith(key)]
            if idx:
                i = rng.choice(idx)
                lines[i] = key + b" " + value
                desc = f"{key.decode()} {value[:20].decode()!r}"
            else:
                i = rng.randrange(min(4, len(lines)))
                lines.insert(i, key + b" " + value)
                desc = (
                    f"inserted {key.decode()} {value[:20].decode()!r} at line {i + 1}"
                )
        else:
            mesh_i = next(i for i, ln in enumerate(lines) if ln.startswith(b"Mesh"))
            if rng.random() < 0.5:
                value = rng.choice(
                    (b"Mesh 0 12", b"Mesh 30 12", b"Mesh -1 99", b"Mesh 4 0",
                     b"Mesh 4 64", b"Mesh x y", b"Mesh 4", b"Mesh 4 12 12")
                )  # fmt: skip
                lines[mesh_i] = value
                desc = f"header {value.decode()!r}"
            else:
                mesh = lines[mesh_i + 1].split()
                op = rng.choice(("short", "long", "unsorted", "huge", "zero"))
                if op == "short":
                    mesh = mesh[:-1]
                elif op == "long":
                    mesh = [*mesh, mesh[-1]]
                elif op == "unsorted":
                    mesh[1], mesh[2] = mesh[2], mesh[1]
                elif op == "huge":
                    mesh[-1] = b"99999999999"
                else:
                    mesh = [b"0"] * len(mesh)
                lines[mesh_i + 1] = b" ".join(mesh)
                desc = f"mesh line {op}"
        return desc, b"\n".join(lines)
    if r < 0.7:
        op = rng.choice(("drop", "dup", "swap", "extra", "cut"))
        i = rng.randrange(len(lines))
        if op == "drop":
            del lines[i]
        elif op == "dup":
            lines.insert(i, lines[i])
        elif op == "swap":
            j = rng.randrange(len(lines))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "extra":
            lines.insert(i, b"0.5 0.5 0.5 0.5" if rng.random() < 0.5 else b"0.5")
        else:
            lines = lines[:i]
        return f"{op} line {i + 1}", b"\n".join(lines)
    if r < 0.8:
        op = rng.choice(("crlf", "bom", "latin1", "nul", "tabs"))
        if op == "crlf":
            return "CRLF line ends", data.replace(b"\n", b"\r\n")
        if op == "bom":
            return "UTF-8 BOM", b"\xef\xbb\xbf" + data
        if op == "latin1":
            return "a Latin-1 byte in a comment", b"# caf\xe9\n" + data
        if op == "nul":
            return "NUL bytes", data.replace(b" ", b"\0", 5)
        return "tabs between numbers", data.replace(b" ", b"\t")
    return mutate_bytes(data, rng, head=256)


def _png_chunks(data: bytes) -> list[list]:
    chunks, pos = [], 8
    while pos + 8 <= len(data):
        n = struct.unpack_from(">I", data, pos)[0]
        chunks.append([data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + n]])
        pos += 12 + n
    return chunks


def _png(chunks) -> bytes:
    out = b"\x89PNG\r\n\x1a\n"
    for kind, payload in chunks:
        crc = zlib.crc32(kind + payload) & 0xFFFFFFFF
        out += struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", crc)
    return out


_BOMBS: dict[int, bytes] = {}


def _zeros_deflated(n: int) -> bytes:
    """``n`` zero bytes deflated (cached: a few hundred KB per 100 MB)."""
    if n not in _BOMBS:
        c = zlib.compressobj(9)
        block = bytes(1 << 20)
        parts = [c.compress(block) for _ in range(n >> 20)]
        parts += [c.compress(bytes(n & ((1 << 20) - 1))), c.flush()]
        _BOMBS[n] = b"".join(parts)
    return _BOMBS[n]


def mutate_png(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    chunks = _png_chunks(data)
    ihdr = chunks[0][1]
    w, h, depth, ctype, comp, filt, lace = struct.unpack(">IIBBBBB", ihdr)
    r = rng.random()
    if r < 0.35:
        # IHDR fields changed, CRC kept right so the reader sees the values.
        name = rng.choice(("width", "height", "depth", "colour type", "interlace"))
        vals = {
            "width": (0, 1, w + 1, w * 2, 65535, 2**31 - 1, 2**32 - 1),
            "height": (0, 1, h + 1, h * 2, 65535, 2**31 - 1, 2**32 - 1),
            "depth": (1, 2, 4, 8, 16, 3, 32),
            "colour type": (0, 2, 3, 4, 6, 1, 7),
            "interlace": (1, 2),
        }
        value = rng.choice(vals[name])
        names = ("width", "height", "depth", "colour type", "interlace")
        fields = dict(zip(names, (w, h, depth, ctype, lace), strict=True))
        fields[name] = value
        chunks[0][1] = struct.pack(
            ">IIBBBBB", fields["width"], fields["height"], fields["depth"],
            fields["colour type"], comp, filt, fields["interlace"],
        )  # fmt: skip
        return f"IHDR {name} = {value}", _png(chunks)
    if r < 0.45:
        # Rows with other filter types, recompressed.
        idat = b"".join(p for k, p in chunks if k == b"IDAT")
        raw = bytearray(zlib.decompress(idat))
        stride = len(raw) // h
        f = rng.choice((1, 2, 3, 4, 5, 255))
        rows = rng.sample(range(h), k=rng.choice((1, h)))
        for y in rows:
            raw[y * stride] = f
        chunks = [c for c in chunks if c[0] != b"IDAT"]
        chunks.insert(-1, [b"IDAT", zlib.compress(bytes(raw))])
        return f"filter type {f} on {len(rows)} row(s)", _png(chunks)
    if r < 0.5:
        # Sizes past the GPU's texture limit (16384), with data that fits them.
        w2, h2 = rng.choice(((20000, 1), (1, 20000), (16385, 2), (2, 70000)))
        raw = bytearray(h2 * (w2 * 6 + 1))
        ihdr = struct.pack(">IIBBBBB", w2, h2, 16, 2, 0, 0, 0)
        chunks = [[b"IHDR", ihdr], [b"IDAT", zlib.compress(bytes(raw))], [b"IEND", b""]]
        return f"a valid {w2}x{h2} 16-bit image", _png(chunks)
    if r < 0.55:
        # A decompression bomb: the header is unchanged, the data inflates to
        # 256 MB from a quarter of a megabyte.
        chunks = [c for c in chunks if c[0] != b"IDAT"]
        chunks.insert(-1, [b"IDAT", _zeros_deflated(256 << 20)])
        return "IDAT inflates to 256 MB", _png(chunks)
    if r < 0.65:
        op = rng.choice(
            ("no IEND", "no IDAT", "IDAT cut", "length field", "bad CRC", "cICP")
        )
        if op == "no IEND":
            chunks = [c for c in chunks if c[0] != b"IEND"]
        elif op == "no IDAT":
            chunks = [c for c in chunks if c[0] != b"IDAT"]
        elif op == "IDAT cut":
            i = next(i for i, c in enumerate(chunks) if c[0] == b"IDAT")
            chunks[i][1] = chunks[i][1][: rng.randrange(len(chunks[i][1]))]
        elif op == "cICP":
            chunks.insert(
                1,
                [
                    b"cICP",
                    bytes(rng.randrange(256) for _ in range(rng.choice((0, 3, 4, 9)))),
                ],
            )
        out = _png(chunks)
        if op == "length field":
            b = bytearray(out)
            i = rng.choice(
                [m.start() - 4 for m in re.finditer(rb"IHDR|IDAT|IEND|cICP", out)]
            )
            value = rng.choice((0, 2**31 - 1, 2**32 - 1, 13, 1 << 20))
            struct.pack_into(">I", b, i, value)
            return f"chunk length at {i} = {value}", bytes(b)
        if op == "bad CRC":
            b = bytearray(out)
            b[29] ^= 0xFF
            return "IHDR CRC wrong", bytes(b)
        return op, out
    return mutate_bytes(data, rng, head=64)


def mutate_hdr(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    end = data.index(b"\n\n") + 2
    line_end = data.index(b"\n", end) + 1
    r = rng.random()
    if r < 0.35:
        value = rng.choice(
            (b"-Y 0 +X 32", b"-Y 18 +X 0", b"-Y 16384 +X 16384", b"-Y 1 +X 268435456",
             b"-Y 99999999999999999999 +X 1", b"+Y 18 +X 32", b"-Y 18 -X 32",
             b"-Y 18 +X 32 extra", b"-Y -5 +X 32", b"-Y 36 +X 32", b"-Y 18 +X 64",
             b"-Y 9 +X 32", b"-Y 20000 +X 20000", b"-Y 8000 +X 8000")
        )  # fmt: skip
        return f"resolution {value.decode()!r}", data[:end] + value + b"\n" + data[
            line_end:
        ]
    if r < 0.5:
        value = rng.choice(
            (b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n", b"#?RADIANCE\n\n",
             b"#?RGBE\nEXPOSURE=nan\nFORMAT=32-bit_rle_rgbe\n\n",
             b"#?RADIANCE\n" + b"X" * 100_000 + b"\n\n",
             b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n")
        )  # fmt: skip
        return f"header {value[:40]!r}", value + data[end:]
    if r < 0.6:
        # A scanline's run header claiming another width.
        b = bytearray(data)
        if b[line_end] == 2:
            value = rng.choice((0, 7, 31, 33, 0x7FFF, 0xFFFF))
            struct.pack_into(">H", b, line_end + 2, value)
            return f"first scanline width {value}", bytes(b)
        b[line_end : line_end + 4] = bytes((2, 2, 0, 32))
        return "flat data behind an RLE scanline header", bytes(b)
    return mutate_bytes(data, rng, head=end + 16)


def mutate_exr(data: bytes, rng: random.Random) -> tuple[str, bytes]:
    r = rng.random()
    b = bytearray(data)
    if r < 0.4:
        types = rb"box2i|compression|chlist|int|float|v2f|lineOrder"
        attrs = [
            (m.group(1).decode(), m.end())
            for m in re.finditer(rb"(\w+)\0(?:" + types + rb")\0", data)
        ]
        name, at = rng.choice(attrs)
        size_at = at
        value_at = at + 4
        if rng.random() < 0.3:
            value = rng.choice((0, 1, 2**31 - 1, 2**32 - 1, 1 << 20))
            struct.pack_into("<I", b, size_at, value)
            return f"attribute {name}: size field = {value}", bytes(b)
        n = struct.unpack_from("<I", data, size_at)[0]
        if name in ("dataWindow", "displayWindow"):
            k = rng.randrange(4)
            value = rng.choice((-(2**31), -1, 0, 1, 2**31 - 1, 100_000, 65535))
            struct.pack_into("<i", b, value_at + 4 * k, value)
            return f"{name}[{k}] = {value}", bytes(b)
        if name == "compression":
            value = rng.choice((1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 255))
            b[value_at] = value
            return f"compression = {value}", bytes(b)
        i = value_at + rng.randrange(max(n, 1))
        b[i] = rng.randrange(256)
        return f"attribute {name}: byte {i - value_at} = {b[i]}", bytes(b)
    if r < 0.5:
        # The scanline-block offset table that follows the header.
        table = _exr_table_offset(data)
        k = rng.randrange(3)
        value = rng.choice((0, 1, len(data), len(data) * 10, 2**63 - 1, 2**64 - 1))
        struct.pack_into("<Q", b, table + 8 * k, value)
        return f"offset table [{k}] = {value}", bytes(b)
    return mutate_bytes(data, rng, head=400)


def _exr_table_offset(data: bytes) -> int:
    """Where the scanline offset table starts: after the last attribute, whose
    list ends with a NUL byte (OpenEXR file layout, "Header")."""
    pos = 8
    while data[pos] != 0:
        name_end = data.index(b"\0", pos)
        type_end = data.index(b"\0", name_end + 1)
        size = struct.unpack_from("<I", data, type_end + 1)[0]
        pos = type_end + 5 + size
    return pos + 1


MUTATORS = {
    "glb": mutate_glb,
    "gltf": mutate_gltf,
    "cube": lambda d, r: mutate_lut_text(d, r, "cube"),
    "3dl": lambda d, r: mutate_lut_text(d, r, "3dl"),
    "hdr": mutate_hdr,
    "exr": mutate_exr,
    "png": mutate_png,
    "strip": mutate_png,
}


# -- cases ----------------------------------------------------------------------


@dataclass
class Case:
    kind: str
    index: int  # -1 for an unchanged seed
    seed_name: str
    mutation: str
    files: dict[str, bytes]
    argv: list[str]

    @property
    def label(self) -> str:
        return f"{self.kind}#{self.index}" if self.index >= 0 else f"{self.kind}:seed"


def _argv(kind: str, name: str) -> list[str]:
    f = "{dir}/" + name
    if kind in ("glb", "gltf"):
        return ["render", f, "--size", f"{WIDTH}x{HEIGHT}", "-o", "{dir}/out.png"]
    if kind in ("cube", "3dl"):
        return ["post", "{dir}/base.hdr", "-o", "{dir}/out.png", "--lut", f]
    if kind == "strip":
        return ["lut", "import", f, "-o", "{dir}/out.cube"]
    return ["post", f, "-o", "{dir}/out.png"]


def make_case(seeds, kind: str, index: int, run_seed: int) -> Case:
    """Case ``index`` of ``kind``: depends only on (run_seed, kind, index);
    index -1 is the first seed unchanged."""
    rng = random.Random(f"{run_seed}:{kind}:{index}")
    seed = seeds[kind][0] if index < 0 else rng.choice(seeds[kind])
    ext = Path(seed.name).suffix
    name = "input" + ext
    if index < 0:
        mutation, data = "none (the seed)", seed.data
    else:
        try:
            mutation, data = MUTATORS[kind](seed.data, rng)
        except (ValueError, IndexError) as exc:  # a mutator found nothing to change
            mutation, data = mutate_bytes(seed.data, rng)
            mutation += f" (fallback: {type(exc).__name__})"
    files = {name: data, **seed.sidecars}
    if kind in ("cube", "3dl"):
        files["base.hdr"] = seeds["_base"][0].data
    return Case(kind, index, seed.name, mutation, files, _argv(kind, name))


# -- the worker -------------------------------------------------------------------


def _vm_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def _worker(conn, workdir: str, entry: str) -> None:
    """Run cases sent over ``conn`` until it closes; one reply per case.
    ``entry`` is ``module:function``, the command's ``main`` but in the tests of
    this harness."""
    # Native libraries (Vulkan, LLVM, OpenEXR) write to the file descriptors;
    # keep that in a log the parent shows when this process dies.
    log = os.open(os.path.join(workdir, "worker.log"), os.O_WRONLY | os.O_CREAT, 0o644)
    os.dup2(log, 1)
    os.dup2(log, 2)
    os.environ.setdefault("XDG_RUNTIME_DIR", tempfile.gettempdir())
    import importlib

    module, _, func = entry.partition(":")
    main = getattr(importlib.import_module(module), func)
    case_dir = Path(workdir) / "case"
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg.get("limit"):
            cap = _vm_bytes() + msg["limit"]
            resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
            conn.send({"vm": _vm_bytes(), "cap": cap})
            continue
        shutil.rmtree(case_dir, ignore_errors=True)
        case_dir.mkdir()
        for name, data in msg["files"].items():
            (case_dir / name).write_bytes(data)
        argv = [a.replace("{dir}", str(case_dir)) for a in msg["argv"]]
        out, err = io.StringIO(), io.StringIO()
        rc, exc = None, None
        t0 = time.perf_counter()
        try:
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                rc = main(argv)
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 1
            exc = f"SystemExit({e.code!r})"
        except BaseException as e:  # what main let through
            exc = "".join(traceback.format_exception_only(type(e), e)).strip()
            exc += "\n" + "".join(traceback.format_tb(e.__traceback__)[-3:])
        seconds = time.perf_counter() - t0
        stderr = err.getvalue().replace(str(case_dir) + "/", "")
        conn.send({"rc": rc, "stderr": stderr, "exc": exc, "seconds": seconds})


# -- outcomes ---------------------------------------------------------------------


@dataclass
class Result:
    case: Case
    outcome: str
    detail: str  # the error line, the exception, the signal
    seconds: float


def classify(reply: dict) -> tuple[str, str]:
    """(outcome, detail) of a worker's reply."""
    stderr, rc, exc = reply["stderr"], reply["rc"], reply["exc"]
    errors = [ln for ln in stderr.splitlines() if ln.startswith("ember: error:")]
    detail = errors[-1] if errors else (stderr.strip().splitlines() or [""])[-1]
    if exc is not None and not exc.startswith("SystemExit"):
        return ("memory" if "MemoryError" in exc else "traceback"), exc
    if rc == 0:
        return "rendered", ""
    if "MemoryError" in stderr:
        return "memory", detail
    if (
        rc == 2
        and len(errors) == 1
        and not errors[0].startswith("ember: error: internal")
    ):
        return "clean", detail
    if rc == 1:
        return "internal", detail
    return "traceback", f"exit {rc}, {len(errors)} error lines: {detail}"


def failure_key(r: Result) -> tuple[str, str, str]:
    """Results with the same key very likely share a cause: kind, outcome and
    the message with numbers, quoted names and paths taken out."""
    d = r.detail.split("\n")[0]
    d = re.sub(r"'[^']*'|\"[^\"]*\"", "'…'", d)
    d = re.sub(r"\d+(\.\d+)?", "N", d)
    d = re.sub(r"input\.\w+", "FILE", d)
    return r.case.kind, r.outcome, d[:160]


# -- running ----------------------------------------------------------------------


class _Slot:
    """One worker process and the case it runs."""

    def __init__(self, ctx, root: Path, number: int, entry: str) -> None:
        self.ctx, self.root, self.number, self.entry = ctx, root, number, entry
        self.proc = None
        self.conn = None
        self.case: Case | None = None
        self.started = 0.0
        self.cpu_start = 0.0
        self.starts = 0

    def start(self, seeds, timeout_warm: float) -> None:
        """A fresh worker, warmed up on the unchanged seeds (which must render:
        otherwise the harness, not the reader, is broken); no warm-up without
        seeds."""
        self.stop()
        d = self.root / f"w{self.number}-{self.starts}"
        d.mkdir(parents=True)
        self.starts += 1
        parent, child = self.ctx.Pipe()
        self.proc = self.ctx.Process(
            target=_worker, args=(child, str(d), self.entry), daemon=True
        )
        self.proc.start()
        child.close()
        self.conn, self.dir = parent, d
        for kind in ("glb", "cube", "hdr", "exr", "png", "strip", "gltf", "3dl"):
            if seeds is None:
                break
            case = make_case(seeds, kind, -1, 0)
            self.conn.send({"files": case.files, "argv": case.argv})
            if not self.conn.poll(timeout_warm):
                raise RuntimeError(f"fuzz worker: warm-up {case.label} timed out")
            reply = self.conn.recv()
            outcome, detail = classify(reply)
            if outcome != "rendered":
                raise RuntimeError(
                    f"fuzz worker: seed {case.label} gave {outcome}: {detail}"
                )
        self.conn.send({"limit": self.memory})
        self.conn.recv()

    def send(self, case: Case, timeout: float) -> None:
        self.case = case
        self.started = time.perf_counter()
        self.cpu_start = self.cpu()
        self.conn.send({"files": case.files, "argv": case.argv})

    def cpu(self) -> float:
        """CPU seconds the worker has used, all its threads together."""
        try:
            with open(f"/proc/{self.proc.pid}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            return time.perf_counter()  # no /proc: fall back to the wall clock
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def hung(self, timeout: float) -> bool:
        """Past ``timeout`` CPU seconds on the case, or ``WALL_FACTOR`` times
        that on the wall clock (a case blocked without using the CPU)."""
        wall = time.perf_counter() - self.started
        return self.cpu() - self.cpu_start > timeout or wall > WALL_FACTOR * timeout

    def log_tail(self) -> str:
        try:
            text = (self.dir / "worker.log").read_text(errors="replace")
        except OSError:
            return ""
        lines = [ln for ln in text.splitlines() if ln.strip()]
        return lines[-1][:200] if lines else ""

    def stop(self) -> None:
        if self.proc is not None:
            if self.proc.is_alive():
                self.proc.kill()
            self.proc.join(5)
            self.conn.close()
        self.proc = self.conn = None


@dataclass
class Report:
    results: list[Result]
    seconds: float
    warmup_seconds: float
    worker_starts: int

    def failures(self) -> list[Result]:
        return [r for r in self.results if r.outcome in FAILURES]

    def counts(self) -> dict[str, Counter]:
        table: dict[str, Counter] = {}
        for r in self.results:
            table.setdefault(r.case.kind, Counter())[r.outcome] += 1
        return table

    def table(self) -> str:
        """Outcome counts per kind."""
        counts = self.counts()
        head = f"{'kind':<6}" + "".join(f"{o:>10}" for o in OUTCOMES) + f"{'total':>8}"
        lines = [head]
        total = Counter()
        for kind in KINDS:
            if kind not in counts:
                continue
            c = counts[kind]
            total += c
            lines.append(
                f"{kind:<6}"
                + "".join(f"{c[o]:>10}" for o in OUTCOMES)
                + f"{sum(c.values()):>8}"
            )
        lines.append(
            f"{'all':<6}"
            + "".join(f"{total[o]:>10}" for o in OUTCOMES)
            + f"{sum(total.values()):>8}"
        )
        return "\n".join(lines)

    def failure_groups(self) -> str:
        """Failures grouped by :func:`failure_key`, each with its first case."""
        groups: dict[tuple, list[Result]] = {}
        for r in self.failures():
            groups.setdefault(failure_key(r), []).append(r)
        out = []
        for (kind, outcome, _), rs in sorted(
            groups.items(), key=lambda g: (g[0][0], -len(g[1]))
        ):
            r = rs[0]
            cases = ", ".join(str(x.case.index) for x in rs[:8])
            more = f" (+{len(rs) - 8})" if len(rs) > 8 else ""
            out.append(
                f"{kind} {outcome} x{len(rs)} [cases {cases}{more}]\n"
                f"    mutation: {r.case.mutation} (seed {r.case.seed_name})\n"
                f"    {r.detail.splitlines()[0] if r.detail else ''}"
            )
        return "\n".join(out)


def run_cases(
    cases: list[Case],
    *,
    jobs: int = 1,
    timeout: float = 10.0,
    timeout_warm: float = 120.0,
    memory: int = MEMORY_BUDGET,
    progress=None,
    entry: str = "ember.cli.main:main",
    warm: bool = True,
) -> Report:
    """Run ``cases`` in ``jobs`` workers; ``progress(done, total, result)`` is
    called after each. ``memory`` is the address space a case may add to a
    warmed-up worker's; ``warm=False`` skips rendering the seeds first."""
    seeds = build_seeds() if warm else None
    ctx = mp.get_context("spawn")
    t0 = time.perf_counter()
    results: list[Result] = []
    warm_seconds = 0.0
    with tempfile.TemporaryDirectory(prefix="ember-fuzz-") as tmp:
        slots = [_Slot(ctx, Path(tmp), i, entry) for i in range(max(1, jobs))]
        for s in slots:
            s.memory = memory
        try:
            for s in slots:
                w0 = time.perf_counter()
                s.start(seeds, timeout_warm)
                warm_seconds += time.perf_counter() - w0
            queue = list(reversed(cases))
            busy: list[_Slot] = []
            for s in slots:
                if queue:
                    s.send(queue.pop(), timeout)
                    busy.append(s)
            while busy:
                ready = wait_conns(
                    [s.conn for s in busy] + [s.proc.sentinel for s in busy],
                    timeout=POLL,
                )
                for s in list(busy):
                    result = None
                    if s.conn in ready and s.conn.poll():
                        try:
                            reply = s.conn.recv()
                        except EOFError:
                            reply = None
                        if reply is not None:
                            outcome, detail = classify(reply)
                            result = Result(s.case, outcome, detail, reply["seconds"])
                    if result is None and (
                        s.proc.sentinel in ready or not s.proc.is_alive()
                    ):
                        s.proc.join(5)
                        code = s.proc.exitcode
                        why = f"signal {-code}" if code and code < 0 else f"exit {code}"
                        result = Result(
                            s.case, "crash", f"worker died ({why}): {s.log_tail()}",
                            time.perf_counter() - s.started,
                        )  # fmt: skip
                    if result is None and s.hung(timeout):
                        result = Result(
                            s.case,
                            "hang",
                            f"no result after {timeout:g} CPU s",
                            time.perf_counter() - s.started,
                        )
                    if result is None:
                        continue
                    results.append(result)
                    if progress is not None:
                        progress(len(results), len(cases), result)
                    if result.outcome in ("crash", "hang", "memory"):
                        w0 = time.perf_counter()
                        s.start(seeds, timeout_warm)
                        warm_seconds += time.perf_counter() - w0
                    if queue:
                        s.send(queue.pop(), timeout)
                    else:
                        busy.remove(s)
        finally:
            starts = sum(s.starts for s in slots)
            for s in slots:
                s.stop()
    return Report(results, time.perf_counter() - t0, warm_seconds, starts)


def plan(
    kinds, cases_per_kind: int, run_seed: int, *, only: int | None = None
) -> list[Case]:
    """The cases of a run, interleaved across kinds."""
    seeds = build_seeds()
    indices = [only] if only is not None else range(cases_per_kind)
    return [make_case(seeds, k, i, run_seed) for i in indices for k in kinds]


def keep_case(case: Case, folder: Path) -> Path:
    """Write a case's files to ``folder`` (for reproducing it by hand)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name, data in case.files.items():
        (folder / name).write_bytes(data)
    return folder


if __name__ == "__main__":  # pragma: no cover
    sys.exit("run benchmarks/fuzz.py or tests/test_fuzz.py")
