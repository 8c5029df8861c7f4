"""Every AO method against the ray-traced reference on the demo scene and two
real models: the issue's error bounds (scaled to the small test size) and
their ordering, RT < GTAO < HBAO < SSAO+ <= SSAO.

The figures at 640x360 are in the README (``ember compare ao``); here the
frames are 160x90, which makes every method's error a little larger (a pixel
covers more of the occlusion gradient), with 512 reference rays a pixel so
that the reference's own noise stays small beside the bounds."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from ember.paths.common import look_at
from ember.reference.shadows import have_ray_caster
from ember.renderer import CameraSpec
from ember.scene.model import Camera

from ..conftest import asset

pytestmark = pytest.mark.skipif(
    not have_ray_caster(), reason="embreex (the reference extra) is not installed"
)

W, H = 320, 180
RAYS = 256

#: The order the issue asks for, best first (SSAO+ may tie SSAO).
ORDER = ("rtao", "gtao", "hbao", "ssao_plus", "ssao")


def _present(names):
    return [m for m in names if importlib.util.find_spec(f"ember.ao.{m}") is not None]


def _scene(name):
    from ember import demo_scene
    from ember.scene.gltf import load_gltf

    if name == "demo":
        return demo_scene(), None, 0.5
    if name == "sponza":
        s = load_gltf(asset("Sponza_lod4_geometry/sponza_s_lod4.glb"))
        spec = CameraSpec(
            look_at((-10.0, 2.0, 0.5), (8.0, 3.0, -1.5)),
            Camera(yfov=1.0, znear=0.1),
            "atrium",
        )
        return s, spec, 0.5
    s = load_gltf(asset("DamagedHelmet/glTF-Binary/DamagedHelmet.glb"))
    return s, None, 0.25


@pytest.fixture(scope="module", params=["demo", "sponza", "helmet"])
def results(request, gpu):
    from ember.ao.compare import compare_ao
    from ember.view import View

    scene, camera, radius = _scene(request.param)
    methods = _present((*ORDER, "vbao"))
    ref, res = compare_ao(
        scene,
        W,
        H,
        methods=methods,
        radius=radius,
        rays=RAYS,
        view=View(shadows=None),
        camera=camera,
        progress=False,
    )
    out = {r.method: r for r in res}
    gap = float(np.abs(ref.screen - ref.ao)[ref.valid].mean())
    print(
        f"\n{request.param} (radius {radius}): depth geometry {gap:.4f}; "
        + ", ".join(f"{m} {r.mae:.4f}" for m, r in out.items())
    )
    return request.param, out


#: The issue's bounds on the mean absolute error at 640x360, held here at
#: 320x180. Two are loosened for the smaller frame, where a pixel spans more
#: of the occlusion: ray tracing (4 rays over 32 frames) measured 0.0050 /
#: 0.0203 / 0.0178 (demo, Sponza, helmet; Sponza's arcades read about 0.005
#: darker than the reference), the bitmask 0.0118 / 0.0351 / 0.0267.
TARGETS = {"rtao": 0.022, "vbao": 0.037, "gtao": 0.04, "hbao": 0.07, "ssao_plus": 0.10}


def test_each_method_within_its_target(results):
    scene, res = results
    for method, bound in TARGETS.items():
        if method in res:
            assert res[method].mae <= bound, (scene, method, res[method].mae)
    # SSAO has no bound of its own; it must not beat SSAO+ by more than noise
    if "ssao" in res and "ssao_plus" in res:
        assert res["ssao_plus"].mae <= res["ssao"].mae + 0.002, scene


def test_methods_rank_as_their_approximations(results):
    scene, res = results
    have = [m for m in ORDER if m in res]
    mae = {m: res[m].mae for m in have}
    # ray tracing beats every screen-space method
    for m in have[1:]:
        assert mae["rtao"] < mae[m], (scene, m, mae)
    # the horizon methods beat the kernel ones
    for m in ("gtao", "hbao"):
        assert mae[m] < mae["ssao_plus"], (scene, m, mae)
    # GTAO's analytic slice integral beats HBAO's marched directions: at
    # 320x180 measured 0.0137 against 0.0147 (demo), 0.0359 against 0.0364
    # (Sponza) and 0.0283 against 0.0303 (helmet)
    assert mae["gtao"] < mae["hbao"], (scene, mae)
    # and the visibility bitmask's thickness beats GTAO's height field
    if "vbao" in res:
        assert res["vbao"].mae < mae["gtao"], (scene, mae)
