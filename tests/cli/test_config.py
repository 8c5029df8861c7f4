"""TOML configs and dicts into :class:`~ember.View`: strict keys, nested tables,
and merging over a base view."""

from __future__ import annotations

import pytest

from ember.config import load_view, view_from_dict
from ember.errors import InputError
from ember.view import DEFAULT_AOVS, Shadows, View


def test_empty_dict_is_the_default_view():
    assert view_from_dict({}) == View()


def test_nested_table_fills_in_defaults():
    view = view_from_dict({"shadows": {"resolution": 512}})
    assert view.shadows == Shadows(resolution=512)
    assert view.exposure == 0.0


def test_nested_table_merges_over_base():
    base = View(exposure=2.0, shadows=Shadows(distance=10.0, pcf_radius=2.0))
    view = view_from_dict({"shadows": {"resolution": 512}}, base=base)
    assert view.shadows == Shadows(resolution=512, distance=10.0, pcf_radius=2.0)
    assert view.exposure == 2.0
    # The base is left as it was.
    assert base.shadows == Shadows(distance=10.0, pcf_radius=2.0)


def test_top_level_keys_merge_over_base():
    base = View(exposure=-1.0, aovs=("depth",), gpu_timing=False)
    view = view_from_dict({"exposure": 3}, base=base)
    assert view == View(exposure=3.0, aovs=("depth",), gpu_timing=False)


def test_base_without_shadows_stays_without():
    base = View(shadows=None)
    assert view_from_dict({"exposure": 1.0}, base=base).shadows is None


def test_table_over_base_without_shadows_turns_them_on():
    base = View(shadows=None)
    view = view_from_dict({"shadows": {"resolution": 1024}}, base=base)
    assert view.shadows == Shadows(resolution=1024)


def test_false_turns_shadows_off_over_base():
    base = View(shadows=Shadows(resolution=512))
    assert view_from_dict({"shadows": False}, base=base).shadows is None


def test_true_means_default_shadows():
    assert view_from_dict({"shadows": True}, base=View(shadows=None)).shadows == (
        Shadows()
    )


def test_lists_become_tuples_and_ints_floats():
    view = view_from_dict({"aovs": ["depth", "hdr"], "exposure": 1})
    assert view.aovs == ("depth", "hdr")
    assert isinstance(view.exposure, float)
    assert view_from_dict({"aovs": []}).aovs == ()
    assert View().aovs == DEFAULT_AOVS


@pytest.mark.parametrize(
    ("data", "needles"),
    [
        ({"expsoure": 1}, ["unknown key 'expsoure'", "exposure"]),
        ({"shadows": {"resoluton": 1}}, ["unknown key 'shadows.resoluton'"]),
        ({"exposure": 100}, ["View.exposure", "100"]),
        ({"exposure": True}, ["View.exposure"]),
        ({"exposure": "bright"}, ["View.exposure"]),
        ({"shadows": {"resolution": 100}}, ["Shadows.resolution"]),
        ({"shadows": {"resolution": 512.0}}, ["Shadows.resolution", "integer"]),
        ({"shadows": 3}, ["'shadows'", "table"]),
        ({"gpu_timing": 1}, ["'gpu_timing'", "true or false"]),
        ({"path": "deferred-ish"}, ["View.path", "'deferred-ish'"]),
        ({"aovs": ["depth", "albedo"]}, ["View.aovs", "'albedo'"]),
    ],
)
def test_bad_values_name_origin_and_field(data, needles):
    with pytest.raises(InputError) as info:
        view_from_dict(data, origin="my.toml")
    msg = str(info.value)
    assert msg.startswith("my.toml: "), msg
    assert "\n" not in msg
    for needle in needles:
        assert needle in msg


def test_bad_value_over_base_is_still_an_error():
    with pytest.raises(InputError, match=r"Shadows\.distance"):
        view_from_dict({"shadows": {"distance": 0.0}}, base=View())


def test_load_view(tmp_path):
    cfg = tmp_path / "view.toml"
    cfg.write_text(
        'path = "forward"\nexposure = 0.5\n\n[shadows]\nresolution = 4096\n'
        "distance = 80.0\n"
    )
    view = load_view(cfg)
    assert view.exposure == 0.5
    assert view.shadows == Shadows(resolution=4096, distance=80.0)


def test_load_view_merges_over_base(tmp_path):
    cfg = tmp_path / "view.toml"
    cfg.write_text("[shadows]\npcf_radius = 3.0\n")
    base = View(exposure=1.5, shadows=Shadows(resolution=512))
    view = load_view(cfg, base=base)
    assert view.exposure == 1.5
    assert view.shadows == Shadows(resolution=512, pcf_radius=3.0)


def test_load_view_shadows_false(tmp_path):
    cfg = tmp_path / "view.toml"
    cfg.write_text("shadows = false\n")
    assert load_view(cfg).shadows is None


def test_load_view_names_the_file_and_key(tmp_path):
    cfg = tmp_path / "view.toml"
    cfg.write_text("exposure = 1\n[shadows]\nresoluton = 1\n")
    with pytest.raises(InputError) as info:
        load_view(cfg)
    msg = str(info.value)
    assert str(cfg) in msg
    assert "'shadows.resoluton'" in msg


def test_load_view_missing_file(tmp_path):
    cfg = tmp_path / "nothere.toml"
    with pytest.raises(InputError, match=r"config file: .*nothere\.toml: no such file"):
        load_view(cfg)


def test_load_view_folder_is_not_a_file(tmp_path):
    with pytest.raises(InputError, match="is a folder"):
        load_view(tmp_path)


def test_load_view_invalid_toml(tmp_path):
    cfg = tmp_path / "view.toml"
    cfg.write_text("exposure = = 1\n")
    with pytest.raises(InputError) as info:
        load_view(cfg)
    assert str(cfg) in str(info.value)
    assert "invalid TOML" in str(info.value)


def test_load_view_not_utf8(tmp_path):
    cfg = tmp_path / "view.toml"
    cfg.write_bytes(b'path = "\xff"\n')
    with pytest.raises(InputError, match="not UTF-8"):
        load_view(cfg)
