"""What the three grid generators share: options, working coordinates, domains,
node-count searches and the refine-and-adapt loop.

Working coordinates
-------------------
Grids are optimised in scaled parameters ``x = s_u (u - u0)``,
``y = s_v (v - v0)``, where ``s_u``, ``s_v`` are the RMS lengths of
``S_u``, ``S_v`` over the region (mm per unit parameter). The harmonic
functional is conformally invariant (only the *shape* of the metric
matters), so a common factor is irrelevant, but the ratio ``s_u / s_v`` is
not: in raw (u, v) a surface 100 mm long in u and 10 mm in v would be
treated as a square, and the artificial derivatives ``f_u``, ``f_v`` would
compress along directions that are not the physical ones. In working
coordinates the artificial derivatives are dimensionless slopes (mm/mm)
and ``metric = "scaled"`` uses the paper's ``G = I + p p^T`` there.
``metric = "parametric"`` drops the ratio (the paper literally, in (u, v));
``metric = "surface"`` uses ``G = I_S + p p^T`` with ``I_S`` the first
fundamental form in working coordinates (identity for a plane), i.e. the
true harmonic map of the surface plus the artificial adaptation: it spreads
grid lines evenly in 3-D where the surface is steep, which is what the 3-D
chord ``W`` measures.

Boundary nodes
--------------
``boundary = "equidistribute"`` (default) places the nodes of each side so
that every boundary pair has about the same ``W / T`` and keeps them fixed;
``"slide"`` lets them slide along their side during the minimisation (the
option docs/algorithms.md#boundary-nodes describes); ``"uniform"`` fixes them uniform in
arc length. Sliding is slightly better on Example 1, but at an acute corner
the harmonic map's conformal singularity (spacing ~ r^(90°/angle)) makes the
corner cells grow, which no refinement cures quickly: on the ``blade``
example sliding needs nearly twice the nodes (``benchmarks/grids.py``; the
counts are in docs/algorithms.md#boundary-nodes).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import Polygon

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import GridRequest
from csfc_core.contracts.model import Grid
from csfc_core.contracts.schema import BOOLEAN, INTEGER, NUMBER, POINT2, STRING, ListOf, Option, Schema

from .boundary import coons, hole_mask, is_valid, split_loop, untangle, winslow_smooth
from .control import PairField, grid_pairs, lines_to_add, released, resample_grid, resample_index
from .functional import Metric
from .minimise import Layout
from .report import grid_report, summary_line

FloatArray = NDArray[np.float64]

#: ``direction`` option -> constrained pair family (see :mod:`.control`).
FAMILY_OF_DIRECTION = {"both": "both", "v": "xi", "u": "eta"}


# ------------------------------------------------------------------ options
def region_options() -> list[Option]:
    return [
        Option(
            "corners",
            ListOf(POINT2, length=4),
            "Four points of the outer loop that become the grid corners; the first is node (0, 0) "
            "(default: the four sharpest turns; normally set in [region]).",
        ),
        Option(
            "hole_blocks",
            BOOLEAN,
            "Mask cells in aligned 2x2 blocks (around holes; for iso-parametric also outside the region), "
            "so cover-and-merge keeps one path.",
            True,
        ),
    ]


def direction_options() -> list[Option]:
    return [
        Option(
            "direction",
            STRING,
            "Which node pairs must satisfy W <= T: `both` (space-filling curve), `v` (zigzag tracks along v: "
            "the constraint applies across them, between u-neighbours) or `u`. Unset, the grid follows the "
            "path strategy's families (a zigzag's tracks, both for the others); a value that contradicts "
            "the path is an error.",
            "both",
            choices=("both", "u", "v"),
        ),
        Option(
            "along_step",
            NUMBER,
            "One direction only: largest node spacing along the tracks (default: set by chord_tolerance).",
            unit="mm",
            gt=0,
        ),
        Option(
            "chord_tolerance",
            NUMBER,
            "One direction only: along a track the nodes are joined by straight moves; they are spaced so that "
            "a move deviates from the surface by at most this (on the initial grid; the path stage refines moves).",
            0.01,
            unit="mm",
            gt=0,
        ),
        Option("max_nodes", INTEGER, "Largest node count per direction (a guard).", 1025, ge=3),
    ]


def minimiser_options() -> list[Option]:
    return [
        Option(
            "boundary",
            STRING,
            "Boundary nodes: `equidistribute` (fixed, spaced along each side in proportion to the local strip "
            "width), `slide` (free to slide along the sides during the minimisation; corners fixed) or "
            "`uniform` (fixed, uniform in arc length).",
            "equidistribute",
            choices=("equidistribute", "slide", "uniform"),
        ),
        Option(
            "method",
            STRING,
            "Minimiser: `lbfgs` (numpy L-BFGS with a barrier line search, fastest), `lbfgs-b` (scipy) "
            "or `newton` (coloured per-node 2x2 Newton sweeps).",
            "lbfgs",
            choices=("lbfgs", "lbfgs-b", "newton"),
        ),
        Option("minimise_iterations", INTEGER, "Minimiser iterations per adaptation step.", 60, ge=1),
        Option("ftol", NUMBER, "Minimiser stop: relative decrease of the functional per iteration.", 1e-6, gt=0),
        Option(
            "metric",
            STRING,
            "Coordinates of the functional: `scaled` (parameters scaled to mm), `parametric` (raw u, v) or "
            "`surface` (adds the surface's first fundamental form).",
            "scaled",
            choices=("scaled", "parametric", "surface"),
        ),
    ]


def refinement_options(adapt_default: int, patience_default: int = 0) -> list[Option]:
    return [
        Option("adapt_iterations", INTEGER, "Adaptation steps before more tracks are inserted.", adapt_default, ge=1),
        Option(
            "patience",
            INTEGER,
            "Adaptation steps without progress (no new fewest violating pairs, no new smallest total excess "
            "sum (W - T)+) after which tracks are inserted before adapt_iterations is reached; 0: never early.",
            patience_default,
            ge=0,
        ),
        Option("refinements", INTEGER, "Largest number of track insertions (Eqs. 2-3).", 40, ge=0),
        Option(
            "alpha_rel",
            NUMBER,
            "Rate of release: the fraction of the lines Eqs. (2)-(3) ask for that is inserted at once.",
            0.5,
            gt=0,
            le=1,
        ),
        Option(
            "insert_sum",
            STRING,
            "Eqs. (2)-(3) sum `net` excess W - T along a line (the paper) or only its `positive` part.",
            "net",
            choices=("net", "positive"),
        ),
        Option(
            "initial_spacing",
            NUMBER,
            "Node spacing of the initial grid (default: the widest strip, the coarsest grid that could be "
            "feasible; the paper wants an initial grid that violates the constraint).",
            unit="mm",
            gt=0,
        ),
    ]


def validated(schema: Schema, request: GridRequest) -> dict[str, Any]:
    """The generator's options with defaults (keys set to None count as absent)."""
    table = {k: v for k, v in request.options.items() if v is not None}
    return schema.validate(table, source=request.source, section="grid")


# ------------------------------------------------------------------ domain
@dataclass
class Frame:
    """Affine map between parameters (u, v) and working coordinates (x, y)."""

    origin: FloatArray
    scale: FloatArray

    def to_work(self, uv: FloatArray) -> FloatArray:
        return (np.asarray(uv, float) - self.origin) * self.scale

    def to_uv(self, P: FloatArray) -> FloatArray:
        return np.asarray(P, float) / self.scale + self.origin


def surface_scales(surface, region) -> tuple[float, float]:
    """RMS ``|S_u|`` and ``|S_v|`` over a sample of the region (mm per unit)."""
    u0, v0, u1, v1 = region.bounds
    u, v = np.meshgrid(np.linspace(u0, u1, 17), np.linspace(v0, v1, 17), indexing="ij")
    inside = region.contains(u, v)
    if np.any(inside):
        u, v = u[inside], v[inside]
    d = surface.derivatives(u, v, order=1)
    su = float(np.sqrt(np.mean(np.einsum("...i,...i->...", d.Su, d.Su))))
    sv = float(np.sqrt(np.mean(np.einsum("...i,...i->...", d.Sv, d.Sv))))
    if not (su > 0 and sv > 0 and math.isfinite(su) and math.isfinite(sv)):
        raise InputError("the surface is degenerate over the region (zero or infinite |Su| or |Sv|)", field="surface")
    return su, sv


@dataclass
class Domain:
    """The region in working coordinates, ready for gridding."""

    request: GridRequest
    frame: Frame
    sides: list
    holes: list[FloatArray]
    outer: FloatArray
    # The grid options (validated, so every default comes from the option schema above).
    metric_kind: str
    hole_blocks: bool
    boundary_mode: str

    @property
    def slide(self) -> bool:
        return self.boundary_mode == "slide"

    @classmethod
    def build(cls, request: GridRequest, opts: dict[str, Any]) -> "Domain":
        region = request.region
        su, sv = surface_scales(request.surface, region)
        kind = opts["metric"]
        scale = np.array([su, sv]) if kind != "parametric" else np.full(2, math.sqrt(su * sv))
        u0, v0, _, _ = region.bounds
        frame = Frame(np.array([u0, v0]), scale)
        outer = frame.to_work(region.outer)
        holes = [frame.to_work(h) for h in region.keep_out]
        corners = opts.get("corners")
        try:
            sides = split_loop(outer, None if corners is None else frame.to_work(np.asarray(corners, float)))
        except ValueError as exc:
            field = "region.corners" if corners is not None else "region.outer"
            raise InputError(str(exc), source=request.source, field=field) from None
        return cls(
            request, frame, sides, holes, outer, kind, bool(opts["hole_blocks"]), opts["boundary"]
        )

    def uv(self, P: FloatArray) -> FloatArray:
        return self.frame.to_uv(P)

    def mask(self, P: FloatArray) -> NDArray[np.bool_]:
        m = hole_mask(P, self.holes, blocks=self.hole_blocks)
        return np.ones((P.shape[0] - 1, P.shape[1] - 1), bool) if m is None else m

    def inside(self, P: FloatArray) -> NDArray[np.bool_]:
        """Interior nodes inside the outer loop (holes are masked, not avoided)."""
        if not hasattr(self, "_outer_poly"):
            self._outer_poly = Polygon(self.outer).buffer(1e-9 * float(np.abs(self.outer).max() + 1.0))
            shapely.prepare(self._outer_poly)
        return shapely.intersects_xy(self._outer_poly, P[1:-1, 1:-1, 0], P[1:-1, 1:-1, 1])

    def boundary_params(self, shape: tuple[int, int]) -> list[FloatArray] | None:
        """Arc-length parameters of the boundary nodes of each side (None: uniform).

        ``equidistribute``: node ``k`` of a side with ``n`` nodes sits where
        the cumulative density ``∫ |dS/ds| / T ds`` reaches ``k / (n - 1)``
        of its total, ``T`` being the strip width for chords along the side:
        every boundary pair then has about the same ratio ``W / T``.
        """
        if self.boundary_mode != "equidistribute":
            return None
        if not hasattr(self, "_density"):
            self._density = [self._side_density(side) for side in self.sides]
        counts = (shape[0], shape[1], shape[0], shape[1])
        return [np.interp(np.linspace(0.0, cum[-1], n), cum, s) for (s, cum), n in zip(self._density, counts)]

    def _side_density(self, side, samples: int = 257) -> tuple[FloatArray, FloatArray]:
        s = np.linspace(0.0, side.length, samples)
        mid = 0.5 * (s[1:] + s[:-1])
        h = 1e-3 * side.length / samples
        a, b = self.uv(side.at(mid - h)), self.uv(side.at(mid + h))
        T = np.asarray(self.request.strip.spacing_limit(a, b), float)
        W = np.asarray(self.request.strip.chord(self.uv(side.at(s[:-1])), self.uv(side.at(s[1:]))), float)
        T = np.where(np.isfinite(T) & (T > 0), T, np.nanmin(T[T > 0]) if np.any(T > 0) else 1.0)
        return s, np.r_[0.0, np.cumsum(W / T)]

    def initial_grid(self, shape: tuple[int, int]) -> FloatArray:
        """Coons patch of the four sides, made convex and inside if it is not:
        a few hundred Winslow sweeps, else :func:`~.boundary.untangle`."""
        P, _ = coons(self.sides, shape, self.boundary_params(shape))
        if is_valid(P) and np.all(self.inside(P)):
            return P
        Q, _ = winslow_smooth(P, 300, until_valid=True, inside=self.inside)
        P = Q if is_valid(Q) else untangle(P)
        if not is_valid(P):
            raise InputError(
                "cannot make a convex grid between the four corners of the outer loop; "
                "choose other corners with region.corners",
                source=self.request.source,
                field="region.outer",
            )
        return P

    def base_metric(self, P: FloatArray) -> Metric | None:
        """The first fundamental form in working coordinates (``metric = "surface"``)."""
        if self.metric_kind != "surface":
            return None
        uv = self.uv(P)
        d = self.request.surface.derivatives(uv[..., 0], uv[..., 1], order=1)
        ku, kv = self.frame.scale
        E = np.einsum("...i,...i->...", d.Su, d.Su) / (ku * ku)
        F = np.einsum("...i,...i->...", d.Su, d.Sv) / (ku * kv)
        G = np.einsum("...i,...i->...", d.Sv, d.Sv) / (kv * kv)
        return Metric(E, F, G)


def line_lengths(surface, uv: FloatArray) -> tuple[float, float]:
    """Longest 3-D length of a xi-line and of an eta-line of a node array."""
    S = surface.point(uv[..., 0], uv[..., 1])
    lx = np.linalg.norm(np.diff(S, axis=0), axis=-1).sum(axis=0)
    ly = np.linalg.norm(np.diff(S, axis=1), axis=-1).sum(axis=1)
    return float(lx.max()), float(ly.max())


def widest_strip(strip, uv: FloatArray, active: NDArray[np.bool_]) -> float:
    """Largest ``T`` over the pairs of a sample grid: the widest strip there."""
    xi, eta = grid_pairs(uv, active, strip, "both")
    T = np.r_[xi.T[xi.active], eta.T[eta.active]]
    T = T[np.isfinite(T) & (T > 0)]
    if not T.size:
        raise InputError("the strip width is undefined everywhere on the region (the cutter gouges)", field="cutter")
    return float(T.max())


def coarsest(feasible: Callable[[int], bool], lo: int, hi: int) -> tuple[int, bool]:
    """Smallest ``n`` in ``[lo, hi]`` with ``feasible(n)``: bisection, then a
    walk down while ``n - 1`` is still feasible (the test is nearly monotone).

    Returns ``(n, found)``; ``(hi, False)`` when even ``hi`` fails.
    """
    lo = max(lo, 2)
    n = lo
    while not feasible(n):
        if n >= hi:
            return hi, False
        lo = n + 1
        n = min(hi, 2 * n)
    top = n
    while lo < top:
        mid = (lo + top) // 2
        if feasible(mid):
            top = mid
        else:
            lo = mid + 1
    while top > 2 and feasible(top - 1):
        top -= 1
    return top, True


def along_track_nodes(surface, make_uv: Callable[[int], FloatArray], axis: int, opts: dict[str, Any], lo: int = 3) -> int:
    """Node count along the tracks for one-direction grids.

    ``make_uv(n)`` gives the node array with ``n`` nodes along ``axis``.
    The coarsest count whose moves between neighbouring nodes on a track are
    at most ``along_step`` long (3-D chord), or, without ``along_step``,
    deviate from the surface by at most ``chord_tolerance`` (the sagitta at
    every move's midpoint).
    """
    hi = int(opts["max_nodes"])
    step = opts.get("along_step")
    tol = float(opts["chord_tolerance"])

    def ok(n: int) -> bool:
        uv = make_uv(n)
        a, b = (uv[:-1], uv[1:]) if axis == 0 else (uv[:, :-1], uv[:, 1:])
        Sa, Sb = surface.point(a[..., 0], a[..., 1]), surface.point(b[..., 0], b[..., 1])
        if step:
            return bool(np.linalg.norm(Sb - Sa, axis=-1).max() <= step)
        mid = surface.point(0.5 * (a[..., 0] + b[..., 0]), 0.5 * (a[..., 1] + b[..., 1]))
        return bool(np.linalg.norm(mid - 0.5 * (Sa + Sb), axis=-1).max() <= tol)

    n, _ = coarsest(ok, lo, hi)
    return n


def to_grid(domain: Domain, P: FloatArray, mask: NDArray[np.bool_]) -> Grid:
    uv = domain.uv(P)
    return Grid(uv[..., 0].copy(), uv[..., 1].copy(), None if mask.all() else mask.copy())


# ---------------------------------------------------- refine-and-adapt loop
@dataclass
class LoopState:
    """What an adaptive generator carries from step to step."""

    P: FloatArray
    fields: dict[str, FloatArray] = field(default_factory=dict)  # per-node fields resampled on insertion
    layout: Layout | None = None


class AdaptiveLoop:
    """§2.6: adapt the grid, insert tracks where adaptation is not enough, repeat.

    A generator supplies ``adapt(state, pairs, domain, mask)``, one
    adaptation step (update the control, minimise; returns the minimiser
    iterations), and the per-node fields to carry. ``static``: the control
    does not learn (it is a function of position), so a stage ends as soon
    as a step no longer reduces the number of violating pairs.
    """

    def __init__(
        self,
        request: GridRequest,
        opts: dict[str, Any],
        adapt,
        initial_fields: Callable[[tuple[int, int]], dict],
        *,
        static: bool = False,
    ):
        self.static = static
        self.request = request
        self.opts = opts
        self.adapt = adapt
        self.initial_fields = initial_fields
        self.families = FAMILY_OF_DIRECTION[opts["direction"]]

    def initial_shape(self, domain: Domain) -> tuple[int, int]:
        if self.request.shape is not None:
            return tuple(int(n) for n in self.request.shape)  # type: ignore[return-value]
        sample = domain.initial_grid((33, 33))
        uv = domain.uv(sample)
        lx, ly = line_lengths(self.request.surface, uv)
        spacing = self.opts.get("initial_spacing") or widest_strip(self.request.strip, uv, domain.mask(sample))
        hi = int(self.opts["max_nodes"])
        nx = min(hi, max(3, math.ceil(lx / spacing) + 1))
        ny = min(hi, max(3, math.ceil(ly / spacing) + 1))
        if self.families != "both":

            def make(n: int) -> FloatArray:
                shape = (nx, n) if self.families == "xi" else (n, ny)
                return domain.uv(domain.initial_grid(shape))

            along = along_track_nodes(self.request.surface, make, 1 if self.families == "xi" else 0, self.opts)
            nx, ny = (nx, along) if self.families == "xi" else (along, ny)
        return nx, ny

    def run(self, domain: Domain) -> Grid:
        request, opts = self.request, self.opts
        start = time.perf_counter()
        shape = self.initial_shape(domain)
        state = LoopState(domain.initial_grid(shape), self.initial_fields(shape), Layout(shape, domain.sides, slide=domain.slide))
        fixed_count = request.shape is not None
        budget_adapt = int(opts["adapt_iterations"])
        budget_refine = 0 if fixed_count else int(opts["refinements"])
        total = budget_adapt * (budget_refine + 1)
        stages = 0
        insertions: list[list[int]] = []
        self._counts = {"steps": 0, "minimiser": 0, "total": total}
        for stage in range(budget_refine + 1):
            stages = stage + 1
            pairs, feasible = self._adapt_stage(state, domain, budget_adapt)
            if feasible or stage == budget_refine:
                break
            state = self._insert(state, pairs, domain)
            insertions.append([int(n) for n in state.P.shape[:2]])
        steps, minimiser_iterations = self._counts["steps"], self._counts["minimiser"]
        request.progress(total, total, "done" if feasible else "iteration budget exhausted")
        mask = domain.mask(state.P)
        grid = to_grid(domain, state.P, mask)
        elapsed = time.perf_counter() - start
        extra: dict[str, Any] = {
            "refinement_stages": stages,
            "minimiser_iterations": minimiser_iterations,
            "insertions": insertions,
        }
        for name, values in state.fields.items():
            extra[f"max_{name}"] = float(np.max(values)) if values.size else 0.0
        if not feasible:
            extra["warning"] = (
                "the scallop constraint W <= T is not met everywhere after the iteration budget; "
                "see worst_violations (raise adapt_iterations/refinements or give a finer shape)"
            )
        # The last check evaluated exactly this grid: reuse its pairs.
        grid.info["report"] = grid_report(
            grid, request.strip, elapsed, families=self.families, iterations=steps, pairs=pairs, extra=extra
        )
        request.progress(total, total, summary_line(grid.info["report"]))
        return grid

    def _adapt_stage(self, state: LoopState, domain: Domain, budget: int) -> tuple[tuple[PairField, PairField], bool]:
        """Adaptation steps on one node count until the grid is feasible, the
        budget ends, or the steps stop making progress.

        Progress is a new lowest number of violating pairs or a new lowest
        total excess ``sum (W - T)_+`` (by more than 0.1 %). After
        ``patience`` steps without it the stage ends early: the control and
        the minimiser have settled, and more steps on this node count only
        repeat the same grid, so tracks are inserted at once. A static
        control ends at the first step without fewer violating pairs.
        Returns the pairs of the last grid evaluated and whether it is feasible.
        """
        request, counts = self.request, self._counts
        patience = int(self.opts.get("patience") or 0)
        best_bad, best_excess, idle = None, None, 0
        for it in range(budget + 1):
            mask = domain.mask(state.P)
            pairs = grid_pairs(domain.uv(state.P), mask, request.strip, self.families)
            bad = int(pairs[0].violated().sum() + pairs[1].violated().sum())
            request.progress(
                min(counts["steps"], counts["total"]), counts["total"],
                f"{state.P.shape[0]}x{state.P.shape[1]} nodes, {bad} violating pairs",
            )
            if bad == 0:
                return pairs, True
            excess = _positive_excess(pairs)
            if it == budget or (self.static and best_bad is not None and bad >= best_bad):
                break
            if best_bad is None or bad < best_bad or excess < best_excess * (1.0 - 1e-3):
                idle = 0
            else:
                idle += 1
                if patience and idle >= patience:
                    break
            best_bad = bad if best_bad is None else min(best_bad, bad)
            best_excess = excess if best_excess is None else min(best_excess, excess)
            counts["minimiser"] += self.adapt(state, pairs, domain, mask)
            counts["steps"] += 1
        return pairs, False

    def _insert(self, state: LoopState, pairs: tuple[PairField, PairField], domain: Domain) -> LoopState:
        opts = self.opts
        xi, eta = pairs
        T_all = np.r_[xi.T[xi.active], eta.T[eta.active]]
        T_all = T_all[np.isfinite(T_all)]
        divisor = float(T_all.max()) if T_all.size else float(np.nanmax(np.r_[xi.W[xi.active], eta.W[eta.active]]))
        positive = opts["insert_sum"] == "positive"
        add_x = released(lines_to_add(xi, 0, divisor, positive=positive), opts["alpha_rel"])
        add_y = released(lines_to_add(eta, 1, divisor, positive=positive), opts["alpha_rel"])
        hi = int(opts["max_nodes"])
        nx, ny = state.P.shape[:2]
        shape = (min(hi, nx + add_x), min(hi, ny + add_y))
        if shape == (nx, ny):
            return state
        layout = Layout(shape, domain.sides, slide=domain.slide)
        P = resample_grid(state.P, shape, layout, state.layout)
        params = domain.boundary_params(shape)
        if params is not None:
            for s, t in zip(layout.boundary, params):
                P[s.index] = s.side.at(t[1:-1])
        if not is_valid(P):
            P = untangle(P)
        if not is_valid(P):
            P = domain.initial_grid(shape)
        fields = {k: resample_index(v, shape) for k, v in state.fields.items()}
        return LoopState(P, fields, layout)


def _positive_excess(pairs: tuple[PairField, PairField]) -> float:
    """``sum (W - T)_+`` over the active pairs of both families."""
    total = 0.0
    for field_ in pairs:
        with np.errstate(invalid="ignore"):
            total += float(np.where(field_.active & (field_.W > field_.T), field_.W - field_.T, 0.0).sum())
    return total


def narrow_direction(domain: Domain, P: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """At every node: the unit direction ``d`` (working coordinates) along
    which neighbouring tracks must be closest, and the strip widths for
    chords along ``d`` (``T_narrow``) and across it (``T_wide``).

    The candidates are the two principal directions of the surface (the
    extremes of the normal curvature, hence of the strip width for the
    cutters of docs/algorithms.md#machining-strip); ``T`` is asked of the strip model for a
    short chord along each, and the narrower one wins. (For a flat end on a
    concave flank it is the direction of *least* curvature: the lead angle
    the concave curvature forces narrows the strip across a feed along it.)
    """
    uv = domain.uv(P)
    geom = domain.request.surface.fundamental_forms(uv[..., 0], uv[..., 1])
    _, _, d1, _ = geom.principal()
    du, dv = geom.tangent_to_parameters(d1)
    ku, kv = domain.frame.scale
    x, y = du * ku, dv * kv
    norm = np.hypot(x, y)
    norm = np.where(norm > 0, norm, 1.0)
    x, y = x / norm, y / norm
    # Short chords (0.01 mm in working units) centred on the node: T is the
    # width at the chord midpoint for the feed across it.
    h = 0.005
    first = np.stack([x / ku, y / kv], -1) * h
    second = np.stack([-y / ku, x / kv], -1) * h
    strip = domain.request.strip
    # Both chords in one strip call (a call has a fixed cost of its own beside its cost per point).
    both = strip.spacing_limit(np.stack([uv - first, uv - second]), np.stack([uv + first, uv + second]))
    T1, T2 = np.broadcast_to(np.asarray(both, float), (2,) + uv.shape[:-1])  # (a test model may give one number)
    # Where the strip is undefined (no gouge-free orientation) nothing can be
    # adapted: treat it as isotropic with the widest width seen.
    finite = np.r_[T1[np.isfinite(T1)], T2[np.isfinite(T2)]]
    fill = float(finite.max()) if finite.size else 1.0
    bad = ~(np.isfinite(T1) & np.isfinite(T2) & (T1 > 0) & (T2 > 0))
    T1, T2 = np.where(bad, fill, T1), np.where(bad, fill, T2)
    swap = T2 < T1
    dx, dy = np.where(swap, -y, x), np.where(swap, x, y)
    return dx, dy, np.minimum(T1, T2), np.maximum(T1, T2)
