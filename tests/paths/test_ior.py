"""KHR_materials_ior: a dielectric's reflectance at normal incidence is
((ior - 1) / (ior + 1))^2, the same in every path."""

from __future__ import annotations

import json

import numpy as np
import pytest

import ember
from ember.errors import InputError
from ember.renderer import Renderer
from ember.scene.export import write_glb
from ember.scene.model import Light, Material, Node
from ember.view import PATHS, View
from tests.paths.helpers import dark_scene, facing_camera
from tests.scene.test_gltf_uv import CELLS, _quad


def _head_on(path: str, ior: float) -> float:
    # A black rough dielectric lit head-on by a point light at distance d, so
    # only the specular lobe reflects: at the centre n = v = l = h, D = 1/pi
    # (a = 1), V = 1/4 and Schlick's F = F0 exactly.
    mat = Material(
        name="black",
        base_color_factor=(0, 0, 0, 1),
        metallic_factor=0.0,
        roughness_factor=1.0,
        ior=ior,
    )
    light = Node(
        name="lamp", translation=(0, 0, 0.5), light=Light(kind="point", intensity=2.0)
    )
    r = Renderer(16, 16, View(path=path, shadows=None, default_lights=False))
    f = r.render(dark_scene(mat, [light]), facing_camera(1.0, yfov=0.05))
    return f.hdr[8, 8, :3]


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("ior", [1.0, 1.5, 2.0])
def test_ior_sets_the_dielectric_f0(ior, path, gpu):
    f0 = ((ior - 1) / (ior + 1)) ** 2
    expected = f0 / (4 * np.pi) * 2.0 / 0.5**2
    got = _head_on(path, ior)
    if ior == 1.0:
        # F0 = 0: no highlight at all.
        assert np.all(got == 0.0)
    else:
        # The deferred paths store sqrt(F0) in 8 bits (sqrt(1/9) = 0.333 is
        # 85/255 exactly, 0.2 is 51/255): exact codes here, so the forward
        # tolerance of the point-light test (2e-3) holds everywhere.
        np.testing.assert_allclose(got, expected, rtol=2e-3)


def _quad_with_ior(folder, ior) -> object:
    path = _quad(folder, np.ascontiguousarray(CELLS))
    doc = json.loads(path.read_text())
    doc["extensionsUsed"] = ["KHR_materials_ior"]
    doc["materials"][0]["extensions"] = {"KHR_materials_ior": {"ior": ior}}
    path.write_text(json.dumps(doc))
    return path


def _ior(scene) -> float:
    return scene.nodes[0].mesh.primitives[0].material.ior


def test_loader_reads_ior_and_export_keeps_it(tmp_path, caplog):
    scene = ember.load(_quad_with_ior(tmp_path / "a", 1.33))
    assert _ior(scene) == 1.33
    assert "KHR_materials_ior" not in caplog.text
    out = tmp_path / "out.glb"
    write_glb(scene, out)
    assert _ior(ember.load(out)) == 1.33


def test_ior_below_one_is_clamped_with_a_warning(tmp_path, caplog):
    scene = ember.load(_quad_with_ior(tmp_path, 0.5))
    assert _ior(scene) == 1.0
    assert "KHR_materials_ior.ior 0.5 is out of range; clamped to 1.0" in caplog.text


def test_material_refuses_ior_below_one():
    with pytest.raises(InputError, match="ior must be finite and >= 1"):
        Material(ior=0.9)
