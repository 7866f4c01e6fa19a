"""Grid benchmarks: adaptation on the built-in examples, big minimisations, cost per evaluation.

Run from the repository root::

    python benchmarks/grids.py [--out grids.json] [--quick]

Prints one JSON document:

``examples``
    Each grid generator (and the harmonic variants that document its
    defaults) on the built-in jobs: node shape, active nodes, feasibility,
    worst W/T and wall time. ``unimodal`` is the paper's Example 1.
``minimise_257``
    A 257x257-node harmonic minimisation to convergence with a fixed control
    function (the Example 1 ridge as artificial derivatives), nested
    coarse-to-fine L-BFGS; also scipy's L-BFGS-B.
``methods``
    The three minimisers on the same problem, single level, at small sizes.
``evaluation``
    Time of one functional + gradient evaluation versus node count.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from csfc_core.drivers import steps as pipeline
from csfc_core.contracts.interfaces import GridRequest
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import Registry
from csfc_grids.boundary import coons, split_loop
from csfc_grids.functional import GridFunctional, Metric
from csfc_grids.minimise import Layout, Problem, minimise, minimise_nested

#: (generator, options, examples it runs on: None for all). The harmonic
#: variants document why its defaults are what they are.
GENERATORS = [
    ("iso-parametric", {}, None),
    ("winslow", {}, None),
    ("harmonic", {}, None),
    ("harmonic", {"volume_scale": 0.0}, None),
    ("harmonic", {"boundary": "slide"}, None),
    ("harmonic", {"control": "strip"}, None),
    ("harmonic", {"control": "paper"}, ("unimodal", "pocket")),
    ("harmonic", {"control": "paper", "volume_scale": 0.0}, ("unimodal",)),
]


def examples(registry: Registry, names: list[str], generators=GENERATORS) -> list[dict]:
    out = []
    for name in names:
        example = registry.load("example", name)
        with tempfile.TemporaryDirectory() as tmp:
            job = load_job_text(example.text, source=f"{name}.toml", base_dir=Path(tmp), registry=registry, name=name)
            setup = pipeline.prepare(job, registry)
        for generator, options, only in generators:
            if only is not None and name not in only:
                continue
            cls = registry.load("grid", generator)
            request = GridRequest(surface=setup.surface, region=setup.region, strip=setup.strip, options=dict(options))
            start = time.perf_counter()
            grid = cls().generate(request)
            seconds = time.perf_counter() - start
            r = grid.info["report"]
            out.append(
                {
                    "example": name,
                    "generator": generator,
                    "options": options,
                    "node_shape": r["node_shape"],
                    "nodes": r["nodes"],
                    "feasible": r["feasible"],
                    "worst_ratio": round(r["worst_ratio"], 4),
                    "violating_pairs": r["violating_pairs"],
                    "adaptation_steps": r["iterations"],
                    "seconds": round(seconds, 3),
                }
            )
            print(f"# {name:9s} {generator:15s} {json.dumps(options):45s} {r['nodes']:6d} nodes  "
                  f"feasible={r['feasible']}  {seconds:6.2f} s", file=sys.stderr, flush=True)
    return out


def ridge_problem(n: int, amplitude: float = 3.0):
    """Square 100 x 100 mm, uniform initial grid, control along Example 1's ridge."""
    sides = split_loop(np.array([[0, 0], [100, 0], [100, 100], [0, 100.0]]))
    P, _ = coons(sides, (n, n))
    t = 2 * P[..., 0] / 100 - 0.5 - P[..., 1] / 100
    strength = amplitude * np.exp(-40 * t * t)
    # Artificial derivatives across the ridge (direction (2, -1) / sqrt 5).
    metric = Metric.from_control(strength * 2 / np.sqrt(5), -strength / np.sqrt(5))
    return sides, P, metric


def minimise_257(quick: bool) -> list[dict]:
    sides, P, metric = ridge_problem(257)
    rows = []
    methods = [("lbfgs", True), ("lbfgs-b", True)] + ([] if quick else [("lbfgs", False)])
    for method, nested in methods:
        start = time.perf_counter()
        if nested:
            r = minimise_nested(Problem(metric), sides, P, method=method, max_iter=5000, ftol=1e-9, gtol=1e-9)
        else:
            r = minimise(GridFunctional((257, 257), metric), Layout((257, 257), sides), P, method=method, max_iter=5000, ftol=1e-9, gtol=1e-9)
        rows.append(
            {
                "nodes": [257, 257],
                "method": method,
                "nested": nested,
                "seconds": round(time.perf_counter() - start, 3),
                "iterations": r.iterations,
                "evaluations": r.evaluations,
                "converged": r.converged,
                "initial_value": r.initial_value,
                "value": r.value,
            }
        )
        print(f"# 257^2 {method} nested={nested}: {rows[-1]['seconds']} s, {r.iterations} it", file=sys.stderr, flush=True)
    best = min(row["value"] for row in rows)
    for row in rows:
        row["relative_excess"] = (row["value"] - best) / best
    return rows


def methods(sizes) -> list[dict]:
    rows = []
    for n in sizes:
        sides, P, metric = ridge_problem(n)
        F = GridFunctional((n, n), metric)
        for method in ("lbfgs", "lbfgs-b", "newton"):
            start = time.perf_counter()
            r = minimise(F, Layout((n, n), sides), P, method=method, max_iter=20000, ftol=1e-9, gtol=1e-9)
            rows.append(
                {
                    "nodes": [n, n],
                    "method": method,
                    "seconds": round(time.perf_counter() - start, 3),
                    "iterations": r.iterations,
                    "value": r.value,
                    "converged": r.converged,
                }
            )
            print(f"# methods {n}^2 {method}: {rows[-1]['seconds']} s", file=sys.stderr, flush=True)
    return rows


def evaluation(sizes) -> list[dict]:
    rows = []
    for n in sizes:
        _, P, metric = ridge_problem(n)
        F = GridFunctional((n, n), metric)
        F.value_and_gradient(P)
        reps, start = 0, time.perf_counter()
        while time.perf_counter() - start < 1.0 or reps < 3:
            F.value_and_gradient(P)
            reps += 1
        seconds = (time.perf_counter() - start) / reps
        rows.append({"nodes": n * n, "shape": [n, n], "ms": round(1e3 * seconds, 3), "ns_per_node": round(1e9 * seconds / (n * n), 1)})
    return rows


#: The sections of the output, in the order they run.
SECTIONS = ("evaluation", "minimise_257", "methods", "examples")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", help="also write the JSON here")
    parser.add_argument("--quick", action="store_true", help="Example 1 only, fewer variants and sizes")
    parser.add_argument("--sections", default=",".join(SECTIONS),
                        help=f"comma-separated sections to run (default: all of {', '.join(SECTIONS)})")
    args = parser.parse_args(argv)
    wanted = args.sections.split(",")
    unknown = sorted(set(wanted) - set(SECTIONS))
    if unknown:
        parser.error(f"unknown sections {', '.join(unknown)} (sections: {', '.join(SECTIONS)})")
    registry = Registry.from_entry_points()
    names = ["unimodal"] if args.quick else ["unimodal", "pocket", "blade"]
    runs = {
        "evaluation": lambda: evaluation([33, 65, 129, 257, 513]),
        "minimise_257": lambda: minimise_257(args.quick),
        "methods": lambda: methods([17, 33] if args.quick else [17, 33, 65]),
        "examples": lambda: examples(registry, names, GENERATORS[:3] if args.quick else GENERATORS),
    }
    result = {"machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "numpy": np.__version__},
              **{name: runs[name]() for name in SECTIONS if name in wanted}}
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
