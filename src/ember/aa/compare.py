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

__all__ = ["AaResult", "compare_aa", "flip_error", "psnr", "reference_image"]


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

    def as_dict(self) -> dict:
        return {
            "method": self.method,
            "flip": self.flip,
            "psnr": self.psnr,
            "instability": None,
            "ghosting": None,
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
    from ..effects.image import run_on_image
    from ..frame.builder import build_post
    from ..frame.post import post_from_view, pre_exposure
    from ..renderer import Renderer

    if not isinstance(grid, int) or isinstance(grid, bool) or not 1 <= grid <= 64:
        raise InputError(
            f"compare aa: grid must be an integer in [1, 64], got {grid!r}"
        )
    _check_view(view)
    from ..gpu.context import get_context

    limit = get_context().max_texture_2d
    scale = next(
        s for s in (4, 2, 1) if grid % s == 0 and max(width, height) * s <= limit
    )
    sub = grid // scale
    v = dataclasses.replace(view, aa=None, aovs=("hdr",), bloom=None)
    r = Renderer(width * scale, height * scale, v)
    rng = np.random.default_rng(seed)
    acc = np.zeros((height * scale, width * scale, 3), np.float64)
    cells = [(i, j) for j in range(sub) for i in range(sub)]
    from tqdm import tqdm

    bar = tqdm(cells, desc="aa reference", unit=" frames", leave=False, mininterval=0.5)
    for i, j in bar:
        u, w = rng.uniform(0.0, 1.0, 2)
        r.subpixel_offset = ((i + u) / sub - 0.5, (j + w) / sub - 0.5)
        acc += r.render(scene, camera).hdr[..., :3]
    mean = acc.reshape(height, scale, width, scale, 3).mean(axis=(1, 3)) / len(cells)
    sg = r.scene_gpu(scene)
    lights = [lt for lt, _ in sg.lights] + ([sg.sun[0]] if sg.sun else [])
    pre = pre_exposure(view, lights)
    rgba = np.ones((height, width, 4), np.float32)
    rgba[..., :3] = mean * pre
    post = post_from_view(dataclasses.replace(view, aa=None), r._grading_lut())
    out = run_on_image(
        rgba, lambda f, h: build_post(f, post, h), rc=r, output_format="rgba8unorm"
    )
    return _display(out)


def _render_method(scene, width, height, view, camera, settings):
    from ..renderer import Renderer

    r = Renderer(width, height, dataclasses.replace(view, aa=settings, aovs=()))
    taa = getattr(settings, "method", "") == "taa"
    frames = 2 * settings.still_frames if taa else 1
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
) -> tuple[np.ndarray, list[AaResult]]:
    """Every method of ``methods`` (names from :data:`~ember.aa.METHODS`)
    against :func:`reference_image`; returns ``(reference, results)``."""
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
    return ref, results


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
        default="none,fxaa,ssaa2,ssaa3,taa",
        help=f"comma-separated methods (default none,fxaa,ssaa2,ssaa3,taa): "
        f"{', '.join(METHODS)}",
    )
    s.add_argument(
        "--grid", type=int, default=16, help="reference samples a pixel along an axis"
    )
    s.add_argument(
        "--json",
        metavar="PATH",
        help='write {"size", "results": [{"method", "flip", "psnr", '
        '"instability", "ghosting", "gpu_ms"}]}',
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
    _check_demo_lights(args)
    view = _view(args)
    scene = _load_scene(args)
    ref, results = compare_aa(
        scene, w, h, view, methods=methods, camera=args.camera, grid=args.grid
    )
    print(f"anti-aliasing at {w}x{h} against {args.grid}x{args.grid} samples a pixel")
    print(f"{'method':<14} {'FLIP':>7} {'PSNR':>7} {'GPU ms':>8}")
    for r in results:
        fl = "-" if r.flip is None else f"{r.flip:.4f}"
        ms = "-" if r.gpu_ms is None else f"{r.gpu_ms:.2f}"
        print(f"{r.method:<14} {fl:>7} {r.psnr:7.2f} {ms:>8}")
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
