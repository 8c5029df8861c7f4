"""Full-screen and compute passes in a few lines: the boilerplate every effect
would otherwise repeat (declaring reads, making the bind group once, beginning
the pass with its label and timestamps, drawing the triangle).

A full-screen pass draws one triangle (``common/fullscreen.wgsl``'s
``vs_fullscreen``) into a target; a compute pass dispatches workgroups over
its outputs. Both take their bindings as ``{binding: value}`` where a value is

* a :class:`~ember.graph.TextureHandle`: declared sampled, bound as a view;
* :class:`Storage` of a handle: a storage buffer or texture the pass reads
  (or, for compute outputs, writes);
* a numpy array: a uniform block the pass owns, written when it changes;
* any wgpu object (sampler, texture view, buffer binding dict): bound as is.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..graph import BufferHandle, TextureDesc, TextureHandle

__all__ = [
    "Storage",
    "add_compute_pass",
    "add_fullscreen_pass",
    "compute_pipeline",
    "fullscreen_pipeline",
]


@dataclass(frozen=True)
class Storage:
    """A binding of ``handle`` as a storage buffer or storage texture."""

    handle: Any


def fullscreen_pipeline(
    f,
    key: tuple,
    *,
    code: str | Callable[[], str],
    targets: Sequence,
    label: str,
    layout: Any = "auto",
    entry: str = "fs_main",
    depth: dict | None = None,
    vertex: str = "vs_fullscreen",
    samples: int = 1,
):
    """A full-screen-triangle render pipeline, built once per ``key``.

    Parameters
    ----------
    f
        The :class:`~ember.frame.FrameContext`.
    key
        What changes the pipeline (formats, variant flags); with ``label`` it
        keys the cache.
    code
        Composed WGSL with ``vs_fullscreen`` (``#include
        <common/fullscreen.wgsl>``) and the fragment ``entry``, or a callable
        returning it (composed only when the pipeline is first built).
    targets
        Colour target formats (strings) or wgpu target dicts.
    layout
        ``"auto"``, a pipeline layout, or a list of bind group layouts.
    depth
        A wgpu ``depth_stencil`` state, for passes tested against a depth.
    vertex
        The vertex entry point, which takes no vertex buffers (the sky's puts
        the triangle on the far plane; the visibility resolve's draws tiles).
    samples
        The targets' sample count (the sky under MSAA).
    """

    def build():
        mod = f.cache.module(code() if callable(code) else code, label)
        lay = layout
        if isinstance(lay, list | tuple):
            lay = f.device.create_pipeline_layout(label=label, bind_group_layouts=lay)
        return f.device.create_render_pipeline(
            label=label,
            layout=lay,
            vertex={"module": mod, "entry_point": vertex, "buffers": []},
            primitive={"topology": "triangle-list"},
            depth_stencil=depth,
            multisample={"count": samples},
            fragment={
                "module": mod,
                "entry_point": entry,
                "targets": [
                    t if isinstance(t, dict) else {"format": t} for t in targets
                ],
            },
        )

    return f.cache.get(("fullscreen", label, samples, *key), build)


def compute_pipeline(
    f,
    key: tuple,
    *,
    code: str | Callable[[], str],
    label: str,
    entry: str = "cs_main",
    layout: Any = "auto",
):
    """A compute pipeline, built once per ``key`` (``code`` may be a callable,
    as for :func:`fullscreen_pipeline`); ``layout`` is ``"auto"``, a pipeline
    layout, or a list of bind group layouts."""

    def build():
        mod = f.cache.module(code() if callable(code) else code, label)
        lay = layout
        if isinstance(lay, list | tuple):
            lay = f.device.create_pipeline_layout(label=label, bind_group_layouts=lay)
        return f.device.create_compute_pipeline(
            label=label, layout=lay, compute={"module": mod, "entry_point": entry}
        )

    return f.cache.get(("compute", label, *key), build)


def _declare(b, bindings: Mapping[int, Any] | None) -> None:
    for v in (bindings or {}).values():
        if isinstance(v, TextureHandle):
            b.sample(v)
        elif isinstance(v, Storage):
            b.read(v.handle, "storage")
        elif isinstance(v, BufferHandle):
            b.read(v, "uniform")


def _resolve(f, ctx, name: str, bindings: Mapping[int, Any] | None):
    """``(entries, key)`` of a bind group: wgpu entries and the physical
    objects that identify it."""
    entries = []
    key: list = []
    for i, v in sorted((bindings or {}).items()):
        if isinstance(v, Storage):
            v = v.handle
            if isinstance(v, BufferHandle):
                res = {"buffer": ctx.buffer(v)}
                key.append(res["buffer"])
            else:
                res = ctx.view(v)
                key.append(res)
        elif isinstance(v, TextureHandle):
            res = ctx.view(v)
            key.append(res)
        elif isinstance(v, BufferHandle):
            res = {"buffer": ctx.buffer(v)}
            key.append(res["buffer"])
        elif isinstance(v, np.ndarray):
            buf = f.uniform(f"{name}-binding{i}", v)
            res = {"buffer": buf}
            key.append(buf)
        else:
            res = v
            key.append(v.get("buffer") if isinstance(v, dict) else v)
        entries.append({"binding": i, "resource": res})
    return entries, tuple(key)


def add_fullscreen_pass(
    f,
    name: str,
    *,
    pipeline: Any,
    output: TextureDesc | TextureHandle,
    bindings: Mapping[int, Any] | None = None,
    groups: Mapping[int, Callable[[Any], Any]] | None = None,
    reads: Sequence = (),
    depth: TextureHandle | None = None,
    clear: tuple | None = (0.0, 0.0, 0.0, 0.0),
    output_name: str | None = None,
    more_outputs: Sequence = (),
):
    """Add a pass that draws one full-screen triangle into ``output``.

    Parameters
    ----------
    f
        The :class:`~ember.frame.FrameContext`.
    name
        The pass's name (its label, timing row and graph node).
    pipeline
        A render pipeline (:func:`fullscreen_pipeline`), or a callable
        returning one, called when the pass records.
    output
        A :class:`~ember.graph.TextureDesc` for a new target, or a handle to
        draw over (then ``clear=None`` keeps its content).
    bindings
        Group 0 as ``{binding: value}`` (see the module docs); its layout is
        the pipeline's group 0.
    groups
        Further bind groups, ``{group: callable(ctx) -> bind group}``, for
        groups whose resources the pass declares through ``reads``.
    reads
        Handles sampled through ``groups``.
    depth
        A depth texture attached read-only (the pipeline's depth test).
    clear
        The clear colour, or None to load the target.
    output_name
        The new target's resource name (default: the pass name).
    more_outputs
        Further colour targets (locations 1, 2...), handles or descriptions
        (named ``<name>_1``...), loaded or cleared like ``output``.

    Returns
    -------
    TextureHandle or tuple
        The written target; with ``more_outputs``, all the targets in order.
    """

    def target(b, o, label):
        if isinstance(o, TextureDesc):
            return b.write(b.create_texture(label, o))
        return b.write(o)

    def setup(b):
        _declare(b, bindings)
        for h in reads:
            b.sample(h)
        if depth is not None:
            b.read(depth, "attachment")
        first = target(b, output, output_name or name)
        if not more_outputs:
            return first
        rest = [target(b, o, f"{name}_{i + 1}") for i, o in enumerate(more_outputs)]
        return (first, *rest)

    def execute(ctx, out):
        pipe = pipeline() if callable(pipeline) else pipeline
        rp_args: dict = {
            "color_attachments": [
                {
                    "view": ctx.view(o),
                    "load_op": "load" if clear is None else "clear",
                    "store_op": "store",
                    **({} if clear is None else {"clear_value": clear}),
                }
                for o in (out if more_outputs else (out,))
            ]
        }
        if depth is not None:
            rp_args["depth_stencil_attachment"] = {
                "view": ctx.view(depth),
                "depth_read_only": True,
            }
        bound = []
        if bindings is not None:
            entries, key = _resolve(f, ctx, name, bindings)
            bound.append(
                (
                    0,
                    f.bind_group(
                        (name, pipe, *key),
                        lambda: f.device.create_bind_group(
                            label=name,
                            layout=pipe.get_bind_group_layout(0),
                            entries=entries,
                        ),
                    ),
                )
            )
        for g, make in (groups or {}).items():
            bound.append((g, make(ctx)))
        rp = ctx.begin_render_pass(**rp_args)
        rp.set_pipeline(pipe)
        for g, bg in bound:
            rp.set_bind_group(g, bg)
        rp.draw(3)
        rp.end()

    return f.add_pass(name, setup, execute)


def add_compute_pass(
    f,
    name: str,
    *,
    pipeline: Any,
    outputs: Mapping[int, TextureDesc | TextureHandle | Any],
    bindings: Mapping[int, Any] | None = None,
    workgroups: tuple[int, int, int] | Callable[[Any], tuple[int, int, int]],
    output_names: Mapping[int, str] | None = None,
):
    """Add a compute pass writing storage ``outputs`` (``{binding: desc or
    handle}``; descs are new textures) with group 0 = ``bindings`` plus the
    outputs. ``workgroups`` is the dispatch size, or a callable of the first
    output's description. Returns the written handles in binding order (one
    handle when there is one output)."""
    from ..graph import BufferDesc

    def setup(b):
        _declare(b, bindings)
        outs = []
        for i, o in sorted(outputs.items()):
            label = (output_names or {}).get(i, f"{name}_{i}")
            if isinstance(o, TextureDesc):
                o = b.create_texture(label, o)
            elif isinstance(o, BufferDesc):
                o = b.create_buffer(label, o)
            outs.append((i, b.write(o, "storage")))
        return outs

    def execute(ctx, outs):
        pipe = pipeline() if callable(pipeline) else pipeline
        allb = dict(bindings or {})
        for i, h in outs:
            allb[i] = Storage(h)
        entries, key = _resolve(f, ctx, name, allb)
        bg = f.bind_group(
            (name, pipe, *key),
            lambda: f.device.create_bind_group(
                label=name, layout=pipe.get_bind_group_layout(0), entries=entries
            ),
        )
        first = outs[0][1]
        wg = workgroups(ctx.desc(first)) if callable(workgroups) else workgroups
        cp = ctx.begin_compute_pass()
        cp.set_pipeline(pipe)
        cp.set_bind_group(0, bg)
        cp.dispatch_workgroups(*wg)
        cp.end()

    outs = f.add_pass(name, setup, execute, kind="compute")
    handles = [h for _, h in outs]
    return handles[0] if len(handles) == 1 else tuple(handles)
