"""GTAO (Jimenez, Wu, Pesce and Jarabo 2016; XeGTAO's practical form):
``gtao.wgsl``, then the shared depth-aware blur and upsample
(:mod:`ember.ao.common`).

:func:`add_gtao` is the pass itself, returning the raw visibility and, when
``Gtao.bent_normals`` is set and a later pass reads them, the bent normals
(``rgba16float``: the visibility in r, the world-space cosine-weighted mean
unoccluded direction in gba), computed in the same horizon search; without a
reader the pass skips that target. Under ``View(ao=Gtao(bent_normals=True))``
that buffer, blurred and upsampled as a whole, is the frame's AO, and the
lighting's specular occlusion reads its bent normal (``AO_BENT`` in
``common/environment.wgsl``).

The numpy functions here mirror the shader's per-slice closed forms, for the
tests and for anyone checking them by hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frame.passes import _declare, _resolve, fullscreen_pipeline
from ..gpu.layout import Struct
from ..gpu.shaders import load_wgsl
from ..graph import TextureDesc
from .common import (
    AO_FORMAT,
    BENT_AO_FORMAT,
    BLUR_RADIUS,
    BLUR_SIGMA,
    add_ao_pass,
    ao_size,
    finish,
)
from .history import finish_accumulated

__all__ = [
    "BENT_FORMAT",
    "SAMPLE_POWER",
    "GtaoTextures",
    "add",
    "add_gtao",
    "multi_bounce",
    "open_slice",
    "pull_per_step",
    "slice_bent",
    "slice_visibility",
]

#: The bent-normal target's format (the AO in r, the bent normal in gba).
BENT_FORMAT = BENT_AO_FORMAT

#: Horizon samples along a slice sit at lerp(1 px, radius, s ** SAMPLE_POWER)
#: for s uniform in (0, 1], crowded toward the centre (XeGTAO uses a power
#: of 2). Against the reference at 320x180 (4 slices of 8 steps, no
#: thickness) powers 1, 1.5 and 2 gave mean absolute errors 0.0135, 0.0137,
#: 0.0141 on the demo, 0.0366, 0.0359, 0.0357 on Sponza and 0.0300, 0.0283,
#: 0.0283 on DamagedHelmet; against a corner's closed form (where the horizon
#: sits near the radius, which crowded samples reach last) 0.0102, 0.0146,
#: 0.0188. 1.5 is good on both.
SAMPLE_POWER = 1.5

PARAMS = Struct("GtaoParams", [("ao", "vec4f")], wgsl=("ember.ao", "gtao.wgsl"))


@dataclass(frozen=True)
class GtaoTextures:
    """The GTAO pass's targets: ``ao`` (raw, before the blur) and
    ``bent_normals`` (None unless ``Gtao.bent_normals``)."""

    ao: object
    bent_normals: object | None


def pull_per_step(thickness: float, steps: int) -> float:
    """The fraction of the gap to a lower sample that the horizon gives up at
    each step: ``thickness`` is the fraction it gives up over a whole side of
    ``steps`` samples below it, so the heuristic does not strengthen with the
    step count."""
    return 1.0 - (1.0 - float(thickness)) ** (1.0 / steps)


def _arc(h, gamma):
    # the paper's closed form, one side: integral over [0, h] of
    # cos(theta - gamma) sin(theta)
    return 0.25 * (np.cos(gamma) + 2.0 * h * np.sin(gamma) - np.cos(2.0 * h - gamma))


def slice_visibility(h_neg, h_pos, gamma):
    """The cosine-weighted visibility of a slice between horizons at angles
    ``h_neg`` <= 0 <= ``h_pos`` from the view vector, for a projected normal
    at angle ``gamma`` (all radians, broadcast; the projected normal's length
    not applied): the integral over [h_neg, h_pos] of cos(theta - gamma)
    |sin(theta)|."""
    h_neg, h_pos, gamma = np.broadcast_arrays(
        *(np.asarray(x, np.float64) for x in (h_neg, h_pos, gamma))
    )
    return _arc(h_pos, gamma) + _arc(-h_neg, -gamma)


def open_slice(gamma):
    """:func:`slice_visibility` with the horizons at the hemisphere's edges,
    gamma -+ pi/2: cos(gamma) + gamma sin(gamma)."""
    g = np.asarray(gamma, np.float64)
    return np.cos(g) + g * np.sin(g)


def slice_bent(h_neg, h_pos, gamma):
    """``(..., 2)``: the slice's unnormalized cosine-weighted mean unoccluded
    direction in its (view vector, slice direction) coordinates: the integrals
    over [h_neg, h_pos] of cos(theta - gamma) |sin(theta)| times (cos theta,
    sin theta)."""

    def arc(h, g):
        c, s = np.cos(h), np.sin(h)
        v = np.cos(g) * (1 - c**3) / 3 + np.sin(g) * s**3 / 3
        d = np.cos(g) * s**3 / 3 + np.sin(g) * (2 / 3 - c + c**3 / 3)
        return v, d

    h_neg, h_pos, gamma = np.broadcast_arrays(
        *(np.asarray(x, np.float64) for x in (h_neg, h_pos, gamma))
    )
    pv, pd = arc(h_pos, gamma)
    nv, nd = arc(-h_neg, -gamma)
    return np.stack([pv + nv, pd - nd], axis=-1)


def multi_bounce(v, albedo):
    """Jimenez et al. 2016's multi-bounce fit: visibility ``v``
    after interreflections off a surface of diffuse ``albedo`` (broadcast),
    never below ``v``. The shader's ``gtao_multi_bounce``."""
    v = np.asarray(v, np.float64)
    albedo = np.asarray(albedo, np.float64)
    a = 2.0404 * albedo - 0.3324
    b = -4.7951 * albedo + 0.6417
    c = 2.7552 * albedo + 0.6903
    return np.maximum(v, ((a * v + b) * v + c) * v)


def _values(settings, bent: bool) -> dict:
    return {
        "SLICES": settings.slices,
        "STEPS": settings.steps,
        "SAMPLE_POWER": float(SAMPLE_POWER),
        "BENT": bent,
    }


def _params(f, settings, size) -> np.ndarray:
    return PARAMS.pack(
        ao=(
            settings.radius,
            pull_per_step(settings.thickness, settings.steps),
            f.width / size[0],
            0.0,
        )
    )


def _pipeline(f, settings, bent: bool, name: str):
    vals = _values(settings, bent)
    entry = "fs_bent" if bent else "fs_main"
    return fullscreen_pipeline(
        f,
        ("gtao.wgsl", entry, tuple(sorted(vals.items()))),
        code=lambda: load_wgsl("ember.ao", "gtao.wgsl", vals),
        targets=[AO_FORMAT, BENT_FORMAT] if bent else [AO_FORMAT],
        label=name,
        entry=entry,
    )


def _add_bent_pass(f, name: str, settings, depth, normals, size) -> GtaoTextures:
    """The GTAO pass with a second, optional target for the bent normals: when
    no surviving pass reads them the graph drops that write and the pass runs
    the one-target variant."""
    bindings = {
        0: depth,
        1: normals,
        2: f.frame_uniforms,
        3: _params(f, settings, size),
        4: f.sampler("nearest"),
    }
    w, h = size

    def setup(b):
        _declare(b, bindings)
        ao = b.write(
            b.create_texture(name, TextureDesc(width=w, height=h, format=AO_FORMAT))
        )
        bent = b.write(
            b.create_texture(
                f"{name}_bent_normals",
                TextureDesc(width=w, height=h, format=BENT_FORMAT),
            ),
            optional=True,
        )
        return GtaoTextures(ao, bent)

    def execute(ctx, out: GtaoTextures):
        with_bent = ctx.has(out.bent_normals)
        pipe = _pipeline(f, settings, with_bent, name)
        entries, key = _resolve(f, ctx, name, bindings)
        bg = f.bind_group(
            (name, pipe, *key),
            lambda: f.device.create_bind_group(
                label=name, layout=pipe.get_bind_group_layout(0), entries=entries
            ),
        )
        views = [ctx.view(out.ao)] + ([ctx.view(out.bent_normals)] if with_bent else [])
        rp = ctx.begin_render_pass(
            color_attachments=[
                {
                    "view": view,
                    "load_op": "clear",
                    "store_op": "store",
                    "clear_value": (0.0, 0.0, 0.0, 0.0),
                }
                for view in views
            ]
        )
        rp.set_pipeline(pipe)
        rp.set_bind_group(0, bg)
        rp.draw(3)
        rp.end()

    return f.add_pass(name, setup, execute)


def add_gtao(f, settings, depth, normals, *, name: str = "gtao") -> GtaoTextures:
    """The GTAO pass at the settings' resolution: the raw visibility (before
    the blur and upsample) and, with ``settings.bent_normals``, the bent
    normals at the same resolution."""
    size = ao_size(f, settings)
    if settings.bent_normals:
        return _add_bent_pass(f, name, settings, depth, normals, size)
    raw = add_ao_pass(
        f,
        name,
        file="gtao.wgsl",
        params=_params(f, settings, size),
        depth=depth,
        normals=normals,
        size=size,
        values=_values(settings, False),
        extra={4: f.sampler("nearest")},
    )
    return GtaoTextures(raw, None)


def add(f, settings, depth, normals):
    """GTAO at the settings' resolution, blurred and upsampled: the AO texture
    handle (the plain visibility; the multi-bounce fit needs the albedo and
    belongs to the lighting). With ``settings.bent_normals`` it is the
    :data:`~ember.ao.common.BENT_AO_FORMAT` buffer, the bent normal blurred
    and upsampled with the AO, which the lighting's specular occlusion
    reads."""
    out = add_gtao(f, settings, depth, normals)
    # Under TAA the frames are jittered and the slices turn: accumulate them
    # (bent normals are not accumulated, so they keep the single frame's).
    taa = getattr(f.view.aa, "method", None) == "taa" and not settings.bent_normals
    if settings.temporal or taa:
        return finish_accumulated(
            f,
            settings,
            out.ao,
            depth,
            normals,
            name="gtao",
            fresh=f.scene.moved,
            radius=BLUR_RADIUS,
            sigma=BLUR_SIGMA,
        )
    raw = out.ao if out.bent_normals is None else out.bent_normals
    return finish(f, settings, raw, depth, normals, name="gtao")
