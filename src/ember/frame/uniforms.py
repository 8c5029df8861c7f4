"""The frame's uniform block and light records, declared once.

:data:`FRAME_UNIFORMS` and :data:`LIGHT` are the Python twins of the structs in
``shaders/common/frame_types.wgsl``; :func:`frame_uniforms` and
:func:`pack_lights` fill them by member name, and a test checks each
declaration against the WGSL file (names, types, offsets and size).
"""

from __future__ import annotations

import numpy as np

from .post import pre_exposure

from ..gpu.layout import Struct

__all__ = ["FRAME_UNIFORMS", "LIGHT", "frame_uniforms", "pack_lights"]

_FRAME_WGSL = ("ember.shaders", "common/frame_types.wgsl")

FRAME_UNIFORMS = Struct(
    "FrameUniforms",
    [
        ("view", "mat4x4f"),
        ("proj", "mat4x4f"),
        ("view_proj", "mat4x4f"),
        ("inv_view_proj", "mat4x4f"),
        ("shadow_view_proj", "mat4x4f"),
        ("prev_view_proj", "mat4x4f"),
        ("camera_pos", "vec4f"),
        ("sun_dir", "vec4f"),
        ("sun_color", "vec4f"),
        ("sky_color", "vec4f"),
        ("ground_color", "vec4f"),
        ("shadow_params", "vec4f"),
        ("viewport", "vec4f"),
        ("jitter", "vec4f"),
        ("counts", "vec4u"),
        ("time", "vec4f"),
        ("shadow_cascades", "array<mat4x4f, 4>"),
        ("shadow_splits", "vec4f"),
        ("shadow_depth_bias", "vec4f"),
        ("shadow_normal_bias", "vec4f"),
        ("shadow_cascade", "vec4f"),
        ("shadow_texel", "vec4f"),
        ("shadow_depth_range", "vec4f"),
        ("shadow_pcss", "vec4f"),
        ("env_params", "vec4f"),
        ("env_background", "vec4f"),
        ("env_sun_dir", "vec4f"),
        ("env_sun", "vec4f"),
        ("fog_params", "vec4f"),
        ("fog_color", "vec4f"),
        ("fog_layer0", "vec4f"),
        ("fog_layer1", "vec4f"),
        ("fog_extra", "vec4f"),
        ("fog_grid", "vec4f"),
    ],
    wgsl=_FRAME_WGSL,
)

LIGHT = Struct(
    "Light",
    [
        ("position_range", "vec4f"),
        ("color_kind", "vec4f"),
        ("direction_scale", "vec4f"),
        ("spot_offset", "vec4f"),
    ],
    uniform=False,
    wgsl=_FRAME_WGSL,
)

KIND_CODE = {"directional": 0, "point": 1, "spot": 2}


def frame_uniforms(
    prep,
    sg,
    settings,
    *,
    frame_index: int = 0,
    time: float = 0.0,
    delta_time: float = 0.0,
    prev_view_proj: np.ndarray | None = None,
    jitter=(0.0, 0.0, 0.0, 0.0),
    lod_bias: float = 0.0,
    environment=None,
    out=None,
) -> np.ndarray:
    """One :data:`FRAME_UNIFORMS` record for a prepared frame.

    Parameters
    ----------
    prep
        The frame's :class:`~ember.paths.common.FramePrep` (camera, shadow fit).
    sg
        The uploaded scene (sun, sky colours, light counts).
    settings
        The :class:`~ember.View` (exposure, shadow biases).
    frame_index, time, delta_time
        The frame's clock.
    prev_view_proj
        The previous frame's unjittered view-projection (this frame's when
        None: no camera motion).
    jitter
        This frame's and the previous frame's projection offsets in NDC.
    lod_bias
        Added to the material textures' mip level (TAA's negative bias).
    environment
        The view's :class:`~ember.environment.maps.ViewEnvironment` (its
        maps' last mip, the background's, its scale), or None.
    out
        A :class:`~ember.gpu.layout.StructWriter` of :data:`FRAME_UNIFORMS` to
        fill (a renderer keeps one); a new one when None.

    Returns
    -------
    numpy.ndarray
        The record (``out.record``).
    """
    w = out if out is not None else FRAME_UNIFORMS.writer()
    w.clear()
    w.matrix("view", prep.view)
    w.matrix("proj", prep.proj)
    w.matrix("view_proj", prep.view_proj)
    w.matrix("inv_view_proj", np.linalg.inv(prep.view_proj))
    w.matrix("shadow_view_proj", prep.shadow_view_proj)
    w.matrix(
        "prev_view_proj", prep.view_proj if prev_view_proj is None else prev_view_proj
    )
    cam = w["camera_pos"]
    cam[:3] = prep.camera_pos
    lights = [lt for lt, _ in sg.lights]
    if sg.sun is not None:
        lights.append(sg.sun[0])
    cam[3] = pre_exposure(settings, lights)
    if sg.sun is not None:
        light, world = sg.sun
        d = world[:3, 2]  # toward the sun: the light shines down -Z
        sun = w["sun_dir"]
        sun[:3] = d / np.linalg.norm(d)
        sun[3] = 1.0
        col = w["sun_color"]
        col[:3] = np.asarray(light.color) * light.intensity
        col[3] = 1.0 if prep.shadow_enabled else 0.0
    w["sky_color"][:3] = sg.scene.sky_color
    w["ground_color"][:3] = sg.scene.ground_color
    if settings.shadows is not None and prep.shadow_enabled:
        sh = settings.shadows
        res = sh.resolution
        cascades = w["shadow_cascades"]
        for i, svp in enumerate(prep.shadow_cascades):
            cascades[i] = svp.T
            # The orthographic scale is along the light's rows, so read it as the
            # length of each row's 3x3 part, not one entry of the rotated matrix.
            radius = 1.0 / max(float(np.linalg.norm(svp[0, :3])), 1e-12)
            depth_range = 1.0 / max(float(np.linalg.norm(svp[2, :3])), 1e-12)
            texel_world = 2.0 * radius / res
            w["shadow_depth_bias"][i] = sh.depth_bias * texel_world / depth_range
            w["shadow_normal_bias"][i] = sh.normal_bias * texel_world
            w["shadow_texel"][i] = texel_world
            w["shadow_depth_range"][i] = depth_range
        n = len(prep.shadow_cascades)
        w["shadow_splits"][:n] = prep.shadow_splits
        w["shadow_params"] = (
            1.0 / res,
            w["shadow_depth_bias"][0],
            w["shadow_normal_bias"][0],
            sh.pcf_radius,
        )
        half = (sh.pcf_kernel - 1) // 2
        w["shadow_cascade"] = (n, sh.blend, float(sh.debug_cascades), half)
        # The sun's disc spreads a penumbra this wide a metre behind a blocker.
        spread = 2.0 * np.tan(np.radians(sh.sun_angle) / 2.0)
        w["shadow_pcss"] = (float(sh.pcss), spread, 0.0, 0.0)
    w["viewport"] = (prep.width, prep.height, 1.0 / prep.width, 1.0 / prep.height)
    w["jitter"] = jitter
    w["counts"] = (sg.light_count, sg.global_light_count, frame_index, 0)
    w["time"] = (time, delta_time, 2.0**lod_bias, 0.0)
    env = getattr(settings, "environment", None)
    if env is not None and environment is not None:
        maps = environment.maps
        a = np.radians(env.rotation_deg)
        scale = env.intensity * environment.scale
        w["env_params"] = (scale, np.cos(a), np.sin(a), maps.mip_count - 1)
        if env.background == "map":
            w["env_background"] = (0.0, 0.0, 0.0, 0.0)
        elif env.background == "blur":
            w["env_background"] = (0.0, 0.0, 0.0, maps.lod(env.background_blur))
        else:
            w["env_background"] = (*env.background, -1.0)
        if env.background == "map":
            from ..environment.maps import SUN_DISC_RADIUS_DEG

            cos_r = np.cos(np.radians(SUN_DISC_RADIUS_DEG))
            w["env_sun_dir"] = (*environment.sun_dir, cos_r)
            w["env_sun"] = (*environment.sun_radiance, 0.0)
    fog = getattr(settings, "fog", None)
    if fog is not None:
        _pack_fog(w, fog)
    return w.record


def _pack_fog(w, fog) -> None:
    """The fog's members of :data:`FRAME_UNIFORMS` (``common/fog.wgsl``)."""
    from ..effects.fog import DEPTH_MODES

    if fog.method == "volumetric":
        n = fog.grid[2]
        per_log = (n - 1) / float(np.log(fog.far / fog.near))
        w["fog_params"] = (3.0, 0.0, 0.0, -1.0)
        w["fog_grid"] = (fog.near, fog.far, n, per_log)
        return
    kind = {"depth": 1.0, "height": 2.0}[fog.method]
    mode = float(DEPTH_MODES.index(fog.mode)) if fog.method == "depth" else 0.0
    cutoff = -1.0 if fog.cutoff is None else fog.cutoff
    w["fog_params"] = (kind, mode, fog.start, cutoff)
    if fog.color == "sky":
        w["fog_color"] = (0.0, 0.0, 0.0, 1.0)
    else:
        w["fog_color"] = (*fog.color, 0.0)
    if fog.method == "depth":
        w["fog_layer0"] = (fog.density, fog.end, 0.0, 0.0)
    else:
        layers = fog.layers
        w["fog_layer0"] = (*layers[0], 0.0)
        if len(layers) > 1:
            w["fog_layer1"] = (*layers[1], 0.0)
    w["fog_extra"] = (
        fog.max_opacity,
        fog.sky_distance,
        fog.sun_scattering,
        fog.sun_exponent,
    )


def pack_lights(lights) -> np.ndarray:
    """:data:`LIGHT` records (at least one) for ``[(Light, world matrix)]``."""
    n = len(lights)
    out = LIGHT.array(max(n, 1))
    if not n:
        return out
    worlds = np.array([w for _, w in lights], np.float64).reshape(n, 4, 4)
    d = -worlds[:, :3, 2]
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    out["position_range"][:, :3] = worlds[:, :3, 3]
    out["position_range"][:, 3] = [lt.range or 0.0 for lt, _ in lights]
    out["color_kind"][:, :3] = [
        np.asarray(lt.color, np.float64) * lt.intensity for lt, _ in lights
    ]
    out["color_kind"][:, 3] = [KIND_CODE[lt.kind] for lt, _ in lights]
    out["direction_scale"][:, :3] = d
    # No shadow until the frame's local-shadow stage assigns atlas tiles.
    out["spot_offset"][:, 1] = -1.0
    for i, (lt, _) in enumerate(lights):
        if lt.kind == "spot":
            # KHR_lights_punctual's angular attenuation as a scale and offset.
            cos_outer = np.cos(lt.outer_cone_angle)
            cos_inner = np.cos(lt.inner_cone_angle)
            scale = 1.0 / max(1e-4, cos_inner - cos_outer)
            out["direction_scale"][i, 3] = scale
            out["spot_offset"][i, 0] = -cos_outer * scale
    return out
