"""Texture filtering against a 16x16 supersampled reference.

Every path reads material textures through ``texture_grad`` (common/mesh.wgsl):
trilinear textures are filtered anisotropically in the shader, from the quad's
uv derivatives in the rasterized passes and from analytic ones in the
visibility resolve. The scene is the demo's paving checker as pure emission on
a 200 m plane seen from 1 m up, so the HDR image is the filtered texture
itself; the reference renders the frame 16 times larger (4 x 4 off-centre
renders of 320x192) and box-averages each pixel's 256 sub-pixels.

Measured on lavapipe (mean |error| over the plane, sRGB 8-bit units; share of
plane pixels off by more than 5/255):

* shader filter: forward 5.3 (29 %), deferred 5.8 (31 %, its emissive G-buffer
  channel is rg11b10), visibility 4.6 (22 %);
* the device's 8x anisotropic sampler in the rasterized paths: forward 11.6
  (54 %), deferred 12.0 (55 %); with explicit gradients on that sampler the
  visibility resolve scores 20.3 (60 %), lavapipe taking quad differences
  instead of the gradients.

The remaining error is mostly at the squares' edges near the camera, where one
bilinear sample per pixel cannot be a box filter. The bounds sit about 12 %
above the worst path (adapters round texture coordinates differently) and far
below the device filter.
"""

from __future__ import annotations

import numpy as np
import pytest

from ember.paths.common import look_at
from ember.renderer import CameraSpec, Renderer
from ember.scene.demo import checker_texture
from ember.scene.model import Camera, Material, Mesh, Node, Primitive, Scene, TextureRef
from ember.view import View

from .helpers import supersampled_hdr

SIZE = (80, 48)
MAX_MEAN_ERROR = 6.5  # /255; measured 4.6-5.8, the device filter 11.6-20.3
MAX_BAD_FRACTION = 0.35  # measured 0.22-0.31, the device filter 0.54-0.60
VIEW = dict(shadows=None, default_lights=False)


def _plane_scene() -> Scene:
    half = 100.0
    mat = Material(
        name="checker",
        base_color_factor=(0, 0, 0, 1),
        metallic_factor=0,
        emissive_factor=(1, 1, 1),
        emissive_texture=TextureRef(checker_texture()),
    )
    corners = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], np.float32)
    prim = Primitive(
        positions=corners * half,
        indices=np.array([0, 1, 2, 0, 2, 3], np.uint32),
        normals=np.array([[0, 1, 0]] * 4, np.float32),
        # One texture tile (4 x 4 squares) per 2 m.
        uvs=corners[:, [0, 2]] * half / 2.0,
        material=mat,
    )
    s = Scene(name="checker-plane", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    s.add(Node(name="plane", mesh=Mesh([prim])))
    return s


def _srgb8(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return 255.0 * np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


@pytest.fixture(scope="module")
def plane(gpu):
    scene = _plane_scene()
    cam = CameraSpec(
        look_at((0.3, 1.0, 0.0), (0.0, 0.0, -8.0)), Camera(yfov=0.8, znear=0.05), "low"
    )
    ref = supersampled_hdr("forward", scene, cam, SIZE, **VIEW)
    return scene, cam, ref


@pytest.mark.parametrize("path", ["forward", "deferred", "visibility"])
def test_filtering_is_near_the_supersampled_reference(plane, path):
    scene, cam, ref = plane
    hdr = Renderer(*SIZE, View(path=path, aovs=("hdr",), **VIEW)).render(scene, cam).hdr
    err = np.abs(_srgb8(hdr[..., :3]) - _srgb8(ref)).max(axis=-1)
    on_plane = ref.max(axis=-1) > 0  # the sky is black
    assert on_plane.mean() > 0.5
    mean, bad = float(err[on_plane].mean()), float((err[on_plane] > 5).mean())
    print(f"\n{path} vs 16x16 reference: mean {mean:.2f}/255, {bad:.1%} over 5/255")
    assert mean <= MAX_MEAN_ERROR and bad <= MAX_BAD_FRACTION, (mean, bad)


def test_supersampled_reference_of_one_sample_is_the_frame(gpu):
    # The tiling itself: 2 x 2 off-centre renders at one sample per pixel put
    # the frame back together.
    scene = _plane_scene()
    cam = CameraSpec(
        look_at((0.3, 1.0, 0.0), (0.0, 0.0, -8.0)), Camera(yfov=0.8, znear=0.05), "low"
    )
    whole = Renderer(*SIZE, View(path="forward", aovs=("hdr",), **VIEW)).render(
        scene, cam
    )
    tiled = supersampled_hdr("forward", scene, cam, SIZE, samples=1, tiles=2, **VIEW)
    np.testing.assert_allclose(tiled, whole.hdr[..., :3], atol=2e-3)
