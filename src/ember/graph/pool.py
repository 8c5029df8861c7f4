"""Physical resources kept alive across frames.

The graph is rebuilt every frame, but GPU objects are expensive to create, so the
pool owns them: each execution acquires what its allocation plan needs and hands
everything back at the end of the frame. Matching is exact on ``(desc, usage)``:
a superset-usage match would let one frame's object drift into roles it was not
sized for and make steady-state behaviour depend on acquisition order, while an
exact key keeps a stable frame loop at zero creations.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any

from .resources import BufferDesc, TextureDesc

__all__ = ["ResourcePool"]

#: Usage flags the pool passes to ``create_texture``.
TEXTURE_USAGES = frozenset(
    {"render_attachment", "texture_binding", "storage_binding", "copy_src", "copy_dst"}
)
#: Usage flags the pool passes to ``create_buffer``.
BUFFER_USAGES = frozenset(
    {"storage", "uniform", "vertex", "index", "indirect", "copy_src", "copy_dst"}
)


def _freeze(value: Any) -> Hashable:
    # View arguments may be dicts or lists; reduce them to something hashable so
    # they can key the view cache.
    if isinstance(value, dict):
        return tuple(sorted((k, _freeze(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    try:
        hash(value)
    except TypeError:
        return repr(value)
    return value


class _Entry:
    __slots__ = ("is_texture", "key", "last_used", "nbytes", "obj")

    def __init__(self, obj: Any, key: tuple, nbytes: int, is_texture: bool) -> None:
        self.obj = obj
        self.key = key
        self.nbytes = nbytes
        self.is_texture = is_texture
        self.last_used = 0


class ResourcePool:
    """Cross-frame store of physical textures, buffers and texture views.

    Parameters
    ----------
    create_texture : callable
        ``create_texture(desc, usage, label)``; ``usage`` is a frozenset drawn from
        :data:`TEXTURE_USAGES`.
    create_buffer : callable
        ``create_buffer(desc, usage, label)``; ``usage`` is drawn from
        :data:`BUFFER_USAGES`.
    destroy : callable, optional
        Called with each object the pool drops.
    max_idle_frames : int, optional
        An object unused for this many executions is destroyed.

    Attributes
    ----------
    live_textures, live_buffers : int
        Objects currently owned, in use or idle.
    live_bytes : int
        Their total size.
    created_total : int
        Objects ever created; a steady frame loop must not grow it.
    destroyed_total : int
        Objects ever dropped.
    views_created : int
        Views ever created through :meth:`view`.
    """

    def __init__(
        self,
        create_texture: Callable[[TextureDesc, frozenset[str], str], Any],
        create_buffer: Callable[[BufferDesc, frozenset[str], str], Any],
        destroy: Callable[[Any], None] | None = None,
        max_idle_frames: int = 4,
    ) -> None:
        if max_idle_frames < 1:
            raise ValueError(f"max_idle_frames must be >= 1, got {max_idle_frames}")
        self._create_texture = create_texture
        self._create_buffer = create_buffer
        self._destroy = destroy
        self.max_idle_frames = max_idle_frames
        self._free: dict[tuple, list[_Entry]] = {}
        self._in_use: list[_Entry] = []
        # id(physical) -> entry, so views can be dropped with their texture.
        self._by_id: dict[int, _Entry] = {}
        # (id(texture), frozen kwargs) -> [texture, view, last_used]; the texture
        # reference keeps the id from being recycled while the entry lives.
        self._views: dict[tuple, list[Any]] = {}
        self.frame = 0
        self.live_textures = 0
        self.live_buffers = 0
        self.live_bytes = 0
        self.created_total = 0
        self.destroyed_total = 0
        self.views_created = 0

    # -- frame protocol -------------------------------------------------------

    def begin_frame(self) -> None:
        """Start an execution; objects acquired until :meth:`end_frame` are busy."""
        self.frame += 1

    def acquire_texture(
        self, desc: TextureDesc, usage: frozenset[str], label: str
    ) -> Any:
        """Return an idle texture with exactly ``desc`` and ``usage``, or a new one."""
        unknown = usage - TEXTURE_USAGES
        if unknown:
            raise ValueError(f"texture {label!r}: unknown usage {sorted(unknown)}")
        return self._acquire(("t", desc, usage), desc, usage, label, True)

    def acquire_buffer(
        self, desc: BufferDesc, usage: frozenset[str], label: str
    ) -> Any:
        """Return an idle buffer with exactly ``desc`` and ``usage``, or a new one."""
        unknown = usage - BUFFER_USAGES
        if unknown:
            raise ValueError(f"buffer {label!r}: unknown usage {sorted(unknown)}")
        return self._acquire(("b", desc, usage), desc, usage, label, False)

    def _acquire(
        self, key: tuple, desc: Any, usage: frozenset[str], label: str, is_tex: bool
    ) -> Any:
        free = self._free.get(key)
        if free:
            entry = free.pop()
        else:
            create = self._create_texture if is_tex else self._create_buffer
            entry = _Entry(create(desc, usage, label), key, desc.byte_size(), is_tex)
            self._by_id[id(entry.obj)] = entry
            self.created_total += 1
            self.live_bytes += entry.nbytes
            if is_tex:
                self.live_textures += 1
            else:
                self.live_buffers += 1
        entry.last_used = self.frame
        self._in_use.append(entry)
        return entry.obj

    def end_frame(self) -> None:
        """Return this frame's objects to the free lists and drop stale ones."""
        # Reversed so that pop() hands next frame's first request this frame's
        # first object: a stable frame then sees the same objects in the same
        # roles, and its cached views keep hitting.
        for entry in reversed(self._in_use):
            self._free.setdefault(entry.key, []).append(entry)
        self._in_use.clear()
        for key, entries in list(self._free.items()):
            keep = []
            for entry in entries:
                if self.frame - entry.last_used >= self.max_idle_frames:
                    self._drop(entry)
                else:
                    keep.append(entry)
            if keep:
                self._free[key] = keep
            else:
                del self._free[key]
        for vkey, (_, _, last_used) in list(self._views.items()):
            if self.frame - last_used >= self.max_idle_frames:
                del self._views[vkey]

    def _drop(self, entry: _Entry) -> None:
        del self._by_id[id(entry.obj)]
        self._forget_views(entry.obj)
        self.live_bytes -= entry.nbytes
        if entry.is_texture:
            self.live_textures -= 1
        else:
            self.live_buffers -= 1
        self.destroyed_total += 1
        if self._destroy is not None:
            self._destroy(entry.obj)

    def _forget_views(self, obj: Any) -> None:
        oid = id(obj)
        for vkey in [k for k in self._views if k[0] == oid]:
            del self._views[vkey]

    # -- views ----------------------------------------------------------------

    def view(self, texture: Any, **kwargs: Any) -> Any:
        """Return ``texture.create_view(**kwargs)``, cached across frames.

        Parameters
        ----------
        texture : object
            A pooled or imported physical texture.
        **kwargs
            Passed to ``create_view``; they key the cache together with the texture.
        """
        key = (id(texture), _freeze(kwargs))
        cached = self._views.get(key)
        if cached is not None and cached[0] is texture:
            cached[2] = self.frame
            return cached[1]
        view = texture.create_view(**kwargs)
        self.views_created += 1
        self._views[key] = [texture, view, self.frame]
        return view

    def clear(self) -> None:
        """Destroy every idle object and forget all views (e.g. on resize)."""
        for entries in self._free.values():
            for entry in entries:
                self._drop(entry)
        self._free.clear()
        self._views.clear()
