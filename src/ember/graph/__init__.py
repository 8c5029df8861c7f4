"""Frame graph: declarative passes, culling, ordering and transient aliasing.

See :mod:`ember.graph.framegraph` for the model (after Filament's FrameGraph and
Frostbite's GDC 2017 FrameGraph talk). Pure Python: no GPU module is imported here.
"""

from __future__ import annotations

from .framegraph import (
    FrameGraph,
    GraphError,
    GraphStats,
    PassBuilder,
    PassContext,
    PassInfo,
)
from .pool import ResourcePool
from .resources import (
    FORMAT_BYTES,
    BufferDesc,
    BufferHandle,
    TextureDesc,
    TextureHandle,
)

__all__ = [
    "FORMAT_BYTES",
    "BufferDesc",
    "BufferHandle",
    "FrameGraph",
    "GraphError",
    "GraphStats",
    "PassBuilder",
    "PassContext",
    "PassInfo",
    "ResourcePool",
    "TextureDesc",
    "TextureHandle",
]
