"""What the verifier's sub-pose step costs and changes on a real job, as JSON.

The verifier samples the motion every ``pose_step`` mm (default: its sample spacing)
and refines each minimum between sub-poses on the continuous motion, so a coarser
step finds fewer sample-pose pairs and should give nearly the same figures. This
runs a job once to its programs (built-in ``unimodal``, the paper's Example 1, by
default), then verifies its CL path and its program's joint-space motion (as the
run's verify stage does) at ``pose_step`` = k x the sample spacing for each
``--factors`` k, and prints for each: CPU time of the verify stage, sub-poses,
pairs, the scallop and gouge figures of both verifications and the verdict.

Run from the repository root::

    python benchmarks/pose_step.py [--job unimodal] [--factors 1,2,4]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

KEYS = ("sub_poses", "pairs", "motion_refinements", "max_scallop_mm", "p99_scallop_mm", "mean_scallop_mm",
        "max_gouge_mm", "within_tolerance_fraction")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--job", default="unimodal", help="a built-in example (default: unimodal)")
    parser.add_argument("--factors", default="1,2,4", help="pose steps in sample spacings (default: 1,2,4)")
    args = parser.parse_args()
    from csfc_core.contracts.job import load_job_text
    from csfc_core.contracts.registry import default_registry
    from csfc_core.drivers import steps
    from csfc_core.drivers.pipeline import run_job

    registry = default_registry()
    example = registry.load("example", args.job)
    job = load_job_text(example.text, source=f"{args.job}.toml", base_dir=Path.cwd(), registry=registry, name=args.job)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    state = run_job(job, registry, until="post", plots=False)
    base_options = steps._verify_options
    rows = []
    factors = [float(f) for f in args.factors.split(",")]
    if factors[0] != 1.0:  # the default step's run gives the sample spacing the others are multiples of
        raise SystemExit("error: --factors: must start with 1")
    for factor in factors:
        spacing = rows[0]["spacing_mm"] if rows else None

        def options(j, factor=factor, spacing=spacing):
            o = base_options(j)
            if factor != 1.0:
                o["pose_step"] = factor * spacing
            return o

        steps._verify_options = options
        state.outputs.files.pop("scallop.png", None)  # verify_stage adds it again
        state.report.pop("joint_space", None)
        clock, cpu = time.perf_counter(), time.process_time()
        try:
            steps.verify_stage(state)
        finally:
            steps._verify_options = base_options
        wall, used = time.perf_counter() - clock, time.process_time() - cpu
        cl, joint = state.report["verification"], state.report["joint_space"].get("verification", {})
        rows.append({
            "factor": factor, "pose_step_mm": cl["pose_step_mm"], "spacing_mm": cl["spacing_mm"],
            "wall_s": round(wall, 3), "cpu_s": round(used, 3),
            "cl": {k: cl.get(k) for k in KEYS}, "joint_space": {k: joint.get(k) for k in KEYS},
            "verdict": state.report["verdict"]["status"],
        })
    print(json.dumps({"job": args.job, "load_average": None if load is None else round(load, 2), "steps": rows},
                     indent=2))


if __name__ == "__main__":
    main()
