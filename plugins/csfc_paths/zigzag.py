"""The ``zigzag`` strategy: boustrophedon tracks along one grid family.

Tracks are the grid lines of one family through the grid *nodes*:
``direction = "v"`` runs along the second (eta, v-like) index, i.e. the
paper's "vertical" zigzag with tracks ``i = const``; ``"u"`` along the first.
A track is cut into segments where it leaves the active cells (holes,
trimmed boundary): a segment is a maximal run of track edges that border an
active cell, so every node of an active cell lies on exactly one segment.

Segments are chained greedily. From the end of the current segment the next
one is a free segment on a neighbouring track (the sweep direction first)
whose end node is next to it across a grid edge of an active cell: the link
is then a feed move on the surface along the boundary. Otherwise the tool
retracts and goes to the nearest free segment end (retract, rapid at the
safe height, plunge). On a boundary-conforming grid all track ends line up
and the whole zigzag is one piece; on a staircase mask of an iso-parametric
grid the ends are offset and the ends that do not line up are joined in the
air, because a feed move between them would either cross an inactive cell
or cut a node twice.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from csfc_core.contracts.interfaces import PathRequest, PathStrategy
from csfc_core.contracts.model import Toolpath
from csfc_core.contracts.schema import STRING, Option, Schema

from ._common import Chain, assemble, node_steps_on_surface, read_options, require_active
from .linking import SAFE_HEIGHT


def track_segments(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segments of the node rows of a cell mask (tracks along the second index).

    Returns ``(track, first, last)``: node row and first/last node column
    (inclusive) of each maximal run of edges that border an active cell.
    """
    n, m = cells.shape
    P = np.zeros((n + 2, m), bool)
    P[1:-1] = cells
    edge_on = P[:-1] | P[1:]  # (n + 1, m): edge (t, s)-(t, s + 1) borders cell (t - 1, s) or (t, s)
    padded = np.zeros((n + 1, m + 2), bool)
    padded[:, 1:-1] = edge_on
    d = np.diff(padded.astype(np.int8), axis=1)
    t_on, s_on = np.nonzero(d == 1)  # first edge of a run
    t_off, s_off = np.nonzero(d == -1)  # one past its last edge
    return t_on.astype(np.int64), s_on.astype(np.int64), s_off.astype(np.int64)


def zigzag_chains(cells: np.ndarray, points: np.ndarray) -> list[np.ndarray]:
    """Chains of (track, position) nodes for tracks along the second index.

    ``cells`` is the (n, m) active mask in track-major order and ``points``
    the (n + 1, m + 1, 3) node positions used to find the nearest segment
    after a retract.
    """
    track, first, last = track_segments(cells)
    S = len(track)
    if S == 0:
        return []
    by_track: dict[int, list[int]] = {}
    for k, t in enumerate(track.tolist()):
        by_track.setdefault(t, []).append(k)
    ends = np.stack([np.column_stack([track, first]), np.column_stack([track, last])], axis=1)  # (S, 2 ends, 2)
    end_points = points[ends[..., 0], ends[..., 1]]  # (S, 2, 3)
    free = np.ones(S, bool)

    def walk(k: int, from_end: int) -> np.ndarray:
        s = np.arange(first[k], last[k] + 1)
        s = s if from_end == 0 else s[::-1]
        return np.column_stack([np.full(len(s), track[k]), s])

    chains: list[np.ndarray] = []
    current: list[np.ndarray] = []
    k, from_end, sweep = 0, 0, 1
    while True:
        free[k] = False
        nodes = walk(k, from_end)
        current.append(nodes)
        end = nodes[-1]
        best = None
        for dt in (sweep, -sweep):
            for c in by_track.get(int(end[0]) + dt, ()):
                if not free[c]:
                    continue
                for e in (0, 1):
                    node = ends[c, e]
                    ds = abs(int(node[1]) - int(end[1]))
                    if ds <= 1 and node_steps_on_surface(cells, end[None], node[None])[0]:
                        if best is None or ds < best[0]:
                            best = (ds, c, e, dt)
            if best is not None:
                break
        if best is not None:
            _, k, from_end, sweep = best
            continue
        chains.append(np.vstack(current))
        current = []
        if not free.any():
            break
        # Restart at the nearest end of a free segment at the edge of the free
        # region (free overlapping neighbours on one side at most), so that the
        # new sweep can run through that region without leaving a track behind.
        below = np.array([_free_overlap(c, -1, track, first, last, free, by_track) for c in range(S)])
        above = np.array([_free_overlap(c, +1, track, first, last, free, by_track) for c in range(S)])
        edge = free & ~(below & above)
        d = np.linalg.norm(end_points - points[end[0], end[1]], axis=-1)
        d[~(edge if edge.any() else free)] = np.inf
        k, from_end = (int(x) for x in np.unravel_index(np.argmin(d), d.shape))
        sweep = 1 if above[k] else -1
    return chains


def _free_overlap(k, dt, track, first, last, free, by_track) -> bool:
    """Is there a free segment on track ``track[k] + dt`` overlapping segment k?"""
    for c in by_track.get(int(track[k]) + dt, ()):
        if free[c] and first[c] <= last[k] and first[k] <= last[c]:
            return True
    return False


class ZigzagStrategy(PathStrategy):
    """Boustrophedon over the grid nodes along one grid family."""

    name: ClassVar[str] = "zigzag"
    description: ClassVar[str] = "Zigzag (boustrophedon) tracks through the grid nodes along one grid family."
    options: ClassVar[Schema] = Schema(
        [
            Option(
                "direction",
                STRING,
                'Grid family the tracks follow: "v" runs along the second grid index (the paper\'s '
                'vertical zigzag on an iso-parametric grid), "u" along the first.',
                default="v",
                choices=("u", "v"),
            ),
            SAFE_HEIGHT,
        ]
    )

    def grid_direction(self, options) -> str:
        """Tracks along ``direction``: the grid is constrained across them only."""
        return str(options.get("direction") or self.options.defaults()["direction"])

    def plan(self, request: PathRequest) -> Toolpath:
        opts = read_options(self.options, request)
        grid = request.grid
        active = require_active(grid, request.source)
        nodes_uv = grid.nodes()
        points = request.surface.point(grid.U, grid.V)
        along_v = opts["direction"] == "v"
        cells = active if along_v else active.T
        pts = points if along_v else points.transpose(1, 0, 2)
        chains = []
        for c in zigzag_chains(cells, pts):
            ij = c if along_v else c[:, ::-1]
            chains.append(Chain(uv=nodes_uv[ij[:, 0], ij[:, 1]]))
        info = {"direction": opts["direction"], "tracks": int(cells.shape[0] + 1)}
        return assemble(request, chains, strategy=self.name, safe_height=opts["safe_height"], info=info)
