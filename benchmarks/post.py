"""Benchmark of the machine and post stages (JSON on stdout).

* Poses per second of the inverse kinematics and of the whole LinuxCNC post
  (inverse kinematics + G93 feeds + formatting) on synthetic 5-axis paths of
  10^5 and 10^6 poses.
* Kinematic error (joint-interpolation deviation of the tool tip from the CL
  segment, TCP off) per built-in machine on a synthetic finishing path, with
  the points a uniform subdivision would add per metre to meet a tolerance
  (sagitta scaling: m = ceil(sqrt(err / tol)) sub-segments).
* Example 1 (CSFC and zigzag) through the real stages, per machine: the points
  the kinematic-error refinement inserts, the poses held in the singular cone,
  the unwind retracts, per rotary axis the largest speed (deg/min, within the
  machine's limit), total travel and range (and the largest speed and total
  travel over the rotary axes), and the joint-space verification of the
  written LinuxCNC program: its largest deviation from the CL moves, scallop
  and gouge of the motion as executed, and its time.

Run: ``python benchmarks/post.py [--sizes 100000 1000000] [--tolerance 0.01] [--strategies csfc zigzag]``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import time

import numpy as np

from csfc_core.contracts.interfaces import PostRequest
from csfc_core.contracts.model import Cutter, MoveKind, Toolpath
from csfc_core.stages.kinematic_error import kinematic_error
from csfc_machines.plugin import BUILTIN_MACHINES, builtin_kinematics
from csfc_post.gcode import LinuxcncPost

POST = {"feed": 1500.0, "plunge_feed": 300.0, "spindle": 12000.0, "tool_number": 1, "program_number": 1}


def synthetic_path(n: int, lines: int = 100, lead_deg: float = 3.0) -> Toolpath:
    """A zig-zag raster over a 100 x 100 mm bump, z = 20 exp(-r^2 / 1800); axis = normal leaned by ``lead``."""
    per_line = max(2, n // lines)
    s = np.linspace(-50.0, 50.0, per_line)
    rows = []
    for k, y in enumerate(np.linspace(-50.0, 50.0, lines)):
        x = s if k % 2 == 0 else s[::-1]
        rows.append(np.column_stack([x, np.full_like(x, y)]))
    xy = np.vstack(rows)[:n]
    x, y = xy[:, 0], xy[:, 1]
    z = 20.0 * np.exp(-(x**2 + y**2) / 1800.0)
    gx, gy = -2.0 * x / 1800.0 * z, -2.0 * y / 1800.0 * z
    normal = np.column_stack([-gx, -gy, np.ones_like(x)])
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    tips = np.column_stack([x, y, z])
    feed = np.gradient(tips, axis=0)
    feed -= np.einsum("ij,ij->i", feed, normal)[:, None] * normal
    feed /= np.maximum(np.linalg.norm(feed, axis=1), 1e-12)[:, None]
    lead = math.radians(lead_deg)
    axes = math.cos(lead) * normal + math.sin(lead) * feed  # lean towards the feed direction
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    kinds = np.full(len(tips), MoveKind.FEED, dtype=np.int8)
    kinds[0] = MoveKind.RAPID
    nan = np.full((len(tips), 3), np.nan)
    return Toolpath(uv=np.full((len(tips), 2), np.nan), points=nan, normals=nan, feed=nan, kinds=kinds, axes=axes, tips=tips)


def best_of(repeats: int, fn) -> tuple[float, float, object]:
    """Best wall-clock and CPU seconds of ``repeats`` calls (CPU time is robust on a shared machine)."""
    wall, cpu, value = math.inf, math.inf, None
    for _ in range(repeats):
        clock, cpu_clock = time.perf_counter(), time.process_time()
        value = fn()
        wall = min(wall, time.perf_counter() - clock)
        cpu = min(cpu, time.process_time() - cpu_clock)
    return wall, cpu, value


def throughput(sizes: list[int]) -> list[dict]:
    kin = builtin_kinematics("xyzac-trt")
    post = LinuxcncPost()
    cutter = Cutter("ball", radius=3.0, corner_radius=3.0)
    out = []
    for n in sizes:
        path = synthetic_path(n, lines=max(10, int(math.sqrt(n) / 3)))
        repeats = 3 if n <= 200_000 else 1
        t_ik, c_ik, _ = best_of(repeats, lambda: kin.inverse(path.tips, path.axes))
        request = PostRequest(path, cutter, kin, POST, job_name="benchmark")
        t_post, c_post, program = best_of(repeats, lambda: post.write(request))
        out.append({
            "poses": len(path),
            "inverse_kinematics_s": round(t_ik, 4),
            "inverse_kinematics_poses_per_s": round(len(path) / t_ik),
            "inverse_kinematics_poses_per_cpu_s": round(len(path) / c_ik),
            "linuxcnc_post_s": round(t_post, 4),
            "linuxcnc_post_poses_per_s": round(len(path) / t_post),
            "linuxcnc_post_poses_per_cpu_s": round(len(path) / c_post),
            "program_bytes": len(program),
        })
    return out


def kinematic_errors(n: int, tolerance: float) -> dict:
    path = synthetic_path(n, lines=20, lead_deg=3.0)
    length_m = float(np.linalg.norm(np.diff(path.tips, axis=0), axis=1).sum()) / 1000.0
    report = {"path_poses": len(path), "path_length_m": round(length_m, 3), "tolerance_mm": tolerance, "machines": {}}
    # Segments next to a change of raster line, where the lean direction turns by 90-180 degrees
    # within two poses (item 1 of the orientation stage smooths these; here they are kept).
    turn = np.zeros(len(path) - 1, bool)
    for k in np.flatnonzero(np.diff(path.tips[:, 1]) != 0):
        turn[max(0, k - 2) : k + 3] = True
    for name in sorted(BUILTIN_MACHINES):
        kin = builtin_kinematics(name, tcp=False, tool_length=50.0)
        J = kin.inverse(path.tips, path.axes)
        clock = time.perf_counter()
        err = kinematic_error(kin, J[:-1], J[1:], samples=16)
        seconds = time.perf_counter() - clock
        over = err > tolerance
        added = np.ceil(np.sqrt(err[over] / tolerance)) - 1
        report["machines"][name] = {
            "max_mm": float(err.max()),
            "mean_mm": float(err.mean()),
            "p95_mm": float(np.quantile(err, 0.95)),
            "max_mm_away_from_line_turns": float(err[~turn].max()),
            "line_turn_segments": int(turn.sum()),
            "segments_over_tolerance": int(over.sum()),
            "estimated_points_added_per_m": round(float(added.sum()) / length_m, 2),
            "max_rotary_step_deg": float(np.abs(np.diff(J[:, 3:], axis=0)).max()),
            "evaluation_segments_per_s": round(len(err) / seconds),
        }
    return report


def example1_pipeline(machines: list[str], strategy: str = "csfc") -> dict:
    """Example 1 (``unimodal``, harmonic grid + ``strategy``): poses per second of the orientation
    stage (lead, smooth turns, global gouge check), and for each machine, through the real kinematics
    and post stages (approach, refinement, cuts for unwinding, LinuxCNC program): the points the
    kinematic-error refinement inserts, the unwind retracts, per rotary axis the largest speed,
    total travel and range, and the joint-space verification of the written program (its largest
    deviation from the CL moves, the scallop and gouge of the motion as executed, and its time)."""
    import copy
    from dataclasses import replace
    from pathlib import Path

    from csfc_core.contracts.job import load_job_text
    from csfc_core.contracts.registry import default_registry
    from csfc_core.drivers import steps
    from csfc_core.drivers.pipeline import run_job

    registry = default_registry()
    text = registry.load("example", "unimodal").text.replace('strategy = "csfc"', f'strategy = "{strategy}"')
    job = load_job_text(text, source="unimodal.toml", base_dir=Path("."), registry=registry, name="unimodal")
    clock = time.perf_counter()
    oriented = run_job(job, registry, until="orient", plots=False)
    out = {"strategy": strategy, "cc_and_cl_stages_s": round(time.perf_counter() - clock, 3),
           "oriented_poses": len(oriented.path), "machines": {}}
    for name in machines:
        run = copy.copy(oriented)
        run.report, run.outputs = copy.deepcopy(oriented.report), copy.deepcopy(oriented.outputs)
        run.job = job.with_overrides(registry, machine={"model": name})
        clock = time.perf_counter()
        steps.kinematics_stage(run)
        kinematics_s = time.perf_counter() - clock
        steps.post_stage(run)
        program = run.outputs.files["unimodal.ngc"]
        motion = registry.load("post", "linuxcnc")().read_motion(program, "unimodal.ngc")
        clock = time.perf_counter()
        joint, _ = steps.verify_program_motion(replace(run.setup, job=run.job), motion, run.kinematics, registry)
        joint_s = time.perf_counter() - clock
        k = run.report["kinematics"]
        machined = joint["verification"]
        out["machines"][name] = {
            "points_added_for_kinematic_error": k["points_added"],
            "segments_over_tolerance": k["segments_over_tolerance"],
            "kinematic_tolerance_mm": k["tolerance_mm"],
            "held_poses": k["held_poses"],
            "unwind_retracts": k["windup"]["unwind_retracts"],
            "rotary": {
                letter: {key: round(value, 2) for key, value in motion.items()} for letter, motion in k["rotary"].items()
            },
            "max_rotary_speed_deg_min": round(max(m["max_speed_deg_min"] for m in k["rotary"].values()), 2),
            "total_rotary_travel_deg": round(sum(m["travel_deg"] for m in k["rotary"].values()), 2),
            "kinematics_stage_s": round(kinematics_s, 3),
            "program_moves": joint["moves"],
            "joint_space": {
                "max_deviation_mm": round(joint["max_deviation_mm"], 5),
                "max_axis_deviation_deg": round(joint["max_axis_deviation_deg"], 5),
                "points_verified": joint["points_verified"],
                "max_scallop_mm": round(machined["max_scallop_mm"], 5),
                "judged_max_scallop_mm": round(machined["judged"]["max_scallop_mm"], 5),
                "max_gouge_mm": round(machined["max_gouge_mm"], 5),
                "verification_s": round(joint_s, 3),
            },
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--error-poses", type=int, default=20_000)
    parser.add_argument("--tolerance", type=float, default=0.01, help="kinematic tolerance (mm)")
    parser.add_argument("--strategies", nargs="+", default=["csfc", "zigzag"], help="Example 1 path strategies")
    args = parser.parse_args(argv)
    result = {
        "benchmark": "post",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "throughput": throughput(args.sizes),
        "kinematic_error": kinematic_errors(args.error_poses, args.tolerance),
        "example1": [example1_pipeline(sorted(BUILTIN_MACHINES), strategy) for strategy in args.strategies],
    }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
