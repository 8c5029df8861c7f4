"""3D LUTs: the model, file formats, CPU and GPU application against colour-science."""

from __future__ import annotations

import re

import colour
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from ember.effects.grading import (
    UNMARKED_SPACE,
    Grading,
    Lut3D,
    add_grading,
    format_cube,
    identity_table,
    lut_from_strip,
    parse_3dl,
    parse_cube,
    read_3dl,
    read_cube,
    read_lut,
    strip_image,
    write_3dl,
    write_neutral_strip,
    write_strip,
)
from ember.effects.grading.ops import AP1_TO_REC709, REC709_TO_AP1
from ember.effects.grading.ops import acescct_decode, acescct_encode
from ember.effects.image import run_on_image
from ember.errors import InputError

W = H = 24
INTERPOLATORS = {
    "trilinear": colour.algebra.table_interpolation_trilinear,
    "tetrahedral": colour.algebra.table_interpolation_tetrahedral,
}


@pytest.fixture(scope="module")
def rc(gpu):
    from ember.renderer import Renderer

    return Renderer(W, H)


def random_lut(size: int, seed: int = 0, **kw) -> Lut3D:
    rng = np.random.default_rng(seed)
    table = identity_table(size) ** 0.8 + 0.08 * rng.standard_normal(
        (size, size, size, 3)
    )
    return Lut3D(table, **kw)


def random_rgb(seed: int = 1, lo: float = 0.0, hi: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return lo + (hi - lo) * rng.random((H, W, 3))


def gpu_apply(rc, lut, rgb, **kw):
    settings = Grading(**{"space": "display", **kw})
    out = run_on_image(
        rgb.astype(np.float32),
        lambda f, h: add_grading(f, h, lut, settings, output_format="rgba32float"),
        rc=rc,
    )
    return out[..., :3].astype(np.float64)


def colour_apply(lut: Lut3D, rgb: np.ndarray, interpolation: str) -> np.ndarray:
    ref = colour.LUT3D(
        lut.table.astype(np.float64), domain=np.stack([lut.domain_min, lut.domain_max])
    )
    return ref.apply(rgb, interpolator=INTERPOLATORS[interpolation])


# -- model ----------------------------------------------------------------------


@pytest.mark.parametrize("size", [16, 17, 33, 65])
@pytest.mark.parametrize("interpolation", ["trilinear", "tetrahedral"])
def test_identity_is_exact_on_cpu(size, interpolation):
    rgb = random_rgb(size)
    out = Lut3D.identity(size).apply_cpu(rgb, interpolation)
    assert np.abs(out - rgb).max() < 1e-6


@pytest.mark.parametrize("size", [15, 66, 2])
def test_size_outside_16_65_is_refused(size):
    with pytest.raises(InputError, match="size"):
        Lut3D(identity_table(size))


def test_table_is_read_only_and_domain_validated():
    lut = Lut3D.identity(17)
    with pytest.raises(ValueError):
        lut.table[0, 0, 0, 0] = 1.0
    with pytest.raises(InputError, match="domain_max"):
        Lut3D(identity_table(17), domain_min=1.0, domain_max=0.5)
    with pytest.raises(InputError, match="NaN"):
        Lut3D(np.full((16, 16, 16, 3), np.nan))


@pytest.mark.parametrize("interpolation", ["trilinear", "tetrahedral"])
def test_cpu_matches_colour_science(interpolation):
    lut = random_lut(33, domain_min=(-0.1, 0.0, 0.05), domain_max=(1.2, 1.0, 1.5))
    rgb = random_rgb(2, -0.2, 1.6).reshape(-1, 3)
    err = np.abs(
        lut.apply_cpu(rgb, interpolation) - colour_apply(lut, rgb, interpolation)
    )
    assert err.max() < 1e-9


def test_tetrahedral_differs_from_trilinear():
    # The two schemes agree on lattice points but not inside cells of a
    # non-linear table: a check that each really is what it says.
    lut = random_lut(17)
    rgb = random_rgb(3).reshape(-1, 3)
    d = np.abs(lut.apply_cpu(rgb, "trilinear") - lut.apply_cpu(rgb, "tetrahedral"))
    assert d.max() > 1e-3
    grid = identity_table(17)[::4, ::4, ::4].reshape(-1, 3)
    same = np.abs(lut.apply_cpu(grid, "trilinear") - lut.apply_cpu(grid, "tetrahedral"))
    assert same.max() < 1e-6


# -- GPU ------------------------------------------------------------------------


@pytest.mark.parametrize("size", [17, 33, 65])
@pytest.mark.parametrize(
    "kw",
    [
        {"interpolation": "trilinear"},
        {"interpolation": "tetrahedral"},
        {"interpolation": "trilinear", "hardware_filtering": True},
    ],
)
def test_identity_is_exact_on_gpu(rc, size, kw):
    rgb = random_rgb(size)
    out = gpu_apply(rc, Lut3D.identity(size), rgb, **kw)
    tol = 1e-3 if kw.get("hardware_filtering") else 1e-6
    assert np.abs(out - rgb).max() < tol


@pytest.mark.parametrize(
    "kw",
    [
        {"interpolation": "trilinear"},
        {"interpolation": "tetrahedral"},
        {"interpolation": "trilinear", "hardware_filtering": True},
    ],
)
def test_gpu_matches_colour_science(rc, kw):
    lut = random_lut(33, seed=4, domain_min=-0.1, domain_max=1.3)
    rgb = random_rgb(5, -0.2, 1.5)
    rgb[0, :, 1] = rgb[0, :, 0]  # ties between fractions pick tetrahedra edges
    rgb[1] = rgb[1, :, :1]  # greys: the black-white diagonal
    rgb[2, :, 2] = rgb[2, :, 1]
    ref = colour_apply(lut, rgb, kw["interpolation"])
    err = np.abs(gpu_apply(rc, lut, rgb, **kw) - ref)
    assert err.max() < 1e-3
    if not kw.get("hardware_filtering"):
        assert err.max() < 1e-5


def test_gpu_acescct_space_matches_cpu_chain(rc):
    lut = random_lut(33, seed=6)
    rng = np.random.default_rng(7)
    hdr = 2.0 ** rng.uniform(-8, 6, (H, W, 3)) * rng.uniform(0.5, 1, (H, W, 1))
    cct = acescct_encode(hdr @ REC709_TO_AP1.T)
    want = acescct_decode(lut.apply_cpu(cct, "tetrahedral")) @ AP1_TO_REC709.T
    got = gpu_apply(rc, lut, hdr, space="acescct")
    # Relative to the pixel's largest channel: AP1 -> Rec.709 may cancel a channel.
    rel = np.abs(got - want) / np.abs(want).max(axis=-1, keepdims=True)
    assert rel.max() < 1e-4


def test_gpu_identity_in_acescct_keeps_hdr_values(rc):
    rng = np.random.default_rng(8)
    # ACEScct 1.0 is linear 222.86: the [0, 1] lattice covers 2^-10 .. 2^7.
    hdr = 2.0 ** rng.uniform(-10, 7, (H, W, 3))
    got = gpu_apply(rc, Lut3D.identity(65), hdr, space="acescct")
    assert (np.abs(got - hdr) / hdr.max(axis=-1, keepdims=True)).max() < 1e-5


def test_gpu_strength_blends_and_alpha_and_nan(rc):
    lut = Lut3D(1.0 - identity_table(17))  # invert
    rgb = random_rgb(9)
    half = gpu_apply(rc, lut, rgb, strength=0.5)
    assert np.abs(half - 0.5).max() < 1e-5
    rgba = np.concatenate([rgb, np.full((H, W, 1), 0.25)], axis=2).astype(np.float32)
    rgba[0, 0, 0] = np.nan
    rgba[0, 1, 1] = np.inf
    out = run_on_image(
        rgba,
        lambda f, h: add_grading(
            f, h, lut, Grading(space="display"), output_format="rgba32float"
        ),
        rc=rc,
    )
    assert np.all(np.isfinite(out))
    assert np.allclose(out[..., 3], 0.25)
    assert out[0, 0, 0] == pytest.approx(1.0)  # NaN -> 0 -> inverted to 1


def test_gpu_shaper_matches_cpu(rc):
    text = _cube_with_shaper()
    lut = parse_cube(text)
    rgb = random_rgb(10, -0.1, 2.2)
    want = lut.apply_cpu(rgb, "trilinear")
    assert (
        np.abs(gpu_apply(rc, lut, rgb, interpolation="trilinear") - want).max() < 1e-5
    )


def test_grading_settings_are_validated():
    with pytest.raises(InputError, match="space"):
        Grading(space="log")
    with pytest.raises(InputError, match="interpolation"):
        Grading(interpolation="cubic")
    with pytest.raises(InputError, match="hardware_filtering"):
        Grading(interpolation="tetrahedral", hardware_filtering=True)
    with pytest.raises(InputError, match="strength"):
        Grading(strength=1.5)


# -- .cube ----------------------------------------------------------------------


def _cube_with_shaper() -> str:
    x = np.linspace(0, 1, 64)
    shaper = np.stack([x**0.5, x**0.6, x**0.4], axis=1)
    lines = ["# a shaper + 3D file", "LUT_1D_SIZE 64", "LUT_1D_INPUT_RANGE 0 2"]
    lines += ["LUT_3D_SIZE 17", "LUT_3D_INPUT_RANGE 0 1"]
    lines += [" ".join(repr(v) for v in row) for row in shaper]
    t = random_lut(17, seed=11).table.transpose(2, 1, 0, 3).reshape(-1, 3)
    lines += [" ".join(repr(float(v)) for v in row) for row in t]
    return "\n".join(lines) + "\n"


def test_cube_round_trip_is_exact(tmp_path):
    lut = random_lut(33, seed=12, domain_min=(-0.5, 0, 0.1), domain_max=(2, 1, 1.5))
    lut = Lut3D(
        lut.table,
        domain_min=lut.domain_min,
        domain_max=lut.domain_max,
        title="round trip",
    )
    p = lut.save_cube(tmp_path / "look.cube")
    back = read_cube(p)
    assert np.array_equal(back.table, lut.table)
    assert np.array_equal(back.domain_min, lut.domain_min)
    assert np.array_equal(back.domain_max, lut.domain_max)
    assert back.title == "round trip"
    text = p.read_text()
    assert 'TITLE "round trip"' in text and "DOMAIN_MIN" in text


def test_cube_shaper_round_trip(tmp_path):
    lut = parse_cube(_cube_with_shaper())
    back = parse_cube(format_cube(lut))
    assert np.array_equal(back.table, lut.table)
    assert np.array_equal(back.shaper, lut.shaper)
    assert np.array_equal(back.shaper_max, lut.shaper_max)


def test_save_cube_refuses_to_overwrite(tmp_path):
    p = tmp_path / "x.cube"
    p.write_text("keep")
    with pytest.raises(InputError, match="exists"):
        Lut3D.identity(17).save_cube(p)
    assert p.read_text() == "keep"
    Lut3D.identity(17).save_cube(p, overwrite=True)
    assert read_cube(p).size == 17


def test_cube_matches_colour_science_reader_and_writer(tmp_path):
    lut = random_lut(17, seed=13)
    ours = lut.save_cube(tmp_path / "ours.cube")
    theirs = colour.read_LUT(str(ours))
    assert np.abs(theirs.table - lut.table).max() < 1e-7
    p = tmp_path / "theirs.cube"
    colour.write_LUT(colour.LUT3D(lut.table.astype(np.float64), name="cs"), str(p))
    assert np.abs(read_cube(p).table - lut.table).max() < 1e-6
    rgb = random_rgb(14).reshape(-1, 3)
    for interp in INTERPOLATORS:
        err = read_cube(p).apply_cpu(rgb, interp) - colour_apply(lut, rgb, interp)
        assert np.abs(err).max() < 1e-3


def test_cube_keywords_in_any_order_with_comments():
    n = 16
    t = identity_table(n).transpose(2, 1, 0, 3).reshape(-1, 3)
    body = "\n".join(f"{r} {g} {b}" for r, g, b in t)
    text = (
        "# comment\n\nDOMAIN_MAX 2 2 2\n  # indented comment\nLUT_3D_SIZE 16\n"
        'TITLE "order"\nDOMAIN_MIN 0 0 0\n\n' + body + "\n\n# trailing\n"
    )
    lut = parse_cube(text)
    assert lut.title == "order" and lut.size == 16
    assert np.allclose(lut.apply_cpu(np.array([1.0, 0.5, 2.0])), [0.5, 0.25, 1.0])


def test_cube_1d_only_lut():
    x = np.linspace(0, 1, 11)
    rows = "\n".join(f"{a} {a * a} {1 - a}" for a in x)
    lut = parse_cube("LUT_1D_SIZE 11\n" + rows)
    v = np.array([[0.35, 0.35, 0.35], [0.9, 0.1, 0.0]])
    for interp in INTERPOLATORS:
        out = lut.apply_cpu(v, interp)
        want = np.stack(
            [np.interp(v[:, c], x, [x, x * x, 1 - x][c]) for c in range(3)], axis=1
        )
        assert np.abs(out - want).max() < 1e-6
    back = parse_cube(format_cube(lut))
    assert np.abs(back.apply_cpu(v) - lut.apply_cpu(v)).max() < 1e-7


@pytest.mark.parametrize(
    ("text", "line", "reason"),
    [
        ("LUT_3D_SIZE 16\n0 0 0\n", 2, "expected 4096 table rows"),
        ("LUT_3D_SIZE 16\n0 0\n", 2, "expected 3 numbers"),
        ("LUT_3D_SIZE 16\n0 x 0\n", 2, "not a number"),
        ("LUT_3D_SIZE sixteen\n", 1, "LUT_3D_SIZE needs one integer"),
        ("LUT_3D_SIZE 2\n" + "0 0 0\n" * 8, 9, "outside the supported"),
        ("# only\n\n", 1, "no LUT_3D_SIZE"),
        ("TITLE unquoted\nLUT_3D_SIZE 16\n", 1, "quoted"),
        ("LUT_3D_SIZE 16\nDOMAIN_MIN 1 1 1\n" + "0 0 0\n" * 4096, 2 + 4096, "domain"),
        ("LUT_3D_SIZE 16\n1e999 0 0\n", 2, "finite"),
        ("LUT_3D_SIZE 16\nLUT_3D_SIZE 17\n", 2, "twice"),
        ("LUT_3D_SIZE 16\nFOO 1\n", 2, "unknown keyword"),
        ("LUT_3D_SIZE 16\n0 0 0\nDOMAIN_MIN 0 0 0\n", 3, "after the table"),
    ],
)
def test_cube_errors_name_file_line_and_reason(text, line, reason):
    with pytest.raises(InputError) as info:
        parse_cube(text, "bad.cube")
    msg = str(info.value)
    assert msg.startswith(f"bad.cube:{line}:"), msg
    assert reason in msg


def test_read_errors_for_missing_and_binary_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_cube(tmp_path / "missing.cube")
    p = tmp_path / "bin.cube"
    p.write_bytes(b"\xff\xfe\x00\x81" * 10)
    with pytest.raises(InputError, match=r"bin\.cube"):
        read_cube(p)
    with pytest.raises(InputError, match="unknown LUT format"):
        read_lut(tmp_path / "x.csp")


_VALID = format_cube(random_lut(16, seed=15, domain_min=-0.1, domain_max=1.1))
_VALID_LINES = _VALID.splitlines()
_JUNK = st.sampled_from(
    [
        "",
        "0 0",
        "0 0 0 0",
        "nan 0 0",
        "1e400 0 0",
        "x y z",
        "LUT_3D_SIZE 17",
        "LUT_3D_SIZE -3",
        "LUT_3D_SIZE 99999999999999999999",
        "LUT_1D_SIZE 2",
        "DOMAIN_MIN 1 1 1",
        "DOMAIN_MAX 0 0",
        'TITLE "x',
        "LUT_3D_INPUT_RANGE 1 0",
        "# c",
        "\x00\x01",
        "-",
        "0.5.5 0 0",
        "LUT_3D_SIZE \u00b2",
        "\u0661 0 0",
    ]
)


@st.composite
def mutated_cube(draw):
    lines = list(_VALID_LINES)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["delete", "insert", "replace", "truncate", "edit"]))
        i = draw(st.integers(0, len(lines) - 1)) if lines else 0
        if op == "delete" and lines:
            del lines[i]
        elif op == "insert":
            lines.insert(i, draw(_JUNK | st.text(max_size=20)))
        elif op == "replace" and lines:
            lines[i] = draw(_JUNK)
        elif op == "truncate":
            cut = draw(st.integers(0, len(_VALID)))
            lines = "\n".join(lines)[:cut].splitlines()
        elif lines:
            s = lines[i]
            j = draw(st.integers(0, len(s)))
            lines[i] = s[:j] + draw(st.text(max_size=4)) + s[j:]
    return "\n".join(lines)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_cube())
def test_fuzz_malformed_cube_only_raises_input_error_with_line(text):
    try:
        lut = parse_cube(text, "fuzz.cube")
    except InputError as exc:
        assert re.match(r"^fuzz\.cube:\d+: \S", str(exc)), str(exc)
    else:
        assert LUT_OK(lut)


def LUT_OK(lut: Lut3D) -> bool:  # noqa: N802
    return 16 <= lut.size <= 65 and np.all(np.isfinite(lut.table))


# -- .3dl -----------------------------------------------------------------------


@pytest.mark.parametrize("bits", [10, 12, 16])
def test_3dl_round_trip(tmp_path, bits):
    lut = Lut3D(np.clip(random_lut(17, seed=16).table, 0, 1))
    p = write_3dl(lut, tmp_path / f"look{bits}.3dl", bits=bits)
    back = read_3dl(p)
    assert back.size == 17
    assert np.abs(back.table - lut.table).max() <= 0.5 / (2**bits - 1) + 1e-7
    mesh = next(ln for ln in p.read_text().splitlines() if ln.startswith("0 "))
    assert mesh.split()[-1] == "1023"
    # A dark LUT: its largest output fits 10 bits; the Mesh header says 12.
    dark = Lut3D(lut.table * 0.2)
    q = write_3dl(dark, tmp_path / f"dark{bits}.3dl", bits=bits)
    assert np.abs(read_3dl(q).table - dark.table).max() <= 0.5 / (2**bits - 1) + 1e-7


def test_3dl_blue_varies_fastest():
    n = 16
    mesh = " ".join(str(round(i * 1023 / 15)) for i in range(n))
    rows = []
    for r in range(n):
        for g in range(n):
            for b in range(n):
                rows.append(f"{r * 273} {g * 273} {b * 273}")  # 12-bit: 15*273=4095
    lut = parse_3dl(mesh + "\n" + "\n".join(rows))
    assert np.abs(lut.table - identity_table(n)).max() < 1e-6


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("0 64 128\n", "outside 16..65"),
        (" ".join(str(i * 68) for i in range(16)) + "\n1 2\n", "expected 3 integers"),
        (" ".join(str(i * 68) for i in range(16)) + "\n1 2 x\n", "integers"),
        (" ".join(str(i * 68) for i in range(16)) + "\n1 2 3\n", "expected 4096"),
        ("", "no input mesh"),
    ],
)
def test_3dl_errors(text, reason):
    with pytest.raises(InputError, match=reason) as info:
        parse_3dl(text, "bad.3dl")
    assert re.match(r"^bad\.3dl:\d+: ", str(info.value))


# -- strips ---------------------------------------------------------------------


@pytest.mark.parametrize(("layout", "n"), [("unreal", 16), ("1024", 32)])
def test_neutral_strip_layout(tmp_path, layout, n):
    p = write_neutral_strip(tmp_path / "neutral.png", layout)
    img = np.asarray(Image.open(p))
    assert img.shape == (n, n * n, 3)
    assert tuple(img[0, 0]) == (0, 0, 0) and tuple(img[-1, -1]) == (255, 255, 255)
    # red across a slice, green down it, blue across slices
    assert tuple(img[0, n - 1]) == (255, 0, 0)
    assert tuple(img[n - 1, 0]) == (0, 255, 0)
    assert tuple(img[0, n * (n - 1)]) == (0, 0, 255)
    lut = lut_from_strip(p)
    assert lut.size == n
    assert np.abs(lut.table - identity_table(n)).max() <= 0.5 / 255 + 1e-7
    with pytest.raises(InputError, match="exists"):
        write_neutral_strip(p, layout)


@pytest.mark.parametrize("layout", ["unreal", "1024"])
def test_strip_round_trip_within_one_code(tmp_path, layout):
    lut = Lut3D(np.clip(random_lut(33, seed=17).table, 0, 1))
    p = write_strip(lut, tmp_path / "look.png", layout=layout)
    back = lut_from_strip(p)
    grid = identity_table(back.size).reshape(-1, 3)
    err = back.apply_cpu(grid) - lut.apply_cpu(grid)
    assert np.abs(err).max() <= 1 / 255
    assert np.array_equal(strip_image(back, layout), np.asarray(Image.open(p)))


def test_strip_errors(tmp_path):
    p = tmp_path / "wrong.png"
    Image.fromarray(np.zeros((16, 100, 3), np.uint8)).save(p)
    with pytest.raises(InputError, match="256x16 or 1024x32"):
        lut_from_strip(p)
    q = tmp_path / "text.png"
    q.write_text("not a png")
    with pytest.raises(InputError, match=r"text\.png"):
        lut_from_strip(q)
    with pytest.raises(InputError, match="layout"):
        write_neutral_strip(tmp_path / "n.png", "square")


# -- the space a LUT records ------------------------------------------------------


@pytest.mark.parametrize("space", ["acescct", "display", None])
def test_space_line_round_trips_in_cube_and_3dl(tmp_path, space):
    lut = Lut3D(np.clip(random_lut(17, seed=18).table, 0, 1), space=space)
    cube = lut.save_cube(tmp_path / "look.cube")
    dl = write_3dl(lut, tmp_path / "look.3dl")
    for p in (cube, dl):
        lines = p.read_text().splitlines()
        marked = [ln for ln in lines if ln.startswith("# ember: space")]
        assert marked == ([] if space is None else [f"# ember: space = {space}"])
        assert read_lut(p).space == space
    assert np.array_equal(read_cube(cube).table, lut.table)
    # Other readers take the line as a comment.
    assert np.abs(colour.read_LUT(str(cube)).table - lut.table).max() < 1e-7


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        ("# ember: space = log", "'log' is not one of acescct, display"),
        ("# ember: space =", "'' is not one of"),
    ],
)
def test_space_line_errors_name_file_and_line(line, reason):
    text = format_cube(Lut3D.identity(16)).replace(
        "LUT_3D_SIZE", line + "\nLUT_3D_SIZE"
    )
    with pytest.raises(InputError, match=reason) as info:
        parse_cube(text, "bad.cube")
    assert str(info.value).startswith("bad.cube:3: ")
    two = (
        format_cube(Lut3D.identity(16, space="display")) + "# ember: space = acescct\n"
    )
    with pytest.raises(InputError, match="second ember space line"):
        parse_cube(two, "two.cube")
    with pytest.raises(InputError, match="space 'linear'"):
        Lut3D.identity(16, space="linear")


def test_grading_auto_takes_the_lut_space_and_explicit_overrides(caplog):
    marked = Lut3D.identity(16, space="display")
    assert Grading().space == "auto"
    assert Grading().for_lut(marked).space == "display"
    assert Grading().for_lut(Lut3D.identity(16)).space == UNMARKED_SPACE == "acescct"
    with caplog.at_level("WARNING", logger="ember"):
        assert Grading(space="acescct").for_lut(marked).space == "acescct"
        assert Grading(space="acescct").for_lut(marked).space == "acescct"
    warnings = [r for r in caplog.records if "made for the display space" in r.message]
    assert len(warnings) == 1  # once per LUT and space, not every frame


def test_strips_are_display_looks(tmp_path):
    p = write_neutral_strip(tmp_path / "neutral.png")
    assert lut_from_strip(p).space == "display"
    with pytest.raises(InputError, match="ACEScct LUT cannot be a strip"):
        write_strip(Lut3D.identity(16, space="acescct"), tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


# -- the workflow as a user runs it: `ember post`, `ember lut match`, `ember post` --


def _scene_exr(path):
    """A small scene-linear image: gradients, saturated patches, highlights."""
    from ember.imageio import write_exr

    h, w = 36, 64
    y, x = np.mgrid[0:h, 0:w] / np.array([h - 1, w - 1])[:, None, None]
    img = np.stack([0.05 + 0.6 * x**2, 0.08 + 0.5 * y, 0.3 * (1 - y) + 0.02], -1)
    img[8:20, 8:24] = [1.5, 0.3, 0.1]
    img[16:32, 36:56] = [0.1, 0.6, 0.2]
    img[2:8, 48:60] = [4.0, 3.5, 3.0]
    write_exr(path, img.astype(np.float32))
    return path


def _warm_photo(path):
    """A warm, graded-looking reference photo, saved as JPEG."""
    h, w = 48, 80
    y, x = np.mgrid[0:h, 0:w] / np.array([h - 1, w - 1])[:, None, None]
    rng = np.random.default_rng(19)
    rgb = np.stack([0.75 - 0.4 * y + 0.1 * x, 0.5 - 0.3 * y, 0.25 - 0.15 * y], -1)
    rgb = np.clip(rgb + 0.05 * rng.standard_normal((h, w, 3)), 0, 1)
    Image.fromarray(np.rint(rgb * 255).astype(np.uint8)).save(path, quality=95)
    return path


def _png(path) -> np.ndarray:
    return np.asarray(Image.open(path).convert("RGB")).astype(np.int64)


def _cli(*args) -> int:
    from ember.cli.main import main

    return main([str(a) for a in args])


@pytest.mark.parametrize("ext", [".cube", ".3dl"])
def test_workflow_matching_an_image_to_itself_is_the_identity(
    gpu, tmp_path, capsys, ext
):
    exr = _scene_exr(tmp_path / "in.exr")
    plain, graded = tmp_path / "plain.png", tmp_path / "graded.png"
    look = tmp_path / f"self{ext}"
    assert _cli("post", exr, "-o", plain) == 0
    assert _cli("lut", "match", plain, "--source", plain, "-o", look) == 0
    assert read_lut(look).space == "display"
    assert _cli("post", exr, "--lut", look, "-o", graded) == 0
    diff = np.abs(_png(graded) - _png(plain))
    # Measured: 0 (.cube, float32 table) and at most 1 code (.3dl, 12-bit
    # outputs); the bound is the 1/255.
    assert diff.max() <= 1
    # Without --source the look is made for a neutral spread of colours, not
    # for this image, and the command says so: measured 16/255 on average.
    capsys.readouterr()
    generic = tmp_path / f"generic{ext}"
    assert _cli("lut", "match", plain, "-o", generic) == 0
    assert "no --source image" in capsys.readouterr().err
    assert _cli("post", exr, "--lut", generic, "-o", tmp_path / "generic.png") == 0
    assert np.abs(_png(tmp_path / "generic.png") - _png(plain)).mean() > 8


def test_workflow_match_moves_the_image_towards_the_reference(gpu, tmp_path, capsys):
    from ember.effects.grading import ops

    exr = _scene_exr(tmp_path / "in.exr")
    ref = _warm_photo(tmp_path / "ref.jpg")
    plain, graded = tmp_path / "plain.png", tmp_path / "graded.png"
    assert _cli("post", exr, "-o", plain) == 0
    assert _cli("lut", "match", ref, "--source", plain, "-o", tmp_path / "l.cube") == 0
    assert "display space" in capsys.readouterr().out
    assert _cli("post", exr, "--lut", tmp_path / "l.cube", "-o", graded) == 0

    def lab(img):
        return ops._to_lab(img.reshape(-1, 3) / 255.0)

    want = lab(_png(ref))
    before, after = lab(_png(plain)), lab(_png(graded))
    gap_before = np.abs(before.mean(0) - want.mean(0)).max()
    gap_after = np.abs(after.mean(0) - want.mean(0)).max()
    sd_before = np.abs(before.std(0) - want.std(0)).max()
    sd_after = np.abs(after.std(0) - want.std(0)).max()
    # Measured: mean gap 0.44 -> 0.004, spread gap 0.20 -> 0.015 (log10 LMS
    # units); what is left is the display clip and 8-bit rounding. The same
    # look applied in ACEScct (its space line ignored) left a mean gap of 0.24.
    assert gap_before > 0.3 and gap_after < 0.02
    assert sd_before > 0.15 and sd_after < 0.03


def _offset_cube(marker: str = "") -> str:
    """A look a third-party grader might send: a lift of the blue channel."""
    n = 17
    t = identity_table(n)
    t[..., 2] = 0.1 + 0.9 * t[..., 2]
    rows = "\n".join(
        f"{r:.6f} {g:.6f} {b:.6f}" for r, g, b in t.transpose(2, 1, 0, 3).reshape(-1, 3)
    )
    return f'TITLE "blue lift"\n{marker}LUT_3D_SIZE {n}\n{rows}\n'


def test_workflow_unmarked_lut_follows_the_default_and_flags_override(
    gpu, tmp_path, capsys
):
    exr = _scene_exr(tmp_path / "in.exr")
    third = tmp_path / "third.cube"
    third.write_text(_offset_cube())
    marked = tmp_path / "marked.cube"
    marked.write_text(_offset_cube("# ember: space = display\n"))
    out = {}
    for name, lut, flags in [
        ("unmarked", third, []),
        ("unmarked_acescct", third, ["--lut-space", "acescct"]),
        ("unmarked_display", third, ["--lut-space", "display"]),
        ("marked", marked, []),
        ("marked_acescct", marked, ["--lut-space", "acescct"]),
    ]:
        p = tmp_path / f"{name}.png"
        assert _cli("post", exr, "--lut", lut, *flags, "-o", p) == 0
        out[name] = _png(p)
    # No space line: the documented default, ACEScct.
    assert np.array_equal(out["unmarked"], out["unmarked_acescct"])
    # The two spaces give clearly different pictures (measured mean 14/255),
    # so the equalities below tell them apart.
    assert np.abs(out["unmarked"] - out["unmarked_display"]).mean() > 7
    assert np.array_equal(out["marked"], out["unmarked_display"])
    # An explicit flag overrides the line, and says so.
    assert np.array_equal(out["marked_acescct"], out["unmarked_acescct"])
    assert (
        "made for the display space; applying it in acescct" in capsys.readouterr().err
    )


def test_workflow_match_refuses_an_hdr_source(tmp_path, capsys):
    exr = _scene_exr(tmp_path / "in.exr")
    ref = _warm_photo(tmp_path / "ref.jpg")
    assert _cli("lut", "match", ref, "--source", exr, "-o", tmp_path / "l.cube") == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ember: error:") and "ember post" in err and "in.exr" in err
    assert not (tmp_path / "l.cube").exists()
    assert _cli("lut", "match", ref, "-o", tmp_path / "l.png") == 2


def test_renderer_and_config_apply_a_lut_in_its_recorded_space(tmp_path):
    from ember.config import view_from_dict
    from ember.frame.post import post_from_view
    from ember.view import View

    marked = Lut3D.identity(16, space="display")
    assert post_from_view(View(lut=marked), marked).grading.space == "display"
    unmarked = Lut3D.identity(16)
    assert post_from_view(View(lut=unmarked), unmarked).grading.space == "acescct"
    view = view_from_dict({"grading": {"space": "auto"}})
    assert view.grading == Grading()
