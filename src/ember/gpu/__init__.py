"""GPU bootstrap: adapter choice, WGSL composition, pipeline cache, timing, readback."""

from .context import GpuContext, NoAdapterError, get_context
from .shaders import ShaderError, compose, load_wgsl

__all__ = [
    "GpuContext",
    "NoAdapterError",
    "ShaderError",
    "compose",
    "get_context",
    "load_wgsl",
]
