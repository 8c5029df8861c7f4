"""Soak run: resident memory and frame time over many frames of one renderer
(``ember bench soak``, ``python benchmarks/soak.py``).

Every effect and every rendering path is on: each phase of ``phase_frames``
frames renders one path (all six in turn) with bloom, exposure, a LUT, a tone
map, every user-pass effect, and every AOV or the GPU timestamps; the settings
change from one phase to the next. The camera goes round the scene and one
object moves, a step a frame round a closed loop of :data:`LOOP_FRAMES`
frames, so every frame's uniforms, shadow fit and motion vectors differ from
the last. The scene is the demo with 16 point lights and a shadowed spot and
point light, so the sun's map and the local lights' atlas are drawn every
frame.

The warm-up renders every phase round the whole loop first, so that
pipelines, pooled textures, LUTs and what the driver compiles for each view
exist before the measured frames; after it, a renderer that reuses what it
made keeps a flat resident set. The resident set is the operating system's
figure (``/proc/self/statm``, or psutil where there is no ``/proc``), so
memory held below Python and wgpu (the driver, mapped buffers) counts too.
The slope is the least-squares fit of the lowest resident set of each loop
against the frame number, over the measured frames.

    ember bench soak                      # 1000 frames at 64x36, PNG + JSON
    ember bench soak --frames 300 --size 48x27
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import InputError

log = logging.getLogger("ember")

__all__ = [
    "SoakResult",
    "main",
    "resident_bytes",
    "run_cli",
    "soak",
    "soak_views",
    "write_chart",
]

#: Camera positions of the loop the camera goes round, one per frame.
LOOP_FRAMES = 6


def resident_bytes() -> int:
    """The process's resident set in bytes, as the operating system counts it."""
    try:
        with open("/proc/self/statm", encoding="ascii") as fh:
            pages = int(fh.read().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        pass
    try:
        import psutil
    except ImportError:
        raise InputError(
            "soak: cannot read the resident set (no /proc/self/statm here; "
            "install psutil)"
        ) from None
    return int(psutil.Process().memory_info().rss)


def _lut(i: int):
    from ..effects.grading import Grade, bake

    grade = Grade(
        temperature=5200.0 + 900.0 * i,
        saturation=0.7 + 0.1 * i,
        contrast=1.0 + 0.05 * i,
    )
    return bake(grade, size=17, space="display" if i % 2 else "acescct")


def soak_views() -> list:
    """One :class:`~ember.View` per phase: every path in turn, every effect on,
    settings different in each (every AOV in half of them, GPU timestamps in
    the other half, the procedural sky's image-based lighting in every other
    one, a screen-space AO method and a fog in each)."""
    from ..effects.bloom import Bloom
    from ..effects.cas import ContrastAdaptiveSharpening
    from ..effects.chromatic_aberration import ChromaticAberration
    from ..effects.depth_of_field import DepthOfField
    from ..effects.exposure import AutoExposure, Exposure
    from ..effects.film_grain import FilmGrain
    from ..effects.fog import DepthFog, FogVolume, HeightFog, VolumetricFog
    from ..effects.grading import Grading
    from ..effects.outline import Outline
    from ..effects.pixelate import Pixelate
    from ..effects.vignette import Vignette
    from ..ao import Gtao, Hbao, Rtao, SsaoPlus, Vbao
    from ..environment.settings import Environment
    from ..view import AOVS, PATHS, Shadows, View

    # the AO methods, one a phase (one a path), at full or half resolution,
    # with and without a history (SSAO is SSAO+'s shader without its
    # hemisphere)
    aos = (
        Gtao(bent_normals=True),
        Rtao(rays=1, resolution="half"),
        Gtao(resolution="half", temporal=True),
        SsaoPlus(samples=8),
        Vbao(resolution="half"),
        Hbao(attenuation=True),
    )

    blooms = (
        Bloom.NATURAL,
        Bloom.OLD_SCHOOL,
        Bloom.SOFT_GAUSSIAN,
        dataclasses.replace(Bloom.AIRY, kernel_size=15),
        Bloom(method="gaussian", blur_sigma=2.0, energy_conserving=True),
        Bloom(levels=3, karis_average=False, threshold=0.5),
    )
    # the fogs, one a phase: froxels with a noisy volume and with no history,
    # both kinds of depth fog and height fog with and without a second layer
    fogs = (
        VolumetricFog(grid=(40, 23, 16), volumes=(FogVolume(noise=0.5),)),
        HeightFog(second_density=0.01, sun_scattering=0.2),
        DepthFog(mode="linear", start=2.0, end=40.0),
        VolumetricFog(grid=(32, 18, 24), temporal=False, anisotropy=-0.2),
        HeightFog(color=(0.4, 0.5, 0.6), max_opacity=0.8, cutoff=150.0),
        DepthFog(mode="exp2", density=0.03),
    )
    tonemaps = ("aces_hill", "agx", "hable", "reinhard_extended", "pbr_neutral", "aces")
    views = []
    for i, path in enumerate(PATHS):
        exposure = (
            {"auto_exposure": AutoExposure(speed_up=2.0 + i)}
            if i % 2 == 0
            else {"camera_exposure": Exposure(ev100=-1.0 + 0.3 * i)}
        )
        views.append(
            View(
                path=path,
                # Every AOV's read-back, or the GPU timestamps' (each costs
                # about a third of a frame here): each path gets one of them.
                aovs=AOVS if i % 2 == 0 else (),
                gpu_timing=i % 2 == 1,
                exposure=0.2 * i - 0.5,
                # Image-based lighting from the procedural sky in every other
                # phase (its own shading variant), the hemisphere in the rest.
                environment=Environment(size=32) if i % 2 else None,
                # 1-4 sun cascades, PCSS in two phases.
                shadows=Shadows(
                    resolution=256,
                    pcf_radius=0.5 * (i % 3),
                    atlas_size=512,
                    cascades=1 + i % 4,
                    pcss=i % 3 == 2,
                    pcf_kernel=5 if i % 3 == 2 else 3,
                ),
                tonemap=tonemaps[i % len(tonemaps)],
                bloom=blooms[i % len(blooms)],
                ao=aos[i % len(aos)],
                fog=fogs[i % len(fogs)],
                lut=_lut(i),
                grading=Grading(
                    space="display" if i % 2 else "acescct",
                    interpolation="trilinear" if i % 3 == 1 else "tetrahedral",
                    strength=1.0 - 0.1 * i,
                ),
                passes=(
                    ChromaticAberration(strength=0.002 + 0.001 * i),
                    DepthOfField(focus_distance=2.0 + i, f_number=2.0 + i),
                    ContrastAdaptiveSharpening(sharpness=0.2 + 0.1 * i),
                    Outline(thickness=1 + i % 2, depth_threshold=0.1 + 0.02 * i),
                    Pixelate(block=1 + i % 3, levels=4 + i),
                    FilmGrain(intensity=0.02 + 0.005 * i, animated=True),
                    Vignette(strength=0.2 + 0.05 * i),
                ),
                **exposure,
            )
        )
    return views


@dataclasses.dataclass
class SoakResult:
    """What :func:`soak` measured.

    Attributes
    ----------
    resident_mb
        Resident set after each measured frame, MiB.
    frame_ms
        Wall time of each measured frame (render call to its read-back), ms.
    phases
        Index of each measured frame's phase (into :func:`soak_views`).
    warmup_frames
        Frames rendered before the measured ones.
    seconds
        Wall time of the whole run, warm-up included.
    """

    size: tuple[int, int]
    resident_mb: list[float]
    frame_ms: list[float]
    phases: list[int]
    warmup_frames: int
    seconds: float

    @property
    def slope_kb_per_frame(self) -> float:
        """Least-squares slope, KiB per frame, of the lowest resident set of
        each loop of :data:`LOOP_FRAMES` measured frames against its frame.

        The resident set swings by 1 to 2 MiB from one frame to the next
        (allocations that come and go within a frame's read-backs); the
        lowest reading of each loop leaves those out, while memory that is
        kept raises every later loop's lowest reading just the same.
        """
        x, lowest = self.lowest_per_loop()
        return float(np.polyfit(x, lowest * 1024.0, 1)[0])

    def lowest_per_loop(self) -> tuple[np.ndarray, np.ndarray]:
        """``(frame, MiB)``: the first frame of each loop and the lowest
        resident set over it (each frame alone when there are under two
        loops)."""
        y = np.asarray(self.resident_mb, np.float64)
        b = LOOP_FRAMES if len(y) >= 2 * LOOP_FRAMES else 1
        n = len(y) // b * b
        return np.arange(0, n, b, dtype=np.float64), y[:n].reshape(-1, b).min(1)

    @property
    def growth_mb(self) -> float:
        """Resident set after the last measured frame minus after the first."""
        return self.resident_mb[-1] - self.resident_mb[0]

    def as_dict(self) -> dict:
        ms = sorted(self.frame_ms)
        return {
            "size": list(self.size),
            "frames": len(self.frame_ms),
            "warmup_frames": self.warmup_frames,
            "seconds": round(self.seconds, 2),
            "slope_kb_per_frame": round(self.slope_kb_per_frame, 2),
            "growth_mb": round(self.growth_mb, 2),
            "resident_mb_first": round(self.resident_mb[0], 2),
            "resident_mb_last": round(self.resident_mb[-1], 2),
            "frame_ms_median": round(ms[len(ms) // 2], 2),
            "frame_ms_p95": round(ms[min(len(ms) - 1, int(0.95 * len(ms)))], 2),
            "resident_mb": [round(v, 3) for v in self.resident_mb],
            "frame_ms": [round(v, 2) for v in self.frame_ms],
            "phases": self.phases,
        }

    def summary(self) -> str:
        d = self.as_dict()
        w, h = self.size
        return (
            f"soak {w}x{h}: {d['frames']} frames after {self.warmup_frames} warm-up, "
            f"resident {d['resident_mb_first']:.1f} -> {d['resident_mb_last']:.1f} "
            f"MiB, slope {d['slope_kb_per_frame']:.2f} KiB/frame; frame "
            f"{d['frame_ms_median']:.1f} ms median, {d['frame_ms_p95']:.1f} ms p95; "
            f"{d['seconds']:.1f} s in all"
        )


def _motion(scene, yfov: float = 0.8) -> Callable[[int], object]:
    """``move(i)``: frame ``i``'s camera (a :class:`~ember.renderer.CameraSpec`),
    with the scene's first mesh node moved, on a loop of :data:`LOOP_FRAMES`.

    The camera goes round the scene's centre, a little above, one step a
    frame, and the node along a small circle; both come back to where they
    were every :data:`LOOP_FRAMES` frames, so that a warm-up can show the
    driver every view the measured frames show (what lavapipe compiles or
    allocates depends on the view: clipped triangles, say, appear at some
    angles only; before the loop was closed, such first visits made one-off
    steps of 5 to 8 MiB in the first orbit).
    """
    from ..paths.common import look_at
    from ..renderer import CameraSpec
    from ..scene.model import Camera

    lo, hi = scene.bounds()
    center = 0.5 * (lo + hi)
    radius = max(float(0.5 * np.linalg.norm(hi - lo)), 1e-3)
    dist = radius / math.sin(yfov / 2) * 1.05
    cam = Camera(yfov=yfov, znear=max(dist - radius, 1e-3) * 0.5, name="soak")
    node = next(n for n in scene.nodes if n.mesh is not None)
    base = np.asarray(node.translation, np.float64)

    def move(i: int):
        a = 2.0 * math.pi * (i % LOOP_FRAMES) / LOOP_FRAMES
        node.translation = tuple(base + 0.05 * np.array([math.cos(a), 0, math.sin(a)]))
        eye = center + dist * np.array([math.sin(a), 0.35, math.cos(a)])
        return CameraSpec(look_at(eye, center), cam, "soak")

    return move


def _soak_scene():
    """The demo with 16 point lights, plus a shadowed spot and point light so
    that the local-light atlas is drawn every frame too."""
    import ember

    from ..scene.model import Light, Node
    from ..scene.shapes import look_at_rotation

    scene = ember.demo_scene(point_lights=16)
    for kind, pos in (("spot", (-2.0, 5.0, 4.0)), ("point", (2.0, 3.0, 2.0))):
        light = Light(kind=kind, intensity=80.0, range=10.0, name=f"soak_{kind}")
        rot = look_at_rotation(pos, (0.0, 0.0, 0.0))
        scene.add(Node(name=light.name, translation=pos, rotation=rot, light=light))
    return scene


def soak(
    frames: int = 300,
    *,
    width: int = 64,
    height: int = 36,
    phase_frames: int = 50,
    warmup_per_phase: int = LOOP_FRAMES,
    scene=None,
    on_frame: Callable[[int, float], None] | None = None,
) -> SoakResult:
    """Render ``frames`` measured frames with one renderer, the view changing
    every ``phase_frames`` frames through :func:`soak_views`, after a warm-up
    of ``warmup_per_phase`` frames of every phase (the default shows each
    phase the whole loop of camera positions).

    ``on_frame(i, resident_mb)`` is called after each measured frame.
    """

    from ..renderer import Renderer

    if frames < 2 or phase_frames < 1 or warmup_per_phase < 1:
        raise InputError(
            "soak: frames must be >= 2, phase_frames and warmup_per_phase >= 1"
        )
    t_start = time.perf_counter()
    views = soak_views()
    scene = scene if scene is not None else _soak_scene()
    move = _motion(scene)
    r = Renderer(width, height, views[0])
    n = 0
    for v in views:
        r.view = v
        for _ in range(warmup_per_phase):
            r.render(scene, move(n))
            n += 1
    warm = n
    resident, frame_ms, phases = [], [], []
    for i in range(frames):
        k = (i // phase_frames) % len(views)
        r.view = views[k]
        camera = move(n)
        t = time.perf_counter()
        r.render(scene, camera)
        frame_ms.append((time.perf_counter() - t) * 1e3)
        n += 1
        mb = resident_bytes() / 2**20
        resident.append(mb)
        phases.append(k)
        if on_frame is not None:
            on_frame(i, mb)
    return SoakResult(
        size=(width, height),
        resident_mb=resident,
        frame_ms=frame_ms,
        phases=phases,
        warmup_frames=warm,
        seconds=time.perf_counter() - t_start,
    )


def write_chart(res: SoakResult, path) -> bool:
    """Plot resident memory and frame time against the frame number as a PNG.

    Returns False, after logging a note, when matplotlib (the ``bench`` extra)
    is not installed; True when the chart was written.
    """
    from . import pyplot

    plt = pyplot(path)
    if plt is None:
        return False
    x = np.arange(len(res.resident_mb))
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(8.0, 5.5), dpi=120, sharex=True)
    try:
        ax0.plot(x, res.resident_mb, lw=0.6, color="0.7", label="each frame")
        lx, low = res.lowest_per_loop()
        ax0.plot(lx, low, lw=1.0, color="tab:blue", label="lowest of each loop")
        fit = np.polyfit(lx, low, 1)
        ax0.plot(lx, np.polyval(fit, lx), lw=0.8, ls="--", color="tab:red",
                 label=f"fit: {res.slope_kb_per_frame:.2f} KiB/frame")  # fmt: skip
        ax0.set_ylabel("resident set (MiB)")
        ax0.legend(loc="upper left", fontsize=8)
        ax1.plot(x, res.frame_ms, lw=0.6, color="tab:green")
        ax1.set_ylabel("frame (ms)")
        ax1.set_xlabel(f"frame after {res.warmup_frames} warm-up frames")
        for i in range(1, len(res.phases)):
            if res.phases[i] != res.phases[i - 1]:
                for ax in (ax0, ax1):
                    ax.axvline(i, lw=0.5, color="0.8", zorder=0)
        w, h = res.size
        ax0.set_title(
            f"ember soak, {w}x{h}, every path and effect (grey: settings change)",
            fontsize=10,
        )
        fig.tight_layout()
        fig.savefig(path)
    finally:
        plt.close(fig)
    return True


def run_cli(argv: list[str]) -> int:
    """``ember bench soak [--frames N] [--size WxH] [--phase-frames N] ...``."""
    from ..options import ArgumentParser, parse_size
    from . import results_dir

    out = results_dir()
    p = ArgumentParser(prog="ember bench soak")
    p.add_argument("--frames", type=int, default=1000)
    p.add_argument("--size", default="64x36")
    p.add_argument("--phase-frames", type=int, default=50)
    p.add_argument("--warmup-per-phase", type=int, default=LOOP_FRAMES)
    p.add_argument("--json", metavar="PATH", default=str(out / "soak.json"))
    p.add_argument("--chart", metavar="PATH", default=str(out / "soak.png"))
    p.add_argument("--force", action="store_true", help="overwrite the outputs")
    args = p.parse_args(argv)
    from ..io import check_outputs

    for default in (
        args.json == p.get_default("json"),
        args.chart == p.get_default("chart"),
    ):
        if default:
            out.mkdir(parents=True, exist_ok=True)
    check_outputs(
        {
            "--json": (args.json, "soak JSON", (".json",)),
            "--chart": (args.chart, "soak chart", (".png",)),
        },
        overwrite=args.force,
    )
    w, h = parse_size(args.size)
    from tqdm import tqdm

    with tqdm(total=args.frames, desc="soak", file=sys.stderr) as bar:

        def tick(i: int, mb: float) -> None:
            bar.set_postfix_str(f"{mb:.1f} MiB", refresh=False)
            bar.update(1)

        res = soak(
            args.frames,
            width=w,
            height=h,
            phase_frames=args.phase_frames,
            warmup_per_phase=args.warmup_per_phase,
            on_frame=tick,
        )
    print(res.summary())
    Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    Path(args.json).write_text(json.dumps(res.as_dict(), indent=1) + "\n")
    print(f"wrote {args.json}")
    if write_chart(res, args.chart):
        print(f"wrote {args.chart}")
    return 0


def main(argv: list[str] | None = None) -> None:
    """``python benchmarks/soak.py``: the 1,000-frame run, outputs overwritten."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--force" not in argv:
        argv.append("--force")
    sys.exit(run_cli(argv))
