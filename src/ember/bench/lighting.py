"""Lighting benchmark: image-based lighting against the sky hemisphere, the
environment's one-time prefilter, and cascaded sun shadows against one map,
in units of a full-screen copy pass, all in one run on one device.

    ember bench lighting            # demo scene, 1920x1080
    ember bench lighting --quick    # 320x180 smoke run
    python benchmarks/bench_lighting.py

Each configuration renders the demo scene on the forward path with GPU
timestamps (median over the timed frames, after two warm-up frames that
compile the pipelines and prefilter the environment); the configurations take
turns frame by frame. Its lit cost is the
passes that shade (``forward_opaque``, ``sky``, ``forward_transparent``), its
shadow cost the ``shadow_map`` pass. The copy pass is ``ember bench post``'s
(an rgba16float texture copied to another). The prefilter is timed on the
wall clock with the disk cache left out. Writes
benchmarks/results/lighting.json.
"""

from __future__ import annotations

import sys
import time

import numpy as np

__all__ = ["LIT_PASSES", "main"]

#: The passes of the forward path that shade surfaces and the background.
LIT_PASSES = ("forward_opaque", "sky", "forward_transparent")

VENICE = "envmap_venice_sunset_1k/venice_sunset_1k.hdr"


def _configs(venice):
    from ..environment.settings import Environment
    from ..view import Shadows, View

    base = dict(aovs=(), bloom=None)
    out = {
        "hemisphere": View(**base),
        "ibl_sky": View(**base, environment=Environment()),
        "cascades_1": View(**base, shadows=Shadows(cascades=1)),
        "cascades_4": View(**base, shadows=Shadows(cascades=4)),
    }
    if venice is not None:
        out["ibl_venice"] = View(**base, environment=Environment(venice))
    return out


def _frame_ms(views: dict, scene, w: int, h: int, frames: int) -> dict:
    """Per configuration, the median over ``frames`` frames of its lit,
    shadow and whole-frame GPU time. The configurations take turns frame by
    frame, so that load on the machine falls on all of them alike."""
    from ..renderer import Renderer

    renderers = {name: Renderer(w, h, v) for name, v in views.items()}
    per: dict[str, dict[str, list[float]]] = {name: {} for name in views}
    for i in range(frames + 2):
        for name, r in renderers.items():
            f = r.render(scene)
            if i < 2:  # compiles the pipelines, prefilters the environment
                continue
            for p in f.passes:
                per[name].setdefault(p["name"], []).append(p["gpu_ms"] or 0.0)
    out = {}
    for name, passes in per.items():
        med = {k: float(np.median(v)) for k, v in passes.items()}
        out[name] = {
            "lit_ms": sum(med.get(k, 0.0) for k in LIT_PASSES),
            "shadow_ms": med.get("shadow_map", 0.0),
            "frame_ms": sum(v for k, v in med.items() if not k.startswith("readback")),
        }
    return out


def _prefilter_s(path, size: int) -> float:
    from ..environment import load_equirect, prefilter_environment
    from ..environment.cache import read_layers
    from ..environment.prefilter import IRRADIANCE_SIZE
    from ..gpu.context import get_context

    ctx = get_context()
    arr = load_equirect(path)
    prefilter_environment(ctx, arr, size=16, cache=False).destroy()  # compile
    t0 = time.perf_counter()
    maps = prefilter_environment(ctx, arr, size=size, cache=False)
    # Reading the irradiance back waits for every submission before it.
    read_layers(ctx, maps.irradiance, 0, IRRADIANCE_SIZE)
    dt = time.perf_counter() - t0
    maps.destroy()
    return dt


def main(argv: list[str] | None = None) -> None:
    """``ember bench lighting`` / ``python benchmarks/bench_lighting.py``."""
    import json
    from pathlib import Path

    from tqdm import tqdm

    import ember

    from ..io import check_writable, write_atomic
    from ..options import ArgumentParser
    from . import results_dir
    from .post import add_copy, synthetic_hdr, time_effect

    ap = ArgumentParser(prog="bench_lighting", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="320x180, fewer frames")
    ap.add_argument("--env", help="the map for ibl_venice and the prefilter timing")
    ap.add_argument("--out", default=str(results_dir() / "lighting.json"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out == results_dir() / "lighting.json":
        out.parent.mkdir(parents=True, exist_ok=True)
    # The results file is this benchmark's own: replaced each run.
    check_writable(
        out, overwrite=True, what="results", suffixes=(".json",), flag="--out"
    )
    venice = args.env
    if venice is None:
        here = Path(__file__).resolve()
        for parent in here.parents:
            cand = parent.parent / "shared" / "assets" / VENICE
            if cand.is_file():
                venice = str(cand)
                break
    w, h = (320, 180) if args.quick else (1920, 1080)
    frames = 2 if args.quick else 12
    rc = ember.Renderer(w, h)
    if not rc.services.timer.enabled:
        sys.exit("bench_lighting: this adapter has no GPU timestamps")
    configs = _configs(venice)
    bar = tqdm(
        total=len(configs) + 2, desc="bench_lighting", disable=not sys.stderr.isatty()
    )
    copy_ms, _ = time_effect(synthetic_hdr(w, h), add_copy, rc, frames)
    bar.update(1)
    scene = ember.demo_scene()
    res = _frame_ms(configs, scene, w, h, frames)
    bar.update(len(configs))
    prefilter = {}
    if venice is not None:
        for size in (128, 256):
            prefilter[str(size)] = _prefilter_s(venice, size)
    bar.update(1)
    bar.close()
    hemi, c1, c4 = res["hemisphere"], res["cascades_1"], res["cascades_4"]
    summary = {
        "copy_ms": copy_ms,
        "hemisphere_lit_x_copy": hemi["lit_ms"] / copy_ms,
        "cascades_1_x_copy": (c1["shadow_ms"] + c1["lit_ms"]) / copy_ms,
        "cascades_4_x_copy": (c4["shadow_ms"] + c4["lit_ms"]) / copy_ms,
        "cascades_4_over_1": (c4["shadow_ms"] + c4["lit_ms"])
        / (c1["shadow_ms"] + c1["lit_ms"]),
        # hemisphere and cascades_1 are the same view: how far apart they
        # land is the run's noise floor.
        "noise_lit": abs(c1["lit_ms"] - hemi["lit_ms"]) / hemi["lit_ms"],
        "prefilter_s": prefilter,
    }
    for name in ("ibl_sky", "ibl_venice"):
        if name in res:
            summary[f"{name}_lit_over_hemisphere"] = (
                res[name]["lit_ms"] / hemi["lit_ms"]
            )
            summary[f"{name}_extra_x_copy"] = (
                res[name]["lit_ms"] - hemi["lit_ms"]
            ) / copy_ms
    doc = {
        "adapter": rc.ctx.name,
        "size": [w, h],
        "configs": res,
        "summary": summary,
    }
    print(f"\nlighting ({w}x{h}, {rc.ctx.name}): copy pass {copy_ms:.2f} ms GPU")
    for name, r in res.items():
        print(
            f"  {name:12s} lit {r['lit_ms']:8.2f} ms "
            f"({r['lit_ms'] / copy_ms:6.1f} x copy)  "
            f"shadow {r['shadow_ms']:7.2f} ms  frame {r['frame_ms']:8.2f} ms"
        )
    for k, v in summary.items():
        if k != "copy_ms":
            print(f"  {k}: {v if isinstance(v, dict) else round(v, 3)}")
    write_atomic(out, json.dumps(doc, indent=2) + "\n")
    print(f"\nwrote {out}")
