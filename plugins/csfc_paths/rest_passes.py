"""Rest passes: what no planned pass finishes, found from the passes' strips and finished last.

The boundary plan (:mod:`.boundary_passes`) keeps the pattern's CC points a
footprint's reach from every hole and finishes that band with contour passes
round the hole. Where the pattern's own nodes fall inside the band, they are
moved to its edge and the moves between them are cut (they would cross it),
so that part of the pattern no longer finishes the cells it bordered: on a
coarse grid round an island (a spiral whose ring falls inside the island's
band) patches are left between the band's last pass and the pattern.

This stage looks at the chains as they will be cut: what each finishes at
the least is its strips (:func:`.strip_cover.strip_cover`: half the strip
width ``w/2`` either side of every feed segment, narrowed where the tool's
footprint trails its contact point round bends, before corners and at the
chain's ends). What of the region (holes and their clearance left out) that union misses,
less slivers thinner than :data:`SLIVER_SHARE` of the narrowest half strip
(seams of the model, not material), is the *rest*. Each rest patch gets
contour-parallel passes inside it: the first ``min(w/2, rho/2)`` in from its
outline (``rho`` the radius of its largest inscribed circle, so that a thin
patch gets one pass down its middle), then every strip width further in,
until the patch is used up; what the rings leave (the corners of a patch: an
inset's corners are round) is found again, up to :data:`ROUNDS` times. The
passes are kept to the pattern's zone and led and linked like the contour
passes.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon

from csfc_core.contracts.interfaces import PathRequest
from csfc_core.stages.spot_turns import SpotTurns

from .boundary_passes import HOLE_CLEARANCE_MM, BoundaryPlan, _lines, uv_per_mm
from .pass_points import pass_cc_points
from .strip_cover import chain_strips, cover, robust_union

FloatArray = NDArray[np.float64]

#: Rest patches thinner than twice this share of the narrowest half strip are dropped: the union
#: of the strips' quadrilaterals and vertex discs leaves seams and notches where the model is only
#: polygonal (a disc's chords: 0.5 % of its radius). A gap between two strips that is dropped is
#: material left above h, so the share is small: a ball end r = 3 mm at h = 0.2 mm leaves 1.06 h
#: in the middle of the widest gap dropped at 3 % (0.065 mm), 1.23 h at 10 %, which failed a cell.
SLIVER_SHARE = 0.03
class _Covered:
    """What the chains so far finish (:func:`.strip_cover.strip_cover`'s union) and their narrowest half strip
    (mm), grown chain by chain: each chain's widths are evaluated once, at the least lead it runs
    at (``leads``, rad per chain; none: the strip's own)."""

    def __init__(self, request: PathRequest, chains: Sequence[FloatArray], leads: Sequence[float] | None = None):
        self.request, self.area, self.half_mm = request, Polygon(), np.inf
        self.turns = SpotTurns(request.surface, request.region, request.strip)
        self.add(chains, leads)

    def add(self, chains: Sequence[FloatArray], leads: Sequence[float] | None = None) -> None:
        covers = []
        for uv, lead in zip(chains, leads if leads is not None else [0.0] * len(chains)):
            strips = chain_strips(self.request, uv, lead)
            good = strips.half[np.isfinite(strips.half) & (strips.half > 0)]
            if good.size:
                self.half_mm = min(self.half_mm, float(good.min()))
            covers.append(cover(self.request, strips, self.turns))
        self.area = robust_union([self.area, *covers])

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
