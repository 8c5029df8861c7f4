"""The white furnace: image-based lighting's energy check.

A white sphere (base colour 1) in a uniform white environment (radiance 1 in
every direction) must send back exactly what it receives: every pixel of it
has outgoing radiance 1, whatever its roughness and metalness, when the
lighting conserves energy and loses none. Single-scattering GGX loses the
light that would scatter more than once between microfacets, most on rough
metals; the DFG table's multiple-scattering compensation (Fdez-Aguera 2019)
puts it back. A dielectric's diffuse lobe takes what its specular lobe does
not reflect, so it too returns 1.

:func:`white_furnace` renders one sphere per roughness and metalness through
the renderer's own IBL (its prefilter, DFG table and surface shading, on any
rendering path) and reports the mean HDR radiance over the sphere's pixels.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["METALLIC", "ROUGHNESS", "FurnaceResult", "white_furnace"]

#: Perceptual roughness of the spheres ``ember compare furnace`` renders.
ROUGHNESS = (0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875, 1.0)
#: Metalness of the spheres (a white dielectric and a white metal).
METALLIC = (0.0, 1.0)


@dataclass
class FurnaceResult:
    """One sphere: its settings, the mean outgoing radiance over its pixels
    (1.0 is exact) and the lowest and highest pixel."""

    roughness: float
    metallic: float
    value: float
    low: float
    high: float
    pixels: int


def _sphere_scene(roughness: float, metallic: float):
    from ..scene.model import Material, Mesh, Node, Scene
    from ..scene.shapes import uv_sphere

    mat = Material(
        name=f"white r{roughness:g} m{metallic:g}",
        base_color_factor=(1.0, 1.0, 1.0, 1.0),
        metallic_factor=float(metallic),
        roughness_factor=float(roughness),
    )
    sphere = uv_sphere(1.0, 96, 48, material=mat)
    scene = Scene(name="white furnace", sky_color=(0, 0, 0), ground_color=(0, 0, 0))
    return scene.add(Node(name="sphere", mesh=Mesh([sphere], name="sphere")))


def white_furnace(
    roughness=ROUGHNESS,
    metallic=METALLIC,
    *,
    size: int = 96,
    path: str = "forward",
    energy_compensation: bool = True,
    env_size: int = 64,
) -> list[FurnaceResult]:
    """Render the white furnace spheres and measure what they send back.

    Parameters
    ----------
    roughness, metallic
        The spheres: one per pair, perceptual roughness and metalness in 0-1.
    size
        Frame side in pixels (the sphere covers about 60% of it).
    path
        The rendering path that shades them.
    energy_compensation
        The environment's multiple-scattering compensation (off to measure
        what it adds).
    env_size
        Face size of the white environment's radiance cube.
    """
    from ..environment.settings import Environment
    from ..imageio import write_hdr
    from ..paths.common import look_at
    from ..renderer import CameraSpec, Renderer
    from ..scene.model import Camera
    from ..view import View

    if isinstance(size, bool) or not isinstance(size, int) or not 16 <= size <= 1024:
        raise InputError(f"white furnace: size must be 16-1024 pixels, got {size!r}")
    pairs = [(float(r), float(m)) for m in metallic for r in roughness]
    for r, m in pairs:
        if not (0.0 <= r <= 1.0 and 0.0 <= m <= 1.0):
            raise InputError(
                f"white furnace: roughness and metallic must be in 0-1, got {r}, {m}"
            )
    results = []
    with tempfile.TemporaryDirectory(prefix="ember-furnace-") as tmp:
        white = Path(tmp) / "white.hdr"
        write_hdr(white, np.ones((32, 64, 3), np.float32))
        env = Environment(
            white,
            background=(0.0, 0.0, 0.0),
            size=env_size,
            energy_compensation=energy_compensation,
        )
        view = View(
            path=path,
            environment=env,
            shadows=None,
            default_lights=False,
            aovs=("hdr", "depth"),
            gpu_timing=False,
        )
        renderer = Renderer(size, size, view)
        # A 1 m sphere 4 m away in a 0.5 rad field of view.
        cam = CameraSpec(
            look_at(np.array([0.0, 0.0, 4.0]), np.zeros(3)),
            Camera(yfov=0.5, znear=1.0, zfar=10.0),
            "furnace",
        )
        for r, m in pairs:
            frame = renderer.render(_sphere_scene(r, m), cam)
            mask = np.isfinite(frame.depth) & (frame.depth < 9.0)
            rgb = frame.hdr[..., :3][mask].astype(np.float64).mean(axis=1)
            results.append(
                FurnaceResult(
                    roughness=r,
                    metallic=m,
                    value=float(rgb.mean()),
                    low=float(rgb.min()),
                    high=float(rgb.max()),
                    pixels=int(mask.sum()),
                )
            )
    return results


def add_furnace_command(csub, add_verbose) -> None:
    """Register ``ember compare furnace``."""
    from ..view import PATHS

    s = csub.add_parser(
        "furnace",
        help="white spheres in a uniform white environment (1.0 is exact)",
    )
    s.add_argument(
        "--path",
        choices=PATHS,
        default="forward",
        help="rendering path that shades the spheres (default forward)",
    )
    s.add_argument(
        "--no-compensation",
        action="store_true",
        help="without the multiple-scattering energy compensation",
    )
    s.add_argument(
        "--json",
        metavar="PATH",
        help='write {"results": [{"roughness", "metallic", "value"}]}',
    )
    s.add_argument("--force", action="store_true", help="overwrite existing files")
    s.set_defaults(func=cmd_compare_furnace)
    add_verbose(s)


def cmd_compare_furnace(args) -> int:
    from ..cli.main import _check_outputs
    from ..io import write_atomic

    _check_outputs(args, {"--json": (args.json, "comparison", (".json",))})
    results = white_furnace(
        path=args.path, energy_compensation=not args.no_compensation
    )
    comp = "without" if args.no_compensation else "with"
    print(f"white furnace, {args.path} path, {comp} energy compensation:")
    for r in results:
        print(
            f"  roughness {r.roughness:.3f} metallic {r.metallic:g}: mean "
            f"{r.value:.4f} ({100 * (r.value - 1):+.2f}%), pixels {r.low:.4f}-"
            f"{r.high:.4f}"
        )
    if args.json:
        doc = {
            "results": [
                {"roughness": r.roughness, "metallic": r.metallic, "value": r.value}
                for r in results
            ]
        }
        write_atomic(args.json, json.dumps(doc, indent=2) + "\n")
    return 0
