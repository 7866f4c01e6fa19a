"""The grid generators on the paper's Example 1 (real strip model) and on random regions."""

from __future__ import annotations

import numpy as np
import shapely
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _surfaces import Example1, Plane
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import GridRequest
from csfc_core.contracts.model import Cutter, Grid
from csfc_core.contracts.region import Region
from csfc_core.contracts.registry import Registry
from csfc_core.stages.strip import ScallopStrip
from csfc_cutters.flat import FlatCutter
from csfc_grids import harmonic as harmonic_module
from csfc_grids.boundary import block_expand
from csfc_grids.control import grid_pairs
from csfc_grids.functional import corner_jacobians
from csfc_grids.harmonic import HarmonicGrid
from csfc_grids.iso import IsoParametricGrid, cell_mask
from csfc_grids.report import grid_report
from csfc_grids.winslow import WinslowGrid

SURFACE = Example1()
STRIP = ScallopStrip(SURFACE, FlatCutter(Cutter("flat", 3.0)), 0.1, lead_deg=1.0)
SQUARE = Region.whole_domain(SURFACE.domain)


def request(options=None, *, region=SQUARE, shape=None, strip=STRIP, surface=SURFACE, progress=None):
    kw = {} if progress is None else {"progress": progress}
    return GridRequest(surface=surface, region=region, strip=strip, options=dict(options or {}), shape=shape, **kw)


def all_pairs_ok(grid: Grid, strip) -> bool:
    """W <= T on every active node pair, recomputed from the strip model directly."""
    P = grid.nodes()
    A = grid.active
    ok = True
    for a, b, act in (
        (P[:-1, :], P[1:, :], np.pad(A, ((0, 0), (0, 1))) | np.pad(A, ((0, 0), (1, 0)))),
        (P[:, :-1], P[:, 1:], np.pad(A, ((0, 1), (0, 0))) | np.pad(A, ((1, 0), (0, 0)))),
    ):
        W = strip.chord(a[act], b[act])
        T = strip.spacing_limit(a[act], b[act])
        ok &= bool(np.all(W <= T))
    return ok


def active_nodes(grid: Grid) -> np.ndarray:
    out = np.zeros(grid.node_shape, bool)
    A = grid.active
    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
        out[di : di + A.shape[0], dj : dj + A.shape[1]] |= A
    return out


class WidthField:
    """A fake strip with a closed-form width: ``T = base / (1 + bumps(midpoint))``."""

    def __init__(self, surface, base=6.0, bumps=()):
        self.surface, self.base, self.bumps = surface, base, bumps

    def chord(self, a, b):
        a, b = np.asarray(a), np.asarray(b)
        return np.linalg.norm(self.surface.point(a[..., 0], a[..., 1]) - self.surface.point(b[..., 0], b[..., 1]), axis=-1)

    def spacing_limit(self, a, b):
        m = 0.5 * (np.asarray(a) + np.asarray(b))
        extra = sum(h * np.exp(-((m[..., 0] - x) ** 2 + (m[..., 1] - y) ** 2) / (2 * s * s)) for h, x, y, s in self.bumps)
        return self.base / (1.0 + extra)


# ----------------------------------------------------------------- plugins
def test_the_three_generators_are_registered_with_documented_options():
    registry = Registry.from_entry_points()
    for name, cls in (("iso-parametric", IsoParametricGrid), ("winslow", WinslowGrid), ("harmonic", HarmonicGrid)):
        assert registry.load("grid", name) is cls
        for option in cls.options.options:
            assert option.doc.strip(), (name, option.name)
        assert "corners" in cls.options.names()  # the pipeline passes [region] corners to every generator


def test_bad_options_name_the_field():
    with pytest.raises(InputError, match="grid.lambda_plus: must be > 0"):
        HarmonicGrid().generate(request({"lambda_plus": -1.0}))
    with pytest.raises(InputError, match="did you mean 'direction'"):
        IsoParametricGrid().generate(request({"directoin": "u"}))


# --------------------------------------------------------------------- iso
def violates(shape, family):
    u = np.linspace(0, 1, shape[0])
    v = np.linspace(0, 1, shape[1])
    uv = np.stack(np.meshgrid(u, v, indexing="ij"), -1)
    xi, eta = grid_pairs(uv, cell_mask(uv, SQUARE), STRIP, family)
    return bool(np.any(xi.violated()) or np.any(eta.violated()))


def test_iso_parametric_is_the_coarsest_feasible_uniform_grid():
    grid = IsoParametricGrid().generate(request())
    nx, ny = grid.node_shape
    report = grid.info["report"]
    assert report["feasible"] and report["worst_ratio"] <= 1.0 and all_pairs_ok(grid, STRIP)
    assert violates((nx - 1, ny), "both") and violates((nx, ny - 1), "both")
    assert np.allclose(grid.U[:, 0], np.linspace(0, 1, nx)) and grid.mask is None


def test_iso_parametric_zigzag_constrains_only_across_the_tracks():
    opts = {"direction": "v", "chord_tolerance": 0.05}
    grid = IsoParametricGrid().generate(request(opts))
    nx, ny = grid.node_shape
    assert grid.info["report"]["families"] == "xi" and grid.info["report"]["feasible"]
    assert violates((nx - 1, ny), "xi")
    both = IsoParametricGrid().generate(request()).node_shape
    assert nx == both[0]  # across the tracks: the same count as for "both"
    # Along the tracks: straight moves within the chord tolerance, and one node fewer is not.
    def sagitta(n):
        v = np.linspace(0, 1, n)
        U, V = np.meshgrid(np.linspace(0, 1, nx), v, indexing="ij")
        mid = SURFACE.point(U[:, :-1], 0.5 * (V[:, :-1] + V[:, 1:]))
        chord_mid = 0.5 * (SURFACE.point(U[:, :-1], V[:, :-1]) + SURFACE.point(U[:, 1:], V[:, 1:]))
        return float(np.linalg.norm(mid - chord_mid, axis=-1).max())

    assert sagitta(ny) <= 0.05 < sagitta(ny - 1)
    stepped = IsoParametricGrid().generate(request({"direction": "v", "along_step": 2.0}))
    n = stepped.node_shape[1]
    moves = lambda g: np.linalg.norm(np.diff(SURFACE.point(g.U, g.V), axis=1), axis=-1).max()  # noqa: E731
    assert moves(stepped) <= 2.0 < moves(Grid.uniform((0, 1), (0, 1), (stepped.node_shape[0], n - 1)))


# ---------------------------------------------------------------- adaptive
@pytest.fixture(scope="module")
def harmonic_example1():
    return HarmonicGrid().generate(request())


def test_harmonic_grid_meets_the_scallop_constraint_on_example1(harmonic_example1):
    grid = harmonic_example1
    report = grid.info["report"]
    assert report["feasible"] and report["violating_pairs"] == 0 and report["worst_ratio"] <= 1.0
    assert all_pairs_ok(grid, STRIP)
    assert report["folded_cells"] == 0 and np.all(grid.corner_jacobians() > 0)
    iso = IsoParametricGrid().generate(request()).info["report"]["nodes"]
    assert report["nodes"] < 0.75 * iso  # the point of the paper: fewer CC points than iso-parametric
    for key in ("nodes", "cells", "min_jacobian", "max_jacobian", "iterations", "time_s", "worst_violations"):
        assert key in report


def test_harmonic_grid_conforms_to_the_square(harmonic_example1):
    grid = harmonic_example1
    for edge in (grid.U[0], grid.U[-1]):
        assert np.allclose(edge, edge[0])
    for edge in (grid.V[:, 0], grid.V[:, -1]):
        assert np.allclose(edge, edge[0])


def test_winslow_grid_meets_the_constraint_with_fewer_nodes_than_iso():
    grid = WinslowGrid().generate(request())
    report = grid.info["report"]
    assert report["feasible"] and all_pairs_ok(grid, STRIP) and np.all(grid.corner_jacobians() > 0)
    assert report["nodes"] < IsoParametricGrid().generate(request()).info["report"]["nodes"]


def test_fixed_shape_and_an_honest_report_when_the_budget_ends():
    grid = HarmonicGrid().generate(request({"adapt_iterations": 2}, shape=(9, 8)))
    report = grid.info["report"]
    assert grid.node_shape == (9, 8) and report["node_shape"] == [9, 8]
    assert not report["feasible"] and "warning" in report
    worst = report["worst_violations"]
    assert worst and all(w["ratio"] > 1 and w["W_mm"] > w["T_mm"] for w in worst)
    assert [w["ratio"] for w in worst] == sorted((w["ratio"] for w in worst), reverse=True)
    xi, eta = grid_pairs(grid.nodes(), grid.active, STRIP)
    assert report["violating_pairs"] == int(xi.violated().sum() + eta.violated().sum())
    assert report["worst_ratio"] == pytest.approx(max(np.nanmax(xi.ratio), np.nanmax(eta.ratio)))
    i, j = worst[0]["nodes"][0]
    assert np.allclose(worst[0]["uv"], 0.5 * (grid.nodes()[i, j] + grid.nodes()[tuple(worst[0]["nodes"][1])]))


@pytest.mark.parametrize("generator", [IsoParametricGrid, WinslowGrid, HarmonicGrid])
def test_region_with_a_hole(generator):
    th = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    hole = np.stack([0.62 + 0.1 * np.cos(th), 0.35 + 0.08 * np.sin(th)], -1)
    region = Region([[0.05, 0.0], [1.0, 0.05], [0.95, 1.0], [0.0, 0.9]], [hole])
    shape = None if generator is IsoParametricGrid else (24, 22)
    options = {} if generator is IsoParametricGrid else {"adapt_iterations": 3}
    grid = generator().generate(request(options, region=region, shape=shape))
    # Cells partly in the hole stay active (the paths keep their CC points off it);
    # a 2x2 block wholly inside the hole is masked.
    P = grid.nodes()
    quads = shapely.polygons(np.stack([P[:-1, :-1], P[1:, :-1], P[1:, 1:], P[:-1, 1:]], axis=-2))
    inside = shapely.covers(shapely.Polygon(hole), quads)
    assert np.all(grid.active[~inside & region.contains(*grid.cell_centres().transpose(2, 0, 1))])
    assert not np.any(grid.active & ~block_expand(~inside))
    assert grid.mask is not None and np.array_equal(block_expand(~grid.mask), ~grid.mask)
    assert np.all(grid.corner_jacobians()[:, grid.active] > 0)
    assert grid.info["report"]["folded_cells"] == 0


def test_given_corners_become_the_grid_corners():
    loop = [[0.1, 0.05], [0.5, 0.0], [1.0, 0.1], [0.9, 1.0], [0.1, 0.9]]
    given = [[0.51, 0.01], [0.99, 0.1], [0.9, 0.98], [0.1, 0.9]]  # snapped to the nearest vertices
    grid = HarmonicGrid().generate(request({"corners": given, "adapt_iterations": 1}, region=Region(loop), shape=(7, 7)))
    corners = [[grid.U[i, j], grid.V[i, j]] for i, j in ((0, 0), (-1, 0), (-1, -1), (0, -1))]
    assert np.allclose(corners, [[0.5, 0.0], [1.0, 0.1], [0.9, 1.0], [0.1, 0.9]])
    assert np.all(grid.corner_jacobians() > 0)


def test_progress_is_reported():
    calls = []
    WinslowGrid().generate(request(progress=lambda done, total, message: calls.append((done, total, message))))
    assert calls and all(0 <= d <= t for d, t, _ in calls)
    assert calls[-1][0] == calls[-1][1] and "nodes" in calls[-1][2]


@st.composite
def regions(draw):
    """Perturbed quadrilaterals with smoothly bulging sides in the unit square."""
    c = np.array([[0.1, 0.1], [0.9, 0.1], [0.9, 0.9], [0.1, 0.9]])
    c += np.array(draw(st.lists(st.floats(-0.08, 0.08), min_size=8, max_size=8))).reshape(4, 2)
    bulge = draw(st.lists(st.floats(-0.1, 0.1), min_size=4, max_size=4))
    pts = []
    for k in range(4):
        a, b = c[k], c[(k + 1) % 4]
        normal = np.array([b[1] - a[1], a[0] - b[0]])
        for s in np.linspace(0, 1, 7)[:-1]:
            pts.append(a + s * (b - a) + bulge[k] * np.sin(np.pi * s) * normal)
    return Region(np.array(pts))


@settings(max_examples=12, deadline=None)
@given(
    regions(),
    st.lists(st.tuples(st.floats(0.5, 3.0), st.floats(0.2, 0.8), st.floats(0.2, 0.8), st.floats(0.05, 0.3)), min_size=1, max_size=3),
    st.sampled_from(["aligned", "paper"]),
)
def test_no_cell_folds_after_any_adaptation_step(region, bumps, control):
    steps = []
    original = harmonic_module.adapt_harmonic

    def checked(state, pairs, domain, opts):
        iterations = original(state, pairs, domain, opts)
        steps.append(float(corner_jacobians(state.P).min()))
        return iterations

    harmonic_module.adapt_harmonic = checked  # the generator looks the step up at call time
    try:
        strip = WidthField(SURFACE, 6.0, bumps)
        opts = {"control": control, "adapt_iterations": 4, "refinements": 2, "volume_scale": 0.5}
        grid = HarmonicGrid().generate(request(opts, region=region, strip=strip))
    finally:
        harmonic_module.adapt_harmonic = original
    assert min(steps, default=1.0) > 0
    assert np.all(grid.corner_jacobians() > 0)


# ------------------------------------------------------------------ report
def test_report_closed_form_on_a_plane():
    plane = Plane(a=100.0, b=80.0, c=0.0, d=0.0)  # x = 100 u, y = 80 v, flat
    grid = Grid.uniform((0, 1), (0, 1), (11, 5))  # spacings 10 mm and 20 mm
    strip = WidthField(plane, 15.0)
    report = grid_report(grid, strip, 0.25)
    assert report["nodes"] == 55 and report["cells"] == 40
    assert report["worst_ratio"] == pytest.approx(20.0 / 15.0)
    assert report["violating_pairs"] == 11 * 4  # every eta-pair, no xi-pair
    assert report["min_jacobian"] == pytest.approx(0.1 * 0.25) and report["max_jacobian"] == pytest.approx(0.025)
    assert report["worst_violations"][0]["family"] == "eta" and report["time_s"] == 0.25
    assert grid_report(grid, strip, 0.0, families="xi")["violating_pairs"] == 0


def test_iso_never_settles_on_a_grid_without_cells():
    """A curved region with a hole: the chosen grid has active cells and satisfies W <= T
    (a trial grid without active cells must never count as feasible)."""
    from csfc_cutters.flat import FlatCutter

    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    disc = np.column_stack([0.5 + 0.3 * np.cos(t), 0.5 + 0.3 * np.sin(t)])
    hole = np.column_stack([0.5 + 0.08 * np.cos(t), 0.5 + 0.08 * np.sin(t)])
    surface = Plane()
    region = Region(disc, [hole], domain=surface.domain)
    strip = ScallopStrip(surface, FlatCutter(Cutter("flat", 3.0)), 0.5, lead_deg=5.0)
    generator = Registry.from_entry_points().load("grid", "iso-parametric")()
    grid = generator.generate(GridRequest(surface, region, strip, {}))
    assert grid.active.sum() > 10
    assert grid.info["report"]["violating_pairs"] == 0
