"""Clipping the ``iso-scallop`` tracks to the region and linking them into chains.

Tracks are clipped to the pattern's zone of :func:`~.boundary_passes.boundary_plan` (the
region when it has no holes and an untrimmed outer loop), shrunk a little where a contour pass
runs on the zone's edge. The pieces are linked boustrophedon fashion: from the end of a piece
the nearest free end on a neighbouring track, joined by a feed move along the zone's boundary
(or straight) when that move stays in the zone, crosses no keep-out and is short enough;
otherwise an air move (retract, rapid, plunge, added by :func:`~._common.assemble`) to the
nearest free end.
"""

from __future__ import annotations

import numpy as np
import shapely
import shapely.ops
from numpy.typing import NDArray
from shapely.geometry import LineString, Point, Polygon

from csfc_core.contracts.interfaces import PathRequest

from .boundary_passes import BoundaryPlan, trimmed, uv_per_mm

FloatArray = NDArray[np.float64]

#: The clipping zone is the pattern's zone shrunk by this fraction of the narrowest half strip.
ZONE_INSET = 0.1


def clip_zone(
    request: PathRequest, plan: BoundaryPlan | None, narrowest_half_mm: float
) -> tuple[shapely.Geometry, shapely.Geometry | None]:
    """Where the tracks may run: the region, or (holes, trimmed outer loop) the pattern's zone of
    :func:`~.boundary_passes.boundary_plan` shrunk by :data:`ZONE_INSET` of the narrowest half
    strip (so that no piece runs along a contour pass on the zone's edge), but not at the edges
    of an untrimmed outer loop; and the keep-out no link may cross (None when there is none).
    ``plan`` is the region's boundary plan."""
    if plan is None:
        return request.region.polygon, None

    inset = ZONE_INSET * narrowest_half_mm * uv_per_mm(request)
    zone = shapely.make_valid(plan.zone.buffer(-inset))
    if not trimmed(request.region):
        # The edges of an untrimmed outer loop have no contour pass: the tracks run up to them.
        outer = Polygon(request.region.outer)
        edge_band = shapely.intersection(plan.zone, outer.difference(outer.buffer(-2.0 * inset)))
        zone = shapely.make_valid(shapely.union(zone, edge_band))
    return zone, plan.keep_out


def _lines_of(geom) -> list[FloatArray]:
    out = []
    for g in getattr(geom, "geoms", [geom]):
        if g.geom_type == "LineString" and not g.is_empty and len(g.coords) >= 2:
            out.append(np.asarray(g.coords, float))
        elif g.geom_type in ("MultiLineString", "GeometryCollection"):
            out += _lines_of(g)
    return out


def clip_piece(piece: FloatArray, zone) -> list[FloatArray]:
    """The parts of a piece inside the zone, in the piece's order and direction."""
    line = LineString(piece)
    if zone.covers(line):
        return [piece]
    parts = _lines_of(shapely.intersection(line, zone))
    oriented = []
    for p in parts:
        a, b = line.project(Point(p[0])), line.project(Point(p[-1]))
        oriented.append((min(a, b), p if a <= b else p[::-1]))
    return [p for _, p in sorted(oriented, key=lambda x: x[0])]


class Linker:
    """Feed moves between track ends: along the zone's boundary when both ends lie on the same
    ring of it, else straight; refused when the move leaves the zone, crosses the keep-out or is
    longer than ``limit_mm``."""

    def __init__(self, surface, zone, keep_out, tol_uv: float):
        self.surface = surface
        self.zone = zone
        self.inside = zone.buffer(tol_uv)
        shapely.prepare(self.inside)
        self.keep_out = keep_out
        self.tol = tol_uv
        rings = []
        for g in getattr(zone, "geoms", [zone]):
            if g.geom_type == "Polygon":
                rings += [g.exterior, *g.interiors]
        self.rings = [LineString(r.coords) for r in rings]

    def _length(self, uv: FloatArray) -> float:
        S = self.surface.point(uv[:, 0], uv[:, 1])
        return float(np.linalg.norm(np.diff(S, axis=0), axis=1).sum())

    def _along_ring(self, a: FloatArray, b: FloatArray) -> FloatArray | None:
        pa, pb = Point(a), Point(b)
        for ring in self.rings:
            if ring.distance(pa) > self.tol or ring.distance(pb) > self.tol:
                continue
            L = ring.length
            sa, sb = ring.project(pa), ring.project(pb)
            lo_, hi_ = min(sa, sb), max(sa, sb)
            inner = shapely.ops.substring(ring, lo_, hi_)
            direct = np.asarray(inner.coords, float) if inner.geom_type == "LineString" else None
            # The other way round the ring: from hi to the ring's end and on from its start.
            wrap = None
            if L > 0:
                tail = shapely.ops.substring(ring, hi_, L)
                head = shapely.ops.substring(ring, 0.0, lo_)
                coords = [c for g in (tail, head) if g.geom_type == "LineString" for c in g.coords]
                if len(coords) >= 2:
                    wrap = np.asarray(coords, float)[::-1]  # runs lo -> hi
            best = None
            for path in (direct, wrap):
                if path is None or len(path) < 2:
                    continue
                if sa > sb:
                    path = path[::-1]
                path = np.vstack([a, path[1:-1], b]) if len(path) > 2 else np.vstack([a, b])
                if best is None or self._length(path) < self._length(best):
                    best = path
            return best
        return None

    def link(self, a: FloatArray, b: FloatArray, limit_mm: float) -> FloatArray | None:
        """The (u, v) points of a feed move from a to b (ends included), or None."""
        candidates = [p for p in (self._along_ring(a, b), np.vstack([a, b])) if p is not None]
        for path in sorted(candidates, key=self._length):
            if self._length(path) > limit_mm:
                continue
            line = LineString(path) if len(path) >= 2 and np.any(path[0] != path[-1]) else Point(path[0])
            if not self.inside.covers(line):
                continue
            if self.keep_out is not None and self.keep_out.intersects(line):
                continue
            return path
        return None


def link_tracks(surface, pieces: list[tuple[int, FloatArray]], linker: Linker, limit_mm: FloatArray) -> list[FloatArray]:
    """Chains of track pieces ``(track index, uv)``: greedy boustrophedon, each next piece on a
    neighbouring track entered at its nearer end when a feed move reaches it, else (air move)
    the nearest free piece end. ``limit_mm`` is the longest link per track."""
    if not pieces:
        return []
    track = np.array([k for k, _ in pieces])
    ends_uv = np.array([[p[0], p[-1]] for _, p in pieces])  # (P, 2 ends, 2)
    ends = surface.point(ends_uv[..., 0], ends_uv[..., 1])  # (P, 2, 3)
    free = np.ones(len(pieces), bool)
    chains: list[FloatArray] = []
    current: list[FloatArray] = []
    k, reverse, sweep = 0, False, 1
    while True:
        free[k] = False
        uv = pieces[k][1][::-1] if reverse else pieces[k][1]
        current.append(uv)
        here, here_uv = surface.point(uv[-1:, 0], uv[-1:, 1])[0], uv[-1]
        chosen = None
        for dt in (sweep, -sweep):
            cand = np.flatnonzero(free & (track == track[k] + dt))
            if not cand.size:
                continue
            d = np.linalg.norm(ends[cand] - here, axis=-1)  # (c, 2)
            for flat in np.argsort(d, axis=None):
                c, e = divmod(int(flat), 2)
                path = linker.link(here_uv, ends_uv[cand[c], e], float(limit_mm[track[k]]))
                if path is not None:
                    chosen = (int(cand[c]), e == 1, dt, path)
                    break
            if chosen is not None:
                break
        if chosen is not None:
            k, reverse, sweep, path = chosen
            if len(path) > 2:
                current.append(path[1:-1])
            continue
        chains.append(np.vstack(current))
        current = []
        if not free.any():
            break
        d = np.linalg.norm(ends - here, axis=-1)
        d[~free] = np.inf
        k, e = (int(x) for x in np.unravel_index(np.argmin(d), d.shape))
        reverse = e == 1
        sweep = 1 if np.any(free & (track == track[k] + 1)) else -1
    return chains
