"""The ``spiral`` strategy: contour-parallel rings of the structured node grid.

Ring ``r`` holds the nodes whose index distance to the grid boundary is
``r``; on a boundary-conforming grid these rings follow the boundary. Each
ring is walked once around, and its last node is next to the first node of
the next ring, so consecutive rings are joined by one feed move on the
surface and the whole grid is one spiral visiting every node once.
``inward = false`` walks the same spiral from the centre out. Nodes of no
active cell are skipped; where that breaks the spiral the pieces are joined
by a surface move when they are adjacent, else by retract and plunge.

Examples
--------
>>> spiral_order(3, 3).tolist()
[[0, 0], [0, 1], [0, 2], [1, 2], [2, 2], [2, 1], [2, 0], [1, 0], [1, 1]]
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from csfc_core.contracts.interfaces import PathRequest, PathStrategy
from csfc_core.contracts.model import Toolpath
from csfc_core.contracts.schema import BOOLEAN, Option, Schema

from ._common import (Chain, active_nodes, assemble, carry_on_node_end, node_steps_on_surface, read_options,
                      require_active, runs)
from .linking import SAFE_HEIGHT


def spiral_order(n1: int, n2: int) -> np.ndarray:
    """All (i, j) of an n1 x n2 array in outside-in spiral order, shape (n1 * n2, 2)."""
    parts = []
    r = 0
    while True:
        i0, i1, j0, j1 = r, n1 - 1 - r, r, n2 - 1 - r
        if i0 > i1 or j0 > j1:
            break
        js = np.arange(j0, j1 + 1)
        parts.append(np.column_stack([np.full(len(js), i0), js]))
        if i1 > i0:
            is_ = np.arange(i0 + 1, i1 + 1)
            parts.append(np.column_stack([is_, np.full(len(is_), j1)]))
            if j1 > j0:
                js = np.arange(j1 - 1, j0 - 1, -1)
                parts.append(np.column_stack([np.full(len(js), i1), js]))
                is_ = np.arange(i1 - 1, i0, -1)
                parts.append(np.column_stack([is_, np.full(len(is_), j0)]))
        r += 1
    return np.vstack(parts).astype(np.int64)


def _inside_active(active: np.ndarray, node: np.ndarray) -> bool:
    """True when all four cells round the grid node ``(i, j)`` are active."""
    i, j = int(node[0]), int(node[1])
    n, m = active.shape
    return 0 < i < n and 0 < j < m and bool(active[i - 1 : i + 1, j - 1 : j + 1].all())


class SpiralStrategy(PathStrategy):
    """Contour-parallel rings of the node grid, linked ring to ring on the surface."""

    name: ClassVar[str] = "spiral"
    description: ClassVar[str] = "Contour-parallel spiral over the rings of the structured node grid."
    options: ClassVar[Schema] = Schema(
        [
            Option("inward", BOOLEAN, "Walk the rings from the boundary inwards (false: from the centre out).", default=True),
            SAFE_HEIGHT,
        ]
    )

    def plan(self, request: PathRequest) -> Toolpath:
        opts = read_options(self.options, request)
        grid = request.grid
        active = require_active(grid, request.source)
        order = spiral_order(*grid.node_shape)
        if not opts["inward"]:
            order = order[::-1]
        keep = active_nodes(active)[order[:, 0], order[:, 1]]
        seq = order[keep]
        ok = node_steps_on_surface(active, seq[:-1], seq[1:])
        nodes_uv = grid.nodes()
        # The inward spiral ends at the centre: a piece that ends at a node inside the active
        # cells is carried on half a step (into those cells).
        chains = []
        for a, b in runs(ok):
            chain = Chain(uv=nodes_uv[seq[a:b, 0], seq[a:b, 1]])
            chains.append(carry_on_node_end(request, chain) if _inside_active(active, seq[b - 1]) else chain)
        info = {"inward": opts["inward"], "rings": int((min(grid.node_shape) + 1) // 2)}
        return assemble(request, chains, strategy=self.name, safe_height=opts["safe_height"], info=info)
