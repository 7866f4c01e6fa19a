"""A pass's CC points from its reference curve: resampled, smoothed, split at its corners, led.

The contour passes (:mod:`.boundary_passes`) and the rest passes (:mod:`.rest_passes`) come
as reference polylines, outlines of unions of swept pieces. This module turns each into the CC
points the tool runs: resampled on the surface and low-passed (:func:`_even_polyline`), leg by
leg between its corners (:func:`_corners`) so that the corners stay sharp, and led by the
tool's trail (:func:`leading_cc_points`) or, for a pass round a hole placed for its
footprint's sweep, carried past its corners (:func:`_carried_past_corners`).
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import NDArray

from csfc_core.contracts.geometry import uv_step
from csfc_core.contracts.interfaces import PathRequest

FloatArray = NDArray[np.float64]

#: Half the length (mm) of the moving average that smooths each pass (:func:`_even_polyline`).
PASS_SMOOTHING_WINDOW_MM = 1.0


def _closed(line: FloatArray) -> bool:
    return len(line) > 2 and bool(np.allclose(line[0], line[-1]))


def _even_polyline(request: PathRequest, uv: FloatArray, step: float, closed: bool) -> FloatArray:
    """The polyline resampled every ``step`` mm of its length on the surface and
    low-passed over about a millimetre (:data:`PASS_SMOOTHING_WINDOW_MM`).

    The outlines the passes come from are unions of swept pieces, which step by
    up to a tenth of a mm from piece to piece; followed as they are, every step
    would be a sharp turn of the tool, and the CC points that lead a flat end's
    trailing disc (:func:`leading_cc_points`) would loop round it. A moving
    average over ``2k + 1`` points moves a curve of radius ``rho`` inwards by
    about ``(k step)^2 / (6 rho)``: under 0.02 mm round a 10 mm loop.
    """
    S = request.surface.point(uv[:, 0], uv[:, 1])
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(S, axis=0), axis=1))]
    if s[-1] <= 0:
        return uv
    n = max(int(np.ceil(s[-1] / step)), 2)
    t = np.linspace(0.0, s[-1], n + 1)
    even = np.column_stack([np.interp(t, s, uv[:, 0]), np.interp(t, s, uv[:, 1])])
    k = int(round(PASS_SMOOTHING_WINDOW_MM / step))
    if k < 1 or len(even) < 2 * k + 3:
        return even
    body = even[:-1] if closed else even
    pad = np.vstack([body[-k:], body, body[:k]]) if closed else np.vstack([np.repeat(body[:1], k, 0), body, np.repeat(body[-1:], k, 0)])
    kernel = np.ones(2 * k + 1) / (2 * k + 1)
    smooth = np.column_stack([np.convolve(pad[:, j], kernel, mode="valid") for j in range(2)])
    if closed:
        return np.vstack([smooth, smooth[:1]])
    smooth[0], smooth[-1] = body[0], body[-1]
    return smooth


#: A pass's reference has a corner where its direction over :data:`CORNER_SPAN_MM` before a vertex
#: and that after it differ by more than this (degrees): 90 round a mitred square island's
#: corner; a round loop of radius rho turns by ``span / rho`` (29 degrees at 3 mm), and the jogs
#: of a unioned outline where the offset changes from edge to edge (up to 0.3 mm) by about 10.
CORNER_DEG = 45.0
#: The length (mm) either side of a vertex over which its turn is measured: long enough that a
#: jog (a turn and its return within a few tenths of a mm) does not count.
CORNER_SPAN_MM = 1.5


def _corners(uv: FloatArray, surface, closed: bool) -> NDArray[np.int64]:
    """Indices of the vertices of a polyline (closed ones repeat their first point) where it
    turns by more than :data:`CORNER_DEG` over :data:`CORNER_SPAN_MM` either side, the sharpest
    of each run of such vertices (one corner, however many vertices it is cut into)."""
    body = uv[:-1] if closed else uv
    if len(body) < 3:
        return np.empty(0, dtype=np.int64)
    S = surface.point(body[:, 0], body[:, 1])
    loop = np.vstack([S, S[:1]]) if closed else S
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(loop, axis=0), axis=1))]
    total = s[-1]
    at = s[:-1] if closed else s

    def point(t):
        t = np.mod(t, total) if closed else np.clip(t, 0.0, total)
        return np.column_stack([np.interp(t, s, loop[:, j]) for j in range(3)])

    here = point(at)
    behind, ahead = here - point(at - CORNER_SPAN_MM), point(at + CORNER_SPAN_MM) - here
    norms = np.linalg.norm(behind, axis=1) * np.linalg.norm(ahead, axis=1)
    cos = np.einsum("ij,ij->i", behind, ahead) / np.maximum(norms, 1e-300)
    cos = np.where(norms > 0, cos, 1.0)
    sharp = cos < np.cos(np.radians(CORNER_DEG))
    if not closed:
        sharp[[0, -1]] = False
    # Sharp vertices within two spans of each other along the line are one corner (a corner cut
    # into several vertices): keep the sharpest of each such group.
    idx = np.flatnonzero(sharp)
    if not len(idx):
        return idx.astype(np.int64)
    gaps = np.diff(at[idx]) > 2.0 * CORNER_SPAN_MM
    groups = np.split(idx, np.flatnonzero(gaps) + 1)
    if closed and len(groups) > 1 and (at[idx[0]] + total - at[idx[-1]]) <= 2.0 * CORNER_SPAN_MM:
        groups = [np.r_[groups[-1], groups[0]]] + groups[1:-1]  # a group across the seam
    out = [int(g[np.argmin(cos[g])]) for g in groups]
    return np.array(sorted(out), dtype=np.int64)


def pass_cc_points(request: PathRequest, line: FloatArray, step: float, lead: bool = True) -> FloatArray:
    """A pass's CC points from its reference polyline ``line`` (closed when it repeats its first
    point): resampled and smoothed (:func:`_even_polyline`) leg by leg between its corners
    (:func:`_corners`), so that the corners stay sharp, and each leg led by the trail
    (:func:`leading_cc_points`) unless ``lead`` is False (a pass round a hole, placed for its
    footprint's sweep and already carried past its corners: :func:`_carried_past_corners`).

    At a corner a trailing disc must run on past it before the tool turns, so that its strip
    edge reaches the corner; led round the corner as one curve, the CC points would cut across
    its inside, which round an island is towards the island (a square island's ring came 0.4 mm
    nearer it and finished the island 0.6 mm in). Each leg is led as an open pass: its last CC
    point runs its trail past the corner, the next leg's first starts its trail along the next
    edge, and the move between them passes outside the corner.
    """
    closed = _closed(line)
    legs = _legs(request, line, closed) if not lead or np.any(_trail_towards_boundary(request, line) > 0) else [line]
    if len(legs) == 1 and legs[0] is line:
        even = _even_polyline(request, line, step, closed)
        return leading_cc_points(request, even, closed) if lead else even
    legs = [_even_polyline(request, leg, step, False) for leg in legs]
    out = np.vstack([leading_cc_points(request, leg, False) if lead else leg for leg in legs])
    return np.vstack([out, out[:1]]) if closed else out


def _legs(request: PathRequest, line: FloatArray, closed: bool) -> list[FloatArray]:
    """The polyline split at its corners (:func:`_corners`; a closed one from its first corner
    round to it again), or ``[line]`` itself when it has none."""
    corners = _corners(line, request.surface, closed)
    if not len(corners):
        return [line]
    if closed:
        body = line[:-1]
        line = np.vstack([body[corners[0]:], body[: corners[0] + 1]])
        corners = np.r_[corners - corners[0], len(body)]
    else:
        corners = np.r_[0, corners, len(line) - 1]
    return [line[a : b + 1] for a, b in zip(corners[:-1], corners[1:]) if b > a]


def _carried_past_corners(request: PathRequest, line: FloatArray, trail: float) -> FloatArray:
    """A pass round a hole run ``trail`` mm on past each of its corners before it turns
    (:func:`_past_corners` on each leg): its footprint's widest point, that far behind the CC
    point, then reaches the corner, and the move to the next leg passes outside the corner."""
    closed = _closed(line)
    legs = _legs(request, line, closed)
    if len(legs) == 1 and legs[0] is line:
        return line
    out = np.vstack([_past_corners(request, leg, trail, first=k > 0 or closed, last=k < len(legs) - 1 or closed)
                     for k, leg in enumerate(legs)])
    return np.vstack([out, out[:1]]) if closed else out


def _past_corners(request: PathRequest, leg: FloatArray, trail: float, *, first: bool, last: bool) -> FloatArray:
    """A leg between corners with its start moved ``trail`` mm on along it (``first``: it leaves a
    corner) and its end carried ``trail`` mm on past the corner (``last``), on the surface: the
    footprint's widest point trails its CC point by that much, so it then reaches the corner."""
    if trail <= 0 or len(leg) < 2:
        return leg
    surface = request.surface
    S = surface.point(leg[:, 0], leg[:, 1])
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(S, axis=0), axis=1))]
    if s[-1] <= trail:
        return leg
    if first:
        start = np.array([np.interp(trail, s, leg[:, 0]), np.interp(trail, s, leg[:, 1])])
        leg = np.vstack([start, leg[s > trail]])
    if last:
        end = leg[-1] + _uv_steps(surface, leg[-1:], (S[-1] - S[-2]) / np.linalg.norm(S[-1] - S[-2]) * trail)[0]
        leg = np.vstack([leg, end])
    return leg


def _trail_towards_boundary(request: PathRequest, uv: FloatArray) -> FloatArray:
    """Per point of a pass: how far behind the CC point the strip edge on the
    side of the nearest boundary loop is cut (:meth:`StripModel.footprint_trail`)."""
    left, right = (np.asarray(x, float) for x in request.strip.footprint_trail(uv[:, 0], uv[:, 1]))
    if np.allclose(left, right):
        return np.nan_to_num(left)
    t = np.gradient(uv, axis=0)
    boundary = request.region.polygon.boundary
    near = shapely.get_coordinates(shapely.shortest_line(shapely.points(uv), boundary))[1::2]
    d = near - uv
    on_left = t[:, 0] * d[:, 1] - t[:, 1] * d[:, 0] > 0
    return np.nan_to_num(np.where(on_left, left, right))


def leading_cc_points(request: PathRequest, uv: FloatArray, closed: bool) -> FloatArray:
    """CC points that lead a pass's reference curve ``uv`` so that the strip
    edge, cut ``a`` behind the contact point (a flat end's disc trails it),
    runs on the reference curve itself.

    The tool's feed is the direction of its CC path, so the CC point ``C_i``
    sits ``a_i`` ahead of the reference point ``R_i`` along the line to the next
    CC point: ``C_i = R_i + a_i unit(C_{i+1} - R_i)`` (in the tangent plane).
    Solved backwards from the end (the stable direction of this pursuit
    problem); a closed pass is swept round three times so its start and end
    agree. Without the lead, a flat end's strip edge on a pass round a convex
    hole runs ``sqrt(rho^2 + a^2) - rho`` off the hole (rho: the pass's radius),
    leaving a band uncut beside it, and misses sharp corners by more.
    """
    a = _trail_towards_boundary(request, uv)
    if not np.any(a > 0):
        return uv
    surface = request.surface
    R = surface.point(uv[:, 0], uv[:, 1])
    N = surface.normal(uv[:, 0], uv[:, 1])
    n = len(uv)
    tangent = R[-1] - R[-2] if not closed else R[1] - R[0]
    C = R.copy()
    nxt = R[-1] + a[-1] * tangent / max(np.linalg.norm(tangent), 1e-300)
    for _ in range(3 if closed else 1):
        for i in range(n - 1, -1, -1):
            d = nxt - R[i]
            d -= np.dot(d, N[i]) * N[i]
            length = np.linalg.norm(d)
            C[i] = R[i] + (a[i] * d / length if length > 1e-12 else 0.0)
            nxt = C[i]
        if closed:
            nxt = C[0]
    return uv + _uv_steps(surface, uv, C - R)


def _uv_steps(surface, uv: FloatArray, step: FloatArray) -> FloatArray:
    """(u, v) steps whose images are the tangent 3-D steps ``step`` (least squares)."""
    d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
    return uv_step(d.Su, d.Sv, step)
