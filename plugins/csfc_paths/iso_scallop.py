"""The ``iso-scallop`` strategy: each track the previous one offset by the local strip width.

After Lee (1998) and Feng & Li (2002). The first track follows the grid line of
one family on the region's boundary side (``direction = "v"``: the line
``i = 0``, which runs along v; ``"u"``: the line ``j = 0``). Every next track
is the previous one offset across its feed, on the surface, by exactly the
distance at which the two machining strips meet: at each point ``p`` of the
current track the strip model gives the width on the side facing the step,
``w_face(p)``, and the new track's point ``q`` lies ``w_face(p) + w_back(q)``
away (``w_back`` is the new track's width on the side facing back; it is
evaluated at a predicted ``q`` and the step taken again, twice). That distance
is held to the strip model's spacing limit ``T(p, q)`` (which the swept model
narrows where the swept tool cuts less than the local model says) and
shortened by ``[path] overlap``. The first track is the boundary line offset
by ``w_back`` alone (and at most ``T / 2``), so its strip edge runs on the
boundary.

The offset is measured on the surface, not in (u, v): each point walks in
sub-steps of at most :data:`SUB_STEP_MM` along the in-surface normal of the
track, ``n x t``, re-projected onto the tangent plane after every sub-step (a
first-order geodesic), and each 3-D step is turned into a (u, v) step with
the first fundamental form (:func:`~csfc_core.contracts.geometry.uv_step`).

Before the walk the distances along the track are smoothed by the moving average of their
moving minimum (:func:`safe_smooth`: nowhere larger than the distance it replaces), over a
window of :data:`SMOOTHING_WIDTHS` strip widths either side, and the tangent is taken over the
same window: a wavy track gives wavier widths and so a wavier next track, and a flat end's tip,
which trails its contact point by up to its radius, swings wide round every kink. A new track
is then regularised:

* **smoothed** by a moving average over the same window, and pulled back, smoothly, wherever
  that took it farther from the previous track than the allowed distance (:func:`_held_to`).
* **folds dropped.** Where the track is concave towards the step and the
  offset exceeds its radius of curvature, the offset points overtake one
  another (a swallowtail). Points whose step reverses the direction of the
  track are dropped, and any remaining loop of the polyline is cut out at
  its self-intersection.
* **ends carried to the region's bounds.** The new ends are prolonged along
  their last segment to the edges of the region's bounding box across the
  tracks (a track that stopped short would leave a corner uncut), and tails
  beyond them are cut.
* **resampled** every :data:`SPACING_FRACTION` of its narrowest strip on the surface.

Tracks stop where the previous track's strip already reaches past the far
edge of the region's bounding box, or where the offsets go round in a cycle
(a front or a track met before: a first track along a curved trimmed loop
folds, and its ends carried to the box step back; the rest passes and the
verdict see to what the tracks left); where the new track would lie beyond that
edge but the previous strip does not reach it, the new track's points are
clamped onto the edge; a piece is carried on past its last needed point by
the smoothing window. Each track is clipped to the region: to the zone of
the pattern of :mod:`.boundary_passes` (off the holes' keep-out, half a strip
inside a trimmed outer loop) less a tenth of a half strip, so that a piece
that would run along the contour pass on the zone's edge is not cut twice
(the edges of an untrimmed outer loop, which have no contour pass, are not
moved in).

The pieces are linked (:mod:`.iso_scallop_links`) boustrophedon fashion, greedily: from the end of the
current piece the nearest free end of a piece on a neighbouring track is
taken, joined by a feed move along the region's boundary (or straight) when
that move stays in the region and is no longer than :data:`LINK_WIDTHS`
strip widths; otherwise the tool retracts and goes to the nearest free end.
:func:`~._common.assemble` then adds the contour passes round the holes and
along a trimmed outer loop, the spurs and the air moves, as for every other
strategy.

The grid is used only for its first line, so the strategy asks for the grid
of a zigzag along the same family (:meth:`IsoScallopStrategy.grid_direction`).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import maximum_filter1d, minimum_filter1d, uniform_filter1d
from scipy.spatial import cKDTree
from shapely.geometry import LineString

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.geometry import uv_step
from csfc_core.contracts.interfaces import PathRequest, PathStrategy
from csfc_core.contracts.model import Toolpath
from csfc_core.contracts.schema import NUMBER, STRING, Option, Schema

from ._common import Chain, assemble, read_options, require_active
from .boundary_passes import boundary_plan, uv_per_mm
from .iso_scallop_links import Linker, clip_piece, clip_zone, link_tracks
from .linking import SAFE_HEIGHT

FloatArray = NDArray[np.float64]

#: Length either side of a point over which a track's tangent is taken and its offset distance
#: and shape smoothed (a noisy feed direction would make the widths, and so the next track,
#: noisier; a kink would turn the tool): this share of the track's median strip width, and at
#: least :data:`SMOOTHING_MM`.
SMOOTHING_WIDTHS = 1.0
SMOOTHING_MM = 1.5
#: Predictor-corrector rounds of the offset distance (the far side's width is the new point's).
CORRECTIONS = 2
#: Longest sub-step (mm) of the walk across the feed.
SUB_STEP_MM = 0.5
#: Spacing of a track's CC points as a fraction of the narrowest strip along the track before it.
SPACING_FRACTION = 0.125
#: Bounds (mm) of that spacing.
SPACING_MM = (0.05, 2.0)
#: Most points on one track (the spacing grows beyond).
MAX_TRACK_POINTS = 4000
#: Longest feed move linking two tracks, in strip widths at its ends.
LINK_WIDTHS = 3.0


# ------------------------------------------------------------ surface walk
def _unit(x: FloatArray) -> FloatArray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 1e-300, n, 1.0)


def _clip_domain(surface, uv: FloatArray) -> FloatArray:
    (u0, u1), (v0, v1) = surface.domain
    return np.column_stack([np.clip(uv[:, 0], u0, u1), np.clip(uv[:, 1], v0, v1)])


def _tangents(surface, uv: FloatArray, reach: int = 1) -> tuple[FloatArray, FloatArray]:
    """Unit 3-D tangents of the polyline ``uv`` (differences over ``reach`` points either side,
    fewer at the ends) and the unit normals."""
    d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
    k = np.arange(len(uv))
    g = uv[np.minimum(k + reach, len(uv) - 1)] - uv[np.maximum(k - reach, 0)]
    n = surface.normal(uv[:, 0], uv[:, 1])
    t = g[:, :1] * d.Su + g[:, 1:] * d.Sv
    t -= np.einsum("ij,ij->i", t, n)[:, None] * n
    return _unit(t), n


def walk(surface, uv: FloatArray, direction: FloatArray, distance: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Move each point ``distance`` mm over the surface, starting along the tangent 3-D ``direction``.

    Sub-steps of at most :data:`SUB_STEP_MM`; after each one the direction is
    projected onto the new tangent plane (transport to first order, so the
    walk follows a geodesic). Points are kept in the surface's domain.
    Returns the end points and the direction there.
    """
    uv = np.asarray(uv, float).copy()
    e = np.asarray(direction, float).copy()
    dist = np.nan_to_num(np.asarray(distance, float))
    steps = max(1, int(np.ceil(float(dist.max(initial=0.0)) / SUB_STEP_MM)))
    h = dist / steps
    for _ in range(steps):
        d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
        n = surface.normal(uv[:, 0], uv[:, 1])
        e = _unit(e - np.einsum("ij,ij->i", e, n)[:, None] * n)
        uv = _clip_domain(surface, uv + uv_step(d.Su, d.Sv, e * h[:, None]))
    return uv, e


# ------------------------------------------------------- regularising a track
def _drop_reversals(S_old: FloatArray, S_new: FloatArray) -> np.ndarray:
    """Indices to keep: points whose step from the last kept point goes the way the old track does."""
    keep = [0]
    for k in range(1, len(S_new)):
        a = keep[-1]
        if np.dot(S_new[k] - S_new[a], S_old[k] - S_old[a]) > 0.0:
            keep.append(k)
    return np.asarray(keep)


def _cut_loops(uv: FloatArray) -> FloatArray:
    """The polyline with every loop removed at its self-intersection (earliest first)."""
    for _ in range(len(uv)):
        if len(uv) < 4 or LineString(uv).is_simple:
            return uv
        a, b = uv[:-1], uv[1:]
        d = b - a
        # Segment k against segment m > k + 1: solve a_k + s d_k = a_m + t d_m.
        den = d[:, None, 0] * d[None, :, 1] - d[:, None, 1] * d[None, :, 0]
        r = a[None, :, :] - a[:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (r[..., 0] * d[None, :, 1] - r[..., 1] * d[None, :, 0]) / den
            t = (r[..., 0] * d[:, None, 1] - r[..., 1] * d[:, None, 0]) / den
        k_idx, m_idx = np.indices(den.shape)
        hit = (m_idx > k_idx + 1) & (np.abs(den) > 1e-300) & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
        if not hit.any():
            return uv
        k, m = (int(x) for x in np.argwhere(hit)[0])
        x = a[k] + s[k, m] * d[k]
        uv = np.vstack([uv[: k + 1], x[None], uv[m + 1 :]])
    return uv


def _resample(surface, uv: FloatArray, step: float) -> FloatArray:
    """Even spacing of ``step`` mm on the surface (linear in (u, v) between the old points)."""
    S = surface.point(uv[:, 0], uv[:, 1])
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(S, axis=0), axis=1))]
    if s[-1] <= 0.0:
        return uv[:1]
    n = min(max(int(np.ceil(s[-1] / step)), 1), MAX_TRACK_POINTS - 1)
    t = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(t, s, uv[:, 0]), np.interp(t, s, uv[:, 1])])


def safe_smooth(d: FloatArray, k: int) -> FloatArray:
    """``d`` smoothed over ``2k + 1`` points and nowhere larger than it: the moving average of the
    moving minimum (each averaged minimum spans the point itself, so none exceeds ``d`` there)."""
    if k < 1 or len(d) < 2:
        return d
    low = minimum_filter1d(d, 2 * k + 1, mode="nearest")
    return uniform_filter1d(low, 2 * k + 1, mode="nearest")


def _smooth(uv: FloatArray, k: int = 1) -> FloatArray:
    """Moving average over ``2k + 1`` points (fewer near the ends); the ends stay."""
    if len(uv) < 3 or k < 1:
        return uv
    k = min(k, (len(uv) - 1) // 2)
    c = np.vstack([np.zeros((1, 2)), np.cumsum(uv, axis=0)])
    i = np.arange(len(uv))
    r = np.minimum(np.minimum(i, len(uv) - 1 - i), k)  # symmetric window, narrower at the ends
    out = (c[i + r + 1] - c[i - r]) / (2 * r + 1)[:, None]
    return out


def _held_to(surface, uv: FloatArray, prev_S: FloatArray, allowed: FloatArray, k: int) -> FloatArray:
    """Points of a smoothed track pulled back towards the previous track (points ``prev_S``, 3-D)
    wherever they went farther from it than ``allowed`` there (chord distances).

    The pull is the moving average over ``2k + 1`` points of the moving maximum of the excess
    (so at least the excess everywhere, and smooth: pulling single points back would put a kink
    at each, and a flat end's tip swings by its radius times the angle of every kink).
    """
    S = surface.point(uv[:, 0], uv[:, 1])
    dist, idx = cKDTree(prev_S).query(S)
    excess = np.maximum(dist - allowed[idx], 0.0)
    if not np.any(excess > 0):
        return uv
    pull = uniform_filter1d(maximum_filter1d(excess, 2 * k + 1, mode="nearest"), 2 * k + 1, mode="nearest")
    pull = np.maximum(pull, excess)  # the average is at least the excess; rounding aside
    d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
    n = surface.normal(uv[:, 0], uv[:, 1])
    towards = prev_S[idx] - S
    towards -= np.einsum("ij,ij->i", towards, n)[:, None] * n
    return uv + uv_step(d.Su, d.Sv, _unit(towards) * pull[:, None])


def _to_box_ends(
    surface, uv: FloatArray, along: int, lo: FloatArray, hi: FloatArray, reach_mm: float
) -> tuple[FloatArray, np.ndarray]:
    """The track's ends on the box's two edges across the along-track parameter (index ``along``).

    Tails beyond (or on) those edges are cut where they cross them; an end short of its edge is
    prolonged along its last segment to the edge, by at most ``reach_mm`` (an end segment
    nearly parallel to the edge is left as it is). Returns the points and, for each, the index
    of the input point it comes from (an added end: the end it prolongs).
    """
    span = hi[along] - lo[along]
    eps = 1e-9 * span
    inside = (uv[:, along] > lo[along] + eps) & (uv[:, along] < hi[along] - eps)
    if not inside.any():
        return uv[:0], np.zeros(0, np.int64)
    first, last = int(np.argmax(inside)), len(uv) - 1 - int(np.argmax(inside[::-1]))
    body = uv[first : last + 1]
    parts = [body]
    source = [np.arange(first, last + 1)]
    for at_start in (True, False):
        k, j = (first, first - 1) if at_start else (last, last + 1)
        if 0 <= j < len(uv):  # a tail outside: cut where it crosses the edge
            a, b = uv[k], uv[j]
            edge = lo[along] if b[along] <= lo[along] + eps else hi[along]
            end = a + (edge - a[along]) / (b[along] - a[along]) * (b - a)
        else:  # an end inside: prolong it to its edge
            if len(body) < 2:
                continue
            a, b = (body[1], body[0]) if at_start else (body[-2], body[-1])
            d = b - a
            edge = lo[along] if d[along] < 0 else hi[along]
            if abs(d[along]) <= 1e-12 * span:
                continue
            t = (edge - b[along]) / d[along]
            end = b + t * d
            S = surface.point(np.array([b[0], end[0]]), np.array([b[1], end[1]]))
            length = float(np.linalg.norm(S[1] - S[0]))
            if length > reach_mm:
                continue
        if at_start:
            parts.insert(0, end[None])
            source.insert(0, np.array([first]))
        else:
            parts.append(end[None])
            source.append(np.array([last]))
    return _clip_domain(surface, np.vstack(parts)), np.concatenate(source)


# ---------------------------------------------------------------- the tracks
class _Strip:
    """Widths either side of a track, with a fallback where the strip model has none."""

    def __init__(self, request: PathRequest):
        self.strip = request.strip
        self.surface = request.surface

    def sides(self, uv: FloatArray, feed: FloatArray) -> tuple[FloatArray, FloatArray]:
        left, right = (np.asarray(x, float) for x in self.strip.halfwidths(uv[:, 0], uv[:, 1], feed))
        both = np.r_[left, right]
        good = both[np.isfinite(both) & (both > 0)]
        if not good.size:
            raise InputError("the strip model gives no machining-strip width along the first track", field="path")
        # No gouge-free pose there: the strip stage reports that; here the narrowest known width is the safe guess.
        fill = float(good.min())
        return (np.where(np.isfinite(left) & (left > 0), left, fill), np.where(np.isfinite(right) & (right > 0), right, fill))


def _first_line(grid, along_v: bool) -> tuple[FloatArray, FloatArray]:
    """The grid line the first track follows and the next one of its family (their (u, v))."""
    nodes = grid.nodes()
    if along_v:
        return nodes[0, :, :], nodes[1, :, :]
    return nodes[:, 0, :], nodes[:, 1, :]


def tracks(request: PathRequest, along_v: bool, overlap: float = 0.0) -> tuple[list[list[FloatArray]], dict]:
    """The iso-scallop tracks over the region's bounding box, in order: per track its pieces,
    (k, 2) polylines in (u, v) (a track is split where the previous strip already reaches past
    the far edge), all running the way the first track does."""
    surface = request.surface
    strip = _Strip(request)
    u0, v0, u1, v1 = request.region.bounds
    lo, hi = np.array([u0, v0]), np.array([u1, v1])
    along, across = (1, 0) if along_v else (0, 1)
    line, second = _first_line(request.grid, along_v)
    sign, t = _step_side(surface, line, second)
    left, right = strip.sides(line, t)
    narrowest = float(min(left.min(), right.min()))
    median_width = float(np.median(left + right))
    spacing = float(np.clip(SPACING_FRACTION * 2.0 * narrowest, *SPACING_MM))
    front = _resample(surface, line, spacing)

    def facing(uv, feed):  # widths on the step side and on the side facing back
        wl, wr = strip.sides(uv, feed)
        return (wl, wr) if sign > 0 else (wr, wl)

    # Tracks stop once the previous strip reaches past the far edge across the tracks; the
    # along-track edges are widened so that a strip reaching past them does not end a track early.
    margin = np.zeros(2)
    margin[along] = np.inf
    done_lo, done_hi = lo - margin, hi + margin
    out: list[list[FloatArray]] = []
    info = {"tracks": 0, "fold_points_dropped": 0, "loops_cut": 0, "spacing_mm": spacing}
    widest = 0.0
    first = True
    guard = int(4 * np.ceil(_box_size_mm(surface, lo, hi) / max(narrowest, 1e-6))) + 8
    seen_fronts, seen_tracks = set(), set()
    for _ in range(guard):
        if _repeats(seen_fronts, front):
            info["cycle_stopped"] = True
            break
        reach_pts = max(1, int(round(max(SMOOTHING_MM, SMOOTHING_WIDTHS * median_width) / spacing)))
        t, n = _tangents(surface, front, reach_pts)
        step_dir = sign * _unit(np.cross(n, t))
        face, back = facing(front, t)
        narrowest = min(narrowest, float(face.min()), float(back.min()))
        distance, back_new = _step_distance(request, facing, front, step_dir, t, face, back, first)
        distance = safe_smooth((1.0 - overlap) * distance, reach_pts)
        widest = max(widest, float(np.max(face + back_new)))
        new, _ = walk(surface, front, step_dir, distance)
        # Smoothed (a wavy track makes the next one wavier), then held within reach of this one.
        new = _held_to(surface, _smooth(new, reach_pts), surface.point(front[:, 0], front[:, 1]), distance, reach_pts)
        # Needed where the previous strip's edge has not yet passed the far edge.
        needed_old = np.ones(len(front), bool) if first else _inside(
            walk(surface, front, step_dir, distance * face / np.maximum(face + back_new, 1e-12))[0], done_lo, done_hi, hi - lo)
        if not needed_old.any():
            break
        new, needed_old = _unfolded(surface, front, new, needed_old, info)
        # Ends carried to the box's edges along the tracks (the track and the next front).
        new, source = _to_box_ends(surface, new, along, lo, hi, LINK_WIDTHS * max(widest, narrowest))
        if len(new) < 2:
            break
        needed_old = needed_old[source]
        pieces = _needed_pieces(new, needed_old, across, lo, hi, reach_pts)
        if pieces:
            if _repeats(seen_tracks, np.vstack(pieces)):  # the same track again (clamped onto the box's edge)
                info["cycle_stopped"] = True
                break
            out.append(pieces)
            info["tracks"] += 1
        # The next front: the new track (unclamped), evenly resampled.
        spacing = float(np.clip(SPACING_FRACTION * 2.0 * min(float(face.min()), float(back_new.min())), *SPACING_MM))
        info["spacing_mm"] = min(info["spacing_mm"], spacing)
        median_width = float(np.median(face + back_new))
        front = _resample(surface, new, spacing)
        first = False
    else:
        raise InputError(f"iso-scallop: no end of the tracks after {guard} offsets (check the strip widths)", field="path")
    info["widest_step_mm"] = widest
    info["narrowest_half_width_mm"] = narrowest
    return out, info


def _repeats(seen: set, uv: FloatArray) -> bool:
    """Has ``uv`` (to 1e-9) been seen before? It is remembered either way. A front or a track
    met before means the offsets go round in a cycle (a track folded back onto its
    predecessors, its ends carried to the box and stepped back): no later track is new."""
    key = np.round(uv, 9).tobytes()
    found = key in seen
    seen.add(key)
    return found


def _inside(edge: FloatArray, done_lo: FloatArray, done_hi: FloatArray, size: FloatArray) -> np.ndarray:
    """Per point of a strip's edge: still short of the far edge of the box (within rounding)?"""
    return np.all((edge > done_lo + 1e-12 * size) & (edge < done_hi - 1e-12 * size), axis=1)


def _needed_pieces(new: FloatArray, needed: np.ndarray, across: int, lo: FloatArray, hi: FloatArray, reach_pts: int) -> list[FloatArray]:
    """The pieces of a new track that are needed. Beyond the far edge but still needed: clamped
    onto it. A piece that stops where the previous strip just reaches the far edge carries on a
    little: its CC point ends there, and so does its strip."""
    clamped = new.copy()
    clamped[:, across] = np.clip(new[:, across], lo[across], hi[across])
    needed_run = maximum_filter1d(needed.astype(np.uint8), 2 * reach_pts + 1, mode="constant") > 0
    return [clamped[a:b] for a, b in _true_runs(needed_run) if b - a >= 2]


def _step_distance(request: PathRequest, facing, front, step_dir, t, face, back, first: bool):
    """The distance from each point of ``front`` to the next track, and the next track's width
    facing back: ``w_face(p) + w_back(q)`` (``w_back`` alone from the boundary) with ``w_back``
    read at the predicted ``q``, :data:`CORRECTIONS` times, and held to the strip model's own
    limit on the distance between the tracks through p and q (the swept model narrows it; from
    the boundary, half of it)."""
    surface = request.surface
    face_now = np.zeros_like(face) if first else face
    distance, back_new = face_now + back, back
    for _ in range(CORRECTIONS):
        guess, _ = walk(surface, front, step_dir, distance)
        n_new = surface.normal(guess[:, 0], guess[:, 1])
        _, back_new = facing(guess, _unit(t - np.einsum("ij,ij->i", t, n_new)[:, None] * n_new))
        distance = face_now + back_new
        limit = np.asarray(request.strip.spacing_limit(front, guess), float) * (0.5 if first else 1.0)
        distance = np.where(np.isfinite(limit) & (limit > 0), np.minimum(distance, limit), distance)
    return distance, back_new


def _unfolded(surface, front, new, needed, info):
    """The new track without the points whose offset folded and without loops; ``needed`` (per
    point) follows the points kept (after a loop cut, the nearest old point's)."""
    S_old, S_new = surface.point(front[:, 0], front[:, 1]), surface.point(new[:, 0], new[:, 1])
    keep = _drop_reversals(S_old, S_new)
    info["fold_points_dropped"] += len(new) - len(keep)
    new, needed = new[keep], needed[keep]
    simple = _cut_loops(new)
    if len(simple) != len(new):
        info["loops_cut"] += 1
        needed = needed[cKDTree(new).query(simple)[1]]
        new = simple
    return new, needed


def _step_side(surface, line: FloatArray, second: FloatArray) -> tuple[float, FloatArray]:
    """+1 when the side of the grid's second line is the left of the first line's feed (the
    in-surface normal ``n x t``, the strip model's ``+y_l``), else -1; and the feed ``t``."""
    t, n = _tangents(surface, line)
    d = surface.derivatives(line[:, 0], line[:, 1], order=1)
    inward = uv_step(d.Su, d.Sv, _unit(np.cross(n, t)))
    return (1.0 if float(np.sum(np.einsum("ij,ij->i", inward, second - line))) >= 0.0 else -1.0), t


def _box_size_mm(surface, lo, hi) -> float:
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    S = surface.point(corners[:, 0], corners[:, 1])
    return float(max(np.linalg.norm(S[2] - S[0]), np.linalg.norm(S[3] - S[1]), 1e-9))


def _true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    padded = np.r_[False, mask, False].astype(np.int8)
    d = np.diff(padded)
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


class IsoScallopStrategy(PathStrategy):
    """Tracks offset from one another across the feed by the local strip width (iso-scallop)."""

    name: ClassVar[str] = "iso-scallop"
    description: ClassVar[str] = "Iso-scallop tracks: each the previous one offset on the surface by the local strip width."
    options: ClassVar[Schema] = Schema(
        [
            Option(
                "direction",
                STRING,
                'Grid family the first track follows, and with it the feed: "v" the grid line i = 0 '
                '(running along the second grid index, like zigzag\'s "v"), "u" the line j = 0. '
                "Every next track is the previous one offset across the feed.",
                default="v",
                choices=("u", "v"),
            ),
            Option(
                "overlap",
                NUMBER,
                "Share of the strip width by which neighbouring strips overlap: each track is offset "
                "by (1 - overlap) times the distance at which the strips would just meet. A small "
                "overlap keeps a flat end whose strip is its whole diameter (the scallop jumps from "
                "nothing to uncut at the strip's edge) from leaving slivers between exactly meeting strips.",
                default=0.02,
                ge=0,
                lt=0.5,
            ),
            SAFE_HEIGHT,
        ]
    )

    def grid_direction(self, options) -> str:
        """Only the grid's first line of the family is used: the grid of a zigzag along it."""
        return str(options.get("direction") or self.options.defaults()["direction"])

    def plan(self, request: PathRequest) -> Toolpath:
        opts = read_options(self.options, request)
        require_active(request.grid, request.source)
        along_v = opts["direction"] == "v"
        try:
            found, info = tracks(request, along_v, opts["overlap"])
        except InputError as err:
            raise err.located(source=request.source) from None
        half = info["narrowest_half_width_mm"]
        boundary = boundary_plan(request)
        zone, keep_out = clip_zone(request, boundary, half)
        pieces = [(k, part) for k, parts in enumerate(found) for p in parts for part in clip_piece(p, zone)]
        mm = uv_per_mm(request)
        linker = Linker(request.surface, zone, keep_out, 1e-3 * half * mm)
        limit = np.full(len(found) + 1, LINK_WIDTHS * info["widest_step_mm"])
        chains = link_tracks(request.surface, pieces, linker, limit)
        info.update({"direction": opts["direction"], "track_pieces": len(pieces)})
        return assemble(request, [Chain(uv=c) for c in chains], strategy=self.name, safe_height=opts["safe_height"], info=info,
                        plan=boundary)
