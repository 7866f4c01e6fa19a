"""Finishing up to the boundary: CC points kept off the holes, contour passes along every loop.

A grid's cells do not end where the region does: a cell can lie partly in a
hole or, on an iso-parametric grid, partly outside a trimmed outer loop. The
grids therefore keep every cell that meets the region (:mod:`csfc_grids`),
and :func:`~._common.assemble` passes every strategy's chains through
:func:`finish_boundaries`, which plans the boundary in three parts:

* **The zone of the pattern.** A CC point of the strategy's own pattern may
  turn any way there, and the orientation may pivot the tool about it, so
  it must lie at least the tool's *footprint reach* ``D`` from every hole
  (:meth:`~csfc_core.contracts.interfaces.StripModel.footprint_reach`: the
  farthest the tool finishes from its contact point, over every feed; for
  a flat end at a small lead that is far more than half a strip). A
  trimmed outer loop (not an axis-aligned rectangle) is not keep-out; the
  pattern stays half a strip width ``w/2`` inside it. Pattern points outside
  the zone are moved to its nearest point, and a move that would still
  cross a hole's zone (deeper than a tenth of ``w/2``) is cut where it enters
  and where it leaves it (retract, rapid, plunge), its parts outside kept.
* **Contour passes round each hole.** The band between a hole and the
  zone is finished by passes that follow the hole, feeding along it in one
  sense: the first where its footprint, swept along the hole, stops
  :data:`HOLE_CLEARANCE_MM` short of it (:meth:`StripModel.edge_offset`, for
  the sense whose cut reaches further, :func:`.hole_rings.hole_side`), the last on the
  zone's edge ``D``, and as many between as keep neighbouring passes no more
  than a strip width ``w`` apart (``w``: :meth:`StripModel.pass_width_uv`,
  the strip one pass cuts). Where the tool trails its contact point the
  offsets are mitred at corners and the passes run their trail past each
  corner before they turn (:func:`.pass_points._carried_past_corners`). A
  pass is clipped where its own footprint, for its feed along the loop,
  would meet another hole (:func:`footprint_clear`): it knows its feed, so
  the any-feed reach that keeps the pattern off does not apply.
* **A contour pass along a trimmed outer loop**, at ``w/2``, clipped where
  its footprint would meet a hole.

Distances are measured on the surface: each loop edge is subdivided to a
quarter of the narrowest strip, each piece is offset along its in-surface
normal (``n x t``, converted to (u, v)) by the distance of that pass at its
ends, and the swept quadrilaterals plus the joins at the vertices (round, or mitred) are
unioned with the loop (shapely), which handles sharp corners and offsets
that meet each other or the outer loop.

Holes that the job declares open (``[region] open_holes = true``, through
holes) are neither keep-out nor followed: tracks cross them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon

from csfc_core.contracts.geometry import uv_step
from csfc_core.contracts.interfaces import PathRequest

from .hole_rings import HOLE_CLEARANCE_MM, edge_bend, ring_lead
from .pass_points import _carried_past_corners, _closed, _uv_steps, pass_cc_points

FloatArray = NDArray[np.float64]

#: Round-join directions per vertex (an offset corner of up to 180 degrees).
_FAN = 8
#: Loop edges (a quarter strip width each) either side over which the footprint's reach, which
#: jumps by a sampling step from edge to edge, is bounded smoothly (:func:`_smooth_upper`).
_REACH_WINDOW = 4
#: Deviation (mm) allowed when a pass's outline is simplified (see :func:`boundary_plan`).
PASS_SMOOTHING_MM = 0.05
#: A move may enter a hole's zone by this fraction of w/2 (chords of the offset curve) before it is cut.
_SLACK = 0.1


@dataclass
class _Loop:
    """A boundary loop split into short edges, with the distances each pass needs there."""

    P: FloatArray  # (k, 2) edge starts; edge k runs P[k] -> P[k + 1] (cyclic)
    normal: FloatArray  # (k, 2) (u, v) step of unit 3-D length, into the region
    half: FloatArray  # (k,) w/2 for a feed along the loop (mm)
    reach: FloatArray  # (k,) the tool's footprint reach (mm); w/2 for the outer loop
    side: FloatArray | None = None  # (k,) how far a pass fed along it in ``sense`` cuts towards it (mm; holes)
    sense: int = 1  # +1: the passes feed in the order of P, -1: against it
    trail: FloatArray | None = None  # (k,) how far behind its CC point the first pass cuts nearest the hole (mm)
    lead: float = 0.0  # the least lead (rad) of the passes round it (:func:`.hole_rings.ring_lead`; 0: the strip's own)


@dataclass
class BoundaryPlan:
    """The zone of the pattern's CC points, the keep-out of its moves and the contour passes."""

    zone: shapely.Geometry
    keep_out: shapely.Geometry | None
    passes: list[FloatArray]  # (k, 2) polylines in (u, v); closed ones repeat their first point
    passes_per_loop: list[int]
    reach_mm: float
    step_mm: float  # spacing of the passes' reference points
    half_mm: float = 0.0  # the narrowest half strip along the loops
    #: Per pass: False for one led by its trail (:func:`.pass_points.leading_cc_points`); True for a pass round a
    #: hole, placed for its sense of feed and its footprint's sweep (:func:`.hole_rings.hole_side`) and carried
    #: past its corners (:func:`_carried_past_corners`): its sense is kept when the passes are ordered.
    fixed_sense: list[bool] | None = None
    #: Per pass: the least lead (rad) it runs at (:func:`.hole_rings.ring_lead`; 0: the strip's own).
    min_lead: list[float] | None = None


def _in_surface_normals(surface, uv: FloatArray, d_uv: FloatArray) -> FloatArray:
    """For feed directions ``d_uv`` (in (u, v)) at ``uv``: the (u, v) step of unit
    3-D length along the left in-surface normal ``n x t`` of the feed."""
    d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
    n = surface.normal(uv[:, 0], uv[:, 1])
    t = d_uv[:, :1] * d.Su + d_uv[:, 1:] * d.Sv
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return _uv_steps(surface, uv, np.cross(n, t))


def _resample(loop: FloatArray, surface, step: float) -> FloatArray:
    """Closed loop (no repeated end) with every edge split to at most ``step`` mm on the surface."""
    P = np.vstack([loop, loop[:1]])
    S = surface.point(P[:, 0], P[:, 1])
    out = []
    for k in range(len(loop)):
        n = max(1, int(np.ceil(np.linalg.norm(S[k + 1] - S[k]) / step)))
        t = np.arange(n)[:, None] / n
        out.append(P[k] + t * (P[k + 1] - P[k]))
    return np.vstack(out)


def _filled(values: FloatArray, fallback: float) -> FloatArray:
    """Non-finite or non-positive values replaced by the largest good one (or ``fallback``)."""
    good = np.isfinite(values) & (values > 0)
    return np.where(good, values, values[good].max() if good.any() else fallback)


def _sample_loop(loop: FloatArray, request: PathRequest, *, hole: bool) -> _Loop:
    """The loop's edges, inward normals, strip half-widths and (for a hole) footprint reach."""
    surface, strip = request.surface, request.strip
    coarse = _resample(loop, surface, np.inf)
    tang0 = np.roll(coarse, -1, axis=0) - coarse
    w0 = np.asarray(strip.pass_width_uv(coarse[:, 0], coarse[:, 1], tang0[:, 0], tang0[:, 1]), float)
    w0 = w0[np.isfinite(w0) & (w0 > 0)]
    step = 0.25 * float(w0.min()) if w0.size else 1.0
    P = _resample(loop, surface, step)
    tang = np.roll(P, -1, axis=0) - P
    mid = P + 0.5 * tang
    half = 0.5 * _filled(np.asarray(strip.pass_width_uv(mid[:, 0], mid[:, 1], tang[:, 0], tang[:, 1]), float), 2 * step)
    normal = _in_surface_normals(surface, mid, tang)
    # n x t is the left or the right normal depending on the surface's orientation: point it into the region.
    region = request.region
    eps = 1e-4 * max(region.bounds[2] - region.bounds[0], region.bounds[3] - region.bounds[1])
    probe = mid + eps * normal / np.linalg.norm(normal, axis=1, keepdims=True)
    if np.mean(region.contains(probe[:, 0], probe[:, 1])) < 0.5:
        normal = -normal
    reach, side = half, None
    if hole:
        reach = _smooth_upper(_filled(np.asarray(strip.footprint_reach(mid[:, 0], mid[:, 1]), float), 2 * half.max()))
        reach = np.maximum(reach, half)
        lead, side, trail, sense = ring_lead(request, P, mid, tang, normal)
        if lead > 0:  # the passes round it lean further, and cut narrower strips
            half = 0.5 * _filled(np.asarray(strip.pass_width_uv(mid[:, 0], mid[:, 1], tang[:, 0], tang[:, 1], lead), float), 2 * step)
        return _Loop(P, normal, half, reach, np.minimum(_filled(side, half.max()), reach), sense, np.nan_to_num(trail), lead)
    return _Loop(P, normal, half, reach)


def _smooth_upper(values: FloatArray, window: int = _REACH_WINDOW) -> FloatArray:
    """A smooth upper bound of a cyclic sequence: the moving average of its moving maximum
    (both over ``2 window + 1`` neighbours). Every value of the result is at least the
    original there: each term of the average is a maximum over a window holding it."""
    n = len(values)
    if n == 0:
        return values
    k = np.arange(-window, window + 1)
    idx = (np.arange(n)[:, None] + k[None, :]) % n
    upper = values[idx].max(axis=1)
    return upper[idx].mean(axis=1)


def _band(lp: _Loop, dist: FloatArray, surface, seam: float, mitre: bool = False) -> shapely.Geometry:
    """The band swept by offsetting the loop into the region by ``dist`` (mm, per edge), with
    round joins, or with ``mitre`` joins (:func:`_mitres`) where the offset turns round a corner."""
    P, Q = lp.P, np.roll(lp.P, -1, axis=0)
    off = lp.normal * dist[:, None]
    quads = shapely.polygons(np.stack([P, Q, Q + off, P + off], axis=1))
    radius = 0.5 * (np.roll(dist, 1) + dist)
    if mitre:
        joins = _mitres(lp, radius, surface)
    else:
        # Round joins: directions interpolated between the normals of the two edges
        # at each vertex, rescaled to the mean distance of the two on the surface.
        angles = np.linspace(0.0, 1.0, _FAN)[None, :, None]
        lerp = (1 - angles) * np.roll(lp.normal, 1, axis=0)[:, None, :] + angles * lp.normal[:, None, :]
        fan_dirs = lerp / _metric_length(surface, P, lerp)[..., None] * radius[:, None, None]
        joins = shapely.polygons(np.concatenate([P[:, None, :], P[:, None, :] + fan_dirs], axis=1))
    # Neighbouring pieces meet edge to edge up to rounding: a small buffer closes the seams. Pieces
    # of next to no area (a join where the loop runs straight on) add nothing, and GEOS warns on them.
    pieces = np.r_[quads, joins]
    pieces = pieces[shapely.area(pieces) > seam**2]
    return shapely.union_all(shapely.buffer(pieces, seam, join_style="mitre"))


#: A mitre join reaches at most this many times the offset from its corner (a turn of up to
#: 120 degrees is mitred in full); sharper corners are bevelled there.
MITRE_LIMIT = 2.0


def _mitres(lp: _Loop, radius: FloatArray, surface) -> NDArray[np.object_]:
    """Mitre joins at the loop's vertices: from the vertex over the two edges' offset points to
    the point ``radius`` from both edges' offset lines (on the surface), bevelled where that
    point would lie more than :data:`MITRE_LIMIT` times the radius from the vertex.

    Round a corner that the offset turns outwards (an island's convex corner) a pass on a mitred
    offset runs straight on to the mitre point and turns there. A flat end's disc trails its
    contact point: on a round join it swings wide of the corner and leaves the corner's band uncut
    within about the trail of it (on the saddle with a square island, r = 3, h = 0.2: a spot 0.95 mm
    from the corner was left 0.72 mm high), while the straight run reaches it.
    """
    P = lp.P
    n1, n2 = np.roll(lp.normal, 1, axis=0), lp.normal
    d = surface.derivatives(P[:, 0], P[:, 1], order=1)
    # (u, v) combinations of n1, n2 map onto the same combinations of their (unit) 3-D images.
    T1, T2 = (n[:, :1] * d.Su + n[:, 1:] * d.Sv for n in (n1, n2))
    c = np.clip(np.einsum("ij,ij->i", T1, T2), -1.0, 1.0)[:, None]
    r = radius[:, None]
    A, B = r * n1, r * n2
    full = (1.0 + c >= 2.0 / MITRE_LIMIT**2)[:, 0]
    X = r * (n1 + n2) / np.maximum(1.0 + c, 1e-12)  # r from both offset lines: |X| = r / cos(turn / 2)
    # Bevelled: along each offset line from A (B) towards X, to depth MITRE_LIMIT r along the bisector.
    sin_half, cos_half = np.sqrt(np.maximum(0.5 * (1.0 - c), 1e-24)), np.sqrt(np.maximum(0.5 * (1.0 + c), 0.0))
    s = r * (MITRE_LIMIT - cos_half) / sin_half
    across = np.sqrt(np.maximum(1.0 - c**2, 1e-24))
    t1, t2 = A + s * (n2 - c * n1) / across, B + s * (n1 - c * n2) / across
    pts = np.where(full[:, None, None], np.stack([A, X, X, B], axis=1), np.stack([A, t1, t2, B], axis=1))
    return shapely.polygons(np.concatenate([P[:, None, :], P[:, None, :] + pts], axis=1))


def _trails(request: PathRequest, lp: _Loop) -> bool:
    """Whether the tool's strip edges trail its contact point along the loop (a flat or bull end:
    its passes then get mitred corners, :func:`_mitres`)."""
    left, right = (np.asarray(x, float) for x in request.strip.footprint_trail(lp.P[:, 0], lp.P[:, 1]))
    return bool(np.nanmax(np.r_[left, right, 0.0]) > 0.0)


def _metric_length(surface, P: FloatArray, du: FloatArray) -> FloatArray:
    """3-D length of the (u, v) steps ``du`` (k, f, 2) at the points ``P`` (k, 2)."""
    d = surface.derivatives(P[:, 0], P[:, 1], order=1)
    v = du[..., :1] * d.Su[:, None, :] + du[..., 1:] * d.Sv[:, None, :]
    L = np.linalg.norm(v, axis=-1)
    return np.where(L > 0, L, 1.0)


def _grown_hole(hole: FloatArray, band: shapely.Geometry) -> shapely.Geometry:
    """The hole with its band, gaps between the swept pieces filled (outlines only)."""
    grown = shapely.union(band, Polygon(hole))
    return shapely.union_all([Polygon(g.exterior) for g in getattr(grown, "geoms", [grown]) if g.geom_type == "Polygon"])


def _hole_distances(lp: _Loop) -> list[FloatArray]:
    """Per-edge offsets of the passes round one hole: first where its footprint stops the clearance
    short of the hole (:func:`.hole_rings.hole_side`), the reach last, evenly between, so that neighbouring
    passes are at most w apart."""
    first = lp.half + HOLE_CLEARANCE_MM if lp.side is None else lp.side
    extra = np.maximum(lp.reach - first, 0.0)
    gaps = int(np.ceil(float(np.max(extra / (2.0 * lp.half - HOLE_CLEARANCE_MM))) - 1e-9))
    if gaps <= 0:
        return [np.maximum(lp.reach, first)]
    return [first + extra * (k / gaps) for k in range(gaps + 1)]


def trimmed(region) -> bool:
    """Is the outer loop trimmed (not the axis-aligned rectangle of its bounds)?"""
    outer = Polygon(region.outer)
    return not np.isclose(outer.area, outer.envelope.area, rtol=1e-9)


def uv_per_mm(request: PathRequest) -> float:
    """Smallest (u, v) length of 1 mm on the surface over the region's loops (a conservative scale)."""
    pts = np.vstack([request.region.outer, *request.region.holes])
    d = request.surface.derivatives(pts[:, 0], pts[:, 1], order=1)
    big = max(float(np.linalg.norm(d.Su, axis=1).max()), float(np.linalg.norm(d.Sv, axis=1).max()))
    return 1.0 / big


def _without_slivers(zone: shapely.Geometry, tiny: float) -> shapely.Geometry:
    """Parts of the zone (and gaps in it) smaller than ``tiny`` (uv area) dropped:
    slivers between swept pieces are no place for a tool."""
    parts = [
        Polygon(g.exterior, [r for r in g.interiors if Polygon(r).area >= tiny])
        for g in getattr(zone, "geoms", [zone])
        if g.geom_type == "Polygon" and g.area >= tiny
    ]
    return shapely.union_all(parts) if parts else Polygon()


def _lines(geom: shapely.Geometry, tol: float) -> list[FloatArray]:
    """The polylines of a (multi)line geometry, merged and simplified to ``tol``."""
    if geom.is_empty:
        return []
    if geom.geom_type == "MultiLineString":
        geom = shapely.line_merge(geom)
    out = []
    for line in getattr(geom, "geoms", [geom]):
        if line.geom_type == "LineString" and not line.is_empty:
            xy = np.asarray(line.simplify(tol).coords)
            if len(xy) >= 2:
                out.append(xy)
    return out


def footprint_clear(request: PathRequest, uv: FloatArray, obstacle: shapely.Geometry, led: bool = True) -> NDArray[np.bool_]:
    """Per reference point ``uv`` of a pass: does the tool's footprint keep off ``obstacle``?

    The footprint is the pass's own (:meth:`StripModel.footprint_outline` for
    the feed along the pass), not the any-feed disc of the reach: a pass that
    feeds past a hole reaches it only across its feed. It is taken both ways
    along the pass (the order of the passes is decided later) and led by
    either side's trail (:func:`.pass_points.leading_cc_points`), as the convex hull of all
    four, mapped to (u, v) to first order. A pass that is not ``led`` (one round a hole, which
    keeps its sense and its CC points: :attr:`BoundaryPlan.fixed_sense`) has its footprint for its
    own feed only, unshifted.
    """
    uv = np.asarray(uv, float)
    ok = np.ones(len(uv), bool)
    if obstacle is None or obstacle.is_empty or len(uv) < 2:
        return ok
    surface, strip = request.surface, request.strip
    d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
    t_uv = np.gradient(uv, axis=0)
    feed = t_uv[:, :1] * d.Su + t_uv[:, 1:] * d.Sv
    moving = np.linalg.norm(feed, axis=1) > 0
    if not moving.any():
        return ok
    feed[~moving] = feed[moving][0]
    n = surface.normal(uv[:, 0], uv[:, 1])
    t = feed - np.einsum("ij,ij->i", feed, n)[:, None] * n
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    outline = np.asarray(strip.footprint_outline(uv[:, 0], uv[:, 1], feed), float)
    left, right = (np.nan_to_num(np.asarray(a, float)) for a in strip.footprint_trail(uv[:, 0], uv[:, 1]))
    offsets = np.concatenate(
        [sign * (a[:, None, None] * t[:, None, :] + outline) for sign in (1.0, -1.0) for a in (left, right)], axis=1
    ) if led else outline
    k = offsets.shape[1]
    steps = uv_step(np.repeat(d.Su[:, None, :], k, 1), np.repeat(d.Sv[:, None, :], k, 1), offsets)
    pts = uv[:, None, :] + steps
    good = np.isfinite(pts).all(axis=(1, 2))
    hulls = shapely.convex_hull(shapely.multipoints(np.where(good[:, None, None], pts, uv[:, None, :])))
    shapely.prepare(obstacle)
    # No gouge-free pose (NaN footprint): nothing is known, keep the point off.
    return good & ~shapely.intersects(obstacle, hulls)


def clear_lines(request: PathRequest, lines: Sequence[FloatArray], obstacle: shapely.Geometry | None, step_uv: float,
                led: bool = True) -> list[FloatArray]:
    """The pieces of the polylines ``lines`` (every ``step_uv`` at most) along which
    :func:`footprint_clear` holds (``led`` as there); a closed line stays closed when it all does."""
    if obstacle is None or obstacle.is_empty:
        return list(lines)
    out = []
    for line in lines:
        dense = shapely.get_coordinates(shapely.segmentize(shapely.linestrings(line), step_uv))
        ok = footprint_clear(request, dense, obstacle, led)
        if ok.all():
            out.append(dense)
            continue
        closed = len(dense) > 2 and np.allclose(dense[0], dense[-1])
        if closed:  # start at a blocked point, so that no clear run wraps round the seam
            first = int(np.flatnonzero(~ok)[0])
            dense, ok = np.vstack([dense[first:-1], dense[:first + 1]]), np.r_[ok[first:-1], ok[:first + 1]]
        edges = np.flatnonzero(np.diff(np.r_[False, ok, False].astype(np.int8)))
        out += [dense[a:b] for a, b in zip(edges[::2], edges[1::2]) if b - a >= 2]
    return out


def _outer_side(request: PathRequest, scale: float) -> tuple[shapely.Geometry, shapely.Geometry | None, float]:
    """Where the pattern may go with respect to the outer loop, the outer pass's
    line (None when the loop is not trimmed) and the smallest w/2 along it."""
    region = request.region
    outer = Polygon(region.outer)
    if not trimmed(region):
        return outer, None, np.inf
    lp = _sample_loop(region.outer, request, hole=False)
    inner = shapely.make_valid(outer.difference(_band(lp, lp.half, request.surface, 1e-3 * lp.half.min() * scale,
                                                      mitre=_trails(request, lp))))
    return inner, inner.boundary, float(lp.half.min())


def boundary_plan(request: PathRequest) -> BoundaryPlan | None:
    """Zone, keep-out and contour passes of the region; None for a plain
    rectangle, or when every hole is open and the outer loop is not trimmed."""
    region, surface = request.region, request.surface
    holes = region.keep_out
    if not holes and not trimmed(region):
        return None
    scale = uv_per_mm(request)
    inner, outer_line, half_min = _outer_side(request, scale)
    loops = [_sample_loop(h, request, hole=True) for h in holes]
    grown: list[list[shapely.Geometry]] = []
    for hole, lp in zip(holes, loops):
        seam = 1e-3 * float(lp.half.min()) * scale
        mitre = _trails(request, lp)
        grown.append([_grown_hole(hole, _band(lp, d, surface, seam, mitre)) for d in _hole_distances(lp)])
        half_min = min(half_min, float(lp.half.min()))
    tol = _SLACK * half_min * scale
    # The outlines of the unioned pieces step by up to a few hundredths of a mm where the offset
    # distance changes from edge to edge; a pass must not follow those steps (each would be a
    # sharp turn, and the leading CC points would loop round it).
    smooth = PASS_SMOOTHING_MM * scale
    keep = shapely.union_all([g[-1] for g in grown]) if grown else Polygon()
    zone = _without_slivers(shapely.make_valid(inner.difference(keep)), (half_min * scale) ** 2)
    passes, per_loop, fixed, leads = [], [], [], []
    # The contour passes know their feed, so each is kept off the islands by its own footprint
    # (footprint_clear), not by the any-feed reach that keeps the pattern off.
    islands = [Polygon(h) for h in holes]
    step_uv = min(0.25 * half_min, 0.25) * scale
    if outer_line is not None:
        passes += clear_lines(request, _lines(outer_line, smooth), shapely.union_all(islands) if islands else None, step_uv)
        per_loop.append(len(passes))
        fixed += [False] * len(passes)
        leads += [0.0] * len(passes)
    for k, rings in enumerate(grown):
        others = shapely.union_all([h for m, h in enumerate(islands) if m != k]) if len(islands) > 1 else None
        # Placed for their sense of feed (hole_rings.hole_side), they keep it, and they run on past their corners.
        trail = float(np.max(loops[k].trail, initial=0.0))
        lines = [_carried_past_corners(request, _fed_along(line, loops[k]), trail)
                 for ring in reversed(rings) for line in _lines(shapely.intersection(ring.exterior, inner), smooth)]
        found = clear_lines(request, lines, others, step_uv, led=False)
        passes += found
        per_loop.append(len(found))
        fixed += [True] * len(found)
        leads += [loops[k].lead] * len(found)
    keep_out = None
    if holes:
        keep_out = shapely.make_valid(keep.buffer(-tol))
        shapely.prepare(keep_out)
    shapely.prepare(zone)
    reach = max((float(lp.reach.max()) for lp in loops), default=0.0)
    return BoundaryPlan(zone, keep_out, passes, per_loop, reach, min(0.25 * half_min, 0.25), half_min, fixed, leads)


def _fed_along(line: FloatArray, lp: _Loop) -> FloatArray:
    """The pass ``line`` running round its hole in the loop's sense of feed (``lp.sense`` along
    ``lp.P``): reversed when its moves run against the loop's edges nearest them."""
    P = lp.P
    tangent = lp.sense * (np.roll(P, -1, axis=0) - P)
    mid = 0.5 * (line[1:] + line[:-1])
    nearest = np.argmin(((mid[:, None, :] - P[None, :, :]) ** 2).sum(axis=2), axis=1)
    along = float(np.einsum("ij,ij->", np.diff(line, axis=0), tangent[nearest]))
    return line if along >= 0 else line[::-1].copy()


def _kept_in_zone(chain_uv: FloatArray, cells, plan: BoundaryPlan, uv_tol: float, short_uv: float = 0.0):
    """One chain moved into the zone and split where a move crosses a hole's
    keep-out: the pieces (uv, cells), the points moved and the cuts made.

    A move that crosses the keep-out keeps its parts outside it: the piece
    before ends where the move enters, the piece after starts where it
    leaves (a zigzag track is one long move from end to end, and cutting the
    whole move dropped every track that passes an island). A piece that the
    cuts made, shorter than ``short_uv`` in (u, v), is dropped: a stub by the
    keep-out, which the contour passes finish."""
    uv = np.asarray(chain_uv, float).copy()
    cells = None if cells is None else np.asarray(cells).copy()
    inside = shapely.intersects_xy(plan.zone.buffer(uv_tol), uv[:, 0], uv[:, 1])
    if not inside.all():
        boundary = plan.zone.boundary
        near = shapely.line_interpolate_point(boundary, shapely.line_locate_point(boundary, shapely.points(uv[~inside])))
        uv[~inside] = shapely.get_coordinates(near)
        if cells is not None:
            cells[~inside] = -1
    ok = np.ones(max(len(uv) - 1, 0), bool)
    moves = None
    if plan.keep_out is not None and len(uv) > 1:
        moves = shapely.linestrings(np.stack([uv[:-1], uv[1:]], axis=1))
        ok = ~shapely.intersects(plan.keep_out, moves)
    no_cell = np.full(2, -1, dtype=np.int64) if cells is None or cells.ndim == 2 else -1
    pieces: list[tuple[list, list]] = [([uv[0]], [None if cells is None else cells[0]])]
    made = [False]  # per piece: did a cut make (start or end) it?
    for k in range(len(uv) - 1):
        if ok[k]:
            pieces[-1][0].append(uv[k + 1])
            pieces[-1][1].append(None if cells is None else cells[k + 1])
            continue
        outside = shapely.difference(moves[k], plan.keep_out)
        d = uv[k + 1] - uv[k]
        length2 = max(float(d @ d), 1e-300)
        parts = []  # (t at its start, t at its end) along the move, and its two end points
        for g in getattr(outside, "geoms", [outside]):
            if g.geom_type == "LineString" and not g.is_empty:
                ends = np.asarray(g.coords)[[0, -1]]
                t = (ends - uv[k]) @ d / length2
                parts.append((sorted(t.tolist()), ends if t[0] <= t[1] else ends[::-1]))
        parts.sort(key=lambda part: part[0][0])
        for m, (t, c) in enumerate(parts):
            if m == 0 and t[0] <= 1e-9:  # the part leaving the last point: the piece runs on to the entry
                pieces[-1][0].append(c[1])
                pieces[-1][1].append(no_cell)
                continue
            pieces.append(([c[0], c[1]], [no_cell, no_cell]))
            made.append(True)
        made[-1] = True
        if parts and parts[-1][0][1] >= 1.0 - 1e-9 and len(parts[-1][1]):
            # The part reaching the next point: that point continues the last piece.
            pieces[-1][0][-1] = uv[k + 1]
            pieces[-1][1][-1] = None if cells is None else cells[k + 1]
        else:
            pieces.append(([uv[k + 1]], [None if cells is None else cells[k + 1]]))
            made.append(True)
    out = []
    for (pts, cs), cut in zip(pieces, made):
        pts = np.asarray(pts, float)
        if cut and len(pieces) > 1 and np.linalg.norm(np.diff(pts, axis=0), axis=1).sum() < short_uv:
            continue
        # Several CC points moved to one spot: keep one.
        keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > uv_tol]
        if keep.any():
            out.append((pts[keep], None if cells is None else np.asarray(cs)[keep]))
    return out, int((~inside).sum()), int((~ok).sum())


def _ordered_passes(passes: Sequence[FloatArray], here: FloatArray | None,
                    fixed_sense: Sequence[bool] | None = None) -> list[tuple[FloatArray, bool, int]]:
    """The passes in nearest-neighbour order from ``here``, each with its ``fixed_sense`` entry
    (:attr:`BoundaryPlan.fixed_sense`) and its index in ``passes``; a closed one starts at its
    point nearest to the tool, an open one at its nearer end (at its first point if its sense is kept)."""
    fixed = list(fixed_sense) if fixed_sense is not None else [False] * len(passes)
    left, out = list(zip(passes, fixed, range(len(passes)))), []
    while left:
        if here is None:
            k = 0
        else:
            k = int(np.argmin([np.linalg.norm((p if not f or _closed(p) else p[:1]) - here, axis=1).min() for p, f, _ in left]))
        ring, kept, index = left.pop(k)
        if len(ring) > 2 and np.allclose(ring[0], ring[-1]):
            loop = ring[:-1]
            if here is not None:
                loop = np.roll(loop, -int(np.argmin(np.linalg.norm(loop - here, axis=1))), axis=0)
            ring = np.vstack([loop, loop[:1]])
        elif not kept and here is not None and np.linalg.norm(ring[-1] - here) < np.linalg.norm(ring[0] - here):
            ring = ring[::-1]
        out.append((ring, kept, index))
        here = ring[-1]
    return out




def finish_boundaries(request: PathRequest, chains: Sequence[tuple], plan: BoundaryPlan | None = None) -> tuple[list[tuple], list[float], dict]:
    """Chains kept in the zone (moved, split), followed by the contour passes.

    ``chains`` are ``(uv, cells)`` pairs (``cells`` may be None), ``plan`` the
    region's :func:`boundary_plan` (None: nothing to do). Returns the new pairs, the least
    lead (rad; 0: the strip's own) each runs at (:attr:`BoundaryPlan.min_lead`), and ``info``
    entries (``contour_passes``, ``cc_points_moved``, ``chain_splits``, ``footprint_reach_mm``,
    ``contour_length_mm``, ``contour_lead_deg``: the largest lead a pass asks for, 0 if none). A rectangle without holes is returned unchanged.
    """
    if plan is None:
        return list(chains), [0.0] * len(chains), {}
    uv_tol = 1e-9 * max(1.0, float(np.abs(np.asarray(request.region.bounds)).max()))
    out, moved, splits = [], 0, 0
    for uv, cells in chains:
        pieces, m, s = _kept_in_zone(uv, cells, plan, uv_tol, 2.0 * plan.half_mm * uv_per_mm(request))
        out += pieces
        moved, splits = moved + m, splits + s
    passes = _ordered_passes(plan.passes, out[-1][0][-1] if out else None, plan.fixed_sense)
    length = 0.0
    pass_leads = plan.min_lead or [0.0] * len(plan.passes)
    leads = [0.0] * len(out)
    for ring, fixed, index in passes:
        ring = pass_cc_points(request, ring, plan.step_mm, lead=not fixed)
        S = request.surface.point(ring[:, 0], ring[:, 1])
        length += float(np.linalg.norm(np.diff(S, axis=0), axis=1).sum())
        out.append((ring, np.full((len(ring), 2), -1, dtype=np.int64)))
        leads.append(float(pass_leads[index]))
    info = {
        "contour_passes": len(passes),
        "contour_passes_per_loop": plan.passes_per_loop,
        "contour_length_mm": length,
        "footprint_reach_mm": plan.reach_mm,
        "cc_points_moved": moved,
        "chain_splits": splits,
        "contour_lead_deg": float(np.degrees(max(pass_leads, default=0.0))),
    }
    return out, leads, info
