"""The post chain: one ordered list of named stages, used by the renderer and
by :func:`ember.post` alike.

:data:`POST_STAGES` runs in the order the engines that got it right use
(Filament's PostProcessManager, Bevy's core-pipeline order): exposure is metered
and bloom is added on scene-linear HDR, grading happens in ACEScct before the
tone map (or on the display image after it), then the display transform. Each
stage is a function ``(f, post, color) -> color`` that returns its input
unchanged when its settings are off; a user's pass placed ``after="bloom"``
runs right after the bloom stage, whether or not bloom is on. Effects take
their sizes from the handles they read, so the chain works on any input size.

Anti-aliasing sits at two points of the same list: ``taa`` first (temporal
anti-aliasing on scene-linear HDR, before exposure is metered and bloom is
added, as in Filament and Unreal), ``fxaa`` last, on the display image (FXAA,
or TAA's optional sharpening).
Supersampling's resolve runs before the chain (it changes the image's size).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = ["POST_STAGES", "Post", "PostStage", "post_from_view"]


@dataclass
class Post:
    """What the post chain does with one frame's colour.

    Attributes
    ----------
    exposure_ev
        Fixed exposure in stops applied at the display transform (compensation
        plus a manual camera exposure).
    auto_exposure
        :class:`~ember.effects.exposure.AutoExposure` or None.
    bloom
        :class:`~ember.effects.bloom.Bloom` or None.
    lut
        A :class:`~ember.effects.grading.Lut3D` or None.
    grading
        :class:`~ember.effects.grading.Grading` (where the LUT applies).
    tonemap
        The :class:`~ember.effects.tonemap.Tonemap` of the display transform
        (its ``exposure_ev`` and ``format`` are set by the chain).
    display_format
        The display image's format.
    working_format
        Format of the graded HDR image (and of the tone map's output when a
        display-space LUT follows it).
    bloom_format
        Format of bloom's intermediates and result.
    aa
        The view's anti-aliasing (:mod:`ember.aa`) or None; the chain runs
        the ``taa`` and ``fxaa`` methods.
    stats
        Filled as the chain runs: ``bloom_stats`` (NaN/Inf counts), and the
        automatic exposure's state handle under ``exposure_state``.
    """

    exposure_ev: float = 0.0
    auto_exposure: Any = None
    bloom: Any = None
    lut: Any = None
    grading: Any = None
    tonemap: Any = None
    display_format: str = "rgba8unorm"
    working_format: str = "rgba16float"
    bloom_format: str = "rgba16float"
    aa: Any = None
    stats: dict = field(default_factory=dict)

    @property
    def display_grade(self) -> bool:
        """Whether the LUT applies after the display transform."""
        return self.lut is not None and self.grading.space == "display"

    def display_transform(self):
        """The :class:`~ember.effects.tonemap.Tonemap` of the display transform:
        ``tonemap`` with this chain's exposure and output format."""
        key = (self.exposure_ev, self.display_grade, self.display_format)
        cached = self.__dict__.get("_display_transform")
        if cached is None or cached[0] != key or cached[2] is not self.tonemap:
            fmt = self.working_format if self.display_grade else self.display_format
            cached = (
                key,
                dataclasses.replace(
                    self.tonemap, exposure_ev=self.exposure_ev, format=fmt
                ),
                self.tonemap,
            )
            self.__dict__["_display_transform"] = cached
        return cached[1]


@dataclass(frozen=True)
class PostStage:
    """One named stage of the chain: ``add(f, post, color) -> color``."""

    name: str
    add: Callable[[Any, Post, Any], Any]


def _taa(f, post: Post, color):
    if getattr(post.aa, "method", None) != "taa":
        return color
    from ..aa.taa import add_taa

    return add_taa(f, post.aa, color)


def _fxaa(f, post: Post, color):
    method = getattr(post.aa, "method", None)
    if method == "taa" and post.aa.sharpen > 0.0:
        # TAA's optional sharpening: CAS on the display image
        from ..effects.cas import ContrastAdaptiveSharpening

        return ContrastAdaptiveSharpening(sharpness=post.aa.sharpen).add(f, color)
    if method == "smaa":
        from ..aa.smaa import add_smaa

        return add_smaa(f, post.aa, color)
    if method != "fxaa":
        return color
    from ..aa.fxaa import add_fxaa

    return add_fxaa(f, post.aa, color)


def _auto_exposure(f, post: Post, color):
    if post.auto_exposure is not None:
        from ..effects.exposure import add_auto_exposure

        post.stats["exposure_state"] = add_auto_exposure(f, color, post.auto_exposure)
    return color


def _bloom(f, post: Post, color):
    if post.bloom is None:
        return color
    from ..effects.bloom import BloomStats, add_bloom

    post.stats["bloom_stats"] = BloomStats()
    return add_bloom(
        f,
        color,
        post.bloom,
        stats=post.stats["bloom_stats"],
        working_format=post.bloom_format,
    )


def _grading(f, post: Post, color):
    if post.lut is None or post.grading.space != "acescct":
        return color
    from ..effects.grading import add_grading

    return add_grading(
        f, color, post.lut, post.grading, output_format=post.working_format
    )


def _tonemap(f, post: Post, color):
    from ..effects.tonemap import add_tonemap

    return add_tonemap(
        f,
        color,
        post.display_transform(),
        name="display_transform",
        exposure_state=post.stats.get("exposure_state"),
    )


def _display_grading(f, post: Post, color):
    if not post.display_grade:
        return color
    from ..effects.grading import add_grading

    return add_grading(
        f,
        color,
        post.lut,
        post.grading,
        output_format=post.display_format,
        name="display_grading",
    )


#: The chain, in order.
POST_STAGES: tuple[PostStage, ...] = (
    PostStage("taa", _taa),
    PostStage("auto_exposure", _auto_exposure),
    PostStage("bloom", _bloom),
    PostStage("grading", _grading),
    PostStage("tonemap", _tonemap),
    PostStage("display_grading", _display_grading),
    PostStage("fxaa", _fxaa),
)


def manual_exposure_ev(view) -> float:
    """The view's fixed exposure in stops: ``exposure`` plus the camera's
    ``log2(1 / (1.2 * 2**EV100))`` when it has a manual camera exposure."""
    ev = view.exposure
    if view.camera_exposure is not None:
        from ..effects.exposure import exposure_scale

        ev += math.log2(exposure_scale(view.camera_exposure.manual_ev100()))
    return ev


def pre_exposure(view, lights=()) -> float:
    """The factor the lit passes write radiance with (pre-exposure, as
    Filament and Unreal do), so that the rgba16float HDR targets hold exposed
    values and radiance in physical units (a sun of 100,000 lux, highlights
    far above 65504) does not saturate them.

    A fixed exposure is its own pre-exposure. Under automatic exposure the
    previous frame's adapted scale is copied in on the GPU
    (:func:`~ember.effects.exposure.add_pre_exposure_copy`); this is the
    first frame's, before anything is metered: the exposure of a mid-grey
    (18%) surface facing the brightest directional light of ``lights``
    (:class:`~ember.scene.model.Light`), within the automatic exposure's EV100
    limits, or 1 without one.
    """
    auto = view.auto_exposure
    if auto is None:
        return 2.0 ** manual_exposure_ev(view)
    lux = max(
        (
            lt.intensity
            * (0.2126 * lt.color[0] + 0.7152 * lt.color[1] + 0.0722 * lt.color[2])
            for lt in lights
            if lt.kind == "directional"
        ),
        default=0.0,
    )
    if not lux > 0.0:
        return 1.0
    from ..effects.exposure import K, exposure_scale

    ev = math.log2(0.18 * lux / math.pi * 100.0 / K) - view.exposure
    return exposure_scale(min(max(ev, auto.min_ev100), auto.max_ev100))


def post_from_view(view, lut=None) -> Post:
    """The :class:`Post` of a :class:`~ember.View` (``lut`` is its LUT, read).

    The HDR colour is pre-exposed (:func:`pre_exposure`): a fixed exposure is
    already in it, so the chain applies none; automatic exposure's
    compensation (``exposure``) is applied at tone mapping. Bloom's threshold
    stays in scene units: its bright pass scales it by the frame's
    pre-exposure on the GPU."""
    from ..effects.tonemap import Tonemap

    ev = view.exposure if view.auto_exposure is not None else 0.0
    bloom = view.bloom
    tonemap = view.tonemap
    if isinstance(tonemap, str):
        tonemap = Tonemap(operator=tonemap)
    elif tonemap.output != "srgb":
        from ..errors import InputError

        raise InputError(
            f"View.tonemap: a renderer's display image is sRGB; output "
            f"{tonemap.output!r} is for ember.post and `ember post`"
        )
    return Post(
        exposure_ev=ev,
        auto_exposure=view.auto_exposure,
        bloom=bloom,
        lut=lut,
        grading=view.grading if lut is None else view.grading.for_lut(lut),
        tonemap=tonemap,
        display_format="rgba8unorm",
        aa=view.aa,
    )
