"""Anti-aliasing benchmark: FXAA's, SMAA's and TAA's passes in units of a
full-screen copy pass, and the frame cost of supersampling and multisampling, at
1920x1080 on the demo scene, all in one run.

    ember bench aa            # 1920x1080
    ember bench aa --quick    # 320x180 smoke run
    python benchmarks/bench_aa.py

Each configuration renders the demo scene on the forward path with GPU
timestamps, the configurations taking turns frame by frame (medians over the
timed frames after two warm-up frames). A method's pass cost is the sum of
its own passes (``fxaa``, SMAA's three and T2x's resolve, ``taa``,
``ssaa_resolve``, ``msaa_resolve`` with MSAA's multisampled prepass; the
motion vectors TAA and T2x
reads, a draw of the scene that nothing else asks for here, are listed
apart); the frame cost is the sum of every pass and the wall time of
``Renderer.render``. The copy pass is ``ember
bench post``'s. Writes benchmarks/results/aa.json and, with matplotlib (the
``bench`` extra), a bar chart beside it.
"""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["CONFIGS", "main"]

#: Name -> the method's name in ``ember.aa.METHODS``.
CONFIGS = {
    "none": "none",
    "fxaa": "fxaa",
    "smaa": "smaa",
    "smaa_t2x": "smaa_t2x",
    "taa": "taa",
    "taa_upscale67": "taa_upscale67",
    "ssaa2": "ssaa2",
    "msaa4": "msaa4",
}

#: Each method's own passes.
_OWN = {
    "fxaa": ("fxaa",),
    "smaa": ("smaa_edges", "smaa_weights", "smaa_blend"),
    "smaa_t2x": ("smaa_edges", "smaa_weights", "smaa_blend", "smaa_temporal"),
    "taa": ("taa",),
    "taa_upscale67": ("taa",),
    "ssaa2": ("ssaa_resolve",),
    "msaa4": ("depth_prepass_msaa", "msaa_resolve"),
    "none": (),
}


def _measure(scene, w: int, h: int, frames: int) -> dict:
    from ..aa import aa_from_name
    from ..renderer import Renderer
    from ..view import View
    from . import take_turns

    renderers = {
        name: Renderer(w, h, View(aa=aa_from_name(m), aovs=()))
        for name, m in CONFIGS.items()
    }
    own = {n: [] for n in CONFIGS}
    motion = []
    gpu = {n: [] for n in CONFIGS}
    wall = {n: [] for n in CONFIGS}
    for name, f, dt in take_turns(renderers, scene, frames):
        times = {p["name"]: p["gpu_ms"] or 0.0 for p in f.passes}
        own[name].append(sum(times.get(p, 0.0) for p in _OWN[name]))
        if name == "taa":
            motion.append(times.get("motion_vectors", 0.0))
        gpu[name].append(sum(times.values()))
        wall[name].append(dt)
    med = {
        k: {n: float(np.median(v)) for n, v in d.items()}
        for k, d in (("own", own), ("gpu", gpu), ("wall", wall))
    }
    med["motion"] = float(np.median(motion))
    return med


def _chart(path, doc) -> None:
    from . import pyplot

    plt = pyplot(path)
    if plt is None:
        return
    names = list(doc["frame_x_none"])
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    own = [doc["x_copy"][n] for n in names]
    axes[0].bar(names, own, color="#3070c0")
    axes[0].set_ylabel("the method's passes (copy passes)")
    axes[1].bar(names, [doc["frame_x_none"][n] for n in names], color="#c06030")
    axes[1].set_ylabel("frame GPU time (x no AA)")
    fig.suptitle(
        f"anti-aliasing at {doc['size'][0]}x{doc['size'][1]}, {doc['adapter']}",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    """``ember bench aa`` / ``python benchmarks/bench_aa.py``."""
    import json

    from tqdm import tqdm

    import ember

    from ..io import write_atomic
    from . import copy_pass_setup

    bar = tqdm(total=2, desc="bench_aa", disable=not sys.stderr.isatty())
    _, out, (w, h), frames, rc, copy_ms = copy_pass_setup("aa", __doc__, argv, frames=6)
    bar.update(1)
    med = _measure(ember.demo_scene(), w, h, frames)
    bar.update(1)
    bar.close()
    doc = {
        "adapter": rc.ctx.name,
        "size": [w, h],
        "copy_ms": copy_ms,
        "pass_ms": med["own"],
        "x_copy": {k: v / copy_ms for k, v in med["own"].items()},
        "motion_vectors_ms": med["motion"],
        "motion_vectors_x_copy": med["motion"] / copy_ms,
        "frame_gpu_ms": med["gpu"],
        "frame_wall_ms": med["wall"],
        "frame_x_none": {k: v / med["gpu"]["none"] for k, v in med["gpu"].items()},
        "wall_x_none": {k: v / med["wall"]["none"] for k, v in med["wall"].items()},
    }
    print(f"\nanti-aliasing ({w}x{h}, {rc.ctx.name}): copy pass {copy_ms:.2f} ms GPU")
    print(
        f"  {'method':13s} {'passes ms':>10s} {'x copy':>7s} {'frame GPU ms':>13s} "
        f"{'x none':>7s} {'wall ms':>8s} {'x none':>7s}"
    )
    for n in CONFIGS:
        print(
            f"  {n:13s} {med['own'][n]:10.2f} {doc['x_copy'][n]:7.2f} "
            f"{med['gpu'][n]:13.2f} {doc['frame_x_none'][n]:7.2f} "
            f"{med['wall'][n]:8.1f} {doc['wall_x_none'][n]:7.2f}"
        )
    print(
        f"  TAA's motion vectors: {med['motion']:.2f} ms, "
        f"{doc['motion_vectors_x_copy']:.2f} x copy"
    )
    write_atomic(out, json.dumps(doc, indent=2) + "\n")
    _chart(out.with_suffix(".png"), doc)
    print(f"\nwrote {out}")
