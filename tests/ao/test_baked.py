"""Baked ambient occlusion: the CPU baker (ember.ao.bake), the ``ao`` output
of ``View(ao=Baked())`` and the ``ember bake-ao`` command."""

from __future__ import annotations

import json
import math
import struct
import sys

import numpy as np
import pytest

from ember.ao import Baked
from ember.errors import InputError
from ember.scene import shapes
from ember.scene.export import write_glb
from ember.scene.gltf import load_gltf
from ember.scene.model import Camera, Material, Mesh, Node, Primitive, Scene
from ember.scene.shapes import look_at_rotation
from tests.conftest import asset, one_error

pytest.importorskip("embreex")

from ember.ao.bake import bake_ao

RADIUS = 0.5


def _corner(floor_size: float = 1.0) -> Scene:
    """A floor in the XZ plane (its UVs are unique: u along +X, v along +Z)
    with a wall along its -Z edge and one along its -X edge, each 1 m high
    and 0.1 m thick, standing just outside the floor."""
    h = 0.5 * floor_size
    s = Scene()
    s.add(
        Node(
            name="floor", mesh=Mesh([shapes.plane((floor_size, floor_size))], "floor")
        ),
        Node(
            name="wall_z",
            mesh=Mesh([shapes.box((floor_size + 0.2, 1.0, 0.1))], "wall_z"),
            translation=(0.0, 0.5, -h - 0.05),
        ),
        Node(
            name="wall_x",
            mesh=Mesh([shapes.box((0.1, 1.0, floor_size))], "wall_x"),
            translation=(-h - 0.05, 0.5, 0.0),
        ),
    )
    return s


def _floor_ao(scene: Scene) -> np.ndarray:
    ref = scene.nodes[0].mesh.primitives[0].material.occlusion_texture
    assert ref is not None and ref.texcoord == 0
    return ref.texture.image[..., 0].astype(np.float64) / 255.0


def _reference_open(scene: Scene, points: np.ndarray, rays: int) -> np.ndarray:
    """Open fraction straight from Embree: independent cosine-distributed
    rays (plain random, Malley's method) about +Y from each floor point."""
    from embreex import rtcore_scene
    from embreex.mesh_construction import TriangleMesh

    es = rtcore_scene.EmbreeScene()
    for node, world in scene.walk():
        for prim in node.mesh.primitives if node.mesh else ():
            p = prim.positions.astype(np.float64) @ world[:3, :3].T + world[:3, 3]
            TriangleMesh(es, p.astype(np.float32), prim.indices.reshape(-1, 3))
    rng = np.random.default_rng(1234)
    out = []
    for pt in points:
        u, v = rng.random(rays), rng.random(rays)
        r, phi = np.sqrt(u), 2 * math.pi * v
        d = np.stack([r * np.cos(phi), np.sqrt(1 - u), r * np.sin(phi)], axis=1)
        o = np.broadcast_to(pt + np.array([0.0, 1e-4, 0.0]), d.shape)
        res = es.run(
            o.astype(np.float32),
            d.astype(np.float32),
            dists=np.full(rays, RADIUS, np.float32),
            output=1,
        )
        out.append(float((res["geomID"] < 0).mean()))
    return np.array(out)


def test_open_plane_bakes_open():
    s = Scene()
    s.add(Node(mesh=Mesh([shapes.plane((1.0, 1.0))], "floor")))
    res = bake_ao(s, radius=RADIUS, rays=16, size=16, progress=False)
    assert (res.primitives, res.texels, res.rays) == (1, 256, 256 * 16)
    # Nothing but the plane itself: every ray is open, exactly.
    assert (_floor_ao(s) == 1.0).all()


def test_texels_outside_the_uvs_are_filled():
    # UVs over the middle half of the texture only; the plane is open.
    p = shapes.plane((1.0, 1.0))
    half = Primitive(positions=p.positions, indices=p.indices, uvs=0.25 + 0.5 * p.uvs)
    s = Scene()
    s.add(Node(mesh=Mesh([half], "floor")))
    res = bake_ao(s, radius=RADIUS, rays=4, size=16, progress=False)
    assert res.texels == 64
    # The ring next to the island takes its value, the rest the mean: no
    # texel is left at 0 for filtering to pull in.
    assert (_floor_ao(s) == 1.0).all()


def test_convex_ball_bakes_open():
    # Smooth normals tilt away from each facet: rays below the facet would
    # meet the ball's inside. Mirrored above it, a convex shape is open.
    s = Scene()
    s.add(Node(mesh=Mesh([shapes.uv_sphere(0.5, 8, 4)], "ball")))
    bake_ao(s, radius=RADIUS, rays=16, size=32, progress=False)
    assert (_floor_ao(s) == 1.0).all()


def test_corner_darkens_and_matches_embree():
    s = _corner()
    size, rays = 16, 256
    bake_ao(s, radius=RADIUS, rays=rays, size=size, progress=False)
    ao = _floor_ao(s)
    # Rows run along +Z (v), columns along +X (u); the walls are at row 0
    # and column 0.
    corner, edge, open_ = ao[0, 0], ao[0, size - 1], ao[size - 1, size - 1]
    assert corner < edge < open_
    assert open_ == 1.0  # farther than the radius from both walls
    # Next to one tall wall half the cosine-weighted hemisphere is cut off,
    # less what the half texel between the texel centre and the wall lets by.
    assert 0.5 < edge < 0.65, edge
    texels = [(0, 0), (0, 8), (2, 2), (4, 10), (8, 1), (6, 6)]
    pts = np.array(
        [[-0.5 + (j + 0.5) / size, 0.0, -0.5 + (i + 0.5) / size] for i, j in texels]
    )
    want = _reference_open(s, pts, 8192)
    got = np.array([ao[i, j] for i, j in texels])
    # One binomial standard deviation of a 256-ray estimate plus the
    # reference's, and half an 8-bit step: the stratified rays measured at
    # most 0.3 of it at these texels; the rest is room for other seeds.
    sigma = np.sqrt(want * (1 - want) / rays) + np.sqrt(want * (1 - want) / 8192)
    assert (np.abs(got - want) <= sigma + 0.5 / 255).all(), (got, want)


@pytest.mark.parametrize("mode", ["MASK", "BLEND"])
def test_cut_out_and_blended_walls_let_light_by(mode):
    s = _corner()
    clear = Material(name="clear", base_color_factor=(1, 1, 1, 0.0), alpha_mode=mode)
    for node in s.nodes[1:]:
        node.mesh.primitives[0].material = clear
    res = bake_ao(s, radius=RADIUS, rays=16, size=16, progress=False)
    # Alpha 0 is below the cutoff; blended surfaces occlude nothing.
    assert (_floor_ao(s) == 1.0).all()
    # Cut-out walls are baked, blended ones not.
    assert res.primitives == (3 if mode == "MASK" else 1)


def test_same_seed_same_bytes():
    def bake(seed):
        s = _corner()
        bake_ao(s, radius=RADIUS, rays=8, size=16, seed=seed, progress=False)
        return [
            p.material.occlusion_texture.texture.image.tobytes()
            for n, _ in s.walk()
            for p in n.mesh.primitives
        ]

    a = bake(3)
    assert a == bake(3)
    # With few rays the seed shows in the partly occluded texels.
    assert a != bake(4)


def test_mesh_without_uvs_gets_a_generated_set(tmp_path):
    p = shapes.box((1.0, 1.0, 1.0))
    ground = shapes.plane((4.0, 4.0))
    shared = Material(name="shared")
    s = Scene()
    bare = Primitive(positions=p.positions, indices=p.indices, material=shared)
    s.add(
        Node(name="box", mesh=Mesh([bare], "box"), translation=(0.0, 0.5, 0.0)),
        Node(name="ground", mesh=Mesh([shapes.with_material(ground, shared)], "g")),
    )
    res = bake_ao(s, radius=RADIUS, rays=16, size=64, progress=False)
    assert res.primitives == 2 and res.generated_uvs == 1
    box = s.nodes[0].mesh.primitives[0]
    floor = s.nodes[1].mesh.primitives[0]
    assert box.uvs1 is not None and box.uvs1.min() >= 0 and box.uvs1.max() <= 1
    assert box.material.occlusion_texture.texcoord == 1
    assert floor.material.occlusion_texture.texcoord == 0
    # Each primitive has its own bake, so its own material.
    assert box.material is not floor.material
    assert box.material.occlusion_texture is not floor.material.occlusion_texture
    # The box's bottom face lies on the ground: some of its texels are shut.
    assert box.material.occlusion_texture.texture.image[..., 0].min() < 30

    out = tmp_path / "baked.glb"
    write_glb(s, out)
    back = load_gltf(out)
    got = next(n for n, _ in back.walk() if n.name == "box").mesh.primitives[0]
    assert got.uvs1 is not None
    np.testing.assert_allclose(got.uvs1, box.uvs1, atol=1e-6)
    ref = got.material.occlusion_texture
    assert ref.texcoord == 1 and ref.scale == 1.0
    np.testing.assert_array_equal(
        ref.texture.image, box.material.occlusion_texture.texture.image
    )


def test_instanced_mesh_is_baked_per_node():
    s = _corner()
    floor = s.nodes[0].mesh
    # The same floor again, far from the walls: open everywhere.
    s.add(Node(name="far", mesh=floor, translation=(10.0, 0.0, 0.0)))
    bake_ao(s, radius=RADIUS, rays=16, size=16, progress=False)
    far = s.nodes[-1].mesh
    assert far is not s.nodes[0].mesh
    assert (far.primitives[0].material.occlusion_texture.texture.image == 255).all()
    assert _floor_ao(s)[0, 0] < 0.5


def test_node_scaled_to_nothing_is_left_with_a_warning(caplog):
    s = _corner()
    s.add(Node(name="flat", mesh=Mesh([shapes.plane()], "f"), scale=(0.0, 1.0, 1.0)))
    with caplog.at_level("WARNING", logger="ember"):
        res = bake_ao(s, radius=RADIUS, rays=4, size=16, progress=False)
    assert res.primitives == 3
    assert "node 'flat' is scaled to nothing" in caplog.text


def test_existing_occlusion_is_replaced_with_a_warning(caplog):
    s = _corner()
    prim = s.nodes[0].mesh.primitives[0]
    bake_ao(s, radius=RADIUS, rays=4, size=16, progress=False)
    old = prim.material.occlusion_texture
    with caplog.at_level("WARNING", logger="ember"):
        bake_ao(s, radius=RADIUS, rays=4, size=16, progress=False)
    assert "is replaced by the bake" in caplog.text
    assert s.nodes[0].mesh.primitives[0].material.occlusion_texture is not old


def test_baked_ao_output_shows_the_bake(gpu):
    from ember.renderer import Renderer
    from ember.view import View

    s = _corner(2.0)
    bake_ao(s, radius=RADIUS, rays=32, size=32, progress=False)
    eye = (0.0, 2.5, 2.5)
    s.add(
        Node(
            camera=Camera(),
            translation=eye,
            rotation=look_at_rotation(eye, (0.0, 0.0, -0.3)),
        )
    )
    f = Renderer(160, 90, View(ao=Baked(), aovs=("ao", "depth"))).render(s)
    ao = f.ao
    assert ao.shape == (90, 160)
    # The open floor in the front (bottom rows) is 1, the floor along the far
    # wall and in the corner is darker (its texels read below 0.65 in the bake).
    front = ao[80:, 60:100]
    assert np.abs(front - 1.0).max() < 2e-3  # r16float's step at 1
    assert ao.min() < 0.65
    dark = np.argwhere(ao < 0.8)
    assert dark[:, 0].mean() < 45  # in the far half of the picture
    # Without a view AO method the output is the neutral 1.
    plain = Renderer(160, 90, View(aovs=("ao",))).render(s)
    assert (plain.ao == 1.0).all()


def test_no_occlusion_texture_shows_open(gpu):
    from ember.renderer import Renderer
    from ember.view import View

    s = _corner(2.0)
    eye = (0.0, 2.5, 2.5)
    s.add(
        Node(
            camera=Camera(), translation=eye, rotation=look_at_rotation(eye, (0, 0, 0))
        )
    )
    f = Renderer(64, 36, View(ao=Baked(), aovs=("ao",))).render(s)
    assert np.abs(f.ao - 1.0).max() < 2e-3


# --------------------------------------------------------------------------- #
# The command


def run(capsys, *argv):
    from ember.cli.main import main

    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture
def corner_glb(tmp_path):
    p = tmp_path / "corner.glb"
    write_glb(_corner(), p)
    return p


def test_cli_bakes(capsys, corner_glb, tmp_path):
    out = tmp_path / "baked.glb"
    args = ("bake-ao", corner_glb, "-o", out, "--rays", "4", "--size", "16")
    code, stdout, err = run(capsys, *args)
    assert code == 0, err
    assert stdout.startswith(f"{out}: 3 primitives baked (2 with generated UVs), ")
    assert " rays, " in stdout
    back = load_gltf(out)
    for node, _ in back.walk():
        assert node.mesh.primitives[0].material.occlusion_texture is not None
    # An existing output needs --force.
    code, _, err = run(capsys, *args)
    one_error(code, err, str(out), "--force")
    code, _, err = run(capsys, *args, "--force")
    assert code == 0, err


def test_cli_same_seed_same_file(capsys, corner_glb, tmp_path):
    # Generated UV sets (the walls') included.
    outs = [tmp_path / "a.glb", tmp_path / "b.glb"]
    for out in outs:
        code, _, err = run(
            capsys, "bake-ao", corner_glb, "-o", out, "--rays", "8", "--size", "16"
        )
        assert code == 0, err
    assert outs[0].read_bytes() == outs[1].read_bytes()


@pytest.mark.parametrize(
    "flags, needle",
    [
        (("--radius", "0"), "--radius"),
        (("--radius", "-1"), "--radius"),
        (("--radius", "nan"), "--radius"),
        (("--rays", "0"), "--rays"),
        (("--size", "4"), "--size"),
        (("--seed", "-1"), "--seed"),
    ],
)
def test_cli_bad_settings(capsys, corner_glb, tmp_path, flags, needle):
    code, _, err = run(capsys, "bake-ao", corner_glb, "-o", tmp_path / "o.glb", *flags)
    one_error(code, err, needle)
    assert not (tmp_path / "o.glb").exists()


def test_cli_bad_outputs(capsys, corner_glb, tmp_path):
    code, _, err = run(capsys, "bake-ao", corner_glb, "-o", tmp_path / "o.gltf")
    one_error(code, err, "o.gltf", ".glb")
    missing = tmp_path / "no" / "o.glb"
    code, _, err = run(capsys, "bake-ao", corner_glb, "-o", missing)
    one_error(code, err, str(missing))
    code, _, err = run(
        capsys, "bake-ao", tmp_path / "none.glb", "-o", tmp_path / "a.glb"
    )
    one_error(code, err, "none.glb")


def _rewrite_glb(src, dst, edit):
    data = src.read_bytes()
    (jlen,) = struct.unpack_from("<I", data, 12)
    doc = json.loads(data[20 : 20 + jlen])
    edit(doc)
    j = json.dumps(doc).encode()
    j += b" " * (-len(j) % 4)
    rest = data[20 + jlen :]
    body = struct.pack("<II", len(j), 0x4E4F534A) + j + rest
    dst.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)


def test_cli_primitive_without_positions(capsys, corner_glb, tmp_path):
    bad = tmp_path / "bad.glb"

    def drop(doc):
        doc["meshes"][1]["primitives"][0]["attributes"].pop("POSITION")

    _rewrite_glb(corner_glb, bad, drop)
    code, _, err = run(capsys, "bake-ao", bad, "-o", tmp_path / "o.glb")
    one_error(code, err, "wall_z", "POSITION")
    assert not (tmp_path / "o.glb").exists()


def test_missing_ray_caster_names_the_extra(monkeypatch):
    import ember.reference.shadows as sh

    monkeypatch.setattr(sh, "have_ray_caster", lambda: False)
    monkeypatch.setitem(sys.modules, "embreex", None)
    with pytest.raises(InputError, match=r"embreex.*ember\[reference\]"):
        bake_ao(_corner(), radius=RADIUS, rays=4, size=16, progress=False)


def test_missing_xatlas_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "xatlas", None)
    with pytest.raises(InputError, match=r"xatlas.*ember\[reference\]"):
        bake_ao(_corner(), radius=RADIUS, rays=4, size=16, progress=False)


def test_bakes_a_real_asset(capsys, tmp_path):
    src = asset("BoxTextured/glTF-Binary/BoxTextured.glb")
    out = tmp_path / "box.glb"
    code, stdout, err = run(
        capsys, "bake-ao", src, "-o", out, "--rays", "4", "--size", "16"
    )
    assert code == 0, err
    assert stdout.startswith(f"{out}: 1 primitives baked")
    prim = next(n for n, _ in load_gltf(out).walk() if n.mesh).mesh.primitives[0]
    # BoxTextured's faces share one UV square: the bake gets a set of its own.
    assert prim.material.occlusion_texture.texcoord == 1
    assert prim.material.base_color_texture is not None
