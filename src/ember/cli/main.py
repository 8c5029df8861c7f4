"""The ``ember`` command.

Errors are one line on stderr starting ``ember: error:``; bad input exits 2,
anything else 1.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from ..errors import EmberError, InputError
from ..options import ArgumentParser as _Parser
from ..options import parse_size

__all__ = ["main"]

log = logging.getLogger("ember")

#: ``--bloom`` choices: ``none`` or a preset of :class:`ember.Bloom`.
BLOOM_CHOICES = ("none", "natural", "old_school", "soft_gaussian", "airy")

#: The paths bind the whole light list as one storage buffer of 64-byte
#: records, and WebGPU guarantees 128 MiB for one storage binding
#: (maxStorageBufferBindingSize); the demo scene's sun takes one record.
MAX_DEMO_LIGHTS = (128 << 20) // 64 - 1


def _check_outputs(args, outputs: dict[str, tuple[object, str, tuple[str, ...]]]):
    """:func:`ember.io.check_outputs` with the command's ``--force``."""
    from ..io import check_outputs

    check_outputs(outputs, overwrite=args.force)


def _bloom_preset(name: str):
    if name == "none":
        return None
    from ..effects.bloom import Bloom

    return getattr(Bloom, name.upper())


def _tonemap_choices() -> tuple[str, ...]:
    from ..reference.tonemap import OPERATORS

    return tuple(OPERATORS)


def _add_verbose(p, default=argparse.SUPPRESS) -> None:
    # On the main parser and again on each command, so that -v goes before or
    # after the command name; SUPPRESS keeps a command's default from
    # overwriting the main parser's value.
    p.add_argument(
        "-v", "--verbose", action="store_true", default=default, help="log more"
    )


def _check_demo_lights(args) -> None:
    n = getattr(args, "demo_lights", 0)
    if n < 0:
        raise InputError(f"--demo-lights must be >= 0, got {n}")
    if n > MAX_DEMO_LIGHTS:
        raise InputError(
            f"--demo-lights {n}: at most {MAX_DEMO_LIGHTS:,} lights (the light "
            "list must fit one 128 MiB storage buffer)"
        )


def _load_scene(args):
    import ember

    if args.scene is None:
        return ember.demo_scene(point_lights=args.demo_lights)
    if args.demo_lights:
        raise InputError("--demo-lights applies to the built-in demo scene only")
    from ..gpu.context import get_context

    # The device's texture limit, so that a JPEG beyond it is decoded smaller
    # instead of decoded whole and halved.
    return ember.load(
        args.scene,
        strict=args.strict,
        allow_external=args.allow_external,
        max_texture_size=get_context().max_texture_2d,
    )


def _view(args):
    from ..config import load_view, view_from_dict
    from ..io import check_readable
    from ..view import View

    view = load_view(args.config) if args.config else View()
    if getattr(args, "lut", None) is not None:
        check_readable(args.lut, "--lut")
    overrides = {}
    for key in ("path", "exposure", "tonemap", "lut"):
        if getattr(args, key, None) is not None:
            overrides[key] = getattr(args, key)
    if overrides:
        view = view_from_dict(overrides, origin="command line", base=view)
    changes = {}
    if getattr(args, "bloom", None) is not None:
        changes["bloom"] = _bloom_preset(args.bloom)
    if getattr(args, "auto_exposure", False):
        from ..effects.exposure import AutoExposure

        changes["auto_exposure"] = AutoExposure()
    ao = _ao_setting(view, getattr(args, "ao", None), getattr(args, "ao_radius", None))
    if ao is not view.ao:
        changes["ao"] = ao
    aa = getattr(args, "aa", None)
    if aa is not None:
        from ..aa import aa_from_name

        changes["aa"] = aa_from_name(aa)
    fog = getattr(args, "fog", None)
    if fog == "none":
        changes["fog"] = None
    elif fog is not None and getattr(view.fog, "method", None) != fog:
        from ..effects.fog import fog_from_name

        changes["fog"] = fog_from_name(fog)
    env_file = getattr(args, "env", None)
    env_intensity = getattr(args, "env_intensity", None)
    if env_file is not None or env_intensity is not None:
        changes["environment"] = _environment(view, env_file, env_intensity)
    if changes:
        import dataclasses

        view = dataclasses.replace(view, **changes)
    return view


def _ao_setting(view, method, radius):
    """The view's AO after ``--ao`` and ``--ao-radius``."""
    import dataclasses

    from ..ao import ao_from_name

    if method == "none":
        if radius is not None:
            raise InputError("--ao-radius: there is no AO method (--ao none)")
        return None
    fields = {} if radius is None else {"radius": radius}
    try:
        if method is not None:
            if view.ao is not None and view.ao.method == method:
                return dataclasses.replace(view.ao, **fields)
            return ao_from_name(method, **fields)
        if radius is not None:
            if view.ao is None:
                raise InputError("needs an AO method: give --ao METHOD")
            return dataclasses.replace(view.ao, **fields)
    except InputError as exc:
        raise InputError(f"--ao-radius: {exc}") from None
    return view.ao


def _config_sets(path, key: str) -> bool:
    """Whether the TOML config at ``path`` sets the top-level ``key``."""
    import tomllib

    try:
        with open(path, "rb") as fh:
            return key in tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError):
        return False  # load_view has read it already and named any problem


def _default_environment(args, view, scene):
    """``ember render``'s default light: the built-in demo and scenes without
    lights are lit by the procedural sky (with their sun, or the default one),
    unless --no-env, --env or the config's environment says otherwise."""
    if view.environment is not None or getattr(args, "no_env", False):
        return view
    if args.config and _config_sets(args.config, "environment"):
        return view
    has_lights = any(n.light is not None for n, _ in scene.walk())
    if args.scene is not None and has_lights:
        return view
    import dataclasses

    from ..environment.settings import Environment

    return dataclasses.replace(view, environment=Environment())


def _environment(view, env_file, env_intensity):
    """The view's environment with --env and --env-intensity applied."""
    import dataclasses

    from ..environment.settings import Environment
    from ..io import check_readable

    env = view.environment
    if env_file is not None:
        check_readable(env_file, "--env")
        env = (
            Environment(source=env_file)
            if env is None
            else dataclasses.replace(env, source=env_file)
        )
    if env is None:
        raise InputError(
            "--env-intensity needs an environment: give --env FILE or an "
            "[environment] table in --config"
        )
    if env_intensity is not None:
        env = dataclasses.replace(env, intensity=env_intensity)
    return env


def _add_view_args(p) -> None:
    """The common View settings as flags (over --config's)."""
    from ..view import PATHS

    p.add_argument(
        "--path",
        choices=PATHS,
        help=f"rendering path: {', '.join(PATHS)} (default: forward)",
    )
    p.add_argument("--exposure", type=float, help="exposure compensation in EV")
    p.add_argument(
        "--auto-exposure",
        action="store_true",
        help="histogram exposure from the frame's luminance",
    )
    _add_bloom_arg(p, default=None)
    _add_tonemap_arg(p)
    p.add_argument("--lut", help="grading LUT: a .cube, .3dl or strip .png")
    p.add_argument(
        "--env",
        metavar="FILE",
        help="light the scene with an equirectangular .hdr or .exr map (and "
        "show it as the background)",
    )
    p.add_argument(
        "--env-intensity",
        type=float,
        metavar="X",
        help="multiplier of the environment's radiance (default 1)",
    )
    from ..ao import METHODS

    p.add_argument(
        "--ao",
        choices=(*METHODS, "none"),
        metavar="METHOD",
        help=f"ambient occlusion: {', '.join(METHODS)} or none (default none)",
    )
    p.add_argument(
        "--ao-radius",
        type=float,
        metavar="R",
        help="the AO method's world-space radius in metres (default 0.5)",
    )
    from ..aa import METHODS as AA_METHODS

    p.add_argument(
        "--aa",
        choices=tuple(AA_METHODS),
        metavar="METHOD",
        help=f"anti-aliasing: {', '.join(AA_METHODS)} (default none)",
    )
    from ..effects.fog import METHODS as FOG_METHODS

    p.add_argument(
        "--fog",
        choices=(*FOG_METHODS, "none"),
        metavar="KIND",
        help=f"fog: {', '.join(FOG_METHODS)} or none, with its defaults or the "
        "config's [fog] settings (default none)",
    )


def _add_bloom_arg(p, default) -> None:
    p.add_argument(
        "--bloom",
        choices=BLOOM_CHOICES,
        default=default,
        help=f"bloom preset: {', '.join(BLOOM_CHOICES)} (default none)",
    )


def _add_tonemap_arg(p) -> None:
    ops = _tonemap_choices()
    p.add_argument(
        "--tonemap",
        choices=ops,
        metavar="OPERATOR",
        help=f"tone-mapping operator: {', '.join(ops)} (default aces_hill)",
    )


def _add_max_image_pixels(p) -> None:
    p.add_argument(
        "--max-image-pixels",
        type=int,
        metavar="N",
        help="largest image or texture to decode, in pixels (default 67108864, "
        "8192x8192; or EMBER_MAX_IMAGE_PIXELS)",
    )


def _add_scene_args(p) -> None:
    _add_max_image_pixels(p)
    p.add_argument(
        "scene", nargs="?", help="a .gltf/.glb file (default: the demo scene)"
    )
    p.add_argument("--size", default="1280x720", help="WIDTHxHEIGHT (default 1280x720)")
    p.add_argument("--camera", help="camera node name (default: the scene's first)")
    p.add_argument("--config", help="TOML file with View settings")
    _add_view_args(p)
    p.add_argument(
        "--demo-lights",
        type=int,
        default=0,
        metavar="N",
        help="switch on N small point lights in the demo scene (at most "
        f"{MAX_DEMO_LIGHTS:,})",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="treat fallbacks as errors: missing textures, users' passes that do "
        "not compile",
    )
    p.add_argument(
        "--allow-external",
        action="store_true",
        help="allow glTF URIs outside the asset's folder",
    )


def cmd_render(args) -> int:
    from ..io import write_atomic

    out = Path(args.output)
    aov = getattr(args, "aov", None)
    if args.frames != 1 or out.suffix.lower() == ".mp4" or args.camera_path:
        return _render_sequence(args, out, aov)
    _check_outputs(
        args,
        {
            "-o": (out, "image", (".png",) if aov is None else (".png", ".exr")),
            "--stats-json": (args.stats_json, "stats", (".json",)),
        },
    )
    w, h = parse_size(args.size)
    view = _view(args)
    if aov is not None and aov not in view.aovs:
        import dataclasses

        view = dataclasses.replace(view, aovs=(*view.aovs, aov))
    scene = _load_scene(args)
    view = _default_environment(args, view, scene)
    from ..renderer import Renderer

    renderer = Renderer(w, h, view, strict=args.strict)
    # TAA's image of a still camera builds up over its jitter sequence.
    still = getattr(view.aa, "still_frames", 1)
    for _ in range(still - 1):
        renderer.render(scene, args.camera)
    frame = renderer.render(scene, args.camera)
    note = ""
    if aov is None:
        frame.save(out, overwrite=args.force)
    else:
        from ..imageio import write_aov

        note = f", {aov}: " + write_aov(
            out, aov, getattr(frame, aov), overwrite=args.force
        )
    gpu = sum(p["gpu_ms"] or 0.0 for p in frame.passes)
    print(
        f"{out}: {w}x{h}, {frame.stats['objects']} objects, "
        f"{frame.stats['triangles']} triangles, camera {frame.stats['camera']!r}, "
        f"GPU {gpu:.1f} ms on {frame.adapter}{note}"
    )
    if args.stats_json:
        write_atomic(args.stats_json, json.dumps(frame.stats_json(), indent=2) + "\n")
    return 0


def _render_sequence(args, out: Path, aov) -> int:
    """``ember render --frames N``: numbered PNGs or an .mp4."""
    from tqdm import tqdm

    from ..io import check_outputs, write_atomic
    from ..renderer import Renderer
    from ..sequence import check_count, frame_paths, write_video

    check_count(args.frames, args.fps)
    if aov is not None:
        raise InputError("--aov writes one frame's output; leave out --frames")
    video = out.suffix.lower() == ".mp4"
    paths = [out] if video else frame_paths(out, args.frames)
    outputs = {"--stats-json": (args.stats_json, "stats", (".json",))}
    if video:
        outputs["-o"] = (out, "video", (".mp4",))
    else:
        # every frame's file is checked before the first is rendered
        for p in paths:
            check_outputs({"-o": (p, "image", (".png",))}, overwrite=args.force)
    _check_outputs(args, outputs)
    w, h = parse_size(args.size)
    view = _view(args)
    scene = _load_scene(args)
    view = _default_environment(args, view, scene)
    camera = args.camera
    if args.camera_path is not None:
        from ..scene.camera_path import load_camera_path

        if args.camera is not None:
            raise InputError("give --camera or --camera-path, not both")
        camera = load_camera_path(args.camera_path)
    renderer = Renderer(w, h, view, strict=args.strict)
    frames = renderer.sequence(scene, args.frames, camera=camera, fps=args.fps)
    bar = tqdm(
        frames,
        total=args.frames,
        desc="render",
        unit=" frames",
        disable=not sys.stderr.isatty(),
    )
    last = None

    def images():
        nonlocal last
        for frame in bar:
            last = frame
            yield frame.image

    if video:
        n = write_video(out, images(), args.fps, overwrite=args.force)
    else:
        n = 0
        for p, image in zip(paths, images(), strict=True):
            from ..io import save_png

            save_png(image, p, overwrite=args.force)
            n += 1
    bar.close()
    where = out if video else f"{paths[0]} .. {paths[-1]}"
    print(
        f"{where}: {n} frames of {w}x{h} at {args.fps:g} fps, "
        f"{last.stats['objects']} objects, camera {last.stats['camera']!r}, "
        f"on {last.adapter}"
    )
    if args.stats_json:
        write_atomic(args.stats_json, json.dumps(last.stats_json(), indent=2) + "\n")
    return 0


def cmd_graph(args) -> int:
    w, h = parse_size(args.size)
    view = _view(args)
    scene = _load_scene(args)
    from ..renderer import Renderer

    renderer = Renderer(w, h, view)
    fg, _ = renderer.build(scene, args.camera)
    fg.compile()
    if args.format == "dot":
        print(fg.to_dot())
    elif args.format == "json":
        print(json.dumps(fg.to_json(), indent=2))
    else:
        print(format_graph(fg))
    return 0


def format_graph(fg) -> str:
    """A text table of the compiled graph: passes by stage, resources, reuse."""
    doc = fg.to_json()
    lines = [f"frame graph {doc['name']!r}", "", "passes (execution order):"]
    for p in sorted(doc["passes"], key=lambda p: (p["order"] is None, p["order"] or 0)):
        mark = "culled" if p["culled"] else f"{p['order']:>2}"
        reads = ", ".join(p["inputs"]) or "-"
        writes = ", ".join(p["outputs"]) or "-"
        extra = "  [side effect]" if p["side_effect"] else ""
        if p["dropped_outputs"]:
            extra += f"  [unread, not made: {', '.join(p['dropped_outputs'])}]"
        stage = p["stage"] or "-"
        lines.append(
            f"  {mark:>6}  {stage:<18} {p['name']:<24} reads {reads}  writes "
            f"{writes}{extra}"
        )
    lines += ["", "transient textures:"]
    for r in doc["resources"]:
        if r["imported"] or r["kind"] != "texture":
            continue
        d = r["desc"]
        phys = "-" if r["physical"] is None else f"#{r['physical']}"
        role = f" ({r['role']})" if r["role"] else ""
        lines.append(
            f"  {r['name'] + role:<26} {d['format']:<15} {d['width']}x{d['height']:<6} "
            f"physical {phys:<4} live {r['first_pass']} .. {r['last_pass']}"
        )
    s = doc["stats"]
    lines += [
        "",
        f"passes: {s['passes_declared']} declared, {s['passes_culled']} culled, "
        f"{s['passes_executed']} executed; {s['outputs_culled']} unread "
        "optional outputs not made",
        f"textures: {s['textures_requested']} requested, {s['textures_allocated']} "
        f"allocated; bytes {s['bytes_requested']:,} requested, "
        f"{s['bytes_allocated']:,} allocated",
    ]
    return "\n".join(lines)


def cmd_info(args) -> int:
    from ..gpu import get_context

    ctx = get_context()
    d = ctx.describe()
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    print(f"adapter:  {d['adapter']}")
    print(f"backend:  {d['backend']} ({d['adapter_type']})")
    print(f"driver:   {d['description']}")
    print(f"timing:   {'GPU timestamps' if ctx.has_timestamps else 'CPU only'}")
    print("limits:")
    for k, v in d["limits"].items():
        print(f"  {k:<42} {v}")
    print("features: " + ", ".join(d["features"]))
    return 0


def cmd_demo_scene(args) -> int:
    from ..scene.demo import demo_scene
    from ..scene.export import write_glb

    out = Path(args.output)
    _check_outputs(args, {"-o": (out, "scene", (".glb",))})
    scene = demo_scene(point_lights=args.demo_lights)
    write_glb(scene, out, overwrite=args.force)
    print(f"{out}: demo scene written")
    return 0


def cmd_bake_ao(args) -> int:
    from ..ao import MAX_RADIUS
    from ..ao import bake as bk
    from ..io import check_readable
    from ..scene.export import write_glb
    from ..scene.gltf import load_gltf

    out = Path(args.output)
    _check_outputs(args, {"-o": (out, "scene", (".glb",))})
    check_readable(args.scene)
    checks = (
        (
            "--radius",
            args.radius,
            0.0 < args.radius <= MAX_RADIUS,
            f"in (0, {MAX_RADIUS:g}] m",
        ),
        ("--rays", args.rays, 1 <= args.rays <= bk.MAX_RAYS, f"in 1..{bk.MAX_RAYS}"),
        ("--seed", args.seed, args.seed >= 0, ">= 0"),
        (
            "--size",
            args.size,
            bk.MIN_SIZE <= args.size <= bk.MAX_SIZE,
            f"in {bk.MIN_SIZE}..{bk.MAX_SIZE} texels",
        ),
    )
    for flag, value, ok, want in checks:
        if not ok:
            raise InputError(f"{flag} must be {want}, got {value}")
    bk.check_bakeable(args.scene)
    # Placeholders for unreadable textures would be written into the output.
    scene = load_gltf(args.scene, strict=True)
    res = bk.bake_ao(
        scene, radius=args.radius, rays=args.rays, seed=args.seed, size=args.size
    )
    write_glb(scene, out, overwrite=args.force)
    print(
        f"{out}: {res.primitives} primitives baked ({res.generated_uvs} with "
        f"generated UVs), {res.texels:,} texels, {res.rays:,} rays, "
        f"{res.seconds:.1f} s"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation and tests)."""
    p = _Parser(prog="ember", description="ember: real-time rendering on WebGPU")
    _add_verbose(p, default=False)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    r = sub.add_parser("render", help="render a scene to a PNG")
    _add_scene_args(r)
    r.add_argument(
        "-o",
        "--output",
        default="ember.png",
        help="output PNG; with --frames, a pattern such as out/frame_%%04d.png, "
        "or an .mp4 video",
    )
    r.add_argument(
        "--frames",
        type=int,
        default=1,
        metavar="N",
        help="render N frames, the clock advancing by 1/FPS (default 1)",
    )
    r.add_argument(
        "--fps", type=float, default=30.0, help="frames a second of --frames (30)"
    )
    r.add_argument(
        "--camera-path",
        metavar="TOML",
        help="with --frames: move the camera along the file's [camera_path] "
        "(an orbit, a dolly or keyframes)",
    )
    r.add_argument(
        "--aov",
        choices=("depth", "normal", "ao", "motion"),
        help="write this output instead of the image, linearly: 16-bit PNG (grey "
        "for depth and ao) or EXR when -o ends in .exr",
    )
    r.add_argument("--force", action="store_true", help="overwrite existing files")
    r.add_argument("--stats-json", metavar="PATH", help="write frame stats as JSON")
    r.add_argument(
        "--no-env",
        action="store_true",
        help="light the demo or a scene without lights by the sky hemisphere, "
        "not the procedural sky",
    )
    r.set_defaults(func=cmd_render)

    g = sub.add_parser("graph", help="print the frame graph for the current settings")
    _add_scene_args(g)
    g.add_argument(
        "--format",
        choices=("text", "dot", "json"),
        default="text",
        help="text (default), dot or json",
    )
    g.set_defaults(func=cmd_graph)

    i = sub.add_parser("info", help="adapter, backend, limits and features")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.set_defaults(func=cmd_info)

    d = sub.add_parser("demo-scene", help="write the built-in demo scene as .glb")
    d.add_argument("-o", "--output", required=True, help="output .glb")
    d.add_argument(
        "--demo-lights",
        type=int,
        default=0,
        metavar="N",
        help=f"N small point lights (at most {MAX_DEMO_LIGHTS:,})",
    )
    d.add_argument("--force", action="store_true", help="overwrite an existing file")
    d.set_defaults(func=cmd_demo_scene)

    po = sub.add_parser("post", help="post-process an HDR image (EXR, .hdr, PNG)")
    po.add_argument("input", help="input image: .exr, .hdr or .png")
    po.add_argument("-o", "--output", required=True, help="output .png or .exr")
    po.add_argument(
        "--exposure",
        type=float,
        default=0.0,
        help="exposure compensation in EV (default 0: unchanged)",
    )
    po.add_argument(
        "--ev100",
        type=float,
        help="manual exposure value at ISO 100 (radiance in physical units)",
    )
    po.add_argument(
        "--auto-exposure",
        action="store_true",
        help="expose from the image's luminance histogram first",
    )
    _add_bloom_arg(po, default="none")
    _add_tonemap_arg(po)
    po.add_argument("--lut", help="a .cube, .3dl or strip .png LUT")
    po.add_argument(
        "--lut-space",
        choices=("auto", "acescct", "display"),
        default="auto",
        help="grade in ACEScct before tone mapping or on the display image; "
        "default: the space the LUT file records (ACEScct if none)",
    )
    po.add_argument(
        "--output-space",
        choices=("srgb", "pq1000", "linear"),
        default="srgb",
        help="srgb (default), pq1000 (BT.2020 PQ, 1000 nits) or linear (EXR)",
    )
    po.add_argument(
        "--input-space",
        choices=("linear", "srgb"),
        default="linear",
        help="linear (default, scene-linear Rec.709) or srgb",
    )
    po.add_argument(
        "--bits",
        type=int,
        choices=(8, 16),
        help="PNG bits per channel: 8 or 16 (default 8; 16 for pq1000)",
    )
    po.add_argument("--force", action="store_true", help="overwrite the output")
    _add_max_image_pixels(po)
    po.set_defaults(func=cmd_post)

    lu = sub.add_parser("lut", help="make and read grading LUTs")
    lsub = lu.add_subparsers(dest="lut_command", required=True, parser_class=_Parser)
    ln = lsub.add_parser("neutral", help="write a neutral strip PNG to grade")
    ln.add_argument("-o", "--output", required=True)
    ln.add_argument(
        "--layout",
        choices=("unreal", "1024"),
        default="unreal",
        help="256x16 (unreal, default) or 1024x32",
    )
    ln.add_argument("--force", action="store_true")
    li = lsub.add_parser("import", help="read a graded strip PNG into a .cube")
    li.add_argument("strip")
    li.add_argument("-o", "--output", required=True)
    li.add_argument("--force", action="store_true")
    lm = lsub.add_parser(
        "match", help="a .cube/.3dl look giving --source the colours of a reference"
    )
    lm.add_argument("reference")
    lm.add_argument(
        "--source",
        help="the display image the look is for (e.g. `ember post`'s PNG); "
        "default a neutral spread of colours",
    )
    lm.add_argument("-o", "--output", required=True)
    lm.add_argument("--size", type=int, default=33, help="LUT size (default 33)")
    lm.add_argument("--force", action="store_true")
    _add_max_image_pixels(lm)
    lu.set_defaults(func=cmd_lut)

    from ..bench import BENCHMARKS

    b = sub.add_parser("bench", help="benchmarks (see benchmarks/)")
    b.add_argument(
        "what",
        choices=tuple(BENCHMARKS),
        help="which benchmark (see `ember bench WHAT --help`)",
    )
    b.add_argument("rest", nargs=argparse.REMAINDER)
    b.set_defaults(func=cmd_bench)

    ba = sub.add_parser(
        "bake-ao", help="ray-trace ambient occlusion into a glTF's occlusion textures"
    )
    ba.add_argument("scene", help="input .glb or .gltf")
    ba.add_argument("-o", "--output", required=True, help="output .glb")
    ba.add_argument(
        "--radius",
        type=float,
        default=0.5,
        help="occlusion distance in m (default 0.5)",
    )
    ba.add_argument("--rays", type=int, default=256, help="rays a texel (default 256)")
    ba.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    ba.add_argument(
        "--size",
        type=int,
        default=512,
        metavar="PX",
        help="occlusion texture side per primitive (default 512)",
    )
    ba.add_argument("--force", action="store_true", help="overwrite the output")
    ba.set_defaults(func=cmd_bake_ao)
    for command in (r, g, i, d, po, ln, li, lm, b, ba):
        _add_verbose(command)
    from ..reference.shadows import add_compare_command

    add_compare_command(sub, _add_scene_args, _add_verbose)
    return p


def cmd_post(args) -> int:
    from ..postprocess import post_file

    from ..io import check_readable

    _check_outputs(args, {"-o": (args.output, "image", (".png", ".exr"))})
    check_readable(args.input)
    if args.lut is not None:
        check_readable(args.lut, "--lut")
    bloom = _bloom_preset(args.bloom)
    auto = None
    if args.auto_exposure:
        from ..effects.exposure import AutoExposure

        auto = AutoExposure()
    grading = None
    if args.lut:
        from ..effects.grading import Grading

        grading = Grading(space=args.lut_space)
    stats = post_file(
        args.input,
        args.output,
        overwrite=args.force,
        bits=args.bits,
        output_space=args.output_space,
        exposure=args.exposure,
        ev100=args.ev100,
        auto_exposure=auto,
        bloom=bloom,
        tonemap=args.tonemap,
        lut=args.lut,
        grading=grading,
        input_space=args.input_space,
    )
    extra = ""
    if "exposure_ev100" in stats:
        extra += f", auto exposure EV100 {stats['exposure_ev100']:.2f}"
    if stats.get("nonfinite_pixels"):
        extra += f", {stats['nonfinite_pixels']} NaN/Inf pixels zeroed"
    from ..effects.tonemap import DEFAULT_OPERATOR

    print(
        f"{args.output}: {args.tonemap or DEFAULT_OPERATOR}, {args.output_space}{extra}"
    )
    return 0


def cmd_lut(args) -> int:
    from ..effects import grading as g

    if args.lut_command == "neutral":
        _check_outputs(args, {"-o": (args.output, "strip", (".png",))})
        g.write_neutral_strip(args.output, args.layout, overwrite=args.force)
        print(
            f"{args.output}: neutral {args.layout} strip; grade it, then "
            f"`ember lut import {args.output} -o look.cube`"
        )
        return 0
    from ..io import check_readable

    _check_outputs(args, {"-o": (args.output, "LUT", (".cube", ".3dl"))})
    if args.lut_command == "import":
        check_readable(args.strip)
    else:
        check_readable(args.reference)
        if args.source is not None:
            check_readable(args.source)
    if args.lut_command == "import":
        lut = g.lut_from_strip(args.strip)
    else:
        lut = g.lut_match_files(args.reference, args.source, size=args.size)
    g.write_lut(lut, args.output, overwrite=args.force)
    print(f"{args.output}: {lut.size}^3 LUT, {lut.space} space")
    return 0


def cmd_bench(args) -> int:
    from ..bench import run_cli

    # -v after the benchmark's name belongs to ember, not to the benchmark.
    rest = [a for a in args.rest if a not in ("-v", "--verbose")]
    if len(rest) != len(args.rest):
        log.setLevel(logging.INFO)
    return run_cli(args.what, rest)


class _WarningFormatter(logging.Formatter):
    def format(self, record):
        level = "warning" if record.levelno >= logging.WARNING else "info"
        return f"ember: {level}: {record.getMessage()}"


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_WarningFormatter())
    saved = (log.propagate, log.level)
    log.addHandler(handler)
    log.propagate = False
    try:
        args = build_parser().parse_args(argv)
        log.setLevel(logging.INFO if args.verbose else logging.WARNING)
        _check_demo_lights(args)
        from ..imageio import image_pixel_budget

        with image_pixel_budget(getattr(args, "max_image_pixels", None)):
            return args.func(args)
    except InputError as exc:
        print(f"ember: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except EmberError as exc:
        print(f"ember: error: {_one_line(exc)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("ember: error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # an internal failure, still one line
        print(
            f"ember: error: internal: {type(exc).__name__}: {_one_line(exc)}",
            file=sys.stderr,
        )
        if "-v" in (argv or sys.argv) or "--verbose" in (argv or sys.argv):
            raise
        return 1
    finally:
        log.removeHandler(handler)
        log.propagate, log.level = saved


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
