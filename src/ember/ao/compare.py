"""``ember compare ao``: every AO method against the ray-traced reference
(:mod:`ember.reference.ao`) on one scene, camera and radius.

Each method's ``ao`` output is compared over the pixels where the reference
is defined: the mean absolute and root-mean-square error against the
reference on the real triangles, and the mean absolute error against the same
rays cast at the depth buffer's own geometry (the visible surfaces, all a
screen-space method can see). ``screen_gap`` is how far apart the two
references are: what the depth buffer does not hold.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from . import METHODS, ao_from_name

log = logging.getLogger("ember")

__all__ = ["MethodResult", "compare_ao", "contact_sheet"]

#: Frames rendered for a method that accumulates over time (a still camera):
#: as many as ray-traced AO's history averages.
ACCUMULATE_FRAMES = 32

#: Rays a pixel of ``rtao`` in the comparison (its most), over
#: :data:`ACCUMULATE_FRAMES` frames.
RTAO_RAYS = 4

#: Texels a side of each primitive's bake when ``baked`` is compared: the
#: demo's 281 primitives at bake-ao's default 512 would take hours.
BAKE_SIZE = 128


@dataclass
class MethodResult:
    """One method's figures. ``image`` is its ``(H, W)`` AO output."""

    method: str
    mae: float
    rmse: float
    mae_screen: float
    gpu_ms: float | None
    image: np.ndarray


def _frames_for(settings) -> int:
    temporal = getattr(settings, "accumulate", False) or getattr(
        settings, "temporal", False
    )
    return ACCUMULATE_FRAMES if temporal else 1


def _render(scene, width, height, view, camera, frames: int):
    from ..renderer import Renderer

    r = Renderer(width, height, view)
    frame = None
    for _ in range(frames):
        frame = r.render(scene, camera)
    spec = r.build(scene, camera)[1]["camera"]
    return frame, spec


def _gpu_ms(frame) -> float | None:
    ms = [p["gpu_ms"] for p in frame.passes if p.get("stage") == "screen_space"]
    ms = [m for m in ms if m is not None]
    return float(sum(ms)) if ms else None


def compare_ao(
    scene,
    width: int,
    height: int,
    *,
    methods,
    radius: float,
    rays: int = 256,
    view=None,
    camera=None,
    seed: int = 0,
    progress: bool = True,
):
    """Render ``methods`` (names of :data:`ember.ao.METHODS`) at ``radius``
    and compare each with the reference of ``rays`` rays a pixel; returns
    ``(reference, [MethodResult])``."""
    from ..reference.ao import reference_ao
    from ..view import View

    names = list(methods)
    for m in names:
        if m not in METHODS:
            raise InputError(
                f"--methods: unknown AO method {m!r}; choose from {', '.join(METHODS)}"
            )
    if not names:
        raise InputError("--methods: name at least one AO method")
    # every method's settings before the reference's minutes of rays
    settings_of = {}
    for name in names:
        # ray tracing as the issue measures it: 4 rays, accumulated
        extra = {"rays": RTAO_RAYS} if name == "rtao" else {}
        try:
            settings_of[name] = ao_from_name(name, radius=radius, **extra)
        except InputError as exc:
            raise InputError(f"--radius: {exc}") from None
    base = view if view is not None else View()
    base = dataclasses.replace(base, aovs=("depth", "normal", "ao"), ao=None)
    first, spec = _render(scene, width, height, base, camera, 1)
    ref = reference_ao(
        scene,
        spec,
        width,
        height,
        radius=radius,
        normals=first.normal,
        depth=first.depth,
        rays=rays,
        seed=seed,
        progress=progress,
    )
    v = ref.valid
    if not v.any():
        raise InputError("the camera sees no opaque surface: nothing to compare")
    results = []
    for name in names:
        settings = settings_of[name]
        target = scene
        if name == "baked":
            import copy

            from .bake import bake_ao

            # baked into a copy: the scene the other methods see is unchanged
            target = copy.deepcopy(scene)
            bake_ao(target, radius=radius, seed=seed, size=BAKE_SIZE, progress=progress)
        frame, _ = _render(
            target,
            width,
            height,
            dataclasses.replace(base, aovs=("ao",), ao=settings),
            camera,
            _frames_for(settings),
        )
        img = frame.ao
        err = img[v] - ref.ao[v]
        results.append(
            MethodResult(
                method=name,
                mae=float(np.abs(err).mean()),
                rmse=float(np.sqrt((err**2).mean())),
                mae_screen=float(np.abs(img[v] - ref.screen[v]).mean()),
                gpu_ms=_gpu_ms(frame),
                image=img,
            )
        )
    return ref, results


def _error_colour(err: np.ndarray) -> np.ndarray:
    """Absolute error 0..0.5 as black -> red -> yellow -> white, uint8 RGB."""
    t = np.clip(np.nan_to_num(err) / 0.5, 0.0, 1.0)
    r = np.clip(3.0 * t, 0, 1)
    g = np.clip(3.0 * t - 1.0, 0, 1)
    b = np.clip(3.0 * t - 2.0, 0, 1)
    return (np.stack([r, g, b], -1) * 255).astype(np.uint8)


def contact_sheet(ref, results, *, scale: int = 1):
    """A PIL image: the references and each method's AO (top row), each
    method's absolute error against the reference (bottom row, 0 black to 0.5
    white), labelled with its MAE."""
    from PIL import Image, ImageDraw

    h, w = ref.ao.shape
    tw, th = w * scale, h * scale
    label = 14
    cols = 2 + len(results)
    sheet = Image.new("RGB", (cols * tw, 2 * (th + label)), (32, 32, 32))
    draw = ImageDraw.Draw(sheet)

    def grey(a):
        g = (np.clip(np.nan_to_num(a, nan=1.0), 0, 1) * 255).astype(np.uint8)
        return Image.fromarray(g).convert("RGB").resize((tw, th), Image.NEAREST)

    tiles = [
        ("reference", grey(ref.ao), None),
        ("depth geometry", grey(ref.screen), None),
    ]
    gap = np.where(ref.valid, np.abs(ref.screen - ref.ao), 0.0)
    for r in results:
        tiles.append((f"{r.method} {r.mae:.3f}", grey(r.image), r))
    for i, (name, tile, r) in enumerate(tiles):
        x = i * tw
        sheet.paste(tile, (x, label))
        draw.text((x + 2, 1), name, fill=(230, 230, 230))
        if i == 0:
            continue
        err = gap if r is None else np.where(ref.valid, np.abs(r.image - ref.ao), 0.0)
        em = Image.fromarray(_error_colour(err)).resize((tw, th), Image.NEAREST)
        sheet.paste(em, (x, 2 * label + th))
        what = "|depth geometry - ref|" if r is None else f"|{r.method} - ref|"
        draw.text((x + 2, th + label + 1), what, fill=(230, 230, 230))
    return sheet


def add_compare_ao_command(csub, add_scene_args, add_verbose) -> None:
    """Register ``ember compare ao``."""
    s = csub.add_parser(
        "ao", help="every AO method against ray-traced ambient occlusion"
    )
    add_scene_args(s)
    s.set_defaults(size="640x360")
    s.add_argument(
        "--methods",
        default=",".join(m for m in METHODS if m != "baked"),
        help=f"comma-separated methods (default all but baked): {', '.join(METHODS)}",
    )
    s.add_argument("--rays", type=int, default=256, help="reference rays a pixel")
    s.add_argument("--radius", type=float, default=0.5, help="AO radius (m)")
    s.add_argument("--seed", type=int, default=0, help="reference random seed")
    s.add_argument(
        "--json",
        metavar="PATH",
        help='write {"size", "radius", "results": [{"method", "mae", "rmse", '
        '"gpu_ms"}]}',
    )
    s.add_argument(
        "-o",
        "--output",
        metavar="PNG",
        help="write a contact sheet of images and errors",
    )
    s.add_argument("--force", action="store_true", help="overwrite existing files")
    s.set_defaults(func=cmd_compare_ao)
    add_verbose(s)


def cmd_compare_ao(args) -> int:
    import json

    from ..cli.main import _check_demo_lights, _check_outputs, _load_scene, _view
    from ..io import write_atomic
    from ..options import parse_size
    from ..reference.shadows import MAX_COMPARE_PIXELS, _embree, have_ray_caster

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
            f"--size {args.size}: the CPU reference checks at most "
            f"{MAX_COMPARE_PIXELS:,} pixels (2048x2048)"
        )
    from ..reference.ao import MAX_RAYS

    if not 1 <= args.rays <= MAX_RAYS:
        raise InputError(f"--rays must be 1-{MAX_RAYS}, got {args.rays}")
    if args.seed < 0:
        raise InputError(f"--seed must be >= 0, got {args.seed}")
    if not (np.isfinite(args.radius) and args.radius > 0):
        raise InputError(f"--radius must be > 0, got {args.radius}")
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    _check_demo_lights(args)
    if not have_ray_caster():
        _embree()  # raises the one-line error naming the extra
    view = _view(args)
    scene = _load_scene(args)
    ref, results = compare_ao(
        scene,
        w,
        h,
        methods=methods,
        radius=args.radius,
        rays=args.rays,
        view=view,
        camera=args.camera,
        seed=args.seed,
    )
    gap = float(np.abs(ref.screen - ref.ao)[ref.valid].mean())
    print(
        f"AO at radius {args.radius:g}, {w}x{h}, reference {args.rays} rays a pixel "
        f"over {int(ref.valid.sum())} pixels; depth-buffer geometry vs triangles: "
        f"{gap:.4f}"
    )
    print(f"{'method':<10} {'MAE':>7} {'RMSE':>7} {'MAE(dg)':>8} {'GPU ms':>8}")
    for r in results:
        ms = "-" if r.gpu_ms is None else f"{r.gpu_ms:.2f}"
        print(f"{r.method:<10} {r.mae:7.4f} {r.rmse:7.4f} {r.mae_screen:8.4f} {ms:>8}")
    if args.json:
        doc = {
            "size": [w, h],
            "radius": float(args.radius),
            "screen_gap": gap,
            "results": [
                {
                    "method": r.method,
                    "mae": r.mae,
                    "rmse": r.rmse,
                    "mae_screen": r.mae_screen,
                    "gpu_ms": r.gpu_ms,
                }
                for r in results
            ],
        }
        write_atomic(args.json, json.dumps(doc, indent=2) + "\n")
    if args.output:
        from ..io import atomic_path

        sheet = contact_sheet(ref, results, scale=max(1, 320 // w))
        with atomic_path(args.output) as tmp:
            sheet.save(tmp, format="PNG")
    return 0
