"""KHR_texture_transform and the second UV set (TEXCOORD_1), in every path.

Each case is a quad that fills the view, textured through a transform (or
through TEXCOORD_1), and compared with the same quad drawn through TEXCOORD_0
with no transform and a texture whose texels were moved in numpy to where the
transform puts them. Nearest filtering without mipmaps makes both fetch the
same texels, so the images agree to rounding.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import ember
from ember.renderer import Renderer
from ember.scene.export import write_glb
from ember.scene.model import Texture, TextureRef
from ember.view import PATHS, View
from tests.conftest import asset

SIZE = (48, 48)
# The quad spans [-1, 1]; the camera at z = 1 sees [-0.9, 0.9] of it, so the
# quad fills the view and no pixel centre falls on a cell boundary.
YFOV = 2 * math.atan(0.9)

# 2x2 texels, row 0 at the top (v < 0.5): red, green / blue, white.
CELLS = np.array(
    [
        [[230, 20, 20, 255], [20, 230, 20, 255]],
        [[20, 20, 230, 255], [230, 230, 230, 255]],
    ],
    np.uint8,
)
POS = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
UV = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)
IDX = np.array([0, 1, 2, 0, 2, 3], np.uint16)
NEAREST = {"magFilter": 9728, "minFilter": 9728, "wrapS": 10497, "wrapT": 10497}


def _quad(
    folder: Path,
    image: np.ndarray,
    *,
    slot: str = "baseColorTexture",
    info: dict | None = None,
    uv1: np.ndarray | None = None,
    sampler: dict | None = None,
    name: str = "quad",
) -> Path:
    """A glTF quad facing a camera, ``image`` on the material ``slot``."""
    folder.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(folder / f"{name}.png")
    blob = POS.tobytes() + UV.tobytes() + IDX.tobytes()
    views = [
        {"buffer": 0, "byteOffset": 0, "byteLength": 48},
        {"buffer": 0, "byteOffset": 48, "byteLength": 32},
        {"buffer": 0, "byteOffset": 80, "byteLength": 12},
    ]
    accessors = [
        {
            "bufferView": 0,
            "componentType": 5126,
            "count": 4,
            "type": "VEC3",
            "min": [-1, -1, 0],
            "max": [1, 1, 0],
        },
        {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
        {"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"},
    ]
    attrs = {"POSITION": 0, "TEXCOORD_0": 1}
    if uv1 is not None:
        views.append({"buffer": 0, "byteOffset": 92, "byteLength": 32})
        accessors.append(
            {"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC2"}
        )
        attrs["TEXCOORD_1"] = 3
        blob += np.asarray(uv1, np.float32).tobytes()
    (folder / f"{name}.bin").write_bytes(blob)
    tex = {"index": 0, **(info or {})}
    pbr: dict = {"metallicFactor": 0.0, "roughnessFactor": 1.0}
    material: dict = {"pbrMetallicRoughness": pbr}
    if slot == "baseColorTexture":
        pbr["baseColorTexture"] = tex
    else:
        material[slot] = tex
        if slot == "emissiveTexture":
            material["emissiveFactor"] = [1, 1, 1]
    doc = {
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_texture_transform"],
        "buffers": [{"uri": f"{name}.bin", "byteLength": len(blob)}],
        "bufferViews": views,
        "accessors": accessors,
        "meshes": [
            {"primitives": [{"attributes": attrs, "indices": 2, "material": 0}]}
        ],
        "materials": [material],
        "samplers": [sampler or NEAREST],
        "textures": [{"source": 0, "sampler": 0}],
        "images": [{"uri": f"{name}.png"}],
        "cameras": [
            {
                "type": "perspective",
                "perspective": {"yfov": YFOV, "znear": 0.05, "zfar": 10},
            }
        ],
        "nodes": [{"mesh": 0}, {"camera": 0, "translation": [0, 0, 1]}],
        "scenes": [{"nodes": [0, 1]}],
        "scene": 0,
    }
    path = folder / f"{name}.gltf"
    path.write_text(json.dumps(doc))
    return path


def _moved(matrix: np.ndarray, n: int) -> np.ndarray:
    """An n x n texture whose texel (i, j) holds the CELLS texel that the affine
    ``matrix`` maps that texel's centre to, with repeat wrapping."""
    out = np.zeros((n, n, 4), np.uint8)
    for i in range(n):
        for j in range(n):
            u, v = matrix @ np.array([(j + 0.5) / n, (i + 0.5) / n, 1.0])
            out[i, j] = CELLS[int(v % 1.0 * 2), int(u % 1.0 * 2)]
    return out


def _render(path: str, gltf: Path) -> np.ndarray:
    frame = Renderer(*SIZE, View(path=path)).render(ember.load(gltf))
    return frame.image[..., :3].astype(np.int16)


TRANSFORMS = {
    "offset": {"offset": [0.5, 0.0]},
    "rotation": {"rotation": math.pi / 2},
    "scale": {"scale": [2.0, 1.0]},
    "all": {"offset": [0.5, 0.5], "rotation": -math.pi / 2, "scale": [2.0, 0.5]},
}


def test_rotation_turns_the_texture_clockwise_on_screen():
    # A quarter turn as TextureTransformTest expects it (its arrow meets the
    # green marker, not the red one of the opposite sense): the 2 x 2 image
    # red, green / blue, white shows blue, red / white, green.
    ref = TextureRef(Texture(np.zeros((1, 1, 4), np.uint8)), uv_rotation=math.pi / 2)
    red, green, blue, white = CELLS.reshape(4, 4)
    want = np.array([[blue, red], [white, green]])
    assert np.array_equal(_moved(ref.uv_matrix(), 2), want)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("case", sorted(TRANSFORMS))
def test_texture_transform_moves_texels(case, path, tmp_path, gpu):
    xf = TRANSFORMS[case]
    ref_info = TextureRef(
        Texture(np.zeros((1, 1, 4), np.uint8)),
        uv_offset=tuple(xf.get("offset", (0.0, 0.0))),
        uv_rotation=xf.get("rotation", 0.0),
        uv_scale=tuple(xf.get("scale", (1.0, 1.0))),
    )
    # Every transform here maps cell boundaries onto multiples of 1/4.
    expected = _moved(ref_info.uv_matrix(), 4)
    got = _render(
        path,
        _quad(
            tmp_path / "a",
            np.ascontiguousarray(CELLS),
            info={"extensions": {"KHR_texture_transform": xf}},
        ),
    )
    want = _render(path, _quad(tmp_path / "b", expected))
    plain = _render(path, _quad(tmp_path / "c", np.ascontiguousarray(CELLS)))
    # The cells are told apart: the untransformed quad differs from the target.
    assert np.abs(plain - want).max() > 100
    # The same texels through the same lighting: equal but for rounding (1).
    assert np.abs(got - want).max() <= 1


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize(
    "slot", ["baseColorTexture", "occlusionTexture", "emissiveTexture"]
)
def test_second_uv_set(slot, path, tmp_path, gpu):
    # TEXCOORD_1 is TEXCOORD_0 moved half a quad to the right: the texture
    # read through it shows its columns swapped.
    uv1 = UV + np.array([0.5, 0.0], np.float32)
    swapped = np.ascontiguousarray(CELLS[:, ::-1])
    got = _render(
        path,
        _quad(
            tmp_path / "a",
            np.ascontiguousarray(CELLS),
            slot=slot,
            info={"texCoord": 1},
            uv1=uv1,
        ),
    )
    want = _render(path, _quad(tmp_path / "b", swapped, slot=slot, uv1=uv1))
    plain = _render(path, _quad(tmp_path / "c", np.ascontiguousarray(CELLS), slot=slot))
    # Occlusion only dims the ambient term and emission adds to lit white, so
    # their cells differ less than the base colour's: measured 33 and 32.
    assert np.abs(plain - want).max() > 20
    assert np.abs(got - want).max() <= 1


TRILINEAR = {"magFilter": 9729, "minFilter": 9987, "wrapS": 10497, "wrapT": 10497}


def _checker(n: int) -> np.ndarray:
    c = (np.indices((n, n)).sum(0) % 2 * 255).astype(np.uint8)
    return np.ascontiguousarray(np.stack([c, c, c, np.full_like(c, 255)], -1))


def test_transform_scales_the_uv_derivatives(tmp_path, gpu):
    # A one-texel checker repeated 4 times across the quad: about 2.4 texels a
    # pixel, so the mip chain must average it to grey. Derivatives that missed
    # the scale would pick the full-resolution level and alias. The same quad
    # with the checker tiled 4 x 4 in the image and no transform is the target.
    scaled = _quad(
        tmp_path / "a",
        _checker(32),
        info={"extensions": {"KHR_texture_transform": {"scale": [4.0, 4.0]}}},
        sampler=TRILINEAR,
    )
    tiled = _quad(tmp_path / "b", _checker(128), sampler=TRILINEAR)
    for path in PATHS:
        got = _render(path, scaled)
        want = _render(path, tiled)
        # Measured: equal to the level (0) in every path, and a spread of 3.5
        # across the view where full-resolution texels would give about 127.
        assert np.abs(got - want).max() <= 1, path
        assert got.std() < 20, path


def _yellow(image: np.ndarray) -> np.ndarray:
    r, g, b = (image[..., i].astype(int) for i in range(3))
    return (r > 150) & (g > 150) & (b < 90)


@pytest.fixture(scope="module")
def transform_test(lavapipe):
    scene = ember.load(asset("TextureTransformTest/glTF/TextureTransformTest.gltf"))
    return {p: Renderer(320, 180, View(path=p)).render(scene).image for p in PATHS}


def test_texture_transform_test_golden(transform_test, assert_golden):
    image = transform_test["forward"]
    # The top row's three quads show the UV atlas at three offsets; each cell
    # is yellow where an offset was not applied. Rendered right, they show the
    # green, blue and cyan "correct" ticks (and the bottom row's arrows meet
    # the green markers, which the golden holds).
    top = image[35:90, 95:235, :3]
    assert _yellow(top).sum() == 0
    assert_golden("texture_transform_test", image)


@pytest.mark.parametrize("path", [p for p in PATHS if p != "forward"])
def test_texture_transform_test_paths_agree(path, transform_test):
    ref = transform_test["forward"][..., :3].astype(int)
    got = transform_test[path][..., :3].astype(int)
    # Measured: at most 6 levels apart (the visibility path's rebuilt
    # attributes round differently), on no pixel beyond 8.
    assert (np.abs(got - ref).max(-1) > 8).mean() == 0


def _load_quad(tmp_path: Path, **kw):
    return ember.load(_quad(tmp_path, np.ascontiguousarray(CELLS), **kw))


def _material(scene):
    return next(iter(scene.nodes[0].mesh.primitives)).material


def test_loader_reads_the_transform_and_uv_set(tmp_path):
    xf = {"offset": [0.25, -2.0], "rotation": 0.5, "scale": [3.0, -1.0]}
    scene = _load_quad(
        tmp_path,
        info={
            "texCoord": 0,
            "extensions": {"KHR_texture_transform": {**xf, "texCoord": 1}},
        },
        uv1=UV * 2,
    )
    ref = _material(scene).base_color_texture
    # The extension's texCoord overrides the textureInfo's; offsets and scales
    # outside [0, 1] (and negative) are kept.
    assert ref.texcoord == 1
    assert ref.uv_offset == (0.25, -2.0)
    assert ref.uv_rotation == 0.5
    assert ref.uv_scale == (3.0, -1.0)
    prim = scene.nodes[0].mesh.primitives[0]
    assert np.array_equal(prim.uvs1, UV * 2)


def test_loader_warns_on_bad_uv_sets_and_values(tmp_path, caplog):
    scene = _load_quad(
        tmp_path / "a",
        info={
            "texCoord": 2,
            "extensions": {"KHR_texture_transform": {"rotation": "x"}},
        },
    )
    ref = _material(scene).base_color_texture
    assert ref.texcoord == 0 and ref.uv_rotation == 0.0
    text = caplog.text
    assert "uses TEXCOORD_2" in text
    assert "baseColorTexture.extensions.KHR_texture_transform.rotation" in text
    caplog.clear()
    scene = _load_quad(tmp_path / "b", info={"texCoord": 1})
    assert _material(scene).base_color_texture.texcoord == 1
    assert scene.nodes[0].mesh.primitives[0].uvs1 is None
    assert "has no TEXCOORD_1 but its material reads it" in caplog.text


def test_texture_transform_is_not_reported_unsupported(tmp_path, caplog):
    _load_quad(tmp_path)
    assert "KHR_texture_transform" not in caplog.text


def test_export_keeps_uv_set_and_transform(tmp_path):
    scene = _load_quad(
        tmp_path,
        info={
            "texCoord": 1,
            "extensions": {
                "KHR_texture_transform": {"rotation": 1.0, "offset": [0.5, 0.0]}
            },
        },
        uv1=UV * 3,
    )
    out = tmp_path / "out.glb"
    write_glb(scene, out)
    back = ember.load(out)
    ref = _material(back).base_color_texture
    assert ref.texcoord == 1
    assert ref.uv_offset == (0.5, 0.0) and ref.uv_rotation == 1.0
    assert np.array_equal(back.nodes[0].mesh.primitives[0].uvs1, UV * 3)


def test_multi_uv_test_golden(lavapipe, assert_golden):
    # The glTF logo is an emissive texture on TEXCOORD_1, one whole logo to a
    # face; read through TEXCOORD_0 it would be cut and placed otherwise.
    scene = ember.load(asset("MultiUVTest/glTF-Binary/MultiUVTest.glb"))
    image = Renderer(320, 180).render(scene).image
    assert_golden("multi_uv_test", image)
    vis = Renderer(320, 180, View(path="visibility")).render(scene).image
    diff = np.abs(vis[..., :3].astype(int) - image[..., :3].astype(int)).max(-1)
    # As in TextureTransformTest: rebuilt attributes round a few levels apart.
    assert (diff > 8).mean() < 0.001
