"""The disk cache of prefiltered maps: a hit uploads without filtering, a bad
file is discarded and filtered again, an unwritable folder only warns, and
GPU-texture inputs are never cached."""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest
import wgpu

from ember.environment import prefilter_environment, sample_cube, stats
from ember.environment.cache import cache_dir, cache_path
from ember.reference.environment import fibonacci_directions

from .maps import synthetic_sky

SIZE = 32


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("EMBER_CACHE_DIR", str(tmp_path))
    stats.reset()
    return tmp_path / "environment"


def _values(gpu, maps):
    dirs = fibonacci_directions(40)
    rad = [sample_cube(gpu, maps.radiance_view, dirs, m) for m in range(maps.mip_count)]
    return np.stack([*rad, sample_cube(gpu, maps.irradiance_view, dirs, 0.0)])


def test_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv("EMBER_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "ember" / "environment"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "ember" / "environment"
    monkeypatch.setenv("EMBER_CACHE_DIR", str(tmp_path / "e"))
    assert cache_dir() == tmp_path / "e" / "environment"


def test_a_second_call_uploads_from_the_cache(gpu, cache):
    img = synthetic_sky(128)
    first = prefilter_environment(gpu, img, size=SIZE)
    assert (stats.prefilter_runs, stats.cache_writes, stats.cache_hits) == (1, 1, 0)
    assert cache_path(first.source_key).is_file()
    second = prefilter_environment(gpu, img, size=SIZE)
    assert (stats.prefilter_runs, stats.cache_hits) == (1, 1)
    assert second.source_key == first.source_key
    # the cache holds the half floats the GPU wrote: identical texels
    np.testing.assert_array_equal(_values(gpu, second), _values(gpu, first))
    # another size, or other pixels, is another entry
    prefilter_environment(gpu, img, size=2 * SIZE)
    img2 = img.copy()
    img2[0, 0, 0] += 1.0
    prefilter_environment(gpu, img2, size=SIZE)
    assert stats.prefilter_runs == 3
    assert len(list(cache.glob("*.npz"))) == 3


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_a_damaged_cache_file_is_discarded_and_rebuilt(gpu, cache, caplog, damage):
    img = synthetic_sky(128)
    good = prefilter_environment(gpu, img, size=SIZE)
    want = _values(gpu, good)
    path = cache_path(good.source_key)
    data = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif damage == "flip":
        # a byte inside the first array's data: the zip member's CRC-32 catches it
        b = bytearray(data)
        b[400] ^= 0xFF
        path.write_bytes(bytes(b))
    elif damage == "garbage":
        path.write_bytes(b"not a cache file")
    else:
        path.write_bytes(b"")
    with caplog.at_level(logging.WARNING, logger="ember"):
        again = prefilter_environment(gpu, img, size=SIZE)
    assert stats.cache_discards == 1
    assert stats.prefilter_runs == 2
    assert any(
        "unreadable" in r.message and path.name in r.message for r in caplog.records
    )
    np.testing.assert_array_equal(_values(gpu, again), want)
    # the rebuilt file is good again
    prefilter_environment(gpu, img, size=SIZE)
    assert stats.cache_hits == 1


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_unwritable_cache_folder_only_warns(gpu, cache, caplog):
    cache.mkdir(parents=True)
    cache.chmod(0o500)
    try:
        with caplog.at_level(logging.WARNING, logger="ember"):
            maps = prefilter_environment(gpu, synthetic_sky(128), size=SIZE)
    finally:
        cache.chmod(0o700)
    assert maps.mip_count == 2
    assert stats.cache_writes == 0
    assert any("cannot write" in r.message for r in caplog.records)


def test_a_cache_path_that_is_a_file_only_warns(gpu, tmp_path, monkeypatch, caplog):
    # (a folder that cannot be made, whoever runs the tests)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("EMBER_CACHE_DIR", str(blocker))
    stats.reset()
    with caplog.at_level(logging.WARNING, logger="ember"):
        maps = prefilter_environment(gpu, synthetic_sky(128), size=SIZE)
    assert maps.size == SIZE
    assert stats.cache_writes == 0
    assert any("cannot write" in r.message for r in caplog.records)


def test_gpu_textures_are_filtered_in_place_and_never_cached(gpu, cache):
    img = synthetic_sky(128)
    h, w = img.shape[:2]
    rgba = np.ones((h, w, 4), np.float32)
    rgba[..., :3] = img
    tex = gpu.device.create_texture(
        label="sky",
        size=(w, h, 1),
        format="rgba32float",
        usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
    )
    gpu.device.queue.write_texture(
        {"texture": tex, "mip_level": 0, "origin": (0, 0, 0)},
        rgba,
        {"offset": 0, "bytes_per_row": w * 16, "rows_per_image": h},
        (w, h, 1),
    )
    maps = prefilter_environment(gpu, tex, size=SIZE)
    assert maps.source_key.startswith("gpu-texture:sky")
    assert not cache.exists() or not list(cache.iterdir())
    # the same map from an array gives the same texels (the array goes up as
    # half floats, the texture is float32: allow one half-float step)
    from_array = prefilter_environment(gpu, img, size=SIZE, cache=False)
    np.testing.assert_allclose(
        _values(gpu, maps), _values(gpu, from_array), rtol=2e-3, atol=1e-4
    )
    # filtered again into the same textures (a sky that changed)
    rgba[..., :3] *= 2.0
    gpu.device.queue.write_texture(
        {"texture": tex, "mip_level": 0, "origin": (0, 0, 0)},
        rgba,
        {"offset": 0, "bytes_per_row": w * 16, "rows_per_image": h},
        (w, h, 1),
    )
    before = _values(gpu, maps)
    again = prefilter_environment(gpu, tex, size=SIZE, maps=maps)
    assert again is maps
    np.testing.assert_allclose(
        _values(gpu, again)[..., :3], 2 * before[..., :3], rtol=2e-3
    )
    assert stats.prefilter_runs == 3


def test_a_wrong_texture_is_refused(gpu):
    from ember.errors import InputError

    tex = gpu.device.create_texture(
        label="ldr",
        size=(8, 4, 1),
        format="rgba8unorm",
        usage=wgpu.TextureUsage.TEXTURE_BINDING,
    )
    with pytest.raises(InputError, match="rgba16float or rgba32float"):
        prefilter_environment(gpu, tex, size=SIZE)
