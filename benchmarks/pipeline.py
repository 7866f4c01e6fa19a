"""Per-stage wall time and peak RSS of whole ``csfc run`` jobs, as a user runs them.

Each job runs as its own ``python -m csfc_core run JOB --out TMP`` process (so the
peak RSS is that job's alone, and interpreter start and imports are counted as a
user sees them); the per-stage figures come from the run's ``timing.json``:
``{stage}_s`` (wall time of the stage) and ``{stage}_peak_rss_mb`` (the process's
peak resident set size after the stage).

Jobs: the built-in examples ``unimodal`` (the paper's Example 1), ``pocket`` and
``blade``; with ``--all`` also issue 15's heavy jobs from ``benchmarks/jobs/``:
``dome_ball`` (120 x 90 mm dome with ripples, ball r = 4, h = 0.02, harmonic +
adaptive-sfc) and ``bspline_face`` (bicubic B-spline face, ball r = 5, h = 0.03).
The ratios to OpenCAMLib are measured by ``benchmarks/peer_ocl.py``, which runs
both sides in one process, one after the other (this script does not run the peer).

Run from the repository root::

    python benchmarks/pipeline.py [--jobs unimodal,pocket] [--all] [--repeat 1] [--no-verify] [--tree DIR]

``--tree DIR`` runs the jobs with the csfc source tree in ``DIR`` instead (a
checkout of an older commit, e.g. ``git worktree add DIR v0.1.0``): its packages
come first on the children's ``PYTHONPATH``, so one command measures before and
after back to back. Besides the wall time each run reports its CPU time (user +
system, every thread; ``cpu_s``, and per stage ``stages_cpu_s`` where the tree's
``timing.json`` has it) and the load average when it started (1 minute):
on a shared machine the CPU time moves much less than the wall time.

Prints one JSON object. Goals (issue 15, 2 cores): Example 1 including
verification <= 3 s wall; the dome-kind ball job <= 0.1 x OpenCAMLib and
<= 1 GB peak RSS; the B-spline face job <= 20 s. The machine is shared, so
compare figures measured back to back, and repeat (``--repeat``: the fastest
run of each job is kept).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
EXAMPLES = ["unimodal", "pocket", "blade"]
HEAVY = {"dome_ball": HERE / "jobs" / "dome_ball.toml", "bspline_face": HERE / "jobs" / "bspline_face.toml"}
STAGES = ["surface", "region", "strip", "grid", "path", "orient", "kinematics", "post", "verify"]


def tree_environment(tree: Path | None) -> dict[str, str]:
    """The children's environment: with ``tree``, its source roots first on ``PYTHONPATH``
    (an editable install of this tree is found only after them)."""
    env = dict(os.environ)
    if tree is not None:
        roots = [str(tree / part) for part in ("", "plugins", "postprocessors")]
        env["PYTHONPATH"] = os.pathsep.join(roots + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def run_once(job: str, verify: bool, tree: Path | None = None, keep: tuple[str, ...] = ()) -> dict:
    """One ``csfc run`` of ``job`` in a fresh interpreter: wall and CPU time, exit code, stage figures;
    ``keep`` names the run's files to return whole (``"report"``, ``"timing"``: their JSON)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        command = [sys.executable, "-m", "csfc_core", "run", job, "--out", str(out)]
        if not verify:
            command.append("--no-verify")
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        start = time.perf_counter()
        with tempfile.TemporaryFile() as err:
            child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=err, env=tree_environment(tree),
                                     cwd=tree)
            # wait4 gives this child's own peak RSS (KiB on Linux), also for csfc versions without timing RSS.
            _, status, usage = os.wait4(child.pid, 0)
            child.returncode = os.waitstatus_to_exitcode(status)
            wall = time.perf_counter() - start
            err.seek(0)
            stderr = err.read().decode(errors="replace")
        timing_file, report_file = out / "timing.json", out / "report.json"
        timing = json.loads(timing_file.read_text()) if timing_file.exists() else {}
        report = json.loads(report_file.read_text()) if report_file.exists() else {}
    result = {
        "wall_s": round(wall, 3),
        "cpu_s": round(usage.ru_utime + usage.ru_stime, 3),
        "load_average": None if load is None else round(load, 2),
        "exit_code": child.returncode,
        "process_peak_rss_mb": round(usage.ru_maxrss / 1024.0, 1),
        "stages_s": {s: round(timing[f"{s}_s"], 3) for s in STAGES if f"{s}_s" in timing},
        "stages_cpu_s": {s: round(timing[f"{s}_cpu_s"], 3) for s in STAGES if f"{s}_cpu_s" in timing},
        "joint_space_verification_s": timing.get("joint_space.time_s"),
        "stages_peak_rss_mb": {s: round(timing[f"{s}_peak_rss_mb"], 1) for s in STAGES if f"{s}_peak_rss_mb" in timing},
        "peak_rss_mb": round(timing.get("peak_rss_mb", float("nan")), 1),
    }
    if "verification.pairs_per_second" in timing:
        result["verification_pairs_per_second"] = round(timing["verification.pairs_per_second"])
    grid = report.get("grid", {})
    result["grid"] = {k: grid[k] for k in ("node_shape", "nodes", "feasible", "worst_ratio", "iterations") if k in grid}
    verdict = report.get("verdict", {})
    result["verdict"] = verdict.get("status")
    if "verification" in report and "max_scallop_mm" in report["verification"]:
        result["max_scallop_mm"] = report["verification"]["max_scallop_mm"]
    for name, data in (("report", report), ("timing", timing)):
        if name in keep:
            result[name] = data
    if child.returncode not in (0, 3):  # 3: the run finished with a failing verdict
        result["stderr_tail"] = stderr.strip().splitlines()[-3:]
    return result


def machine() -> dict:
    """Processor, usable cores, Python, OS, date (as docs/table1.md's runs record them)."""
    sys.path.insert(0, str(HERE.parent))
    from csfc_core.drivers.measured import machine as measured_on

    on = measured_on()
    on.pop("load_average", None)  # each run records its own
    return on


def tree_commit(tree: Path) -> str:
    """The commit checked out in ``tree`` (short hash), or its folder name outside git."""
    done = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip() or tree.name


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", help="comma-separated job names (examples or " + ", ".join(HEAVY) + ")")
    parser.add_argument("--all", action="store_true", help="also the heavy jobs of benchmarks/jobs/")
    parser.add_argument("--repeat", type=int, default=1, help="runs per job; the fastest is reported")
    parser.add_argument("--no-verify", action="store_true", help="skip the verification stage")
    parser.add_argument("--tree", type=Path, help="run the jobs with the csfc source tree in this folder")
    args = parser.parse_args()
    tree = args.tree.resolve() if args.tree else None
    names = args.jobs.split(",") if args.jobs else EXAMPLES + (list(HEAVY) if args.all else [])
    results = {}
    for name in names:
        job = str(HEAVY[name]) if name in HEAVY else name
        runs = [run_once(job, not args.no_verify, tree) for _ in range(max(1, args.repeat))]
        best = min(runs, key=lambda r: r["wall_s"])
        best["walls_s"] = [r["wall_s"] for r in runs]
        best["cpus_s"] = [r["cpu_s"] for r in runs]
        results[name] = best
        print(f"{name}: {best['wall_s']:.2f} s, peak {best['peak_rss_mb']} MB", file=sys.stderr, flush=True)
    print(
        json.dumps(
            {
                "machine": machine(),
                "tree": "this tree" if tree is None else tree_commit(tree),
                "goals": {"unimodal_wall_s": 3.0, "dome_ball_ratio_to_opencamlib": 0.1, "dome_ball_peak_rss_mb": 1024,
                          "bspline_face_wall_s": 20.0},
                "jobs": results,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
