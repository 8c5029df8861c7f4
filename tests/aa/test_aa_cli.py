"""``--aa``, the TOML ``[aa]`` table and ``ember compare aa``: the methods
by name, the machine-readable output, and bad input."""

from __future__ import annotations

import json

import pytest

from ember.aa import Msaa, Smaa, Ssaa, Taa
from ember.cli.main import main
from ember.config import view_from_dict
from ember.errors import InputError


def run(capsys, *argv) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_the_aa_table_of_a_config():
    assert view_from_dict({"aa": {"method": "ssaa", "factor": 3}}).aa == Ssaa(factor=3)
    view = view_from_dict({"aa": {"method": "taa", "blend": 0.1}})
    assert view.aa == Taa(blend=0.1)
    # over a base: the same method keeps its fields, another starts afresh
    assert view_from_dict({"aa": {"phases": 16}}, base=view).aa == Taa(
        blend=0.1, phases=16
    )
    assert view_from_dict({"aa": False}, base=view).aa is None
    assert view_from_dict({"aa": {"method": "msaa", "samples": 4}}).aa == Msaa()
    assert view_from_dict({"aa": {"method": "smaa", "temporal": True}}).aa == Smaa(
        temporal=True
    )
    with pytest.raises(InputError, match=r"'aa\.method' must be one of"):
        view_from_dict({"aa": {"method": "mlaa"}})
    with pytest.raises(InputError, match=r"Msaa\.samples"):
        view_from_dict({"aa": {"method": "msaa", "samples": 0}})
    with pytest.raises(InputError, match=r"Ssaa\.factor"):
        view_from_dict({"aa": {"method": "ssaa", "factor": 0}})


def test_render_with_each_method(gpu, capsys, tmp_path):
    from ember.aa import METHODS, aa_from_name
    from ember.cli.main import build_parser
    from ember.cli.main import _view

    # Every name reaches the view as its settings (each method's rendering is
    # tested in its own module); two of them render through the command.
    for method in METHODS:
        args = build_parser().parse_args(["render", "--aa", method, "-o", "x.png"])
        assert _view(args).aa == aa_from_name(method)
    for method in ("msaa4", "smaa_t2x"):
        out = tmp_path / f"{method}.png"
        code, _, err = run(
            capsys, "render", "--size", "64x36", "--aa", method, "-o", out
        )
        assert code == 0, err
        assert out.stat().st_size > 0


def test_an_unknown_method_is_refused(capsys):
    code, _, err = run(capsys, "render", "--aa", "msaa16", "-o", "x.png")
    assert code == 2 and "--aa: invalid choice: 'msaa16'" in err


def test_compare_aa_writes_json_and_a_contact_sheet(gpu, capsys, tmp_path):
    pytest.importorskip("flip_evaluator", reason="FLIP needs flip-evaluator")
    js, sheet = tmp_path / "aa.json", tmp_path / "aa.png"
    argv = ["compare", "aa", "--size", "64x36", "--grid", "4", "--frames", "3"]
    argv += ["--methods"]
    code, out, err = run(capsys, *argv, "none,ssaa2", "--json", js, "-o", sheet)
    assert code == 0, err
    doc = json.loads(js.read_text())
    assert doc["size"] == [64, 36]
    assert [r["method"] for r in doc["results"]] == ["none", "ssaa2"]
    for r in doc["results"]:
        keys = {"method", "flip", "psnr", "instability", "motion_flip", "ghosting"}
        assert set(r) == keys | {"gpu_ms"}
        assert 0.0 < r["flip"] < 1.0 and r["psnr"] > 10.0
        assert 0.0 < r["motion_flip"] < 1.0 and 0.0 <= r["ghosting"] < 1.0
        assert abs(r["instability"]) < 0.1
    assert "ssaa2" in out and sheet.stat().st_size > 0
    # the outputs exist now: not overwritten without --force
    code, _, err = run(capsys, *argv, "none", "--json", js)
    assert code == 2 and "--force" in err
    code, _, err = run(capsys, *argv, "none,bogus")
    assert code == 2 and "bogus" in err
    code, _, err = run(capsys, "compare", "aa", "--frames", "1")
    assert code == 2 and "at least 2 frames" in err
    code, _, err = run(capsys, "compare", "aa", "--motion-grid", "64")
    assert code == 2 and "--motion-grid must be 1-16" in err
