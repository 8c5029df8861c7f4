"""Procedural test scenes: the arcade courtyard demo and a many-objects benchmark.

Both are built from :mod:`ember.scene.shapes` and numpy alone, so they need no
asset files, and both are deterministic: the same arguments give byte-identical
arrays and the same lights, materials and transforms.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ember.errors import InputError
from ember.scene import shapes
from ember.scene.model import (
    Camera,
    Light,
    Material,
    Mesh,
    Node,
    Primitive,
    Sampler,
    Scene,
    Texture,
    TextureRef,
)

__all__ = [
    "MAIN_CAMERA_EYE",
    "MAIN_CAMERA_TARGET",
    "checker_texture",
    "demo_scene",
    "grille_texture",
    "many_objects_scene",
]

#: Where the demo's ``"main"`` camera stands and what it looks at (metres).
MAIN_CAMERA_EYE = (0.5, 3.2, 14.0)
MAIN_CAMERA_TARGET = (0.0, 1.4, -20.0)

_SKY = (0.30, 0.42, 0.65)
_GROUND = (0.10, 0.09, 0.08)
_SUN_COLOR = (1.0, 0.95, 0.86)
_SUN_LUX = 3.0

# Courtyard layout, shared by the builders and the point-light scatter.
_COLUMN_X = 10.0  # the two colonnades run along Z at x = -10 and x = +10
_COLUMN_Z = tuple(8.0 - 4.0 * k for k in range(8))  # 8 ... -20, 4 m bays
_COLUMN_TOP = 3.8
_WALL_Z = -22.0  # back wall centre line
_OUTER_X = 13.5  # outer walls of the two covered walkways
_COURT_Z = (-21.0, 9.5)


def _yaw(angle: float) -> tuple[float, float, float, float]:
    """Quaternion for a rotation of ``angle`` radians about +Y."""
    return (0.0, math.sin(0.5 * angle), 0.0, math.cos(0.5 * angle))


def _pitch(angle: float) -> tuple[float, float, float, float]:
    """Quaternion for a rotation of ``angle`` radians about +X."""
    return (math.sin(0.5 * angle), 0.0, 0.0, math.cos(0.5 * angle))


def _sun_direction(elevation_deg: float, azimuth_deg: float) -> np.ndarray:
    """Unit vector from the ground towards the sun; azimuth from +Z towards +X."""
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    return np.array(
        [math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)]
    )


def _sun_node(direction: np.ndarray) -> Node:
    eye = direction * 100.0
    return Node(
        name="sun",
        translation=tuple(eye.tolist()),
        rotation=shapes.look_at_rotation(eye, (0.0, 0.0, 0.0)),
        light=Light(
            kind="directional",
            color=_SUN_COLOR,
            intensity=_SUN_LUX,
            cast_shadows=True,
            name="sun",
        ),
    )


def _camera_node(
    name: str,
    eye: Sequence[float],
    target: Sequence[float],
    yfov: float,
) -> Node:
    return Node(
        name=name,
        translation=tuple(float(v) for v in eye),
        rotation=shapes.look_at_rotation(eye, target),
        camera=Camera(yfov=yfov, name=name),
    )


def checker_texture(
    size: int = 256, checks: int = 4, grout: int = 2, name: str = "paving_checker"
) -> Texture:
    """A high-contrast checkerboard with thin dark grout lines.

    Parameters
    ----------
    size
        Width and height in pixels.
    checks
        Squares along each side of one tile of the texture (even, so it repeats
        seamlessly).
    grout
        Width of the grout lines in pixels, centred on the square borders
        (including the texture edge, so tiling keeps the same width).
    name
        The texture's name.

    Returns
    -------
    Texture
        An sRGB texture with a repeating sampler.
    """
    if checks % 2 or size % checks:
        raise InputError("checks must be even and divide size")
    cell = size // checks
    i = np.arange(size)
    square = i // cell
    parity = (square[:, None] + square[None, :]) % 2
    light = np.array([232, 226, 214, 255], np.uint8)
    dark = np.array([40, 40, 46, 255], np.uint8)
    line = np.array([14, 13, 12, 255], np.uint8)
    img = np.where(parity[..., None] == 0, light, dark)
    # Distance in pixels to the nearest square border, half the grout each side.
    off = (i + grout // 2) % cell
    on_line = off < grout
    img[on_line, :] = line
    img[:, on_line] = line
    return Texture(image=img.astype(np.uint8), srgb=True, sampler=Sampler(), name=name)


def grille_texture(size: int = 64, bars: int = 2, bar_px: int = 4) -> Texture:
    """A cut-out grille: opaque thin bars on a transparent background.

    Parameters
    ----------
    size
        Width and height in pixels.
    bars
        Vertical bars per tile; one horizontal bar runs along the top.
    bar_px
        Bar width in pixels.

    Returns
    -------
    Texture
        An sRGB texture whose alpha is 255 on the bars and 0 elsewhere, for a
        ``MASK`` material.
    """
    i = np.arange(size)
    pitch = size // bars
    vertical = (i % pitch) < bar_px
    horizontal = i < bar_px
    mask = vertical[None, :] | horizontal[:, None]
    img = np.zeros((size, size, 4), np.uint8)
    img[..., :3] = (34, 34, 38)
    img[..., 3] = np.where(mask, 255, 0)
    return Texture(image=img, srgb=True, sampler=Sampler(), name="grille_alpha")


def _mesh(name: str, *prims: Primitive) -> Mesh:
    return Mesh(primitives=list(prims), name=name)


def _hsv_to_rgb(h: np.ndarray, s: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectorised HSV to RGB, all in [0, 1]."""
    k = np.stack([5.0 + 0 * h, 3.0 + 0 * h, 1.0 + 0 * h], -1)
    t = (k + h[:, None] * 6.0) % 6.0
    return v[:, None] - v[:, None] * s[:, None] * np.clip(
        np.minimum(t, 4.0 - t), 0.0, 1.0
    )


def _point_lights(count: int, seed: int, reach: float | None = None) -> Node:
    """``count`` small coloured point lights scattered through the courtyard.

    All random numbers come from one ``(count, 8)`` draw so that light ``i`` is
    the same whatever ``count`` is (a larger scene adds lights, it does not
    move the existing ones).
    """
    group = Node(name="point_lights")
    if count <= 0:
        return group
    u = np.random.default_rng([seed, 1]).random((count, 8))
    in_walkway = u[:, 0] >= 0.65
    # Two thirds over the open court, the rest in the covered walkways, where
    # they light the columns and arches from the side.
    x_open = -9.2 + 18.4 * u[:, 1]
    side = np.where(u[:, 1] < 0.5, -1.0, 1.0)
    x_walk = side * (_COLUMN_X - 0.4 + (_OUTER_X - _COLUMN_X) * ((2.0 * u[:, 1]) % 1.0))
    x = np.where(in_walkway, x_walk, x_open)
    z = _COURT_Z[0] + (_COURT_Z[1] - _COURT_Z[0]) * u[:, 2]
    y = 0.25 + 1.25 * u[:, 3]
    rgb = _hsv_to_rgb(u[:, 4], 0.75 + 0.25 * u[:, 5], np.ones(count))
    intensity = 2.0 + 4.0 * u[:, 6]
    reaches = (1.5 + 2.5 * u[:, 7]) if reach is None else np.full(count, float(reach))
    pos = np.stack([x, y, z], -1).tolist()
    cols = rgb.tolist()
    ints = intensity.tolist()
    reaches = reaches.tolist()
    group.children = [
        Node(
            name=f"point_light_{i}",
            translation=tuple(pos[i]),
            light=Light(
                kind="point",
                color=tuple(cols[i]),
                intensity=ints[i],
                range=reaches[i],
                cast_shadows=False,
                name=f"point_light_{i}",
            ),
        )
        for i in _progress(count, "demo scene: point lights")
    ]
    return group


#: Light counts from which building the demo scene shows a progress bar (about
#: a second of work: 100,000 lights take 5.4 s on one core).
PROGRESS_FROM = 20_000


def _progress(count: int, desc: str):
    """``range(count)``, with a progress bar on stderr for long builds."""
    if count < PROGRESS_FROM:
        return range(count)
    from tqdm import tqdm

    return tqdm(range(count), desc=desc, unit=" lights", leave=False, mininterval=0.5)


def demo_scene(
    *,
    point_lights: int = 0,
    seed: int = 0,
    point_light_range: float | None = None,
    sun_elevation: float = 40.0,
    sun_azimuth: float = -45.0,
) -> Scene:
    """The arcade courtyard: one scene that exercises every renderer feature.

    Coordinates are glTF's (+Y up, metres); the main camera stands at
    ``MAIN_CAMERA_EYE`` (0.5, 3.2, 14) looking down -Z at ``MAIN_CAMERA_TARGET``
    (0, 1.4, -20). The parts, and what each is for:

    * **Ground** (``"ground"``): a 400 m x 400 m plane at y = 0, so the view
      through the gate reaches a horizon ~200 m away (distance fog, depth
      precision, far shadow cascades).
    * **Paving** (``"paving"``): 27 m x 32 m over x in [-13.5, 13.5],
      z in [-22, 10], with a procedural sRGB checker (0.5 m squares, thin dark
      grout lines, repeat wrap): high-contrast thin edges for aliasing and
      texture filtering, and a receiving surface for shadows.
    * **Colonnades** (``"colonnade_west"``/``"colonnade_east"``): 8 columns
      each at x = -10 and x = +10 (z = 8 ... -20, 4 m apart), cylinders on
      square plinths with capitals, carrying 7 semicircular arches each (tops
      at y = 6), a roof over each walkway and outer walls at x = +-13.5.
      Crevices where columns meet the paving and the arches give contact
      occlusion (SSAO); the arcade shadows test the sun's shadow map.
    * **Back wall** (``"back_wall"``): z = -22, 8 m high, with an arched gate
      6 m wide in the middle (x in [-3, 3], crown at y = 7).
    * **Sight line** (``"sight_line"``): two rows of 21 columns at x = +-2.5
      from z = -30 to z = -150 seen through the gate, and an obelisk 24 m
      high at z = -190: a long receding regular pattern for fog, LOD and
      moire, and depth of field far-field content.
    * **Sphere grid** (``"sphere_grid"``): 15 spheres (radius 0.4) centred at
      x = -4, 5 roughness steps (0.05 ... 1) by metalness 0, 0.5 and 1, one
      row per tier of a stepped pedestal (z = 3.0, 1.8, 0.6): the BRDF and
      image-based ambient response, specular aliasing on smooth spheres.
    * **Glass pane** (``"glass_pane"``): 3 m x 2.4 m at x = 3.2, z = 2.5, a
      ``BLEND`` material (alpha 0.25, roughness 0.05) with a red box and a
      blue torus behind it and the paving and east colonnade beyond:
      transparency sorting and blending over lit, shadowed content.
    * **Grille** (``"grille"``): a 5 m x 2.2 m double-sided ``MASK`` cut-out
      with 1.6 cm bars at z = -13, x in [-7.5, -2.5], behind the spheres:
      alpha testing, thin-feature aliasing, shadow-map alpha.
    * **Railing** (``"railing"``): 53 poles 4 cm thick, 1 m high, every 0.5 m
      along x = -8 from z = 7 to -19, with a thin top rail: sub-pixel
      geometric edges for anti-aliasing and temporal stability.
    * **Emissive panels** (``"emissive_panels"``): four 1.6 m x 2.2 m panels
      on the back wall at x = -8, -5.5, 5.5, 8 (y = 3.2) in red, green, blue
      and amber with ``emissive_strength`` 20-40: bloom and tone mapping.
    * **Sun** (``"sun"``): a warm-white directional light, 3 lux-equivalent,
      ``sun_elevation`` degrees high (40) at ``sun_azimuth`` degrees from +Z
      toward +X (-45: from the front left), casting shadows; a low sun behind
      the back wall (``sun_elevation=8, sun_azimuth=180``) shines through the
      gate toward the camera, for light shafts in volumetric fog.
    * **Point lights** (``"point_lights"``, children ``"point_light_<i>"``):
      ``point_lights`` small saturated lights (2-6 cd, range 1.5-4 m) near the
      ground over the court and in the walkways: clustered/tiled light
      culling, scaling to thousands of lights.
    * **Cameras**: ``"main"`` (yfov 0.9, sees the court, spheres, glass,
      panels and the sight line in one 16:9 view), ``"overview"`` (high
      three-quarter view) and ``"spheres"`` (close-up of the sphere grid).

    Parameters
    ----------
    point_lights
        Number of point lights (0 or more; thousands are fine).
    seed
        Seed for the random parts (the point lights and small variations in
        the distant columns).
    point_light_range
        One range in metres for every point light (> 0), as the many-light
        benchmark uses; None (the default) gives each a range of 1.5-4 m.

    Returns
    -------
    Scene
        The scene, with sky and ground ambient colours set.
    """
    if point_lights < 0:
        raise InputError(f"point_lights must be >= 0, got {point_lights}")
    if point_light_range is not None and not point_light_range > 0:
        raise InputError(f"point_light_range must be > 0, got {point_light_range}")
    rng = np.random.default_rng([seed, 0])

    # Materials.
    ground_mat = Material(
        name="ground",
        base_color_factor=(0.20, 0.23, 0.16, 1.0),
        metallic_factor=0.0,
        roughness_factor=0.95,
    )
    paving_mat = Material(
        name="paving",
        base_color_texture=TextureRef(checker_texture()),
        metallic_factor=0.0,
        roughness_factor=0.55,
    )
    stone = Material(
        name="stone",
        base_color_factor=(0.70, 0.66, 0.58, 1.0),
        metallic_factor=0.0,
        roughness_factor=0.8,
    )
    wall_mat = Material(
        name="wall",
        base_color_factor=(0.60, 0.50, 0.42, 1.0),
        metallic_factor=0.0,
        roughness_factor=0.9,
    )
    roof_mat = Material(
        name="roof",
        base_color_factor=(0.50, 0.25, 0.18, 1.0),
        metallic_factor=0.0,
        roughness_factor=0.85,
    )
    dark_metal = Material(
        name="dark_metal",
        base_color_factor=(0.08, 0.08, 0.09, 1.0),
        metallic_factor=1.0,
        roughness_factor=0.35,
    )
    pedestal_mat = Material(
        name="pedestal",
        base_color_factor=(0.22, 0.22, 0.24, 1.0),
        metallic_factor=0.0,
        roughness_factor=0.5,
    )

    # Ground and paving. The paving floats 1 cm up so it never z-fights.
    ground = Node(
        name="ground",
        mesh=_mesh("ground", shapes.plane((400.0, 400.0), 8, material=ground_mat)),
    )
    paving = Node(
        name="paving",
        translation=(0.0, 0.01, -6.0),
        mesh=_mesh(
            "paving",
            shapes.plane((27.0, 32.0), (1, 1), (13.5, 16.0), material=paving_mat),
        ),
    )

    # One column mesh (plinth, shaft, capital) shared by every column node.
    column_mesh = _mesh(
        "column",
        shapes.transformed(
            shapes.box((0.8, 0.4, 0.8)), (0.0, 0.2, 0.0), material=stone
        ),
        shapes.transformed(
            shapes.cylinder(0.25, 3.2, 32), (0.0, 2.0, 0.0), material=stone
        ),
        shapes.transformed(
            shapes.box((0.7, 0.2, 0.7)), (0.0, 3.7, 0.0), material=stone
        ),
    )
    arch_mesh = _mesh("arch", shapes.arch(4.0, 2.2, 0.35, 0.6, 24, material=stone))
    walk_len = (_COLUMN_Z[0] + 0.4) - _WALL_Z
    walk_mid = 0.5 * ((_COLUMN_Z[0] + 0.4) + _WALL_Z)
    roof_mesh = _mesh(
        "walkway_roof", shapes.box((4.0, 0.3, walk_len), material=roof_mat)
    )
    side_wall_mesh = _mesh(
        "side_wall", shapes.box((0.4, 6.3, walk_len), material=wall_mat)
    )
    colonnades = []
    for side, label in ((-1.0, "west"), (1.0, "east")):
        x = side * _COLUMN_X
        group = Node(name=f"colonnade_{label}")
        for k, z in enumerate(_COLUMN_Z):
            group.children.append(
                Node(
                    name=f"column_{label}_{k}",
                    translation=(x, 0.0, z),
                    mesh=column_mesh,
                )
            )
        for k in range(len(_COLUMN_Z) - 1):
            z = 0.5 * (_COLUMN_Z[k] + _COLUMN_Z[k + 1])
            # The arch's width runs along its X; turn it to run along Z.
            group.children.append(
                Node(
                    name=f"arch_{label}_{k}",
                    translation=(x, _COLUMN_TOP, z),
                    rotation=_yaw(0.5 * math.pi),
                    mesh=arch_mesh,
                )
            )
        group.children.append(
            Node(
                name=f"roof_{label}",
                translation=(side * 11.7, 6.15, walk_mid),
                mesh=roof_mesh,
            )
        )
        group.children.append(
            Node(
                name=f"side_wall_{label}",
                translation=(side * _OUTER_X, 3.15, walk_mid),
                mesh=side_wall_mesh,
            )
        )
        colonnades.append(group)

    # Back wall with an arched gate on the sight line.
    wall_seg = _mesh(
        "back_wall_segment", shapes.box((9.7, 8.0, 0.6), material=wall_mat)
    )
    gate_pier = _mesh("gate_pier", shapes.box((1.0, 4.0, 0.6), material=wall_mat))
    gate_arch = _mesh(
        "gate_arch", shapes.arch(8.0, 4.0, 1.0, 0.6, 32, material=wall_mat)
    )
    back_wall = Node(name="back_wall").add(
        Node(name="back_wall_west", translation=(-8.85, 4.0, _WALL_Z), mesh=wall_seg),
        Node(name="back_wall_east", translation=(8.85, 4.0, _WALL_Z), mesh=wall_seg),
        Node(name="gate_pier_west", translation=(-3.5, 2.0, _WALL_Z), mesh=gate_pier),
        Node(name="gate_pier_east", translation=(3.5, 2.0, _WALL_Z), mesh=gate_pier),
        Node(name="gate_arch", translation=(0.0, 4.0, _WALL_Z), mesh=gate_arch),
    )

    # Long sight line: the same column mesh receding to 150 m, plus a landmark.
    sight = Node(name="sight_line")
    # A few millimetres of jitter keep the rows from being perfectly periodic
    # (as real masonry), while staying deterministic.
    jitter = rng.uniform(-0.03, 0.03, size=(21, 2))
    for k in range(21):
        z = -30.0 - 6.0 * k
        for j, x in enumerate((-2.5, 2.5)):
            sight.children.append(
                Node(
                    name=f"avenue_column_{k}_{j}",
                    translation=(x + float(jitter[k, j]), 0.0, z),
                    mesh=column_mesh,
                )
            )
    sight.children.append(
        Node(
            name="obelisk",
            translation=(0.0, 12.0, -190.0),
            mesh=_mesh("obelisk", shapes.box((4.0, 24.0, 4.0), material=stone)),
        )
    )

    # Sphere grid: roughness along X, metalness per pedestal tier.
    sphere_grid = Node(name="sphere_grid")
    base_sphere = shapes.uv_sphere(0.4, 48, 24)
    roughness = np.linspace(0.05, 1.0, 5)
    metal_rows = (
        (0.0, (0.75, 0.08, 0.06, 1.0)),
        (0.5, (0.90, 0.55, 0.20, 1.0)),
        (1.0, (0.95, 0.93, 0.88, 1.0)),
    )
    for j, (metal, color) in enumerate(metal_rows):
        tier_h = 0.2 + 0.25 * j
        tier_z = 3.0 - 1.2 * j
        sphere_grid.children.append(
            Node(
                name=f"pedestal_tier_{j}",
                translation=(-4.0, 0.5 * tier_h, tier_z),
                mesh=_mesh(
                    f"pedestal_tier_{j}",
                    shapes.box((6.2, tier_h, 1.2), material=pedestal_mat),
                ),
            )
        )
        for i, rough in enumerate(roughness.tolist()):
            mat = Material(
                name=f"sphere_r{i}_m{j}",
                base_color_factor=color,
                metallic_factor=metal,
                roughness_factor=rough,
            )
            sphere_grid.children.append(
                Node(
                    name=f"sphere_r{i}_m{j}",
                    translation=(-4.0 + 1.15 * (i - 2), tier_h + 0.4, tier_z),
                    mesh=_mesh(
                        f"sphere_r{i}_m{j}", shapes.with_material(base_sphere, mat)
                    ),
                )
            )

    # Glass pane with coloured objects behind it.
    glass_mat = Material(
        name="glass",
        base_color_factor=(0.90, 0.95, 1.0, 0.25),
        metallic_factor=0.0,
        roughness_factor=0.05,
        alpha_mode="BLEND",
    )
    glass = Node(name="glass_pane").add(
        Node(
            name="glass",
            translation=(3.2, 1.3, 2.5),
            mesh=_mesh("glass", shapes.box((3.0, 2.4, 0.03), material=glass_mat)),
        ),
        Node(
            name="glass_sill",
            translation=(3.2, 0.05, 2.5),
            mesh=_mesh("glass_sill", shapes.box((3.2, 0.1, 0.15), material=dark_metal)),
        ),
        Node(
            name="behind_glass_box",
            translation=(2.4, 0.4, 0.8),
            rotation=_yaw(0.4),
            mesh=_mesh(
                "behind_glass_box",
                shapes.box(
                    (0.8, 0.8, 0.8),
                    material=Material(
                        name="accent_red",
                        base_color_factor=(0.8, 0.1, 0.08, 1.0),
                        metallic_factor=0.0,
                        roughness_factor=0.4,
                    ),
                ),
            ),
        ),
        Node(
            name="behind_glass_torus",
            translation=(3.9, 0.8, 0.6),
            rotation=_pitch(0.5 * math.pi),
            mesh=_mesh(
                "behind_glass_torus",
                shapes.torus(
                    0.5,
                    0.15,
                    48,
                    24,
                    material=Material(
                        name="accent_blue",
                        base_color_factor=(0.1, 0.25, 0.85, 1.0),
                        metallic_factor=0.0,
                        roughness_factor=0.3,
                    ),
                ),
            ),
        ),
    )

    # Grille: a vertical plane (the plane faces +Y; pitch it to face +Z) with a
    # cut-out alpha texture tiled every 0.25 m.
    grille_mat = Material(
        name="grille",
        base_color_texture=TextureRef(grille_texture()),
        metallic_factor=0.8,
        roughness_factor=0.4,
        alpha_mode="MASK",
        alpha_cutoff=0.5,
        double_sided=True,
    )
    grille = Node(
        name="grille",
        translation=(-5.0, 1.1, -13.0),
        rotation=_pitch(0.5 * math.pi),
        mesh=_mesh(
            "grille", shapes.plane((5.0, 2.2), 1, (20.0, 8.8), material=grille_mat)
        ),
    )

    # Railing: thin white poles against the dark paving squares and the stone.
    rail_mat = Material(
        name="railing",
        base_color_factor=(0.92, 0.92, 0.90, 1.0),
        metallic_factor=0.0,
        roughness_factor=0.4,
    )
    pole_mesh = _mesh(
        "railing_pole",
        shapes.transformed(
            shapes.cylinder(0.02, 1.0, 8), (0.0, 0.5, 0.0), material=rail_mat
        ),
    )
    railing = Node(name="railing")
    pole_z = 7.0 - 0.5 * np.arange(53)
    for k, z in enumerate(pole_z.tolist()):
        railing.children.append(
            Node(name=f"railing_pole_{k}", translation=(-8.0, 0.0, z), mesh=pole_mesh)
        )
    railing.children.append(
        Node(
            name="railing_top",
            translation=(-8.0, 1.0, float(pole_z.mean())),
            mesh=_mesh(
                "railing_top",
                shapes.box(
                    (0.04, 0.04, float(pole_z[0] - pole_z[-1]) + 0.1), material=rail_mat
                ),
            ),
        )
    )

    # Emissive panels on the back wall, facing the court.
    panel_geom = shapes.box((1.6, 2.2, 0.08))
    panels = Node(name="emissive_panels")
    panel_specs = (
        ("red", -8.0, (1.0, 0.15, 0.05), 30.0),
        ("green", -5.5, (0.10, 1.0, 0.20), 25.0),
        ("blue", 5.5, (0.10, 0.35, 1.0), 40.0),
        ("amber", 8.0, (1.0, 0.60, 0.15), 20.0),
    )
    for label, x, color, strength in panel_specs:
        mat = Material(
            name=f"emissive_{label}",
            base_color_factor=(0.02, 0.02, 0.02, 1.0),
            metallic_factor=0.0,
            roughness_factor=0.6,
            emissive_factor=color,
            emissive_strength=strength,
        )
        panels.children.append(
            Node(
                name=f"emissive_panel_{label}",
                translation=(x, 3.2, _WALL_Z + 0.34),
                mesh=_mesh(
                    f"emissive_panel_{label}", shapes.with_material(panel_geom, mat)
                ),
            )
        )

    scene = Scene(name="demo", sky_color=_SKY, ground_color=_GROUND)
    scene.add(
        ground,
        Node(name="courtyard").add(paving, *colonnades, back_wall),
        sight,
        sphere_grid,
        glass,
        grille,
        railing,
        panels,
        _sun_node(_sun_direction(sun_elevation, sun_azimuth)),
        _point_lights(point_lights, seed, point_light_range),
        _camera_node("main", MAIN_CAMERA_EYE, MAIN_CAMERA_TARGET, 0.9),
        _camera_node("overview", (24.0, 30.0, 32.0), (0.0, 0.0, -6.0), 0.9),
        _camera_node("spheres", (-4.0, 2.4, 8.0), (-4.0, 0.7, 1.8), 0.7),
    )
    return scene


def _benchmark_shape(kind: int, rng: np.random.Generator) -> Primitive:
    """A small random shape; ``kind`` cycles through the shape functions."""
    k = kind % 5
    if k == 0:
        return shapes.box(tuple(rng.uniform(0.3, 1.2, 3).tolist()))
    if k == 1:
        return shapes.uv_sphere(float(rng.uniform(0.25, 0.6)), 20, 10)
    if k == 2:
        return shapes.cylinder(
            float(rng.uniform(0.15, 0.4)), float(rng.uniform(0.5, 1.6)), 16
        )
    if k == 3:
        big = float(rng.uniform(0.3, 0.5))
        return shapes.torus(big, float(rng.uniform(0.08, 0.4 * big)), 20, 10)
    width = float(rng.uniform(0.8, 1.4))
    return shapes.arch(
        width,
        float(rng.uniform(0.5, 0.8)) * width,
        0.2 * width,
        float(rng.uniform(0.2, 0.5)),
        8,
    )


def many_objects_scene(
    *, objects: int = 1000, meshes: int = 50, materials: int = 20, seed: int = 0
) -> Scene:
    """A benchmark scene with many nodes, meshes and materials.

    ``meshes`` distinct small meshes (boxes, spheres, cylinders, tori and
    arches of random sizes, 12 to ~400 triangles each) use ``materials``
    materials (mesh ``i`` has material ``i % materials``); ``objects`` nodes,
    each referencing one mesh (every mesh is used when ``objects >= meshes``),
    stand on a jittered grid 2.5 m apart on a ground plane. A sun and a camera
    ``"main"`` looking down at the grid from one side complete it. It measures
    per-draw and per-material overhead rather than shading cost.

    Parameters
    ----------
    objects
        Number of mesh-bearing nodes besides the ground.
    meshes
        Number of distinct meshes (>= 1).
    materials
        Number of distinct materials (>= 1).
    seed
        Seed for the shapes, colours and placement.

    Returns
    -------
    Scene
        The scene. Its ground node is named ``"ground"`` and the objects are
        the children of a node named ``"objects"``.
    """
    if objects < 0 or meshes < 1 or materials < 1:
        raise InputError(
            "many_objects_scene needs objects >= 0, meshes >= 1, materials >= 1; "
            f"got {objects}, {meshes}, {materials}"
        )
    rng = np.random.default_rng([seed, 2])
    hue = (np.arange(materials) / materials + rng.uniform(0, 0.05, materials)) % 1.0
    rgb = _hsv_to_rgb(
        hue, rng.uniform(0.4, 0.9, materials), rng.uniform(0.5, 0.9, materials)
    )
    metal = (rng.random(materials) < 0.3).astype(float)
    rough = rng.uniform(0.15, 0.9, materials)
    mats = [
        Material(
            name=f"material_{i}",
            base_color_factor=(*rgb[i].tolist(), 1.0),
            metallic_factor=float(metal[i]),
            roughness_factor=float(rough[i]),
        )
        for i in range(materials)
    ]
    mesh_list = []
    for i in range(meshes):
        prim = _benchmark_shape(i, rng)
        prim.material = mats[i % materials]
        mesh_list.append(Mesh(primitives=[prim], name=f"mesh_{i}"))
    # Lift each mesh so that it rests on the ground.
    lift = np.array([-float(m.bounds[0][1]) for m in mesh_list])

    side = max(1, math.ceil(math.sqrt(max(objects, 1))))
    spacing = 2.5
    extent = side * spacing
    which = rng.permutation(np.arange(objects) % meshes)
    cell = np.arange(objects)
    gx = (cell % side - 0.5 * (side - 1)) * spacing
    gz = (cell // side - 0.5 * (side - 1)) * spacing
    jit = rng.uniform(-0.5, 0.5, (objects, 2))
    yaw = rng.uniform(0.0, 2.0 * math.pi, objects)
    scl = rng.uniform(0.8, 1.25, objects)
    xs = (gx + jit[:, 0]).tolist()
    zs = (gz + jit[:, 1]).tolist()
    ys = (lift[which] * scl).tolist()
    group = Node(name="objects")
    group.children = [
        Node(
            name=f"object_{n}",
            translation=(xs[n], ys[n], zs[n]),
            rotation=_yaw(float(yaw[n])),
            scale=(float(scl[n]),) * 3,
            mesh=mesh_list[int(which[n])],
        )
        for n in range(objects)
    ]
    ground = Node(
        name="ground",
        mesh=_mesh(
            "ground",
            shapes.plane(
                (extent + 40.0, extent + 40.0),
                1,
                material=Material(
                    name="ground",
                    base_color_factor=(0.3, 0.3, 0.3, 1.0),
                    metallic_factor=0.0,
                    roughness_factor=0.9,
                ),
            ),
        ),
    )
    scene = Scene(name="many_objects", sky_color=_SKY, ground_color=_GROUND)
    eye = (0.0, 0.45 * extent + 2.0, 0.8 * extent + 2.0)
    scene.add(
        ground,
        group,
        _sun_node(_sun_direction(45.0, -30.0)),
        _camera_node("main", eye, (0.0, 0.0, -0.1 * extent), 0.9),
    )
    return scene
