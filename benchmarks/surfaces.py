"""Surface evaluation speed: points plus all derivatives up to order 2 per second.

Run ``python benchmarks/surfaces.py [--points N] [--repeat R]``; prints JSON
keyed by surface kind. To add a kind (B-spline, NURBS, ...), add a factory to
``SURFACES`` returning a :class:`csfc_core.geometry.Surface`.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Callable

import numpy as np

from csfc_core.geometry import Surface
from csfc_surfaces.expression import ExpressionSurface


def example1_expression() -> Surface:
    """The test surface of Example 1 of the paper (a Gaussian ridge)."""
    return ExpressionSurface("100*u - 50", "100*v - 50", "10*exp(-40*(2*u - 0.5 - v)**2) - 15")


SURFACES: dict[str, Callable[[], Surface]] = {
    "expression": example1_expression,
}


def best_time(run: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return min(times)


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
    args = parser.parse_args()
    results = {}
    for kind, make in SURFACES.items():
        load_start = time.perf_counter()
        surface = make()
        load = time.perf_counter() - load_start
        results[kind] = {"load_seconds": round(load, 4), **bench(surface, args.points, args.repeat)}
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
