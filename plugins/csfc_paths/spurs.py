"""Spurs to the points of the surface that a path leaves too far from its strip.

A path finishes a point when some pose's footprint reaches it. For a tool
whose footprint is a small disc about its contact point (reach within
:data:`DISC_LIKE` half strip widths: a ball end), that is when the point lies
within ``w/2`` of the CC path. A path through cell centres or grid nodes on a
grid spaced for the strip (spacing up to ``w``) leaves points farther than
that wherever no track passes within half a cell:

* grid nodes where four walls of a cover-and-merge spanning tree meet (no
  dual edge round the node is used; the centres are ``s / sqrt(2)`` away),
  and the seams of a Hilbert curve;
* the outer corner of a turn with no track outside it (the strip's corner is
  ``w / sqrt(2)`` from the corner point).

Each local maximum of the distance to the path farther than ``w/2`` gets a
*spur*: from the CC point of the path nearest to it,
the path runs straight towards it and back, far enough that the point lies
within 0.9 ``w/2`` of the spur's end. The test points sample the zone of the
pattern every eighth of the narrowest strip (sharpened between them); distances are measured in space
to the path densified to a quarter of the local half width. Up to four rounds
are made (a spur can leave a neighbour short). Gaps wider than
:data:`MAX_GAP` half widths are left alone: they mean a grid too coarse for
the strip, and the verdict should say so. A flat end turns about its
contact point at such corners and sweeps them with a footprint that reaches
far more than ``w/2``: it gets no spur.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter
from scipy.spatial import cKDTree

from csfc_core.contracts.interfaces import PathRequest

FloatArray = NDArray[np.float64]

#: Spurs only where the footprint reaches no farther than this many strip half widths.
DISC_LIKE = 1.5
#: Local maxima of the distance beyond this many half widths are sharpened (:func:`_sharpened`).
SHARPEN_FROM = 0.85
#: Largest gap (in half widths from the path) that a spur mends.
MAX_GAP = 1.6
#: A spur brings its point within this fraction of the half width.
REACH_FRACTION = 0.9
#: Most test points (the spacing grows beyond).
MAX_TEST_POINTS = 200_000
#: Rounds of finding points and adding spurs.
ROUNDS = 4


def _test_points(request: PathRequest, zone, spacing: float) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
    """Points of the region (and ``zone``) about ``spacing`` mm apart on the surface
    (at most :data:`MAX_TEST_POINTS`; coarser beyond): their (u, v), their (i, j) on the
    sampling grid, and the (u, v) steps between them."""
    region, surface = request.region, request.surface
    u0, v0, u1, v1 = region.bounds
    U, V = request.grid.U, request.grid.V
    d = surface.derivatives(U.ravel(), V.ravel(), order=1)
    su = float(np.linalg.norm(d.Su, axis=1).max()) * (u1 - u0)
    sv = float(np.linalg.norm(d.Sv, axis=1).max()) * (v1 - v0)
    spacing = max(spacing, np.sqrt(su * sv / MAX_TEST_POINTS))
    nu, nv = max(int(np.ceil(su / spacing)), 2), max(int(np.ceil(sv / spacing)), 2)
    uu, vv = np.meshgrid(np.linspace(u0, u1, nu + 1), np.linspace(v0, v1, nv + 1), indexing="ij")
    uv = np.column_stack([uu.ravel(), vv.ravel()])
    ij = np.argwhere(np.ones(uu.shape, bool))
    inside = request.region.contains(uv[:, 0], uv[:, 1])
    if zone is not None:
        inside &= shapely.intersects_xy(zone, uv[:, 0], uv[:, 1])
    return uv[inside], ij[inside], np.array([(u1 - u0) / nu, (v1 - v0) / nv])


def _local_maxima(ij: NDArray[np.int64], ratio: FloatArray, least: float) -> NDArray[np.int64]:
    """Test points where ``ratio`` (distance over half width) is at least ``least`` and no
    smaller than at any of the 8 neighbours on the sampling grid: indices."""
    shape = tuple(ij.max(axis=0) + 1)
    image = np.full(shape, -np.inf)
    image[ij[:, 0], ij[:, 1]] = ratio
    peak = maximum_filter(image, size=3, mode="constant", cval=-np.inf)
    at = image[ij[:, 0], ij[:, 1]]
    return np.flatnonzero((at >= least) & (at >= peak[ij[:, 0], ij[:, 1]]))


def _sharpened(request: PathRequest, zone, tree: cKDTree, uv: FloatArray, step: FloatArray) -> tuple[FloatArray, FloatArray]:
    """For each test point, the farthest point from the path on a 5 x 5 grid of
    half a step round it (the distance peaks between test points): its (u, v) and distance."""
    offsets = np.stack(np.meshgrid(np.linspace(-0.5, 0.5, 5), np.linspace(-0.5, 0.5, 5), indexing="ij"), -1).reshape(-1, 2)
    best_uv, best_d = uv.copy(), np.zeros(len(uv))
    for o in offsets:
        cand = uv + o * step
        ok = request.region.contains(cand[:, 0], cand[:, 1])
        if zone is not None:
            ok &= shapely.intersects_xy(zone, cand[:, 0], cand[:, 1])
        d, _ = tree.query(request.surface.point(cand[:, 0], cand[:, 1]))
        better = ok & (d > best_d)
        best_uv[better], best_d[better] = cand[better], d[better]
    return best_uv, best_d


def _half_width(strip, uv: FloatArray) -> FloatArray:
    """Half the narrower of the strip widths for feeds along u and along v (mm)."""
    return 0.5 * np.minimum(
        np.asarray(strip.width_uv(uv[:, 0], uv[:, 1], 1.0, 0.0), float),
        np.asarray(strip.width_uv(uv[:, 0], uv[:, 1], 0.0, 1.0), float),
    )


def _disc_like(strip, uv: FloatArray) -> tuple[NDArray[np.bool_], FloatArray]:
    """Where the footprint is a disc about the contact point (reach within
    :data:`DISC_LIKE` half widths), and the half widths."""
    half = _half_width(strip, uv)
    reach = np.asarray(strip.footprint_reach(uv[:, 0], uv[:, 1]), float)
    ok = np.isfinite(half) & (half > 0)
    return ok & ~(np.isfinite(reach) & (reach > DISC_LIKE * half)), half


def _dense_points(request: PathRequest, chains: Sequence[tuple], step: float) -> tuple[FloatArray, FloatArray]:
    """3-D points every ``step`` mm along every chain, and (chain, vertex) of the vertex each follows."""
    surface = request.surface
    pts, owner = [], []
    for k, (uv, _) in enumerate(chains):
        S = surface.point(uv[:, 0], uv[:, 1])
        pts.append(S)
        owner.append(np.column_stack([np.full(len(S), k), np.arange(len(S))]))
        if len(S) < 2:
            continue
        seg = np.linalg.norm(np.diff(S, axis=0), axis=1)
        n = np.maximum(np.ceil(seg / step).astype(int) - 1, 0)
        if n.sum() == 0:
            continue
        i = np.repeat(np.arange(len(seg)), n)
        t = (np.concatenate([np.arange(1, m + 1) for m in n]) / np.repeat(n + 1, n))[:, None]
        pts.append(S[i] + t * (S[i + 1] - S[i]))
        owner.append(np.column_stack([np.full(len(i), k), i + (t[:, 0] > 0.5)]))
    return np.vstack(pts), np.vstack(owner)


def add_spurs(
    request: PathRequest, chains: Sequence[tuple], nodes: NDArray[np.bool_], zone=None, keep_out=None
) -> tuple[list[tuple], int]:
    """``(uv, cells)`` chains with spurs to the test points left farther than ``w/2`` from them.

    ``nodes`` marks the grid nodes of active cells (where the footprint's shape
    is first judged). ``zone`` (a uv polygon, optional) bounds the test points: the pattern's
    zone. ``keep_out`` (optional) is where no spur may go: the holes' zone,
    which the contour passes finish (a spur may start on one of them and run
    out of it). Returns the chains and the number of spurs added.
    """
    chains = [(np.asarray(uv, float), cells) for uv, cells in chains]
    if not chains:
        return chains, 0
    strip, surface = request.strip, request.surface
    g = request.grid
    disc_nodes, half_nodes = _disc_like(strip, g.nodes()[nodes])
    if not disc_nodes.any():  # a flat end everywhere: turning on the spot sweeps such points
        return chains, 0
    uv_t, ij, step = _test_points(request, zone, 0.25 * float(half_nodes[np.isfinite(half_nodes)].min()))
    if len(uv_t) == 0:
        return chains, 0
    if disc_nodes.all():
        half = _half_width(strip, uv_t)
        keep = np.isfinite(half) & (half > 0)
    else:
        keep, half = _disc_like(strip, uv_t)
    uv_t, ij, half = uv_t[keep], ij[keep], half[keep]
    P_t = surface.point(uv_t[:, 0], uv_t[:, 1])
    total = 0
    for _ in range(ROUNDS):
        dense, owner = _dense_points(request, chains, 0.25 * float(half.min()))
        tree = cKDTree(dense)
        dist, _ = tree.query(P_t)
        # Spurs aim at the local maxima of the distance (sharpened between samples) that lie
        # beyond w/2 but within MAX_GAP half widths: a gap at a node or a corner. Farther means a
        # grid too coarse for the strip (a band between tracks), which the verdict reports.
        targets = _local_maxima(ij, dist / half, SHARPEN_FROM)
        if len(targets) == 0:
            break
        uv_q, _ = _sharpened(request, zone, tree, uv_t[targets], step)
        Q = surface.point(uv_q[:, 0], uv_q[:, 1])
        dist_q, idx = tree.query(Q)
        half_q = half[targets]
        far = np.flatnonzero((dist_q > half_q) & (dist_q <= MAX_GAP * half_q))
        if len(far) == 0:
            break
        spurs: dict[tuple[int, int], list[FloatArray]] = {}
        for q in far[np.argsort(-dist_q[far])]:
            k, p = (int(x) for x in owner[idx[q]])
            uv_c = chains[k][0][p]
            S_c = surface.point(np.array([uv_c[0]]), np.array([uv_c[1]]))[0]
            gap = float(np.linalg.norm(Q[q] - S_c))
            frac = max(gap - REACH_FRACTION * half_q[q], 0.0) / gap if gap > 0 else 0.0
            tip = uv_c + frac * (uv_q[q] - uv_c)
            if not request.region.contains(tip[0], tip[1]) or (
                keep_out is not None and shapely.intersects(keep_out, shapely.LineString([0.5 * (uv_c + tip), tip]))
            ):
                continue
            spurs.setdefault((k, p), []).append(tip)
        if not spurs:
            break
        chains = _with_spurs(chains, spurs)
        total += sum(len(v) for v in spurs.values())
    return chains, total


def _with_spurs(chains: Sequence[tuple], spurs: dict[tuple[int, int], list[FloatArray]]) -> list[tuple]:
    """Insert ``tip, vertex`` after each spurred vertex (the added points carry no cell)."""
    out = []
    for k, (uv, cells) in enumerate(chains):
        rows = sorted(p for (kk, p) in spurs if kk == k)
        if not rows:
            out.append((uv, cells))
            continue
        parts_uv, parts_cells, start = [], [], 0
        for p in rows:
            parts_uv.append(uv[start : p + 1])
            parts_cells.append(None if cells is None else cells[start : p + 1])
            for tip in spurs[(k, p)]:
                parts_uv.append(np.vstack([tip, uv[p]]))
                parts_cells.append(np.full((2, 2), -1, np.int64))
            start = p + 1
        parts_uv.append(uv[start:])
        parts_cells.append(None if cells is None else cells[start:])
        new_cells = None if cells is None else np.vstack(parts_cells)
        out.append((np.vstack(parts_uv), new_cells))
    return out
