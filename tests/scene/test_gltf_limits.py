"""The glTF loader against files built to exhaust it: deep JSON, deep node
chains, counts that would need more memory than the budget, values the GPU
cannot hold, and links out of the asset's folder."""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from ember.errors import InputError
from ember.scene import gltf
from ember.scene.export import write_glb
from ember.scene.gltf import MAX_NODE_DEPTH, load_gltf
from ember.scene.model import Node, Scene

TRIANGLE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)


def _write(folder: Path, doc: dict | str, blob: bytes = b"", name="a.gltf") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "a.bin").write_bytes(blob)
    path = folder / name
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


def _glb(doc: dict | str, blob: bytes | None = None) -> bytes:
    js = (doc if isinstance(doc, str) else json.dumps(doc)).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    if blob is not None:
        b = blob + b"\0" * (-len(blob) % 4)
        body += struct.pack("<II", len(b), 0x004E4942) + b
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def _mesh_doc(
    positions: np.ndarray = TRIANGLE,
    *,
    normals: np.ndarray | None = None,
    extra_accessors=(),
    primitive=None,
) -> tuple[dict, bytes]:
    """One triangle mesh on one node: POSITION (accessor 0) and, when given,
    NORMAL (accessor 1) in ``a.bin``."""
    blob = positions.astype(np.float32).tobytes()
    views = [{"buffer": 0, "byteLength": len(blob)}]
    accessors = [
        {
            "bufferView": 0,
            "componentType": 5126,
            "count": len(positions),
            "type": "VEC3",
        }
    ]
    attributes = {"POSITION": 0}
    if normals is not None:
        raw = normals.astype(np.float32).tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(raw)})
        accessors.append(
            {
                "bufferView": 1,
                "componentType": 5126,
                "count": len(normals),
                "type": "VEC3",
            }
        )
        attributes["NORMAL"] = 1
        blob += raw
    accessors.extend(extra_accessors)
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "a.bin", "byteLength": len(blob)}],
        "bufferViews": views,
        "accessors": accessors,
        "meshes": [
            {"name": "Tri", "primitives": [primitive or {"attributes": attributes}]}
        ],
        "nodes": [{"mesh": 0}],
    }
    return doc, blob


# --------------------------------------------------------------------------- #
# Deep JSON, deep hierarchies


class TestNesting:
    @pytest.mark.parametrize("container", ["gltf", "glb"])
    def test_deeply_nested_json_is_refused_naming_the_file(self, tmp_path, container):
        # 50 000 levels: far past Python's parser, which recursed out before.
        deep = '{"asset": {"version": "2.0"}, "extras": ' + "[" * 50_000
        deep += "]" * 50_000 + "}"
        if container == "gltf":
            path = _write(tmp_path, deep)
            where = "file"
        else:
            path = tmp_path / "a.glb"
            path.write_bytes(_glb(deep))
            where = "GLB JSON chunk"
        with pytest.raises(InputError, match="nests JSON arrays or objects too"):
            load_gltf(path)
        with pytest.raises(InputError) as info:
            load_gltf(path)
        assert str(info.value).startswith(f"{path}: {where} nests")

    def test_json_nested_a_little_loads(self, tmp_path):
        doc, blob = _mesh_doc()
        doc["extras"] = json.loads("[" * 100 + "]" * 100)
        assert load_gltf(_write(tmp_path, doc, blob)).nodes[0].mesh is not None

    @staticmethod
    def _chain(levels: int) -> dict:
        nodes = [{"children": [i + 1], "translation": [1, 0, 0]} for i in range(levels)]
        nodes[-1] = {"translation": [1, 0, 0], "name": "leaf"}
        return {
            "asset": {"version": "2.0"},
            "nodes": nodes,
            "scenes": [{"nodes": [0]}],
        }

    def test_node_chains_deeper_than_the_limit_are_refused_naming_the_node(
        self, tmp_path
    ):
        path = _write(tmp_path, self._chain(MAX_NODE_DEPTH + 1))
        with pytest.raises(
            InputError,
            match=rf"node {MAX_NODE_DEPTH} is nested {MAX_NODE_DEPTH + 1} levels deep",
        ):
            load_gltf(path)

    def test_a_hundred_thousand_levels_are_refused_before_nodes_are_built(
        self, tmp_path, monkeypatch
    ):
        path = _write(tmp_path, self._chain(100_000))
        built = []
        monkeypatch.setattr(gltf, "Node", lambda **kw: built.append(kw) or Node(**kw))
        with pytest.raises(InputError, match="levels deep"):
            load_gltf(path)
        assert built == []

    def test_the_deepest_allowed_chain_loads_without_recursion(self, tmp_path):
        # Deeper than Python's recursion limit, so a recursive walk anywhere in
        # loading or in Scene.walk would fail.
        levels = MAX_NODE_DEPTH
        old = sys.getrecursionlimit()
        sys.setrecursionlimit(max(200, levels // 2))
        try:
            scene = load_gltf(_write(tmp_path, self._chain(levels)))
            walked = list(scene.walk())
        finally:
            sys.setrecursionlimit(old)
        assert len(walked) == levels
        leaf, world = walked[-1]
        assert leaf.name == "leaf"
        assert world[0, 3] == levels

    def test_deep_scenes_are_written_without_recursion(self, tmp_path):
        levels = sys.getrecursionlimit() + 500
        root = node = Node(name="n0")
        for i in range(1, levels):
            child = Node(name=f"n{i}")
            node.children.append(child)
            node = child
        out = tmp_path / "deep.glb"
        write_glb(Scene(nodes=[root]), out)
        data = out.read_bytes()
        (jlen,) = struct.unpack_from("<I", data, 12)
        nodes = json.loads(data[20 : 20 + jlen])["nodes"]
        assert len(nodes) == levels
        assert all(nodes[i]["children"] == [i + 1] for i in range(levels - 1))
        assert "children" not in nodes[-1]

    def test_a_node_that_is_its_own_ancestor_is_not_written(self, tmp_path):
        a, b = Node(name="a"), Node(name="b")
        a.children.append(b)
        b.children.append(a)
        with pytest.raises(Exception, match="node 'a' is its own ancestor"):
            write_glb(Scene(nodes=[a]), tmp_path / "loop.glb")
