"""The frame's named resources and the state that lives across frames.

:class:`FrameResources` is the record every stage reads and writes: a later
stage finds the depth, the normals or the light grid here, never in another
stage's locals. Assigning a handle tags its graph resource with the field's
name, so ``ember graph --format json`` lists which frame resources each pass
reads and writes.

:class:`History` holds what survives from one frame to the next (automatic
exposure's state, a pass's previous output) and imports it into each frame's
graph.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..graph import BufferDesc, TextureDesc

if TYPE_CHECKING:
    from ..graph import FrameGraph

__all__ = ["RESOURCE_NAMES", "FrameResources", "History", "HistoryTexture", "ShadowMap"]

#: The frame resources, in the order the stages produce them.
RESOURCE_NAMES = (
    "draw_lists",
    "shadow_map",
    "local_shadows",
    "depth",
    "normals",
    "motion",
    "gbuffer",
    "visibility",
    "msaa",
    "ao",
    "ao_output",
    "light_grid",
    "fog_volume",
    "hdr",
    "reactive",
    "display",
)


@dataclass
class ShadowMap:
    """The sun's shadow map.

    Attributes
    ----------
    texture
        ``depth32float`` handle, conventional depth (0 near the sun), one
        array layer a cascade.
    view_proj
        World to the map's clip space (orthographic), float64 4x4: the first
        cascade's with one cascade, otherwise a map around every cascade's
        slice (the one the shadow casters are culled against).
    resolution
        Side in texels.
    cascades
        World to each layer's clip space, float64 4x4 each.
    """

    texture: Any
    view_proj: np.ndarray
    resolution: int
    cascades: list = field(default_factory=list)


class FrameResources:
    """The handles a later stage may read, named after what they hold.

    Attributes
    ----------
    draw_lists
        Outputs of the GPU culling pass (indirect draw arguments and the
        visible-instance list) that every mesh pass reads; empty when culling
        runs on the CPU.
    shadow_map
        :class:`ShadowMap`, or None without a shadowed sun.
    local_shadows
        The local lights' shadow atlas
        (:class:`~ember.paths.local_shadows.LocalShadowAtlas`), or None when no
        spot or point light is shadowed this frame.
    depth
        ``depth32float`` reversed-Z depth (1 near, 0 far) of the opaque
        surfaces. Every path provides it.
    normals
        ``rgba16float`` world-space shading normal (xyz) and perceptual
        roughness (w), zero where nothing was drawn. Every path offers it; the
        graph drops it when nothing reads it.
    motion
        ``rg16float`` screen motion in uv units (this frame's position minus
        the previous frame's) of every pixel, sky included; culled unless read.
    gbuffer, visibility
        The deferred paths' G-buffer and the visibility path's ID target, or
        None in other paths.
    msaa
        Under MSAA, while ``hdr`` is multisampled: its sample count and the
        multisampled depth the colour passes attach
        (:class:`~ember.aa.msaa.MsaaTargets`); None otherwise, and once the
        colour is resolved.
    ao
        Ambient occlusion, 1 = unoccluded, read by the lighting stage. A 1x1
        texture of 1.0 when no AO method is on; otherwise the screen-space
        stage's result (any size: lighting scales its coordinates).
    ao_output
        For baked AO (which lives in the materials, so ``ao`` stays neutral),
        the baked term drawn on screen, which the ``ao`` output shows; None
        otherwise (the output shows ``ao``).
    light_grid
        The tile or cluster light lists of the paths that cull lights
        (:class:`~ember.paths.lightgrid.LightGridHandles`), else None.
    fog_volume
        Under volumetric fog, the ``rgba16float`` 3D texture of the froxel
        grid integrated front to back (in-scattered light, transmittance),
        which the fog pass and the transparent surfaces read; else None.
    hdr
        ``rgba16float`` scene-linear colour: lit surfaces, then the sky, then
        the transparent surfaces.
    reactive
        Under TAA, ``r8unorm``: the largest alpha of the transparent surfaces
        over each pixel (TAA weighs this frame more there, since the motion
        vectors are the opaque surface's); None without TAA or transparent
        surfaces.
    display
        The display-referred image the post chain ends with.
    """

    __slots__ = ("_graph", "_offers", *RESOURCE_NAMES)

    def __init__(self, graph: FrameGraph | None = None) -> None:
        object.__setattr__(self, "_graph", graph)
        object.__setattr__(self, "_offers", {})
        for name in RESOURCE_NAMES:
            object.__setattr__(self, name, None)
        object.__setattr__(self, "draw_lists", ())

    def offer(self, name: str, produce: Callable[[], None]) -> None:
        """Offer resource ``name`` without making it yet: the first read of
        ``resources.<name>`` calls ``produce()``, which assigns it, with the
        graph's stage label of the moment of the offer. A resource nobody
        reads costs nothing, not even the Python of declaring its passes."""
        if name not in RESOURCE_NAMES:
            raise AttributeError(f"FrameResources has no resource {name!r}")
        stage = self._graph.current_stage if self._graph is not None else None
        self._offers[name] = (produce, stage)
        object.__delattr__(self, name)

    def __getattr__(self, name: str) -> Any:
        # Only reached for a slot left unset by offer().
        offer = self._offers.pop(name, None)
        if offer is None:
            raise AttributeError(name)
        produce, stage = offer
        object.__setattr__(self, name, None)
        g = self._graph
        saved = g.current_stage if g is not None else None
        if g is not None:
            g.current_stage = stage
        try:
            produce()
        finally:
            if g is not None:
                g.current_stage = saved
        return object.__getattribute__(self, name)

    @property
    def offered(self) -> tuple[str, ...]:
        """Resources offered but not (yet) read."""
        return tuple(self._offers)

    def __setattr__(self, name: str, value: Any) -> None:
        if name not in RESOURCE_NAMES:
            raise AttributeError(
                f"FrameResources has no resource {name!r} "
                f"(known: {', '.join(RESOURCE_NAMES)})"
            )
        object.__setattr__(self, name, value)
        if self._graph is not None and value is not None:
            # Tagged when an export asks (tagging every frame costs Python time).
            self._graph.tag_later(name, value, _handles)

    def __repr__(self) -> str:
        have = [n for n in RESOURCE_NAMES if n not in self._offers and getattr(self, n)]
        return f"FrameResources({', '.join(have)})"


def _handles(value: Any):
    """The graph handles inside a resource value (a handle, a tuple of them, or
    a record with handle attributes such as a shadow map or a light grid)."""
    from ..graph import BufferHandle, TextureHandle

    if isinstance(value, (TextureHandle, BufferHandle)):
        yield value
    elif isinstance(value, (tuple, list)):
        for v in value:
            yield from _handles(v)
    elif hasattr(value, "__dict__") or hasattr(value, "__dataclass_fields__"):
        for v in vars(value).values():
            if isinstance(v, (TextureHandle, BufferHandle, tuple, list)):
                yield from _handles(v)


class HistoryTexture:
    """A texture that survives from frame to frame (see :meth:`History.texture`).

    Attributes
    ----------
    texture
        The wgpu texture.
    desc
        Its description.
    valid
        False until a frame has written it (its content is zero until then):
        a temporal pass blends with it only when True.
    """

    def __init__(self, texture, desc: TextureDesc) -> None:
        self.texture = texture
        self.desc = desc
        self.valid = False


class History:
    """State that lives across frames, keyed by name, reset on resize.

    Frames import it into their graphs: :meth:`import_texture` gives a handle
    whose version 0 holds last frame's content. The renderer owns one; so does
    every :func:`~ember.effects.image.run_on_image` call's renderer.
    """

    def __init__(self, device) -> None:
        self._device = device
        self._items: dict[str, Any] = {}

    def get(self, key: str, make: Callable[[], Any]) -> Any:
        """The object stored under ``key``, made by ``make()`` the first time."""
        item = self._items.get(key)
        if item is None:
            item = make()
            self._items[key] = item
        return item

    def texture(self, key: str, desc: TextureDesc) -> HistoryTexture:
        """A persistent texture for ``key``, made again (and invalid) when
        ``desc`` changes; usable as a render target, storage texture, sampled
        texture and copy source or destination."""
        import wgpu

        item = self._items.get(key)
        if isinstance(item, HistoryTexture) and item.desc == desc:
            return item
        if isinstance(item, HistoryTexture):
            item.texture.destroy()
        usage = (
            wgpu.TextureUsage.TEXTURE_BINDING
            | wgpu.TextureUsage.RENDER_ATTACHMENT
            | wgpu.TextureUsage.COPY_SRC
            | wgpu.TextureUsage.COPY_DST
        )
        if not desc.format.endswith("-srgb"):
            usage |= wgpu.TextureUsage.STORAGE_BINDING
        tex = self._device.create_texture(
            label=f"history-{key}",
            size=(desc.width, desc.height, desc.depth_or_array_layers),
            format=desc.format,
            dimension=desc.dimension,
            mip_level_count=desc.mip_level_count,
            usage=usage,
        )
        item = HistoryTexture(tex, desc)
        self._items[key] = item
        return item

    def import_texture(self, graph: FrameGraph, key: str, desc: TextureDesc):
        """Import :meth:`texture` into ``graph``; returns ``(handle, history)``."""
        h = self.texture(key, desc)
        return graph.import_texture(f"history_{key}", h.texture, desc), h

    def buffer(self, key: str, size: int, usage: int):
        """A persistent wgpu buffer for ``key`` (made again when ``size`` changes)."""
        item = self._items.get(key)
        if item is not None and getattr(item, "size", None) == size:
            return item
        buf = self._device.create_buffer(label=f"history-{key}", size=size, usage=usage)
        self._items[key] = buf
        return buf

    def import_buffer(self, graph: FrameGraph, key: str, size: int, usage: int):
        """Import :meth:`buffer` into ``graph`` as ``history_<key>``."""
        buf = self.buffer(key, size, usage)
        return graph.import_buffer(f"history_{key}", buf, BufferDesc(size=size))

    def reset(self) -> None:
        """Forget everything (a resize or a camera cut); textures are freed."""
        for item in self._items.values():
            if isinstance(item, HistoryTexture):
                item.texture.destroy()
            elif hasattr(item, "destroy"):
                item.destroy()
        self._items.clear()

    def __contains__(self, key: str) -> bool:
        return key in self._items

    def __len__(self) -> int:
        return len(self._items)
