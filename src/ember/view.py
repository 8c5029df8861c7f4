"""View settings: which rendering path, which effects, and their parameters.

Settings are frozen, keyword-only dataclasses named after the feature. Every
field documents its unit, range and default; ``__post_init__`` rejects values
out of range with a :class:`~ember.errors.InputError` naming the field. An
optional feature is off when it is ``None``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from typing import TYPE_CHECKING

from .aa import AntiAliasing
from .ao import AmbientOcclusion
from .errors import InputError
from .settings import check_number

if TYPE_CHECKING:  # the effects import wgpu; `import ember` should not need it
    from .effects.bloom import Bloom
    from .effects.exposure import AutoExposure, Exposure
    from .effects.fog import Fog
    from .effects.grading import Grading, Lut3D
    from .effects.tonemap import Tonemap
    from .environment.settings import Environment


def _default_grading():
    from .effects.grading import Grading

    return Grading()


__all__ = ["AOVS", "DEFAULT_AOVS", "PATHS", "Clusters", "Shadows", "Tiles", "View"]

#: Rendering paths a view can select.
PATHS = ("forward", "deferred", "tiled", "forward_plus", "clustered", "visibility")

#: Arbitrary output variables a frame can return beside the image.
AOVS = ("depth", "normal", "hdr", "motion", "ao")

#: The outputs read back unless a view says otherwise.
DEFAULT_AOVS = ("depth", "normal", "hdr")


@dataclass(frozen=True, kw_only=True)
class Shadows:
    """Shadow maps with percentage-closer filtering: the sun's, and one atlas
    for the local (spot and point) lights.

    Attributes
    ----------
    resolution
        Shadow-map side in texels, 256-8192. Default 2048.
    distance
        How far from the camera shadows are drawn, metres, 1-10000. The map is
        fitted to the view frustum up to this distance (or to the scene, when
        that is smaller). Default 60.
    pcf_radius
        Spacing of the filter's taps in texels, 0-8. Default 1.0.
    pcf_kernel
        Taps along each side of the filter's square grid, an odd number 1-9
        (each tap a bilinear comparison of 2 x 2 texels). Default 3.
    normal_bias
        Offset along the surface normal, in shadow-map texels, 0-10. Default 1.5.
    depth_bias
        Constant depth bias, in shadow-map texels of depth, 0-20. Default 1.0.
        ``pcf_radius``, ``normal_bias`` and ``depth_bias`` apply to the local
        lights' tiles too, in texels of each tile.
    cascades
        Shadow maps (cascades) splitting the view depth up to ``distance``,
        1-4, each ``resolution`` texels square. Default 1: one map over the
        whole distance.
    split_lambda
        Blend of the practical split scheme, 0-1: 0 splits the depth range
        uniformly, 1 logarithmically. Default 0.75.
    blend
        Fraction of each cascade's depth range, at its far end, over which it
        fades into the next one, 0-0.5. Default 0.1.
    pcss
        Contact-hardening soft shadows (percentage-closer soft shadows): the
        filter widens with the distance from the receiver to the blockers
        found in the map, as the sun's disc of ``sun_angle`` would. Default
        False.
    sun_angle
        Apparent diameter of the sun for ``pcss``, degrees, 0.05-10. Default
        0.53 (the real sun).
    debug_cascades
        Tint each surface by the cascade that shades it (red, green, blue,
        yellow). Default False.
    local_shadows
        Whether spot and point lights with ``cast_shadows`` get shadows from
        the atlas. Default True.
    local_budget
        Most local lights shadowed in one frame, 1-256; a point light takes six
        atlas tiles, a spot light one. When more cast shadows, the ones nearest
        the camera win and the rest are counted in the frame stats
        (``local_shadows_dropped``) and logged. 0 is refused: turn local-light
        shadows off with ``local_shadows=False``. Default 16.
    atlas_size
        Side of the local lights' depth atlas in texels, 256 up to the device's
        largest 2D texture (checked when rendering). Default 4096.
    """

    resolution: int = 2048
    distance: float = 60.0
    pcf_radius: float = 1.0
    normal_bias: float = 1.5
    depth_bias: float = 1.0
    pcf_kernel: int = 3
    cascades: int = 1
    split_lambda: float = 0.75
    blend: float = 0.1
    pcss: bool = False
    sun_angle: float = 0.53
    debug_cascades: bool = False
    local_shadows: bool = True
    local_budget: int = 16
    atlas_size: int = 4096

    def __post_init__(self) -> None:
        check_number("Shadows", "resolution", self.resolution, 256, 8192, integer=True)
        check_number("Shadows", "distance", self.distance, 1.0, 10000.0)
        check_number("Shadows", "pcf_radius", self.pcf_radius, 0.0, 8.0)
        check_number("Shadows", "normal_bias", self.normal_bias, 0.0, 10.0)
        check_number("Shadows", "depth_bias", self.depth_bias, 0.0, 20.0)
        check_number("Shadows", "pcf_kernel", self.pcf_kernel, 1, 9, integer=True)
        if self.pcf_kernel % 2 == 0:
            raise InputError(
                f"Shadows.pcf_kernel must be odd (taps centred on the texel), "
                f"got {self.pcf_kernel}"
            )
        check_number("Shadows", "cascades", self.cascades, 1, 4, integer=True)
        check_number("Shadows", "split_lambda", self.split_lambda, 0.0, 1.0)
        check_number("Shadows", "blend", self.blend, 0.0, 0.5)
        check_number("Shadows", "sun_angle", self.sun_angle, 0.05, 10.0)
        for name in ("pcss", "debug_cascades"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(
                    f"Shadows.{name}: expected true or false, "
                    f"got {getattr(self, name)!r}"
                )
        if not isinstance(self.local_shadows, bool):
            raise InputError(
                f"Shadows.local_shadows must be true or false, got "
                f"{self.local_shadows!r}"
            )
        if self.local_budget == 0 and not isinstance(self.local_budget, bool):
            raise InputError(
                "Shadows.local_budget must be in [1, 256], got 0 (to draw no "
                "local-light shadows, set local_shadows=False)"
            )
        check_number("Shadows", "local_budget", self.local_budget, 1, 256, integer=True)
        check_number("Shadows", "atlas_size", self.atlas_size, 256, None, integer=True)


@dataclass(frozen=True, kw_only=True)
class Tiles:
    """Screen-tile light culling for the tiled and forward+ paths.

    Attributes
    ----------
    size
        Tile side in pixels, 8-64. Default 16.
    capacity
        Most lights one tile's list holds, 1-4096. Lights beyond it are counted
        in the frame stats and logged, not dropped silently. Default 256.
    """

    size: int = 16
    capacity: int = 256

    def __post_init__(self) -> None:
        check_number("Tiles", "size", self.size, 8, 64, integer=True)
        check_number("Tiles", "capacity", self.capacity, 1, 4096, integer=True)


@dataclass(frozen=True, kw_only=True)
class Clusters:
    """Froxel light culling for the clustered and visibility-buffer paths.

    Attributes
    ----------
    tiles_x, tiles_y
        Screen tiles across and down, 1-256. Default 32 x 18 (40 px tiles at
        1280x720).
    slices
        Exponential depth slices, 1-256. Default 32.
    near, far
        View depth in metres covered by the slices, 0 < near < far. Fragments
        nearer than ``near`` use the first slice, beyond ``far`` the last.
        Defaults 0.1 and 500.
    capacity
        Most lights one cluster's list holds, 1-4096. Lights beyond it are
        counted in the frame stats and logged. Default 256.

    The defaults keep clusters small enough (about 0.6 x 0.6 x 3 m at 20 m)
    that a cluster's list stays close to the lights that really reach its
    pixels when thousands of small lights fill a courtyard; the grid's lists
    take ``tiles_x * tiles_y * slices * capacity * 4`` bytes (19 MB here).
    """

    tiles_x: int = 32
    tiles_y: int = 18
    slices: int = 32
    near: float = 0.1
    far: float = 500.0
    capacity: int = 256

    def __post_init__(self) -> None:
        check_number("Clusters", "tiles_x", self.tiles_x, 1, 256, integer=True)
        check_number("Clusters", "tiles_y", self.tiles_y, 1, 256, integer=True)
        check_number("Clusters", "slices", self.slices, 1, 256, integer=True)
        check_number("Clusters", "near", self.near, 1e-4, 1e6)
        check_number("Clusters", "far", self.far, 1e-3, 1e7)
        if not self.far > self.near:
            raise InputError(
                f"Clusters.far must be > Clusters.near, got {self.far} <= {self.near}"
            )
        check_number("Clusters", "capacity", self.capacity, 1, 4096, integer=True)

    @property
    def cells(self) -> int:
        """Number of clusters."""
        return self.tiles_x * self.tiles_y * self.slices


@dataclass(frozen=True, kw_only=True)
class View:
    """What to render and how.

    Attributes
    ----------
    path
        Rendering path, one of :data:`PATHS`. Default ``"forward"``.
    exposure
        Exposure compensation in EV (stops): the image is scaled by
        ``2**exposure`` before tone mapping, -20 to 20. Default 0.
    shadows
        Shadow settings (the sun's map and the local lights' atlas), or None
        for no shadows. Default :class:`Shadows`.
    aovs
        Extra outputs read back with each frame, from :data:`AOVS` (``depth``,
        ``normal``, ``hdr``, ``motion``). Default depth, normal and hdr.
    frustum_culling
        Skip objects outside the view (and the shadow) frustum. Default True.
    default_lights
        When the scene has no lights, add a sun so that it is visible (not
        under an environment map, whose light is in the map). Default True.
    gpu_timing
        Measure per-pass GPU time with timestamp queries where the adapter has
        them. Default True.
    tiles
        Tile light culling (tiled and forward+ paths). Default :class:`Tiles`.
    clusters
        Cluster light culling (clustered and visibility paths). Default
        :class:`Clusters`.
    tonemap
        The display transform: an operator name from
        ``ember.effects.tonemap.OPERATORS`` (``aces`` is the ACES 1.x reference
        RRT+ODT), or a :class:`~ember.effects.tonemap.Tonemap` for an AgX look,
        a Reinhard white point or Hable's curve parameters. Default
        ``"aces_hill"`` (Hill's fit of ACES; the default everywhere).
    camera_exposure
        A manual :class:`~ember.effects.exposure.Exposure` (EV100, or aperture,
        shutter and ISO) for scenes lit in physical units: radiance is scaled
        by ``1 / (1.2 * 2**EV100)``, and ``exposure`` compensates it. None
        (default) leaves radiance unscaled. The scale (with ``exposure``) is
        applied where the lit passes write the rgba16float HDR colour
        (pre-exposure), so radiance in physical units does not saturate
        them; the ``hdr`` output is divided back into radiance.
    auto_exposure
        :class:`~ember.effects.exposure.AutoExposure` to expose each frame from
        its luminance histogram, adapting across frames (``exposure`` then
        compensates it); None (default) for the fixed ``exposure``. The lit
        passes write each frame pre-exposed by the previous frame's adapted
        exposure, on the GPU.
    bloom
        :class:`~ember.effects.bloom.Bloom`, or None (default) for none.
    ao
        Ambient occlusion: one method's settings from :mod:`ember.ao`
        (``Gtao(radius=0.5)``, ``Ssao()``, ...), or None (default) for none.
        It attenuates ambient and environment light only.
    aa
        Anti-aliasing: one method's settings from :mod:`ember.aa`
        (``Taa()``, ``Msaa()``, ``Smaa()``, ``Fxaa()``, ``Ssaa(factor=2)``), or
        None (default).
    fog
        Fog: :class:`~ember.effects.fog.DepthFog` (by view distance),
        :class:`~ember.effects.fog.HeightFog` (exponential height fog, in
        closed form) or :class:`~ember.effects.fog.VolumetricFog` (froxels:
        a lit, shadowed medium), or None (default) for none. It fogs opaque
        surfaces and the sky in the before-transparent stage and transparent
        surfaces in their shading, in every path.
    environment
        Image-based lighting and background from an environment map
        (:class:`~ember.environment.Environment`), or None (default) for the
        scene's sky hemisphere (``Scene.sky_color`` and ``ground_color``).
    lut
        A grading LUT: the path of a ``.cube``, ``.3dl`` or strip ``.png``, a
        :class:`~ember.effects.grading.Lut3D` (e.g. baked from a
        :class:`~ember.effects.grading.Grade`), or None.
    grading
        How the LUT applies (:class:`~ember.effects.grading.Grading`): by
        default in the space the LUT records (ACEScct before tone mapping for
        a file that records none), or as ``space=`` says.
    passes
        Users' passes (:class:`~ember.frame.Effect` instances such as
        ``Vignette(strength=0.4)``), each run at its named point (``after=`` or
        ``before=`` one of :data:`ember.frame.POINTS`), in list order where
        several share a point. Default none.
    """

    path: str = "forward"
    exposure: float = 0.0
    shadows: Shadows | None = field(default_factory=Shadows)
    aovs: tuple[str, ...] = DEFAULT_AOVS
    frustum_culling: bool = True
    default_lights: bool = True
    gpu_timing: bool = True
    tiles: Tiles = field(default_factory=Tiles)
    clusters: Clusters = field(default_factory=Clusters)
    tonemap: str | Tonemap = "aces_hill"
    camera_exposure: Exposure | None = None
    auto_exposure: AutoExposure | None = None
    bloom: Bloom | None = None
    environment: Environment | None = None
    ao: AmbientOcclusion | None = None
    aa: AntiAliasing | None = None
    fog: Fog | None = None
    lut: str | Lut3D | None = None
    grading: Grading = field(default_factory=_default_grading)
    passes: tuple = ()

    def __post_init__(self) -> None:
        if self.path not in PATHS:
            raise InputError(
                f"View.path: unknown rendering path {self.path!r} "
                f"(choose from {', '.join(PATHS)})"
            )
        check_number("View", "exposure", self.exposure, -20.0, 20.0)
        if isinstance(self.aovs, str):
            raise InputError(
                f"View.aovs must be a list of outputs, e.g. [{self.aovs!r}], "
                f"got the string {self.aovs!r}"
            )
        aovs = tuple(self.aovs)
        for a in aovs:
            if a not in AOVS:
                raise InputError(
                    f"View.aovs: unknown output {a!r} (choose from {', '.join(AOVS)})"
                )
        object.__setattr__(self, "aovs", aovs)
        if self.shadows is not None and not isinstance(self.shadows, Shadows):
            raise InputError("View.shadows must be a Shadows or None")
        from .effects.tonemap import Tonemap
        from .reference.tonemap import OPERATORS

        if isinstance(self.tonemap, Tonemap):
            if self.tonemap.output != "srgb":
                raise InputError(
                    f"View.tonemap: a renderer's display image is sRGB; output "
                    f"{self.tonemap.output!r} is for ember.post and `ember post`"
                )
        elif self.tonemap not in OPERATORS:
            raise InputError(
                f"View.tonemap: unknown operator {self.tonemap!r} "
                f"(choose from {', '.join(OPERATORS)})"
            )
        from .effects.bloom import Bloom
        from .effects.exposure import AutoExposure, Exposure
        from .effects.grading import Grading

        from .effects.fog import Fog
        from .environment.settings import Environment

        for fname, cls in (
            ("auto_exposure", AutoExposure),
            ("bloom", Bloom),
            ("camera_exposure", Exposure),
            ("environment", Environment),
            ("ao", AmbientOcclusion),
            ("aa", AntiAliasing),
            ("fog", Fog),
        ):
            v = getattr(self, fname)
            if v is not None and not isinstance(v, cls):
                raise InputError(f"View.{fname} must be a {cls.__name__} or None")
        if self.camera_exposure is not None and self.camera_exposure.auto is not None:
            raise InputError(
                "View.camera_exposure is manual; use View.auto_exposure for automatic"
            )
        if self.camera_exposure is not None and self.auto_exposure is not None:
            raise InputError("set View.camera_exposure or View.auto_exposure, not both")
        if not isinstance(self.grading, Grading):
            raise InputError("View.grading must be a Grading")
        from .effects.grading import Lut3D

        if self.lut is not None and not isinstance(self.lut, (str, Lut3D)):
            raise InputError(f"View.lut must be a path or a Lut3D, got {self.lut!r}")
        if not isinstance(self.tiles, Tiles):
            raise InputError("View.tiles must be a Tiles")
        if not isinstance(self.clusters, Clusters):
            raise InputError("View.clusters must be a Clusters")
        from .frame.builder import check_placement
        from .frame.user import Effect

        passes = self.passes
        if isinstance(passes, Effect):
            passes = (passes,)
        passes = tuple(passes)
        for i, p in enumerate(passes):
            if not isinstance(p, Effect):
                raise InputError(
                    f"View.passes[{i}] must be an ember.frame.Effect (e.g. a "
                    f"ScreenPass), got {type(p).__name__}"
                )
            check_placement(p)
        names = [p.pass_name for p in passes]
        for n in names:
            if names.count(n) > 1:
                raise InputError(
                    f"View.passes: two passes are named {n!r}; give one a "
                    "different name (its class's 'name' attribute)"
                )
        object.__setattr__(self, "passes", passes)
