"""AO benchmark: each ambient-occlusion method's GPU time in units of a
full-screen copy pass, at 1920x1080 on the demo scene, all in one run.

    ember bench ao            # every method, full and half resolution
    ember bench ao --quick    # 320x180 smoke run
    python benchmarks/bench_ao.py

Each configuration renders the demo scene on the forward path with GPU
timestamps; its AO cost is the sum of its passes in the frame's
``screen_space`` stage (the method, its denoiser and upsample). Median over
the timed frames after two warm-up frames; the configurations take turns
frame by frame. The copy pass is ``ember bench post``'s. ``baked`` costs
nothing per frame and is not listed. Writes benchmarks/results/ao.json and,
with matplotlib (the ``bench`` extra), a bar chart beside it.
"""

from __future__ import annotations

import importlib.util
import sys

import numpy as np

__all__ = ["configs", "main"]


def configs() -> dict:
    """Name -> AO settings: every per-frame method whose module is present,
    at full resolution, GTAO and VBAO at half resolution too, and GTAO at
    half resolution with 2 slices and temporal accumulation."""
    from ..ao import METHODS

    out = {}
    for name, cls in METHODS.items():
        if name == "baked" or importlib.util.find_spec(f"ember.ao.{name}") is None:
            continue
        out[name] = cls()
        if name in ("gtao", "vbao"):
            out[f"{name}_half"] = cls(resolution="half")
        if name == "gtao":
            # half resolution, 2 slices a frame averaged over frames: as
            # accurate as 4 slices (README), at about half the pass
            out["gtao_half_2x_temporal"] = cls(
                resolution="half", slices=2, temporal=True
            )
    return out


def _ao_ms(settings: dict, scene, w: int, h: int, frames: int) -> dict:
    from ..renderer import Renderer
    from ..view import View

    renderers = {
        name: Renderer(w, h, View(aovs=(), ao=s)) for name, s in settings.items()
    }
    per: dict[str, list[float]] = {name: [] for name in settings}
    for i in range(frames + 2):
        for name, r in renderers.items():
            f = r.render(scene)
            if i < 2:
                continue
            per[name].append(
                sum(
                    p["gpu_ms"] or 0.0 for p in f.passes if p["stage"] == "screen_space"
                )
            )
    return {name: float(np.median(v)) for name, v in per.items()}


def _chart(path, doc) -> None:
    from . import pyplot

    plt = pyplot(path)
    if plt is None:
        return
    names = list(doc["x_copy"])
    vals = [doc["x_copy"][n] for n in names]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.bar(names, vals, color="#c06030")
    ax.set_ylabel("cost (full-screen copy passes)")
    ax.set_title(
        f"AO at {doc['size'][0]}x{doc['size'][1]}, {doc['adapter']}", fontsize=9
    )
    ax.tick_params(axis="x", rotation=30)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """``ember bench ao`` / ``python benchmarks/bench_ao.py``."""
    import json

    from tqdm import tqdm

    import ember

    from ..io import write_atomic
    from . import copy_pass_setup

    bar = tqdm(total=2, desc="bench_ao", disable=not sys.stderr.isatty())
    _, out, (w, h), frames, rc, copy_ms = copy_pass_setup("ao", __doc__, argv, frames=8)
    settings = configs()
    bar.update(1)
    ms = _ao_ms(settings, ember.demo_scene(), w, h, frames)
    bar.update(1)
    bar.close()
    doc = {
        "adapter": rc.ctx.name,
        "size": [w, h],
        "copy_ms": copy_ms,
        "ms": ms,
        "x_copy": {k: v / copy_ms for k, v in ms.items()},
    }
    print(f"\nAO ({w}x{h}, {rc.ctx.name}): copy pass {copy_ms:.2f} ms GPU")
    for name, v in ms.items():
        print(f"  {name:12s} {v:8.2f} ms  {v / copy_ms:6.2f} x copy")
    write_atomic(out, json.dumps(doc, indent=2) + "\n")
    _chart(out.with_suffix(".png"), doc)
    print(f"\nwrote {out}")
