"""Baked ambient occlusion (:class:`ember.ao.Baked`): nothing is computed per
frame. The occlusion was ray-traced offline into the materials' occlusion
textures (``ember bake-ao``, :func:`ember.ao.bake.bake_ao`), which the shared
surface shading already applies, so the lighting keeps the neutral
screen-space term. The texture made here is only what the ``ao`` output
shows: the opaque meshes drawn again where the depth equals the geometry
stage's, each writing its material's occlusion (texture times strength, 1
without a texture); the background is 1.
"""

from __future__ import annotations

__all__ = ["AO_FORMAT", "add"]

#: The ``ao`` output's format, as every method's.
AO_FORMAT = "r16float"


def add(f, settings, depth, normals):
    """The ``ao`` output of baked AO: the materials' occlusion at each pixel
    (``r16float``, full size, 1 = open, also where no surface is drawn).
    ``settings``' radius and resolution were the bake's; the frame's depth is
    the one tested against, and ``normals`` are not needed."""
    from ..paths.stages import redraw_opaque, redraw_pipeline

    return redraw_opaque(
        f,
        "baked_ao",
        "baked_ao",
        AO_FORMAT,
        lambda bt: redraw_pipeline(
            f,
            "baked-ao",
            "ember.ao",
            "baked.wgsl",
            {},
            fragment="fs_baked_ao",
            fmt=AO_FORMAT,
            alpha_mask=bt.alpha_mask,
            double_sided=bt.double_sided,
        ),
        clear=(1.0, 0.0, 0.0, 0.0),
    )
