"""Path-strategy benchmarks: cover-and-merge scaling, Hilbert generation, turns per metre.

Run ``python benchmarks/paths.py [--repeat R] [--quick]``; prints JSON with

* ``cover_and_merge``: the whole cover-and-merge (cover, dual graph, MST,
  merges, traversal) on 10^4, 10^5 and 10^6 cells of the paper's Example 1
  surface, against scipy's ``minimum_spanning_tree`` alone on the same dual
  graph in the same run (best of R runs each);
* ``hilbert_order_10``: the 1024 x 1024 Hilbert order, ours against the
  ``hilbertcurve`` package, and whether they agree;
* ``example1``: every strategy on an iso-parametric 60 x 60 cell grid of
  Example 1 (flat end r = 3 mm, scallop 0.1 mm, lead 1 deg, chord tolerance
  0.01 mm): cutting length, turns (> 30 deg) per metre, retracts, points.
  It uses ``csfc_core.stages.strip.ScallopStrip`` when available, else a fake strip
  of constant width (the JSON says which).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from typing import Any, Callable

import numpy as np
from scipy.sparse.csgraph import minimum_spanning_tree

from csfc_core.contracts.geometry import Derivatives, Surface
from csfc_core.contracts.interfaces import PathRequest
from csfc_core.contracts.model import Cutter, Grid
from csfc_core.contracts.region import Region
from csfc_core.contracts.registry import default_registry
from csfc_paths.cover_merge import build_cover, cover_and_merge, dual_matrix, tree_key
from csfc_paths.hilbert import hilbert_items, hilbert_square


class Example1(Surface):
    """x = 100u - 50, y = 100v - 50, z = 10 exp(-40 (2u - 0.5 - v)^2) - 15."""

    domain = ((0.0, 1.0), (0.0, 1.0))

    def derivatives(self, u, v, order=2):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        g = 2 * u - 0.5 - v
        e = np.exp(-40 * g * g)
        z1, z2 = -800 * g * e, -800 * e * (1 - 80 * g * g)
        o, c = np.zeros_like(u), np.full_like(u, 100.0)

        def st(*x):
            return np.stack(x, -1)

        return Derivatives(
            st(100 * u - 50, 100 * v - 50, 10 * e - 15), st(c, o, 2 * z1), st(o, c, -z1),
            st(o, o, 4 * z2), st(o, o, -2 * z2), st(o, o, z2),
        )


class ConstantStrip:
    """Fallback with the StripModel protocol's signatures: a constant strip width, feed along x."""

    kind = "fake: constant width"

    def __init__(self, surface: Surface, width: float):
        self.surface, self.w = surface, width

    def chord(self, a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        return np.linalg.norm(self.surface.point(a[..., 0], a[..., 1]) - self.surface.point(b[..., 0], b[..., 1]), axis=-1)

    def spacing_limit(self, a, b):
        return np.full(np.shape(a)[:-1], self.w)

    def pose(self, u, v, feed):
        """The tip at the CC point, the axis along the normal (turns cost no tip travel)."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        zero = np.zeros(u.shape)
        return self.surface.point(u, v), self.surface.normal(u, v), zero, zero

    def best_direction(self, u, v, samples=72):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        n = self.surface.normal(u, v)
        f = np.array([1.0, 0.0, 0.0]) - n[..., :1] * n
        return f / np.linalg.norm(f, axis=-1, keepdims=True), np.full(u.shape, self.w)


def make_strip(surface: Surface) -> tuple[Any, str]:
    try:
        from csfc_core.stages.strip import ScallopStrip
        from csfc_cutters.flat import FlatCutter
    except ImportError:
        return ConstantStrip(surface, 4.0), "fake constant width 4 mm (csfc_core.stages.strip not available)"
    strip = ScallopStrip(surface, FlatCutter(Cutter("flat", 3.0)), 0.1, lead_deg=1.0)
    return strip, f"csfc_core.stages.strip.ScallopStrip: {strip!r}"


def best_of(run: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = run()
        best = min(best, time.perf_counter() - t)
    return best, out


def bench_cover_and_merge(surface: Surface, sides: list[int], repeat: int) -> list[dict[str, Any]]:
    rows = []
    for n in sides:
        grid = Grid.uniform((0, 1), (0, 1), (n + 1, n + 1))
        uv = grid.cell_centres()
        P = surface.point(uv[..., 0], uv[..., 1])
        w_xi = np.linalg.norm(np.diff(P, axis=0), axis=-1)
        w_eta = np.linalg.norm(np.diff(P, axis=1), axis=-1)
        mask = np.ones((n, n), bool)
        cover = build_cover(mask, w_xi, w_eta)
        A = dual_matrix(cover, tree_key(cover))
        # Interleaved, best of R each: a shared machine's load hits both alike.
        total = mst = build = float("inf")
        for _ in range(repeat):
            t, result = best_of(lambda: cover_and_merge(mask, w_xi, w_eta), 1)
            total = min(total, t)
            mst = min(mst, best_of(lambda: minimum_spanning_tree(A), 1)[0])
            build = min(build, best_of(lambda: build_cover(mask, w_xi, w_eta), 1)[0])
        rows.append(
            {
                "cells": n * n,
                "dual_nodes": cover.n_nodes,
                "dual_edges": cover.n_edges,
                "cover_and_merge_s": round(total, 4),
                "scipy_mst_alone_s": round(mst, 4),
                "ratio_to_mst": round(total / mst, 2),
                "build_cover_s": round(build, 4),
                "us_per_cell": round(1e6 * total / (n * n), 3),
                "pieces": result.n_pieces,
                "path_length_mm": round(result.length, 1),
            }
        )
    return rows


def bench_hilbert(order: int, repeat: int) -> dict[str, Any]:
    from hilbertcurve.hilbertcurve import HilbertCurve

    side = 2**order
    ours_s, (cells, _e, _x) = best_of(lambda: hilbert_square(order), repeat)
    grid = Grid.uniform((0, 1), (0, 1), (side + 1, side + 1))
    items_s, _ = best_of(lambda: hilbert_items(grid, None, refine=False), repeat)
    t = time.perf_counter()
    ref = np.array(HilbertCurve(order, 2).points_from_distances(list(range(side * side))))
    package_s = time.perf_counter() - t
    return {
        "cells": side * side,
        "ours_curve_s": round(ours_s, 4),
        "ours_strategy_items_s": round(items_s, 4),
        "hilbertcurve_package_s": round(package_s, 3),
        "speedup": round(package_s / ours_s, 1),
        "same_order": bool(np.array_equal(cells, ref)),
    }


EXAMPLE1_RUNS: list[tuple[str, str, dict[str, Any], int]] = [
    ("zigzag v (paper's vertical)", "zigzag", {"direction": "v"}, 60),
    ("zigzag u", "zigzag", {"direction": "u"}, 60),
    ("spiral", "spiral", {}, 60),
    ("hilbert", "hilbert", {}, 60),
    ("hilbert 16x16 base, refined", "hilbert", {"max_depth": 4}, 16),
    ("csfc", "csfc", {}, 60),
    ("csfc kinematic_weight 0.5", "csfc", {"kinematic_weight": 0.5}, 60),
    ("csfc kinematic_weight 1", "csfc", {"kinematic_weight": 1.0}, 60),
    ("csfc kinematic_weight 3", "csfc", {"kinematic_weight": 3.0}, 60),
    ("adaptive-sfc beta 1", "adaptive-sfc", {"beta": 1.0}, 60),
    ("adaptive-sfc beta 1, kinematic_weight 1", "adaptive-sfc", {"beta": 1.0, "kinematic_weight": 1.0}, 60),
]


def bench_example1(surface: Surface, strip: Any) -> list[dict[str, Any]]:
    reg = default_registry()
    rows = []
    for label, name, options, cells in EXAMPLE1_RUNS:
        grid = Grid.uniform((0, 1), (0, 1), (cells + 1, cells + 1))
        req = PathRequest(surface, Region.whole_domain(surface.domain), grid, strip, dict(options), chord_tolerance=0.01)
        t = time.perf_counter()
        tp = reg.load("path", name)().plan(req)
        dt = time.perf_counter() - t
        m = tp.metrics()
        rows.append(
            {
                "run": label,
                "grid_cells": f"{cells}x{cells}",
                "cutting_length_mm": round(m["cutting_length_mm"], 1),
                "turns_over_30deg": m["turns"],
                "turns_per_m": round(1000.0 * m["turns"] / m["cutting_length_mm"], 1),
                "retracts": m["retracts"],
                "points": m["points"],
                "densify_points_added": tp.info["densify_points_added"],
                "time_s": round(dt, 3),
                **({"grid_turns": tp.info["turns_grid"]} if "turns_grid" in tp.info else {}),
                **({"refined_items_per_level": tp.info["refined_items_per_level"]} if name == "hilbert" else {}),
            }
        )
    return rows


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="10^4 and 10^5 cells only, Hilbert order 8")
    args = ap.parse_args(argv)
    surface = Example1()
    strip, strip_kind = make_strip(surface)
    sides = [100, 316] if args.quick else [100, 316, 1000]
    out = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cover_and_merge": bench_cover_and_merge(surface, sides, args.repeat),
        f"hilbert_order_{8 if args.quick else 10}": bench_hilbert(8 if args.quick else 10, args.repeat),
        "example1": {"strip": strip_kind, "chord_tolerance_mm": 0.01, "runs": bench_example1(surface, strip)},
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
