"""The frame as data, and the public pass API.

* :mod:`ember.frame.builder` lists a frame's stages top to bottom
  (:data:`STAGES`) and the named points users' passes go at (:data:`POINTS`).
* :class:`FrameResources` names what a stage leaves for later ones (``depth``,
  ``normals``, ``motion``, ``ao``, ``shadow_map``, ``light_grid``, ``hdr``...);
  :class:`History` keeps what lives across frames.
* :class:`FrameContext` is what every pass-building function receives.
* :func:`add_fullscreen_pass` and :func:`add_compute_pass` are the few-line
  way to add a pass; :class:`ScreenPass` and :class:`ComputePass` make one
  from a WGSL file and a settings dataclass, for ``View(passes=[...])``;
  :func:`run_on_image` applies passes to a numpy image; :func:`load_wgsl` and
  :func:`compose` compose WGSL with ember's shared includes
  (``#include <common/fullscreen.wgsl>``, ``<common/frame_types.wgsl>``,
  ``<common/color.wgsl>``) for effects with passes of their own.

See ``docs/custom-pass.md`` for a walk-through.
"""

from __future__ import annotations

from ..effects.image import run_on_image
from ..errors import InputError
from ..gpu.shaders import ShaderError, compose, load_wgsl
from ..graph import BufferDesc, BufferHandle, TextureDesc, TextureHandle
from .builder import POINTS, STAGES
from .context import FrameContext, RenderServices
from .passes import (
    Storage,
    add_compute_pass,
    add_fullscreen_pass,
    compute_pipeline,
    fullscreen_pipeline,
)
from .post import POST_STAGES, Post, PostStage
from .resources import FrameResources, History, HistoryTexture, ShadowMap
from .user import (
    INPUTS,
    Color,
    ComputePass,
    Effect,
    ScreenPass,
    UserPassError,
    WgslPass,
    param,
)

__all__ = [
    "INPUTS",
    "POINTS",
    "POST_STAGES",
    "STAGES",
    "BufferDesc",
    "BufferHandle",
    "Color",
    "ComputePass",
    "Effect",
    "FrameContext",
    "FrameResources",
    "History",
    "HistoryTexture",
    "InputError",
    "Post",
    "PostStage",
    "RenderServices",
    "ScreenPass",
    "ShaderError",
    "ShadowMap",
    "Storage",
    "TextureDesc",
    "TextureHandle",
    "UserPassError",
    "WgslPass",
    "add_compute_pass",
    "add_fullscreen_pass",
    "compose",
    "compute_pipeline",
    "fullscreen_pipeline",
    "load_wgsl",
    "param",
    "run_on_image",
]
