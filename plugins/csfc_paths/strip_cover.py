"""What a chain of CC points finishes at the least: its strips, on the safe side of the tool's footprint.

Each feed segment of a chain finishes the strip of half its width ``w/2`` either side
(:meth:`StripModel.pass_width_uv` across that segment's feed, measured on the surface by the
in-surface normal), and where the chain turns, the tool pivots about its contact point and
swings its footprint round the outside of the turn: the sector of that radius between the two
segments' strips. Three things narrow that where the tool's footprint trails its contact
point (a flat end at a small lead cuts its strip's edges up to a tool radius behind it, more
where the surface bends up across the feed; a ball end beside it):

* **A bent chain** turns the footprint with it, and on the inside of the bend its trailing part
  swings away (:func:`bent_reach`).
* **A vertex that turns** (by :data:`JOG_DEG` or more): the tool turns on the spot or while
  feeding, as :mod:`csfc_core.stages.spot_turns` says the orientation does, and either way the
  footprint's trailing part swings away from the inside of the turn: the two strips leave a
  gap on the inside, before the vertex (:func:`_jog_gap`). On the outside the turn sweeps the
  footprint round, and the sector between the strips is finished.
* **The end of a chain** is swept on the spot, except beside a hole: there the strip is full only
  up to a trail's length before the last contact point, and ahead of that it is counted as a
  taper, from the full half width a trail back to nothing at the end point, on both sides. A
  footprint that is widest abreast of its contact point (a ball end's disc) finishes the half
  discs beyond both ends of the chain (:func:`_end_caps`).

The strips count only feed moves, not the tool's footprint ahead of or behind its contact
point, so what they miss is found on the safe side (:mod:`.rest_passes` finishes it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
import shapely.affinity
from numpy.typing import NDArray
from shapely.geometry import Polygon

from csfc_core.contracts.interfaces import PathRequest
from csfc_core.stages.spot_turns import PIVOT_TURN_DEG, SpotTurns

from .boundary_passes import _in_surface_normals, _metric_length
from .densify import densify_uv
from .pass_points import CORNER_DEG

FloatArray = NDArray[np.float64]

#: Directions of a full turn of the sectors drawn where a chain turns.
_DISC = 32


@dataclass(frozen=True)
class ChainStrips:
    """The feed segments of one chain that move (``P[k] -> Q[k]``, (u, v) steps ``d[k]``), their
    straight half widths ``half`` and reaches ``left`` and ``right`` (mm), and the signed turn
    (rad, > 0 to the left) at each interior vertex ``Q[k]``, ``k < len(P) - 1``."""

    P: FloatArray
    Q: FloatArray
    d: FloatArray
    half: FloatArray
    left: FloatArray
    right: FloatArray
    turn: FloatArray
    min_lead: float = 0.0


def chain_strips(request: PathRequest, uv: FloatArray, min_lead: float = 0.0) -> ChainStrips:
    """The :class:`ChainStrips` of a chain of CC points ``uv``, the tool leaning at least
    ``min_lead`` (rad; a pass round a hole may ask for more than the strip's own)."""
    uv = np.asarray(uv, float)
    d = np.diff(uv, axis=0)
    moving = np.linalg.norm(d, axis=1) > 0
    P, Q, d = uv[:-1][moving], uv[1:][moving], d[moving]
    if not len(P):
        empty = np.zeros(0)
        return ChainStrips(P, Q, d, empty, empty, empty, empty, min_lead)
    mid = 0.5 * (P + Q)
    half = 0.5 * np.nan_to_num(np.asarray(request.strip.pass_width_uv(mid[:, 0], mid[:, 1], d[:, 0], d[:, 1], min_lead), float))
    chain = np.vstack([P[:1], Q])
    turn = _turns(request.surface, chain)
    left, right = bent_reach(request, chain, half, turn, min_lead)
    return ChainStrips(P, Q, d, half, left, right, turn, min_lead)


def _turns(surface, uv: FloatArray) -> FloatArray:
    """Signed turn (rad, > 0 to the left of the surface's normal) at each interior vertex."""
    S = surface.point(uv[:, 0], uv[:, 1])
    e = np.diff(S, axis=0)
    a, b = e[:-1], e[1:]
    n = surface.normal(uv[1:-1, 0], uv[1:-1, 1])
    size = np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300)
    cos = np.einsum("ij,ij->i", a, b) / size
    sine = np.einsum("ij,ij->i", n, np.cross(a, b)) / size
    # A reversal (a spur's tip) turns by pi either way: counted to the left.
    return np.arccos(np.clip(cos, -1.0, 1.0)) * np.where(np.abs(sine) > 1e-12, np.sign(sine), 1.0)


def bent_reach(request: PathRequest, uv: FloatArray, half: FloatArray, turn: FloatArray,
               min_lead: float = 0.0) -> tuple[FloatArray, FloatArray]:
    """How far (mm) each segment ``uv[k] -> uv[k + 1]`` of a chain finishes to its left and right,
    its strip half width ``half`` on a straight pass and ``turn`` its vertices' turns
    (:func:`_turns`), the tool leaning at least ``min_lead`` (rad).

    Where the chain bends within the surface, with curvature ``k`` (the turn over ``R`` either
    side, divided by ``2 R``, ``R`` the footprint's reach, :meth:`StripModel.footprint_reach`; a
    corner is a pivot, see the module docstring), the footprint posed for the feed at the
    contact point sweeps round the bend's centre. On the inside of the bend its trailing part
    swings away from it: a point ``t`` behind and ``y`` in comes only
    ``1/k - sqrt((1/k - y)^2 + t^2)`` in, about ``k t^2 / 2`` less; and turned with the pass, the
    point lies over another part of the surface than on a straight pass (on a cylinder fed
    along its axis, less of the rise across it). That side's reach is the footprint's offset
    from a loop of radius ``1/k - w/2`` inside the bend (:meth:`StripModel.edge_offset` with no
    clearance, as round an island), less than the straight pass's by what ``w/2`` loses. The
    outside of the bend is counted at ``w/2`` (it reaches further: the safe side).

    On the cylinder of issue 12's tests (radius 40 mm, concave) a flat end r = 3 mm at
    h = 0.05 mm, fed along the axis round a bend of radius 18 mm, finishes 2.50 mm in from the
    bend's inside where a straight pass finishes 2.77 mm (the verifier measured 2.55 and 2.82).
    """
    surface, strip = request.surface, request.strip
    S = surface.point(uv[:, 0], uv[:, 1])
    length = np.linalg.norm(np.diff(S, axis=0), axis=1)
    smooth = np.where(np.abs(turn) < np.radians(CORNER_DEG), turn, 0.0)  # a corner is a pivot
    s = np.concatenate([[0.0], np.cumsum(length)])  # arc length at the vertices
    total = np.concatenate([[0.0], np.cumsum(smooth)])  # turn of the interior vertices up to k
    mid = 0.5 * (uv[:-1] + uv[1:])
    window = np.maximum(np.nan_to_num(np.asarray(strip.footprint_reach(mid[:, 0], mid[:, 1]), float)), 1e-9)
    middle = 0.5 * (s[:-1] + s[1:])

    def turned(x: FloatArray) -> FloatArray:
        return total[np.clip(np.searchsorted(s[1:-1], x, side="right"), 0, len(total) - 1)]

    kappa = (turned(middle + window) - turned(middle - window)) / (2.0 * window)  # > 0: bends left
    # Bent enough to cost BEND_MIN_MM even if the tool trailed its whole reach.
    bent = 0.5 * np.abs(kappa) * window**2 > BEND_MIN_MM
    reach = [half.copy(), half.copy()]
    for j, sense in enumerate((1.0, -1.0)):  # the inside of the bend on the left, then on the right
        k = np.flatnonzero(bent & (np.sign(kappa) == sense))
        if not len(k):
            continue
        # The curvature is an average over the footprint's reach, so the loss changes on that scale
        # along the chain: measured every BEND_STEP_MM (and at each bent stretch's ends), read
        # off in between.
        bins = np.floor(middle[k] / BEND_STEP_MM)
        first = np.r_[True, (bins[1:] != bins[:-1]) | (np.diff(k) > 1)]
        last = np.r_[(np.diff(k) > 1), True]
        m = k[first | last]
        rho = np.maximum(1.0 / np.abs(kappa[m]) - half[m], 1e-3)  # the loop inside the bend, 1/k - w/2 from its centre
        feed = _feed_3d(surface, mid[m], uv[1:][m] - uv[:-1][m])
        # The loss against a straight pass sampled the same way (the coarse sampling's own error,
        # up to about 0.08 mm either way, cancels).
        side = np.full(len(m), sense)
        bent_offset, _ = strip.edge_offset(mid[m, 0], mid[m, 1], feed, side, 1.0 / rho, 0.0, min_lead, coarse=True)
        straight, _ = strip.edge_offset(mid[m, 0], mid[m, 1], feed, side, np.zeros(len(m)), 0.0, min_lead, coarse=True)
        loss = np.clip(np.nan_to_num(np.asarray(straight, float) - np.asarray(bent_offset, float), nan=0.0), 0.0, half[m])
        reach[j][k] = np.clip(half[k] - np.interp(middle[k], middle[m], loss), 0.0, half[k])
    return reach[0], reach[1]


#: Arc length (mm) between the points of a bent chain where :func:`bent_reach` measures the loss.
BEND_STEP_MM = 2.0
#: A bend that cannot cost more than this (mm) is not measured: a tenth of the slivers the rest
#: passes drop between strips (:data:`~.rest_passes.SLIVER_SHARE` of a 3 mm half strip, twice).
BEND_MIN_MM = 0.02


def _feed_3d(surface, uv: FloatArray, d_uv: FloatArray) -> FloatArray:
    """The 3-D feed ``du Su + dv Sv`` of (u, v) steps ``d_uv`` at ``uv``."""
    d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
    return d_uv[:, :1] * d.Su + d_uv[:, 1:] * d.Sv


def strip_cover(request: PathRequest, uv: FloatArray, min_lead: float = 0.0, turns: SpotTurns | None = None) -> shapely.Geometry:
    """The (u, v) area a chain of CC points ``uv`` finishes at the least (module docstring), the
    tool leaning at least ``min_lead`` (rad); ``turns`` says where the tool turns on the spot
    (built from the request when not given)."""
    return cover(request, chain_strips(request, uv, min_lead), turns)


def cover(request: PathRequest, c: ChainStrips, turns: SpotTurns | None = None) -> shapely.Geometry:
    """:func:`strip_cover` of a chain's :class:`ChainStrips`."""
    if not len(c.P):
        return Polygon()
    surface = request.surface
    turns = turns if turns is not None else SpotTurns(surface, request.region, request.strip)
    across = _in_surface_normals(surface, 0.5 * (c.P + c.Q), c.d)  # (u, v) per mm to the left
    along = c.d / _metric_length(surface, c.P, c.d[:, None, :])[:, 0, None]  # (u, v) per mm ahead
    L, R = across * c.left[:, None], across * c.right[:, None]
    pieces = list(shapely.polygons(np.stack([c.P - R, c.Q - R, c.Q + L, c.P + L], axis=1)))
    jogs = np.flatnonzero(np.abs(c.turn) >= np.radians(JOG_DEG))
    last = len(c.P) - 1
    # The chain's end is swept on the spot, unless it is closed (its start finished it) or beside a
    # hole: only then is it tapered.
    closed = bool(np.allclose(c.Q[last], c.P[0]))
    taper_end = not closed and not bool(turns.allowed(c.Q[last:])[0])
    rows = np.r_[jogs, [last, last] if taper_end else []].astype(np.intp)
    sides = np.r_[np.sign(c.turn[jogs]), [1.0, -1.0] if taper_end else []]  # the inside of each jog; both sides of the end
    on_spot = np.zeros(len(rows), bool)
    on_spot[: len(jogs)] = (np.abs(c.turn[jogs]) > np.radians(PIVOT_TURN_DEG)) & turns.allowed(c.Q[jogs]) & turns.allowed(c.P[jogs])
    trail = _trails(request, c, rows, sides)
    other = _trails(request, c, jogs, -np.sign(c.turn[jogs]))  # each jog's outside, for the footprint's front
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(surface.point(*np.vstack([c.P[:1], c.Q]).T), axis=0), axis=1))])
    for i, (row, side, t) in enumerate(zip(rows, sides, trail)):
        if i >= len(jogs):
            cut, back = _end_taper(c, int(row), side, t, across, along)
        else:
            cut, back = _jog_gap(c, int(row), side, (t, float(other[i])), across, along, bool(on_spot[i]),
                                 _blend_start(request, c, int(row)))
        if cut is None:
            continue
        # The segments that end within `back` mm of the vertex count what they do not finish.
        first = int(np.searchsorted(s, s[row + 1] - back, side="left"))
        for k in range(max(first - 1, 0), row + 1):
            pieces[k] = _minus(pieces[k], cut)
    if len(c.P) > 1:
        pieces += _vertex_sectors(c, across, along)
    pieces += _end_caps(request, c, across, along)
    pieces = np.array(pieces, dtype=object)
    bad = ~shapely.is_valid(pieces)  # a strip of no width, a sector folded over a U-turn
    pieces[bad] = shapely.make_valid(pieces[bad])
    return robust_union(pieces)


def robust_union(pieces) -> shapely.Geometry:
    """The union of polygons, snapped to a grid of :data:`UNION_GRID` (u, v) units where GEOS's
    overlay fails on edges that nearly coincide (a turn's sector starts on its strip's corner)."""
    try:
        return shapely.union_all(pieces)
    except shapely.errors.GEOSException:
        return shapely.union_all(pieces, grid_size=UNION_GRID)


def _minus(a: shapely.Geometry, b: shapely.Geometry) -> shapely.Geometry:
    """``a`` less ``b``, snapped as :func:`robust_union` where the overlay fails."""
    try:
        return shapely.difference(a, b)
    except shapely.errors.GEOSException:
        return shapely.difference(a, b, grid_size=UNION_GRID)


#: Grid (in (u, v) units) of :func:`robust_union`'s snapped retry: far below any strip.
UNION_GRID = 1e-9


#: A turn of a chain's vertex (deg) from which its inside is cut (:func:`_jog_gap`); below it, a
#: chain's bends are counted by :func:`bent_reach` alone.
JOG_DEG = 5.0


def _trails(request: PathRequest, c: ChainStrips, rows: NDArray[np.intp], sides: FloatArray) -> FloatArray:
    """How far (mm) behind its contact point the footprint of segment ``rows[i]`` is widest on
    the side ``sides[i]`` (+1 left), on the surface's quadric there
    (:meth:`StripModel.edge_offset`)."""
    if not len(rows):
        return np.zeros(0)
    mid = 0.5 * (c.P[rows] + c.Q[rows])
    feed = _feed_3d(request.surface, mid, c.d[rows])
    _, trail = request.strip.edge_offset(mid[:, 0], mid[:, 1], feed, sides, np.zeros(len(rows)), 0.0, c.min_lead, coarse=True)
    return np.nan_to_num(np.asarray(trail, float))


def _turn_about(Q: FloatArray, e1: FloatArray, e2: FloatArray, phi: float) -> list[float]:
    """The affine map (shapely's ``[a, b, d, e, xoff, yoff]``) of a turn by ``phi`` about ``Q`` in
    the basis ``(e1, e2)`` of (u, v) steps (the tangent plane's frame mapped to (u, v))."""
    B = np.column_stack([e1, e2])
    R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
    M = B @ R @ np.linalg.inv(B)
    off = Q - M @ Q
    return [M[0, 0], M[0, 1], M[1, 0], M[1, 1], off[0], off[1]]


def _end_caps(request: PathRequest, c: ChainStrips, across: FloatArray, along: FloatArray) -> list[Polygon]:
    """Where the footprint is widest abreast of its contact point (a ball end: it is a disc about
    it), the half disc of the end segment's smaller reach beyond each end of the chain: behind
    its first point and ahead of its last. A trailing footprint gets none (ahead of its contact
    point it finishes nothing, and behind the first point its strip is not counted)."""
    last = len(c.P) - 1
    rows = np.array([0, 0, last, last], np.intp)
    trail = _trails(request, c, rows, np.array([1.0, -1.0, 1.0, -1.0]))
    out = []
    for row, ahead, t in ((0, -1.0, trail[:2]), (last, 1.0, trail[2:])):
        radius = float(min(c.left[row], c.right[row]))
        if radius <= 0.0 or float(np.max(t)) > CAP_TRAIL_SHARE * radius:
            continue
        point = c.P[0] if ahead < 0 else c.Q[last]
        phi = np.linspace(-0.5 * np.pi, 0.5 * np.pi, _DISC // 2 + 1)
        arc = point + radius * (ahead * np.cos(phi)[:, None] * along[row] + np.sin(phi)[:, None] * across[row])
        out.append(Polygon(arc))
    return out


#: A footprint whose widest points trail its contact point by at most this share of the reach
#: counts as a disc about it (:func:`_end_caps`).
CAP_TRAIL_SHARE = 0.05


def _blend_start(request: PathRequest, c: ChainStrips, row: int) -> FloatArray:
    """Where the tool starts to turn into the vertex ``Q[row]`` when it turns while feeding: the
    last point before it of segment ``row`` densified as the path will be (the orientation may
    insert more, which only shortens the turn)."""
    dense, _ = densify_uv(request.surface, np.vstack([c.P[row], c.Q[row]]), request.chord_tolerance)
    return dense[-2]


def _end_taper(c: ChainStrips, row: int, side: float, t: float, across: FloatArray,
               along: FloatArray) -> tuple[Polygon | None, float]:
    """At the chain's end ``Q[row]``, on the ``side``: what its strip counts and does not finish,
    the triangle between the strip's edge a trail ``t`` back, its edge at the end point and the
    end point; and how far back (mm) it reaches."""
    y = c.left[row] if side > 0 else c.right[row]
    if t <= 0.0 or y <= 0.0:
        return None, 0.0
    Q, n, a = c.Q[row], side * across[row], along[row]
    wide = 1.02 * y  # past the strip's edge, so no sliver of it is left
    return Polygon([Q, Q + wide * n, Q - t * a + wide * n, Q - t * a + y * n]), t


def _jog_gap(c: ChainStrips, row: int, side: float, trails: tuple[float, float], across: FloatArray,
             along: FloatArray, on_spot: bool, blend_start: FloatArray) -> tuple[shapely.Geometry | None, float]:
    """On the inside (``side``) of the vertex ``Q[row]`` where segment ``row`` turns into
    ``row + 1``: what the two strips count and the tool does not finish; and how far back (mm)
    it reaches.

    The strips' inner edges meet at the mitre point ``X``. The footprint's widest point, a trail
    ``t`` behind the contact point, runs along the incoming edge until the tool starts to turn,
    ``W0``, and ends the turn on the outgoing edge a trail behind the vertex, ``W1``
    (:mod:`csfc_core.stages.spot_turns`: ``on_spot``, the tool turns about the vertex once it has
    arrived; else while feeding from ``blend_start``, the last point before the vertex once the
    chain is densified to the chord tolerance, since each CC point carries the feed to the next
    one). In between the
    widest point swings away from the inside, and the triangle ``W0 X W1`` is not finished,
    except what the footprint holds where the turn starts (it is convex: the triangle between the
    contact point and its widest points either side, ``trails`` behind it on the inside and the
    outside) and, for a turn on the spot, what that triangle sweeps as it turns about the vertex.
    What the rest of the footprint sweeps is not counted (the safe side).
    """
    t, t_out = trails  # the footprint's trail on the inside of the turn and on its outside
    y1 = c.left[row] if side > 0 else c.right[row]
    y2 = c.left[row + 1] if side > 0 else c.right[row + 1]
    y_out = c.right[row] if side > 0 else c.left[row]
    if t <= 0.0 or y1 <= 0.0 or y2 <= 0.0:
        return None, 0.0
    Q = c.Q[row]
    d1, n1 = along[row], side * across[row]
    d2, n2 = along[row + 1], side * across[row + 1]
    start = Q if on_spot else blend_start
    back = t + float(np.linalg.norm(Q - start) / max(np.linalg.norm(d1), 1e-300))
    W0 = start - t * d1 + y1 * n1
    W1 = Q - t * d2 + y2 * n2
    # X: the incoming edge Q + y1 n1 + a d1 meets the outgoing edge Q + y2 n2 + b d2.
    A = np.column_stack([d1, -d2])
    if abs(np.linalg.det(A)) < 1e-15:
        return None, 0.0
    a, _ = np.linalg.solve(A, (y2 * n2 - y1 * n1))
    X = Q + y1 * n1 + a * d1
    if np.dot(X - W0, d1) <= 0.0:  # the turn starts past the mitre: nothing is left
        return None, 0.0
    gap = Polygon([W0, X, W1])
    if not gap.is_valid or gap.area <= 0:
        return None, back
    # The footprint where the turn starts holds the triangle between the contact point and its
    # widest points either side (it is convex).
    front = Polygon([start, W0, start - t_out * d1 - y_out * n1])
    gap = _minus(gap, front)
    if on_spot:
        # The fan of W0 turned about Q into W1, by the vertex's turn.
        phi = np.linspace(0.0, c.turn[row], max(2, int(np.ceil(abs(c.turn[row]) / (2.0 * np.pi / _DISC)))) + 1)
        e1, e2 = along[row], across[row]  # W0 - Q in the (along, across) basis of the incoming segment
        a0, b0 = np.linalg.solve(np.column_stack([e1, e2]), W0 - Q)
        arc = Q + (a0 * np.cos(phi) - b0 * np.sin(phi))[:, None] * e1 + (a0 * np.sin(phi) + b0 * np.cos(phi))[:, None] * e2
        fan = shapely.make_valid(Polygon(np.vstack([Q, arc])))
        # and the footprint's front turned with it, at the fan's steps
        turned = [shapely.affinity.affine_transform(front, _turn_about(Q, e1, e2, f)) for f in phi[1:]]
        gap = _minus(gap, robust_union([fan, *turned]))
    return (gap if not gap.is_empty else None), back


def _vertex_sectors(c: ChainStrips, across: FloatArray, along: FloatArray) -> list[shapely.Geometry]:
    """At each interior vertex ``Q[k]`` that turns: the sector between the two segments' strips on
    the outside of the turn (where their quads leave a wedge open), of the smallest reach of the
    two segments. The tool pivots there and swings its footprint round the outside; on the
    inside the two strips overlap. ``across`` and ``along`` are the segments' (u, v) steps per
    mm to the left and ahead."""
    radius = np.minimum(np.minimum(c.left[:-1], c.left[1:]), np.minimum(c.right[:-1], c.right[1:]))
    out = []
    for k in np.flatnonzero((np.abs(c.turn) > 1e-9) & (radius > 0)):
        start = -np.sign(c.turn[k]) * 0.5 * np.pi  # the outer normal of the incoming segment
        phi = start + np.linspace(0.0, c.turn[k], max(2, int(np.ceil(abs(c.turn[k]) / (2.0 * np.pi / _DISC)))) + 1)
        arc = c.Q[k] + radius[k] * (np.cos(phi)[:, None] * along[k] + np.sin(phi)[:, None] * across[k])
        out.append(Polygon(np.vstack([c.Q[k], arc])))
    return out
