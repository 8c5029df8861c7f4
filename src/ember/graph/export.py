"""Graphviz DOT and JSON views of a compiled frame graph (for ``ember graph``)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .framegraph import FrameGraph

__all__ = ["to_dot", "to_json"]


def _quote(text: str) -> str:
    # Backslashes are left alone: labels use DOT's own \n line-break escape.
    return '"' + text.replace('"', '\\"') + '"'


def _res_label(res: Any, version: int) -> str:
    desc = res.desc
    if res.is_texture:
        size = f"{desc.format} {desc.width}x{desc.height}"
        if desc.depth_or_array_layers > 1:
            size += f"x{desc.depth_or_array_layers}"
    else:
        size = f"buffer {desc.size} B"
    # DOT turns the two-character escape \n into a line break.
    return f"{res.name} v{version}\\n{size}"


def to_dot(graph: FrameGraph) -> str:
    """Return ``graph`` as a Graphviz digraph.

    Passes are boxes (culled ones grey and dashed), resource versions ellipses
    (imported ones double-bordered); edges run pass -> resource for writes and
    resource -> pass for reads, dotted for a write's read of the previous version.

    Parameters
    ----------
    graph : FrameGraph
        Compiled first if it is not.

    Returns
    -------
    str
    """
    graph.compile()
    graph._apply_roles()
    lines = [f"digraph {_quote(graph.name)} {{", "  rankdir=LR;"]
    versions: set[tuple[int, int]] = set()
    edges: list[str] = []
    for info in graph._passes:
        pid = f"p{info.index}"
        label = f"{info.name}\\n{info.kind}" + (
            f" ({info.stage})" if info.stage else ""
        )
        if info.order is not None:
            label = f"{info.order}: {label}"
        attrs = f"shape=box, label={_quote(label)}"
        if info.culled:
            attrs += ", style=dashed, color=grey, fontcolor=grey"
        elif info.side_effect:
            attrs += ", style=bold"
        lines.append(f"  {pid} [{attrs}];")
        for r, v, usage in info.reads:
            versions.add((r, v))
            edges.append(f"  r{r}_{v} -> {pid} [label={_quote(usage)}];")
        for r, v, usage in info.writes:
            versions.add((r, v))
            versions.add((r, v - 1))
            edges.append(f"  {pid} -> r{r}_{v} [label={_quote(usage)}];")
            edges.append(f"  r{r}_{v - 1} -> {pid} [style=dotted];")
    for r, v in sorted(versions):
        res = graph._resources[r]
        attrs = f"shape=ellipse, label={_quote(_res_label(res, v))}"
        if res.imported:
            attrs += ", peripheries=2, tooltip=imported"
        if v in res.outputs:
            attrs += ", style=bold"
        lines.append(f"  r{r}_{v} [{attrs}];")
    lines.extend(edges)
    lines.append("}")
    return "\n".join(lines) + "\n"


def to_json(graph: FrameGraph) -> dict[str, Any]:
    """Return ``graph`` as a JSON-serialisable dict with stable keys.

    Parameters
    ----------
    graph : FrameGraph
        Compiled first if it is not.

    Returns
    -------
    dict
        ``name``, ``passes``, ``resources`` and ``stats`` (the
        :class:`~ember.graph.GraphStats` counters without ``passes``). Each
        pass has ``stage`` (the frame stage that added it), ``reads`` and
        ``writes`` (the frame resources it touches, by their tagged names),
        ``inputs`` and ``outputs`` (every graph resource, as ``name@version``)
        ``dropped_outputs`` (optional writes nothing read) and
        ``merge_render_pass`` (whether its draws may continue the previous
        pass's render pass).
    """
    graph.compile()
    graph._apply_roles()
    res_list = graph._resources
    order = {info.order: info.name for info in graph._passes if info.order is not None}

    def roles(accesses) -> list[str]:
        # Frame resources (``FrameGraph.tag``) the accesses touch, in first-seen
        # order and without repeats.
        out: list[str] = []
        for r, _, _ in accesses:
            role = res_list[r].role
            if role is not None and role not in out:
                out.append(role)
        return out

    passes = [
        {
            "name": info.name,
            "kind": info.kind,
            "stage": info.stage,
            "culled": info.culled,
            "order": info.order,
            "reads": roles(info.reads),
            "writes": roles(info.writes),
            "inputs": [f"{res_list[r].name}@{v}" for r, v, _ in info.reads],
            "outputs": [f"{res_list[r].name}@{v}" for r, v, _ in info.writes],
            "dropped_outputs": [f"{res_list[r].name}@{v}" for r, v, _ in info.dropped],
            "side_effect": info.side_effect,
            "merge_render_pass": info.mergeable,
        }
        for info in graph._passes
    ]
    resources = [
        {
            "name": res.name,
            "kind": res.kind,
            "role": res.role,
            "imported": res.imported,
            "desc": dataclasses.asdict(res.desc),
            "first_pass": order.get(res.first),
            "last_pass": order.get(res.last),
            "physical": res.physical,
            "usage": sorted(res.usage),
        }
        for res in res_list
    ]
    return {
        "name": graph.name,
        "passes": passes,
        "resources": resources,
        "stats": graph.stats.as_dict(),
    }
