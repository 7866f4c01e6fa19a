"""The ``diagonal`` path strategy: boustrophedon along the grid's diagonals.

The tool follows the node diagonals i + j = const of the grid, one after the
other in alternating directions, so consecutive diagonals meet at the
boundary one grid step apart. Where a diagonal crosses a masked cell (a hole,
or outside a trimmed region) the tool retracts to a safe plane and plunges
again on the other side.
"""

from __future__ import annotations

import numpy as np

from csfc_core import hookimpl
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import PathRequest, PathStrategy
from csfc_core.contracts.model import MoveKind, Toolpath
from csfc_core.contracts.schema import NUMBER, Option, Schema


def diagonal_order(n: int, m: int) -> np.ndarray:
    """Node indices (k, 2) of an n x m node grid, diagonal after diagonal, boustrophedon."""
    order = []
    for d in range(n + m - 1):
        i = np.arange(max(0, d - m + 1), min(n - 1, d) + 1)
        track = np.column_stack([i, d - i])
        order.append(track if d % 2 == 0 else track[::-1])
    return np.vstack(order)


def steps_on_surface(active: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """True where the straight step from node a to node b (k, 2) runs over an active cell."""
    A = np.zeros((active.shape[0] + 2, active.shape[1] + 2), bool)  # padded: outside is inactive
    A[1:-1, 1:-1] = active
    lo = np.minimum(a, b)
    diagonal = (a[:, 0] != b[:, 0]) & (a[:, 1] != b[:, 1])
    # A diagonal step crosses cell lo. An edge step borders cell lo and the cell
    # before it across the edge: (i - 1, j) for a step along j, (i, j - 1) along i.
    across = np.where(a[:, 0] == b[:, 0], 0, 1)
    other = lo.copy()
    other[np.arange(len(lo)), across] -= 1
    return np.where(diagonal, A[lo[:, 0] + 1, lo[:, 1] + 1], A[lo[:, 0] + 1, lo[:, 1] + 1] | A[other[:, 0] + 1, other[:, 1] + 1])


def densify(surface, uv: np.ndarray, tolerance: float, rounds: int = 16) -> np.ndarray:
    """Halve the steps whose straight chord is more than ``tolerance`` (mm) off the surface."""
    for _ in range(rounds):
        if len(uv) < 2:
            break
        mid = 0.5 * (uv[:-1] + uv[1:])
        P = surface.point(uv[:, 0], uv[:, 1])
        off = np.linalg.norm(surface.point(mid[:, 0], mid[:, 1]) - 0.5 * (P[:-1] + P[1:]), axis=1)
        split = np.flatnonzero(off > tolerance)
        if split.size == 0:
            break
        uv = np.insert(uv, split + 1, mid[split], axis=0)
    return uv


def feed_directions(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Unit directions to the next point in the tangent plane; the last point keeps the previous one."""
    if len(points) < 2:
        return np.tile([1.0, 0.0, 0.0], (len(points), 1))
    d = np.diff(points, axis=0)
    d -= np.einsum("ij,ij->i", d, normals[:-1])[:, None] * normals[:-1]
    d = np.vstack([d, d[-1:]])
    return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)


class DiagonalStrategy(PathStrategy):
    """Boustrophedon along the node diagonals i + j = const of the grid."""

    name = "diagonal"
    description = "Diagonal boustrophedon over the grid nodes (tutorial plugin)."
    options = Schema(
        [Option("safe_height", NUMBER, "Height of the rapid plane above the highest grid node.", 5.0, unit="mm", gt=0)]
    )

    def plan(self, request: PathRequest) -> Toolpath:
        grid, surface = request.grid, request.surface
        active = grid.active
        if not active.any():
            raise InputError("the grid has no active cell", source=request.source, field="path")
        order = diagonal_order(*grid.node_shape)
        ok = steps_on_surface(active, order[:-1], order[1:])
        cuts = np.flatnonzero(~ok) + 1  # a new piece starts after every step off the surface
        uv_nodes = grid.nodes()
        pieces = []
        for piece in np.split(order, cuts):
            if len(piece) > 1:  # a lone node is cut by the pieces beside it
                pieces.append(densify(surface, uv_nodes[piece[:, 0], piece[:, 1]], request.chord_tolerance))
        safe_z = float(surface.point(grid.U, grid.V)[..., 2].max()) + request.options.get("safe_height", 5.0)

        rows = []  # (uv, point, normal, feed, kind) blocks in path order

        def air(point, normal, feed, kind):
            above = np.array([[point[0], point[1], safe_z]])
            rows.append((np.full((1, 2), np.nan), above, normal[None], feed[None], [kind]))

        for k, uv in enumerate(pieces):
            P = surface.point(uv[:, 0], uv[:, 1])
            N = surface.normal(uv[:, 0], uv[:, 1])
            F = feed_directions(P, N)
            air(P[0], N[0], F[0], MoveKind.RAPID)  # to above the first point of the piece
            kinds = [MoveKind.PLUNGE] + [MoveKind.FEED] * (len(P) - 1)
            rows.append((uv, P, N, F, kinds))
            air(P[-1], N[-1], F[-1], MoveKind.RETRACT)
        uv, points, normals, feed, kinds = (np.concatenate(column) for column in zip(*rows))
        return Toolpath(
            uv=uv,
            points=points,
            normals=normals,
            feed=feed,
            kinds=np.asarray(kinds, np.int8),
            info={"pieces": len(pieces), "diagonals": int(sum(grid.node_shape) - 1)},
        )


@hookimpl
def csfc_register_paths(registry):
    """Register the ``diagonal`` strategy."""
    registry.add(DiagonalStrategy)
