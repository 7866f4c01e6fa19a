"""Our Table 1 (Makhanov 2009, Example 1) beside the paper's, with verified scallops and gouges.

Runs ``csfc compare`` on the built-in ``unimodal`` example for the paper's
matrix: iso-parametric and harmonic grids x zigzag and csfc paths. The
paper's zigzag is "vertical" (tracks along v, i.e. y): the zigzag option
``direction = "v"``, and its grid is constrained across the tracks only
(grid option ``direction = "v"``; a one-direction zigzag applies only one of
the two insertion formulas, docs/algorithms.md#track-insertion-eqs-2-and-3); ``--same-grid`` gives
the zigzag cells the SFC's grid instead. Every cell is verified by the job's
verifier.

Prints one JSON object: per cell the path length, its ratios to the lower
bound and to the paper's length, turns, retracts, estimated machining time,
verified max / p99 scallop, max gouge, uncut fraction and computation time;
the lower bound; and where each cell stands against the goals (length at or
below the paper's, max scallop <= 1.1 h, no gouge beyond the verifier's
gouge tolerance, CSFC within 1.15 x the lower bound).

Run: ``python benchmarks/table1.py [--out DIR] [--processes N] [--same-grid]``
(a few minutes: four full runs with verification).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from csfc_core.drivers.compare import PAPER_TABLE1, run_compare
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry

GRIDS = ["iso-parametric", "harmonic"]
STRATEGIES = ["zigzag", "csfc"]
KEYS = ("path_length_mm", "ratio_to_bound", "paper_mm", "ratio_to_paper", "turns", "retracts", "machining_time_s",
        "max_scallop_mm", "p99_scallop_mm", "max_gouge_mm", "uncut_fraction", "grid_nodes", "status")


def table1_job(same_grid: bool):
    registry = default_registry()
    example = registry.load("example", "unimodal")
    text = example.text.split("\n[compare]")[0]  # our own matrix below, whatever the example's says
    text += '\n[compare]\ngrids = %s\nstrategies = %s\n' % (json.dumps(GRIDS), json.dumps(STRATEGIES))
    text += '\n[compare.path_options]\nzigzag = { direction = "v" }\n'
    if not same_grid:
        text += "\n[compare.grid_options]\n" + "".join(f'"{g}-zigzag" = {{ direction = "v" }}\n' for g in GRIDS)
    return load_job_text(text, source="unimodal.toml", base_dir=Path("."), registry=registry, name="unimodal")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="keep the compare files here (default: a temporary folder)")
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--same-grid", action="store_true", help="zigzag cells on the SFC's grid")
    args = parser.parse_args()
    registry = default_registry()
    missing = [g for g in GRIDS if g not in registry.names("grid")] + [s for s in STRATEGIES if s not in registry.names("path")]
    if missing:
        json.dump({"error": "plugins not registered", "missing": missing}, sys.stdout, indent=2)
        sys.stdout.write("\n")
        sys.exit(1)
    job = table1_job(args.same_grid)
    clock = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        rows = run_compare(job, registry, out, processes=args.processes)
        summary = json.loads((out / "compare.json").read_text())
        timing = json.loads((out / "timing.json").read_text())["cells"]
        gouge_tolerance = {}
        for r in rows:
            report = out / r["folder"] / "report.json"
            if report.exists():
                gouge_tolerance[r["folder"]] = json.loads(report.read_text())["verification"].get("gouge_tolerance_mm")
    h = job.scallop
    cells = []
    for r in rows:
        cell = {"grid": r["grid"], "strategy": r["strategy"], **{k: r.get(k) for k in KEYS}}
        cell["compute_s"] = timing[r["folder"]].get("compute_s")
        if r.get("status") == "ok":
            cell["goals"] = {
                "at_or_below_paper": r["path_length_mm"] <= PAPER_TABLE1[(r["grid"], r["strategy"])],
                "max_scallop_within_1.1h": r.get("max_scallop_mm", float("inf")) <= 1.1 * h,
                "no_gouge": r.get("max_gouge_mm", float("inf")) <= (gouge_tolerance.get(r["folder"]) or 0.0),
            }
            if r["strategy"] == "csfc":
                cell["goals"]["within_1.15_bound"] = (r.get("ratio_to_bound") or float("inf")) <= 1.15
        cells.append(cell)
    result = {
        "example": "unimodal",
        "scallop_mm": h,
        "zigzag_grid": "same as the SFC's" if args.same_grid else 'direction = "v" (constrained across the tracks)',
        "lower_bound_mm": (summary.get("lower_bound") or {}).get("lower_bound_mm"),
        "cells": cells,
        "wall_s": time.perf_counter() - clock,
    }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
