"""Struct layouts declared once in Python: WGSL's alignment rules, packing by
member name, and every declaration checked against the WGSL file that spells
the same struct (names, types, offsets, size); the frame uniforms also make a
round trip through a shader."""

from __future__ import annotations

import importlib
import pkgutil

import numpy as np
import pytest
import wgpu

import ember
from ember.gpu.layout import DECLARED, LayoutError, Struct, wgsl_structs
from ember.gpu.shaders import _read, compose


def _import_everything():
    # Declarations register themselves when their module is imported.
    for m in pkgutil.walk_packages(ember.__path__, "ember."):
        if ".test_" in m.name or m.name.startswith("ember.cli"):
            continue
        importlib.import_module(m.name)


def test_offsets_follow_wgsl_alignment():
    s = Struct(
        "S",
        [
            ("a", "f32"),
            ("b", "vec3f"),  # vec3 aligns to 16
            ("c", "f32"),  # fits in b's tail
            ("d", "vec2f"),  # aligns to 8
            ("m", "mat3x3f"),  # columns padded to 16
            ("e", "array<vec4f, 3>"),
            ("u", "vec4<u32>"),
        ],
    )
    assert [m.offset for m in s.members] == [0, 16, 28, 32, 48, 96, 144]
    assert s.size == 160 and s.align == 16
    assert s["u"].type == "vec4u"


def test_pack_by_name_and_matrices_are_column_major():
    s = Struct("S", [("m", "mat4x4f"), ("v", "vec3f"), ("k", "u32")])
    m = np.arange(16.0).reshape(4, 4)
    rec = s.pack(m=m, v=(1, 2, 3), k=7)
    raw = Struct.as_bytes(rec)
    assert raw.nbytes == s.size == 80
    floats = raw.view(np.float32)
    np.testing.assert_array_equal(floats[:16], m.T.ravel())  # columns of m
    np.testing.assert_array_equal(floats[16:19], (1, 2, 3))
    assert raw[76:80].view(np.uint32)[0] == 7


def test_mat3_columns_are_padded_and_writer_reuses_one_record():
    s = Struct("S", [("m", "mat3x3f"), ("t", "vec4f")])
    w = s.writer()
    m = np.arange(9.0).reshape(3, 3)
    w.matrix("m", m)
    w["t"] = (9, 8, 7, 6)
    f = Struct.as_bytes(w.record).view(np.float32)
    np.testing.assert_array_equal(f[0:3], m[:, 0])
    np.testing.assert_array_equal(f[4:7], m[:, 1])
    assert f[3] == 0 and f[7] == 0
    assert w.record is w.record and tuple(f[12:16]) == (9, 8, 7, 6)
    w.clear()
    assert not Struct.as_bytes(w.record).any()


def test_uniform_arrays_need_a_16_byte_stride():
    with pytest.raises(LayoutError, match="16-byte"):
        Struct("S", [("w", "array<f32, 4>")])
    # Storage buffers allow it.
    assert Struct("S", [("w", "array<f32, 4>")], uniform=False).size == 16


def test_parse_and_check_catch_a_mismatch():
    src = """
    struct P {
        a: vec4f,   // comment
        b: vec4<u32>,
        @location(0) c: f32,
    };
    """
    assert wgsl_structs(src)["P"] == [("a", "vec4f"), ("b", "vec4u"), ("c", "f32")]
    Struct("P", [("a", "vec4f"), ("b", "vec4u"), ("c", "f32")]).check_wgsl(src)
    with pytest.raises(LayoutError, match=r"member 1.*b"):
        Struct("P", [("a", "vec4f"), ("b", "vec4f"), ("c", "f32")]).check_wgsl(src)
    with pytest.raises(LayoutError, match="no struct Q"):
        Struct("Q", [("a", "f32")]).check_wgsl(src)
    with pytest.raises(LayoutError, match="@align"):
        wgsl_structs("struct R { @align(16) a: f32, };")


def test_every_declared_struct_matches_its_wgsl_file():
    _import_everything()
    names = {s.name for s in DECLARED}
    # The blocks of the frame, the meshes and the effects are all declared.
    for must in (
        "FrameUniforms",
        "Light",
        "Instance",
        "MaterialUniforms",
        "TonemapUniforms",
        "BloomParams",
        "GradingUniforms",
        "ExposureParams",
        "LightGridParams",
        "CullParams",
        "ClusterCullParams",
        "VisParams",
        "PassInfo",
        "LocalShadow",
    ):
        assert must in names, f"{must} has no Python declaration"
    for s in DECLARED:
        package, name = s.declared_in
        s.check_wgsl(_read(package, name), origin=f"{package}:{name}")


def test_frame_uniforms_round_trip_through_a_shader(gpu):
    from ember.frame.uniforms import FRAME_UNIFORMS

    # Every member gets distinct values; a compute shader copies the block out
    # member by member through the WGSL struct. A member at the wrong offset
    # or of the wrong type comes back different.
    rng = np.random.default_rng(3)
    rec = FRAME_UNIFORMS.array(1)
    for m in FRAME_UNIFORMS.members:
        if m.type == "vec4u":
            rec[m.name] = rng.integers(0, 1 << 20, rec[m.name].shape)
        else:
            rec[m.name] = rng.uniform(-10, 10, rec[m.name].shape)
    copies = []
    for m in FRAME_UNIFORMS.members:
        if m.type == "mat4x4f":
            copies += [
                f"out[o + {k}u] = frame.{m.name}[{k // 4}][{k % 4}];" for k in range(16)
            ]
            n = 16
        elif m.type.startswith("array<mat4x4f"):
            count = rec[m.name].shape[1]  # records, elements, columns, rows
            copies += [
                f"out[o + {16 * i + k}u] = frame.{m.name}[{i}][{k // 4}][{k % 4}];"
                for i in range(count)
                for k in range(16)
            ]
            n = 16 * count
        elif m.type == "vec4u":
            copies += [
                f"out[o + {k}u] = bitcast<f32>(frame.{m.name}[{k}]);" for k in range(4)
            ]
            n = 4
        else:
            copies += [f"out[o + {k}u] = frame.{m.name}[{k}];" for k in range(4)]
            n = 4
        copies.append(f"o += {n}u;")
    code = compose(
        "#include <common/frame_types.wgsl>\n"
        "@group(0) @binding(0) var<uniform> frame: FrameUniforms;\n"
        "@group(0) @binding(1) var<storage, read_write> out: array<f32>;\n"
        "@compute @workgroup_size(1) fn main() {\n var o = 0u;\n"
        + "\n".join(copies)
        + "\n}\n"
    )
    dev = gpu.device
    ubo = dev.create_buffer_with_data(data=rec, usage=wgpu.BufferUsage.UNIFORM)
    out = dev.create_buffer(
        size=FRAME_UNIFORMS.size,
        usage=wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC,
    )
    pipe = dev.create_compute_pipeline(
        layout="auto",
        compute={"module": dev.create_shader_module(code=code), "entry_point": "main"},
    )
    bg = dev.create_bind_group(
        layout=pipe.get_bind_group_layout(0),
        entries=[
            {"binding": 0, "resource": {"buffer": ubo}},
            {"binding": 1, "resource": {"buffer": out}},
        ],
    )
    enc = dev.create_command_encoder()
    cp = enc.begin_compute_pass()
    cp.set_pipeline(pipe)
    cp.set_bind_group(0, bg)
    cp.dispatch_workgroups(1)
    cp.end()
    dev.queue.submit([enc.finish()])
    from ember.gpu.resources import read_buffer

    got = np.frombuffer(read_buffer(gpu, out, FRAME_UNIFORMS.size), np.uint8)
    np.testing.assert_array_equal(got, Struct.as_bytes(rec))
