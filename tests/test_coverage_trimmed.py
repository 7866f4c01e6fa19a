"""Issue 12's test matrix: trimmed regions with islands on a plane, a cylinder and a saddle.

A 40 x 40 mm patch of each surface, trimmed by a curved outer loop, with (a) one round island
inside an ellipse, or (b) a round island and a square one (sharp corners, turned by 30 degrees)
inside a three-lobed blob; h = 0.2 mm, flat and ball ends r = 3 mm. Every cell must pass its
verdict: no judged sample (0.5 mm or more inside the region) uncut, the judged max scallop within
1.1 h, no sample of an island machined. The full matrix (every grid x every strategy, both
cutters) is ``benchmarks/coverage.py --matrix``; this file runs a slice of it that CI affords:
each surface x job x strategy on the iso-parametric grid with one cutter (flat and ball
alternating), and the harmonic and winslow grids on the saddle (zigzag and csfc).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.pipeline import run_job

SIZE = 40.0  # mm: x = SIZE u, y = SIZE v, so a loop round in (u, v) is round on the plane

#: z over the patch. The cylinder (radius 40 mm, axis along y) is concave towards the tool; the
#: saddle (principal radii 25 mm at its centre, concave along x, convex along y) is gentle
#: enough for a flat end r = 3 mm tilted by the gouge-free orientation.
SURFACES = {
    "plane": "0*u",
    "cylinder": "-sqrt(1600 - (40*u - 20)**2)",
    "saddle": "0.02*((40*u - 20)**2 - (40*v - 20)**2)",
}

TEMPLATE = """\
[surface]
kind = "expression"
x = "{size}*u"
y = "{size}*v"
z = "{z}"
u = [0.0, 1.0]
v = [0.0, 1.0]

[region]
outer = {outer}
holes = [{holes}]

[cutter]
kind = "{cutter}"
radius = 3.0

[tolerance]
scallop = {scallop}

[grid]
generator = "{grid}"

[path]
strategy = "{strategy}"
"""


def _loop(cx: float, cy: float, r: float, n: int, lobe: float = 0.0, ry: float | None = None) -> list:
    """A closed loop in (u, v): an ellipse (radii r, ry), with three lobes of depth ``lobe``."""
    ry = r if ry is None else ry
    pts = []
    for k in range(n):
        t = 2 * math.pi * k / n
        bump = lobe * math.cos(3 * t)
        pts.append([cx + (r + bump) * math.cos(t), cy + (ry + bump) * math.sin(t)])
    return pts


def _square(cx: float, cy: float, r: float, turn: float = math.radians(30)) -> list:
    return [[cx + r * math.cos(turn + k * math.pi / 2), cy + r * math.sin(turn + k * math.pi / 2)] for k in range(4)]


#: job: (outer loop, islands). Gaps (measured on the plane): (a) island to outer loop 8.8 mm;
#: (b) round island to outer 7.6 mm, square to outer 7.1 mm, island to island 8.4 mm, so a
#: tool of diameter 6 mm fits everywhere between the loops.
REGIONS = {
    "one-round": (_loop(0.5, 0.5, 0.46, 48, ry=0.4), [_loop(0.56, 0.45, 0.12, 24)]),
    "two-sharp": (_loop(0.5, 0.5, 0.45, 64, lobe=0.03, ry=0.43), [_loop(0.34, 0.58, 0.065, 24), _square(0.65, 0.43, 0.09)]),
}

GRIDS = ["iso-parametric", "harmonic", "winslow"]
STRATEGIES = ["zigzag", "csfc", "adaptive-sfc", "spiral", "hilbert", "iso-scallop"]
CUTTERS = ["flat", "ball"]


def _points(loop: list) -> str:
    return "[" + ", ".join(f"[{u:.5f}, {v:.5f}]" for u, v in loop) + "]"


def job_text(surface: str, region: str, cutter: str, grid: str = "iso-parametric", strategy: str = "zigzag",
             scallop: float = 0.2) -> str:
    outer, islands = REGIONS[region]
    return TEMPLATE.format(
        size=SIZE, z=SURFACES[surface], outer=_points(outer), holes=", ".join(_points(i) for i in islands),
        cutter=cutter, grid=grid, strategy=strategy, scallop=f"{scallop:g}",
    )


def verified(text: str) -> dict:
    """Run the job through every stage, verification and verdict included."""
    registry = default_registry()
    job = load_job_text(text, source="trimmed.toml", base_dir=Path("."), registry=registry)
    return run_job(job, registry, plots=False).report


def _slice() -> list[tuple[str, str, str, str, str]]:
    """(surface, region, cutter, grid, strategy) cells that CI runs.

    On the iso-parametric grid every surface x strategy, the cutter alternating from strategy to
    strategy (and starting on the other one from surface to surface) and the region every two
    strategies, so each surface meets both regions and both cutters and each strategy both
    cutters; then the adapted grids on the saddle with two islands: harmonic zigzag (flat) and
    winslow csfc (ball). 20 cells: 115 s (99 s user CPU) on a loaded 2-core machine; the rest of
    the matrix is the benchmark's.
    """
    cells = []
    for i, surface in enumerate(SURFACES):
        for j, strategy in enumerate(STRATEGIES):
            region = list(REGIONS)[(i + j // 2) % 2]
            cells.append((surface, region, CUTTERS[(i + j) % 2], "iso-parametric", strategy))
    cells.append(("saddle", "two-sharp", "flat", "harmonic", "zigzag"))
    cells.append(("saddle", "two-sharp", "ball", "winslow", "csfc"))
    return cells


#: Cells measured to fail (python benchmarks/coverage.py --matrix), with the verdict's reasons.
#: They stay strict: a cell that starts passing must lose its mark.
FAILING: dict[tuple[str, str, str, str, str], str] = {}


def _params():
    for cell in _slice():
        marks = [pytest.mark.xfail(strict=True, reason=FAILING[cell])] if cell in FAILING else []
        yield pytest.param(*cell, marks=marks, id="-".join(cell))


@pytest.mark.parametrize("surface, region, cutter, grid, strategy", list(_params()))
def test_trimmed_region_with_islands_passes_its_verdict(surface, region, cutter, grid, strategy):
    report = verified(job_text(surface, region, cutter, grid, strategy))
    v, h = report["verification"], report["verification"]["scallop_tolerance_mm"]
    assert v["edge_margin_mm"] == 0.5
    assert v["holes"]["machined_samples"] == 0, v["holes"]
    assert v["judged"]["uncut_samples"] == 0, v["judged"]
    assert v["judged"]["max_scallop_mm"] <= 1.1 * h, v["judged"]
    assert report["verdict"]["status"] == "pass", report["verdict"]["reasons"]


#: Cells run at h = 0.05 mm too. The flat end on the saddle, where the footprint round an island
#: changes most along the loop (the passes round a hole lean further there, see
#: ``csfc_paths.hole_rings``): before they did, the first two left 3.9 h and 2.9 h beside the
#: islands and finished 3 and 10 island samples. The third left 1.29 h, and the zigzag on the
#: cylinder 1.44 h, on the inside of a track's turn, where the trailing footprint swings away and
#: the rest passes counted the strips as finished up to the vertex (``csfc_paths.strip_cover``).
FINE = [("saddle", "two-sharp", "flat", "harmonic", "csfc"), ("saddle", "one-round", "flat", "iso-parametric", "zigzag"),
        ("saddle", "one-round", "flat", "iso-parametric", "iso-scallop"),
        ("cylinder", "two-sharp", "flat", "iso-parametric", "zigzag")]


@pytest.mark.parametrize("surface, region, cutter, grid, strategy", FINE, ids=["-".join(c) for c in FINE])
def test_a_fine_tolerance_cell_passes_its_verdict(surface, region, cutter, grid, strategy):
    report = verified(job_text(surface, region, cutter, grid, strategy, scallop=0.05))
    v = report["verification"]
    assert v["scallop_tolerance_mm"] == 0.05
    assert v["holes"]["machined_samples"] == 0, v["holes"]
    assert v["judged"]["uncut_samples"] == 0, v["judged"]
    assert v["judged"]["max_scallop_mm"] <= 1.1 * 0.05, v["judged"]
    assert report["verdict"]["status"] == "pass", report["verdict"]["reasons"]
    assert report["path"]["contour_lead_deg"] > report["orientation"]["lead_deg"]["mean"]  # the passes round the islands lean further


def test_the_slice_covers_every_surface_region_cutter_and_strategy():
    cells = _slice()
    for surface in SURFACES:
        mine = [c for c in cells if c[0] == surface and c[3] == "iso-parametric"]
        assert {c[4] for c in mine} == set(STRATEGIES)
        assert {c[1] for c in mine} == set(REGIONS) and {c[2] for c in mine} == set(CUTTERS)
    for strategy in STRATEGIES:
        assert {c[2] for c in cells if c[4] == strategy} == set(CUTTERS)
    assert {c[3] for c in cells} == set(GRIDS)
    assert set(FAILING) <= set(cells)  # every mark belongs to a cell that runs


def test_the_islands_lie_inside_the_outer_loop_with_room_for_the_tool():
    """Every gap between loops is wider than the tool's 6 mm diameter (on the plane, x = 40 u)."""
    from shapely.geometry import Polygon

    for outer, islands in REGIONS.values():
        shell = Polygon([(SIZE * u, SIZE * v) for u, v in outer])
        holes = [Polygon([(SIZE * u, SIZE * v) for u, v in i]) for i in islands]
        assert shell.is_valid and all(shell.contains(h) for h in holes)
        assert min(shell.exterior.distance(h) for h in holes) > 7.0
        assert all(a.distance(b) > 7.0 for k, a in enumerate(holes) for b in holes[k + 1 :])
