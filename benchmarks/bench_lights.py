"""Many-light benchmark: GPU ms and transient memory of each rendering path
against the number of point lights in the demo scene.

    python benchmarks/bench_lights.py                  # every path, 1-4096 lights
    python benchmarks/bench_lights.py --paths forward  # a subset of the paths

Renders 1280x720, 5 frames after 2 warm-up frames per path and light count, and
writes benchmarks/results/lights.json and lights.png (the latest run; replaced
each time). The same sweep is ``ember bench lights``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ember.bench_lights import (
    DEFAULT_LIGHTS,
    bench_lights,
    format_report,
    parse_paths,
    write_chart,
    write_json,
)
from ember.view import PATHS

OUT = Path(__file__).resolve().parent / "results"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--paths",
        default=",".join(PATHS),
        help="comma-separated rendering paths (default: all six)",
    )
    ap.add_argument("--frames", type=int, default=5, help="measured frames (5)")
    args = ap.parse_args()
    res = bench_lights(
        paths=parse_paths(args.paths),
        lights=DEFAULT_LIGHTS,
        width=1280,
        height=720,
        frames=args.frames,
        warmup=2,
    )
    print(format_report(res))
    OUT.mkdir(parents=True, exist_ok=True)
    # The results are the benchmark's own outputs: each run replaces them.
    write_json(res, OUT / "lights.json")
    print(f"\nwrote {OUT / 'lights.json'}")
    if write_chart(res, OUT / "lights.png"):
        print(f"wrote {OUT / 'lights.png'}")


if __name__ == "__main__":
    main()
