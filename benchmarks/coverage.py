"""Coverage of the finished surface, by zone of distance from the boundary, for every built-in strategy.

For each job (the built-in examples, the test jobs of ``tests/test_coverage.py``: a plane and a
cylinder, and the plates with one island of ``tests/test_coverage_holes.py``) and each path strategy, runs every stage with verification and prints, per cell:

* the verdict (``pass`` / ``fail: reasons``);
* per zone (``edge`` < 0.5 mm from a boundary: reported, not judged; ``band`` up to one cutter
  radius; ``inner``): the uncut fraction and the share over 1.1 h;
* the judged (band + inner) max scallop over h, and the holes' machined samples;
* the CL feed length (what the machine travels) and the CC length, and the machining time.

* what the boundary costs: the contour passes (count, CC length) and the spurs.

Run: ``python benchmarks/coverage.py [--jobs unimodal,pocket,blade,plane,cylinder,plate-round,plate-sharp]
[--strategies zigzag,csfc,...]`` (the examples take about a minute each per strategy on 2 cores).
A job file of ``benchmarks/jobs/`` is named by its stem (``--jobs ripples_ball``).
Prints one JSON object; the goal is 0 uncut and <= 1.1 h in the band and the inner zone everywhere.

``--matrix`` runs issue 12's test matrix instead (the jobs of ``tests/test_coverage_trimmed.py``):
the plane, cylinder and saddle, each trimmed by a curved outer loop with one round island
(``one-round``) or a round and a sharp-cornered one (``two-sharp``), flat and ball r = 3 mm,
h = 0.2, on every grid x every strategy. Subsets: ``--surfaces``, ``--regions``, ``--cutters``,
``--grids``, ``--strategies``. Cells are keyed ``surface/region/cutter/grid`` then strategy; with
``--progress FILE`` each cell is also appended to FILE as one JSON line when it finishes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tomllib
from pathlib import Path

from csfc_core.contracts.job import validate_job
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.pipeline import run_job

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_coverage import CASES, _job_text  # noqa: E402  (the tests' own jobs)
from test_coverage_holes import ISLANDS, PLANE  # noqa: E402
import test_coverage_trimmed as trimmed  # noqa: E402

STRATEGIES = trimmed.STRATEGIES  # every built-in strategy, iso-scallop included
TEST_JOBS = {"plane": "plane-zigzag", "cylinder": "cylinder-zigzag"}
#: A 24 mm plate with one island (tests/test_coverage_holes.py), flat end r = 3 mm.
PLATES = {"plate-round": "round", "plate-sharp": "sharp"}
#: The benchmark jobs (``benchmarks/jobs/NAME.toml``) are cells too, by name.
JOB_FILES = Path(__file__).resolve().parent / "jobs"


def _plate(island: str, cutter: str = "flat") -> str:
    hole = "[" + ", ".join(f"[{u:.5f}, {v:.5f}]" for u, v in ISLANDS[island]) + "]"
    return PLANE.format(hole=hole, cutter=cutter, strategy="zigzag")


def job_texts(registry, names: list[str]) -> dict[str, str]:
    texts = {}
    for name in names:
        if name in registry.names("example"):
            texts[name] = registry.load("example", name).text
        elif name in TEST_JOBS:
            texts[name] = _job_text(*CASES[TEST_JOBS[name]])
        elif name in PLATES:
            texts[name] = _plate(PLATES[name])
        elif (JOB_FILES / f"{name}.toml").is_file():
            texts[name] = (JOB_FILES / f"{name}.toml").read_text(encoding="utf-8")
        else:
            known = sorted(TEST_JOBS) + sorted(PLATES) + sorted(p.stem for p in JOB_FILES.glob("*.toml"))
            raise SystemExit(f"unknown job {name!r}: examples {registry.names('example')} or {known}")
    return texts


def cell(registry, name: str, text: str, strategy: str, grid: str | None = None) -> dict:
    raw = tomllib.loads(text)
    raw["path"] = {"strategy": strategy}  # the job's path options belong to its own strategy
    raw.get("grid", {}).pop("direction", None)  # and so does its grid's direction: the grid follows the path
    if grid is not None:
        raw["grid"] = {"generator": grid}
    clock = time.perf_counter()
    try:
        job = validate_job(raw, source=f"{name}.toml", base_dir=Path("."), registry=registry, name=name)
        report = run_job(job, registry, plots=False).report
    except Exception as exc:  # a cell that cannot run is a result too
        return {"status": f"error: {exc}"}
    v, h = report["verification"], job.scallop
    zones = {
        zone: {"uncut_fraction": z["uncut_fraction"], "over_1.1h_fraction": z["over_tolerance_fraction"],
               "max_scallop_over_h": z["max_scallop_mm"] / h}
        for zone, z in v["zones"].items()
    }
    return {
        "verdict": report["verdict"]["status"],
        "reasons": report["verdict"]["reasons"],
        "zones": zones,
        "judged_max_scallop_over_h": v["judged"]["max_scallop_mm"] / h,
        "holes_machined_samples": v.get("holes", {}).get("machined_samples", 0),
        # where to look: the CL path's sharpest peak and deepest gouge, in (u, v)
        "max_scallop_at_uv": v.get("max_scallop_at_uv"),
        "max_gouge_mm": v.get("max_gouge_mm"),
        "max_gouge_at_uv": v.get("max_gouge_at_uv"),
        "cl_feed_length_mm": report["cl_path"]["cutting_length_mm"],
        "cc_length_mm": report["path"]["cutting_length_mm"],
        # What finishing up to the boundary costs: the contour passes' CC length, and the spurs.
        "contour_passes": report["path"].get("contour_passes", 0),
        "contour_cc_length_mm": report["path"].get("contour_length_mm", 0.0),
        "spurs": report["path"].get("spurs", 0),
        "machining_time_s": report["machining_time"]["total_s"],
        "wall_s": round(time.perf_counter() - clock, 2),
    }


def _subset(text: str, known: list[str], what: str) -> list[str]:
    names = [n for n in text.split(",") if n]
    unknown = sorted(set(names) - set(known))
    if unknown:
        raise SystemExit(f"unknown {what} {unknown}: choose from {known}")
    return names


def matrix(registry, args) -> dict:
    """Issue 12's matrix: every surface x region x cutter x grid x strategy selected."""
    strategies = _subset(args.strategies or ",".join(trimmed.STRATEGIES), trimmed.STRATEGIES, "strategies")
    out: dict = {}
    for surface in _subset(args.surfaces, list(trimmed.SURFACES), "surfaces"):
        for region in _subset(args.regions, list(trimmed.REGIONS), "regions"):
            for cutter in _subset(args.cutters, trimmed.CUTTERS, "cutters"):
                text = trimmed.job_text(surface, region, cutter, scallop=args.scallop)
                for grid in _subset(args.grids, trimmed.GRIDS, "grids"):
                    key = f"{surface}/{region}/{cutter}/{grid}"
                    for strategy in strategies:
                        result = cell(registry, key, text, strategy, grid)
                        out.setdefault(key, {})[strategy] = result
                        if args.progress:
                            with open(args.progress, "a") as fh:
                                fh.write(json.dumps({"cell": key, "strategy": strategy, **result}, sort_keys=True) + "\n")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", default="unimodal,pocket,blade,plane,cylinder,plate-round,plate-sharp")
    parser.add_argument("--strategies", default="")
    parser.add_argument("--matrix", action="store_true", help="issue 12's trimmed-region matrix instead of --jobs")
    parser.add_argument("--surfaces", default=",".join(trimmed.SURFACES))
    parser.add_argument("--regions", default=",".join(trimmed.REGIONS))
    parser.add_argument("--cutters", default=",".join(trimmed.CUTTERS))
    parser.add_argument("--grids", default=",".join(trimmed.GRIDS))
    parser.add_argument("--scallop", type=float, default=0.2, help="the matrix's scallop tolerance (mm)")
    parser.add_argument("--progress", default="", help="append each matrix cell to this file as a JSON line")
    args = parser.parse_args()
    registry = default_registry()
    if args.matrix:
        out = matrix(registry, args)
        passed = sum(c.get("verdict") == "pass" for cells in out.values() for c in cells.values())
        total = sum(len(cells) for cells in out.values())
        print(json.dumps({"cells": out, "passed": passed, "total": total}, indent=2, sort_keys=True))
        return
    args.strategies = args.strategies or ",".join(STRATEGIES)
    texts = job_texts(registry, [n for n in args.jobs.split(",") if n])
    out = {name: {s: cell(registry, name, text, s) for s in args.strategies.split(",") if s} for name, text in texts.items()}
    passed = sum(c.get("verdict") == "pass" for cells in out.values() for c in cells.values())
    total = sum(len(cells) for cells in out.values())
    print(json.dumps({"cells": out, "passed": passed, "total": total}, indent=2, sort_keys=True))


if __name__ == "__main__":
    main()
