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
(:meth:`StripModel.pass_width_uv` across that segment's feed, measured on the surface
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
    _in_surface_normals,
    _lines,
    _metric_length,
    uv_per_mm,
)
from .pass_points import pass_cc_points

FloatArray = NDArray[np.float64]

#: Rest patches thinner than twice this share of the narrowest half strip are dropped: the union
#: of the strips' quadrilaterals and vertex discs leaves seams and notches where the model is only
#: polygonal (a disc's chords: 0.5 % of its radius). A gap between two strips that is dropped is
#: material left above h, so the share is small: a ball end r = 3 mm at h = 0.2 mm leaves 1.06 h
#: in the middle of the widest gap dropped at 3 % (0.065 mm), 1.23 h at 10 %, which failed a cell.
SLIVER_SHARE = 0.03
#: Directions of the disc drawn at each interior vertex of a chain.
_DISC = 32


def _segments(request: PathRequest, uv: FloatArray, min_lead: float = 0.0) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The chain's feed segments that move: starts, ends, (u, v) directions and half strip widths
    (mm), the tool leaning at least ``min_lead`` (rad; a pass round a hole may ask for more)."""
    uv = np.asarray(uv, float)
    d = np.diff(uv, axis=0)
    moving = np.linalg.norm(d, axis=1) > 0
    P, Q, d = uv[:-1][moving], uv[1:][moving], d[moving]
    mid = 0.5 * (P + Q)
    half = 0.5 * np.nan_to_num(np.asarray(request.strip.pass_width_uv(mid[:, 0], mid[:, 1], d[:, 0], d[:, 1], min_lead), float))
    return P, Q, d, half


def strip_cover(request: PathRequest, uv: FloatArray) -> shapely.Geometry:
    """The (u, v) area a chain of CC points ``uv`` finishes at the least: half its strip width
    either side of every feed segment, a disc of that radius at every interior vertex."""
    return _cover(request, *_segments(request, uv))


def _cover(request: PathRequest, P: FloatArray, Q: FloatArray, d: FloatArray, half: FloatArray) -> shapely.Geometry:
    """:func:`strip_cover` of a chain's :func:`_segments`."""
    if not len(P):
        return Polygon()
    normal = _in_surface_normals(request.surface, 0.5 * (P + Q), d) * half[:, None]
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


class _Covered:
    """What the chains so far finish (:func:`strip_cover`'s union) and their narrowest half strip
    (mm), grown chain by chain: each chain's widths are evaluated once, at the least lead it runs
    at (``leads``, rad per chain; none: the strip's own)."""

    def __init__(self, request: PathRequest, chains: Sequence[FloatArray], leads: Sequence[float] | None = None):
        self.request, self.area, self.half_mm = request, Polygon(), np.inf
        self.add(chains, leads)

    def add(self, chains: Sequence[FloatArray], leads: Sequence[float] | None = None) -> None:
        covers = []
        for uv, lead in zip(chains, leads if leads is not None else [0.0] * len(chains)):
            P, Q, d, half = _segments(self.request, uv, lead)
            good = half[np.isfinite(half) & (half > 0)]
            if good.size:
                self.half_mm = min(self.half_mm, float(good.min()))
            covers.append(_cover(self.request, P, Q, d, half))
        self.area = shapely.union_all([self.area, *covers])

    def rest(self) -> shapely.Geometry:
        """What of the region (holes and their clearance left out) is not covered, slivers dropped."""
        request = self.request
        scale = uv_per_mm(request)
        target = request.region.polygon
        holes = [Polygon(h) for h in request.region.keep_out]
        if holes:
            target = target.difference(shapely.union_all(holes).buffer(HOLE_CLEARANCE_MM * scale))
        rest = shapely.make_valid(target.difference(self.area))
        thin = SLIVER_SHARE * (self.half_mm if np.isfinite(self.half_mm) else 0.0) * scale
        return shapely.make_valid(rest.buffer(-thin).buffer(thin))


def rest_patches(request: PathRequest, chains: Sequence[FloatArray]) -> shapely.Geometry:
    """What of the region (holes and their clearance left out) no chain's strip covers, slivers dropped."""
    return _Covered(request, chains).rest()


def finish_rest(request: PathRequest, chains: Sequence[FloatArray], plan: BoundaryPlan,
                leads: Sequence[float] | None = None) -> list[tuple]:
    """The rest passes as ``(uv, cells)`` chains of CC points, after ``chains`` (the planned ones,
    each at the least lead ``leads`` gives it, rad): resampled, smoothed and led like the
    contour passes (:func:`.pass_points.pass_cc_points`)."""
    return [(uv, np.full((len(uv), 2), -1, dtype=np.int64)) for uv in rest_passes(request, chains, plan, leads)]


def rest_passes(request: PathRequest, chains: Sequence[FloatArray], plan: BoundaryPlan,
                leads: Sequence[float] | None = None) -> list[FloatArray]:
    """Contour-parallel passes (their CC points, :func:`.pass_points.pass_cc_points`) inside
    every rest patch (module docstring), kept to the pattern's zone: nearer a hole the contour
    passes feed along it, and a rest pass there could turn its footprint into the hole. The rings
    of a patch with sharp corners leave the corners (an inset's corners are round); those are
    found again and get passes of their own, up to :data:`ROUNDS` times. What a round's passes
    finish is counted from their CC points as the tool will run them: smoothed, a ring's tight
    ends come in (by 0.3 mm at a tongue 1 mm wide), and a ball end left 1.25 h beyond one."""
    scale = uv_per_mm(request)
    covered = _Covered(request, chains, leads)
    half = (covered.half_mm if np.isfinite(covered.half_mm) else 0.0) * scale  # the planned chains' narrowest
    smooth = 0.05 * scale
    out: list[FloatArray] = []
    for _ in range(ROUNDS):
        rest = shapely.intersection(covered.rest(), plan.zone)
        found = [pass_cc_points(request, line, plan.step_mm) for patch in getattr(rest, "geoms", [rest])
                 if patch.geom_type == "Polygon" and not patch.is_empty for line in _rings(patch, half, plan, smooth)]
        if not found:
            break
        out += found
        covered.add(found)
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
