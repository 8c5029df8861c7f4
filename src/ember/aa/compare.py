"""``ember compare aa``: each anti-aliasing method's display image against a
supersampled reference of the same frame.

The reference takes ``grid`` x ``grid`` samples a pixel (16 x 16 by
default) on a stratified, jittered grid: frames at 4 x 4 the size, each with
the projection moved by one jittered sub-pixel offset; it averages the HDR
colour and runs the view's post chain on
the average, so it is the box-filtered pixel integral the methods
approximate. Methods are compared with FLIP (Andersson et al. 2020, the
``flip-evaluator`` package, an optional extra: ``pip install
'ember[reference]'``) and PSNR on the sRGB display images. A temporal method
(TAA) is rendered for two :attr:`~ember.aa.Taa.still_frames` of a still camera
first.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from . import METHODS, aa_from_name

log = logging.getLogger("ember")

__all__ = [
    "AaResult",
    "MotionSequence",
    "compare_aa",
    "compare_motion",
    "flip_error",
    "motion_sequence",
    "psnr",
    "reference_image",
]


@dataclass
class AaResult:
    """One method's figures; ``image`` is its ``(H, W, 3)`` display image in
    [0, 1] and ``error`` its FLIP error map (None without FLIP)."""

    method: str
    flip: float | None
    psnr: float
    gpu_ms: float | None
    image: np.ndarray
    error: np.ndarray | None = None
    #: On the moving sequence (:func:`compare_motion`): the temporal
    #: instability, the mean FLIP against each frame's reference, and the
    #: ghosting score; None when not measured.
    instability: float | None = None
    motion_flip: float | None = None
    ghosting: float | None = None

    def as_dict(self) -> dict:
        return {
            "method": self.method,
            "flip": self.flip,
            "psnr": self.psnr,
            "instability": self.instability,
            "motion_flip": self.motion_flip,
            "ghosting": self.ghosting,
            "gpu_ms": self.gpu_ms,
        }


def psnr(image: np.ndarray, reference: np.ndarray) -> float:
    """Peak signal-to-noise ratio in dB of two [0, 1] images (inf when equal)."""
    mse = float(np.mean((np.asarray(image, np.float64) - reference) ** 2))
    return float("inf") if mse == 0.0 else float(10.0 * np.log10(1.0 / mse))


def flip_error(image: np.ndarray, reference: np.ndarray):
    """``(mean FLIP, error map)`` of two sRGB display images in [0, 1] (LDR-
    FLIP at its default 67 pixels per degree), or ``(None, None)`` when
    ``flip-evaluator`` is not installed."""
    try:
        import flip_evaluator as flip
    except ImportError:
        return None, None
    ref = np.ascontiguousarray(reference, np.float32)
    test = np.ascontiguousarray(image, np.float32)
    emap, mean, _ = flip.evaluate(ref, test, "LDR", applyMagma=False)
    return float(mean), np.asarray(emap, np.float32).reshape(ref.shape[:2])


def _check_view(view) -> None:
    if view.auto_exposure is not None:
        raise InputError(
            "compare aa: the view's automatic exposure adapts from frame to "
            "frame, so its frames are not comparable; use a fixed exposure"
        )


def _display(rgba: np.ndarray) -> np.ndarray:
    return np.asarray(rgba[..., :3], np.float32) / np.float32(255.0)


class _Reference:
    """Renders references of one size and view: ``grid`` x ``grid`` samples a
    pixel (see :func:`reference_image`), reusing one renderer."""

    def __init__(self, width: int, height: int, view, grid: int, seed=0) -> None:
        from ..gpu.context import get_context
        from ..renderer import Renderer

        if not isinstance(grid, int) or isinstance(grid, bool) or not 1 <= grid <= 64:
            raise InputError(
                f"compare aa: grid must be an integer in [1, 64], got {grid!r}"
            )
        _check_view(view)
        limit = get_context().max_texture_2d
        self.scale = next(
            s for s in (4, 2, 1) if grid % s == 0 and max(width, height) * s <= limit
        )
        self.sub = grid // self.scale
        self.size = (width, height)
        self.view = view
        v = dataclasses.replace(view, aa=None, aovs=("hdr",), bloom=None)
        self.renderer = Renderer(width * self.scale, height * self.scale, v)
        self.seed = seed

    def image(self, scene, camera=None, *, progress: bool = True) -> np.ndarray:
        from tqdm import tqdm

        from ..effects.image import run_on_image
        from ..frame.builder import build_post
        from ..frame.post import post_from_view, pre_exposure

        r, n, k = self.renderer, self.sub, self.scale
        w, h = self.size
        acc = np.zeros((h * k, w * k, 3), np.float64)
        cells = [(i, j) for j in range(n) for i in range(n)]
        bar = tqdm(
            cells,
            desc="aa reference",
            unit=" frames",
            leave=False,
            mininterval=0.5,
            disable=not progress,
        )
        # the same offsets for every image: a sequence of references does not
        # flicker by its own sampling
        rng = np.random.default_rng(self.seed)
        for i, j in bar:
            u, v = rng.uniform(0.0, 1.0, 2)
            r.subpixel_offset = ((i + u) / n - 0.5, (j + v) / n - 0.5)
            acc += r.render(scene, camera).hdr[..., :3]
        mean = acc.reshape(h, k, w, k, 3).mean(axis=(1, 3)) / len(cells)
        sg = r.scene_gpu(scene)
        lights = [lt for lt, _ in sg.lights] + ([sg.sun[0]] if sg.sun else [])
        rgba = np.ones((h, w, 4), np.float32)
        rgba[..., :3] = mean * pre_exposure(self.view, lights)
        post = post_from_view(dataclasses.replace(self.view, aa=None), r._grading_lut())
        out = run_on_image(
            rgba,
            lambda f, hd: build_post(f, post, hd),
            rc=r,
            output_format="rgba8unorm",
        )
        return _display(out)


def reference_image(
    scene, width: int, height: int, view, *, camera=None, grid: int = 16, seed=0
) -> np.ndarray:
    """The ``(H, W, 3)`` display image of ``grid`` x ``grid`` jittered
    sub-pixel samples of the frame, averaged in HDR and then displayed by the
    view's post chain (in [0, 1]).

    The samples are taken at up to 4 x 4 the size (``grid / 4`` x ``grid /
    4`` jittered frames of it, box-filtered down): textures are then read at
    the mip level of the samples' own footprint, so the reference is not
    blurred twice (once by the mip chain at the pixel's footprint, again by
    the pixel's area)."""
    return _Reference(width, height, view, grid, seed).image(scene, camera)


def _render_method(scene, width, height, view, camera, settings):
    from ..renderer import Renderer

    r = Renderer(width, height, dataclasses.replace(view, aa=settings, aovs=()))
    # the temporal methods (TAA, SMAA T2x) once their history is established
    frames = 2 * getattr(settings, "still_frames", 0) or 1
    for _ in range(frames):
        frame = r.render(scene, camera)
    gpu = [p["gpu_ms"] for p in frame.passes if p["gpu_ms"] is not None]
    return _display(frame.image), (float(sum(gpu)) if gpu else None)


def compare_aa(
    scene,
    width: int,
    height: int,
    view,
    methods=("none", "fxaa", "ssaa2", "taa"),
    *,
    camera=None,
    grid: int = 16,
    reference: np.ndarray | None = None,
    motion_frames: int = 0,
    motion_grid: int = 4,
) -> tuple[np.ndarray, list[AaResult]]:
    """Every method of ``methods`` (names from :data:`~ember.aa.METHODS`)
    against :func:`reference_image`; returns ``(reference, results)``. With
    ``motion_frames``, also on that many frames of the moving sequence
    (:func:`compare_motion`, references of ``motion_grid`` x ``motion_grid``
    samples)."""
    for m in methods:
        if m not in METHODS:
            raise InputError(
                f"compare aa: unknown method {m!r} (choose from {', '.join(METHODS)})"
            )
    _check_view(view)
    ref = (
        reference
        if reference is not None
        else reference_image(scene, width, height, view, camera=camera, grid=grid)
    )
    results = []
    for m in methods:
        image, gpu_ms = _render_method(
            scene, width, height, view, camera, aa_from_name(m)
        )
        mean, emap = flip_error(image, ref)
        results.append(AaResult(m, mean, psnr(image, ref), gpu_ms, image, emap))
        log.info("compare aa: %s flip %s psnr %.2f", m, mean, results[-1].psnr)
    if motion_frames:
        moving = compare_motion(
            scene,
            width,
            height,
            view,
            methods,
            camera=camera,
            grid=motion_grid,
            frames=motion_frames,
        )
        for r in results:
            r.instability = moving[r.method]["instability"]
            r.motion_flip = moving[r.method]["motion_flip"]
            r.ghosting = moving[r.method]["ghosting"]
    return ref, results


# -- the moving sequence ------------------------------------------------------------

#: Frames of the moving sequence.
MOTION_FRAMES = 60
#: The camera's sideways travel over the sequence, as a fraction of the view's
#: width at the scene's median depth.
PAN_FRACTION = 0.05
#: Frames after the crossing object has left a pixel that count as its wake.
WAKE_FRAMES = 10


@dataclass
class MotionSequence:
    """The moving sequence of ``compare aa``: one camera per frame, panning
    sideways by :data:`PAN_FRACTION` of the view's width, and a sphere (sized
    from the scene's bounds) crossing the view in front of the scene."""

    cameras: list
    sphere: object
    positions: list


def motion_sequence(scene, width: int, height: int, camera=None, frames=MOTION_FRAMES):
    """The :class:`MotionSequence` of ``scene`` from ``camera``."""
    from ..renderer import CameraSpec, Renderer, _resolve_camera
    from ..scene import shapes
    from ..scene.model import Material, Mesh, Node
    from ..view import View

    r = Renderer(width, height, View(aovs=("depth",)))
    first = r.render(scene, camera)
    spec = _resolve_camera(scene, camera, r.scene_gpu(scene).cameras)
    depth = first.depth[np.isfinite(first.depth)]
    focus = float(np.median(depth)) if depth.size else 10.0
    proj = spec.camera.projection(width / height)
    half_width = focus / float(proj[0, 0])  # half the view's width at `focus`
    world = np.linalg.inv(spec.view)
    right, forward = world[:3, 0], -world[:3, 2]
    cams = []
    for t in range(frames):
        w = world.copy()
        w[:3, 3] += right * (2.0 * half_width * PAN_FRACTION * t / max(frames - 1, 1))
        cams.append(CameraSpec(np.linalg.inv(w), spec.camera, spec.name))
    lo, hi = scene.bounds()
    diag = float(np.linalg.norm(np.asarray(hi) - np.asarray(lo)))
    near = 0.6 * focus
    radius = min(0.02 * diag, 0.15 * near / float(proj[1, 1]))
    mat = Material(name="crossing", base_color_factor=(0.9, 0.85, 0.8, 1.0))
    sphere = Node(
        name="aa_crossing_sphere",
        mesh=Mesh([shapes.uv_sphere(radius, material=mat)], name="aa_crossing_sphere"),
    )
    centre = world[:3, 3] + forward * near
    span = near / float(proj[0, 0]) + radius
    positions = [
        tuple((centre + right * span * (2.0 * t / max(frames - 1, 1) - 1.0)).tolist())
        for t in range(frames)
    ]
    return MotionSequence(cams, sphere, positions)


def _run_sequence(scene, width, height, view, seq: MotionSequence, frame_fn):
    """Render the sequence with ``view``, calling ``frame_fn(t, frame)``; the
    sphere is in the scene only meanwhile. A temporal method first settles
    on the first frame (as in the still comparison)."""
    from ..renderer import Renderer

    r = Renderer(width, height, view)
    scene.add(seq.sphere)
    try:
        seq.sphere.translation = seq.positions[0]
        settle = getattr(view.aa, "still_frames", 1) if view.aa is not None else 1
        for _ in range(settle - 1):
            r.render(scene, seq.cameras[0])
        for t, cam in enumerate(seq.cameras):
            seq.sphere.translation = seq.positions[t]
            frame_fn(t, r.render(scene, cam))
    finally:
        scene.nodes.remove(seq.sphere)
        scene.touch()


def _warp(prev: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """``prev`` (H, W, 3) sampled where each pixel was in the previous frame
    (``motion``: uv now minus uv then), bilinear; NaN outside."""
    from scipy.ndimage import map_coordinates

    h, w = prev.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    py = ys - motion[..., 1] * h
    px = xs - motion[..., 0] * w
    out = np.stack(
        [
            map_coordinates(
                prev[..., c], [py, px], order=1, mode="constant", cval=np.nan
            )
            for c in range(prev.shape[2])
        ],
        axis=-1,
    )
    return out


def compare_motion(
    scene,
    width: int,
    height: int,
    view,
    methods,
    *,
    camera=None,
    grid: int = 4,
    frames: int = MOTION_FRAMES,
) -> dict[str, dict]:
    """Each method on the moving sequence against per-frame references of
    ``grid`` x ``grid`` samples a pixel: ``{method: {"instability",
    "motion_flip", "ghosting"}}``.

    * instability: the mean absolute difference between each frame and the
      previous one warped by the true motion (display values in [0, 1]; the
      pixels a moving surface uncovered are left out), minus the reference
      sequence's own;
    * motion_flip: the mean FLIP against each frame's reference;
    * ghosting: the mean FLIP in the sphere's wake (pixels it covered in the
      :data:`WAKE_FRAMES` frames before, not now).
    """
    _check_view(view)
    try:
        import scipy.ndimage  # noqa: F401 - the warp by the true motion
    except ImportError:
        raise InputError(
            "compare aa: the moving sequence needs SciPy (pip install "
            "'ember[reference]'), or --frames 0 for the still comparison alone"
        ) from None
    from ..renderer import Renderer

    seq = motion_sequence(scene, width, height, camera, frames)
    plain = dataclasses.replace(view, aa=None, aovs=("motion", "depth"), bloom=None)
    motion, depths = [], []

    def keep(t, frame):
        motion.append(frame.motion.copy())
        depths.append(np.nan_to_num(frame.depth, posinf=1e30))

    _run_sequence(scene, width, height, plain, seq, keep)
    # where the sphere is: nearer than the scene without it
    bg = Renderer(width, height, plain)
    covered = [
        d < 0.995 * np.nan_to_num(bg.render(scene, cam).depth, posinf=1e30)
        for d, cam in zip(depths, seq.cameras, strict=True)
    ]
    none = np.zeros((height, width), bool)
    wakes = [
        np.logical_or.reduce([none, *covered[max(0, t - WAKE_FRAMES) : t]])
        & ~covered[t]
        for t in range(frames)
    ]
    reference = _Reference(width, height, view, grid)
    refs = []
    scene.add(seq.sphere)
    try:
        for t, cam in enumerate(seq.cameras):
            seq.sphere.translation = seq.positions[t]
            refs.append(reference.image(scene, cam, progress=False))
    finally:
        scene.nodes.remove(seq.sphere)
        scene.touch()

    def stats(images):
        unstable, flips = [], []
        ghost_err, ghost_px = 0.0, 0
        for t, img in enumerate(images):
            fl, emap = flip_error(img, refs[t])
            if fl is not None:
                flips.append(fl)
                ghost_err += float(emap[wakes[t]].sum())
                ghost_px += int(wakes[t].sum())
            if t:
                warped = _warp(images[t - 1], motion[t])
                # pixels the sphere covered or uncovered have no past here
                ok = np.isfinite(warped).all(-1) & (covered[t] == covered[t - 1])
                unstable.append(float(np.abs(img - warped)[ok].mean()))
        return (
            float(np.mean(unstable)),
            float(np.mean(flips)) if flips else None,
            ghost_err / ghost_px if ghost_px and flips else None,
        )

    ref_instability = stats(refs)[0]
    out = {}
    for m in methods:
        images: list = []
        v = dataclasses.replace(view, aa=aa_from_name(m), aovs=())
        _run_sequence(
            scene,
            width,
            height,
            v,
            seq,
            lambda t, fr, out=images: out.append(_display(fr.image)),
        )
        inst, mflip, ghost = stats(images)
        out[m] = {
            "instability": inst - ref_instability,
            "motion_flip": mflip,
            "ghosting": ghost,
        }
        log.info("compare aa (moving): %s %s", m, out[m])
    return out


def contact_sheet(reference: np.ndarray, results, *, crop=None, zoom: int = 4):
    """A PIL image: the reference and each method's image (top row), a
    ``zoom``-times enlarged crop of each (middle row; ``crop`` is ``(x, y, w,
    h)``, by default the quarter of the image with the most error without
    anti-aliasing), and each method's FLIP error map (bottom row, 0 black to
    1 white), labelled with its FLIP and PSNR."""
    from PIL import Image, ImageDraw

    h, w = reference.shape[:2]
    if crop is None:
        crop = _worst_window(results, w, h)
    cx, cy, cw, ch = crop
    label = 14
    cols = 1 + len(results)
    zh = ch * zoom
    tw = max(w, cw * zoom)
    sheet = Image.new("RGB", (cols * tw, 3 * label + h + zh + h), (32, 32, 32))
    draw = ImageDraw.Draw(sheet)

    def rgb(a):
        return Image.fromarray((np.clip(a, 0, 1) * 255 + 0.5).astype(np.uint8))

    tiles = [("reference", reference, None)] + [
        (
            f"{r.method} FLIP {r.flip:.4f} {r.psnr:.1f} dB"
            if r.flip is not None
            else f"{r.method} {r.psnr:.1f} dB",
            r.image,
            r,
        )
        for r in results
    ]
    for i, (name, image, r) in enumerate(tiles):
        x = i * tw
        sheet.paste(rgb(image), (x, label))
        draw.rectangle(
            (x + cx, label + cy, x + cx + cw, label + cy + ch), outline=(255, 64, 64)
        )
        draw.text((x + 2, 1), name, fill=(230, 230, 230))
        part = rgb(image[cy : cy + ch, cx : cx + cw]).resize(
            (cw * zoom, zh), Image.NEAREST
        )
        sheet.paste(part, (x, 2 * label + h))
        if r is not None and r.error is not None:
            err = Image.fromarray((np.clip(r.error, 0, 1) * 255).astype(np.uint8))
            sheet.paste(err.convert("RGB"), (x, 3 * label + h + zh))
            draw.text(
                (x + 2, 2 * label + h + zh + 1), "FLIP error", fill=(230, 230, 230)
            )
    return sheet


def _worst_window(results, w: int, h: int) -> tuple[int, int, int, int]:
    """The quarter-size window (``(x, y, w, h)``) with the most error of the
    first result that has an error map (the whole image without one)."""
    cw, ch = max(1, w // 4), max(1, h // 4)
    emap = next((r.error for r in results if r.error is not None), None)
    if emap is None:
        return 0, 0, w, h
    c = np.cumsum(np.cumsum(np.pad(emap, ((1, 0), (1, 0))), 0), 1)
    sums = c[ch:, cw:] - c[:-ch, cw:] - c[ch:, :-cw] + c[:-ch, :-cw]
    y, x = np.unravel_index(int(np.argmax(sums)), sums.shape)
    return int(x), int(y), cw, ch


def add_compare_aa_command(csub, add_scene_args, add_verbose) -> None:
    """Register ``ember compare aa``."""
    s = csub.add_parser(
        "aa", help="anti-aliasing methods against a 16x16 supersampled reference"
    )
    add_scene_args(s)
    s.set_defaults(size="640x360")
    s.add_argument(
        "--methods",
        default="none,fxaa,ssaa2,ssaa3,msaa4,taa",
        help=f"comma-separated methods (default none,fxaa,ssaa2,ssaa3,msaa4,taa): "
        f"{', '.join(METHODS)}",
    )
    s.add_argument(
        "--grid", type=int, default=16, help="reference samples a pixel along an axis"
    )
    s.add_argument(
        "--frames",
        type=int,
        default=MOTION_FRAMES,
        help=f"frames of the moving sequence (default {MOTION_FRAMES}; 0 for the "
        "still comparison alone)",
    )
    s.add_argument(
        "--motion-grid",
        type=int,
        default=4,
        help="samples a pixel along an axis of each moving frame's reference "
        "(default 4)",
    )
    s.add_argument(
        "--json",
        metavar="PATH",
        help='write {"size", "results": [{"method", "flip", "psnr", '
        '"instability", "motion_flip", "ghosting", "gpu_ms"}]}',
    )
    s.add_argument(
        "-o",
        "--output",
        metavar="PNG",
        help="write a contact sheet with crops and errors",
    )
    s.add_argument("--force", action="store_true", help="overwrite existing files")
    s.set_defaults(func=cmd_compare_aa)
    add_verbose(s)


#: The largest comparison: the reference renders 4 x 4 the size.
MAX_COMPARE_PIXELS = 1920 * 1080


def cmd_compare_aa(args) -> int:
    import json

    from ..cli.main import _check_demo_lights, _check_outputs, _load_scene, _view
    from ..io import write_atomic
    from ..options import parse_size

    _check_outputs(
        args,
        {
            "--json": (args.json, "comparison", (".json",)),
            "-o": (args.output, "contact sheet", (".png",)),
        },
    )
    w, h = parse_size(args.size)
    if w * h > MAX_COMPARE_PIXELS:
        raise InputError(
            f"--size {args.size}: the reference renders 16x16 samples a pixel; "
            f"compare at most {MAX_COMPARE_PIXELS:,} pixels (1920x1080)"
        )
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if not methods:
        raise InputError("--methods: name at least one method")
    if not 0 <= args.frames <= 1000:
        raise InputError(f"--frames must be 0-1000, got {args.frames}")
    if args.frames == 1:
        raise InputError("--frames: a moving sequence needs at least 2 frames")
    # each moving frame renders its own reference: (grid / 4)^2 frames at 4x
    if not 1 <= args.motion_grid <= 16:
        raise InputError(f"--motion-grid must be 1-16, got {args.motion_grid}")
    _check_demo_lights(args)
    view = _view(args)
    scene = _load_scene(args)
    ref, results = compare_aa(
        scene,
        w,
        h,
        view,
        methods=methods,
        camera=args.camera,
        grid=args.grid,
        motion_frames=args.frames,
        motion_grid=args.motion_grid,
    )
    print(f"anti-aliasing at {w}x{h} against {args.grid}x{args.grid} samples a pixel")
    if args.frames:
        print(
            f"moving: {args.frames} frames, the camera panning {PAN_FRACTION:.0%} of "
            f"the view and a sphere crossing it; references of {args.motion_grid}x"
            f"{args.motion_grid} samples"
        )

    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    print(
        f"{'method':<14} {'FLIP':>7} {'PSNR':>7} {'unstable':>9} {'FLIP(mv)':>9} "
        f"{'ghosting':>9} {'GPU ms':>8}"
    )
    for r in results:
        print(
            f"{r.method:<14} {num(r.flip, '.4f'):>7} {r.psnr:7.2f} "
            f"{num(r.instability, '.5f'):>9} {num(r.motion_flip, '.4f'):>9} "
            f"{num(r.ghosting, '.4f'):>9} {num(r.gpu_ms, '.2f'):>8}"
        )
    if results and results[0].flip is None:
        print("FLIP needs flip-evaluator: pip install 'ember[reference]'")
    if args.json:
        doc = {"size": [w, h], "results": [r.as_dict() for r in results]}
        write_atomic(args.json, json.dumps(doc, indent=2) + "\n")
    if args.output:
        from ..io import atomic_path

        sheet = contact_sheet(ref, results)
        with atomic_path(args.output) as tmp:
            sheet.save(tmp, format="PNG")
    return 0
