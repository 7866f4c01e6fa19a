"""Benchmark of the machine and post stages (JSON on stdout).

* Poses per second of the inverse kinematics and of the whole LinuxCNC post
  (inverse kinematics + G93 feeds + formatting) on synthetic 5-axis paths of
  10^5 and 10^6 poses.
* Kinematic error (joint-interpolation deviation of the tool tip from the CL
  segment, TCP off) per built-in machine on a synthetic finishing path, with
  the points a uniform subdivision would add per metre to meet a tolerance
  (sagitta scaling: m = ceil(sqrt(err / tol)) sub-segments).
* Example 1 through the real stages: orientation poses per second (with the
  global gouge check), and per machine the points the kinematic-error
  refinement inserts per metre, the largest joint-interpolation deviation
  left, the poses held in the singular cone, per rotary axis the largest
  speed (deg/min, within the machine's limit), total travel and range, and
  the IK + LinuxCNC rate on that path.

Run: ``python benchmarks/post.py [--sizes 100000 1000000] [--tolerance 0.01]``.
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


def example1_pipeline(machines: list[str]) -> dict:
    """Example 1 (``unimodal``, harmonic grid + CSFC): poses per second of the orientation stage
    (lead, smooth turns, global gouge check), and for each machine the points the kinematic-error
    refinement really inserts per metre of cutting path, and its inverse kinematics + LinuxCNC rate."""
    from csfc_core.contracts.job import load_job_text
    from csfc_core.stages.axis_limits import path_minutes, rotary_motion
    from csfc_core.stages.kinematic_error import limit_kinematic_error
    from csfc_orient.gouge_free import Orienter, OrientOptions, orient_path
    from csfc_core.drivers.steps import make_grid, make_path, prepare
    from csfc_core.contracts.registry import default_registry
    from pathlib import Path

    registry = default_registry()
    text = registry.load("example", "unimodal").text
    job = load_job_text(text, source="unimodal.toml", base_dir=Path("."), registry=registry, name="unimodal")
    setup = prepare(job, registry)
    cc = make_path(setup, make_grid(setup, registry), registry)
    options = OrientOptions(gouge_tolerance_mm=job.gouge_tolerance)
    orienter = Orienter(setup.surface, setup.strip, setup.cutter, options, region=setup.region)
    t0 = time.perf_counter()
    oriented = orient_path(cc, setup.surface, setup.region, setup.strip, setup.cutter, options, orienter=orienter)
    orient_s = time.perf_counter() - t0
    metres = oriented.metrics()["cutting_length_mm"] / 1000.0
    out = {
        "cc_points": len(cc),
        "oriented_poses": len(oriented),
        "orientation_s": round(orient_s, 3),
        "orientation_poses_per_s": round(len(oriented) / orient_s),
        "machines": {},
    }
    for name in machines:
        kin = registry.load("machine", name)().build({"tcp": False, "tool_length": setup.cutter.cutter.length})
        t0 = time.perf_counter()
        refined, joints, report = limit_kinematic_error(
            oriented, kin, orienter, job.kinematic_tolerance, cutter=setup.cutter.cutter, chord=job.chord_tolerance
        )
        refine_s = time.perf_counter() - t0
        minutes = path_minutes(refined.tips, joints, refined.kinds, job["post"], kin.machine)
        request = PostRequest(refined, setup.cutter.cutter, kin, job["post"], "unimodal")
        t0 = time.perf_counter()
        LinuxcncPost().write(request)
        post_s = time.perf_counter() - t0
        out["machines"][name] = {
            "points_added": report["points_added"],
            "points_added_per_m": round(report["points_added"] / metres, 2),
            "max_error_mm": round(report["max_error_mm"], 5),
            "segments_over_tolerance": report["segments_over_tolerance"],
            "held_poses": report["held_poses"],
            "rotary": {
                letter: {key: round(value, 2) for key, value in motion.items()}
                for letter, motion in rotary_motion(joints, minutes, kin.machine).items()
            },
            "refine_s": round(refine_s, 3),
            "ik_and_linuxcnc_poses_per_s": round(len(refined) / post_s),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000])
    parser.add_argument("--error-poses", type=int, default=20_000)
    parser.add_argument("--tolerance", type=float, default=0.01, help="kinematic tolerance (mm)")
    args = parser.parse_args(argv)
    result = {
        "benchmark": "post",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "throughput": throughput(args.sizes),
        "kinematic_error": kinematic_errors(args.error_poses, args.tolerance),
        "example1": example1_pipeline(sorted(BUILTIN_MACHINES)),
    }
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
