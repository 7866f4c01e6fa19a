"""What every path strategy shares: CC points of a grid, linking rules, assembly.

A strategy orders grid nodes or cell centres into *chains*: runs of CC points
the tool follows on the surface. :func:`assemble` densifies each chain to the
chord tolerance, evaluates points, normals and feed directions, and joins the
chains by air moves (:mod:`.linking`) into one :class:`Toolpath`.

Conventions of the Toolpath built here:

* ``kinds[k]`` is the move arriving at point k. The path starts with a RAPID
  to above the first CC point and a PLUNGE onto it; each chain ends with a
  RETRACT to the safe plane, followed (except after the last) by a RAPID to
  above the next chain and a PLUNGE onto it.
* Points in the air have NaN ``uv``; their ``normals`` and ``feed`` are those
  of the CC point they leave (retract) or approach (rapid), so later stages
  get finite orientation data everywhere.
* ``feed`` at a CC point is the unit direction to the next point of its chain
  projected onto the tangent plane; the last point of a chain copies the
  previous one.
* ``cells`` holds the cell index (i, j) of CC points that are cell centres;
  -1 for nodes, densification points and air points.
* A chain that starts or ends at a cell centre is carried on, along its first
  or last segment, to the edge of that cell (clipped to the region): the cell
  is the area its CC point answers for, and the tool cuts nothing ahead of
  its contact point where the pass stops (:func:`extend_cell_ends`). Node
  paths (zigzag, spiral) already end on the cell edges.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import shapely
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import PathRequest
from csfc_core.contracts.model import Grid, MoveKind, Toolpath
from csfc_core.contracts.schema import Schema

from .boundary_passes import BoundaryPlan, boundary_plan, finish_boundaries
from .rest_passes import finish_rest
from .densify import densify_uv
from .spurs import add_spurs
from .linking import air_points, safe_z

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


@dataclass
class Chain:
    """CC points followed on the surface without lifting the tool."""

    uv: FloatArray  # (k, 2)
    cells: IntArray | None = None  # (k, 2) cell index per point, -1 where none


# --------------------------------------------------------------- the request
def read_options(schema: Schema, request: PathRequest) -> dict[str, Any]:
    """Validate the strategy's options; a job has already filled in defaults,
    and ``None`` (an option left unset) means the default again."""
    table = {k: v for k, v in request.options.items() if v is not None}
    return schema.validate(table, source=request.source, section="path")


# ------------------------------------------------------------------ the grid
def require_active(grid: Grid, source: str) -> BoolArray:
    """The grid's cell mask; raises InputError when no cell is active."""
    active = grid.active
    if not active.any():
        raise InputError("the grid has no active cell to machine (check region and mask)", source=source, field="path")
    return active


def cell_cc_points(request: PathRequest) -> tuple[FloatArray, FloatArray]:
    """Cell centres in (u, v) (mean of the 4 corners) and their CC points S(centre)."""
    uv = request.grid.cell_centres()
    return uv, request.surface.point(uv[..., 0], uv[..., 1])


def neighbour_distances(P: FloatArray) -> tuple[FloatArray, FloatArray]:
    """3-D distances between grid neighbours of a (n, m, 3) array: along i and along j."""
    return np.linalg.norm(np.diff(P, axis=0), axis=-1), np.linalg.norm(np.diff(P, axis=1), axis=-1)


def active_nodes(active: BoolArray) -> BoolArray:
    """Nodes (n + 1, m + 1) that are a corner of at least one active cell."""
    n, m = active.shape
    out = np.zeros((n + 1, m + 1), bool)
    out[:-1, :-1] |= active
    out[1:, :-1] |= active
    out[:-1, 1:] |= active
    out[1:, 1:] |= active
    return out


def _padded(active: BoolArray) -> BoolArray:
    A = np.zeros((active.shape[0] + 2, active.shape[1] + 2), bool)
    A[1:-1, 1:-1] = active
    return A


def node_steps_on_surface(active: BoolArray, a: IntArray, b: IntArray) -> BoolArray:
    """True where the straight move between nodes a and b (k, 2) stays on active cells.

    Grid neighbours qualify when the edge between them borders an active
    cell; diagonal neighbours when the cell they span is active.
    """
    A = _padded(active)  # cell (ci, cj) is A[ci + 1, cj + 1]; outside is False
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    di, dj = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    i0, j0 = np.minimum(a[:, 0], b[:, 0]), np.minimum(a[:, 1], b[:, 1])
    along_i = (np.abs(di) == 1) & (dj == 0)
    along_j = (di == 0) & (np.abs(dj) == 1)
    diag = (np.abs(di) == 1) & (np.abs(dj) == 1)
    ok = np.zeros(len(a), bool)
    # edge (i0, j)-(i0 + 1, j) borders cells (i0, j - 1) and (i0, j)
    ok |= along_i & (A[i0 + 1, a[:, 1]] | A[i0 + 1, a[:, 1] + 1])
    # edge (i, j0)-(i, j0 + 1) borders cells (i - 1, j0) and (i, j0)
    ok |= along_j & (A[a[:, 0], j0 + 1] | A[a[:, 0] + 1, j0 + 1])
    ok |= diag & A[i0 + 1, j0 + 1]
    return ok


def cell_steps_on_surface(active: BoolArray, a: IntArray, b: IntArray) -> BoolArray:
    """True where the move between the centres of cells a and b (k, 2) stays on active cells.

    Edge neighbours qualify when both are active; diagonal neighbours when
    the two cells they share the corner with are active too.
    """
    A = _padded(active)
    a, b = np.asarray(a, np.int64), np.asarray(b, np.int64)
    di, dj = b[:, 0] - a[:, 0], b[:, 1] - a[:, 1]
    both = A[a[:, 0] + 1, a[:, 1] + 1] & A[b[:, 0] + 1, b[:, 1] + 1]
    edge = np.abs(di) + np.abs(dj) == 1
    diag = (np.abs(di) == 1) & (np.abs(dj) == 1)
    corner = A[a[:, 0] + 1, b[:, 1] + 1] & A[b[:, 0] + 1, a[:, 1] + 1]
    return both & (edge | (diag & corner))


def runs(ok: BoolArray) -> list[tuple[int, int]]:
    """Split a sequence of n points into [start, stop) runs where step k -> k+1 is ok[k]."""
    n = len(ok) + 1
    breaks = np.flatnonzero(~np.asarray(ok, bool)) + 1
    bounds = np.r_[0, breaks, n]
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:])]


def order_pieces(first: FloatArray, last: FloatArray, start_point: FloatArray | None = None) -> list[tuple[int, bool]]:
    """Greedy nearest-neighbour order of pieces, each possibly reversed.

    ``first`` and ``last`` are the (P, 3) end points of the pieces. From
    ``start_point`` (default: the first point of piece 0) the nearest free
    piece end is taken next; a piece entered at its last point is reversed.
    Returns ``[(piece, reversed), ...]``.
    """
    P = len(first)
    if P == 0:
        return []
    free = np.ones(P, bool)
    here = first[0] if start_point is None else np.asarray(start_point, float)
    out: list[tuple[int, bool]] = []
    for _ in range(P):
        d_first = np.where(free, np.linalg.norm(first - here, axis=1), np.inf)
        d_last = np.where(free, np.linalg.norm(last - here, axis=1), np.inf)
        k_f, k_l = int(np.argmin(d_first)), int(np.argmin(d_last))
        if d_last[k_l] < d_first[k_f]:
            out.append((k_l, True))
            here = first[k_l]
            free[k_l] = False
        else:
            out.append((k_f, False))
            here = last[k_f]
            free[k_f] = False
    return out


# ------------------------------------------------------------ chain ends
def _ray_exit(corners: FloatArray, p: FloatArray, d: FloatArray) -> float | None:
    """Smallest t > 0 where ``p + t d`` crosses an edge of the quadrilateral ``corners`` (4, 2)."""
    best = None
    for k in range(4):
        a, b = corners[k], corners[(k + 1) % 4]
        e = b - a
        den = d[0] * (-e[1]) - d[1] * (-e[0])
        if abs(den) < 1e-300:
            continue
        r = a - p
        t = (r[0] * (-e[1]) - r[1] * (-e[0])) / den
        s = (d[0] * r[1] - d[1] * r[0]) / den
        if t > 1e-12 and -1e-9 <= s <= 1 + 1e-9 and (best is None or t < best):
            best = float(t)
    return best


def _clip_to_region(region, p: FloatArray, q: FloatArray) -> FloatArray | None:
    """How far the prolongation ``p -> q`` of a pass may go: to where it leaves the region when
    ``p`` is inside; when ``p`` is outside (a cell that only meets the region), to the far end of
    the region's part of the segment, if the way there crosses no hole; None when that is nowhere."""
    seg = shapely.LineString([p, q])
    if seg.length <= 0.0:
        return None
    if bool(shapely.intersects_xy(region.polygon, p[0], p[1])):
        crossings = seg.intersection(region.polygon.boundary)
        along = [seg.project(x) for x in getattr(crossings, "geoms", [crossings]) if not x.is_empty]
        along = [t for t in along if t > 1e-12 * max(1.0, seg.length)]
        t = min(along) if along else seg.length
    else:
        inside = seg.intersection(region.polygon)
        if inside.is_empty:
            return None
        t = max(seg.project(shapely.Point(c)) for g in getattr(inside, "geoms", [inside]) for c in g.coords)
        way = shapely.LineString([p, seg.interpolate(t).coords[0]])
        if any(way.intersects(shapely.Polygon(h)) for h in region.holes):
            return None
    return np.asarray(seg.interpolate(t).coords[0], float)


def _step(uv: FloatArray, before: FloatArray) -> FloatArray | None:
    """The segment ``before -> uv`` as a (u, v) step, None when it has no direction."""
    d = uv - before
    return d if np.all(np.isfinite(d)) and np.hypot(*d) > 1e-12 else None


def _carried_on(request: PathRequest, uv: FloatArray, d: FloatArray, t: float) -> FloatArray | None:
    """``uv + t d`` clipped to the region, or None when that gets nowhere."""
    q = uv + t * d
    if request.region is not None:
        q = _clip_to_region(request.region, uv, q)
    return q if q is not None and np.hypot(*(q - uv)) > 1e-9 * max(1.0, t * np.hypot(*d)) else None


def _end_point(request: PathRequest, uv: FloatArray, cell: IntArray, before: FloatArray) -> FloatArray | None:
    """Where the segment ``before -> uv`` carried on leaves the cell ``cell`` (clipped to the
    region), or None when it gets nowhere."""
    d = _step(uv, before)
    if d is None:
        return None
    i, j = int(cell[0]), int(cell[1])
    U, V = request.grid.U, request.grid.V
    corners = np.array([[U[i, j], V[i, j]], [U[i + 1, j], V[i + 1, j]], [U[i + 1, j + 1], V[i + 1, j + 1]], [U[i, j + 1], V[i, j + 1]]])
    t = _ray_exit(corners, uv, d)
    return None if t is None else _carried_on(request, uv, d, t)


def extend_cell_ends(request: PathRequest, chains: Sequence[Chain]) -> tuple[list[Chain], int]:
    """Chains whose first and last CC points are cell centres carried on to the edge of those cells.

    A pass that stops at a cell centre leaves half a cell ahead of it uncut: the tool cuts
    behind or around its contact point, not ahead of it, and the neighbouring tracks (or none, at
    the region's boundary) only reach the cell's edge. The end segment is therefore prolonged,
    straight in (u, v), to where it leaves the end cell, and no further than the region. A closed
    chain (its last cell is its first) and a single point have no end to carry on. Returns the
    chains and the number of points added.
    """
    out: list[Chain] = []
    added = 0
    for c in chains:
        uv = np.asarray(c.uv, float)
        if c.cells is None or len(uv) < 2 or np.array_equal(c.cells[0], c.cells[-1]):
            out.append(c)
            continue
        cells = np.asarray(c.cells, np.int64)
        head = _end_point(request, uv[0], cells[0], uv[1]) if cells[0, 0] >= 0 else None
        tail = _end_point(request, uv[-1], cells[-1], uv[-2]) if cells[-1, 0] >= 0 else None
        parts_uv, parts_cells = [uv], [cells]
        none = np.full((1, 2), -1, np.int64)
        if head is not None:
            parts_uv.insert(0, head[None])
            parts_cells.insert(0, none)
        if tail is not None:
            parts_uv.append(tail[None])
            parts_cells.append(none)
        added += (head is not None) + (tail is not None)
        out.append(Chain(uv=np.vstack(parts_uv), cells=np.vstack(parts_cells)))
    return out, added


def carry_on_node_end(request: PathRequest, chain: Chain) -> Chain:
    """A chain of grid nodes whose last node lies inside the region (with active cells all round
    it: the caller's to check), carried on by half its last step (straight in (u, v), no further
    than the region).

    The neighbouring tracks finish up to half a node step from a node, and the tool cuts behind or
    around its contact point, not ahead of it: a track that ends at an interior node (a spiral at
    its centre) leaves the half step ahead of it to nobody. On a 30 mm plane with nodes 5 mm apart,
    a flat end r = 3 mm left the spot 0.9 mm ahead of the spiral's centre at 3.8 h.
    """
    uv = np.asarray(chain.uv, float)
    d = _step(uv[-1], uv[-2]) if len(uv) >= 2 else None
    q = None if d is None else _carried_on(request, uv[-1], d, 0.5)
    if q is None:
        return chain
    cells = None if chain.cells is None else np.vstack([chain.cells, np.full((1, 2), -1, np.int64)])
    return Chain(uv=np.vstack([uv, q[None]]), cells=cells)


def carry_on_reversals(request: PathRequest, chain: Chain, where: BoolArray) -> tuple[Chain, int]:
    """A chain of cell centres carried on, at each of the points ``where`` that turns sharper
    than 90 degrees, to the edge of the cell it turns in (no further than the region), and back.

    The tool cuts behind or around its contact point, not ahead of it. A turn of up to 90 degrees
    sweeps the part of the cell ahead of the turn with the next segment's strip; a sharper one
    turns back and leaves it to nobody, like a track that stops there. (Only where the caller
    knows the neighbouring tracks do not reach it: between cells of unequal size the centres
    turn by more than 90 degrees with finer tracks all round.) Returns the chain and the number
    of points added.
    """
    uv = np.asarray(chain.uv, float)
    if chain.cells is None or len(uv) < 3:
        return chain, 0
    cells = np.asarray(chain.cells, np.int64)
    d = np.diff(uv, axis=0)
    sharp = np.flatnonzero((np.einsum("ij,ij->i", d[:-1], d[1:]) < 0) & np.asarray(where, bool)[1:-1]) + 1
    at, points = [], []
    for k in sharp.tolist():
        if cells[k, 0] < 0:
            continue
        q = _end_point(request, uv[k], cells[k], uv[k - 1])
        if q is not None:
            at.append(k + 1)
            points.append(q)
    if not at:
        return chain, 0
    return Chain(uv=np.insert(uv, at, points, axis=0), cells=np.insert(cells, at, [-1, -1], axis=0)), len(at)


# ---------------------------------------------------------------- assembling
def _unit(x: FloatArray) -> tuple[FloatArray, BoolArray]:
    norm = np.linalg.norm(x, axis=-1, keepdims=True)
    good = norm[..., 0] > 1e-300
    return np.where(good[..., None], x / np.where(good[..., None], norm, 1.0), 0.0), good


def _feed(surface, uv: FloatArray, P: FloatArray, N: FloatArray) -> FloatArray:
    """Projected unit directions to the next point; the last copies the previous."""
    k = len(P)
    if k == 1:
        Su = surface.derivatives(uv[:, 0], uv[:, 1], order=1).Su
        f = Su - np.einsum("ij,ij->i", Su, N)[:, None] * N
        return _unit(f)[0]
    d = np.diff(P, axis=0)
    d = d - np.einsum("ij,ij->i", d, N[:-1])[:, None] * N[:-1]
    f, good = _unit(d)
    # Repeated points (zero steps) take the nearest valid direction.
    if not good.all() and good.any():
        idx = np.where(good, np.arange(len(f)), -1)
        idx = np.maximum.accumulate(idx)
        first = int(np.argmax(good))
        idx[idx < 0] = first
        f = f[idx]
    # The last point keeps the previous direction, in its own tangent plane.
    g = f[-1] - np.dot(f[-1], N[-1]) * N[-1]
    g, ok = _unit(g[None])
    return np.vstack([f, g if ok[0] else f[-1:]])


def _densify_chains(request: PathRequest, chains: Sequence[Chain]) -> tuple[list[FloatArray], list[IntArray], int]:
    """Each chain densified to the chord tolerance, its cells kept at the
    original CC points (-1 at the added ones), and the number of points added."""
    dense_uv, dense_cells, added = [], [], 0
    for c in chains:
        uv_d, original = densify_uv(request.surface, np.asarray(c.uv, float), request.chord_tolerance)
        cells = np.full((len(uv_d), 2), -1, dtype=np.int64)
        if c.cells is not None:
            cells[original] = c.cells
        dense_uv.append(uv_d)
        dense_cells.append(cells)
        added += len(uv_d) - len(c.uv)
    return dense_uv, dense_cells, added


def _air(points: FloatArray, normals: FloatArray, feed: FloatArray, kinds: list[int]) -> tuple:
    """A block of air points: NaN ``uv`` and no cell, as the module notes promise."""
    k = len(points)
    return (np.full((k, 2), np.nan), points, normals, feed, np.array(kinds, np.int8), np.full((k, 2), -1))


def _in_path_order(
    dense_uv: list[FloatArray],
    dense_cells: list[IntArray],
    P_all: FloatArray,
    N_all: FloatArray,
    feeds: list[FloatArray],
    bounds: IntArray,
    z_plane: float,
) -> tuple[list[tuple], list[list[int]]]:
    """The (uv, points, normals, feed, kinds, cells) blocks of the path, chains
    joined by air moves, and each chain's range of point indices."""
    parts: list[tuple] = []
    ranges = []
    position = 1  # after the approach point
    for k, (uv, cells, F) in enumerate(zip(dense_uv, dense_cells, feeds)):
        P, N = P_all[bounds[k] : bounds[k + 1]], N_all[bounds[k] : bounds[k + 1]]
        if k == 0:  # rapid to above the first CC point
            parts.append(_air(air_points(P[0], P[0], z_plane)[1:], N[:1], F[:1], [MoveKind.RAPID]))
        kinds = np.full(len(P), MoveKind.FEED, dtype=np.int8)
        kinds[0] = MoveKind.PLUNGE
        parts.append((uv, P, N, F, kinds, cells))
        ranges.append([position, position + len(P)])
        position += len(P) + 2
        if k + 1 < len(dense_uv):  # retract, rapid to above the next chain
            P_next, N_next = P_all[bounds[k + 1]], N_all[bounds[k + 1]]
            parts.append(
                _air(
                    air_points(P[-1], P_next, z_plane),
                    np.vstack([N[-1], N_next]),
                    np.vstack([F[-1], feeds[k + 1][0]]),
                    [MoveKind.RETRACT, MoveKind.RAPID],
                )
            )
        else:
            parts.append(_air(air_points(P[-1], P[-1], z_plane)[:1], N[-1:], F[-1:], [MoveKind.RETRACT]))
    return parts, ranges


def _min_leads(n: int, ranges: list[list[int]], leads: Sequence[float]) -> FloatArray:
    """Per point of a path of ``n`` points, the least lead (rad) of the chain it lies on (chain
    ``k`` spans ``ranges[k]``); NaN where the chain asks for none, and in the air."""
    out = np.full(n, np.nan)
    for (start, stop), lead in zip(ranges, leads):
        if lead > 0:
            out[start:stop] = lead
    return out


#: :func:`assemble`'s ``plan`` when the strategy has not made the boundary plan (None is a plan:
#: nothing to do at the boundary).
PLAN_UNKNOWN = object()


def assemble(
    request: PathRequest,
    chains: Sequence[Chain],
    *,
    strategy: str,
    safe_height: float,
    info: dict[str, Any] | None = None,
    plan: BoundaryPlan | None | object = PLAN_UNKNOWN,
) -> Toolpath:
    """Densify the chains, add air moves between them and build the Toolpath. ``plan`` is the
    region's :func:`~.boundary_passes.boundary_plan` when the strategy has made it already."""
    surface = request.surface
    chains = [c for c in chains if len(c.uv)]
    if not chains:
        raise InputError("the path strategy produced no CC point", source=request.source, field="path")
    chains, end_points = extend_cell_ends(request, chains)
    if plan is PLAN_UNKNOWN:
        plan = boundary_plan(request)
    finished, leads, boundary_info = finish_boundaries(request, [(c.uv, c.cells) for c in chains], plan)
    nodes = active_nodes(request.grid.active)
    spurred, spurs = add_spurs(request, finished, nodes, *((None, None) if plan is None else (plan.zone, plan.keep_out)))
    if plan is not None:
        rest = finish_rest(request, [uv for uv, _ in spurred], plan, leads)
        spurred = list(spurred) + rest
        leads = leads + [0.0] * len(rest)
        boundary_info["rest_passes"] = len(rest)
    chains = [Chain(uv=uv, cells=cells) for uv, cells in spurred]
    dense_uv, dense_cells, added = _densify_chains(request, chains)
    sizes = np.array([len(u) for u in dense_uv])
    all_uv = np.vstack(dense_uv)
    P_all = surface.point(all_uv[:, 0], all_uv[:, 1])
    N_all = surface.normal(all_uv[:, 0], all_uv[:, 1])
    grid = request.grid
    # Highest point of the whole grid patch (holes included: an island may stand there).
    z_plane = safe_z(np.vstack([P_all, surface.point(grid.U, grid.V).reshape(-1, 3)]), safe_height)
    bounds = np.r_[0, np.cumsum(sizes)]
    feeds = [
        _feed(surface, uv, P_all[bounds[k] : bounds[k + 1]], N_all[bounds[k] : bounds[k + 1]])
        for k, uv in enumerate(dense_uv)
    ]
    parts, ranges = _in_path_order(dense_uv, dense_cells, P_all, N_all, feeds, bounds, z_plane)
    uv_out, P_out, N_out, F_out, K_out, C_out = (np.concatenate(x) for x in zip(*parts))

    out_info: dict[str, Any] = {
        "strategy": strategy,
        "pieces": len(chains),
        "air_links": len(chains) - 1,
        "cc_points": int(sum(len(c.uv) for c in chains)) - int(end_points),
        "end_points_added": int(end_points),
        "densify_points_added": int(added),
        "chord_tolerance_mm": float(request.chord_tolerance),
        "safe_z_mm": z_plane,
        "piece_ranges": ranges,
    }
    out_info.update(info or {})
    out_info.update(boundary_info)
    out_info["spurs"] = int(spurs)
    path = Toolpath(
        uv=uv_out,
        points=P_out,
        normals=N_out,
        feed=F_out,
        kinds=K_out.astype(np.int8),
        cells=C_out.astype(np.int64),
        min_lead_rad=_min_leads(len(uv_out), ranges, leads),
        info=out_info,
    )
    out_info["cutting_length_mm"] = path.metrics()["cutting_length_mm"]
    return path
