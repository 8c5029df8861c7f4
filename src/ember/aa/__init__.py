"""Anti-aliasing: one setting per method (``View(aa=Taa())``, ``--aa taa``).

``ssaa``
    Supersampling: the whole frame is rendered at ``factor`` x ``factor``
    the output size and filtered down (box, tent, Lanczos-2 or Mitchell) in a
    tone-compressed space, before the post chain (:mod:`ember.aa.ssaa`).
``msaa``
    Multisampling: the forward family's opaque, sky and transparent passes
    draw into 2, 4 or 8 samples a pixel, shaded once a pixel and a triangle,
    and are resolved in a tone-compressed space before the post chain
    (:mod:`ember.aa.msaa`).
``fxaa``
    Lottes' FXAA 3.11 "quality" algorithm on the display image, after the
    display transform (:mod:`ember.aa.fxaa`).
``smaa``
    SMAA 1x (morphological: edges, their patterns' areas, neighbourhood
    blending) on the display image, and SMAA T2x with two jittered frames
    (:mod:`ember.aa.smaa`).
``taa``
    Temporal anti-aliasing: the projection is jittered by a Halton(2, 3)
    sequence and each frame is blended with its reprojected, clipped history
    on scene-linear HDR colour, before bloom (:mod:`ember.aa.taa`).

Each method sits at its named point of the post chain (``ssaa``, ``msaa``
and ``taa`` first, on the HDR colour; ``fxaa`` last, on the display image).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..errors import InputError
from ..settings import check_choice, check_number

__all__ = [
    "CLASSES",
    "METHODS",
    "AntiAliasing",
    "Fxaa",
    "Msaa",
    "Smaa",
    "Ssaa",
    "Taa",
    "aa_from_name",
]


@dataclass(frozen=True, kw_only=True)
class AntiAliasing:
    """What every method shares: its name (``method``)."""

    method: ClassVar[str] = ""

    def _bool(self, name: str) -> None:
        v = getattr(self, name)
        if not isinstance(v, bool):
            raise InputError(
                f"{type(self).__name__}.{name} must be true or false, got {v!r}"
            )


#: The downsampling filters of :class:`Ssaa` and their radii in output pixels.
SSAA_FILTERS = {"box": 0.5, "tent": 1.0, "mitchell": 2.0, "lanczos": 2.0}


@dataclass(frozen=True, kw_only=True)
class Ssaa(AntiAliasing):
    """Supersampling: render at ``factor`` x ``factor`` the output size (2, 3
    or 4; every pass, shadows excepted, runs at that size) and filter down.

    Attributes
    ----------
    factor
        Samples per pixel along each axis, 1-4 (1 renders at the output size:
        no anti-aliasing). Default 2.
    filter
        ``"box"`` (each pixel's own samples), ``"tent"`` (radius 1 pixel),
        ``"mitchell"`` (Mitchell-Netravali B = C = 1/3, radius 2) or
        ``"lanczos"`` (Lanczos-2). Default ``"box"``: against the 16 x 16
        supersampled reference of the demo at 640x360 (``ember compare aa``,
        2 x 2, FLIP) box read 0.0136, Lanczos 0.0208, Mitchell 0.0229 and
        tent 0.0263, no AA 0.0238: the reference is each pixel's area, and
        the wider filters blur beyond it.
    compress
        Filter in a tone-compressed space: each channel above 1 (the display
        range of the pre-exposed colour) rolled off as ``2 - 1/v`` and
        expanded back, so that one very bright sample does not outweigh its
        neighbours and the negative lobes of Mitchell and Lanczos do not ring
        around bright edges (the resolve of Lottes and Karis). False filters
        linear values: the exact area average (box 0.0127 above), with every
        highlight's full weight. Default True.
    """

    method: ClassVar[str] = "ssaa"
    factor: int = 2
    filter: str = "box"
    compress: bool = True

    def __post_init__(self) -> None:
        check_number("Ssaa", "factor", self.factor, 1, 4, integer=True)
        check_choice("Ssaa", "filter", self.filter, tuple(SSAA_FILTERS))
        self._bool("compress")


#: The forward-family paths, whose colour passes rasterise the meshes (the
#: paths MSAA multisamples).
MSAA_PATHS = ("forward", "forward_plus", "clustered")


@dataclass(frozen=True, kw_only=True)
class Msaa(AntiAliasing):
    """Multisample anti-aliasing in the forward-family paths
    (:data:`MSAA_PATHS`): depth, opaque lighting, sky and transparent
    surfaces are drawn into ``samples`` samples a pixel (the fragment shader
    runs once a pixel for each triangle covering one of its samples), then
    resolved to one colour a pixel before the post chain. The deferred,
    tiled and visibility paths shade once a pixel from a G-buffer or IDs,
    where multisampling does not fit, and refuse it.

    Attributes
    ----------
    samples
        Samples a pixel: 2, 4 or 8. WebGPU guarantees 4; 2 and 8 only where
        the adapter offers them for every target format
        (:func:`ember.aa.msaa.supported_samples` says which). Default 4.
    compress
        Resolve in a tone-compressed space, as :attr:`Ssaa.compress`: each
        channel above 1 (the display range of the pre-exposed colour) rolled
        off as ``2 - 1/v`` before the samples are averaged and expanded
        after, so that an edge between a highlight and a dark surface is as
        smooth on screen as any other; False takes the samples' linear mean,
        the exact area average, which the display transform bends so that
        bright edges look stepped again. Default True.
    alpha_to_coverage
        Alpha-masked materials write coverage from their alpha (each sample
        kept where alpha passes its own threshold) instead of cutting whole
        pixels at the cutoff, which smooths foliage and fences. Default True.

    Against the 16 x 16 supersampled reference of the demo at 640x360
    (``ember compare aa``, FLIP): 0.0188 with 4 samples, no AA 0.0238, SSAA
    2 x 2 0.0136. MSAA smooths the geometric edges only; the textures and the
    shading are sampled once a pixel as without AA, and on the demo they
    hold most of the error.
    """

    method: ClassVar[str] = "msaa"
    samples: int = 4
    compress: bool = True
    alpha_to_coverage: bool = True

    def __post_init__(self) -> None:
        check_number("Msaa", "samples", self.samples, 2, 8, integer=True)
        check_choice("Msaa", "samples", self.samples, (2, 4, 8))
        self._bool("compress")
        self._bool("alpha_to_coverage")


#: FXAA 3.11's quality presets: the edge-end search's steps in pixels, each
#: added to the last (the reference's FXAA_QUALITY__P0.. of its presets 12,
#: 15, 29 and 39).
FXAA_PRESETS = {
    "low": (1.0, 1.5, 2.0, 4.0, 12.0),
    "medium": (1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 4.0, 12.0),
    "high": (1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0),
    "extreme": (1.0, 1.0, 1.0, 1.0, 1.0, 1.5, 2.0, 2.0, 2.0, 2.0, 4.0, 8.0),
}


@dataclass(frozen=True, kw_only=True)
class Fxaa(AntiAliasing):
    """FXAA 3.11 (Lottes 2011), the "quality" algorithm, on the display image.

    Attributes
    ----------
    quality
        The edge-end search: ``"low"`` (5 steps), ``"medium"`` (8),
        ``"high"`` (12, the default) or ``"extreme"`` (12, the first five one
        pixel each).
    edge_threshold
        The local contrast below which a pixel is left alone, relative to
        the brightest luma around it, 0.063-0.333. Default 0.166 (the
        reference's default; 0.125 is its "high quality").
    edge_threshold_min
        The same in absolute luma, for dark areas, 0-0.1. Default 0.0833.
    subpixel
        How much sub-pixel aliasing (single-pixel features) is blended away,
        0 (off) to 1 (softest). Default 0.75.
    """

    method: ClassVar[str] = "fxaa"
    quality: str = "high"
    edge_threshold: float = 0.166
    edge_threshold_min: float = 0.0833
    subpixel: float = 0.75

    def __post_init__(self) -> None:
        check_choice("Fxaa", "quality", self.quality, tuple(FXAA_PRESETS))
        check_number("Fxaa", "edge_threshold", self.edge_threshold, 0.063, 0.333)
        check_number("Fxaa", "edge_threshold_min", self.edge_threshold_min, 0.0, 0.1)
        check_number("Fxaa", "subpixel", self.subpixel, 0.0, 1.0)


#: SMAA's quality presets: the luma threshold and the longest edge end
#: search in pixels each way (the reference's presets' thresholds, and twice
#: their search steps, which read two pixels a step).
SMAA_PRESETS = {
    "low": (0.15, 8),
    "medium": (0.1, 16),
    "high": (0.1, 32),
    "ultra": (0.05, 64),
}


@dataclass(frozen=True, kw_only=True)
class Smaa(AntiAliasing):
    """SMAA (Jimenez et al. 2012) on the display image, after the display
    transform; 1x, or T2x with ``temporal``.

    Attributes
    ----------
    quality
        ``"low"``, ``"medium"``, ``"high"`` (default) or ``"ultra"``: the luma
        threshold and the longest edge the search follows
        (:data:`SMAA_PRESETS`).
    threshold
        The luma step that makes an edge, 0.01-0.5, replacing the preset's;
        None (default) keeps it.
    contrast_adaptation
        An edge is kept only where its step is at least 1/this of the
        largest step around the pixel, 1-8; 0 keeps every edge. Default 2
        (the reference's).
    corner_rounding
        How much of a pattern's blend is kept at the corners of shapes (where
        a crossing edge goes on beyond one pixel), 0 (sharp corners) to 1
        (rounded as any step). Default 0.25 (the reference's).
    temporal
        SMAA T2x: the projection alternates between two sub-pixel positions
        a quarter pixel apart along each axis, and each frame's SMAA image is
        averaged with the previous frame's, reprojected by the motion
        vectors and clamped to the neighbourhood. Default False (1x).
    motion_falloff
        T2x: the motion, in pixels a frame, at which the previous frame's
        weight (1/2 when still) falls to 0, 0.5-64. Default 8.

    On aliased straight edges SMAA 1x leaves 0.09-0.58 of the error
    (``tests/aa/test_smaa.py``). On the demo at 640x360 it reads FLIP 0.0363
    against no AA's 0.0238 (``ember compare aa``): the grazing floor's
    checker rows are one pixel high, and their ends are blended as if they
    were the steps of slanted edges.
    """

    method: ClassVar[str] = "smaa"
    quality: str = "high"
    threshold: float | None = None
    contrast_adaptation: float = 2.0
    corner_rounding: float = 0.25
    temporal: bool = False
    motion_falloff: float = 8.0

    def __post_init__(self) -> None:
        check_choice("Smaa", "quality", self.quality, tuple(SMAA_PRESETS))
        if self.threshold is not None:
            check_number("Smaa", "threshold", self.threshold, 0.01, 0.5)
        check_number("Smaa", "contrast_adaptation", self.contrast_adaptation, 0.0, 8.0)
        if 0.0 < self.contrast_adaptation < 1.0:
            raise InputError(
                "Smaa.contrast_adaptation must be 0 (off) or in [1, 8], "
                f"got {self.contrast_adaptation!r}"
            )
        check_number("Smaa", "corner_rounding", self.corner_rounding, 0.0, 1.0)
        self._bool("temporal")
        check_number("Smaa", "motion_falloff", self.motion_falloff, 0.5, 64.0)

    @property
    def still_frames(self) -> int:
        """Frames of a still camera after which the image is established: 2
        for T2x (both sub-pixel positions), else 1."""
        return 2 if self.temporal else 1


@dataclass(frozen=True, kw_only=True)
class Taa(AntiAliasing):
    """Temporal anti-aliasing on the scene-linear HDR colour, before bloom.

    Attributes
    ----------
    blend
        The current frame's weight once a texel's history holds ``1 / blend``
        frames (before that, 1 / frames: a still view averages its first
        frames equally), 0.01-1 (1: no history). Default 1/32.
    motion_blend
        The current frame's weight where the surface moves a pixel a frame
        or more (between, it follows the motion), 0.01-1. Above ``blend``,
        moving surfaces blur less from being resampled but flicker more:
        on ``compare aa``'s pan of the demo at 320x180 (blend 1/16), 1/8
        read a mean FLIP of 0.0371 against 0.0392 and an instability of
        0.0008 against -0.0002 (no AA: 0.0359 and 0.0015). Default 1/32, as
        ``blend``.
    phases
        Length of the Halton(2, 3) jitter sequence, 1-64. Default 32.
    clip_gamma
        Width of the neighbourhood box the history is clipped to, in standard
        deviations of the 3x3 neighbourhood (Salvi's variance clipping), where
        the surface moves a pixel a frame or more, 0.5-4. Default 1.25.
    still_gamma
        The box's width where nothing moves (between the two it follows the
        motion), 0.5-8. Default 6.
    depth_reject
        Relative difference between the history's depth and the point's
        previous depth beyond which the history is another surface (a
        disocclusion) and is dropped, 0.001-1. Default 0.05.
    mip_bias
        Added to the material textures' mip level, -3 to 0. The jittered
        frames average over each pixel's area themselves, so textures
        filtered to the whole pixel footprint would be blurred twice. Default
        -1.25 (FSR 2 advises -1 at native resolution).
    luma_weight
        Weigh the blend by 1 / max(1, largest channel), which damps the
        flicker of very bright, small highlights but darkens the edges of
        bright surfaces against a linear average of the samples. Default
        False.
    filter_sharpness
        k > 0 weighs this frame's 3x3 samples by ``exp(-k d^2)`` of their
        distance ``d`` in pixels to the pixel's centre (their jittered
        positions), as Karis' reconstruction filter does (k = 2.29 is near
        its Blackman-Harris, and blurs); 0 takes each pixel's own sample,
        0-20. Default 12: the frame's estimate stays at the pixel's centre
        whatever the jitter, steadier under motion and, still, closer to the
        reference (figures below).
    render_scale
        Temporal upscaling (as FSR 2 and Unreal's TSR): every pass before the
        post chain runs at this fraction of the output size along each axis,
        0.5-1, and TAA reconstructs the output from the jittered frames, its
        history at the output size; the mip bias falls by the octaves it
        renders below the output. Default 1 (native).
    lock_frames
        Thin-feature protection (as FSR 2's locks): a texel where this
        frame shows a line thinner than a pixel (a luma ridge across the 3x3
        neighbourhood) keeps its history through the disocclusion test and
        the tight clip of moving surfaces for this many frames, 0-64, so that
        a line the jitter misses in some frames does not flicker or vanish;
        0 turns it off. Default 16 (figures in ``tests/aa/test_aa.py``).
    reactive
        The current frame's weight where a transparent surface covers the
        pixel, scaled by its alpha (the transparent pass writes the largest
        alpha over each pixel: a reactive mask), 0-1; 0 leaves transparent
        surfaces to the history, which the opaque surface's motion vectors
        move, so a moving glass pane smears. Default 1 (figures in
        ``tests/aa/test_aa.py``).
    sharpen
        Contrast Adaptive Sharpening of the display image after TAA (at the
        ``fxaa`` point, :class:`ember.effects.cas.ContrastAdaptiveSharpening`
        with this ``sharpness``), 0-1; 0 (default) for none. CAS sharpens a
        little even at its lowest strength, so 0 leaves it out.

    The history is reset on resize and by :meth:`ember.Renderer.reset_history`
    (a camera cut). With GTAO on, TAA turns on GTAO's own temporal
    accumulation (``Gtao.temporal``).

    The defaults were measured with ``ember compare aa`` (FLIP against the 16
    x 16 supersampled reference of the demo at 640x360, a still camera): 0.0119
    with them (0.0114 with the thin-feature locks, added since), SSAA 3 x 3
    0.0115, no AA 0.0238. One change at a time: 16
    phases 0.0149, blend 1/16 0.0129, still_gamma 4 0.0124 and 1.25 (the
    moving box everywhere) 0.0188, mip_bias -1 0.0129 and 0 0.0228,
    luma_weight 0.0139, filter_sharpness 0 0.0134 and 4 0.0167, a 16-bit
    history (``taa.HISTORY_FORMAT``) 0.0159. On the pan,
    blend 1/16 (with motion_blend 1/16) flickered: instability 0.0003 against
    -0.00025 (no AA 0.00045).
    """

    method: ClassVar[str] = "taa"
    blend: float = 0.03125
    motion_blend: float = 0.03125
    phases: int = 32
    clip_gamma: float = 1.25
    still_gamma: float = 6.0
    depth_reject: float = 0.05
    mip_bias: float = -1.25
    luma_weight: bool = False
    filter_sharpness: float = 12.0
    render_scale: float = 1.0
    lock_frames: int = 16
    reactive: float = 1.0
    sharpen: float = 0.0

    def __post_init__(self) -> None:
        check_number("Taa", "blend", self.blend, 0.01, 1.0)
        check_number("Taa", "motion_blend", self.motion_blend, 0.01, 1.0)
        check_number("Taa", "phases", self.phases, 1, 64, integer=True)
        check_number("Taa", "clip_gamma", self.clip_gamma, 0.5, 4.0)
        check_number("Taa", "still_gamma", self.still_gamma, 0.5, 8.0)
        check_number("Taa", "depth_reject", self.depth_reject, 0.001, 1.0)
        check_number("Taa", "mip_bias", self.mip_bias, -3.0, 0.0)
        self._bool("luma_weight")
        check_number("Taa", "filter_sharpness", self.filter_sharpness, 0.0, 20.0)
        check_number("Taa", "render_scale", self.render_scale, 0.5, 1.0)
        check_number("Taa", "lock_frames", self.lock_frames, 0, 64, integer=True)
        check_number("Taa", "reactive", self.reactive, 0.0, 1.0)
        check_number("Taa", "sharpen", self.sharpen, 0.0, 1.0)

    @property
    def still_frames(self) -> int:
        """Frames of a still camera after which the history is established:
        ``1 / blend`` rounded up to whole jitter sequences (32 by default).
        ``ember render`` renders this many of a still image."""
        if self.blend >= 1.0:
            return 1
        n = math.ceil(1.0 / self.blend - 1e-9)
        return self.phases * math.ceil(n / self.phases)


#: The settings class of each method (a TOML ``[aa]`` table's ``method``).
CLASSES = {"ssaa": Ssaa, "msaa": Msaa, "fxaa": Fxaa, "smaa": Smaa, "taa": Taa}

#: Method names (``--aa``) and what each makes.
METHODS = {
    "none": lambda: None,
    "fxaa": Fxaa,
    "ssaa2": lambda: Ssaa(factor=2),
    "ssaa3": lambda: Ssaa(factor=3),
    "ssaa4": lambda: Ssaa(factor=4),
    "msaa2": lambda: Msaa(samples=2),
    "msaa4": lambda: Msaa(samples=4),
    "msaa8": lambda: Msaa(samples=8),
    "smaa": Smaa,
    "smaa_t2x": lambda: Smaa(temporal=True),
    "taa": Taa,
    "taa_upscale67": lambda: Taa(render_scale=0.67),
}


def aa_from_name(name: str) -> AntiAliasing | None:
    """The default settings of the method ``name`` (:data:`METHODS`), or None
    for ``"none"``."""
    if name not in METHODS:
        raise InputError(
            f"unknown anti-aliasing method {name!r} (choose from {', '.join(METHODS)})"
        )
    return METHODS[name]()
