"""The glTF loader against files built to exhaust it: deep JSON, deep node
chains, counts that would need more memory than the budget, values the GPU
cannot hold, and links out of the asset's folder."""

from __future__ import annotations

import json
import logging
import math
import struct
import sys
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest

from ember.errors import InputError
from ember.scene import gltf
from ember.scene.export import write_glb
from ember.scene.gltf import MAX_NODE_DEPTH, load_gltf
from ember.scene.model import Camera, Light, Material, Mesh, Node, Primitive, Scene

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


# --------------------------------------------------------------------------- #
# The geometry budget


def _peak_of(fn) -> tuple[object, int]:
    tracemalloc.start()
    try:
        try:
            result = fn()
        except InputError as e:
            result = e
        return result, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _estimate(vertices: int, indices: int) -> int:
    return vertices * gltf._PEAK_PER_VERTEX + indices * gltf._PEAK_PER_INDEX


class TestBudget:
    def test_accessor_counts_beyond_the_budget_are_refused_before_allocation(
        self, tmp_path
    ):
        # 10^9 vertices with no bufferView: zeros that would be 12 GB as
        # float32, and far more while normals and tangents are generated.
        doc, blob = _mesh_doc()
        doc["accessors"][0] = {"componentType": 5126, "count": 10**9, "type": "VEC3"}
        path = _write(tmp_path, doc, blob)
        err, peak = _peak_of(lambda: load_gltf(path))
        assert isinstance(err, InputError)
        assert "mesh 0 ('Tri') primitive 0: POSITION (accessor 0, 1000000000 " in str(
            err
        )
        assert "over the 4.0 GiB budget" in str(err)
        # Parsing the small JSON takes tens of kilobytes; any array of the
        # accessor's size would be gigabytes.
        assert peak < 1 << 20

    def test_index_counts_beyond_the_budget_are_refused_before_allocation(
        self, tmp_path
    ):
        index = {"componentType": 5125, "count": 3 * 10**8, "type": "SCALAR"}
        doc, blob = _mesh_doc(
            extra_accessors=[index],
            primitive={"attributes": {"POSITION": 0}, "indices": 1},
        )
        path = _write(tmp_path, doc, blob)
        err, peak = _peak_of(lambda: load_gltf(path))
        assert isinstance(err, InputError)
        assert "indices (accessor 1, 300000000 indices)" in str(err)
        assert peak < 1 << 20

    def test_attribute_counts_are_checked_before_any_is_read(self, tmp_path):
        # A NORMAL of 10^8 zeros beside a 3-vertex POSITION.
        normal = {"componentType": 5126, "count": 10**8, "type": "VEC3"}
        doc, blob = _mesh_doc(
            extra_accessors=[normal],
            primitive={"attributes": {"POSITION": 0, "NORMAL": 1}},
        )
        path = _write(tmp_path, doc, blob)
        err, peak = _peak_of(lambda: load_gltf(path))
        assert isinstance(err, InputError)
        assert "attribute NORMAL has 100000000 values but POSITION has 3" in str(err)
        assert peak < 1 << 20

    def test_a_primitive_within_the_budget_loads_and_one_byte_less_refuses(
        self, tmp_path
    ):
        doc, blob = _mesh_doc()
        path = _write(tmp_path, doc, blob)
        need = _estimate(3, 3)
        assert load_gltf(path, budget_bytes=need).nodes[0].mesh is not None
        with pytest.raises(InputError, match="would need about 1248 bytes to load"):
            load_gltf(path, budget_bytes=need - 1)

    def test_strips_are_charged_for_the_triangle_list_they_become(self, tmp_path):
        quad = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
        for mode, triangles in ((4, 4 // 3), (5, 2)):
            doc, blob = _mesh_doc(
                quad, primitive={"attributes": {"POSITION": 0}, "mode": mode}
            )
            path = _write(tmp_path / str(mode), doc, blob)
            index_count = 4 if mode == 4 else 3 * triangles
            need = _estimate(4, index_count)
            load_gltf(path, budget_bytes=need)
            with pytest.raises(InputError, match="budget for geometry"):
                load_gltf(path, budget_bytes=need - 1)

    def test_meshes_that_fit_alone_are_refused_together(self, tmp_path):
        doc, blob = _mesh_doc()
        # A second accessor on the same bytes, so the two meshes share nothing.
        doc["accessors"].append(dict(doc["accessors"][0]))
        doc["meshes"].append(
            {"name": "Second", "primitives": [{"attributes": {"POSITION": 1}}]}
        )
        doc["nodes"].append({"mesh": 1})
        path = _write(tmp_path, doc, blob)
        one = _estimate(3, 3)
        # The first mesh keeps 48 bytes a vertex and 4 an index once loaded.
        kept = 3 * 48 + 3 * 4
        load_gltf(path, budget_bytes=one + kept)
        with pytest.raises(
            InputError,
            match=r"mesh 1 \('Second'\) primitive 0: .* on top of 156 bytes for the "
            "meshes before it",
        ):
            load_gltf(path, budget_bytes=one + kept - 1)

    def test_primitives_sharing_every_accessor_are_charged_once(self, tmp_path):
        doc, blob = _mesh_doc()
        prim = doc["meshes"][0]["primitives"][0]
        doc["materials"] = [{"name": "a"}, {"name": "b"}]
        doc["meshes"][0]["primitives"] = [
            {**prim, "material": 0},
            {**prim, "material": 1},
        ]
        path = _write(tmp_path, doc, blob)
        mesh = load_gltf(path, budget_bytes=_estimate(3, 3)).nodes[0].mesh
        assert [p.material.name for p in mesh.primitives] == ["a", "b"]

    @pytest.mark.parametrize(("vertices", "indices"), [(60_000, 0), (20_000, 200_000)])
    def test_the_estimate_bounds_the_measured_peak(self, tmp_path, vertices, indices):
        rng = np.random.default_rng(3)
        positions = rng.random((vertices, 3)).astype(np.float32)
        doc, blob = _mesh_doc(positions)
        if indices:
            idx = rng.integers(0, vertices, indices).astype(np.uint32)
            doc["bufferViews"].append(
                {"buffer": 0, "byteOffset": len(blob), "byteLength": idx.nbytes}
            )
            doc["accessors"].append(
                {
                    "bufferView": 1,
                    "componentType": 5125,
                    "count": indices,
                    "type": "SCALAR",
                }
            )
            doc["meshes"][0]["primitives"][0]["indices"] = 1
            blob += idx.tobytes()
            doc["buffers"][0]["byteLength"] = len(blob)
        path = _write(tmp_path, doc, blob)
        scene, peak = _peak_of(lambda: load_gltf(path))
        assert scene.nodes[0].mesh is not None
        estimate = _estimate(vertices, indices or vertices)
        # Measured 0.89 and 0.93 of the estimate: an upper bound, and not so
        # loose that the budget would refuse files that fit.
        assert 0.75 * estimate < peak <= estimate


# --------------------------------------------------------------------------- #
# Accessors, bufferViews and buffers against each other


class TestLayout:
    def test_buffer_views_past_the_declared_byte_length_are_refused(self, tmp_path):
        doc, blob = _mesh_doc()
        # The file holds 36 bytes more than the buffer declares.
        doc["buffers"][0]["byteLength"] = 24
        with pytest.raises(
            InputError,
            match=r"bufferView 0 \(bytes 0..36\) runs past the end of buffer 0 "
            r"\(24 bytes\)",
        ):
            load_gltf(_write(tmp_path, doc, blob + bytes(36)))

    def test_buffers_shorter_than_their_byte_length_are_refused(self, tmp_path):
        doc, blob = _mesh_doc()
        doc["buffers"][0]["byteLength"] = 10**12
        with pytest.raises(
            InputError, match=r"buffer 0 'a\.bin' has 36 bytes, but its byteLength is"
        ):
            load_gltf(_write(tmp_path, doc, blob))

    def test_a_glb_bin_chunk_shorter_than_its_buffer_is_refused(self, tmp_path):
        doc, blob = _mesh_doc()
        doc["buffers"] = [{"byteLength": 4096}]
        path = tmp_path / "a.glb"
        path.write_bytes(_glb(doc, blob))
        with pytest.raises(
            InputError, match="buffer 0 has 36 bytes, but its byteLength"
        ):
            load_gltf(path)

    @pytest.mark.parametrize("stride", [0, 2, 256, "12", -12])
    def test_invalid_byte_strides_are_refused_naming_the_buffer_view(
        self, tmp_path, stride
    ):
        doc, blob = _mesh_doc()
        doc["bufferViews"][0]["byteStride"] = stride
        with pytest.raises(
            InputError, match=rf"bufferView 0 has invalid byteStride {stride!r}"
        ):
            load_gltf(_write(tmp_path, doc, blob))

    @pytest.mark.parametrize(
        ("field", "value", "need"),
        [("byteStride", 16, 44), ("byteOffset", 4, 40)],
    )
    def test_strides_and_offsets_past_the_view_name_the_accessor(
        self, tmp_path, field, value, need
    ):
        doc, blob = _mesh_doc()
        target = doc["bufferViews"][0] if field == "byteStride" else doc["accessors"][0]
        target[field] = value
        with pytest.raises(
            InputError, match=rf"accessor 0 needs {need} bytes of bufferView 0, which"
        ):
            load_gltf(_write(tmp_path, doc, blob))

    @pytest.mark.parametrize("key", ["nodes", "accessors", "meshes"])
    def test_top_level_arrays_of_the_wrong_shape_are_named(self, tmp_path, key):
        doc, blob = _mesh_doc()
        doc[key] = {"0": {}}
        with pytest.raises(InputError, match=f"'{key}' must be a list of JSON objects"):
            load_gltf(_write(tmp_path, doc, blob))
        doc[key] = [7]
        with pytest.raises(InputError, match=rf"'{key}'\[0\] must be a JSON object"):
            load_gltf(_write(tmp_path, doc, blob))


# --------------------------------------------------------------------------- #
# Links out of the asset's folder


def _png() -> bytes:
    import io

    from PIL import Image

    out = io.BytesIO()
    Image.new("RGBA", (2, 2), (10, 200, 30, 255)).save(out, format="PNG")
    return out.getvalue()


def _textured(folder: Path, uri: str) -> Path:
    """The triangle with a base colour texture at ``uri``."""
    doc, blob = _mesh_doc()
    doc["meshes"][0]["primitives"][0]["material"] = 0
    doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    doc["textures"] = [{"source": 0}]
    doc["images"] = [{"uri": uri}]
    return _write(folder, doc, blob)


class TestLinks:
    def test_a_link_to_a_file_outside_the_folder_is_refused(self, tmp_path):
        secret = tmp_path / "outside" / "secret.bin"
        secret.parent.mkdir()
        doc, blob = _mesh_doc()
        secret.write_bytes(blob)
        path = _write(tmp_path / "asset", doc, blob)
        (path.parent / "a.bin").unlink()
        (path.parent / "a.bin").symlink_to(secret)
        with pytest.raises(
            InputError,
            match=rf"buffer 0 URI 'a\.bin' is a link to '{secret}', which is not "
            r"inside the asset's folder; refusing to read it \(--allow-external",
        ):
            load_gltf(path)
        scene = load_gltf(path, allow_external=True)
        np.testing.assert_array_equal(
            scene.nodes[0].mesh.primitives[0].positions, TRIANGLE
        )

    def test_a_link_to_a_system_file_is_not_read(self, tmp_path):
        # The case from the report: an image link to /etc/passwd.
        path = _textured(tmp_path / "asset", "passwd.png")
        (path.parent / "passwd.png").symlink_to("/etc/passwd")
        with pytest.raises(InputError, match="is a link to '/etc/passwd'"):
            load_gltf(path)

    def test_a_linked_folder_that_leads_outside_is_refused(self, tmp_path):
        outside = tmp_path / "outside"
        outside.mkdir()
        (outside / "paint.png").write_bytes(_png())
        path = _textured(tmp_path / "asset", "textures/paint.png")
        (path.parent / "textures").symlink_to(outside, target_is_directory=True)
        with pytest.raises(InputError, match=r"is a link to .*outside/paint\.png"):
            load_gltf(path)
        tex = load_gltf(path, allow_external=True).nodes[0].mesh.primitives[0]
        assert not tex.material.base_color_texture.texture.placeholder

    def test_links_that_stay_inside_the_folder_are_read(self, tmp_path):
        path = _textured(tmp_path / "asset", "paint.png")
        (path.parent / "store").mkdir()
        (path.parent / "store" / "real.png").write_bytes(_png())
        (path.parent / "paint.png").symlink_to(path.parent / "store" / "real.png")
        prim = load_gltf(path).nodes[0].mesh.primitives[0]
        assert not prim.material.base_color_texture.texture.placeholder

    def test_an_asset_folder_reached_through_a_link_reads_its_own_files(self, tmp_path):
        path = _textured(tmp_path / "asset", "paint.png")
        (path.parent / "paint.png").write_bytes(_png())
        (tmp_path / "via").symlink_to(path.parent, target_is_directory=True)
        prim = load_gltf(tmp_path / "via" / path.name).nodes[0].mesh.primitives[0]
        assert not prim.material.base_color_texture.texture.placeholder

    def test_the_command_line_refuses_the_link_with_one_line(self, tmp_path, capsys):
        from ember.cli.main import main

        path = _textured(tmp_path / "asset", "passwd.png")
        (path.parent / "passwd.png").symlink_to("/etc/passwd")
        out = tmp_path / "out.png"
        code = main(["render", str(path), "--size", "32x18", "-o", str(out)])
        err = capsys.readouterr().err
        assert code == 2
        assert err.count("\n") == 1
        assert err.startswith("ember: error: ")
        assert "is a link to '/etc/passwd'" in err
        assert not out.exists()


# --------------------------------------------------------------------------- #
# Values the GPU cannot hold


def _with_light(light: dict) -> tuple[dict, bytes]:
    doc, blob = _mesh_doc()
    doc["extensionsUsed"] = ["KHR_lights_punctual"]
    doc["extensions"] = {"KHR_lights_punctual": {"lights": [light]}}
    doc["nodes"].append({"extensions": {"KHR_lights_punctual": {"light": 0}}})
    return doc, blob


def _messages(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records]


class TestValues:
    @pytest.mark.parametrize("value", [3e38, -3e38, 2e18])
    def test_positions_beyond_the_gpu_range_are_refused_naming_the_accessor(
        self, tmp_path, value
    ):
        positions = TRIANGLE.copy()
        positions[1, 0] = value
        doc, blob = _mesh_doc(positions)
        path = _write(tmp_path, doc, blob)
        # Refused before any numpy overflow warning could be printed.
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(
                InputError,
                match=r"mesh 0 \('Tri'\) primitive 0 attribute POSITION \(accessor 0\)"
                r": coordinates must be finite and within \+-1e\+18",
            ):
                load_gltf(path)

    def test_positions_within_the_range_load(self, tmp_path):
        doc, blob = _mesh_doc(TRIANGLE * np.float32(1e17))
        prim = load_gltf(_write(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
        assert np.isfinite(prim.normals).all()
        np.testing.assert_allclose(prim.normals[:, 2], 1.0)

    def test_node_rotations_are_normalised_and_scales_bounded(self, tmp_path, caplog):
        doc, blob = _mesh_doc()
        doc["nodes"][0]["rotation"] = [0, 0, 1e308, 1]
        with caplog.at_level(logging.WARNING, logger="ember"):
            node = load_gltf(_write(tmp_path, doc, blob)).nodes[0]
        np.testing.assert_allclose(node.rotation, (0.0, 0.0, 1.0, 0.0), atol=1e-12)
        assert any("is not a unit quaternion" in m for m in _messages(caplog))
        doc["nodes"][0]["rotation"] = [0, 0, 0, 0]
        with pytest.raises(InputError, match=r"node 0 rotation must be a unit"):
            load_gltf(_write(tmp_path, doc, blob))
        doc["nodes"][0]["rotation"] = [0, 0, 0, 1]
        doc["nodes"][0]["scale"] = [1, 1e20, 1]
        with pytest.raises(InputError, match=r"node 0 scale must stay within"):
            load_gltf(_write(tmp_path, doc, blob))

    def test_node_translations_beyond_the_gpu_range_are_refused(self, tmp_path):
        doc, blob = _mesh_doc()
        doc["nodes"][0]["translation"] = [0, 1e20, 0]
        with pytest.raises(InputError, match=r"node 0 translation must stay within"):
            load_gltf(_write(tmp_path, doc, blob))

    def test_light_intensities_beyond_the_gpu_range_are_clamped_naming_the_light(
        self, tmp_path, caplog
    ):
        doc, blob = _with_light(
            {"type": "directional", "intensity": 1e38, "name": "Sun"}
        )
        with caplog.at_level(logging.WARNING, logger="ember"):
            scene = load_gltf(_write(tmp_path, doc, blob))
        (light,) = [n.light for n, _ in scene.walk() if n.light is not None]
        assert light.intensity == 1e30
        assert any(
            "light 'Sun': intensity 1e+38" in m
            and "clamped the intensity to 1e+30" in m
            for m in _messages(caplog)
        ), _messages(caplog)

    def test_a_bright_color_counts_with_the_intensity(self, caplog):
        with caplog.at_level(logging.WARNING, logger="ember"):
            light = Light(
                kind="point", color=(1e20, 1.0, 0.0), intensity=1e20, name="L"
            )
        assert light.intensity == pytest.approx(1e10)
        assert any("light 'L'" in m for m in _messages(caplog))

    def test_values_assigned_later_meet_the_same_rules(self, caplog):
        light = Light(kind="directional", intensity=3.0, name="sun")
        with caplog.at_level(logging.WARNING, logger="ember"):
            light.intensity = 1e38
        assert light.intensity == 1e30
        assert any("light 'sun'" in m and "clamped" in m for m in _messages(caplog))
        with pytest.raises(InputError, match=r"light 'sun': intensity must be finite"):
            light.intensity = math.inf
        assert light.intensity == 1e30  # the refused value is not kept
        with pytest.raises(InputError, match=r"light 'sun': color must be finite"):
            light.color = (1.0, math.nan, 1.0)
        assert light.color == (1.0, 1.0, 1.0)
        mat = Material(name="Glow", emissive_factor=(1.0, 1.0, 1.0))
        with caplog.at_level(logging.WARNING, logger="ember"):
            mat.emissive_strength = 1e38
        assert mat.emissive_strength == 1e30
        assert any("material 'Glow'" in m for m in _messages(caplog))
        with pytest.raises(InputError, match=r"material 'Glow': metallic_factor"):
            mat.metallic_factor = 2.0
        assert mat.metallic_factor == 1.0

    def test_lights_within_the_range_are_kept_without_a_warning(self, caplog):
        with caplog.at_level(logging.WARNING, logger="ember"):
            light = Light(kind="directional", intensity=1e5, name="sun")
        assert light.intensity == 1e5
        assert _messages(caplog) == []

    def test_infinite_light_intensities_are_refused_naming_the_light(self, tmp_path):
        doc, blob = _with_light({"type": "point", "name": "Lamp"})
        text = json.dumps(doc).replace(
            '"name": "Lamp"', '"name": "Lamp", "intensity": Infinity'
        )
        with pytest.raises(
            InputError,
            match=r"light 0 \('Lamp'\) is invalid: .*intensity must be finite",
        ):
            load_gltf(_write(tmp_path, text, blob))

    def test_emissive_strengths_beyond_the_gpu_range_are_clamped_naming_the_material(
        self, tmp_path, caplog
    ):
        doc, blob = _mesh_doc()
        doc["extensionsUsed"] = ["KHR_materials_emissive_strength"]
        doc["materials"] = [
            {
                "name": "Glow",
                "emissiveFactor": [1, 1, 1],
                "extensions": {
                    "KHR_materials_emissive_strength": {"emissiveStrength": 1e38}
                },
            }
        ]
        doc["meshes"][0]["primitives"][0]["material"] = 0
        with caplog.at_level(logging.WARNING, logger="ember"):
            scene = load_gltf(_write(tmp_path, doc, blob))
        assert scene.nodes[0].mesh.primitives[0].material.emissive_strength == 1e30
        assert any(
            "material 0 ('Glow'): emissiveStrength 1e+38 is out of range; clamped to "
            "1e+30" in m
            for m in _messages(caplog)
        ), _messages(caplog)

    def test_zero_length_normals_are_replaced_with_a_warning_naming_the_mesh(
        self, tmp_path, caplog
    ):
        normals = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 1e-30]], np.float32)
        doc, blob = _mesh_doc(normals=normals)
        with caplog.at_level(logging.WARNING, logger="ember"):
            scene = load_gltf(_write(tmp_path, doc, blob))
        got = scene.nodes[0].mesh.primitives[0].normals
        # The triangle lies in the XY plane, counter-clockwise: +Z.
        np.testing.assert_array_equal(got, [[0, 0, 1]] * 3)
        assert any(
            "mesh 0 ('Tri') primitive 0 attribute NORMAL (accessor 1): 2 of 3 normals "
            "have zero length" in m
            for m in _messages(caplog)
        ), _messages(caplog)

    def test_normals_of_usable_length_are_kept_as_given(self, tmp_path, caplog):
        normals = np.array([[0, 1, 0], [0, 0, 2], [1e-6, 0, 0]], np.float32)
        doc, blob = _mesh_doc(normals=normals)
        with caplog.at_level(logging.WARNING, logger="ember"):
            scene = load_gltf(_write(tmp_path, doc, blob))
        np.testing.assert_array_equal(
            scene.nodes[0].mesh.primitives[0].normals, normals
        )
        assert _messages(caplog) == []

    def test_primitives_built_in_python_get_the_same_rules(self, caplog):
        with caplog.at_level(logging.WARNING, logger="ember"):
            prim = Primitive(positions=TRIANGLE, normals=np.zeros((3, 3), np.float32))
        np.testing.assert_array_equal(prim.normals, [[0, 0, 1]] * 3)
        assert any("3 of 3 normals have zero length" in m for m in _messages(caplog))
        with pytest.raises(InputError, match="primitive positions: coordinates"):
            Primitive(positions=TRIANGLE * np.float32(1e30))
        with pytest.raises(InputError, match="emissive_strength must be finite"):
            Material(emissive_strength=math.inf)


class TestFrameStats:
    @staticmethod
    def _scene(light: Light, normals=None) -> Scene:
        prim = Primitive(positions=TRIANGLE - [0.5, 0.5, 0], normals=normals)
        return Scene(
            nodes=[
                Node(name="tri", mesh=Mesh([prim], name="tri")),
                Node(name="sun", light=light),
                Node(name="cam", camera=Camera(), translation=(0.0, 0.0, 2.0)),
            ]
        )

    def test_nonfinite_pixels_after_lighting_are_counted_and_logged(
        self, gpu, caplog, monkeypatch
    ):
        import ember
        from ember.view import View

        light = Light(kind="directional", intensity=3.0, name="sun")
        scene = self._scene(light)
        renderer = ember.Renderer(64, 36, View(aovs=("hdr",)))
        frame = renderer.render(scene)
        assert frame.stats["nonfinite_lit_pixels"] == 0
        # A value the model would clamp, forced past its checks: the frame
        # stats are the last line that shows the problem.
        monkeypatch.setattr(Light, "_CHECKED", frozenset())
        light.intensity = 1e38
        with caplog.at_level(logging.WARNING, logger="ember"):
            frame = renderer.render(scene)
        bad = int((~np.isfinite(frame.hdr)).any(axis=-1).sum())
        assert bad > 100  # 1912 of 2304 on lavapipe
        assert frame.stats["nonfinite_lit_pixels"] == bad
        assert any(
            f"{bad} of 2304 pixels are NaN or infinite after lighting" in m
            for m in _messages(caplog)
        ), _messages(caplog)

    def test_the_reported_scenes_now_render_finite(self, gpu, caplog):
        import ember
        from ember.view import View

        renderer = ember.Renderer(64, 36, View(aovs=("hdr",)))
        with caplog.at_level(logging.WARNING, logger="ember"):
            scenes = [
                self._scene(Light(kind="directional", intensity=1e38, name="sun")),
                self._scene(
                    Light(kind="directional", intensity=3.0, name="sun"),
                    normals=np.zeros((3, 3), np.float32),
                ),
            ]
            for scene in scenes:
                frame = renderer.render(scene)
                assert np.isfinite(frame.hdr).all()
                assert frame.stats["nonfinite_lit_pixels"] == 0
        assert not any("after lighting" in m for m in _messages(caplog))
