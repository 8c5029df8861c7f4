"""Many nodes moved at once from arrays.

A program that moves hundreds of objects every frame (a crowd, particles
made of meshes, a physics step) holds their positions in numpy arrays. A
:class:`TransformGroup` takes those arrays as they are: it sets each node's
``translation``, ``rotation`` and ``scale`` (so the nodes read back what was
set and everything that follows nodes keeps working), and it keeps the arrays,
so that a renderer updates the group's instances from them with a few array
operations instead of reading thousands of numbers back out of the nodes.

A node changed on its own after the group set it is noticed (its change
counter no longer matches the one recorded by :meth:`TransformGroup.set`) and
is read from the node as usual, so mixing the two ways is always correct.
"""

from __future__ import annotations

import operator
import weakref

import numpy as np

from ..errors import InputError
from .model import MAX_COORDINATE, Node

__all__ = ["TransformGroup", "live_groups"]

_REV = operator.attrgetter("_rev_transform")
# Groups that have set their nodes, by id (weak: a dropped group is gone).
_LIVE: dict[int, weakref.ref] = {}

#: (attribute, components) in the order of a node's TRS.
_FIELDS = (("translation", 3), ("rotation", 4), ("scale", 3))


def live_groups() -> list[TransformGroup]:
    """Every group that has set its nodes at least once and is still alive."""
    out = []
    for key, ref in list(_LIVE.items()):
        g = ref()
        if g is None:
            _LIVE.pop(key, None)
        else:
            out.append(g)
    return out


class TransformGroup:
    """The transforms of a fixed list of nodes, set together from arrays.

    Parameters
    ----------
    nodes
        The nodes, each once. None may have a ``matrix`` (its local transform
        would ignore translation, rotation and scale).

    Examples
    --------
    >>> movers = TransformGroup(nodes)                  # doctest: +SKIP
    >>> movers.set(translation=positions)               # doctest: +SKIP
    >>> movers.set(translation=p, rotation=quaternions) # doctest: +SKIP
    """

    def __init__(self, nodes) -> None:
        nodes = list(nodes)
        seen: set[int] = set()
        for k, n in enumerate(nodes):
            if not isinstance(n, Node):
                raise InputError(
                    f"TransformGroup: item {k} is a {type(n).__name__}, not a Node"
                )
            if n.id in seen:
                raise InputError(
                    f"TransformGroup: node {n.name!r} (item {k}) is listed twice"
                )
            seen.add(n.id)
        self.nodes: tuple[Node, ...] = tuple(nodes)
        self.node_ids = np.fromiter((n.id for n in nodes), np.int64, len(nodes))
        self._check_no_matrix()
        #: The values last set, ``(N, 3)``, ``(N, 4)`` and ``(N, 3)`` float64,
        #: read only; a renderer reads them for the nodes whose change counter
        #: still equals :attr:`revisions`.
        self.translation = self._gather("translation", 3)
        self.rotation = self._gather("rotation", 4)
        self.scale = self._gather("scale", 3)
        for a in (self.translation, self.rotation, self.scale):
            a.flags.writeable = False
        #: Each node's transform change counter right after the last
        #: :meth:`set` (None before the first).
        self.revisions: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.nodes)

    def __repr__(self) -> str:
        return f"TransformGroup({len(self.nodes)} nodes)"

    def _check_no_matrix(self) -> None:
        for k, n in enumerate(self.nodes):
            if n.matrix is not None:
                raise InputError(
                    f"TransformGroup: node {n.name!r} (item {k}) has a matrix, "
                    "which overrides translation, rotation and scale; set "
                    "node.matrix = None first"
                )

    def _gather(self, name: str, width: int, rows=None) -> np.ndarray:
        """The nodes' ``name`` fields as an ``(N, width)`` array; a node whose
        field is not ``width`` numbers is refused by name."""
        index = range(len(self.nodes)) if rows is None else rows
        out = np.empty((len(index), width))
        for k, i in enumerate(index):
            node = self.nodes[i]
            try:
                out[k] = np.asarray(getattr(node, name), np.float64).reshape(width)
            except (TypeError, ValueError):
                raise InputError(
                    f"TransformGroup: node {node.name!r} (item {i}) has {name} "
                    f"{getattr(node, name)!r}; it must be {width} numbers"
                ) from None
        return out

    def _array(self, name: str, width: int, value) -> np.ndarray:
        n = len(self.nodes)
        try:
            a = np.array(value, np.float64, copy=True)
        except (TypeError, ValueError) as e:
            raise InputError(
                f"TransformGroup.set: {name} must be numbers, shape ({n}, {width}): {e}"
            ) from None
        if a.shape != (n, width):
            raise InputError(
                f"TransformGroup.set: {name} must have shape ({n}, {width}), got "
                f"{a.shape}"
            )
        # within +-MAX_COORDINATE: the GPU takes the matrices in 32-bit
        # floats, and a quaternion's square must not overflow
        with np.errstate(invalid="ignore"):
            bad = ~(np.abs(a).max(axis=1, initial=0.0) <= MAX_COORDINATE)
        if bad.any():
            k = int(np.argmax(bad))
            raise InputError(
                f"TransformGroup.set: {name} of node {self.nodes[k].name!r} (row {k}) "
                f"is {a[k].tolist()}: values must be finite and within "
                f"+-{MAX_COORDINATE:g}"
            )
        a.flags.writeable = False
        return a

    def set(self, translation=None, rotation=None, scale=None) -> None:
        """Set the nodes' translations ``(N, 3)``, rotations ``(N, 4)``
        (quaternions ``x, y, z, w``) and/or scales ``(N, 3)``, row *i* for
        node *i*; a field not given keeps each node's current value.

        Raises
        ------
        InputError
            When an array has the wrong shape or a non-finite value (naming the
            node), or a node has been given a matrix; no node is changed then.
        """
        given = {
            name: self._array(name, width, value)
            for (name, width), value in zip(
                _FIELDS, (translation, rotation, scale), strict=True
            )
            if value is not None
        }
        self._check_no_matrix()
        nodes = self.nodes
        # Fields not given: refresh the rows whose nodes changed on their own
        # since the last set (all of them before the first).
        missing = [(nm, w) for nm, w in _FIELDS if nm not in given]
        if missing:
            revs = np.fromiter(map(_REV, nodes), np.int64, len(nodes))
            stale = (
                np.arange(len(nodes))
                if self.revisions is None
                else np.nonzero(revs != self.revisions)[0]
            )
            for nm, w in missing:
                if len(stale):
                    a = getattr(self, nm).copy()
                    a[stale] = self._gather(nm, w, stale.tolist())
                    a.flags.writeable = False
                    setattr(self, nm, a)
        for nm, a in given.items():
            for node, row in zip(nodes, map(tuple, a.tolist()), strict=True):
                setattr(node, nm, row)
            setattr(self, nm, a)
        self.revisions = np.fromiter(map(_REV, nodes), np.int64, len(nodes))
        _LIVE[id(self)] = weakref.ref(self)
