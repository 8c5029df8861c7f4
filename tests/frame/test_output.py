"""The output stage: the display image read back or written into a texture of
another format (a window surface's), and a renderer that changes size."""

from __future__ import annotations

import numpy as np
import pytest
import wgpu

import ember
from ember.errors import InputError
from ember.gpu.resources import read_texture
from ember.renderer import Renderer
from ember.view import View


def _target(gpu, fmt, w=64, h=36):
    return gpu.device.create_texture(
        size=(w, h, 1),
        format=fmt,
        usage=wgpu.TextureUsage.RENDER_ATTACHMENT
        | wgpu.TextureUsage.COPY_SRC
        | wgpu.TextureUsage.COPY_DST,
    )


@pytest.mark.parametrize("fmt", ["rgba8unorm", "bgra8unorm", "bgra8unorm-srgb"])
def test_display_image_goes_to_a_target_texture(gpu, fmt):
    scene = ember.demo_scene()
    ref = Renderer(64, 36, View(aovs=())).render(scene).image
    tex = _target(gpu, fmt)
    r = Renderer(64, 36, View(aovs=()))
    frame = r.render(scene, target=tex)
    assert frame.image is None
    names = [p["name"] for p in frame.passes]
    assert "present" in names and "readback_display" not in names
    got = read_texture(
        gpu, tex, 64, 36, "rgba8unorm" if fmt == "rgba8unorm" else "bgra8unorm"
    )
    if fmt.startswith("bgra"):
        got = got[..., [2, 1, 0, 3]]
    # An -srgb target decodes and encodes again: within one code.
    tol = 1 if fmt.endswith("-srgb") else 0
    assert np.abs(got.astype(int) - ref.astype(int)).max() <= tol


def test_a_target_of_another_size_is_refused(gpu):
    tex = _target(gpu, "bgra8unorm", 32, 18)
    with pytest.raises(InputError, match="output target is 32x18, the frame 64x36"):
        Renderer(64, 36, View(aovs=())).render(ember.demo_scene(), target=tex)


def _rss_kb() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4


def test_resizing_reuses_the_pool_and_leaks_nothing(gpu):
    scene = ember.demo_scene()
    r = Renderer(64, 36, View(aovs=("depth",)))
    sizes = [(64, 36), (80, 45), (48, 27)]
    for w, h in sizes * 2:  # warm every size's pipelines and readbacks
        r.resize(w, h)
        f = r.render(scene)
        assert f.image.shape == (h, w, 4) and f.depth.shape == (h, w)
    live, rss0 = [], _rss_kb()
    for _ in range(6):
        for w, h in sizes:
            r.resize(w, h)
            r.render(scene)
            live.append(r.pool.live_textures)
    # The pool frees the sizes that stay unused; it never grows past what
    # three sizes in flight need.
    assert max(live) == max(live[:3]) and live[-3:] == live[:3]
    assert _rss_kb() - rss0 < 8_000, "resident memory grew over 18 resizes"
    # The right image at the end.
    r.resize(64, 36)
    np.testing.assert_array_equal(
        r.render(scene).image,
        Renderer(64, 36, View(aovs=("depth",))).render(scene).image,
    )


def test_resize_checks_the_size(gpu):
    r = Renderer(8, 8)
    with pytest.raises(InputError, match="width and height must be >= 1"):
        r.resize(0, 8)
    with pytest.raises(InputError, match="must be an integer"):
        r.resize(8.5, 8)
