"""The glTF loader on small files built here: accessors, primitives, materials,
nodes, and every kind of bad input."""

from __future__ import annotations

import base64
import copy
import io
import json
import logging
import math
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from ember.errors import InputError
from ember.scene.gltf import load_gltf

POSITIONS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
UVS = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float32)
INDICES = np.array([0, 1, 2, 2, 1, 3], np.uint16)


def _png(color=(10, 200, 30, 255), size=(2, 2)) -> bytes:
    out = io.BytesIO()
    Image.new("RGBA", size, color).save(out, format="PNG")
    return out.getvalue()


def _base() -> tuple[dict, bytes]:
    """A quad (two triangles) with a base colour texture, one node, one scene."""
    blob = POSITIONS.tobytes() + UVS.tobytes() + INDICES.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "quad.bin", "byteLength": len(blob)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 32},
            {"buffer": 0, "byteOffset": 80, "byteLength": 12},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
        ],
        "meshes": [
            {
                "name": "Quad",
                "primitives": [
                    {
                        "attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                        "indices": 2,
                        "material": 0,
                    }
                ],
            }
        ],
        "materials": [
            {
                "name": "Paint",
                "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}},
            }
        ],
        "textures": [{"source": 0}],
        "images": [{"uri": "paint.png"}],
        "nodes": [{"mesh": 0, "name": "quad"}],
        "scenes": [{"nodes": [0]}],
        "scene": 0,
    }
    return doc, blob


def _write_gltf(
    folder: Path, doc: dict, blob: bytes, *, name="quad.gltf", png=True
) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "quad.bin").write_bytes(blob)
    if png:
        (folder / "paint.png").write_bytes(_png())
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


def _glb_bytes(doc: dict, blob: bytes | None) -> bytes:
    doc = copy.deepcopy(doc)
    if blob is not None:
        doc["buffers"] = [{"byteLength": len(blob)}]
    js = json.dumps(doc).encode()
    js += b" " * (-len(js) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    if blob is not None:
        b = blob + b"\0" * (-len(blob) % 4)
        body += struct.pack("<II", len(b), 0x004E4942) + b
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def _embedded_glb(tmp_path: Path, name="quad.glb") -> Path:
    """The quad as a self-contained GLB, its PNG in a bufferView."""
    doc, blob = _base()
    png = _png()
    blob = blob + b"\0" * (-len(blob) % 4)
    doc["bufferViews"].append(
        {"buffer": 0, "byteOffset": len(blob), "byteLength": len(png)}
    )
    doc["images"] = [{"bufferView": 3, "mimeType": "image/png", "name": "paint"}]
    path = tmp_path / name
    path.write_bytes(_glb_bytes(doc, blob + png))
    return path


def _messages(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records]


# --------------------------------------------------------------------------- #
# Files, containers, JSON


def test_plain_gltf_loads(tmp_path):
    doc, blob = _base()
    scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    assert scene.name == "quad"
    (node,) = scene.nodes
    (prim,) = node.mesh.primitives
    np.testing.assert_array_equal(prim.positions, POSITIONS)
    np.testing.assert_array_equal(prim.indices, INDICES)
    tex = prim.material.base_color_texture.texture
    assert tex.srgb and not tex.placeholder and tex.name == "paint.png"
    np.testing.assert_array_equal(tex.image[0, 0], (10, 200, 30, 255))


def test_glb_with_embedded_image_loads(tmp_path):
    scene = load_gltf(_embedded_glb(tmp_path))
    prim = scene.nodes[0].mesh.primitives[0]
    np.testing.assert_array_equal(prim.positions, POSITIONS)
    tex = prim.material.base_color_texture.texture
    assert not tex.placeholder
    np.testing.assert_array_equal(tex.image[1, 1], (10, 200, 30, 255))


def test_missing_file(tmp_path):
    path = tmp_path / "nope.glb"
    with pytest.raises(InputError, match=r"nope\.glb: no such file"):
        load_gltf(path)


def test_wrong_extension(tmp_path):
    path = tmp_path / "model.obj"
    path.write_text("v 0 0 0\n")
    with pytest.raises(InputError, match=r"model\.obj: not a glTF file"):
        load_gltf(path)


def test_invalid_json_reports_position(tmp_path):
    path = tmp_path / "bad.gltf"
    path.write_text('{"asset": {"version": "2.0"},\n  "nodes": [,]}')
    with pytest.raises(InputError, match=r"bad\.gltf: invalid JSON .* line 2 column"):
        load_gltf(path)


def test_json_must_be_object(tmp_path):
    path = tmp_path / "list.gltf"
    path.write_text("[1, 2]")
    with pytest.raises(InputError, match="JSON object"):
        load_gltf(path)


def test_gltf_1_is_refused(tmp_path):
    path = tmp_path / "old.gltf"
    path.write_text('{"asset": {"version": "1.0"}}')
    with pytest.raises(InputError, match=r"old\.gltf: glTF version 1\.0"):
        load_gltf(path)


def test_truncated_glb(tmp_path):
    full = _embedded_glb(tmp_path).read_bytes()
    cut = tmp_path / "cut.glb"
    cut.write_bytes(full[:-10])
    msg = (
        f"cut.glb: truncated GLB: header says {len(full)} bytes, "
        f"file has {len(full) - 10}"
    )
    with pytest.raises(InputError, match=re.escape(msg)) as info:
        load_gltf(cut)
    assert "\n" not in str(info.value)


def test_truncated_real_glb(tmp_path):
    real = (
        Path(__file__).resolve().parents[2]
        / ".."
        / "shared"
        / "assets"
        / "Box"
        / "glTF-Binary"
        / "Box.glb"
    )
    if not real.is_file():
        pytest.skip(f"sample asset not found at {real}")
    data = real.read_bytes()
    cut = tmp_path / "Box.glb"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated GLB: header says"):
        load_gltf(cut)


def test_glb_shorter_than_header(tmp_path):
    path = tmp_path / "tiny.glb"
    path.write_bytes(b"glTF\x02\x00")
    with pytest.raises(InputError, match="truncated GLB"):
        load_gltf(path)


def test_glb_bad_magic(tmp_path):
    data = bytearray(_embedded_glb(tmp_path).read_bytes())
    data[:4] = b"PK\x03\x04"
    path = tmp_path / "zip.glb"
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"zip\.glb: not a GLB file \(magic"):
        load_gltf(path)


def test_glb_bad_version(tmp_path):
    data = bytearray(_embedded_glb(tmp_path).read_bytes())
    data[4:8] = struct.pack("<I", 1)
    path = tmp_path / "v1.glb"
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="GLB version 1"):
        load_gltf(path)


def test_glb_trailing_bytes(tmp_path):
    data = _embedded_glb(tmp_path).read_bytes() + b"\0" * 8
    path = tmp_path / "long.glb"
    path.write_bytes(data)
    with pytest.raises(InputError, match=r"header says .* bytes, file has"):
        load_gltf(path)


def test_glb_chunk_past_end(tmp_path):
    data = bytearray(_embedded_glb(tmp_path).read_bytes())
    json_len = struct.unpack_from("<I", data, 12)[0]
    struct.pack_into("<I", data, 12, json_len + 4096)
    path = tmp_path / "chunk.glb"
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="truncated GLB: chunk 0 says"):
        load_gltf(path)


def test_glb_first_chunk_must_be_json(tmp_path):
    data = bytearray(_embedded_glb(tmp_path).read_bytes())
    struct.pack_into("<I", data, 16, 0x004E4942)
    path = tmp_path / "order.glb"
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="first chunk is not JSON"):
        load_gltf(path)


def test_glb_buffer_without_bin_chunk(tmp_path):
    doc, _ = _base()
    doc["buffers"] = [{"byteLength": 92}]
    path = tmp_path / "nobin.glb"
    path.write_bytes(_glb_bytes(doc, None))
    with pytest.raises(InputError, match="no GLB BIN chunk"):
        load_gltf(path)


# --------------------------------------------------------------------------- #
# URIs


def test_missing_buffer_names_file(tmp_path):
    doc, blob = _base()
    path = _write_gltf(tmp_path, doc, blob)
    (tmp_path / "quad.bin").unlink()
    with pytest.raises(InputError, match=r"quad\.gltf: buffer 0: file .*quad\.bin"):
        load_gltf(path)


def test_short_buffer(tmp_path):
    doc, blob = _base()
    path = _write_gltf(tmp_path, doc, blob[:50])
    with pytest.raises(InputError, match=re.escape("buffer 0 'quad.bin' has 50 bytes")):
        load_gltf(path)


def test_data_uris(tmp_path):
    doc, blob = _base()
    doc["buffers"][0]["uri"] = (
        "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    )
    doc["images"][0]["uri"] = "data:image/png;base64," + base64.b64encode(
        _png((1, 2, 3, 255))
    ).decode("ascii")
    path = tmp_path / "inline.gltf"
    path.write_text(json.dumps(doc))
    scene = load_gltf(path)
    prim = scene.nodes[0].mesh.primitives[0]
    np.testing.assert_array_equal(prim.positions, POSITIONS)
    tex = prim.material.base_color_texture.texture
    np.testing.assert_array_equal(tex.image[0, 0], (1, 2, 3, 255))


def test_bad_base64(tmp_path):
    doc, _ = _base()
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64,abc"
    path = tmp_path / "b64.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError, match="invalid base64"):
        load_gltf(path)


def test_percent_encoded_uri(tmp_path):
    doc, blob = _base()
    doc["images"][0]["uri"] = "my%20paint.png"
    path = _write_gltf(tmp_path, doc, blob, png=False)
    (tmp_path / "my paint.png").write_bytes(_png())
    tex = load_gltf(path, strict=True).nodes[0].mesh.primitives[0]
    assert tex.material.base_color_texture.texture.name == "my paint.png"


def _outside_texture(tmp_path: Path, uri_for) -> tuple[Path, Path]:
    """An asset in tmp/a/b/ whose image lies in tmp/, referenced by ``uri_for``."""
    outside = tmp_path / "x.png"
    outside.write_bytes(_png((5, 6, 7, 255)))
    doc, blob = _base()
    doc["images"][0]["uri"] = uri_for(outside)
    return _write_gltf(tmp_path / "a" / "b", doc, blob), outside


@pytest.mark.parametrize(
    "uri_for",
    [
        lambda p: "../../x.png",
        lambda p: str(p),
        lambda p: p.as_uri(),
    ],
    ids=["dotdot", "absolute", "file-uri"],
)
def test_uri_outside_folder_refused_unless_allowed(tmp_path, uri_for):
    path, outside = _outside_texture(tmp_path, uri_for)
    uri = uri_for(outside)
    with pytest.raises(InputError) as info:
        load_gltf(path)
    msg = str(info.value)
    assert str(path) in msg and uri in msg and "allow_external=True" in msg
    scene = load_gltf(path, allow_external=True)
    tex = scene.nodes[0].mesh.primitives[0].material.base_color_texture.texture
    assert not tex.placeholder
    np.testing.assert_array_equal(tex.image[0, 0], (5, 6, 7, 255))


def test_buffer_outside_folder_refused(tmp_path):
    doc, blob = _base()
    (tmp_path / "secret.bin").write_bytes(blob)
    doc["buffers"][0]["uri"] = "../secret.bin"
    path = _write_gltf(tmp_path / "asset", doc, blob)
    with pytest.raises(
        InputError, match=re.escape("buffer 0 URI '../secret.bin' is not inside")
    ):
        load_gltf(path)


def test_subfolder_uri_allowed(tmp_path):
    doc, blob = _base()
    doc["images"][0]["uri"] = "tex/../tex/paint.png"
    path = _write_gltf(tmp_path, doc, blob, png=False)
    (tmp_path / "tex").mkdir()
    (tmp_path / "tex" / "paint.png").write_bytes(_png())
    load_gltf(path, strict=True)


def test_http_uri_refused(tmp_path):
    doc, blob = _base()
    doc["images"][0]["uri"] = "https://example.com/paint.png"
    path = _write_gltf(tmp_path, doc, blob)
    with pytest.raises(InputError, match="web address; ember does not download"):
        load_gltf(path, allow_external=True)


# --------------------------------------------------------------------------- #
# Textures


def test_missing_texture_gives_placeholder_and_warning(tmp_path, caplog):
    doc, blob = _base()
    path = _write_gltf(tmp_path, doc, blob, png=False)
    with caplog.at_level(logging.WARNING, logger="ember"):
        scene = load_gltf(path)
    tex = scene.nodes[0].mesh.primitives[0].material.base_color_texture.texture
    assert tex.placeholder
    assert tex.image.shape == (8, 8, 4)
    np.testing.assert_array_equal(tex.image[0, 0], (255, 0, 255, 255))
    np.testing.assert_array_equal(tex.image[0, 1], (0, 0, 0, 255))
    (msg,) = [m for m in _messages(caplog) if "placeholder" in m]
    assert "paint.png" in msg and "Paint" in msg
    assert all(r.name == "ember" for r in caplog.records)


def test_missing_texture_strict(tmp_path):
    doc, blob = _base()
    path = _write_gltf(tmp_path, doc, blob, png=False)
    with pytest.raises(InputError, match=r"material 0 \('Paint'\).*paint\.png"):
        load_gltf(path, strict=True)


def test_undecodable_texture(tmp_path, caplog):
    doc, blob = _base()
    path = _write_gltf(tmp_path, doc, blob, png=False)
    (tmp_path / "paint.png").write_bytes(b"this is not a png")
    with caplog.at_level(logging.WARNING, logger="ember"):
        scene = load_gltf(path)
    tex = scene.nodes[0].mesh.primitives[0].material.base_color_texture.texture
    assert tex.placeholder
    assert any("not a readable" in m for m in _messages(caplog))
    with pytest.raises(InputError, match="not a readable"):
        load_gltf(path, strict=True)


def test_texture_used_as_srgb_and_linear_shares_pixels(tmp_path):
    doc, blob = _base()
    mat = doc["materials"][0]
    mat["emissiveTexture"] = {"index": 0}
    mat["normalTexture"] = {"index": 0, "scale": 0.5}
    mat["occlusionTexture"] = {"index": 0, "strength": 0.25}
    mat["pbrMetallicRoughness"]["metallicRoughnessTexture"] = {"index": 0}
    m = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
    m = m.material
    assert m.base_color_texture.texture is m.emissive_texture.texture
    assert m.base_color_texture.texture.srgb
    lin = m.normal_texture.texture
    assert not lin.srgb
    assert lin is m.occlusion_texture.texture is m.metallic_roughness_texture.texture
    assert lin is not m.base_color_texture.texture
    assert lin.image is m.base_color_texture.texture.image
    assert m.normal_texture.scale == 0.5
    assert m.occlusion_texture.scale == 0.25


@pytest.mark.parametrize(
    ("sampler", "expected"),
    [
        ({}, ("repeat", "repeat", "linear", "linear", "linear")),
        (
            {"wrapS": 33071, "wrapT": 33648, "magFilter": 9728, "minFilter": 9728},
            ("clamp-to-edge", "mirror-repeat", "nearest", "nearest", None),
        ),
        ({"minFilter": 9729}, ("repeat", "repeat", "linear", "linear", None)),
        ({"minFilter": 9984}, ("repeat", "repeat", "linear", "nearest", "nearest")),
        ({"minFilter": 9985}, ("repeat", "repeat", "linear", "linear", "nearest")),
        ({"minFilter": 9986}, ("repeat", "repeat", "linear", "nearest", "linear")),
        ({"minFilter": 9987}, ("repeat", "repeat", "linear", "linear", "linear")),
    ],
)
def test_samplers(tmp_path, sampler, expected):
    doc, blob = _base()
    doc["samplers"] = [sampler]
    doc["textures"][0]["sampler"] = 0
    prim = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
    s = prim.material.base_color_texture.texture.sampler
    assert (s.wrap_s, s.wrap_t, s.mag_filter, s.min_filter, s.mipmap_filter) == expected


def test_texcoord_1_without_the_attribute_falls_back_with_warning(tmp_path, caplog):
    doc, blob = _base()
    doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["texCoord"] = 1
    with caplog.at_level(logging.WARNING, logger="ember"):
        prim = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
    # The material keeps set 1; the primitive has none, so set 0 is drawn.
    assert prim.material.base_color_texture.texcoord == 1
    assert prim.uvs1 is None
    assert any("has no TEXCOORD_1" in m and "Quad" in m for m in _messages(caplog))


# --------------------------------------------------------------------------- #
# Extensions


def test_required_unknown_extension(tmp_path):
    doc, blob = _base()
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    path = _write_gltf(tmp_path, doc, blob)
    with pytest.raises(InputError) as info:
        load_gltf(path)
    assert str(info.value) == (
        f"{path}: requires unsupported glTF extension 'KHR_draco_mesh_compression'"
    )


def test_required_texture_transform_loads(tmp_path):
    doc, blob = _base()
    doc["extensionsUsed"] = doc["extensionsRequired"] = ["KHR_texture_transform"]
    doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = {
        "KHR_texture_transform": {"scale": [2, 3]}
    }
    scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    ref = scene.nodes[0].mesh.primitives[0].material.base_color_texture
    assert ref.uv_scale == (2.0, 3.0)


def test_optional_unknown_extension_warns_once(tmp_path, caplog):
    doc, blob = _base()
    doc["extensionsUsed"] = [
        "KHR_texture_transform",
        "VENDOR_unknown_extension",
        "KHR_materials_emissive_strength",
        "KHR_mesh_quantization",
    ]
    doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"] = {
        "KHR_texture_transform": {"scale": [2, 2]}
    }
    with caplog.at_level(logging.WARNING, logger="ember"):
        scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    assert scene.nodes[0].mesh is not None
    msgs = _messages(caplog)
    assert not any("KHR_texture_transform" in m for m in msgs)
    assert sum("'VENDOR_unknown_extension'" in m for m in msgs) == 1
    assert not any("emissive_strength" in m or "quantization" in m for m in msgs)


# --------------------------------------------------------------------------- #
# Accessors


def _single_attribute_doc(
    values: np.ndarray, ctype: int, kind: str, *, normalized=False, extra=None
) -> tuple[dict, bytes]:
    """A triangle whose POSITION is ``values`` in the given component type."""
    raw = values.tobytes()
    raw += b"\0" * (-len(raw) % 4)
    acc = {"bufferView": 0, "componentType": ctype, "count": len(values), "type": kind}
    if normalized:
        acc["normalized"] = True
    acc.update(extra or {})
    doc = {
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_mesh_quantization"],
        "buffers": [{"uri": "quad.bin", "byteLength": len(raw)}],
        "bufferViews": [{"buffer": 0, "byteLength": len(raw)}],
        "accessors": [acc],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}],
    }
    return doc, raw


@pytest.mark.parametrize(
    ("dtype", "ctype", "normalized", "expected"),
    [
        (np.int8, 5120, True, [[-1, 0, 1], [127 / 127, -1, 64 / 127], [0, 0, 0]]),
        (np.uint8, 5121, True, [[0, 0, 1], [1, 0, 128 / 255], [0, 0, 0]]),
        (np.int16, 5122, True, [[-1, 0, 1 / 32767], [1, -1, 0.5], [0, 0, 0]]),
        (np.uint16, 5123, True, [[0, 0, 1 / 65535], [1, 0, 0.5], [0, 0, 0]]),
        (np.int16, 5122, False, [[-3, 0, 7], [1, -2, 5], [0, 0, 0]]),
        (np.uint8, 5121, False, [[3, 0, 7], [1, 2, 5], [0, 0, 0]]),
        (np.uint32, 5125, False, [[3, 0, 7], [1, 2, 5], [0, 0, 0]]),
        (np.float32, 5126, False, [[0.5, 0, 7], [1, 2, 5], [0, 0, 0]]),
    ],
)
def test_component_types(tmp_path, dtype, ctype, normalized, expected):
    expected = np.array(expected, np.float64)
    if normalized:
        info = np.iinfo(dtype)
        raw = np.clip(np.round(expected * info.max), info.min, info.max)
        # -1 must also come from the most negative value (-128 -> -1).
        raw[0, 0] = info.min if info.min < 0 else raw[0, 0]
        values = raw.astype(dtype)
    else:
        values = expected.astype(dtype)
    doc, raw = _single_attribute_doc(values, ctype, "VEC3", normalized=normalized)
    prim = load_gltf(_write_gltf(tmp_path, doc, raw, png=False)).nodes[0].mesh
    got = prim.primitives[0].positions
    np.testing.assert_allclose(got, expected, atol=1e-2 if normalized else 0)
    assert got.dtype == np.float32


def test_byte_stride_interleaved(tmp_path):
    # POSITION and UV interleaved: 20 bytes per vertex.
    inter = np.zeros(4, dtype=[("p", "<f4", 3), ("uv", "<f4", 2)])
    inter["p"], inter["uv"] = POSITIONS, UVS
    raw = inter.tobytes() + INDICES.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "quad.bin", "byteLength": len(raw)}],
        "bufferViews": [
            {"buffer": 0, "byteLength": 80, "byteStride": 20},
            {"buffer": 0, "byteOffset": 80, "byteLength": 12},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
            {
                "bufferView": 0,
                "byteOffset": 12,
                "componentType": 5126,
                "count": 4,
                "type": "VEC2",
            },
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"},
        ],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2}
                ]
            }
        ],
        "nodes": [{"mesh": 0}],
    }
    prim = load_gltf(_write_gltf(tmp_path, doc, raw, png=False)).nodes[0].mesh
    np.testing.assert_array_equal(prim.primitives[0].positions, POSITIONS)
    np.testing.assert_array_equal(prim.primitives[0].uvs, UVS)


def test_sparse_accessor_and_missing_buffer_view(tmp_path):
    # Base: zeros (no bufferView); sparse sets vertices 1 and 2.
    sp_idx = np.array([1, 2], np.uint16).tobytes()
    sp_val = np.array([[1, 0, 0], [0, 1, 0]], np.float32).tobytes()
    raw = sp_idx + sp_val
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "quad.bin", "byteLength": len(raw)}],
        "bufferViews": [
            {"buffer": 0, "byteLength": 4},
            {"buffer": 0, "byteOffset": 4, "byteLength": 24},
        ],
        "accessors": [
            {
                "componentType": 5126,
                "count": 3,
                "type": "VEC3",
                "sparse": {
                    "count": 2,
                    "indices": {"bufferView": 0, "componentType": 5123},
                    "values": {"bufferView": 1},
                },
            }
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}],
    }
    prim = load_gltf(_write_gltf(tmp_path, doc, raw, png=False)).nodes[0].mesh
    np.testing.assert_array_equal(
        prim.primitives[0].positions, [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    )
    np.testing.assert_array_equal(prim.primitives[0].indices, [0, 1, 2])


def test_sparse_index_out_of_range(tmp_path):
    raw = np.array([7, 0], np.uint16).tobytes() + np.zeros(3, np.float32).tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "quad.bin", "byteLength": len(raw)}],
        "bufferViews": [
            {"buffer": 0, "byteLength": 2},
            {"buffer": 0, "byteOffset": 4, "byteLength": 12},
        ],
        "accessors": [
            {
                "componentType": 5126,
                "count": 3,
                "type": "VEC3",
                "sparse": {
                    "count": 1,
                    "indices": {"bufferView": 0, "componentType": 5123},
                    "values": {"bufferView": 1},
                },
            }
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "nodes": [{"mesh": 0}],
    }
    with pytest.raises(InputError, match="accessor 0 sparse index 7"):
        load_gltf(_write_gltf(tmp_path, doc, raw, png=False))


def test_accessor_past_buffer_view(tmp_path):
    doc, blob = _base()
    # Both attributes, so that their declared counts agree.
    doc["accessors"][0]["count"] = doc["accessors"][1]["count"] = 5
    with pytest.raises(InputError, match="accessor 0 needs 60 bytes of bufferView 0"):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_buffer_view_past_buffer(tmp_path):
    doc, blob = _base()
    doc["bufferViews"][2]["byteLength"] = 400
    with pytest.raises(
        InputError, match=r"bufferView 2 .* runs past the end of buffer"
    ):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_accessor_index_out_of_range(tmp_path):
    doc, blob = _base()
    doc["meshes"][0]["primitives"][0]["attributes"]["NORMAL"] = 9
    with pytest.raises(InputError, match="refers to accessor 9, but the file has 3"):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_vertex_index_out_of_range(tmp_path):
    doc, blob = _base()
    blob = blob[:80] + np.array([0, 1, 2, 2, 1, 9], np.uint16).tobytes()
    with pytest.raises(InputError, match=r"index 9 \(accessor 2\) is out of range"):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_wrong_attribute_type(tmp_path):
    doc, blob = _base()
    # POSITION pointed at the VEC2 texture coordinates.
    doc["meshes"][0]["primitives"][0]["attributes"] = {"POSITION": 1}
    with pytest.raises(
        InputError, match="POSITION uses accessor 1 of type VEC2, expected VEC3"
    ):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_unknown_component_type(tmp_path):
    doc, blob = _base()
    doc["accessors"][0]["componentType"] = 5130
    with pytest.raises(InputError, match="accessor 0 has unknown componentType 5130"):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_attribute_count_mismatch(tmp_path):
    doc, blob = _base()
    doc["accessors"][1]["count"] = 3
    with pytest.raises(InputError, match="TEXCOORD_0 has 3 values but POSITION has 4"):
        load_gltf(_write_gltf(tmp_path, doc, blob))


# --------------------------------------------------------------------------- #
# Primitives


def _mode_doc(mode: int, indices: list[int]) -> tuple[dict, bytes]:
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 0, 0]], np.float32)
    idx = np.array(indices, np.uint32)
    raw = pos.tobytes() + idx.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "quad.bin", "byteLength": len(raw)}],
        "bufferViews": [
            {"buffer": 0, "byteLength": 60},
            {"buffer": 0, "byteOffset": 60, "byteLength": 4 * len(idx)},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 5, "type": "VEC3"},
            {
                "bufferView": 1,
                "componentType": 5125,
                "count": len(idx),
                "type": "SCALAR",
            },
        ],
        "meshes": [
            {
                "primitives": [
                    {"attributes": {"POSITION": 0}, "indices": 1, "mode": mode}
                ]
            }
        ],
        "nodes": [{"mesh": 0}],
    }
    return doc, raw


def test_triangle_strip(tmp_path):
    doc, raw = _mode_doc(5, [0, 1, 2, 3, 4])
    prim = load_gltf(_write_gltf(tmp_path, doc, raw, png=False)).nodes[0].mesh
    np.testing.assert_array_equal(
        prim.primitives[0].indices.reshape(-1, 3), [[0, 1, 2], [1, 3, 2], [2, 3, 4]]
    )


def test_triangle_fan(tmp_path):
    doc, raw = _mode_doc(6, [0, 1, 2, 3, 4])
    prim = load_gltf(_write_gltf(tmp_path, doc, raw, png=False)).nodes[0].mesh
    np.testing.assert_array_equal(
        prim.primitives[0].indices.reshape(-1, 3), [[1, 2, 0], [2, 3, 0], [3, 4, 0]]
    )


@pytest.mark.parametrize("mode", [0, 1, 2, 3])
def test_points_and_lines_skipped(tmp_path, caplog, mode):
    doc, raw = _mode_doc(mode, [0, 1, 2])
    # Keep one real triangle primitive so the mesh survives.
    doc["meshes"][0]["primitives"].append({"attributes": {"POSITION": 0}, "indices": 1})
    with caplog.at_level(logging.WARNING, logger="ember"):
        scene = load_gltf(_write_gltf(tmp_path, doc, raw, png=False))
    assert len(scene.nodes[0].mesh.primitives) == 1
    assert any(f"(mode {mode})" in m and "skipped" in m for m in _messages(caplog))


def test_non_indexed_primitive(tmp_path):
    doc, blob = _base()
    del doc["meshes"][0]["primitives"][0]["indices"]
    doc["accessors"][0]["count"] = 3
    doc["accessors"][1]["count"] = 3
    prim = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
    np.testing.assert_array_equal(prim.indices, [0, 1, 2])


def test_tangents_kept_and_generated(tmp_path):
    doc, blob = _base()
    normals = np.tile(np.float32([0, 0, 1]), (4, 1))
    tangents = np.tile(np.float32([1, 0, 0, -1]), (4, 1))
    extra = normals.tobytes() + tangents.tobytes()
    off = len(blob) + (-len(blob) % 4)
    blob = blob + b"\0" * (off - len(blob)) + extra
    doc["buffers"][0]["byteLength"] = len(blob)
    doc["bufferViews"] += [
        {"buffer": 0, "byteOffset": off, "byteLength": 48},
        {"buffer": 0, "byteOffset": off + 48, "byteLength": 64},
    ]
    doc["accessors"] += [
        {"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC3"},
        {"bufferView": 4, "componentType": 5126, "count": 4, "type": "VEC4"},
    ]
    attrs = doc["meshes"][0]["primitives"][0]["attributes"]
    attrs.update(NORMAL=3, TANGENT=4)
    prim = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
    np.testing.assert_array_equal(prim.tangents, tangents)
    # Tangents without normals are ignored, as the spec says; both get generated.
    del attrs["NORMAL"]
    prim = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
    np.testing.assert_allclose(prim.tangents[:, 3], 1.0)


# --------------------------------------------------------------------------- #
# Materials


def test_material_fields(tmp_path):
    doc, blob = _base()
    doc["extensionsUsed"] = ["KHR_materials_emissive_strength"]
    doc["materials"] = [
        {
            "name": "Glow",
            "pbrMetallicRoughness": {
                "baseColorFactor": [0.5, 0.25, 1.0, 0.75],
                "metallicFactor": 0.2,
                "roughnessFactor": 0.7,
            },
            "emissiveFactor": [1.0, 0.5, 0.0],
            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 5}},
            "alphaMode": "MASK",
            "alphaCutoff": 0.3,
            "doubleSided": True,
        }
    ]
    m = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
    m = m.material
    assert m.name == "Glow"
    assert m.base_color_factor == (0.5, 0.25, 1.0, 0.75)
    assert (m.metallic_factor, m.roughness_factor) == (0.2, 0.7)
    assert m.emissive_factor == (1.0, 0.5, 0.0)
    assert m.emissive_strength == 5.0
    assert (m.alpha_mode, m.alpha_cutoff, m.double_sided) == ("MASK", 0.3, True)
    assert m.base_color_texture is None


def test_material_defaults(tmp_path):
    doc, blob = _base()
    doc["materials"] = [{}]
    m = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
    m = m.material
    assert m.base_color_factor == (1.0, 1.0, 1.0, 1.0)
    assert (m.metallic_factor, m.roughness_factor) == (1.0, 1.0)
    assert (m.alpha_mode, m.alpha_cutoff, m.double_sided) == ("OPAQUE", 0.5, False)
    assert m.emissive_strength == 1.0


def test_out_of_range_factors_clamped_with_warning(tmp_path, caplog):
    doc, blob = _base()
    doc["materials"] = [
        {
            "name": "Hot",
            "pbrMetallicRoughness": {
                "baseColorFactor": [1.5, 0.5, -0.1, 1.0],
                "metallicFactor": 2.0,
                "roughnessFactor": -1,
            },
            "emissiveFactor": [3.0, 0.0, 0.0],
            "alphaMode": "GLASS",
        }
    ]
    with caplog.at_level(logging.WARNING, logger="ember"):
        m = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh.primitives[0]
    m = m.material
    assert m.base_color_factor == (1.0, 0.5, 0.0, 1.0)
    assert (m.metallic_factor, m.roughness_factor) == (1.0, 0.0)
    assert m.emissive_factor == (1.0, 0.0, 0.0)
    assert m.alpha_mode == "OPAQUE"
    msgs = [x for x in _messages(caplog) if "'Hot'" in x]
    assert any("metallicFactor" in x for x in msgs)
    assert any("alphaMode" in x for x in msgs)
    assert len(msgs) >= 6


def test_no_material_uses_one_shared_default(tmp_path):
    doc, blob = _base()
    prim = doc["meshes"][0]["primitives"][0]
    del prim["material"]
    doc["meshes"][0]["primitives"].append(copy.deepcopy(prim))
    mesh = load_gltf(_write_gltf(tmp_path, doc, blob)).nodes[0].mesh
    a, b = mesh.primitives
    assert a.material is b.material
    assert a.material.name == "default"


# --------------------------------------------------------------------------- #
# Nodes, scenes, cameras, lights


def test_node_transforms_and_shared_mesh(tmp_path):
    doc, blob = _base()
    m = np.arange(16, dtype=np.float64).reshape(4, 4)
    m[3] = (0, 0, 0, 1)
    doc["nodes"] = [
        {
            "name": "root",
            "translation": [1, 2, 3],
            "rotation": [0, 0, math.sin(0.25), math.cos(0.25)],
            "scale": [2, 2, 2],
            "children": [1, 2],
            "mesh": 0,
        },
        {"name": "m", "matrix": m.T.reshape(-1).tolist(), "mesh": 0},
        {"name": "leaf"},
    ]
    doc["scenes"] = [{"nodes": [0]}]
    scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    (root,) = scene.nodes
    assert root.translation == (1.0, 2.0, 3.0)
    assert root.scale == (2.0, 2.0, 2.0)
    np.testing.assert_allclose(root.rotation, (0, 0, math.sin(0.25), math.cos(0.25)))
    child, leaf = root.children
    np.testing.assert_array_equal(child.local_matrix(), m)
    assert leaf.name == "leaf" and leaf.mesh is None
    assert child.mesh is root.mesh
    worlds = {n.name: w for n, w in scene.walk()}
    np.testing.assert_allclose(worlds["m"], root.local_matrix() @ m)


def test_scene_choice(tmp_path):
    doc, blob = _base()
    doc["nodes"] = [{"name": "a", "mesh": 0}, {"name": "b"}, {"name": "c"}]
    doc["scenes"] = [{"nodes": [0]}, {"nodes": [1, 2]}]
    doc["scene"] = 1
    scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    assert [n.name for n in scene.nodes] == ["b", "c"]
    del doc["scene"]
    scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    assert [n.name for n in scene.nodes] == ["a"]
    # No scenes at all: every root node.
    del doc["scenes"]
    doc["nodes"][0]["children"] = [2]
    scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    assert [n.name for n in scene.nodes] == ["a", "b"]
    assert [c.name for c in scene.nodes[0].children] == ["c"]


def test_node_cycle(tmp_path):
    doc, blob = _base()
    doc["nodes"] = [{"children": [1]}, {"children": [0]}]
    with pytest.raises(InputError, match="its own ancestor"):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_node_with_two_parents(tmp_path):
    doc, blob = _base()
    doc["nodes"] = [{"children": [2]}, {"children": [2]}, {}]
    doc["scenes"] = [{"nodes": [0, 1]}]
    with pytest.raises(InputError, match="node 2 has more than one parent"):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_bad_node_matrix(tmp_path):
    doc, blob = _base()
    doc["nodes"][0]["matrix"] = [1, 0, 0]
    with pytest.raises(InputError, match=r"node 0 \('quad'\) matrix must be 16"):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_cameras(tmp_path, caplog):
    doc, blob = _base()
    doc["cameras"] = [
        {
            "name": "persp",
            "type": "perspective",
            "perspective": {"yfov": 0.9, "znear": 0.1, "zfar": 50, "aspectRatio": 1.5},
        },
        {"type": "perspective", "perspective": {"yfov": 0.7, "znear": 0.01}},
        {
            "name": "ortho",
            "type": "orthographic",
            "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1, "zfar": 10},
        },
    ]
    doc["nodes"] += [{"camera": 0}, {"camera": 1}, {"camera": 2, "name": "o"}]
    doc["scenes"] = [{"nodes": [0, 1, 2, 3]}]
    with caplog.at_level(logging.WARNING, logger="ember"):
        scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    cams = [c for _, c, _ in scene.cameras()]
    assert len(cams) == 2
    assert (cams[0].name, cams[0].yfov, cams[0].znear) == ("persp", 0.9, 0.1)
    assert (cams[0].zfar, cams[0].aspect) == (50.0, 1.5)
    assert (cams[1].zfar, cams[1].aspect) == (None, None)
    assert scene.nodes[3].camera is None
    assert any("'ortho'" in m and "orthographic" in m for m in _messages(caplog))


def test_punctual_lights(tmp_path):
    doc, blob = _base()
    doc["extensionsUsed"] = ["KHR_lights_punctual"]
    doc["extensions"] = {
        "KHR_lights_punctual": {
            "lights": [
                {
                    "type": "directional",
                    "name": "sun",
                    "intensity": 3,
                    "color": [1, 0.9, 0.8],
                },
                {"type": "point", "range": 12},
                {"type": "spot", "spot": {}},
                {
                    "type": "spot",
                    "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5},
                },
            ]
        }
    }
    doc["nodes"] += [
        {"extensions": {"KHR_lights_punctual": {"light": i}}} for i in range(4)
    ]
    doc["nodes"].append({"extensions": {"KHR_lights_punctual": {"light": 0}}})
    doc["scenes"] = [{"nodes": [0, 1, 2, 3, 4, 5]}]
    scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    lights = [light for _, light, _ in scene.lights()]
    sun, point, spot_default, spot = lights[:4]
    assert (sun.kind, sun.name, sun.intensity, sun.color) == (
        "directional",
        "sun",
        3.0,
        (1.0, 0.9, 0.8),
    )
    assert (point.kind, point.intensity, point.range) == ("point", 1.0, 12.0)
    assert (spot_default.inner_cone_angle, spot_default.outer_cone_angle) == (
        0.0,
        math.pi / 4,
    )
    assert (spot.inner_cone_angle, spot.outer_cone_angle) == (0.2, 0.5)
    assert lights[4] is sun


def test_light_cast_shadows_from_extras(tmp_path):
    doc, blob = _base()
    doc["extensions"] = {
        "KHR_lights_punctual": {
            "lights": [
                {"type": "spot", "extras": {"cast_shadows": False}},
                {"type": "point", "extras": {"cast_shadows": True}},
                {"type": "point", "extras": {"note": "no flag"}},
                {"type": "point"},
            ]
        }
    }
    doc["nodes"] += [
        {"extensions": {"KHR_lights_punctual": {"light": i}}} for i in range(4)
    ]
    doc["scenes"] = [{"nodes": [0, 1, 2, 3, 4]}]
    scene = load_gltf(_write_gltf(tmp_path, doc, blob))
    casts = [light.cast_shadows for _, light, _ in scene.lights()]
    # Without the flag a light casts, as Light's own default.
    assert casts == [False, True, True, True]


@pytest.mark.parametrize(
    ("light", "field"),
    [
        (
            {"type": "spot", "extras": {"cast_shadows": "yes"}},
            "extras.cast_shadows must be true or false, got 'yes'",
        ),
        (
            {"type": "point", "extras": {"cast_shadows": 1}},
            "extras.cast_shadows must be true or false, got 1",
        ),
        ({"type": "point", "intensity": -4}, "intensity"),
        ({"type": "point", "range": -1.0}, "range"),
        (
            {"type": "spot", "spot": {"innerConeAngle": 1.0, "outerConeAngle": 0.5}},
            "cone",
        ),
        ({"type": "laser"}, "kind"),
    ],
)
def test_invalid_light_is_an_error_naming_it(tmp_path, light, field):
    doc, blob = _base()
    light = {**light, "name": "lamp"}
    doc["extensions"] = {"KHR_lights_punctual": {"lights": [light]}}
    doc["nodes"][0]["extensions"] = {"KHR_lights_punctual": {"light": 0}}
    with pytest.raises(InputError, match=rf"light 0 \('lamp'\).*{field}"):
        load_gltf(_write_gltf(tmp_path, doc, blob))


def test_skins_and_animations_logged_once(tmp_path, caplog):
    doc, blob = _base()
    doc["animations"] = [{"channels": [], "samplers": []}]
    doc["skins"] = [{"joints": [0]}]
    with caplog.at_level(logging.INFO, logger="ember"):
        load_gltf(_write_gltf(tmp_path, doc, blob))
    infos = [r for r in caplog.records if r.levelno == logging.INFO]
    assert len(infos) == 1
    assert "animations" in infos[0].getMessage() and "skins" in infos[0].getMessage()
