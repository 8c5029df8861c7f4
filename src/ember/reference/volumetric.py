"""A ground truth for volumetric fog's single scattering: each pixel's view
ray is marched on the CPU through the same medium (the global height fog and
the fog volumes, noise included) in ``steps`` stratified steps, with the
sun's visibility at every step from a shadow ray against the scene's real
triangles (Embree through ``embreex``, the ``reference`` extra), the same
Henyey-Greenstein phase and the sky's ambient light. Each step adds the
energy-conserving integral of its own light over its own extinction, as the
froxel integration does, so the two differ only by the grid's sampling.

The march ends at the first opaque or cut-out surface, or at the grid's far
end (``VolumetricFog.far``) in view depth, where the GPU's grid ends too.
The lights are the froxels': the sun shadowed, other directional lights
unshadowed (with ``local_lights``). Point and spot lights are not traced
here: the reference refuses a scene with them while ``local_lights`` is on.

:func:`compare_volumetric_fog` renders the same view on the GPU (clear and
fogged, after the temporal blend has settled) and reports the mean absolute
error of the fogged display image against ``clear * T + S`` from the march,
both through the view's tone mapper, in 8-bit steps.
"""

from __future__ import annotations


import numpy as np

from ..effects.fog import _one_minus_exp_over, henyey_greenstein
from ..errors import InputError
from .shadows import _camera_rays, _Geometry

__all__ = ["compare_volumetric_fog", "fog_density", "reference_volumetric_fog"]


def _hash3(i: np.ndarray) -> np.ndarray:
    """``froxels.wgsl``'s ``hash3`` of integer lattice points ``(..., 3)``."""
    m = np.uint64(0xFFFFFFFF)
    u = (i.astype(np.int64) & 0xFFFFFFFF).astype(np.uint64)
    h = (
        (u[..., 0] * np.uint64(73856093))
        ^ (u[..., 1] * np.uint64(19349663))
        ^ (u[..., 2] * np.uint64(83492791))
    ) & m
    h = ((h ^ (h >> np.uint64(13))) * np.uint64(1274126177)) & m
    h = h ^ (h >> np.uint64(16))
    return (h & np.uint64(0xFFFFFF)).astype(np.float64) / 16777215.0


def _value_noise(p: np.ndarray) -> np.ndarray:
    i = np.floor(p).astype(np.int64)
    f = p - i
    u = f * f * (3.0 - 2.0 * f)

    def h(dx, dy, dz):
        return _hash3(i + np.array([dx, dy, dz]))

    def lerp(a, b, t):
        return a + (b - a) * t

    a = lerp(
        lerp(h(0, 0, 0), h(1, 0, 0), u[..., 0]),
        lerp(h(0, 1, 0), h(1, 1, 0), u[..., 0]),
        u[..., 1],
    )
    b = lerp(
        lerp(h(0, 0, 1), h(1, 0, 1), u[..., 0]),
        lerp(h(0, 1, 1), h(1, 1, 1), u[..., 0]),
        u[..., 1],
    )
    return lerp(a, b, u[..., 2])


def fog_density(p: np.ndarray, fog) -> np.ndarray:
    """The medium's extinction (1/m) at world positions ``(..., 3)``: the
    global height fog plus the volumes (``froxels.wgsl``'s ``fog_density``)."""
    p = np.asarray(p, np.float64)
    d = fog.density * np.exp(-fog.falloff * np.maximum(p[..., 1] - fog.height, 0.0))
    for v in fog.volumes:
        q = (p - np.asarray(v.center)) / (0.5 * np.asarray(v.size))
        if v.shape == "sphere":
            m = np.linalg.norm(q, axis=-1)
        else:
            m = np.abs(q).max(axis=-1)
        inside = np.clip((1.0 - m) / max(v.falloff, 1e-4), 0.0, 1.0)
        noise = 1.0
        if v.noise > 0.0:
            noise = 1.0 + (_value_noise(p / v.noise_scale) - 1.0) * v.noise
        d = d + v.density * inside * noise
    return d


def _directional_lights(scene, fog, shadows: bool, default_lights: bool):
    """``[(toward the light, radiance, shadowed)]`` as the froxels see them:
    the sun (the first shadow-casting directional light, or the default sun
    of a scene without lights) shadowed, and with ``local_lights`` the other
    directional lights unshadowed. Point and spot lights are refused."""
    from ..paths.scene_gpu import default_sun

    nodes = {id(light): node.name for node, light, _ in scene.lights()}
    found = [(light, world) for _, light, world in scene.lights()]
    sun = next(
        (x for x in found if x[0].kind == "directional" and x[0].cast_shadows), None
    )
    if not found and default_lights:
        sun = default_sun()

    def entry(light, world, shadowed):
        to = world[:3, 2] / np.linalg.norm(world[:3, 2])
        return to, np.asarray(light.color, np.float64) * light.intensity, shadowed

    out = [] if sun is None else [entry(*sun, shadows and sun[0].cast_shadows)]
    for light, world in found:
        if sun is not None and light is sun[0]:
            continue
        if light.kind != "directional":
            if fog.local_lights and light.intensity > 0.0:
                raise InputError(
                    "the volumetric fog reference traces directional lights only; "
                    f"the scene has a {light.kind} light "
                    f"(node {nodes[id(light)]!r}): turn VolumetricFog.local_lights "
                    "off to compare"
                )
        elif fog.local_lights:
            out.append(entry(light, world, False))
    return out


def reference_volumetric_fog(
    scene,
    fog,
    spec,
    width: int,
    height: int,
    *,
    shadows: bool = True,
    default_lights: bool = True,
    steps: int = 512,
    seed: int = 0,
    progress: bool = False,
):
    """Ray-march ``fog`` through ``scene`` from camera ``spec`` for a
    ``width`` x ``height`` image.

    Returns
    -------
    (transmittance, inscatter)
        ``(H, W)`` transmittance and ``(H, W, 3)`` in-scattered radiance (the
        scene's units, not pre-exposed) from the camera to each pixel's
        surface or the grid's far end.
    """
    if steps < 1:
        raise InputError(f"steps must be >= 1, got {steps}")
    suns = _directional_lights(scene, fog, shadows, default_lights)
    geo = _Geometry(scene)
    o, d = _camera_rays(spec, width, height)
    hit, _ = geo.first_hit(("opaque", "mask"), o, d)
    end = np.minimum(hit, fog.far)  # view depth: d's view-space z is -1
    stretch = np.linalg.norm(d, axis=1)
    unit = d / stretch[:, None]
    ambient = 0.5 * (np.asarray(scene.sky_color) + np.asarray(scene.ground_color))
    ambient = ambient * fog.ambient
    albedo = np.asarray(fog.albedo)
    g = fog.anisotropy
    n = len(o)
    t = np.ones(n)
    light_in = np.zeros((n, 3))
    rng = np.random.default_rng(seed)
    seg = end / steps * stretch  # metres a step
    phases = [henyey_greenstein(unit @ to, g) for to, _, _ in suns]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=steps, desc="fog reference", unit=" steps", leave=False)
    for k in range(steps):
        depth = (k + rng.random(n)) / steps * end
        p = o + d * depth[:, None]
        sigma = fog_density(p, fog)
        light = np.broadcast_to(ambient, (n, 3)).copy()
        live = np.flatnonzero(sigma > 0.0)
        for (to, radiance, shadowed), phase in zip(suns, phases, strict=True):
            vis = np.ones(n)
            if shadowed and len(live):
                org = p[live]
                eps = 1e-4 * (1.0 + np.abs(org).max(axis=1))
                org = org + to * eps[:, None]
                ts, _ = geo.first_hit(
                    ("opaque", "mask"),
                    org,
                    np.ascontiguousarray(np.broadcast_to(to, org.shape)),
                )
                vis[live] = ~np.isfinite(ts)
            light += radiance * (vis * phase)[:, None]
        x = sigma * seg
        light_in += (t * sigma * seg * _one_minus_exp_over(x))[:, None] * albedo * light
        t *= np.exp(-x)
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return t.reshape(height, width), light_in.reshape(height, width, 3)


def compare_volumetric_fog(
    scene,
    view,
    camera,
    width: int,
    height: int,
    *,
    steps: int = 512,
    frames: int = 16,
    progress: bool = False,
) -> dict:
    """The froxel fog of ``view`` against the march, in the display image.

    ``frames`` frames of the still view are rendered first, so that the
    temporal blend has settled. Returns ``{"mae": ..., "mae_8bit": ...,
    "gpu": display image, "reference": display image}``: the mean absolute
    error over the pixels and channels of the sRGB-encoded images (0-1, and
    in 8-bit steps), both through the view's tone mapper.
    """
    import dataclasses

    from ..renderer import Renderer, _resolve_camera
    from . import tonemap

    fog = view.fog
    if getattr(fog, "method", None) != "volumetric":
        raise InputError("compare fog needs View.fog = VolumetricFog(...)")
    if not isinstance(view.tonemap, str):
        raise InputError("compare fog takes a tone mapper by name (View.tonemap)")
    spec = _resolve_camera(scene, camera)
    base = dataclasses.replace(view, aovs=("hdr",), aa=None)
    clear = Renderer(width, height, dataclasses.replace(base, fog=None)).render(
        scene, spec
    )
    r = Renderer(width, height, base)
    for _ in range(max(frames, 1)):
        fogged = r.render(scene, spec)
    tr, ins = reference_volumetric_fog(
        scene,
        fog,
        spec,
        width,
        height,
        shadows=view.shadows is not None,
        default_lights=view.default_lights,
        steps=steps,
        progress=progress,
    )
    scale = 2.0**view.exposure
    want = clear.hdr[..., :3] * tr[..., None] + ins
    a = tonemap.apply(fogged.hdr[..., :3], view.tonemap, exposure=scale)
    b = tonemap.apply(want, view.tonemap, exposure=scale)
    mae = float(np.abs(a - b).mean())
    return {"mae": mae, "mae_8bit": 255.0 * mae, "gpu": a, "reference": b}


#: The largest comparison (the march casts ``steps`` shadow rays a pixel).
MAX_COMPARE_PIXELS = 640 * 360


def add_compare_fog_command(csub, add_scene_args, add_verbose) -> None:
    """Register ``ember compare fog``."""
    s = csub.add_parser(
        "fog",
        help="volumetric fog against a CPU ray march with shadow rays",
    )
    add_scene_args(s)
    s.set_defaults(size="160x90")
    s.add_argument(
        "--steps", type=int, default=512, help="march steps a pixel (default 512)"
    )
    s.add_argument(
        "--frames",
        type=int,
        default=16,
        help="frames rendered first, for the temporal blend to settle (default 16)",
    )
    s.add_argument(
        "--sun",
        metavar="ELEVATION,AZIMUTH",
        help="the demo scene's sun, degrees (e.g. 8,180: low, behind the gate)",
    )
    s.add_argument("--json", metavar="PATH", help='write {"size", "grid", "mae_8bit"}')
    s.add_argument(
        "-o", "--output", metavar="PNG", help="write GPU | reference | error x 8"
    )
    s.add_argument("--force", action="store_true", help="overwrite existing files")
    s.set_defaults(func=cmd_compare_fog)
    add_verbose(s)


def cmd_compare_fog(args) -> int:
    import dataclasses
    import json

    from ..cli.main import _check_demo_lights, _check_outputs, _load_scene, _view
    from ..effects.fog import VolumetricFog
    from ..io import write_atomic
    from ..options import parse_size
    from .shadows import _embree, have_ray_caster

    _check_outputs(
        args,
        {
            "--json": (args.json, "comparison", (".json",)),
            "-o": (args.output, "comparison image", (".png",)),
        },
    )
    w, h = parse_size(args.size)
    if w * h > MAX_COMPARE_PIXELS:
        raise InputError(
            f"--size {args.size}: the march casts --steps shadow rays a pixel; "
            f"compare at most {MAX_COMPARE_PIXELS:,} pixels (640x360)"
        )
    if not 1 <= args.steps <= 4096:
        raise InputError(f"--steps must be 1-4096, got {args.steps}")
    if not 1 <= args.frames <= 1000:
        raise InputError(f"--frames must be 1-1000, got {args.frames}")
    _check_demo_lights(args)
    if not have_ray_caster():
        _embree()  # raises the one-line error naming the extra
    view = _view(args)
    if getattr(view.fog, "method", None) != "volumetric":
        view = dataclasses.replace(view, fog=VolumetricFog())
    if args.sun is not None:
        if args.scene is not None:
            raise InputError("--sun applies to the built-in demo scene only")
        try:
            el, az = (float(x) for x in args.sun.split(","))
        except ValueError:
            raise InputError(
                f"--sun: expected ELEVATION,AZIMUTH in degrees, got {args.sun!r}"
            ) from None
        if not (-90.0 <= el <= 90.0 and -360.0 <= az <= 360.0):
            raise InputError(
                f"--sun: elevation -90-90 and azimuth -360-360, got {args.sun}"
            )
        import ember

        scene = ember.demo_scene(
            point_lights=args.demo_lights, sun_elevation=el, sun_azimuth=az
        )
    else:
        scene = _load_scene(args)
    res = compare_volumetric_fog(
        scene,
        view,
        args.camera,
        w,
        h,
        steps=args.steps,
        frames=args.frames,
        progress=True,
    )
    gx, gy, gz = view.fog.grid
    print(
        f"volumetric fog, grid {gx}x{gy}x{gz}, at {w}x{h} against a {args.steps}-step "
        f"march with shadow rays: mean absolute error {res['mae_8bit']:.2f}/255 in "
        "the display image"
    )
    if args.json:
        doc = {"size": [w, h], "grid": [gx, gy, gz], "mae_8bit": res["mae_8bit"]}
        write_atomic(args.json, json.dumps(doc, indent=2) + "\n")
    if args.output:
        from PIL import Image

        err = np.abs(res["gpu"] - res["reference"]) * 8.0
        sheet = np.concatenate([res["gpu"], res["reference"], err], axis=1)
        img = (np.clip(sheet, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        import io

        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="PNG")
        write_atomic(args.output, buf.getvalue())
    return 0
