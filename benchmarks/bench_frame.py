"""Frame benchmark: per-pass GPU ms and CPU ms, and Python's cost per frame.

    python benchmarks/bench_frame.py          # demo scene and the 1000-object scene
    python benchmarks/bench_frame.py --quick  # smaller, for a smoke run

Writes benchmarks/results/frame.json (the latest run) and prints tables.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import ember
from ember.bench import bench_frame, format_report
from ember.scene.demo import many_objects_scene
from ember.view import View

OUT = Path(__file__).resolve().parent / "results"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames, smaller size")
    ap.add_argument("--out", default=str(OUT / "frame.json"))
    args = ap.parse_args()
    frames = 3 if args.quick else 10
    size = (320, 180) if args.quick else (1280, 720)
    results = {}
    # The demo scene as the README renders it, with every AOV read back.
    demo = bench_frame(ember.demo_scene(), width=size[0], height=size[1], frames=frames)
    print(format_report(demo, "demo scene"))
    results["demo"] = demo
    # Python's own cost: 1000 objects, 50 meshes, 20 materials, display only
    # (a real-time loop reads no AOVs back).
    many = bench_frame(
        many_objects_scene(),
        width=size[0],
        height=size[1],
        frames=5 * frames,
        view=View(aovs=()),
    )
    print()
    print(format_report(many, "1000 objects / 50 meshes / 20 materials"))
    results["many_objects"] = many
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    # The results file is the benchmark's own output; it is replaced each run.
    out.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nwrote {out}")


if __name__ == "__main__":
    main()
