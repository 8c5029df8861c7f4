"""Frame benchmark: per-pass GPU and CPU time, and Python's own cost per frame
(``ember bench frame``, ``python benchmarks/bench_frame.py``).

Absolute times depend on the device; compare figures measured in one run on one
device. On a software adapter (lavapipe) the "GPU" shares the CPU cores.
"""

from __future__ import annotations

import json
import math
import platform
import statistics
import sys
from pathlib import Path

from ..errors import InputError

__all__ = [
    "bench_frame",
    "bench_local_shadows",
    "format_report",
    "main",
    "moving_objects",
    "run_cli",
]


def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def bench_frame(
    scene,
    *,
    width: int,
    height: int,
    frames: int = 10,
    warmup: int = 3,
    view=None,
    camera=None,
    progress: bool = True,
    step=None,
) -> dict:
    """Render ``warmup + frames`` frames and summarise the measured ones.

    ``step(i)``, when given, changes the scene before frame ``i`` (e.g. moves
    its objects); its own cost is not counted in ``python_ms``.

    Returns
    -------
    dict
        ``{"adapter", "size", "frames", "passes": [{"name", "gpu_ms", "cpu_ms"}],
        "gpu_ms_total", "python_ms", "wall_ms", "graph", "scene"}`` with medians
        over the measured frames; ``python_ms`` is the calling thread's CPU time
        from the start of the frame to the submit (graph build, culling, buffer
        updates, recording, submit), which excludes GPU work.

    """

    from tqdm import tqdm

    from ..renderer import Renderer

    r = Renderer(width, height, view)
    per_pass: dict[str, dict[str, list]] = {}
    order: list[str] = []
    python, wall, gpu_total = [], [], []
    frame = None
    bar = tqdm(
        total=warmup + frames,
        desc=f"frames {width}x{height}",
        unit="frame",
        disable=not progress or not sys.stderr.isatty(),
        leave=False,
    )
    for i in range(warmup + frames):
        if step is not None:
            step(i)
        frame = r.render(scene, camera)
        bar.update(1)
        if i < warmup:
            continue
        python.append(frame.python_ms)
        wall.append(frame.cpu_ms)
        total = 0.0
        have_gpu = False
        for p in frame.passes:
            if p["name"] not in per_pass:
                per_pass[p["name"]] = {"gpu": [], "cpu": []}
                order.append(p["name"])
            per_pass[p["name"]]["gpu"].append(p["gpu_ms"])
            per_pass[p["name"]]["cpu"].append(p["cpu_ms"])
            if p["gpu_ms"] is not None:
                total += p["gpu_ms"]
                have_gpu = True
        gpu_total.append(total if have_gpu else None)
    bar.close()
    assert frame is not None
    return {
        "adapter": frame.adapter,
        "size": [width, height],
        "frames": frames,
        "passes": [
            {
                "name": n,
                "gpu_ms": _median(per_pass[n]["gpu"]),
                "cpu_ms": _median(per_pass[n]["cpu"]),
            }
            for n in order
        ],
        "gpu_ms_total": _median(gpu_total),
        "python_ms": _median(python),
        "python_ms_min": min(python),
        "python_ms_p90": sorted(python)[int(0.9 * (len(python) - 1))],
        "wall_ms": _median(wall),
        "graph": frame.graph,
        "scene": frame.stats,
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
        },
    }


def format_report(res: dict, title: str) -> str:
    """A text table of a :func:`bench_frame` result."""
    w, h = res["size"]
    lines = [
        f"{title} at {w}x{h} on {res['adapter']} (median of {res['frames']} frames)",
        f"  {'pass':<22}{'GPU ms':>10}{'CPU ms':>10}",
    ]
    for p in res["passes"]:
        g = "-" if p["gpu_ms"] is None else f"{p['gpu_ms']:.2f}"
        lines.append(f"  {p['name']:<22}{g:>10}{p['cpu_ms']:>10.3f}")
    tot = res["gpu_ms_total"]
    lines.append(f"  {'total':<22}{'-' if tot is None else f'{tot:.2f}':>10}")
    g = res["graph"]
    sc = res["scene"]
    lines += [
        f"  Python per frame: median {res['python_ms']:.2f} ms "
        f"(min {res['python_ms_min']:.2f}, p90 {res['python_ms_p90']:.2f}); "
        f"wall to submit {res['wall_ms']:.2f} ms",
        f"  scene: {sc['objects']} objects ({sc['visible_objects']} visible), "
        f"{sc['triangles']} triangles",
        f"  graph: {g['passes_declared']} passes ({g['passes_culled']} culled), "
        f"textures {g['textures_allocated']}/{g['textures_requested']}, "
        f"bytes {g['bytes_allocated']:,}/{g['bytes_requested']:,} allocated/requested",
    ]
    return "\n".join(lines)


def shadowed_lights(scene, count: int, kind: str) -> None:
    """Add ``count`` shadow-casting ``kind`` lights (range 8 m, pointing down)
    over the demo courtyard, in a grid across the part the camera sees."""
    from ..scene.model import Light, Node
    from ..scene.shapes import look_at_rotation

    cols = max(1, math.isqrt(count))
    for i in range(count):
        x = -6.0 + 12.0 * ((i % cols) + 0.5) / cols
        z = -2.0 + 12.0 * ((i // cols) + 0.5) / -(-count // cols)
        pos = (x, 4.0, z)
        light = Light(
            kind=kind,
            intensity=60.0,
            range=8.0,
            inner_cone_angle=0.4,
            outer_cone_angle=0.8,
            name=f"bench_{kind}_{i}",
        )
        rot = look_at_rotation(pos, (x, 0.0, z))
        scene.add(Node(name=light.name, translation=pos, rotation=rot, light=light))


def bench_local_shadows(
    *, width: int, height: int, lights: int = 16, frames: int = 3, runs: int = 5
) -> dict:
    """The local-light shadow atlas's cost in units of a full-screen copy pass,
    measured in one run: the demo scene with ``lights`` shadowed spot lights,
    then point lights. The atlas cost is the atlas pass's GPU time plus what
    the shadow lookups add to the lighting pass, against frames of the same
    renderer with the same lights unshadowed, interleaved with the shadowed
    ones so that a change in the machine's load falls on both alike (medians
    of ``frames`` each, after one warm-up of each). The copy pass copies one
    rgba16float image of the frame's size."""
    import ember

    from ..view import View
    from .post import add_copy, synthetic_hdr, time_effect

    view = View(aovs=())
    rc = ember.Renderer(width, height, view)
    copy_gpu, _ = time_effect(synthetic_hdr(width, height), add_copy, rc, runs)
    out: dict = {"size": [width, height], "lights": lights, "copy_gpu_ms": copy_gpu}

    def gpu(frame, name):
        return next((p["gpu_ms"] for p in frame.passes if p["name"] == name), None)

    for kind in ("spot", "point"):
        scene = ember.demo_scene()
        shadowed_lights(scene, lights, kind)
        bench = [lt for _, lt, _ in scene.lights() if lt.name.startswith("bench_")]
        r = ember.Renderer(width, height, view)
        seen: dict[bool, list] = {True: [], False: []}
        shadowed = 0
        for i in range(2 * (frames + 1)):
            cast = i % 2 == 0
            for lt in bench:
                lt.cast_shadows = cast
            frame = r.render(scene)
            if cast:
                shadowed = frame.stats["local_shadows"]
            if i >= 2:
                seen[cast].append(
                    (
                        gpu(frame, "local_shadow_atlas") or 0.0,
                        gpu(frame, "forward_opaque") or 0.0,
                    )
                )
        atlas = statistics.median(a for a, _ in seen[True])
        lookup = statistics.median(b for _, b in seen[True]) - statistics.median(
            b for _, b in seen[False]
        )
        out[kind] = {
            "shadowed": shadowed,
            "atlas_gpu_ms": atlas,
            "lookup_gpu_ms": lookup,
            "atlas_x_copy": atlas / copy_gpu,
            "lookup_x_copy": lookup / copy_gpu,
            "total_x_copy": (atlas + lookup) / copy_gpu,
        }
    return out


def format_local_shadows(res: dict) -> str:
    """A text table of a :func:`bench_local_shadows` result."""
    w, h = res["size"]
    lines = [
        f"local-light shadow atlas, {res['lights']} shadowed lights at {w}x{h}: "
        f"copy pass {res['copy_gpu_ms']:.2f} ms GPU",
        f"  {'lights':<8}{'atlas ms':>10}{'x copy':>8}{'lookup ms':>11}{'x copy':>8}"
        f"{'total x copy':>14}",
    ]
    for kind in ("spot", "point"):
        r = res[kind]
        lines.append(
            f"  {kind:<8}{r['atlas_gpu_ms']:>10.2f}{r['atlas_x_copy']:>8.2f}"
            f"{r['lookup_gpu_ms']:>11.2f}{r['lookup_x_copy']:>8.2f}"
            f"{r['total_x_copy']:>14.2f}"
        )
    return "\n".join(lines)


def moving_objects(scene, *, per_node: bool = False):
    """A ``step(i)`` for :func:`bench_frame` that changes every mesh node's
    transform each frame: a small orbit and spin around where it stood, so
    that a renderer following the scene in place updates every instance.

    The new transforms are computed as arrays and set through one
    :class:`~ember.scene.transforms.TransformGroup`, as a program moving many
    objects would; ``per_node=True`` assigns each node's ``translation`` and
    ``rotation`` instead."""
    import numpy as np

    from ..scene.transforms import TransformGroup

    nodes = [n for n, _ in scene.walk() if n.mesh is not None and n.matrix is None]
    base = np.array([n.translation for n in nodes], float)
    phase = np.linspace(0.0, 2.0 * np.pi, len(nodes), endpoint=False)
    group = None if per_node else TransformGroup(nodes)

    def step(i: int) -> None:
        a = 0.1 * i + phase
        t = base + 0.05 * np.stack([np.cos(a), np.sin(2 * a), np.sin(a)], axis=1)
        # A turn about y by the angle a, then a tilt: the quaternion product
        # of (y, a) and (x, 0.2), written out.
        cy, sy = np.cos(a / 2), np.sin(a / 2)
        cx, sx = np.cos(0.1), np.sin(0.1)
        q = np.stack([cy * sx, sy * cx, -sy * sx, cy * cx], axis=1)
        if group is not None:
            group.set(translation=t, rotation=q)
            return
        for n, tr, qr in zip(nodes, t.tolist(), q.tolist(), strict=True):
            n.translation = tuple(tr)
            n.rotation = tuple(qr)

    step.nodes = len(nodes)
    return step


def run_cli(argv: list[str]) -> int:
    """``ember bench frame [--scene demo|many|moving|moving-nodes|PATH] ...``."""
    from ..options import ArgumentParser, parse_size

    p = ArgumentParser(prog="ember bench frame")
    p.add_argument(
        "--scene",
        default="demo",
        help="demo, many (1000 objects / 50 meshes / 20 materials), moving (the "
        "same with every object moving every frame, set through a TransformGroup), "
        "moving-nodes (the same set node by node) or a glTF file",
    )
    p.add_argument("--size", default="1280x720")
    p.add_argument("--frames", type=int, default=10)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument(
        "--aovs",
        default="depth,normal,hdr",
        help="comma-separated AOVs to read back ('' for none)",
    )
    p.add_argument("--demo-lights", type=int, default=0)
    p.add_argument("--json", metavar="PATH", help="write the result as JSON")
    p.add_argument("--force", action="store_true", help="overwrite the JSON file")
    args = p.parse_args(argv)
    if args.frames < 1:
        raise InputError(f"--frames must be >= 1, got {args.frames}")
    if args.warmup < 0:
        raise InputError(f"--warmup must be >= 0, got {args.warmup}")
    from ..io import check_outputs

    check_outputs(
        {"--json": (args.json, "benchmark JSON", (".json",))}, overwrite=args.force
    )
    import ember

    from ..view import View

    step = None
    if args.scene == "demo":
        scene = ember.demo_scene(point_lights=args.demo_lights)
    elif args.scene in ("many", "moving", "moving-nodes"):
        from ..scene.demo import many_objects_scene

        scene = many_objects_scene()
        if args.scene != "many":
            step = moving_objects(scene, per_node=args.scene == "moving-nodes")
    else:
        scene = ember.load(args.scene)
    aovs = tuple(a for a in args.aovs.split(",") if a)
    view = View(aovs=aovs)
    w, h = parse_size(args.size)
    res = bench_frame(
        scene,
        width=w,
        height=h,
        frames=args.frames,
        warmup=args.warmup,
        view=view,
        step=step,
    )
    res["scene_name"] = args.scene
    res["aovs"] = list(aovs)
    print(format_report(res, f"scene {args.scene!r}"))
    if args.json:
        from ..io import write_atomic

        write_atomic(args.json, json.dumps(res, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def main(argv: list[str] | None = None) -> None:
    """``benchmarks/bench_frame.py``: the demo scene, the 1,000-object scene
    still and moving, at 1280x720, and the local-light shadow atlas at
    1920x1080; writes benchmarks/results/frame.json."""
    from ..options import ArgumentParser
    from ..scene.demo import many_objects_scene
    from ..view import View
    from . import results_dir

    import ember

    ap = ArgumentParser(prog="bench_frame", description=main.__doc__.split(";")[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames, smaller size")
    ap.add_argument("--out", default=str(results_dir() / "frame.json"))
    args = ap.parse_args(argv)
    frames = 3 if args.quick else 10
    size = (320, 180) if args.quick else (1280, 720)
    results = {}
    # The demo scene as the README renders it, with every AOV read back.
    demo = bench_frame(ember.demo_scene(), width=size[0], height=size[1], frames=frames)
    print(format_report(demo, "demo scene"))
    results["demo"] = demo
    # Python's own cost: 1000 objects, 50 meshes, 20 materials, display only
    # (a real-time loop reads no AOVs back), still and with every object moving.
    for key, title, moving in (
        ("many_objects", "1000 objects / 50 meshes / 20 materials", None),
        (
            "moving_objects",
            "the same, every object moving every frame (one TransformGroup)",
            "group",
        ),
        ("moving_nodes", "the same, moved node by node", "nodes"),
    ):
        scene = many_objects_scene()
        res = bench_frame(
            scene,
            width=size[0],
            height=size[1],
            frames=5 * frames,
            view=View(aovs=()),
            step=None
            if moving is None
            else moving_objects(scene, per_node=moving == "nodes"),
        )
        print()
        print(format_report(res, title))
        results[key] = res
    # The local lights' shadow atlas at 16 shadowed lights, at 1920x1080 (the
    # size the issue states its cost at), in units of a copy pass.
    local = bench_local_shadows(
        width=320 if args.quick else 1920,
        height=180 if args.quick else 1080,
        frames=1 if args.quick else 3,
        runs=2 if args.quick else 5,
    )
    print()
    print(format_local_shadows(local))
    results["local_shadows"] = local
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # The results file is the benchmark's own output; it is replaced each run.
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nwrote {out}")
