"""Rest passes: what no planned pass finishes, found from the passes' strips and finished last.

The boundary plan (:mod:`.boundary_passes`) keeps the pattern's CC points a
footprint's reach from every hole and finishes that band with contour passes
round the hole. Where the pattern's own nodes fall inside the band, they are
moved to its edge and the moves between them are cut (they would cross it),
so that part of the pattern no longer finishes the cells it bordered: on a
coarse grid round an island (a spiral whose ring falls inside the island's
band) patches are left between the band's last pass and the pattern.

This stage looks at the chains as they will be cut: each feed segment
finishes, at the least, the strip of half its width ``w/2`` either side
(the strip model's width across that segment's feed, measured on the surface
by the in-surface normal), and each interior vertex the disc of that radius.
What of the region (holes and their clearance left out) that union misses,
less slivers thinner than :data:`SLIVER_SHARE` of the narrowest half strip
(seams of the model, not material), is the *rest*. Each rest patch gets
contour-parallel passes inside it: the first ``min(w/2, rho/2)`` in from its
outline (``rho`` the radius of its largest inscribed circle, so that a thin
patch gets one pass down its middle), then every strip width further in,
until the patch is used up; what the rings leave (the corners of a patch: an
inset's corners are round) is found again, up to :data:`ROUNDS` times. The
passes are kept to the pattern's zone and led and linked like the contour
passes.
The strips count only feed moves, not a tool's footprint ahead of or behind
its contact point, so the rest is found on the safe side.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon

from csfc_core.contracts.interfaces import PathRequest

from .boundary_passes import (
    HOLE_CLEARANCE_MM,
    BoundaryPlan,
    _even_polyline,
    _in_surface_normals,
    _lines,
    _metric_length,
    leading_cc_points,
    uv_per_mm,
)

FloatArray = NDArray[np.float64]

#: Rest patches thinner than this share of the narrowest half strip are dropped (the union of the
#: strips' quadrilaterals leaves seams and notches of that size where the model is only polygonal).
SLIVER_SHARE = 0.1
#: Directions of the disc drawn at each interior vertex of a chain.
_DISC = 16


def strip_cover(request: PathRequest, uv: FloatArray) -> shapely.Geometry:
    """The (u, v) area a chain of CC points ``uv`` finishes at the least: half its strip width
    either side of every feed segment, a disc of that radius at every interior vertex."""
    uv = np.asarray(uv, float)
    if len(uv) < 2:
        return Polygon()
    d = np.diff(uv, axis=0)
    moving = np.linalg.norm(d, axis=1) > 0
    if not moving.any():
        return Polygon()
    P, Q, d = uv[:-1][moving], uv[1:][moving], d[moving]
    mid = 0.5 * (P + Q)
    half = 0.5 * np.nan_to_num(np.asarray(request.strip.width_uv(mid[:, 0], mid[:, 1], d[:, 0], d[:, 1]), float))
    normal = _in_surface_normals(request.surface, mid, d) * half[:, None]
    quads = shapely.polygons(np.stack([P - normal, Q - normal, Q + normal, P + normal], axis=1))
    pieces = [quads]
    if len(P) > 1:
        # Interior vertices: a disc of the smaller half width of the two segments that meet there.
        V = Q[:-1]
        radius = np.minimum(half[:-1], half[1:])
        along = d[:-1] / _metric_length(request.surface, V, d[:-1, None, :])[:, 0, None]
        across = normal[:-1] / np.where(half[:-1] > 0, half[:-1], 1.0)[:, None]
        theta = 2.0 * np.pi * np.arange(_DISC) / _DISC
        ring = (np.cos(theta)[None, :, None] * along[:, None, :] + np.sin(theta)[None, :, None] * across[:, None, :])
        pieces.append(shapely.polygons(V[:, None, :] + radius[:, None, None] * ring))
    return shapely.union_all(np.concatenate(pieces))


def rest_patches(request: PathRequest, chains: Sequence[FloatArray]) -> shapely.Geometry:
    """What of the region (holes and their clearance left out) no chain's strip covers, slivers dropped."""
    scale = uv_per_mm(request)
    covered = shapely.union_all([strip_cover(request, uv) for uv in chains])
    target = request.region.polygon
    holes = [Polygon(h) for h in request.region.keep_out]
    if holes:
        target = target.difference(shapely.union_all(holes).buffer(HOLE_CLEARANCE_MM * scale))
    rest = shapely.make_valid(target.difference(covered))
    thin = SLIVER_SHARE * _narrowest_half(request, chains) * scale
    return shapely.make_valid(rest.buffer(-thin).buffer(thin))


def _narrowest_half(request: PathRequest, chains: Sequence[FloatArray]) -> float:
    """The smallest half strip width (mm) over the chains' segments."""
    halves = []
    for uv in chains:
        uv = np.asarray(uv, float)
        d = np.diff(uv, axis=0)
        keep = np.linalg.norm(d, axis=1) > 0
        if keep.any():
            mid = 0.5 * (uv[:-1][keep] + uv[1:][keep])
            w = np.asarray(request.strip.width_uv(mid[:, 0], mid[:, 1], d[keep, 0], d[keep, 1]), float)
            w = w[np.isfinite(w) & (w > 0)]
            if w.size:
                halves.append(0.5 * float(w.min()))
    return min(halves, default=0.0)


def finish_rest(request: PathRequest, chains: Sequence[FloatArray], plan: BoundaryPlan) -> list[tuple]:
    """The rest passes as ``(uv, cells)`` chains of CC points, after ``chains`` (the planned ones):
    resampled, smoothed and led like the contour passes (:func:`.boundary_passes.leading_cc_points`)."""
    out = []
    for line in rest_passes(request, chains, plan):
        closed = len(line) > 2 and np.allclose(line[0], line[-1])
        uv = leading_cc_points(request, _even_polyline(request, line, plan.step_mm, closed), closed)
        out.append((uv, np.full((len(uv), 2), -1, dtype=np.int64)))
    return out


def rest_passes(request: PathRequest, chains: Sequence[FloatArray], plan: BoundaryPlan) -> list[FloatArray]:
    """Contour-parallel passes ((u, v) polylines) inside every rest patch (module docstring), kept
    to the pattern's zone: nearer a hole the contour passes feed along it, and a rest pass there
    could turn its footprint into the hole. The rings of a patch with sharp corners leave the
    corners (an inset's corners are round); those are found again and get passes of their own,
    up to :data:`ROUNDS` times."""
    scale = uv_per_mm(request)
    half = _narrowest_half(request, chains) * scale
    smooth = 0.05 * scale
    out: list[FloatArray] = []
    for _ in range(ROUNDS):
        rest = shapely.intersection(rest_patches(request, list(chains) + out), plan.zone)
        found = [line for patch in getattr(rest, "geoms", [rest]) if patch.geom_type == "Polygon" and not patch.is_empty
                 for line in _rings(patch, half, plan, smooth)]
        if not found:
            break
        out += found
    return out


#: Rounds of rest passes (each finds what the rings of the last leave).
ROUNDS = 4


def _rings(patch: shapely.Geometry, half: float, plan: BoundaryPlan, smooth: float) -> list[FloatArray]:
    """Rings inside one patch: the first ``min(w/2, rho/2)`` in, then every strip width."""
    rho = float(shapely.maximum_inscribed_circle(patch, tolerance=0.01 * half).length)
    depth = min(half, 0.5 * rho)
    out: list[FloatArray] = []
    while True:
        inset = patch.buffer(-depth)
        if inset.is_empty:
            return out
        for part in getattr(inset, "geoms", [inset]):
            if part.geom_type == "Polygon":
                out += _lines(shapely.intersection(part.exterior, plan.zone), smooth)
        depth += 2.0 * half
