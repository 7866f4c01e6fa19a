"""The first pass round a hole: how far off the hole it runs, in which sense, and how far the tool leans.

The passes round a keep-out hole feed along its loop. The first one is placed by its footprint
(every tool point within the scallop tolerance of the surface) swept along the loop, so that
what it finishes stops :data:`HOLE_CLEARANCE_MM` short of the hole
(:meth:`~csfc_core.contracts.interfaces.StripModel.edge_offset`).

That offset changes along the loop wherever the surface bends differently along and across the
feed: a flat end at a small lead lays its disc over the surface's bend along the feed, and its
footprint trails the contact point by up to the tool's diameter where the loop runs along the
concave direction, and hardly at all along the convex one (on the saddle of the tests at
h = 0.05 mm: from 1.3 to 2.4 mm off a round island, trailing up to 5.5 mm with r = 3 mm).
A pass that follows such an offset does not
feed along the loop: it crosses it at the slope ``d offset / ds`` of its offset, and its
footprint, posed for a feed along the loop, swings sideways by about its trail times that
slope. The passes round a hole therefore lean the tool further where that swing would eat more
than :data:`HOLE_CLEARANCE_MM` of the band the verifier judges: a larger lead lifts the heel,
and the footprint becomes short and nearly the same whichever way the loop runs.
:func:`ring_lead` takes the smallest such lead, in steps of :data:`LEAD_STEP_DEG` above the
strip's own, the same for every pass round that hole (orientation leans the tool at least that
far there: :attr:`~csfc_core.contracts.model.Toolpath.min_lead_rad`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.interfaces import PathRequest

from .pass_points import CORNER_DEG, PASS_SMOOTHING_WINDOW_MM

FloatArray = NDArray[np.float64]

#: The first pass round a hole leaves it this much (mm) more than half a strip: the strip is
#: modelled for a straight pass, and round a tightly curved loop (the ends of the ``pocket``
#: example's islands) the footprint reaches up to 0.2 mm further in. A clearance below the
#: verifier's edge margin (0.5 mm) costs no judged coverage; the rest of that margin is the
#: budget of :func:`ring_lead`.
HOLE_CLEARANCE_MM = 0.25
#: Steps (deg) of the lead :func:`ring_lead` tries above the strip's own.
LEAD_STEP_DEG = 2.0
#: The largest lead (deg) :func:`ring_lead` tries; past it the passes keep the lead that swings least.
RING_LEAD_MAX_DEG = 30.0


def ring_lead(request: PathRequest, P: FloatArray, mid: FloatArray, tang: FloatArray,
              normal: FloatArray) -> tuple[float, FloatArray, FloatArray, int]:
    """The least lead (rad; 0: the strip's own) of the passes round a hole's loop, with the first
    pass's offset, trail and sense at that lead (:func:`hole_side`).

    ``P`` are the loop's edge starts in (u, v), ``mid`` and ``tang`` the edges' midpoints and
    steps, ``normal`` their (u, v) normals into the region. The lead is the smallest for which
    the first pass's sideways swing (:func:`sideways_swing`) stays within
    :data:`HOLE_CLEARANCE_MM` on every edge; if none up to :data:`RING_LEAD_MAX_DEG` does, the one
    that swings least. A job whose lead is fixed (``[orientation] fixed_lead``) keeps it.
    """
    side, trail, sense = hole_side(request, P, mid, tang, normal)
    swing = sideways_swing(request.surface, P, side, trail)
    if swing <= HOLE_CLEARANCE_MM or getattr(request.strip, "fixed_lead", False):  # a fixed lead is the job's to keep
        return 0.0, side, trail, sense
    best = (swing, 0.0, side, trail, sense)
    d = request.surface.derivatives(mid[:, 0], mid[:, 1], order=1)
    own = np.asarray(request.strip.orientation(mid[:, 0], mid[:, 1], tang[:, :1] * d.Su + tang[:, 1:] * d.Sv)[0], float)
    base = np.degrees(float(np.nanmax(own))) if np.isfinite(own).any() else 0.0
    for floor in np.radians(np.arange(base + LEAD_STEP_DEG, RING_LEAD_MAX_DEG + 1e-9, LEAD_STEP_DEG)):
        side, trail, sense = hole_side(request, P, mid, tang, normal, float(floor))
        swing = sideways_swing(request.surface, P, side, trail)
        if swing <= HOLE_CLEARANCE_MM:
            return float(floor), side, trail, sense
        if swing < best[0]:
            best = (swing, float(floor), side, trail, sense)
    return best[1:]


def sideways_swing(surface, P: FloatArray, side: FloatArray, trail: FloatArray) -> float:
    """The largest sideways swing (mm) of a first pass at the per-edge offsets ``side`` with the
    trails ``trail`` round a closed loop (edges ``P[k] -> P[k + 1]``): trail times the slope of
    the offset along the loop. The slope is the larger of the one from edge to edge (away from
    the loop's corners, where the passes are mitred and run on past the corner instead) and the
    offset's range over the length a pass is smoothed over
    (:data:`~.pass_points.PASS_SMOOTHING_WINDOW_MM` either side) divided by that length: the pass
    cannot follow a step faster than that, at a corner or not."""
    S = surface.point(P[:, 0], P[:, 1])
    ds = np.linalg.norm(np.roll(S, -1, axis=0) - S, axis=1)
    side = np.where(np.isfinite(side), side, np.nanmedian(side) if np.isfinite(side).any() else 0.0)
    slope = np.abs(np.roll(side, -1) - np.roll(side, 1)) / np.maximum(ds + np.roll(ds, 1), 1e-300)
    corner = _vertex_turns(surface, P)[0] >= np.radians(CORNER_DEG)  # at the edge's start
    near_corner = corner | np.roll(corner, -1) | np.roll(corner, 1) | np.roll(corner, -2)
    s = np.cumsum(ds) - 0.5 * ds  # arc length at the edges' middles
    total = float(ds.sum())
    gap = np.abs(s[:, None] - s[None, :])
    within = np.minimum(gap, total - gap) <= PASS_SMOOTHING_WINDOW_MM
    spread = np.where(within, side[None, :], -np.inf).max(axis=1) - np.where(within, side[None, :], np.inf).min(axis=1)
    slope = np.maximum(np.where(near_corner, 0.0, slope), spread / (2.0 * PASS_SMOOTHING_WINDOW_MM))
    return float(np.max(slope * np.nan_to_num(trail), initial=0.0))


def hole_side(request: PathRequest, P: FloatArray, mid: FloatArray, tang: FloatArray, normal: FloatArray,
              min_lead: float = 0.0) -> tuple[FloatArray, FloatArray, int]:
    """Per edge of a hole's loop, how far (mm) the first pass round it runs off it so that what
    it finishes stops :data:`HOLE_CLEARANCE_MM` short of it (:meth:`StripModel.edge_offset`, for
    the loop's bend there, the tool leaning at least ``min_lead``), and that footprint's trail;
    for the sense of feed the passes round the hole take: the one with the larger offset (at the
    median), whose strip reaches further into the band, so that fewer passes finish it.

    Half the pass width would not do: that spaces neighbouring passes. A flat end's disc
    trailing over the bend along the feed cuts one side wider than the other, and which side
    depends on the sense; round a convex island the trailing footprint swings wide of it (on the
    saddle with a round island of radius 2.6 mm: 2.3 mm for a ring, 2.4 for a straight edge, 3.1
    the other way round; a ring at half the pass width left a band 0.6-1.0 mm wide uncut).
    """
    d = request.surface.derivatives(mid[:, 0], mid[:, 1], order=1)
    feed = tang[:, :1] * d.Su + tang[:, 1:] * d.Sv
    n = request.surface.normal(mid[:, 0], mid[:, 1])
    into = normal[:, :1] * d.Su + normal[:, 1:] * d.Sv
    hole_left = np.einsum("ij,ij->i", np.cross(n, feed), into) < 0  # left of the feed along P
    kappa = edge_bend(request.surface, P, into)
    found = []
    for sense in (1, -1):
        side = np.where(hole_left == (sense > 0), 1.0, -1.0)
        found.append(tuple(np.asarray(x, float) for x in request.strip.edge_offset(
            mid[:, 0], mid[:, 1], sense * feed, side, kappa, HOLE_CLEARANCE_MM, min_lead)))
    (plus, trail_plus), (minus, trail_minus) = found
    if np.nanmedian(minus) > np.nanmedian(plus):
        return minus, trail_minus, -1
    return plus, trail_plus, 1


def _vertex_turns(surface, P: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Per vertex ``P[k]`` of a closed loop: the turn (rad) within the surface from edge ``k - 1``
    to edge ``k`` (both projected on the tangent plane there), the edges' unit tangents before
    and after it, and the edges' lengths (mm on the surface)."""
    S = surface.point(P[:, 0], P[:, 1])
    e = np.roll(S, -1, axis=0) - S
    length = np.linalg.norm(e, axis=1)
    # The turn within the surface (geodesic), or a straight loop on a curved surface would count
    # the surface's own bend.
    n = surface.normal(P[:, 0], P[:, 1])
    t, before = (_unit_rows(x - np.einsum("ij,ij->i", x, n)[:, None] * n) for x in (e, np.roll(e, 1, axis=0)))
    turn = np.arccos(np.clip(np.einsum("ij,ij->i", before, t), -1.0, 1.0))
    return turn, before, t, length


def edge_bend(surface, P: FloatArray, into: FloatArray) -> FloatArray:
    """Per edge ``P[k] -> P[k + 1]`` of a closed loop, its curvature (1/mm on the surface; > 0 where
    it turns away from ``into``, the side the passes run on: round a convex island), the mean of
    its two vertices' turns over the edges beside them; a corner's turn (over :data:`CORNER_DEG`)
    counts as none: the mitred passes run straight on past it."""
    turn, before, t, length = _vertex_turns(surface, P)
    # Turning away from the pass's side (the change of the tangent points against `into`) is convex.
    sign = np.where(np.einsum("ij,ij->i", t - before, 0.5 * (into + np.roll(into, 1, axis=0))) < 0, 1.0, -1.0)
    vertex = np.where(turn < np.radians(CORNER_DEG), sign * turn, 0.0) / np.maximum(0.5 * (length + np.roll(length, 1)), 1e-300)
    return 0.5 * (vertex + np.roll(vertex, -1))


def _unit_rows(x: FloatArray) -> FloatArray:
    return x / np.maximum(np.linalg.norm(x, axis=1), 1e-300)[:, None]
