"""Benchmarks: the frame, the many-light sweep, the post effects, AO,
anti-aliasing and fog, the tone
mapper contact sheet and the soak run (memory over many frames). Each module
has ``run_cli(argv)`` (``ember bench <name>``) and ``main()`` (``python
benchmarks/<script>.py``, which writes into
``benchmarks/results/`` of a checkout). Absolute times depend on the device:
compare figures measured in one run on one device.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from ..errors import InputError

__all__ = ["BENCHMARKS", "pyplot", "results_dir", "run_cli", "take_turns"]

#: ``ember bench`` names and their modules.
BENCHMARKS = {
    "aa": "ember.bench.aa",
    "ao": "ember.bench.ao",
    "fog": "ember.bench.fog",
    "frame": "ember.bench.frame",
    "lighting": "ember.bench.lighting",
    "lights": "ember.bench.lights",
    "post": "ember.bench.post",
    "soak": "ember.bench.soak",
    "tonemap-sheet": "ember.bench.tonemap_sheet",
}


def pyplot(path):
    """``matplotlib.pyplot`` on the file-only Agg backend, or None, after a
    logged note naming the chart ``path``, when matplotlib (the ``bench``
    extra) is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        import logging

        logging.getLogger("ember").warning(
            "matplotlib is not installed (pip install 'ember[bench]'): "
            "no chart written to %s",
            path,
        )
        return None
    return plt


def copy_pass_setup(name: str, doc: str, argv, *, frames: int):
    """What the copy-pass benchmarks (``ao``, ``aa``, ``fog``) share: their
    ``--quick`` and ``--out`` options, the results file (this benchmark's own,
    replaced each run), a renderer with GPU timestamps and the copy pass's
    GPU ms. Returns ``(args, out, size, frames, renderer, copy_ms)``."""
    import sys

    import ember

    from ..io import check_writable
    from ..options import ArgumentParser
    from .post import add_copy, synthetic_hdr, time_effect

    ap = ArgumentParser(prog=f"bench_{name}", description=doc.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="320x180, fewer frames")
    ap.add_argument("--out", default=str(results_dir() / f"{name}.json"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out == results_dir() / f"{name}.json":
        out.parent.mkdir(parents=True, exist_ok=True)
    check_writable(
        out, overwrite=True, what="results", suffixes=(".json",), flag="--out"
    )
    w, h = (320, 180) if args.quick else (1920, 1080)
    frames = 2 if args.quick else frames
    rc = ember.Renderer(w, h)
    if not rc.services.timer.enabled:
        sys.exit(f"bench_{name}: this adapter has no GPU timestamps")
    copy_ms, _ = time_effect(synthetic_hdr(w, h), add_copy, rc, frames)
    return args, out, (w, h), frames, rc, copy_ms


def take_turns(renderers: dict, scene, frames: int, *, warmup: int = 2):
    """Render ``scene`` with each of ``renderers`` (name -> renderer) in turn,
    frame by frame, so that they share the machine's state alike; yields
    ``(name, frame, wall_ms)`` for the frames after ``warmup`` rounds (the
    wall time of ``Renderer.render``, which waits for the GPU)."""
    import time

    for i in range(frames + warmup):
        for name, r in renderers.items():
            t0 = time.perf_counter()
            f = r.render(scene)
            dt = (time.perf_counter() - t0) * 1e3
            if i >= warmup:
                yield name, f, dt


def results_dir() -> Path:
    """``benchmarks/results`` of the checkout this package runs from, else
    ``./benchmarks/results``."""
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "benchmarks").is_dir() and (parent / "pyproject.toml").is_file():
            return parent / "benchmarks" / "results"
    return Path.cwd() / "benchmarks" / "results"


def run_cli(what: str, argv: list[str]) -> int:
    """Run benchmark ``what`` with ``argv``."""
    module = BENCHMARKS.get(what)
    if module is None:
        raise InputError(
            f"bench: unknown benchmark {what!r} (choose from {', '.join(BENCHMARKS)})"
        )
    mod = importlib.import_module(module)
    if hasattr(mod, "run_cli"):
        return mod.run_cli(argv)
    mod.main(argv)
    return 0
