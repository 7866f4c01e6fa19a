"""Machining-strip speed and the lower bound for the paper's Example 1.

Run ``python benchmarks/strip.py [--pairs N] [--repeat R] [--surface expression|analytic]``;
prints JSON: the time and throughput of strip widths for N (point, feed
direction) pairs on Example 1's surface with a flat-end cutter (r = 3 mm,
h = 0.1 mm, lead 1 degree), which includes the surface's derivative
evaluation, the cutter kernels alone, and the lower bound on path length
(integral of dA / w_max) for lead angles 0, 1, 2 and 5 degrees.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from csfc_core.stages import strip as strip_module
from csfc_core.stages.bound import lower_bound
from csfc_core.contracts.geometry import Derivatives, Surface
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.region import Region
from csfc_core.stages.strip import ScallopStrip
from csfc_cutters.ball import BallCutter
from csfc_cutters.bull import BullCutter
from csfc_cutters.flat import FlatCutter
from _timing import best_time  # benchmarks/_timing.py, beside this script

#: docs/algorithms.md#lower-bound-on-path-length (strip measured as |Y| in the tangent plane, 5-degree sampling).
REFERENCE_BOUND = {0.0: 1847.0, 1.0: 1847.0, 2.0: 1848.0, 5.0: 2194.0}


class Example1Analytic(Surface):
    """x = 100u - 50, y = 100v - 50, z = 10 exp(-40 (2u - 0.5 - v)^2) - 15, exact derivatives."""

    domain = ((0.0, 1.0), (0.0, 1.0))

    def derivatives(self, u, v, order=2):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        o = np.zeros_like(u)
        q = 2.0 * u - 0.5 - v
        e = np.exp(-40.0 * q * q)
        zq, zqq = -800.0 * q * e, (64000.0 * q * q - 800.0) * e
        S = np.stack([100.0 * u - 50.0, 100.0 * v - 50.0, 10.0 * e - 15.0], -1)
        Su, Sv = np.stack([o + 100.0, o, 2.0 * zq], -1), np.stack([o, o + 100.0, -zq], -1)
        return Derivatives(S, Su, Sv, np.stack([o, o, 4 * zqq], -1), np.stack([o, o, -2 * zqq], -1), np.stack([o, o, zqq], -1))


def example1(kind: str) -> Surface:
    if kind == "expression":
        from csfc_surfaces.expression import ExpressionSurface

        return ExpressionSurface("100*u - 50", "100*v - 50", "10*exp(-40*(2*u - 0.5 - v)**2) - 15")
    return Example1Analytic()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=10**6)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--surface", choices=["expression", "analytic"], default="expression")
    args = parser.parse_args()

    surface = example1(args.surface)
    flat = FlatCutter(Cutter("flat", 3.0))
    rng = np.random.default_rng(0)
    u, v = rng.random(args.pairs), rng.random(args.pairs)
    angle = rng.uniform(0.0, 2.0 * np.pi, args.pairs)
    du, dv = np.cos(angle), np.sin(angle)
    model = ScallopStrip(surface, flat, 0.1, lead_deg=1.0)
    seconds = best_time(lambda: model.width_uv(u, v, du, dv), args.repeat)
    out: dict = {
        "surface": f"Example 1 ({args.surface})",
        "cutter": "flat r = 3 mm, h = 0.1 mm, lead 1 deg, tilt 0",
        "threads": strip_module.THREADS,
        "widths": {"pairs": args.pairs, "seconds": round(seconds, 3), "pairs_per_second": round(args.pairs / seconds)},
    }
    # The cutter kernels alone (no surface), on typical inputs.
    kappa = rng.uniform(-0.4, 0.1, args.pairs)
    lead = np.maximum(np.radians(1.0), np.arcsin(np.clip(3.0 * kappa, 0.0, 0.99)))
    tilt = np.zeros(args.pairs)
    kernels = {}
    for name, cutter, n in [
        ("flat", flat, args.pairs),
        ("ball", BallCutter(Cutter("ball", 3.0, 3.0)), args.pairs),
        ("bull", BullCutter(Cutter("bull", 3.0, 1.0)), args.pairs // 10),
    ]:
        t = best_time(lambda: cutter.strip_halfwidths(kappa[:n], 0.1, lead[:n], tilt[:n]), args.repeat)
        kernels[name] = {"pairs": n, "seconds": round(t, 3), "pairs_per_second": round(n / t)}
    out["kernels"] = kernels
    region = Region.whole_domain(surface.domain)
    bounds = []
    for lead_deg in (0.0, 1.0, 2.0, 5.0):
        start = time.perf_counter()
        result = lower_bound(ScallopStrip(surface, flat, 0.1, lead_deg=lead_deg), region)
        result["seconds"] = round(time.perf_counter() - start, 2)
        result["lead_deg"] = lead_deg
        result["reference_mm"] = REFERENCE_BOUND[lead_deg]
        result["ratio_to_reference"] = round(result["lower_bound_mm"] / REFERENCE_BOUND[lead_deg], 4)
        bounds.append(result)
    out["lower_bound"] = bounds
    out["note"] = (
        "Strip half-widths are arc lengths on the surface section (the same measure for flat, ball and bull "
        "cutters). The reference (docs/algorithms.md#lower-bound-on-path-length) measured the flat-end strip "
        "as |Y| in the tangent plane, which is narrower on concave flanks, so its bound is about 0.4 % higher."
    )
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
