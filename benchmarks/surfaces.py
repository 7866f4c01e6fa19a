"""Surface evaluation speed: points plus all derivatives up to order 2 per second.

Run ``python benchmarks/surfaces.py [--points N] [--repeat R]``; prints JSON
keyed by surface kind. To add a kind, add a factory to ``SURFACES`` returning a
:class:`csfc_core.contracts.geometry.Surface`.

The ``geomdl`` entry evaluates the same B-spline and NURBS surfaces with
geomdl (pure Python, one point at a time, if installed) on ``--geomdl-points``
points, and gives csfc's speed-up and the largest difference between the two.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Callable

import numpy as np

from csfc_core.contracts.geometry import Surface
from csfc_surfaces.bspline import BSplineSurface
from csfc_surfaces.expression import ExpressionSurface
from _timing import best_time  # benchmarks/_timing.py, beside this script


def example1_expression() -> Surface:
    """The test surface of Example 1 of the paper (a Gaussian ridge)."""
    return ExpressionSurface("100*u - 50", "100*v - 50", "10*exp(-40*(2*u - 0.5 - v)**2) - 15")


def _net(rational: bool) -> BSplineSurface:
    """A bicubic 12 x 12 net over 100 x 100 mm (a typical CAD patch), optionally rational."""
    rng = np.random.default_rng(1)
    n, p = 12, 3
    knots = np.r_[[0.0] * p, np.linspace(0, 1, n - p + 1), [1.0] * p]
    X, Y = np.meshgrid(np.linspace(0, 100, n), np.linspace(0, 100, n), indexing="ij")
    P = np.stack([X, Y, 10 * rng.standard_normal((n, n))], -1)
    W = rng.uniform(0.5, 2.0, (n, n)) if rational else None
    return BSplineSurface([p, p], knots, knots, P, W)


def bicubic_bspline() -> Surface:
    return _net(rational=False)


def bicubic_nurbs() -> Surface:
    return _net(rational=True)


SURFACES: dict[str, Callable[[], Surface]] = {
    "expression": example1_expression,
    "bspline": bicubic_bspline,
    "nurbs": bicubic_nurbs,
}


def geomdl_comparison(points: int, repeat: int) -> dict[str, object]:
    """geomdl's derivatives up to order 2 on the same nets, against csfc's vectorised evaluation."""
    try:
        from geomdl import BSpline, NURBS
    except ImportError:
        return {"skipped": "geomdl is not installed"}
    out: dict[str, object] = {"points": points}
    for kind, rational in (("bspline", False), ("nurbs", True)):
        ours = _net(rational)
        other = NURBS.Surface() if rational else BSpline.Surface()
        other.degree_u, other.degree_v = ours.degree
        n_u, n_v = ours.control_points.shape[:2]
        other.ctrlpts_size_u, other.ctrlpts_size_v = n_u, n_v
        other.ctrlpts = ours.control_points.reshape(-1, 3).tolist()  # v fastest, as geomdl orders them
        if rational:
            other.weights = ours.weights.ravel().tolist()
        other.knotvector_u, other.knotvector_v = ours.knots[0].tolist(), ours.knots[1].tolist()
        rng = np.random.default_rng(0)
        u, v = rng.uniform(0, 1, points), rng.uniform(0, 1, points)

        def run() -> list:
            return [other.derivatives(a, b, order=2) for a, b in zip(u.tolist(), v.tolist())]

        seconds = best_time(run, repeat)
        skl = np.array(run())  # (points, 3, 3, 3): SKL[k][l] = d^(k+l) S / du^k dv^l
        d = ours.derivatives(u, v, order=2)
        theirs = [skl[:, 0, 0], skl[:, 1, 0], skl[:, 0, 1], skl[:, 2, 0], skl[:, 1, 1], skl[:, 0, 2]]
        mine = [d.S, d.Su, d.Sv, d.Suu, d.Suv, d.Svv]
        largest = max(float(np.abs(a - b).max() / (1 + np.abs(b).max())) for a, b in zip(mine, theirs))
        out[kind] = {"derivatives_order2_per_second": round(points / seconds),
                     "max_relative_difference": largest}
    return out


def bench(surface: Surface, points: int, repeat: int) -> dict[str, float]:
    (u0, u1), (v0, v1) = surface.domain
    rng = np.random.default_rng(0)
    u, v = rng.uniform(u0, u1, points), rng.uniform(v0, v1, points)
    result = {"points": points}
    for label, run in [
        ("derivatives_order2", lambda: surface.derivatives(u, v, order=2)),
        ("derivatives_order1", lambda: surface.derivatives(u, v, order=1)),
        ("principal_curvatures", lambda: surface.principal_curvatures(u, v)),
    ]:
        seconds = best_time(run, repeat)
        result[f"{label}_seconds"] = round(seconds, 4)
        result[f"{label}_per_second"] = round(points / seconds)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=10**6)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--geomdl-points", type=int, default=2000)
    args = parser.parse_args()
    results = {}
    for kind, make in SURFACES.items():
        load_start = time.perf_counter()
        surface = make()
        load = time.perf_counter() - load_start
        results[kind] = {"load_seconds": round(load, 4), **bench(surface, args.points, args.repeat)}
    geomdl = geomdl_comparison(args.geomdl_points, 1)
    for kind in ("bspline", "nurbs"):
        if kind in geomdl:
            ours = results[kind]["derivatives_order2_per_second"]
            geomdl[kind]["csfc_speedup"] = round(ours / geomdl[kind]["derivatives_order2_per_second"], 1)
    results["geomdl"] = geomdl
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
