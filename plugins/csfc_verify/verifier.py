"""The ``nbuffer`` verifier: virtual machining of a CL path by the point-vector method.

Steps (see :mod:`.nbuffer` for the method and its accuracy):

1. sample the region at ``spacing`` mm (:mod:`.sampling`), each sample with
   its unit normal (the tool side) and area element;
2. sub-sample the motion: cutting moves (FEED, PLUNGE, RETRACT) every
   ``pose_step`` mm, rapids every ``spacing`` mm (:mod:`.motion`);
3. remaining material ``s*`` at every sample from the cutting sub-poses, with
   the minimum between sub-poses refined on the continuous motion;
4. rapids: a rapid move whose tool reaches more than ``gouge_tolerance``
   below the surface at any sample passes through the part;
5. the largest scallops and deepest gouges found on the grid are sharpened by
   a pattern search in (u, v) (:mod:`.peaks`);
6. the report (:meth:`NBufferVerifier.verify`, JSON-serialisable, no NaN or
   infinity) and, after it, the colour map (:meth:`NBufferVerifier.scallop_png`,
   i.e. :meth:`Verification.png` of :attr:`NBufferVerifier.last`) and, for
   ``[output] stl``, the machined surface (:meth:`NBufferVerifier.machined_mesh`,
   :mod:`.machined`).

Sub-poses are ``pose_step`` apart, by default one sample spacing: the
refinement on the continuous motion makes the result independent of the step
(tested to 0.2 % with steps of twice the spacing), so finer sub-poses would
only cost time.

Statistics are area-weighted: ``within_tolerance_fraction`` is the share of
the region's surface area with scallop <= h, ``uncut_fraction`` the share no
cutting pose reached within ``uncut_height``, ``p99_scallop_mm`` the 99th
percentile of scallop height over the reached area. ``max_scallop_mm`` is the
sharpened maximum (``max_scallop_grid_mm``: the grid samples only).

Default spacing: ``min(0.25 mm, w / 6)`` with ``w = 2 sqrt(2 rho h - h^2)`` the
step-over of a ball of radius ``rho`` (the corner radius; the radius for a
flat end, whose real strip is wider), so each pass gets at least six samples
across; ``max_samples`` caps the count by coarsening the spacing (reported as
``spacing_limited``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import Verifier, VerifyRequest
from csfc_core.contracts.model import MoveKind
from csfc_core.contracts.schema import BOOLEAN, INTEGER, NUMBER, Option, Schema

from .nbuffer import MaterialModel, Remaining, Window
from .machined import machined_mesh
from .peaks import climb, local_extremes
from .sampling import SampleGrid, sample_grid
from .scallop_map import scallop_png
from .motion import SubPoses, sub_poses
from csfc_core.stages.tool_solid import ToolSolid
from .zones import BoundaryDistance, zone_masks, zone_report

FloatArray = NDArray[np.float64]

CUTTING = frozenset({int(MoveKind.FEED), int(MoveKind.PLUNGE), int(MoveKind.RETRACT)})
RAPID = frozenset({int(MoveKind.RAPID)})

OPTIONS = Schema(
    [
        Option("spacing", NUMBER, "Distance between surface samples (default: min(0.25 mm, ball step-over / 6)).", unit="mm", gt=0),
        Option("pose_step", NUMBER, "Largest motion of the cutting edge between sub-poses of a cutting move (default: spacing; minima between sub-poses are refined on the continuous motion).", unit="mm", gt=0),
        Option("uncut_height", NUMBER, "A sample no cutting pose reaches within this height above it is uncut (default: 4 h).", unit="mm", gt=0),
        Option("gouge_window", NUMBER, "How far below the surface the normal line is examined for the tool (default: uncut_height).", unit="mm", gt=0),
        Option("gouge_tolerance", NUMBER, "Penetration below the surface that counts as a gouge (or a rapid through the part).", default=0.001, unit="mm", ge=0),
        Option("check_height", NUMBER, "Height of the tool above its tip that is checked (default: the cutter length).", unit="mm", gt=0),
        Option("max_samples", INTEGER, "Upper limit on the number of surface samples; the spacing is coarsened to respect it.", default=2_000_000, gt=0),
        Option("chunk", INTEGER, "Samples processed together (bounds the memory: roughly 100 pairs of 150 bytes each per sample; small chunks stay in cache).", default=2048, gt=0),
        Option("refine_motion", BOOLEAN, "Refine each minimum on the continuous motion between sub-poses.", default=True),
        Option("refine_peaks", INTEGER, "Largest scallops (and deepest gouges) sharpened by a search in (u, v); 0 turns it off.", default=32, ge=0),
        Option("edge_margin", NUMBER, "Samples closer than this to a boundary form the `edge` zone: reported, not judged (the sample grid straddles the edge there).", default=0.5, unit="mm", ge=0),
        Option("scallop_slack", NUMBER, "Allowance over the scallop tolerance for the verifier's sampling: a scallop is over the limit above (1 + slack) h.", default=0.1, ge=0, le=0.1),
        Option("check_holes", BOOLEAN, "Sample inside every hole and count where the tool finishes it (holes are keep-out).", default=True),
    ]
)


@dataclass
class Verification:
    """One verification: the JSON report plus the per-sample field for plots."""

    report: dict[str, Any]
    samples: SampleGrid
    remaining: FloatArray  #: s* per used sample (mm), +inf where uncut
    tolerance: float
    gouge_tolerance: float
    extra: dict[str, Any] = field(default_factory=dict)
    #: The part surface, to draw the map on its x, y (mm).
    surface: Any = None
    #: The region machined (the mesh keeps to it).
    region: Any = None
    #: Height (mm) an uncut sample is drawn at in the mesh (the least material it may carry).
    uncut_height: float = 0.0

    def grid(self) -> FloatArray:
        """s* on the (nu, nv) sample grid, NaN outside the region."""
        return self.samples.to_grid(self.remaining)

    def png(self, title: str = "") -> bytes:
        """The scallop-height colour map on the part's x, y (mm), the reported maximum marked."""
        r = self.report
        text = title or (
            f"scallop: max {r['max_scallop_mm']:.4f}, p99 {r['p99_scallop_mm']:.4f} mm (h = {self.tolerance:g} mm)\n"
            f"gouge {r['max_gouge_mm']:.4f} mm, uncut {100 * r['uncut_fraction']:.2f} %"
        )
        at = r.get("max_scallop_at_uv")
        peak = (at[0], at[1], r["max_scallop_mm"]) if at is not None and np.isfinite(r["max_scallop_mm"]) else None
        return scallop_png(self.samples.u, self.samples.v, self.grid(), self.tolerance, gouge_tolerance=self.gouge_tolerance,
                           title=text, surface=self.surface, peak=peak)

    def mesh(self) -> tuple[FloatArray, NDArray[np.int64]]:
        """The machined surface: vertices (mm) and triangles (:mod:`.machined`)."""
        return machined_mesh(self.samples, self.remaining, self.uncut_height, self.region)


def _weighted_quantile(values: FloatArray, weights: FloatArray, q: float) -> float:
    if values.size == 0:
        return 0.0
    order = np.argsort(values)
    cum = np.cumsum(weights[order])
    at = np.searchsorted(cum, q * cum[-1])
    return float(values[order][min(at, values.size - 1)])


def default_spacing(solid: ToolSolid, h: float) -> float:
    """The sample spacing (mm) when ``[verify] spacing`` is not set: a sixth of the strip of the
    cutter's corner radius (its radius for a flat end) at scallop ``h``, at most 0.25 mm."""
    rho = solid.corner_radius if solid.corner_radius > 0 else solid.radius
    w = 2.0 * np.sqrt(max(2.0 * rho * h - h * h, 1e-12))
    return float(min(0.25, w / 6.0))


def _pose_arrays(request: VerifyRequest) -> tuple[FloatArray, FloatArray, NDArray[np.integer], str]:
    path = request.toolpath
    if len(path) == 0:
        raise InputError("has no points", field="toolpath")
    if path.tips is not None and path.axes is not None:
        tips, axes, source = np.asarray(path.tips, float), np.asarray(path.axes, float), "toolpath"
    else:
        # Not oriented yet: the axis along the normal, tip on the CC point (right
        # for flat, ball and bull-nose cutters standing upright on the surface).
        tips, axes, source = np.asarray(path.points, float), np.asarray(path.normals, float), "normals (toolpath has no tips/axes)"
    bad = ~(np.all(np.isfinite(tips), axis=1) & np.all(np.isfinite(axes), axis=1))
    if bad.any():
        raise InputError(f"tool pose {int(np.flatnonzero(bad)[0])} has a non-finite tip or axis", field="toolpath")
    norm = np.linalg.norm(axes, axis=1)
    if np.any(norm < 1e-9):
        raise InputError(f"tool pose {int(np.flatnonzero(norm < 1e-9)[0])} has a zero axis", field="toolpath")
    return tips, axes / norm[:, None], np.asarray(path.kinds), source


class _Sharpener:
    """Refines the grid's extreme (sign +1: largest, -1: smallest value) by a
    pattern search from its ``count`` largest local extremes (:mod:`.peaks`)."""

    def __init__(self, evaluate, region, samples: SampleGrid, grid: FloatArray, count: int):
        self.evaluate, self.region, self.samples, self.grid, self.count = evaluate, region, samples, grid, count

    def __call__(self, uv: FloatArray, value: float, sign: float, threshold: float) -> tuple[FloatArray, float]:
        """Best (uv, value) found, starting from the grid's extreme ``(uv, value)``."""
        if not self.count:
            return uv, value
        flat = local_extremes(self.grid, sign, self.count, threshold)
        nv = self.grid.shape[1]
        start = np.column_stack([self.samples.u[flat // nv], self.samples.v[flat % nv]])
        steps = (self.samples.du, self.samples.dv)
        found_uv, found = climb(self.evaluate, self.region, start, self.grid.ravel()[flat], steps, sign)
        if found.size:
            best = int(np.argmax(sign * found))
            if sign * found[best] > sign * value:
                return found_uv[best], float(found[best])
        return uv, value


@dataclass
class _Job:
    """The validated request: what measuring, locating and reporting share."""

    opts: dict[str, Any]
    h: float
    orientation: str
    solid: ToolSolid
    samples: SampleGrid
    cap: float
    window: Window
    step: float
    cut: SubPoses
    rapid: SubPoses
    n_chunks: int
    #: Distance to the region's boundary (built once: samples, hole samples, the peak).
    distance: BoundaryDistance
    #: Depth (mm) of every sample below the nearest boundary of the region (inf beyond ``distance.reach``).
    depth: FloatArray
    #: Samples inside the holes, each with its depth inside its hole (None: not checked).
    hole_samples: SampleGrid | None
    hole_depth: FloatArray

    @property
    def total(self) -> int:
        """Progress steps: one per sample chunk, the rapids, the extremes."""
        return self.n_chunks + 2


def _prepare(request: VerifyRequest) -> _Job:
    """Validate the options and the request, sample the region, sub-sample the motion."""
    raw = {k: v for k, v in (request.options or {}).items() if v is not None}
    opts = OPTIONS.validate(raw, source=None, section="verify")
    h = float(request.scallop)
    if not h > 0:
        raise InputError(f"must be > 0, got {h:g}", field="tolerance.scallop")
    tips, axes, kinds, orientation = _pose_arrays(request)
    solid = ToolSolid.from_cutter(request.cutter, length=opts["check_height"])
    spacing = opts["spacing"] or default_spacing(solid, h)
    samples = sample_grid(request.surface, request.region, spacing, opts["max_samples"])
    if len(samples.points) == 0:
        raise InputError(f"has no surface sample at spacing {samples.spacing:g} mm", field="region")
    spacing = samples.spacing  # max_samples may have coarsened it
    cap = opts["uncut_height"] or 4.0 * h
    window = Window(depth=opts["gouge_window"] or cap, cap=cap)
    step = opts["pose_step"] or spacing
    lever = 2.0 * solid.radius
    cut = sub_poses(tips, axes, kinds, CUTTING, step=step, lever=lever)
    rapid = sub_poses(tips, axes, kinds, RAPID, step=max(step, spacing), lever=lever, include_start=False)
    n_chunks = -(-len(samples.points) // opts["chunk"])
    # The zones compare depths with the edge margin and the cutter radius only.
    reach = max(float(opts["edge_margin"]), float(solid.radius))
    distance = BoundaryDistance(request.surface, request.region.boundary_curves(), step=spacing / 2, reach=reach)
    hole_samples, hole_depth = _hole_samples(request, spacing, opts, distance)
    return _Job(
        opts, h, orientation, solid, samples, cap, window, step, cut, rapid, n_chunks,
        distance, distance(samples.points), hole_samples, hole_depth,
    )


def _hole_samples(
    request: VerifyRequest, spacing: float, opts: dict[str, Any], distance: BoundaryDistance
) -> tuple[SampleGrid | None, FloatArray]:
    """Samples inside the region's holes (keep-out: the tool must not finish them) and their depth."""
    from csfc_core.contracts.region import Region

    holes = request.region.keep_out
    if not (opts["check_holes"] and holes):
        return None, np.empty(0)
    grids = [sample_grid(request.surface, Region(hole), spacing, opts["max_samples"]) for hole in holes]
    points = np.concatenate([g.points for g in grids])
    depth = distance(points)
    merged = SampleGrid(
        u=np.empty(0), v=np.empty(0), mask=np.zeros((0, 0), bool), uv=np.concatenate([g.uv for g in grids]),
        points=points, normals=np.concatenate([g.normals for g in grids]), area=np.concatenate([g.area for g in grids]),
        spacing=spacing, limited=any(g.limited for g in grids), du=0.0, dv=0.0,
    )
    return merged, depth


@dataclass
class _Measured:
    """Remaining material at the samples and the rapids through the part."""

    model: MaterialModel
    remaining: Remaining
    through: NDArray[np.int64]  # CL indices of the rapid moves that pass through the part
    hole_s: FloatArray  # s* at the hole samples (empty when holes are not checked)


def _measure(request: VerifyRequest, job: _Job) -> _Measured:
    """Virtual machining on the sample grid: s* from the cutting moves, then the rapids."""
    opts, samples = job.opts, job.samples

    def progress(done: float, _total: float) -> None:
        request.progress(done, job.total, "virtual machining")

    model = MaterialModel(job.cut, job.solid, job.window, step=job.step, refine_motion=opts["refine_motion"])
    rem = model.remaining(samples.points, samples.normals, opts["chunk"], progress)
    through = np.empty(0, np.int64)
    if len(job.rapid):
        rapid_model = MaterialModel(job.rapid, job.solid, job.window, step=job.step, refine_motion=False)
        bad = rapid_model.penetrating(samples.points, samples.normals, opts["gouge_tolerance"], opts["chunk"])
        through = np.unique(job.rapid.segment[bad])
    request.progress(job.n_chunks + 1, job.total, "rapid moves")
    hole_s = np.empty(0)
    if job.hole_samples is not None:
        hole_s = model.remaining(job.hole_samples.points, job.hole_samples.normals, opts["chunk"]).s
    return _Measured(model, rem, through, hole_s)


class _Probe:
    """s* and the nearest cutting sub-pose at any (u, v), off the sample grid.

    The extreme searches need it; it counts the pairs it evaluates, which the
    report includes.
    """

    def __init__(self, surface, model: MaterialModel, chunk: int):
        self.surface, self.model, self.chunk = surface, model, chunk
        self.pairs = 0

    def __call__(self, uv: FloatArray) -> tuple[FloatArray, NDArray[np.int64]]:
        d = self.surface.derivatives(uv[:, 0], uv[:, 1], order=1)
        c = np.cross(d.Su, d.Sv)
        with np.errstate(invalid="ignore", divide="ignore"):  # a singular point gives NaN: skipped
            n = c / np.linalg.norm(c, axis=1, keepdims=True)
        got = self.model.remaining(d.S, n, self.chunk)
        self.pairs += got.pairs
        return got.s, got.pose


@dataclass
class _Extremes:
    """The largest scallop and the deepest gouge, sharpened off the grid."""

    peak_uv: FloatArray | None
    peak_value: float
    peak_grid: float
    deepest: float
    gouge_uv: FloatArray | None
    gouge_cl: int | None
    pairs: int  # evaluated by the searches
    peak_depth: float  # depth of the sharpened peak below the nearest boundary (mm)


def _locate(request: VerifyRequest, job: _Job, measured: _Measured) -> _Extremes:
    """Find the grid's largest scallop and deepest gouge and sharpen them by a search in (u, v)."""
    samples, s = job.samples, measured.remaining.s
    probe = _Probe(request.surface, measured.model, job.opts["chunk"])
    finite = np.isfinite(s)
    reached_s = s[finite]
    sharpen = _Sharpener(lambda uv: probe(uv)[0], request.region, samples, samples.to_grid(s), job.opts["refine_peaks"])
    peak_uv, peak_value, peak_grid = None, 0.0, 0.0
    if reached_s.size and reached_s.max() > 0:
        j = int(np.argmax(np.where(finite, s, -np.inf)))
        peak_grid = float(s[j])
        peak_uv, peak_value = sharpen(samples.uv[j], peak_grid, +1.0, 0.0)
    gouge_tol = job.opts["gouge_tolerance"]
    deepest = float(-reached_s.min()) if reached_s.size else 0.0
    gouge_uv, gouge_cl = None, None
    if deepest > 0:
        j = int(np.argmin(np.where(finite, s, np.inf)))
        # Gouges within the tolerance are not worth a search.
        gouge_uv, value = sharpen(samples.uv[j], -deepest, -1.0, gouge_tol) if deepest > gouge_tol else (samples.uv[j], -deepest)
        deepest = -value
        pose = probe(np.asarray(gouge_uv, float)[None])[1][0]
        gouge_cl = int(job.cut.segment[pose]) if pose >= 0 else None
    peak_depth = np.inf
    if peak_uv is not None:
        at = request.surface.point(np.asarray(peak_uv[:1], float), np.asarray(peak_uv[1:], float))
        peak_depth = float(job.distance(at)[0])
    return _Extremes(peak_uv, peak_value, peak_grid, deepest, gouge_uv, gouge_cl, probe.pairs, peak_depth)


def _report(name: str, job: _Job, measured: _Measured, found: _Extremes, clock: float) -> dict[str, Any]:
    """The JSON report: area-weighted statistics of s* plus the extremes and counts."""
    samples, s, h = job.samples, measured.remaining.s, job.h
    finite = np.isfinite(s)
    reached_s = s[finite]
    gouge_tol = job.opts["gouge_tolerance"]
    A = samples.area
    area = float(A.sum())
    scallop = np.maximum(reached_s, 0.0)
    gouged = finite & (s < -gouge_tol)
    elapsed = time.perf_counter() - clock
    all_pairs = measured.remaining.pairs + found.pairs
    return {
        "verifier": name,
        "scallop_tolerance_mm": h,
        "samples": int(len(s)),
        "sample_grid": list(samples.shape),
        "spacing_mm": samples.spacing,
        "spacing_limited": bool(samples.limited),
        "area_mm2": area,
        "sub_poses": int(len(job.cut)),
        "rapid_sub_poses": int(len(job.rapid)),
        "pose_step_mm": float(job.step),
        "pairs": int(all_pairs),
        "motion_refinements": int(measured.remaining.refined),
        "max_scallop_mm": float(found.peak_value),
        "max_scallop_at_uv": None if found.peak_uv is None else [float(x) for x in found.peak_uv],
        "max_scallop_grid_mm": float(found.peak_grid),
        "p99_scallop_mm": _weighted_quantile(scallop, A[finite], 0.99),
        "mean_scallop_mm": float(np.average(scallop, weights=A[finite])) if scallop.size else 0.0,
        "within_tolerance_fraction": float(A[finite & (s <= h)].sum() / area),
        "max_gouge_mm": max(found.deepest, 0.0) + 0.0,
        "max_gouge_at_uv": None if found.gouge_uv is None else [float(x) for x in found.gouge_uv],
        "max_gouge_cl_index": found.gouge_cl,
        "gouge_samples": int(gouged.sum()),
        "gouge_fraction": float(A[gouged].sum() / area),
        "uncut_samples": int((~finite).sum()),
        "uncut_fraction": float(A[~finite].sum() / area),
        "uncut_height_mm": float(job.cap),
        "gouge_window_mm": float(job.window.depth),
        "gouge_tolerance_mm": float(gouge_tol),
        "rapids_through_part": int(measured.through.size),
        "rapids_through_part_cl_index": [int(x) for x in measured.through[:20]],
        "orientation": job.orientation,
        **_zones_report(job, measured, found),
        "time_s": elapsed,
        "pairs_per_second": float(all_pairs / elapsed) if elapsed > 0 else 0.0,
    }


def _zones_report(job: _Job, measured: _Measured, found: _Extremes) -> dict[str, Any]:
    """Statistics by distance from the boundary, the judged samples, and the holes.

    ``judged`` covers every sample at least ``edge_margin`` inside the region
    (the band and the inner zone); its maximum includes the sharpened peak when
    that lies there too.
    """
    opts, h, s, A = job.opts, job.h, measured.remaining.s, job.samples.area
    margin, slack, radius = float(opts["edge_margin"]), float(opts["scallop_slack"]), float(job.solid.radius)
    masks = zone_masks(job.depth, margin, radius)
    spans = {"edge": (0.0, margin), "band": (margin, max(radius, margin)), "inner": (max(radius, margin), np.inf)}
    zones = {name: zone_report(s, A, mask, h, slack, spans[name]) for name, mask in masks.items()}
    judged = zone_report(s, A, ~masks["edge"], h, slack, (margin, np.inf))
    if found.peak_depth >= margin:
        judged["max_scallop_mm"] = max(judged["max_scallop_mm"], float(found.peak_value))
    out: dict[str, Any] = {
        "edge_margin_mm": margin,
        "scallop_slack": slack,
        "scallop_limit_mm": (1.0 + slack) * h,
        "zones": zones,
        "judged": judged,
    }
    if job.hole_samples is not None:
        deep = job.hole_depth >= margin
        hole_s = measured.hole_s
        machined = deep & np.isfinite(hole_s) & (hole_s <= h)
        area = job.hole_samples.area
        out["holes"] = {
            "samples": int(deep.sum()),
            "machined_samples": int(machined.sum()),
            "machined_fraction": float(area[machined].sum() / area[deep].sum()) if deep.any() else 0.0,
        }
    return out


class NBufferVerifier(Verifier):
    """Point-vector (N-buffer) virtual machining of a CL path against the surface."""

    name = "nbuffer"
    description = "Virtual machining by the point-vector (N-buffer) method: scallop, gouge, uncut area and rapids."
    options = OPTIONS

    def __init__(self) -> None:
        self.last: Verification | None = None

    def verify(self, request: VerifyRequest) -> dict[str, Any]:
        """Run the verification; the result stays in :attr:`last` for :meth:`scallop_png`."""
        self.last = self.run(request)
        return self.last.report

    def scallop_png(self) -> bytes:
        """The colour map of the last :meth:`verify` (``scallop.png``)."""
        if self.last is None:
            raise RuntimeError("verify() has not been run")
        return self.last.png()

    def machined_mesh(self) -> tuple[FloatArray, NDArray[np.int64]]:
        """The surface as the last :meth:`verify` machined it (:meth:`Verification.mesh`)."""
        if self.last is None:
            raise RuntimeError("verify() has not been run")
        return self.last.mesh()

    def run(self, request: VerifyRequest) -> Verification:
        """Measure s* on the sample grid, locate and sharpen its extremes, report."""
        clock = time.perf_counter()
        job = _prepare(request)
        measured = _measure(request, job)
        found = _locate(request, job, measured)
        request.progress(job.total, job.total, "virtual machining done")
        report = _report(self.name, job, measured, found, clock)
        return Verification(report, job.samples, measured.remaining.s, job.h, job.opts["gouge_tolerance"],
                            surface=request.surface, region=request.region, uncut_height=job.cap)
