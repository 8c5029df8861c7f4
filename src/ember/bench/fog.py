"""Fog benchmark: each kind's passes in units of a full-screen copy pass at
1920x1080 on the demo scene (the froxel grid at its default 160x90x64 and
doubled in depth, across and in all three), and volumetric fog's temporal
behaviour on a camera pan and a moving light, all in one run.

    ember bench fog            # 1920x1080 (temporal part at 480x270)
    ember bench fog --quick    # 320x180 smoke run
    python benchmarks/bench_fog.py

The configurations take turns frame by frame (medians over the timed frames
after two warm-up frames). A fog's cost is the wall time of its frame less
the frame without fog (``Renderer.render`` waits for the GPU): lavapipe's
timestamps around a compute pass close before its dispatches have run, so
the froxel passes' GPU times read near 0 there; the sum of the fog's own
passes' GPU times (``fog``; ``fog_froxels``, ``fog_integrate`` and the
``cluster_culling`` it builds on the forward path) is listed beside it.
The temporal part (:func:`temporal_metrics`) reports, in 8-bit steps of
the display image:

* ``still_flicker``: the mean change between successive frames of a still
  view after the blend has settled (what the jitter leaves);
* ``still_offset``: the settled difference from the same view's fog without
  history (the cells' centres, jitter off): what the jitter's average adds;
* ``pan_lag`` and ``light_lag``: the mean difference, over a camera pan of
  0.25 degrees a frame and over the sun sweeping 1 degree a frame, between
  the temporally blended fog and the same frame's fog without history: how
  far the history trails (ghosting); ``pan_step`` and ``light_step`` are how
  much the fog without history changes a frame. A blend of weight ``a`` on
  a steady change trails by ``(1 - a) / a`` frames of it
  (``lag_bound_frames``), so the lag is bounded by that many steps;
* ``settle_frames``: frames after the sun stops until the difference is back
  within 0.5/255 of ``still_offset``.

Writes benchmarks/results/fog.json and, with matplotlib, a chart beside it.
"""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["CONFIGS", "main", "temporal_metrics"]


def _configs():
    from ..effects.fog import DepthFog, HeightFog, VolumetricFog

    return {
        "none": None,
        "depth": DepthFog(),
        "height": HeightFog(),
        "volumetric": VolumetricFog(),
        "volumetric_z2": VolumetricFog(grid=(160, 90, 128)),
        "volumetric_xy2": VolumetricFog(grid=(320, 180, 64)),
        "volumetric_xyz2": VolumetricFog(grid=(320, 180, 128)),
    }


#: Configuration names, in order.
CONFIGS = (
    "none",
    "depth",
    "height",
    "volumetric",
    "volumetric_z2",
    "volumetric_xy2",
    "volumetric_xyz2",
)

_OWN = ("fog", "fog_froxels", "fog_integrate", "cluster_culling")


def _measure(scene, w: int, h: int, frames: int) -> dict:
    from ..renderer import Renderer
    from ..view import View
    from . import take_turns

    cfg = _configs()
    renderers = {n: Renderer(w, h, View(fog=cfg[n], aovs=())) for n in CONFIGS}
    own = {n: [] for n in CONFIGS}
    gpu = {n: [] for n in CONFIGS}
    wall = {n: [] for n in CONFIGS}
    for name, f, dt in take_turns(renderers, scene, frames):
        times = {p["name"]: p["gpu_ms"] or 0.0 for p in f.passes}
        own[name].append(sum(times.get(p, 0.0) for p in _OWN))
        gpu[name].append(sum(times.values()))
        wall[name].append(dt)
    return {
        k: {n: float(np.median(v)) for n, v in d.items()}
        for k, d in (("own", own), ("gpu", gpu), ("wall", wall))
    }


def _display(frame) -> np.ndarray:
    return frame.image[..., :3].astype(np.float64)


def temporal_metrics(w: int, h: int, *, fog=None, frames: int = 24) -> dict:
    """Volumetric fog's temporal behaviour on the demo scene with the sun low
    behind the gate (see the module's notes): ``still_flicker``,
    ``pan_lag``, ``light_lag`` (8-bit steps) and ``settle_frames``."""
    import dataclasses

    import ember

    from ..effects.fog import VolumetricFog
    from ..paths.common import look_at
    from ..renderer import CameraSpec, Renderer
    from ..scene.demo import MAIN_CAMERA_EYE, MAIN_CAMERA_TARGET
    from ..scene.model import Camera
    from ..view import View

    fog = fog or VolumetricFog(density=0.03, falloff=0.05, anisotropy=0.6)
    scene = ember.demo_scene(sun_elevation=8.0, sun_azimuth=180.0)
    sun = next(n for n, _ in scene.walk() if n.name == "sun")
    temporal = Renderer(w, h, View(fog=fog, aovs=()))
    instant = Renderer(
        w, h, View(fog=dataclasses.replace(fog, temporal=False), aovs=())
    )
    eye = np.asarray(MAIN_CAMERA_EYE)
    target = np.asarray(MAIN_CAMERA_TARGET)

    def camera(yaw_deg: float) -> CameraSpec:
        a = np.radians(yaw_deg)
        d = target - eye
        rot = np.array(
            [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
        )
        return CameraSpec(look_at(eye, eye + rot @ d), Camera(yfov=0.9), "pan")

    def set_sun(azimuth: float) -> None:
        from ..scene import shapes
        from ..scene.demo import _sun_direction

        d = _sun_direction(8.0, azimuth) * 100.0
        sun.translation = tuple(d.tolist())
        sun.rotation = shapes.look_at_rotation(d, (0.0, 0.0, 0.0))

    def diff(a, b) -> float:
        return float(np.abs(a - b).mean())

    still = camera(0.0)
    for _ in range(frames):
        prev = _display(temporal.render(scene, still))
    flicker = []
    for _ in range(8):
        cur = _display(temporal.render(scene, still))
        flicker.append(diff(cur, prev))
        prev = cur
    # The settled blend of jittered samples is not the cell centres' image.
    base = _display(instant.render(scene, still))
    offset = diff(cur, base)

    def sweep(move):
        lag, step = [], []
        last = None
        for i in range(frames):
            cam = move(i)
            a = _display(temporal.render(scene, cam))
            b = _display(instant.render(scene, cam))
            lag.append(diff(a, b))
            if last is not None:
                step.append(diff(b, last))
            last = b
        return float(np.mean(lag)), float(np.max(lag)), float(np.mean(step))

    pan = sweep(lambda i: camera(0.25 * (i + 1)))
    # Settle on the still view again, then sweep the sun and stop it.
    for _ in range(frames):
        temporal.render(scene, still)

    def sun_step(i):
        set_sun(180.0 + (i + 1))
        return still

    light = sweep(sun_step)
    b = _display(instant.render(scene, still))
    settle = None
    for i in range(8 * frames):
        a = _display(temporal.render(scene, still))
        if diff(a, b) < offset + 0.5:
            settle = i + 1
            break
    a = fog.temporal_blend
    return {
        "still_flicker": float(np.mean(flicker)),
        "still_offset": offset,
        "pan_lag": pan[0],
        "pan_lag_max": pan[1],
        "pan_step": pan[2],
        "light_lag": light[0],
        "light_lag_max": light[1],
        "light_step": light[2],
        "settle_frames": settle,
        "temporal_blend": a,
        # An exponential average of weight a trails a steady change by
        # (1 - a) / a frames of it.
        "lag_bound_frames": (1.0 - a) / a,
    }


def _chart(path, doc) -> None:
    from . import pyplot

    plt = pyplot(path)
    if plt is None:
        return
    names = list(doc["x_copy"])
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.bar(names, [doc["x_copy"][n] for n in names], color="#3070c0")
    ax.set_ylabel("the fog's passes (copy passes)")
    ax.tick_params(axis="x", labelrotation=30, labelsize=8)
    fig.suptitle(
        f"fog at {doc['size'][0]}x{doc['size'][1]}, {doc['adapter']}", fontsize=9
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """``ember bench fog`` / ``python benchmarks/bench_fog.py``."""
    import json

    from tqdm import tqdm

    import ember

    from ..io import write_atomic
    from . import copy_pass_setup

    bar = tqdm(total=3, desc="bench_fog", disable=not sys.stderr.isatty())
    args, out, (w, h), frames, rc, copy_ms = copy_pass_setup(
        "fog", __doc__, argv, frames=5
    )
    bar.update(1)
    med = _measure(ember.demo_scene(), w, h, frames)
    bar.update(1)
    tw, th = (96, 54) if args.quick else (480, 270)
    temporal = temporal_metrics(tw, th, frames=8 if args.quick else 24)
    bar.update(1)
    bar.close()
    cost = {k: med["wall"][k] - med["wall"]["none"] for k in CONFIGS}
    vol = cost["volumetric"]
    doc = {
        "adapter": rc.ctx.name,
        "size": [w, h],
        "copy_ms": copy_ms,
        "cost_ms": cost,
        "pass_gpu_ms": med["own"],
        "x_copy": {k: v / copy_ms for k, v in cost.items()},
        "x_default_grid": {
            k: cost[k] / vol for k in CONFIGS if k.startswith("volumetric")
        },
        "frame_gpu_ms": med["gpu"],
        "frame_wall_ms": med["wall"],
        "temporal_size": [tw, th],
        "temporal": temporal,
    }
    print(f"\nfog ({w}x{h}, {rc.ctx.name}): copy pass {copy_ms:.2f} ms GPU")
    print(
        f"  {'fog':16s} {'cost ms':>8s} {'x copy':>7s} {'x grid':>7s} "
        f"{'passes GPU ms':>14s} {'wall ms':>8s}"
    )
    for n in CONFIGS:
        xg = doc["x_default_grid"].get(n)
        print(
            f"  {n:16s} {cost[n]:8.1f} {doc['x_copy'][n]:7.2f} "
            f"{'' if xg is None else format(xg, '.2f'):>7s} "
            f"{med['own'][n]:14.2f} {med['wall'][n]:8.1f}"
        )
    t = temporal
    print(
        f"  temporal ({tw}x{th}, blend {t['temporal_blend']}): still flicker "
        f"{t['still_flicker']:.3f}/255, offset {t['still_offset']:.2f}/255\n"
        f"    pan: lag {t['pan_lag']:.2f}/255 (max {t['pan_lag_max']:.2f}), "
        f"{t['pan_step']:.2f}/255 a frame\n"
        f"    moving sun: lag {t['light_lag']:.2f}/255 (max "
        f"{t['light_lag_max']:.2f}), {t['light_step']:.2f}/255 a frame; "
        f"settled in {t['settle_frames']} frames\n"
        f"    bound: {t['lag_bound_frames']:.0f} frames of change"
    )
    write_atomic(out, json.dumps(doc, indent=2) + "\n")
    _chart(out.with_suffix(".png"), doc)
    print(f"\nwrote {out}")
