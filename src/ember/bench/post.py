"""Post-processing benchmark: GPU cost of bloom, auto exposure, tone mapping
and grading in units of a full-screen copy.

    ember bench post            # 1920x1080, synthetic + demo frame
    ember bench post --quick    # 320x180 smoke run (or python benchmarks/bench_post.py)

Each effect runs on the same HDR image with GPU timestamps; its cost is the sum
of its passes' GPU milliseconds (median over the timed runs, after a warm-up run
that compiles the pipelines), printed as a multiple of a pass that copies one
rgba16float texture to another. On lavapipe the timestamps of compute passes
land unreliably (their work shows up in the next render pass), so the wall
time of the whole submission, less that of the same upload and readback with
no pass, is reported beside it as a second measure. Writes
benchmarks/results/post.json.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from ..effects.bloom import Bloom, add_bloom
from ..effects.exposure import AutoExposure, add_auto_exposure
from ..effects.grading import Grading, Lut3D, add_grading
from ..effects.image import run_on_image
from ..effects.tonemap import Tonemap, add_tonemap
from ..frame.passes import add_fullscreen_pass, fullscreen_pipeline
from ..gpu.shaders import compose
from ..graph import TextureDesc

__all__ = ["EFFECTS", "add_copy", "main", "synthetic_hdr", "time_effect"]

_COPY_WGSL = """
#include <common/fullscreen.wgsl>
@group(0) @binding(0) var src: texture_2d<f32>;
@fragment
fn fs_copy(in: FullscreenOut) -> @location(0) vec4f {
    return textureLoad(src, vec2i(in.position.xy), 0);
}
"""


def add_copy(f, src, fmt: str = "rgba16float"):
    """The unit of cost: a full-screen pass copying ``src`` to a new texture of
    its size (``rgba16float`` to ``rgba16float``)."""
    d = f.desc(src)
    return add_fullscreen_pass(
        f,
        "copy",
        pipeline=lambda: fullscreen_pipeline(
            f,
            (fmt,),
            code=lambda: compose(_COPY_WGSL, origin="bench-copy"),
            label="bench-copy",
            entry="fs_copy",
            targets=[fmt],
        ),
        output=TextureDesc(width=d.width, height=d.height, format=fmt),
        bindings={0: src},
    )


def synthetic_hdr(w: int, h: int) -> np.ndarray:
    """Smooth gradients, a few bright discs up to 500 and sparse fireflies."""
    rng = np.random.default_rng(7)
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    img = np.stack([x / w, y / h, 0.5 * (1 - x / w)], -1) * 0.8
    for _ in range(12):
        cx, cy, r = rng.random() * w, rng.random() * h, 3 + rng.random() * 0.02 * w
        disc = (x - cx) ** 2 + (y - cy) ** 2 < r * r
        img[disc] = rng.random(3) * 500.0
    flies = rng.integers(0, w * h, 40)
    img.reshape(-1, 3)[flies] = 2000.0
    return img.astype(np.float32)


def time_effect(image, build, rc, runs: int) -> tuple[float, float]:
    """Median GPU-timestamp sum and median wall time of ``run_on_image``."""
    totals, walls = [], []
    for i in range(runs + 1):
        t0 = time.perf_counter()
        _, times = run_on_image(
            image,
            build,
            rc=rc,
            input_format="rgba16float",
            output_format="rgba16float",
            timer=True,
        )
        wall = (time.perf_counter() - t0) * 1e3
        if i:  # the first run compiles pipelines
            totals.append(
                sum(v for k, v in times.items() if not k.startswith("readback"))
            )
            walls.append(wall)
    return float(np.median(totals)), float(np.median(walls))


def _bloom(settings):
    return lambda f, src: add_bloom(f, src, settings)


def _tonemap(operator):
    return lambda f, src: add_tonemap(
        f, src, Tonemap(operator=operator, format="rgba16float")
    )


def _auto_exposure(f, src):
    add_auto_exposure(f, src, AutoExposure())
    return src


def _grading(f, src):
    return add_grading(f, src, _IDENTITY, Grading(), output_format="rgba16float")


_IDENTITY = Lut3D.identity(33)

EFFECTS = {
    "bloom_pyramid": _bloom(Bloom()),
    "bloom_pyramid_natural": _bloom(Bloom.NATURAL),
    "bloom_gaussian_sigma6_half": _bloom(Bloom.SOFT_GAUSSIAN),
    "bloom_fft_airy63_half": _bloom(Bloom.AIRY),
    "bloom_fft_airy63_quarter": _bloom(
        Bloom(method="fft", intensity=0.5, knee=0.2, resolution_scale=4)
    ),
    "auto_exposure_histogram": _auto_exposure,
    "display_transform_aces_hill": _tonemap("aces_hill"),
    "display_transform_aces": _tonemap("aces"),
    "display_transform_agx": _tonemap("agx"),
    "grading_lut33_acescct_tetrahedral": _grading,
}


def bench_image(name: str, image: np.ndarray, runs: int, bar) -> dict:
    import ember

    h, w = image.shape[:2]
    rc = ember.Renderer(w, h)
    if not rc.services.timer.enabled:
        sys.exit("bench_post: this adapter has no GPU timestamps")
    # Wall time of the same upload + readback with no pass in between: what
    # the wall-clock costs below are measured from.
    _, base_wall = time_effect(image, lambda f, src: src, rc, runs)
    copy_gpu, copy_wall = time_effect(image, add_copy, rc, runs)
    copy_wall -= base_wall
    result = {"copy_gpu_ms": copy_gpu, "copy_wall_ms": copy_wall}
    bar.update(1)
    for key, build in EFFECTS.items():
        gpu, wall = time_effect(image, build, rc, runs)
        wall -= base_wall
        result[key] = {
            "gpu_ms": gpu,
            "x_copy": gpu / copy_gpu,
            "wall_ms": wall,
            "wall_x_copy": wall / copy_wall,
        }
        bar.update(1)
    print(
        f"\n{name} ({w}x{h}, {rc.ctx.name}): copy pass {copy_gpu:.2f} ms GPU, "
        f"{copy_wall:.2f} ms wall"
    )
    print(
        f"  {'effect':28s} {'GPU ms':>9s} {'x copy':>7s} {'wall ms':>9s} {'x copy':>7s}"
    )
    for key in EFFECTS:
        r = result[key]
        print(
            f"  {key:28s} {r['gpu_ms']:9.2f} {r['x_copy']:7.2f} "
            f"{r['wall_ms']:9.2f} {r['wall_x_copy']:7.2f}"
        )
    return {"size": [w, h], **result}


def main(argv: list[str] | None = None) -> None:
    """``ember bench post`` / ``python benchmarks/bench_post.py``."""
    import json
    from pathlib import Path

    from tqdm import tqdm

    import ember

    from ..options import ArgumentParser
    from . import results_dir

    ap = ArgumentParser(prog="bench_post", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="320x180, fewer runs")
    ap.add_argument("--no-demo", action="store_true", help="skip the demo frame")
    ap.add_argument("--out", default=str(results_dir() / "post.json"))
    args = ap.parse_args(argv)
    from ..io import check_writable, write_atomic

    out = Path(args.out)
    if out == results_dir() / "post.json":
        out.parent.mkdir(parents=True, exist_ok=True)
    # The results file is this benchmark's own: replaced each run.
    check_writable(
        out, overwrite=True, what="results", suffixes=(".json",), flag="--out"
    )
    w, h = (320, 180) if args.quick else (1920, 1080)
    runs = 2 if args.quick else 5
    images = {"synthetic": synthetic_hdr(w, h)}
    if not args.no_demo:
        view = ember.View(aovs=("hdr",))
        images["demo_scene"] = ember.Renderer(w, h, view).render(ember.demo_scene()).hdr
    bar = tqdm(
        total=len(images) * (len(EFFECTS) + 1),
        desc="bench_post",
        disable=not sys.stderr.isatty(),
    )
    results = {}
    for name, image in images.items():
        results[name] = bench_image(name, image, runs, bar)
    bar.close()
    results["adapter"] = ember.Renderer(8, 8).ctx.name
    write_atomic(out, json.dumps(results, indent=2) + "\n")
    print(f"\nwrote {out}")
