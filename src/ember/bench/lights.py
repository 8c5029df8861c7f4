"""Many-light benchmark: frame cost of each rendering path against light count.

For each light count the demo courtyard is built with that many small point
lights of one fixed range (:func:`ember.demo_scene`, ``point_light_range``,
default 0.5 m) and rendered by every chosen
path at one size with no AOVs read back. A frame's cost is the sum of its
passes' GPU time (a pass without a GPU timestamp, such as a copy, counts its
CPU recording time); the figure kept is the median over the measured frames.
Memory is the frame graph's transient allocation per frame: pooled textures
plus pooled buffers after aliasing.

Absolute times depend on the device; compare figures from one run on one device.
On a software adapter (lavapipe) the "GPU" shares the CPU cores.
"""

from __future__ import annotations

import importlib
import json
import logging
import math
import statistics
import sys
from collections.abc import Sequence

from ..errors import EmberError, InputError
from ..view import PATHS, View

__all__ = [
    "DEFAULT_LIGHTS",
    "bench_lights",
    "format_report",
    "load_paths",
    "main_target_bytes_per_pixel",
    "parse_lights",
    "parse_paths",
    "run_cli",
    "targets",
    "write_chart",
    "write_json",
]

log = logging.getLogger("ember")

#: Light counts of the default sweep.
DEFAULT_LIGHTS = (1, 4, 16, 64, 256, 1024, 4096)
#: Range of every point light in the sweep, metres: small, so that the light
#: count, not each light's reach, sets the per-pixel work.
DEFAULT_LIGHT_RANGE = 0.5


def parse_paths(text: str) -> tuple[str, ...]:
    """``"forward,clustered"`` -> ``("forward", "clustered")``.

    Raises
    ------
    InputError
        Naming ``--paths`` when the list is empty or names an unknown path.
    """
    names: list[str] = []
    for raw in text.split(","):
        name = raw.strip()
        if not name:
            raise InputError(f"--paths {text!r}: empty path name in the list")
        if name not in PATHS:
            raise InputError(
                f"--paths: unknown rendering path {name!r} "
                f"(choose from {', '.join(PATHS)})"
            )
        if name not in names:
            names.append(name)
    return tuple(names)


def parse_lights(text: str) -> tuple[int, ...]:
    """``"16,1024"`` -> ``(16, 1024)``, sorted and without repeats.

    Raises
    ------
    InputError
        Naming ``--lights`` for an empty list, a non-integer or a negative count.
    """
    counts: set[int] = set()
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            raise InputError(f"--lights {text!r}: empty light count in the list")
        digits = item[1:] if item[0] in "+-" else item
        if not (digits.isascii() and digits.isdecimal()):
            raise InputError(f"--lights: {item!r} is not an integer light count")
        n = int(item)
        if n < 0:
            raise InputError(f"--lights: light counts must be >= 0, got {n}")
        counts.add(n)
    return tuple(sorted(counts))


def load_paths(paths: Sequence[str]) -> dict:
    """Import the module of each rendering path, refusing any that fails.

    Returns
    -------
    dict
        ``{name: module}`` in the order given.

    Raises
    ------
    InputError
        For a name that is not in :data:`ember.view.PATHS`.
    EmberError
        For a known path whose module ``ember.paths.<name>`` does not import:
        a benchmark that left it out would look complete when it is not.
    """
    modules = {}
    for name in paths:
        if name not in PATHS:
            raise InputError(
                f"--paths: unknown rendering path {name!r} "
                f"(choose from {', '.join(PATHS)})"
            )
        try:
            modules[name] = importlib.import_module(f"ember.paths.{name}")
        except Exception as exc:
            raise EmberError(
                f"rendering path {name!r}: module ember.paths.{name} failed to "
                f"import ({type(exc).__name__}: {exc})"
            ) from exc
    return modules


def main_target_bytes_per_pixel(name: str, module, *, ctx, scene) -> float | None:
    """Bytes per pixel of a path's main render targets, or None when the path
    does not publish the figure.

    Parameters
    ----------
    name
        The rendering path.
    module
        Its module: the deferred path's ``gbuffer_bytes_per_pixel(ctx)`` (the
        G-buffer on this device's formats) and the visibility path's
        ``visibility_bytes_per_pixel(scene)`` (the ID layout this scene needs)
        are read.
    ctx
        The GPU context the sweep ran on.
    scene
        A scene of the sweep.
    """
    if name == "deferred":
        fn, arg = getattr(module, "gbuffer_bytes_per_pixel", None), ctx
    elif name == "visibility":
        fn, arg = getattr(module, "visibility_bytes_per_pixel", None), scene
    else:
        return None
    return None if fn is None else float(fn(arg))


def _frame_ms(frame) -> float:
    return sum(
        p["cpu_ms"] if p["gpu_ms"] is None else p["gpu_ms"] for p in frame.passes
    )


def bench_lights(
    *,
    paths: Sequence[str] = PATHS,
    lights: Sequence[int] = DEFAULT_LIGHTS,
    width: int = 1280,
    height: int = 720,
    frames: int = 5,
    warmup: int = 2,
    progress: bool = True,
    light_range: float = DEFAULT_LIGHT_RANGE,
) -> dict:
    """Render the demo scene with each light count through each path.

    Parameters
    ----------
    paths
        Rendering paths, names from :data:`ember.view.PATHS`. Default all six.
    lights
        Point-light counts, each >= 0. Default :data:`DEFAULT_LIGHTS`.
    width, height
        Render size in pixels. Default 1280x720.
    frames
        Measured frames per path and light count, >= 1. Default 5.
    warmup
        Frames rendered first and not measured (pipeline compilation, pool
        fill), >= 0. Default 2.
    progress
        Show a progress bar when stderr is a terminal.
    light_range
        Range of every point light in metres, > 0. Default 0.5.

    Returns
    -------
    dict
        ``{"adapter", "size": [w, h], "results": [{"path", "lights", "gpu_ms",
        "bytes"}], "frames", "warmup", "timing", "bytes_per_pixel",
        "light_list_overflow", "targets"}``. ``gpu_ms`` is the median over
        frames of the frame's summed pass times; ``bytes`` the transient
        texture plus buffer bytes the frame graph allocated. ``timing`` is
        ``"gpu"`` when passes carried GPU timestamps, else ``"cpu"``.
        ``bytes_per_pixel`` maps paths to their main targets' bytes per pixel
        where they publish it; ``light_list_overflow`` maps ``path`` to
        ``{lights: count}`` where light lists overflowed.

    Raises
    ------
    InputError
        For bad arguments.
    EmberError
        When a path's module does not import or a frame fails (naming the path
        and the light count).
    """
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise InputError(f"--frames must be >= 1, got {frames!r}")
    if isinstance(warmup, bool) or not isinstance(warmup, int) or warmup < 0:
        raise InputError(f"--warmup must be >= 0, got {warmup!r}")
    if isinstance(paths, str):
        paths = parse_paths(paths)
    if not paths:
        raise InputError("--paths: no rendering path given")
    if not lights:
        raise InputError("--lights: no light count given")
    for n in lights:
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise InputError(f"--lights: light counts must be integers >= 0, got {n!r}")
    modules = load_paths(paths)

    from tqdm import tqdm

    import ember

    from ..renderer import Renderer

    views = {p: View(path=p, aovs=()) for p in paths}
    renderers = {p: Renderer(width, height, views[p]) for p in paths}
    bar = tqdm(
        total=len(lights) * len(paths) * (warmup + frames),
        desc="lights",
        unit="frame",
        disable=not progress or not sys.stderr.isatty(),
        leave=False,
    )
    results = []
    overflow: dict[str, dict[str, int]] = {}
    timed = False
    adapter = None
    try:
        for n in lights:
            scene = ember.demo_scene(point_lights=n, point_light_range=light_range)
            for p in paths:
                bar.set_description(f"{p} {n} lights")
                totals = []
                frame = None
                worst = 0
                try:
                    for i in range(warmup + frames):
                        frame = renderers[p].render(scene)
                        bar.update(1)
                        if i < warmup:
                            continue
                        totals.append(_frame_ms(frame))
                        timed = timed or any(
                            q["gpu_ms"] is not None for q in frame.passes
                        )
                        worst = max(worst, frame.stats.get("light_list_overflow", 0))
                except InputError:
                    raise
                except Exception as exc:
                    raise EmberError(
                        f"bench lights: path {p!r} with {n} lights failed "
                        f"({type(exc).__name__}: {exc})"
                    ) from exc
                assert frame is not None
                adapter = frame.adapter
                g = frame.graph
                results.append(
                    {
                        "path": p,
                        "lights": int(n),
                        "gpu_ms": float(statistics.median(totals)),
                        "bytes": int(
                            g["bytes_allocated"] + g["buffer_bytes_allocated"]
                        ),
                    }
                )
                if worst:
                    overflow.setdefault(p, {})[str(n)] = int(worst)
    finally:
        bar.close()
    bpp = {}
    for p, module in modules.items():
        value = main_target_bytes_per_pixel(
            p, module, ctx=renderers[p].ctx, scene=scene
        )
        if value is not None:
            bpp[p] = value
    res = {
        "adapter": adapter,
        "size": [int(width), int(height)],
        "results": results,
        "frames": frames,
        "light_range_m": light_range,
        "warmup": warmup,
        "timing": "gpu" if timed else "cpu",
        "bytes_per_pixel": bpp,
        "light_list_overflow": overflow,
    }
    res["targets"] = targets(res)
    return res


def _ms(res: dict, path: str, n: int) -> float | None:
    for r in res["results"]:
        if r["path"] == path and r["lights"] == n:
            return r["gpu_ms"]
    return None


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or b <= 0 or not math.isfinite(a / b):
        return None
    return a / b


def targets(res: dict) -> dict:
    """The three target ratios of the sweep (None where not measured).

    Returns
    -------
    dict
        ``clustered_vs_forward_1024``: clustered over forward GPU ms at 1024
        lights; ``clustered_4096_vs_16``: clustered GPU ms at 4096 over 16
        lights; ``visibility_vs_deferred_bytes_per_pixel``: the visibility
        buffer's bytes per pixel over the G-buffer's.
    """
    bpp = res.get("bytes_per_pixel", {})
    return {
        "clustered_vs_forward_1024": _ratio(
            _ms(res, "clustered", 1024), _ms(res, "forward", 1024)
        ),
        "clustered_4096_vs_16": _ratio(
            _ms(res, "clustered", 4096), _ms(res, "clustered", 16)
        ),
        "visibility_vs_deferred_bytes_per_pixel": _ratio(
            bpp.get("visibility"), bpp.get("deferred")
        ),
    }


_TARGET_LABELS = {
    "clustered_vs_forward_1024": (
        "clustered / forward GPU ms at 1024 lights",
        "needs clustered and forward at 1024 lights",
    ),
    "clustered_4096_vs_16": (
        "clustered GPU ms, 4096 / 16 lights",
        "needs clustered at 16 and 4096 lights",
    ),
    "visibility_vs_deferred_bytes_per_pixel": (
        "visibility / deferred bytes per pixel",
        "needs the visibility and deferred paths",
    ),
}


def format_report(res: dict) -> str:
    """Text tables of a :func:`bench_lights` result: GPU ms per light count and
    path, transient memory per path, and the target ratios."""
    w, h = res["size"]
    paths: list[str] = []
    counts: list[int] = []
    for r in res["results"]:
        if r["path"] not in paths:
            paths.append(r["path"])
        if r["lights"] not in counts:
            counts.append(r["lights"])
    counts.sort()
    unit = "GPU ms" if res.get("timing", "gpu") == "gpu" else "CPU ms"
    frames = res.get("frames")
    warm = res.get("warmup")
    how = f"median of {frames} frames after {warm} warm-up" if frames else "median"
    col = max(12, *(len(p) + 2 for p in paths))
    lines = [
        f"Many lights at {w}x{h} on {res['adapter']}: {unit} per frame ({how})",
        f"  {'lights':>8}" + "".join(f"{p:>{col}}" for p in paths),
    ]
    for n in counts:
        cells = []
        for p in paths:
            v = _ms(res, p, n)
            cells.append(f"{'-' if v is None else f'{v:.2f}':>{col}}")
        lines.append(f"  {n:>8}" + "".join(cells))
    pixels = w * h
    bpp = res.get("bytes_per_pixel", {})
    lines += [
        "",
        "Memory per frame (transient textures + buffers after aliasing; main "
        "targets as the path reports them)",
        f"  {'path':<14}{'main B/px':>11}{'transient MB':>15}{'transient B/px':>16}",
    ]
    for p in paths:
        sizes = [r["bytes"] for r in res["results"] if r["path"] == p]
        most = max(sizes)
        span = f"{min(sizes) / 1e6:.1f}-{most / 1e6:.1f}"
        if min(sizes) == most:
            span = f"{most / 1e6:.1f}"
        main = "-" if p not in bpp else f"{bpp[p]:g}"
        lines.append(f"  {p:<14}{main:>11}{span:>15}{most / pixels:>16.1f}")
    overflow = res.get("light_list_overflow") or {}
    for p, per in overflow.items():
        worst = ", ".join(f"{n} lights: {k}" for n, k in per.items())
        lines.append(f"  light-list overflow in {p}: {worst} (light references lost)")
    lines += ["", "Targets"]
    tg = res.get("targets") or targets(res)
    for key, (label, missing) in _TARGET_LABELS.items():
        v = tg.get(key)
        text = f"n/a ({missing})" if v is None else f"{v:.3f}"
        lines.append(f"  {label:<44}{text}")
    return "\n".join(lines)


def write_json(res: dict, path) -> None:
    """Write ``res`` as indented JSON, replacing the file atomically."""
    from ..io import write_atomic

    write_atomic(path, json.dumps(res, indent=2) + "\n")


def write_chart(res: dict, path) -> bool:
    """Plot GPU ms against light count, log-log, one line per path, as a PNG.

    Light counts of 0 have no place on a log axis and are left out of the
    chart (they stay in the JSON).

    Returns
    -------
    bool
        False, after logging a note, when matplotlib (the ``bench`` extra) is
        not installed; True when the chart was written.
    """
    from . import pyplot

    plt = pyplot(path)
    if plt is None:
        return False
    from matplotlib.ticker import FuncFormatter

    w, h = res["size"]
    fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=120)
    try:
        paths: list[str] = []
        for r in res["results"]:
            if r["path"] not in paths:
                paths.append(r["path"])
        for p in paths:
            pts = sorted(
                (r["lights"], r["gpu_ms"])
                for r in res["results"]
                if r["path"] == p and r["lights"] > 0 and r["gpu_ms"] > 0
            )
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(xs, ys, marker="o", label=p)
        ax.set_xscale("log")
        ax.set_yscale("log")
        # Plain numbers rather than powers of ten: the range is a few decades.
        plain = FuncFormatter(lambda v, _: f"{v:g}")
        ax.xaxis.set_major_formatter(plain)
        ax.yaxis.set_major_formatter(plain)
        lo, hi = ax.get_ylim()
        if hi < 10.0 * lo:  # less than a decade: label the minor ticks too
            ax.yaxis.set_minor_formatter(plain)
        unit = "GPU ms" if res.get("timing", "gpu") == "gpu" else "CPU ms"
        ax.set_xlabel("point lights")
        ax.set_ylabel(f"{unit} per frame")
        ax.set_title(f"Many lights, {w}x{h}, {res['adapter']}", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        if paths:
            ax.legend()
        fig.tight_layout()
        from ..io import atomic_path

        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
    return True


def _parser():
    from ..options import ArgumentParser

    p = ArgumentParser(
        prog="ember bench lights",
        description="GPU ms and transient memory of each rendering path "
        "against the number of point lights in the demo scene",
    )
    p.add_argument(
        "--paths",
        default=",".join(PATHS),
        help=f"comma-separated rendering paths (default: {','.join(PATHS)})",
    )
    p.add_argument(
        "--lights",
        default=",".join(str(n) for n in DEFAULT_LIGHTS),
        help="comma-separated point-light counts (default: "
        f"{','.join(str(n) for n in DEFAULT_LIGHTS)})",
    )
    p.add_argument("--size", default="1280x720", help="WIDTHxHEIGHT (default 1280x720)")
    p.add_argument(
        "--frames", type=int, default=5, help="measured frames per point (default 5)"
    )
    p.add_argument(
        "--warmup", type=int, default=2, help="unmeasured frames first (default 2)"
    )
    p.add_argument(
        "--light-range",
        type=float,
        default=DEFAULT_LIGHT_RANGE,
        help=f"range of every point light in metres (default {DEFAULT_LIGHT_RANGE})",
    )
    p.add_argument("--json", metavar="PATH", help="write the results as JSON")
    p.add_argument(
        "--chart", metavar="PATH", help="write a PNG chart (needs matplotlib)"
    )
    p.add_argument(
        "--force", action="store_true", help="overwrite existing JSON/PNG files"
    )
    return p


def run_cli(argv: list[str]) -> int:
    """``ember bench lights [--paths P,..] [--lights N,..] [--size WxH]
    [--frames N] [--warmup N] [--json PATH] [--chart PATH] [--force]``."""
    from ..options import parse_size
    from ..io import check_outputs

    args = _parser().parse_args(argv)
    paths = parse_paths(args.paths)
    lights = parse_lights(args.lights)
    w, h = parse_size(args.size)
    if args.frames < 1:
        raise InputError(f"--frames must be >= 1, got {args.frames}")
    if args.warmup < 0:
        raise InputError(f"--warmup must be >= 0, got {args.warmup}")
    if not args.light_range > 0 or not math.isfinite(args.light_range):
        raise InputError(f"--light-range must be > 0 metres, got {args.light_range}")
    check_outputs(
        {
            "--json": (args.json, "benchmark JSON", (".json",)),
            "--chart": (args.chart, "chart", (".png",)),
        },
        overwrite=args.force,
    )
    res = bench_lights(
        paths=paths,
        lights=lights,
        width=w,
        height=h,
        frames=args.frames,
        warmup=args.warmup,
        light_range=args.light_range,
    )
    print(format_report(res))
    if args.json:
        write_json(res, args.json)
        print(f"wrote {args.json}")
    if args.chart and write_chart(res, args.chart):
        print(f"wrote {args.chart}")
    return 0


def main(argv: list[str] | None = None) -> None:
    """``python benchmarks/bench_lights.py``: every path from 1 to 4,096 lights
    at 1280x720; writes benchmarks/results/lights.json and lights.png."""
    from ..options import ArgumentParser
    from . import results_dir

    ap = ArgumentParser(prog="bench_lights", description=main.__doc__.split(";")[0])
    ap.add_argument(
        "--paths",
        default=",".join(PATHS),
        help="comma-separated rendering paths (default: all six)",
    )
    ap.add_argument("--frames", type=int, default=5, help="measured frames (5)")
    args = ap.parse_args(argv)
    res = bench_lights(
        paths=parse_paths(args.paths),
        lights=DEFAULT_LIGHTS,
        width=1280,
        height=720,
        frames=args.frames,
        warmup=2,
    )
    print(format_report(res))
    out = results_dir()
    out.mkdir(parents=True, exist_ok=True)
    # The results are the benchmark's own outputs: each run replaces them.
    write_json(res, out / "lights.json")
    print(f"\nwrote {out / 'lights.json'}")
    if write_chart(res, out / "lights.png"):
        print(f"wrote {out / 'lights.png'}")
