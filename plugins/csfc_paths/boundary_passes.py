"""Finishing up to the boundary: CC points kept off the holes, contour passes along every loop.

A grid's cells do not end where the region does: a cell can lie partly in a
hole or, on an iso-parametric grid, partly outside a trimmed outer loop. The
grids therefore keep every cell that meets the region (:mod:`csfc_grids`),
and the strategies pass their chains through :func:`finish_boundaries`,
which works with the *allowed zone* of the tool's CC point:

* every hole, grown by half the local strip width ``w/2`` (measured on the
  surface, for a feed along the hole loop), and the outer loop of a trimmed
  region (not an axis-aligned rectangle), shrunk by ``w/2``, bound the zone where a
  CC point may sit. A pose there finishes at most up to the boundary: the
  strip's edge, where the scallop reaches h, meets the loop, so no hole is
  machined;
* CC points outside the zone are moved to its nearest point, and a move
  that would still cross a hole's keep-out (deeper than a fraction of
  ``w/2``) is cut, the chain split there (retract, rapid, plunge);
* every ring of the zone's boundary (less an untrimmed outer loop, which
  the grid itself reaches) becomes a *contour pass*: the
  tool follows each hole (and the trimmed outer loop) at ``w/2``, so the
  band between the loop and the first grid track, which the grid's CC
  points alone leave scalloped or uncut, is finished. The passes are
  appended after the grid's chains, each started at the point nearest to
  where the tool is.

Offsets are built on the surface: each loop edge is subdivided to a
quarter of the narrowest strip, each piece is offset along its in-surface
normal (``n x t``, converted to (u, v)) by ``w/2`` at its ends, and the
swept quadrilaterals plus round joins at the vertices are unioned with the
loop (shapely), which handles sharp corners and offsets that meet each
other or the outer loop.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon

from csfc_core.contracts.interfaces import PathRequest

from ._common import Chain

FloatArray = NDArray[np.float64]

#: Round-join directions per vertex (an offset corner of up to 180 degrees).
_FAN = 8
#: A move may enter a keep-out by this fraction of w/2 (chords of the offset curve) before it is cut.
_SLACK = 0.1


def _in_surface_normals(surface, uv: FloatArray, d_uv: FloatArray) -> FloatArray:
    """For feed directions ``d_uv`` (in (u, v)) at ``uv``: the (u, v) step of unit
    3-D length along the left in-surface normal ``n x t`` of the feed."""
    d = surface.derivatives(uv[:, 0], uv[:, 1], order=1)
    n = surface.normal(uv[:, 0], uv[:, 1])
    t = d_uv[:, :1] * d.Su + d_uv[:, 1:] * d.Sv
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    m = np.cross(n, t)
    # Solve [Su Sv] x = m in the least-squares sense (m lies in the tangent plane).
    E = np.einsum("ij,ij->i", d.Su, d.Su)
    F = np.einsum("ij,ij->i", d.Su, d.Sv)
    G = np.einsum("ij,ij->i", d.Sv, d.Sv)
    a, b = np.einsum("ij,ij->i", d.Su, m), np.einsum("ij,ij->i", d.Sv, m)
    det = E * G - F * F
    return np.column_stack([(G * a - F * b) / det, (E * b - F * a) / det])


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


def _band(loop: FloatArray, request: PathRequest) -> tuple[shapely.Geometry, float]:
    """The keep-out band swept by the loop's offset toward the region, and the smallest w/2."""
    surface, strip = request.surface, request.strip
    step0 = _resample(loop, surface, np.inf)
    tang0 = np.roll(step0, -1, axis=0) - step0
    w0 = np.asarray(strip.width_uv(step0[:, 0], step0[:, 1], tang0[:, 0], tang0[:, 1]), float)
    w0 = w0[np.isfinite(w0) & (w0 > 0)]
    step = 0.25 * float(w0.min()) if w0.size else 1.0
    P = _resample(loop, surface, step)
    Q = np.roll(P, -1, axis=0)
    tang = Q - P
    mid = 0.5 * (P + Q)
    w = np.asarray(strip.width_uv(mid[:, 0], mid[:, 1], tang[:, 0], tang[:, 1]), float)
    good = np.isfinite(w) & (w > 0)
    w = np.where(good, w, np.nanmax(np.where(good, w, np.nan)) if good.any() else 2 * step)
    half = 0.5 * w
    normal = _in_surface_normals(surface, mid, tang)  # per edge, unit 3-D length
    # n x t is the left or the right normal depending on the surface's orientation: point it into the region.
    region = request.region
    eps = 1e-4 * max(region.bounds[2] - region.bounds[0], region.bounds[3] - region.bounds[1])
    probe = mid + eps * normal / np.linalg.norm(normal, axis=1, keepdims=True)
    if np.mean(region.contains(probe[:, 0], probe[:, 1])) < 0.5:
        normal = -normal
    off = normal * half[:, None]
    # Edge k: P[k] -> Q[k], offset by off[k]; vertex k joins edge k - 1 and edge k.
    quads = shapely.polygons(np.stack([P, Q, Q + off, P + off], axis=1))
    # Round joins: directions interpolated between the normals of the two edges
    # at each vertex, rescaled to w/2 on the surface.
    angles = np.linspace(0.0, 1.0, _FAN)[None, :, None]
    lerp = (1 - angles) * np.roll(normal, 1, axis=0)[:, None, :] + angles * normal[:, None, :]
    radius = 0.5 * (np.roll(half, 1) + half)
    fan_dirs = lerp / _metric_length(surface, P, lerp)[..., None] * radius[:, None, None]
    fans = shapely.polygons(np.concatenate([P[:, None, :], P[:, None, :] + fan_dirs], axis=1))
    # Neighbouring pieces meet edge to edge up to rounding: a buffer of 1e-3 w/2 closes the seams.
    seam = 1e-3 * float(half.min()) * _uv_per_mm(request)
    band = shapely.union_all(shapely.buffer(np.r_[quads, fans], seam, join_style="mitre"))
    return band, float(half.min())


def _metric_length(surface, P: FloatArray, du: FloatArray) -> FloatArray:
    """3-D length of the (u, v) steps ``du`` (k, f, 2) at the points ``P`` (k, 2)."""
    d = surface.derivatives(P[:, 0], P[:, 1], order=1)
    v = du[..., :1] * d.Su[:, None, :] + du[..., 1:] * d.Sv[:, None, :]
    L = np.linalg.norm(v, axis=-1)
    return np.where(L > 0, L, 1.0)


def allowed_zone(request: PathRequest):
    """The zone of allowed CC points (uv polygon), its keep-out zone with the
    move slack, and the contour rings; None when the region is a plain rectangle."""
    region = request.region
    if not region.holes and not _trimmed(region):
        return None
    cache = request.__dict__.setdefault("_boundary_passes", {})
    if "zone" in cache:
        return cache["zone"]
    outer = Polygon(region.outer)
    zone = outer
    slack_out = []
    for k, loop in enumerate([region.outer, *region.holes]):
        if k == 0 and not _trimmed(region):
            continue  # the grid's own boundary: its nodes and cells reach it
        band, half_min = _band(loop, request)
        if k == 0:
            zone = zone.difference(band)
        else:
            grown = shapely.union(band, Polygon(loop))
            # Gaps between the swept pieces are not allowed zone: keep the outlines only.
            grown = shapely.union_all([Polygon(g.exterior) for g in getattr(grown, "geoms", [grown]) if g.geom_type == "Polygon"])
            zone = zone.difference(grown)
        slack_out.append(half_min)
    zone = shapely.make_valid(zone)
    if slack_out:
        # Slivers (gaps between the swept pieces of the outer band) are no place for a tool:
        # drop parts of the zone smaller than a square of side w/2.
        tiny = (min(slack_out) * _uv_per_mm(request)) ** 2
        parts = [
            Polygon(g.exterior, [r for r in g.interiors if Polygon(r).area >= tiny])
            for g in getattr(zone, "geoms", [zone])
            if g.geom_type == "Polygon" and g.area >= tiny
        ]
        zone = shapely.union_all(parts) if parts else shapely.Polygon()
    if not slack_out:
        return None
    # The keep-out of moves: the holes' part of (outer - zone), shrunk by the
    # slack (in (u, v), with the conservative scale of 1 mm).
    tol = _SLACK * min(slack_out) * _uv_per_mm(request)
    keep_out = None
    if region.holes:
        keep_out = shapely.make_valid(_holes_side(zone, region).buffer(-tol))
    # Contour passes: the zone's boundary, less an untrimmed outer loop (the grid covers that).
    lines = zone.boundary
    if not _trimmed(region):
        lines = lines.difference(outer.exterior.buffer(1e-3 * tol))
    lines = shapely.line_merge(lines) if lines.geom_type == "MultiLineString" else lines
    rings = []
    for line in getattr(lines, "geoms", [lines]):
        if line.geom_type != "LineString" or line.is_empty:
            continue
        xy = np.asarray(line.simplify(0.02 * tol).coords)
        if len(xy) >= 2:
            rings.append(xy)
    shapely.prepare(zone)
    if keep_out is not None:
        shapely.prepare(keep_out)
    cache["zone"] = (zone, keep_out, rings)
    return cache["zone"]


def _trimmed(region) -> bool:
    """Is the outer loop trimmed (not the axis-aligned rectangle of its bounds)?"""
    outer = Polygon(region.outer)
    return not np.isclose(outer.area, outer.envelope.area, rtol=1e-9)


def _holes_side(zone, region):
    """The part of the plane nearer to a hole than to the outer loop's band (keep-outs of the holes only)."""
    holes = shapely.union_all([Polygon(h) for h in region.holes])
    # Every component of outer - zone that touches a hole belongs to the holes' keep-out.
    rest = shapely.make_valid(Polygon(region.outer).difference(zone))
    parts = [g for g in getattr(rest, "geoms", [rest]) if g.intersects(holes)]
    return shapely.union_all(parts) if parts else shapely.Polygon()


def _uv_per_mm(request: PathRequest) -> float:
    """Smallest (u, v) length of 1 mm on the surface over the region's loops (a conservative scale)."""
    pts = np.vstack([request.region.outer, *request.region.holes])
    d = request.surface.derivatives(pts[:, 0], pts[:, 1], order=1)
    big = max(float(np.linalg.norm(d.Su, axis=1).max()), float(np.linalg.norm(d.Sv, axis=1).max()))
    return 1.0 / big


def finish_boundaries(request: PathRequest, chains: Sequence[Chain]) -> tuple[list[Chain], dict]:
    """Chains kept in the allowed zone (moved, split), followed by the contour passes.

    Returns the new chains and ``info`` entries (``contour_passes``,
    ``cc_points_moved``, ``chain_splits``). A rectangle without holes is
    returned unchanged.
    """
    zoned = allowed_zone(request)
    if zoned is None:
        return list(chains), {}
    zone, keep_out, rings = zoned
    uv_tol = 1e-9 * max(1.0, float(np.abs(np.asarray(request.region.bounds)).max()))
    inside_zone = zone.buffer(uv_tol)
    shapely.prepare(inside_zone)
    boundary = zone.boundary
    out: list[Chain] = []
    moved_total, splits = 0, 0
    for c in chains:
        uv = np.asarray(c.uv, float).copy()
        cells = None if c.cells is None else np.asarray(c.cells).copy()
        inside = shapely.intersects_xy(inside_zone, uv[:, 0], uv[:, 1])
        if not inside.all():
            pts = shapely.points(uv[~inside])
            near = shapely.line_interpolate_point(boundary, shapely.line_locate_point(boundary, pts))
            uv[~inside] = shapely.get_coordinates(near)
            moved_total += int((~inside).sum())
            if cells is not None:
                cells[~inside] = -1
        ok = np.ones(max(len(uv) - 1, 0), bool)
        if keep_out is not None and len(uv) > 1:
            segs = shapely.linestrings(np.stack([uv[:-1], uv[1:]], axis=1))
            ok = ~shapely.intersects(keep_out, segs)
        # Drop repeated points (several CC points moved to one spot), then split at cut moves.
        start = 0
        for k in np.r_[np.flatnonzero(~ok), len(uv) - 1]:
            piece = slice(start, k + 1)
            u_p = uv[piece]
            keep = np.r_[True, np.linalg.norm(np.diff(u_p, axis=0), axis=1) > uv_tol]
            if keep.any():
                out.append(Chain(uv=u_p[keep], cells=None if cells is None else cells[piece][keep]))
            start = k + 1
        splits += int((~ok).sum())
    here = out[-1].uv[-1] if out else None
    for ring in rings:
        if np.allclose(ring[0], ring[-1]):  # a closed loop: start nearest to the tool
            loop = ring[:-1]
            if here is not None:
                loop = np.roll(loop, -int(np.argmin(np.linalg.norm(loop - here, axis=1))), axis=0)
            ring = np.vstack([loop, loop[:1]])
        elif here is not None and np.linalg.norm(ring[-1] - here) < np.linalg.norm(ring[0] - here):
            ring = ring[::-1]
        out.append(Chain(uv=ring, cells=np.full((len(ring), 2), -1, dtype=np.int64)))
        here = ring[-1]
    info = {"contour_passes": len(rings), "cc_points_moved": moved_total, "chain_splits": splits}
    return out, info
