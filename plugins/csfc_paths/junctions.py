"""Spurs to the grid nodes that a path through cell centres passes too far from.

A path through cell centres covers a grid node when it uses one of the four
dual edges round it (the node is then half a cell from the path). Where it
uses none - cover-and-merge leaves such nodes wherever four walls of its
spanning tree meet, a Hilbert curve at its sub-square seams - the nearest
CC points are the four centres, ``s / sqrt(2)`` away on a square grid of
spacing ``s``: on a grid spaced for the strip (``s`` up to the strip width
``w``) that leaves a peak of up to 2 h in the middle for a ball end.

A tool whose footprint is a small disc about its contact point (reach no
more than the strip's half width, a ball end) gains nothing by turning on
the spot, so such a node gets a *spur*: from the centre that needs the
shortest one, the path runs towards the node and back, just far enough that
every point of the uncovered patch (sampled on the square of the four
centres) lies within ``w/2`` of the path. A flat end turns about the contact
point at the corners beside such a node and sweeps it with its footprint,
whose reach is far more than ``w/2``; it gets no spur.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.interfaces import PathRequest

FloatArray = NDArray[np.float64]

#: A spur is added only where the footprint reaches no farther than this many strip half widths.
DISC_LIKE = 1.5
#: Samples per side of the square of the four centres.
_SAMPLES = 9


def _used_edges(chains: Sequence[tuple], shape: tuple[int, int]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Dual edges the chains use: ``along_i[i, j]`` joins cells (i, j)-(i+1, j), ``along_j`` (i, j)-(i, j+1)."""
    n, m = shape
    along_i, along_j = np.zeros((n - 1, m), bool), np.zeros((n, m - 1), bool)
    for _, cells in chains:
        if cells is None or len(cells) < 2:
            continue
        a, b = cells[:-1], cells[1:]
        ok = (a[:, 0] >= 0) & (b[:, 0] >= 0)
        d = b - a
        step_i = ok & (np.abs(d[:, 0]) == 1) & (d[:, 1] == 0)
        step_j = ok & (d[:, 0] == 0) & (np.abs(d[:, 1]) == 1)
        along_i[np.minimum(a[step_i, 0], b[step_i, 0]), a[step_i, 1]] = True
        along_j[a[step_j, 0], np.minimum(a[step_j, 1], b[step_j, 1])] = True
    return along_i, along_j


def bare_nodes(active: NDArray[np.bool_], along_i: NDArray[np.bool_], along_j: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Interior nodes (i, j) with four active cells round them and none of the four dual edges used."""
    a = active
    four = a[:-1, :-1] & a[1:, :-1] & a[:-1, 1:] & a[1:, 1:]  # node (i + 1, j + 1)
    used = along_i[:, :-1] | along_i[:, 1:] | along_j[:-1, :] | along_j[1:, :]
    return np.argwhere(four & ~used) + 1


def _spur_length(S_c: FloatArray, S_n: FloatArray, patch: FloatArray, half: float) -> float:
    """Shortest spur from ``S_c`` towards ``S_n`` that brings every ``patch`` point within ``half``."""
    axis = S_n - S_c
    length = float(np.linalg.norm(axis))
    axis = axis / length
    along = (patch - S_c) @ axis
    across2 = np.maximum(((patch - S_c) ** 2).sum(axis=1) - along**2, 0.0)
    if np.any(across2 > half * half):
        return length
    return float(np.clip(np.max(along - np.sqrt(half * half - across2)), 0.0, length))


def cover_bare_nodes(request: PathRequest, chains: Sequence[tuple]) -> tuple[list[tuple], int]:
    """``(uv, cells)`` chains with spurs added at bare nodes; returns them and the spur count."""
    grid, strip, surface = request.grid, request.strip, request.surface
    n, m = grid.active.shape
    if n < 2 or m < 2 or not any(c is not None for _, c in chains):
        return list(chains), 0
    nodes = bare_nodes(grid.active, *_used_edges(chains, (n, m)))
    if len(nodes) == 0:
        return list(chains), 0
    uv_nodes = grid.nodes()[nodes[:, 0], nodes[:, 1]]
    half = 0.5 * np.minimum(
        np.asarray(strip.width_uv(uv_nodes[:, 0], uv_nodes[:, 1], 1.0, 0.0), float),
        np.asarray(strip.width_uv(uv_nodes[:, 0], uv_nodes[:, 1], 0.0, 1.0), float),
    )
    reach = np.asarray(strip.footprint_reach(uv_nodes[:, 0], uv_nodes[:, 1]), float)
    where = {}
    for k, (_, cells) in enumerate(chains):
        if cells is not None:
            for p, (i, j) in enumerate(cells):
                if i >= 0:
                    where.setdefault((int(i), int(j)), (k, p))
    centres = grid.cell_centres()
    t = np.linspace(0.0, 1.0, _SAMPLES)
    spurs: dict[tuple[int, int], list[FloatArray]] = {}
    for (i, j), uv_n, w2, r in zip(nodes, uv_nodes, half, reach):
        if not (np.isfinite(w2) and w2 > 0) or (np.isfinite(r) and r > DISC_LIKE * w2):
            continue
        four = [(i - 1, j - 1), (i, j - 1), (i, j), (i - 1, j)]
        uv4 = np.array([centres[c] for c in four])
        S4 = surface.point(uv4[:, 0], uv4[:, 1])
        # The patch: points of the square of the four centres farther than w/2 from all of them.
        A, B = np.meshgrid(t, t, indexing="ij")
        square = ((1 - A) * (1 - B))[..., None] * uv4[0] + (A * (1 - B))[..., None] * uv4[1] + (A * B)[..., None] * uv4[2] + ((1 - A) * B)[..., None] * uv4[3]
        square = square.reshape(-1, 2)
        Q = surface.point(square[:, 0], square[:, 1])
        far = np.min(np.linalg.norm(Q[:, None, :] - S4[None, :, :], axis=-1), axis=1) > w2
        if not far.any():
            continue
        S_n = surface.point(np.array([uv_n[0]]), np.array([uv_n[1]]))[0]
        lengths = [_spur_length(S4[q], S_n, Q[far], w2) if four[q] in where else np.inf for q in range(4)]
        q = int(np.argmin(lengths))
        if not np.isfinite(lengths[q]) or lengths[q] <= 0:
            continue
        frac = lengths[q] / float(np.linalg.norm(S_n - S4[q]))
        spurs.setdefault(where[four[q]], []).append(uv4[q] + frac * (uv_n - uv4[q]))
    return _with_spurs(chains, spurs), sum(len(v) for v in spurs.values())


def _with_spurs(chains: Sequence[tuple], spurs: dict[tuple[int, int], list[FloatArray]]) -> list[tuple]:
    """Insert ``tip, centre`` after each spurred centre (the return point carries no cell)."""
    out = []
    for k, (uv, cells) in enumerate(chains):
        rows = sorted(p for (kk, p) in spurs if kk == k)
        if not rows:
            out.append((uv, cells))
            continue
        parts_uv, parts_cells, start = [], [], 0
        for p in rows:
            parts_uv.append(uv[start : p + 1])
            parts_cells.append(cells[start : p + 1])
            for tip in spurs[(k, p)]:
                parts_uv.append(np.vstack([tip, uv[p]]))
                parts_cells.append(np.full((2, 2), -1, np.int64))
            start = p + 1
        parts_uv.append(uv[start:])
        parts_cells.append(cells[start:])
        out.append((np.vstack(parts_uv), np.vstack(parts_cells)))
    return out
