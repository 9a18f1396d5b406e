"""A small static transform tree: look up ``a_T_b`` through chains of parent→child edges."""

from __future__ import annotations

from collections import deque

from trackstamp.records import Transform3D


class TransformTree:
    """Edges ``parent_T_child``; lookups walk the undirected graph, inverting edges as needed."""

    def __init__(self) -> None:
        self._edges: dict[str, dict[str, Transform3D]] = {}

    def add(self, parent: str, child: str, parent_T_child: Transform3D) -> None:
        self._edges.setdefault(parent, {})[child] = parent_T_child
        self._edges.setdefault(child, {})[parent] = parent_T_child.inverse()

    @property
    def frames(self) -> set[str]:
        return set(self._edges)

    def lookup(self, target: str, source: str) -> Transform3D | None:
        """``target_T_source``, or None if the frames are not connected."""
        if target == source:
            return Transform3D.identity()
        if target not in self._edges or source not in self._edges:
            return None
        queue: deque[tuple[str, Transform3D]] = deque([(target, Transform3D.identity())])
        seen = {target}
        while queue:
            frame, target_T_frame = queue.popleft()
            for nxt, frame_T_next in self._edges[frame].items():
                if nxt in seen:
                    continue
                target_T_next = target_T_frame.compose(frame_T_next)
                if nxt == source:
                    return target_T_next
                seen.add(nxt)
                queue.append((nxt, target_T_next))
        return None
