"""The frame graph: declare passes, cull, order, alias transients, execute.

The model follows Filament's FrameGraph (Guillaume Blanc, Filament documentation
"FrameGraph") and the Frostbite design it grew from (Yuriy O'Donnell, "FrameGraph:
Extensible Rendering Architecture in Frostbite", GDC 2017):

* every frame rebuilds the graph; ``add_pass`` runs the pass's *setup* at once
  and keeps its *execute* callback for later;
* resources are versioned: creating or importing gives version 0, each write
  yields the next version, and the writer of a version is the only producer of
  what its readers see, so dependencies follow from handles alone;
* ``compile`` culls passes that nothing needs (reference counting from roots:
  side effects, marked outputs, writes to imported resources), orders the rest
  topologically, computes each transient's lifetime and usage, and plans which
  transients can share one physical object because their lifetimes do not overlap;
* ``execute`` binds physical objects from a :class:`~ember.graph.ResourcePool`
  following that plan and runs the callbacks in order.

Nothing here touches the GPU API directly; physical objects come from the pool's
callbacks, and the encoder is duck-typed.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, TypeVar

from ember.errors import EmberError

from .pool import ResourcePool
from .resources import BufferDesc, BufferHandle, TextureDesc, TextureHandle

__all__ = ["FrameGraph", "GraphError", "GraphStats", "PassBuilder", "PassContext"]

T = TypeVar("T")
Handle = TextureHandle | BufferHandle

PASS_KINDS = ("render", "compute", "transfer")

TEXTURE_READS = {
    "sampled": "texture_binding",
    "storage": "storage_binding",
    "attachment": "render_attachment",
    "copy_src": "copy_src",
}
TEXTURE_WRITES = {
    "attachment": "render_attachment",
    "storage": "storage_binding",
    "copy_dst": "copy_dst",
}
BUFFER_READS = {u: u for u in ("uniform", "storage", "vertex", "index", "indirect")}
BUFFER_READS["copy_src"] = "copy_src"
BUFFER_WRITES = {"storage": "storage", "copy_dst": "copy_dst"}

_graph_ids = itertools.count(1)


class GraphError(EmberError):
    """A frame graph was declared, compiled or executed inconsistently."""


@dataclass
class GraphStats:
    """Counters of one compiled graph; ``passes`` is filled by ``execute``.

    ``*_requested`` counts the transients of surviving passes as if each had its
    own object; ``*_allocated`` counts the distinct physical objects the
    allocation plan uses for them after aliasing. ``outputs_culled`` counts
    optional writes (``write(..., optional=True)``) that nothing read, which
    the graph dropped from passes it kept.
    """

    passes_declared: int = 0
    passes_culled: int = 0
    passes_executed: int = 0
    outputs_culled: int = 0
    textures_requested: int = 0
    textures_allocated: int = 0
    bytes_requested: int = 0
    bytes_allocated: int = 0
    buffers_requested: int = 0
    buffers_allocated: int = 0
    buffer_bytes_requested: int = 0
    buffer_bytes_allocated: int = 0
    #: Passes whose draws ``execute`` recorded into the previous pass's render
    #: pass (see ``PassBuilder.merge_render_pass``).
    render_passes_merged: int = 0
    passes: list[dict[str, Any]] = field(default_factory=list)

    def as_dict(self) -> dict[str, int]:
        """Return every counter except ``passes``, in declaration order."""
        return {
            f.name: getattr(self, f.name) for f in fields(self) if f.name != "passes"
        }


class _Resource:
    def __init__(
        self, index: int, name: str, desc: Any, is_texture: bool, imported: Any
    ) -> None:
        self.index = index
        self.name = name
        self.desc = desc
        self.is_texture = is_texture
        self.imported = imported is not None
        self.obj = imported
        # writers[v] is the pass index that produced version v; v0 has none.
        self.writers: list[int | None] = [None]
        self.outputs: set[int] = set()
        self.usage: frozenset[str] = frozenset()
        self.first: int | None = None  # execution order indices
        self.last: int | None = None
        self.physical: int | None = None  # slot of the allocation plan
        self.role: str | None = None  # the frame resource it stands for, if any

    @property
    def kind(self) -> str:
        return "texture" if self.is_texture else "buffer"

    def handle(self, version: int, graph_id: int) -> Handle:
        cls = TextureHandle if self.is_texture else BufferHandle
        return cls(self.name, version, self.index, graph_id)


class PassInfo:
    """What the graph knows about one declared pass.

    Attributes
    ----------
    name, kind : str
    index : int
        Declaration index.
    culled : bool
        Set by ``compile``.
    order : int or None
        Execution position after ``compile``; None when culled.
    cpu_ms : float or None
        Time spent in the execute callback, set by ``execute``.
    reads, writes : list of (resource index, version, usage)
        Explicit declarations; a write's implicit read of the previous version is
        not listed.
    creates : list of int
        Resources created by the pass.
    side_effect : bool
    stage : str or None
        The frame stage that declared the pass (``FrameGraph.current_stage``).
    optional : set of int
        Indices into ``writes`` declared ``optional=True``.
    dropped : list of (resource index, version, usage)
        Optional writes ``compile`` dropped because nothing read them.
    mergeable : bool
        Declared with :meth:`PassBuilder.merge_render_pass`.
    merged_into : str or None
        Set by ``execute``: the pass whose render pass this one's draws were
        recorded into (it then has no render pass, and no GPU time, of its own).
    """

    def __init__(
        self, index: int, name: str, kind: str, execute: Callable, stage=None
    ) -> None:
        self.index = index
        self.name = name
        self.kind = kind
        self.stage = stage
        self.optional: set[int] = set()
        self.dropped: list[tuple[int, int, str]] = []
        self.execute_fn = execute
        self.data: Any = None
        self.reads: list[tuple[int, int, str]] = []
        self.writes: list[tuple[int, int, str]] = []
        self.creates: list[int] = []
        self.side_effect = False
        self.mergeable = False
        self.merged_into: str | None = None
        self.culled = False
        self.order: int | None = None
        self.cpu_ms: float | None = None
        self._touched: set[int] | None = None

    @property
    def touched(self) -> set[int]:
        """Resources the pass reads or writes (any version)."""
        t = self._touched
        if t is None:
            t = {r for r, _, _ in self.reads} | {r for r, _, _ in self.writes}
            if self.order is not None:  # fixed once compiled
                self._touched = t
        return t

    def __repr__(self) -> str:
        return f"PassInfo({self.name!r}, kind={self.kind!r}, order={self.order})"


class PassBuilder:
    """Declares one pass's resources; valid only while its setup runs."""

    def __init__(self, graph: FrameGraph, info: PassInfo) -> None:
        self._graph = graph
        self._info = info
        self._active = True

    @property
    def name(self) -> str:
        """Name of the pass being declared."""
        return self._info.name

    def _check(self, what: str) -> None:
        if not self._active:
            raise GraphError(
                f"pass {self._info.name!r}: {what} called after setup returned"
            )

    def create_texture(self, name: str, desc: TextureDesc) -> TextureHandle:
        """Declare a transient texture; version 0 has no content."""
        self._check("create_texture")
        if not isinstance(desc, TextureDesc):
            raise GraphError(
                f"pass {self.name!r}: texture {name!r} needs a TextureDesc"
            )
        res = self._graph._new_resource(name, desc, True, None)
        self._info.creates.append(res.index)
        return res.handle(0, self._graph._id)

    def create_buffer(self, name: str, desc: BufferDesc) -> BufferHandle:
        """Declare a transient buffer; version 0 has no content."""
        self._check("create_buffer")
        if not isinstance(desc, BufferDesc):
            raise GraphError(f"pass {self.name!r}: buffer {name!r} needs a BufferDesc")
        res = self._graph._new_resource(name, desc, False, None)
        self._info.creates.append(res.index)
        return res.handle(0, self._graph._id)

    def read(self, handle: Handle, usage: str = "sampled") -> Handle:
        """Declare that the pass reads this version of a resource.

        Parameters
        ----------
        handle : TextureHandle or BufferHandle
        usage : str
            Textures: ``"sampled"``, ``"storage"``, ``"attachment"``,
            ``"copy_src"``. Buffers: ``"uniform"``, ``"storage"``, ``"vertex"``,
            ``"index"``, ``"indirect"``, ``"copy_src"``. The default fits textures;
            a buffer read must name its usage.

        Returns
        -------
        handle
            The same handle.

        Raises
        ------
        GraphError
            For a foreign handle, a bad usage, or version 0 of a transient (no
            pass writes it, so there is nothing to read).
        """
        self._check("read")
        res = self._graph._resolve(handle, self.name)
        table = TEXTURE_READS if res.is_texture else BUFFER_READS
        if usage not in table:
            raise GraphError(
                f"pass {self.name!r} reads {res.kind} {res.name!r} with usage "
                f"{usage!r}; expected one of {sorted(table)}"
            )
        if handle.version == 0 and not res.imported:
            raise GraphError(
                f"pass {self.name!r} reads {res.name!r} (version 0) "
                "which no pass writes"
            )
        self._info.reads.append((res.index, handle.version, usage))
        return handle

    def sample(self, handle: TextureHandle) -> TextureHandle:
        """Shorthand for ``read(handle, "sampled")``."""
        return self.read(handle, "sampled")

    def write(
        self, handle: Handle, usage: str = "attachment", *, optional: bool = False
    ) -> Handle:
        """Declare that the pass produces the next version of a resource.

        The pass also depends on the writer of ``handle`` (read-modify-write), so
        passes writing the same resource run in declaration order.

        An ``optional`` write is one the pass can skip: when no surviving pass
        reads the version (and it is neither an output nor imported),
        ``compile`` drops the write, the resource is not allocated, and the
        pass's execute sees ``ctx.has(handle)`` False. A pass kept alive by its
        other outputs thus stops producing what nobody needs (a prepass's
        normals target, say), the way the graph culls whole passes.

        Parameters
        ----------
        handle : TextureHandle or BufferHandle
            Must be the latest version.
        usage : str
            Textures: ``"attachment"``, ``"storage"``, ``"copy_dst"``. Buffers:
            ``"storage"``, ``"copy_dst"``.

        Returns
        -------
        handle
            A handle to the new version, ``handle.version + 1``.

        Raises
        ------
        GraphError
            If another pass already wrote the version after ``handle``.
        """
        self._check("write")
        res = self._graph._resolve(handle, self.name)
        table = TEXTURE_WRITES if res.is_texture else BUFFER_WRITES
        if usage not in table:
            raise GraphError(
                f"pass {self.name!r} writes {res.kind} {res.name!r} with usage "
                f"{usage!r}; expected one of {sorted(table)}"
            )
        latest = len(res.writers) - 1
        if handle.version != latest:
            other = self._graph._passes[res.writers[handle.version + 1]].name
            raise GraphError(
                f"two writers of one version: passes {other!r} and {self.name!r} "
                f"both write {res.name!r} version {handle.version + 1}"
            )
        if optional and handle.version != 0 and not res.imported:
            raise GraphError(
                f"pass {self.name!r}: only a new resource's first write can be "
                f"optional, {res.name!r} is at version {handle.version}"
            )
        res.writers.append(self._info.index)
        if optional:
            self._info.optional.add(len(self._info.writes))
        self._info.writes.append((res.index, latest + 1, usage))
        return res.handle(latest + 1, self._graph._id)

    def side_effect(self) -> None:
        """Keep the pass even if nothing reads what it writes."""
        self._check("side_effect")
        self._info.side_effect = True

    def merge_render_pass(self) -> None:
        """Let the pass's draws continue the render pass of the pass executed
        just before it, when that one draws to the same attachments.

        Render-pass merging: a pass that only adds draws over what the previous
        pass drew (it loads every colour attachment, attaches the same depth
        read-only and samples none of the attachments) saves a render pass's
        load and store of every attachment. ``ctx.begin_render_pass`` then
        returns the open pass, and the pass is reported ``merged_into`` the
        other, without GPU time of its own. When the attachments differ, the
        pass begins its own render pass as usual.
        """
        self._check("merge_render_pass")
        self._info.mergeable = True


class PassContext:
    """What an execute callback sees: its encoder and the physical resources."""

    def __init__(
        self,
        graph: FrameGraph,
        info: PassInfo,
        encoder: Any,
        pool: ResourcePool,
        timer: Any,
        chain: _RenderPassChain | None = None,
    ) -> None:
        self.name = info.name
        self._encoder = encoder
        self._chain = chain if chain is not None else _RenderPassChain(encoder)
        self._graph = graph
        self._info = info
        self._pool = pool
        self._timer = timer
        self._touched = info.touched

    def _physical(self, handle: Handle, want_texture: bool) -> Any:
        res = self._graph._resolve(handle, self.name)
        if res.is_texture != want_texture:
            raise GraphError(
                f"pass {self.name!r}: {res.name!r} is a {res.kind}, not a "
                f"{'texture' if want_texture else 'buffer'}"
            )
        if res.index not in self._touched:
            if any(r == res.index for r, _, _ in self._info.dropped):
                raise GraphError(
                    f"pass {self.name!r}: its optional output {res.name!r} was "
                    "dropped because nothing reads it; test ctx.has() first"
                )
            raise GraphError(
                f"pass {self.name!r} accesses {res.kind} {res.name!r} which it did "
                "not read or write in setup"
            )
        return res.obj

    def has(self, handle: Handle) -> bool:
        """Whether the pass may use ``handle``: False for an optional write the
        graph dropped (nothing reads it), True for every other declared access."""
        res = self._graph._resolve(handle, self.name)
        return res.index in self._touched

    def texture(self, handle: TextureHandle) -> Any:
        """Return the physical texture behind ``handle``."""
        return self._physical(handle, True)

    def buffer(self, handle: BufferHandle) -> Any:
        """Return the physical buffer behind ``handle``."""
        return self._physical(handle, False)

    def view(self, handle: TextureHandle, **kwargs: Any) -> Any:
        """Return a view of the texture, cached in the pool across frames.

        Parameters
        ----------
        handle : TextureHandle
        **kwargs
            Passed to ``create_view`` (``dimension``, ``base_array_layer``, ...).
        """
        return self._pool.view(self._physical(handle, True), **kwargs)

    def desc(self, handle: Handle) -> TextureDesc | BufferDesc:
        """Return the description of the resource behind ``handle``."""
        return self._graph._resolve(handle, self.name).desc

    def _timed(self, kwargs: dict[str, Any]) -> dict[str, Any]:
        kwargs.setdefault("label", self.name)
        if self._timer is not None and "timestamp_writes" not in kwargs:
            writes = self._timer.timestamp_writes(self.name)
            if writes is not None:
                kwargs["timestamp_writes"] = writes
        return kwargs

    @property
    def encoder(self) -> Any:
        """The frame's command encoder (a render pass left open for merging is
        ended first)."""
        self._chain.close()
        return self._encoder

    def begin_render_pass(self, **kwargs: Any) -> Any:
        """``encoder.begin_render_pass`` with the pass label and timer queries,
        or the open render pass when this pass merges into it (see
        :meth:`PassBuilder.merge_render_pass`)."""
        chain = self._chain
        info = self._info
        if info.mergeable and chain.accepts(kwargs, self._sampled()):
            info.merged_into = chain.owner
            return chain.continue_for(self)
        chain.close()
        rp = self._encoder.begin_render_pass(**self._timed(kwargs))
        return chain.open(self, rp, kwargs)

    def begin_compute_pass(self, **kwargs: Any) -> Any:
        """``encoder.begin_compute_pass`` with the pass label and timer queries."""
        self._chain.close()
        return self._encoder.begin_compute_pass(**self._timed(kwargs))

    def _sampled(self) -> list[Any]:
        """Physical textures the pass reads other than as attachments."""
        res = self._graph._resources
        return [
            res[r].obj
            for r, _, usage in self._info.reads
            if usage != "attachment" and res[r].is_texture
        ]


class _RenderPassChain:
    """The render pass of the pass executing now, kept open past its ``end()``
    when the next pass may merge into it (render-pass merging)."""

    def __init__(self, encoder: Any) -> None:
        self.encoder = encoder
        #: Whether the pass after the one executing declared merge_render_pass.
        self.next_merges = False
        self.owner: str | None = None
        self._rp: Any = None
        self._sig: tuple | None = None
        self._attached: list[Any] = []
        self._ended = False

    @staticmethod
    def _signature(kwargs: dict[str, Any]) -> tuple:
        colors = tuple(id(c["view"]) for c in kwargs.get("color_attachments") or ())
        ds = kwargs.get("depth_stencil_attachment")
        return colors, id(ds["view"]) if ds else None

    def open(self, ctx: PassContext, rp: Any, kwargs: dict[str, Any]) -> Any:
        """Keep ``rp`` (just begun by ``ctx``'s pass); returns what the pass
        records into."""
        if not self.next_merges:
            return rp
        self._rp = rp
        self._sig = self._signature(kwargs)
        views = [c["view"] for c in kwargs.get("color_attachments") or ()]
        ds = kwargs.get("depth_stencil_attachment")
        if ds:
            views.append(ds["view"])
        self._attached = [getattr(v, "texture", v) for v in views]
        self._ended = False
        self.owner = ctx.name
        return _MergeableRenderPass(rp, self)

    def accepts(self, kwargs: dict[str, Any], sampled: list[Any]) -> bool:
        """Whether a render pass begun with ``kwargs`` can continue the open one."""
        if self._rp is None or not self._ended:
            return False
        if "timestamp_writes" in kwargs or self._signature(kwargs) != self._sig:
            return False
        if any(c.get("load_op") != "load" for c in kwargs["color_attachments"]):
            return False
        ds = kwargs.get("depth_stencil_attachment")
        if ds and not ds.get("depth_read_only"):
            return False
        return not any(t is a for t in sampled for a in self._attached)

    def continue_for(self, ctx: PassContext) -> Any:
        self._ended = False
        return _MergeableRenderPass(self._rp, self)

    def end(self) -> None:
        # The executing pass ended its render pass: really end it unless the
        # next pass may continue it.
        self._ended = True
        if not self.next_merges:
            self.close()

    def close(self) -> None:
        """End the open render pass, if any."""
        if self._rp is not None:
            self._rp.end()
            self._rp = None
            self._sig = None
            self._attached = []
            self.owner = None


class _MergeableRenderPass:
    """A render pass encoder whose ``end()`` the chain may defer."""

    __slots__ = ("_chain", "_rp")

    def __init__(self, rp: Any, chain: _RenderPassChain) -> None:
        self._rp = rp
        self._chain = chain

    def end(self) -> None:
        self._chain.end()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._rp, name)


@dataclass
class _Slot:
    # One physical object of the allocation plan, shared by aliased transients.
    desc: Any
    usage: frozenset[str]
    label: str
    is_texture: bool


class FrameGraph:
    """A frame's passes and resources.

    Parameters
    ----------
    name : str, optional
        Used in labels and exports.
    """

    def __init__(self, name: str = "frame") -> None:
        self.name = name
        self._id = next(_graph_ids)
        self._passes: list[PassInfo] = []
        self._names: set[str] = set()
        self._resources: list[_Resource] = []
        self._compiled = False
        self._order: list[PassInfo] = []
        #: Stage label given to passes added from now on (see ``PassInfo.stage``).
        self.current_stage: str | None = None
        self._pending_roles: list[tuple[str, Any, Callable]] = []
        self._slots: list[_Slot] = []
        self._stats = GraphStats()
        #: Whether ``execute`` merges render passes (see
        #: :meth:`PassBuilder.merge_render_pass`); False gives every pass its
        #: own render pass and GPU time.
        self.merge_render_passes = True

    # -- declaration ----------------------------------------------------------

    def _frozen(self, what: str) -> None:
        if self._compiled:
            raise GraphError(f"graph {self.name!r}: {what} after compile()")

    def _new_resource(self, name: str, desc: Any, is_tex: bool, obj: Any) -> _Resource:
        res = _Resource(len(self._resources), name, desc, is_tex, obj)
        self._resources.append(res)
        return res

    def _resolve(self, handle: Any, pass_name: str | None) -> _Resource:
        try:
            if handle.graph_id == self._id:
                res = self._resources[handle.index]
                if res.name == handle.name and handle.version < len(res.writers):
                    if res.is_texture == (type(handle) is TextureHandle):
                        return res
        except (AttributeError, IndexError, TypeError):
            pass
        return self._resolve_error(handle, pass_name)

    def _resolve_error(self, handle: Any, pass_name: str | None):
        # The slow path of _resolve: say what is wrong with the handle.
        where = f"pass {pass_name!r}" if pass_name else f"graph {self.name!r}"
        if not isinstance(handle, (TextureHandle, BufferHandle)):
            raise GraphError(f"{where}: {handle!r} is not a resource handle")
        if handle.graph_id != self._id or handle.index >= len(self._resources):
            raise GraphError(
                f"{where}: handle of {handle.name!r} belongs to another graph"
            )
        res = self._resources[handle.index]
        if (
            res.is_texture != isinstance(handle, TextureHandle)
            or res.name != handle.name
        ):
            raise GraphError(f"{where}: handle of {handle.name!r} does not match")
        raise GraphError(f"{where}: {res.name!r} has no version {handle.version}")

    def add_pass(
        self,
        name: str,
        setup: Callable[[PassBuilder], T],
        execute: Callable[[PassContext, T], None],
        *,
        kind: str = "render",
    ) -> T:
        """Declare a pass; run ``setup`` now and keep ``execute`` for later.

        Parameters
        ----------
        name : str
            Unique within the graph.
        setup : callable
            ``setup(builder)`` declares resources and returns the pass data.
        execute : callable
            ``execute(ctx, data)`` records GPU work when the graph executes.
        kind : {"render", "compute", "transfer"}, optional

        Returns
        -------
        T
            Whatever ``setup`` returned.
        """
        self._frozen(f"add_pass({name!r})")
        if kind not in PASS_KINDS:
            raise GraphError(f"pass {name!r}: kind {kind!r} not in {PASS_KINDS}")
        if name in self._names:
            raise GraphError(f"pass {name!r} declared twice in graph {self.name!r}")
        self._names.add(name)
        info = PassInfo(len(self._passes), name, kind, execute, self.current_stage)
        self._passes.append(info)
        builder = PassBuilder(self, info)
        try:
            info.data = setup(builder)
        finally:
            builder._active = False
        return info.data

    def import_texture(
        self, name: str, texture: Any, desc: TextureDesc
    ) -> TextureHandle:
        """Bring a persistent texture in; its version 0 has content."""
        self._frozen(f"import_texture({name!r})")
        if texture is None:
            raise GraphError(f"imported texture {name!r} is None")
        return self._new_resource(name, desc, True, texture).handle(0, self._id)

    def import_buffer(self, name: str, buffer: Any, desc: BufferDesc) -> BufferHandle:
        """Bring a persistent buffer in; its version 0 has content."""
        self._frozen(f"import_buffer({name!r})")
        if buffer is None:
            raise GraphError(f"imported buffer {name!r} is None")
        return self._new_resource(name, desc, False, buffer).handle(0, self._id)

    def desc(self, handle: Handle) -> TextureDesc | BufferDesc:
        """The description of the resource behind ``handle`` (its size and
        format), e.g. for an effect to size its own targets like its input."""
        return self._resolve(handle, None).desc

    def tag(self, handle: Handle, role: str) -> None:
        """Name the frame resource a graph resource stands for (``"depth"``,
        ``"hdr"``, ...); exports list passes' reads and writes by these names."""
        self._resolve(handle, None).role = role

    def tag_later(self, role: str, value: Any, handles: Callable) -> None:
        """Tag every handle ``handles(value)`` yields with ``role``, once an
        export or :meth:`role` needs it (a cheap append until then)."""
        self._pending_roles.append((role, value, handles))

    def _apply_roles(self) -> None:
        pending, self._pending_roles = self._pending_roles, []
        for role, value, handles in pending:
            for h in handles(value):
                self.tag(h, role)

    def role(self, handle: Handle) -> str | None:
        """The frame-resource name given by :meth:`tag`, or None."""
        self._apply_roles()
        return self._resolve(handle, None).role

    def mark_output(self, handle: Handle) -> None:
        """Require this version to be produced; it is read outside the graph."""
        self._frozen("mark_output")
        res = self._resolve(handle, None)
        if handle.version == 0 and not res.imported:
            raise GraphError(
                f"output {res.name!r} (version 0) is marked but no pass writes it"
            )
        res.outputs.add(handle.version)

    # -- inspection -----------------------------------------------------------

    @property
    def passes(self) -> list[PassInfo]:
        """Declared passes in declaration order."""
        return list(self._passes)

    @property
    def stats(self) -> GraphStats:
        """Counters; planned after ``compile``, ``passes`` timed after ``execute``."""
        return self._stats

    @property
    def compiled(self) -> bool:
        """Whether ``compile`` has run."""
        return self._compiled

    def resource_usage(self, handle: Handle) -> set[str]:
        """Return the inferred GPU usage flags of a resource (after ``compile``)."""
        res = self._resolve(handle, None)
        if not self._compiled:
            raise GraphError(f"resource_usage({res.name!r}) needs compile() first")
        return set(res.usage)

    def physical_index(self, handle: Handle) -> int | None:
        """Return the plan slot of a transient, None if imported or unallocated."""
        res = self._resolve(handle, None)
        if not self._compiled:
            raise GraphError(f"physical_index({res.name!r}) needs compile() first")
        return res.physical

    # -- compile --------------------------------------------------------------

    def _dependencies(self, info: PassInfo) -> set[int]:
        deps: set[int] = set()
        for r, v, _ in info.reads:
            writer = self._resources[r].writers[v]
            if writer is not None:
                deps.add(writer)
        for r, v, _ in info.writes:
            writer = self._resources[r].writers[v - 1]
            if writer is not None:
                deps.add(writer)
        return deps

    def compile(self) -> FrameGraph:
        """Cull, order, infer usage and plan allocation; returns ``self``.

        A second call returns ``self`` without recompiling.

        Raises
        ------
        GraphError
            On a dependency cycle, naming the passes in it.
        """
        if self._compiled:
            return self
        deps = [self._dependencies(p) for p in self._passes]
        order = self._toposort(self._ordering(deps))
        self._cull(deps)
        self._drop_unread_optional()
        self._order = [self._passes[i] for i in order if not self._passes[i].culled]
        for pos, info in enumerate(self._order):
            info.order = pos
        self._infer()
        self._plan()
        self._compiled = True
        return self

    def _ordering(self, deps: list[set[int]]) -> list[set[int]]:
        # Write-after-read: the writer of version v + 1 of a resource follows
        # every pass that reads version v, since both versions share one
        # physical object. These edges order passes but keep none alive.
        readers: dict[tuple[int, int], list[int]] = {}
        for info in self._passes:
            for r, v, _ in info.reads:
                readers.setdefault((r, v), []).append(info.index)
        out = []
        for info, ds in zip(self._passes, deps, strict=True):
            extra = None
            for r, v, _ in info.writes:
                rd = readers.get((r, v - 1))
                if rd:
                    extra = ds | set(rd) if extra is None else extra | set(rd)
            if extra is None:
                out.append(ds)
            else:
                extra.discard(info.index)
                out.append(extra)
        return out

    def _toposort(self, deps: list[set[int]]) -> list[int]:
        # Kahn over every declared pass so cycles among culled passes still
        # surface; culled passes never precede survivors, so restricting the
        # result to survivors gives the same order as sorting survivors alone.
        # Among ready passes, transfers (copies out, readbacks) go first, then
        # declaration order: a copy ends its source's lifetime as early as it
        # can, so the source's memory can serve a later pass.
        n = len(self._passes)
        users: list[list[int]] = [[] for _ in range(n)]
        indegree = [0] * n
        for i, ds in enumerate(deps):
            for d in ds:
                users[d].append(i)
                indegree[i] += 1
        rank = [(0 if p.kind == "transfer" else 1, p.index) for p in self._passes]
        ready = [rank[i] for i in range(n) if indegree[i] == 0]
        heapq.heapify(ready)
        out: list[int] = []
        while ready:
            _, i = heapq.heappop(ready)
            out.append(i)
            for u in users[i]:
                indegree[u] -= 1
                if indegree[u] == 0:
                    heapq.heappush(ready, rank[u])
        if len(out) < n:
            left = {i for i in range(n) if indegree[i] > 0}
            # Every pass left over has a dependency left over, so walking
            # dependencies from any of them must revisit a pass: that is a cycle.
            path: list[int] = []
            seen: dict[int, int] = {}
            node = min(left)
            while node not in seen:
                seen[node] = len(path)
                path.append(node)
                node = min(d for d in deps[node] if d in left)
            cycle = list(reversed(path[seen[node] :]))
            names = " -> ".join(repr(self._passes[i].name) for i in [*cycle, cycle[0]])
            res = self._cycle_resources(cycle)
            raise GraphError(f"dependency cycle between passes {names} through {res}")
        return out

    def _cycle_resources(self, cycle: list[int]) -> str:
        # Name the resources carrying each edge of the cycle (producer -> user).
        members = set(cycle)
        names: set[str] = set()
        for i in cycle:
            info = self._passes[i]
            for r, v, _ in info.reads:
                if self._resources[r].writers[v] in members:
                    names.add(self._resources[r].name)
            for r, v, _ in info.writes:
                if self._resources[r].writers[v - 1] in members:
                    names.add(self._resources[r].name)
        return ", ".join(repr(n) for n in sorted(names))

    def _cull(self, deps: list[set[int]]) -> None:
        alive = [False] * len(self._passes)
        stack = []
        for info in self._passes:
            root = info.side_effect
            for r, v, _ in info.writes:
                res = self._resources[r]
                if res.imported or v in res.outputs:
                    root = True
            if root:
                alive[info.index] = True
                stack.append(info.index)
        # A survivor keeps every producer it consumes alive: the fixed point of
        # Filament's reference counting, reached here by walking back from roots.
        while stack:
            for d in deps[stack.pop()]:
                if not alive[d]:
                    alive[d] = True
                    stack.append(d)
        for info in self._passes:
            info.culled = not alive[info.index]

    def _drop_unread_optional(self) -> None:
        # An optional write survives when a surviving pass other than its writer
        # touches the resource at that version or later, or it is an output.
        self._stats.outputs_culled = 0
        optional = [i for i in self._passes if i.optional and not i.culled]
        if not optional:
            return
        wanted = {r for info in optional for r, _, _ in info.writes}
        touched_by: dict[int, list[tuple[int, int]]] = {}
        for info in self._passes:
            if info.culled:
                continue
            for r, v, _ in info.reads:
                if r in wanted:
                    touched_by.setdefault(r, []).append((info.index, v))
            for r, v, _ in info.writes:
                if r in wanted:
                    touched_by.setdefault(r, []).append((info.index, v))
        dropped = 0
        for info in optional:
            keep = []
            for i, (r, v, u) in enumerate(info.writes):
                res = self._resources[r]
                used = (
                    i not in info.optional
                    or res.imported
                    or any(o >= v for o in res.outputs)
                    or any(
                        p != info.index and pv >= v for p, pv in touched_by.get(r, [])
                    )
                )
                if used:
                    keep.append((r, v, u))
                else:
                    info.dropped.append((r, v, u))
                    dropped += 1
            info.writes = keep
            info.optional = set()
        self._stats.outputs_culled = dropped

    def _infer(self) -> None:
        usage: list[set[str]] = [set() for _ in self._resources]
        for info in self._order:
            for r, _, u in info.reads:
                table = TEXTURE_READS if self._resources[r].is_texture else BUFFER_READS
                usage[r].add(table[u])
            for r, _, u in info.writes:
                is_tex = self._resources[r].is_texture
                usage[r].add((TEXTURE_WRITES if is_tex else BUFFER_WRITES)[u])
            for r in info.touched:
                res = self._resources[r]
                if res.first is None:
                    res.first = info.order
                res.last = info.order
        for res in self._resources:
            if res.outputs:
                # Outputs are read outside the graph, typically by a copy.
                usage[res.index].add("copy_src")
            res.usage = frozenset(usage[res.index])

    def _plan(self) -> None:
        starts: dict[int, list[_Resource]] = {}
        ends: dict[int, list[_Resource]] = {}
        for res in self._resources:
            if res.imported or res.first is None:
                continue
            starts.setdefault(res.first, []).append(res)
            # Outputs stay bound to the end of the frame: nothing may alias them.
            if not res.outputs:
                ends.setdefault(res.last, []).append(res)
        free: list[int] = []  # released slots, reusable later in this frame
        st = self._stats
        for pos in range(len(self._order)):
            for res in starts.get(pos, []):
                slot = next(
                    (
                        s
                        for s in sorted(free)
                        if self._slots[s].desc == res.desc
                        and self._slots[s].is_texture == res.is_texture
                    ),
                    None,
                )
                if slot is None:
                    slot = len(self._slots)
                    self._slots.append(
                        _Slot(res.desc, res.usage, res.name, res.is_texture)
                    )
                else:
                    free.remove(slot)
                    # The shared object serves every resource aliased onto it, so
                    # it carries the union of their usages (WebGPU has no
                    # per-subresource usage to narrow it later).
                    self._slots[slot].usage = self._slots[slot].usage | res.usage
                res.physical = slot
                size = res.desc.byte_size()
                if res.is_texture:
                    st.textures_requested += 1
                    st.bytes_requested += size
                else:
                    st.buffers_requested += 1
                    st.buffer_bytes_requested += size
            free.extend(res.physical for res in ends.get(pos, []))
        for slot in self._slots:
            size = slot.desc.byte_size()
            if slot.is_texture:
                st.textures_allocated += 1
                st.bytes_allocated += size
            else:
                st.buffers_allocated += 1
                st.buffer_bytes_allocated += size
        st.passes_declared = len(self._passes)
        st.passes_executed = len(self._order)
        st.passes_culled = st.passes_declared - st.passes_executed

    # -- execute --------------------------------------------------------------

    def execute(self, encoder: Any, pool: ResourcePool, *, timer: Any = None) -> None:
        """Bind physical resources from ``pool`` and run the surviving passes.

        Parameters
        ----------
        encoder : object
            Command encoder handed to every pass (``ctx.encoder``).
        pool : ResourcePool
            Source of physical transients; everything goes back to it at the end,
            also when a pass raises.
        timer : object, optional
            ``timer.timestamp_writes(pass_name)`` is asked once per render or
            compute pass begun through the context.
        """
        self.compile()
        pool.begin_frame()
        bound: list[Any] = [None] * len(self._slots)
        starts: dict[int, list[_Resource]] = {}
        for res in self._resources:
            if res.physical is not None and res.first is not None:
                starts.setdefault(res.first, []).append(res)
        self._stats.passes = []
        chain = _RenderPassChain(encoder)
        order = self._order
        merged = 0
        try:
            for pos, info in enumerate(order):
                if not info.mergeable:
                    chain.close()
                info.merged_into = None
                chain.next_merges = (
                    self.merge_render_passes
                    and pos + 1 < len(order)
                    and order[pos + 1].mergeable
                )
                for res in starts.get(pos, []):
                    index = res.physical
                    slot = self._slots[index]
                    # Aliased transients share the slot's object for the frame.
                    if bound[index] is None:
                        label = f"{self.name}/{slot.label}"
                        if slot.is_texture:
                            obj = pool.acquire_texture(slot.desc, slot.usage, label)
                        else:
                            obj = pool.acquire_buffer(slot.desc, slot.usage, label)
                        bound[index] = obj
                    res.obj = bound[index]
                ctx = PassContext(self, info, encoder, pool, timer, chain)
                t0 = time.perf_counter()
                info.execute_fn(ctx, info.data)
                info.cpu_ms = (time.perf_counter() - t0) * 1000.0
                merged += info.merged_into is not None
                self._stats.passes.append(
                    {
                        "name": info.name,
                        "kind": info.kind,
                        "stage": info.stage,
                        "cpu_ms": info.cpu_ms,
                        "merged_into": info.merged_into,
                    }
                )
            chain.close()
            self._stats.render_passes_merged = merged
        finally:
            pool.end_frame()
            # Transient bindings are only valid during this execution.
            for res in self._resources:
                if not res.imported:
                    res.obj = None

    # -- export ---------------------------------------------------------------

    def to_dot(self) -> str:
        """Return the graph in Graphviz DOT (compiles first if needed)."""
        from .export import to_dot

        return to_dot(self)

    def to_json(self) -> dict[str, Any]:
        """Return the graph as a JSON-ready dict (compiles first if needed)."""
        from .export import to_json

        return to_json(self)
