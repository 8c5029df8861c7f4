"""ember: a real-time rendering pipeline and post-processing stack on WebGPU.

>>> import ember
>>> frame = ember.Renderer(320, 180).render(ember.demo_scene())
>>> frame.image.shape
(180, 320, 4)
"""

from __future__ import annotations

from .errors import EmberError, InputError
from .view import Clusters, Shadows, Tiles, View

__version__ = "0.1.0"

#: Names imported on first use (module, name): the GPU side and the post
#: effects' settings classes, so that ``import ember`` stays cheap.
_LAZY = {
    "Renderer": ("renderer", "Renderer"),
    "Frame": ("renderer", "Frame"),
    "AutoExposure": ("effects.exposure", "AutoExposure"),
    "Bloom": ("effects.bloom", "Bloom"),
    "Environment": ("environment.settings", "Environment"),
    "Exposure": ("effects.exposure", "Exposure"),
    "Grade": ("effects.grading", "Grade"),
    "Grading": ("effects.grading", "Grading"),
    "Lut3D": ("effects.grading", "Lut3D"),
    "Tonemap": ("effects.tonemap", "Tonemap"),
    "TransformGroup": ("scene.transforms", "TransformGroup"),
}

__all__ = [
    "Clusters",
    "EmberError",
    "InputError",
    "Shadows",
    "Tiles",
    "View",
    "demo_scene",
    "load",
    "post",
    *_LAZY,
]


def load(
    path,
    *,
    strict: bool = False,
    allow_external: bool = False,
    max_texture_size: int | None = None,
):
    """Load a .gltf or .glb file (see :func:`ember.scene.gltf.load_gltf`)."""
    from .scene.gltf import load_gltf

    return load_gltf(
        path,
        strict=strict,
        allow_external=allow_external,
        max_texture_size=max_texture_size,
    )


def demo_scene(
    *,
    point_lights: int = 0,
    seed: int = 0,
    point_light_range: float | None = None,
    sun_elevation: float = 40.0,
    sun_azimuth: float = -45.0,
):
    """The built-in demo scene (see :func:`ember.scene.demo.demo_scene`)."""
    from .scene.demo import demo_scene as _demo

    return _demo(
        point_lights=point_lights,
        seed=seed,
        point_light_range=point_light_range,
        sun_elevation=sun_elevation,
        sun_azimuth=sun_azimuth,
    )


def post(image, **kwargs):
    """Post-process an HDR numpy image (see :func:`ember.postprocess.post`)."""
    from .postprocess import post as _post

    return _post(image, **kwargs)


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(f".{module}", __name__), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ember' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
