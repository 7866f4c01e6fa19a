"""Where a run's time goes: every stage of one job under cProfile, as JSON.

The job runs in this interpreter, stage by stage as ``csfc run`` runs it
(:data:`csfc_core.drivers.pipeline.STAGES`), each stage under its own
:class:`cProfile.Profile`. For each stage the JSON gives its wall and CPU time
and the functions that took the most of it: ``cumulative`` (csfc's own
functions, by time including their callees, leaving out those that are just
the stage itself) and ``own`` (any function, by time in its own body, numpy's
and scipy's C functions included). ``start_s`` is the time to import csfc and
load its plugins, ``write_s`` the time to make the run's report files (the
pictures, report.html).

The verifier and the strip model run chunks on threads; cProfile sees only the
main thread, so the profile is taken with ``CSFC_THREADS=1`` (set here unless
given): the stage times are then those of one core. Run from the repository
root::

    python benchmarks/profile_stages.py [--job unimodal] [--top 8] [--tree DIR]

``--tree DIR`` profiles the csfc source tree in ``DIR`` (an older checkout)
instead, in a child interpreter with that tree first on ``PYTHONPATH``.
Function names are ``file:line(name)`` with files relative to the tree (or to
``site-packages``), never this machine's paths.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _where(filename: str, root: Path) -> str:
    """A function's file without this machine's folders."""
    path = Path(filename)
    try:
        return path.resolve().relative_to(root).as_posix()
    except ValueError:
        pass
    parts = path.parts
    if "site-packages" in parts:
        return "/".join(parts[parts.index("site-packages") + 1 :])
    return path.name


def _label(key: tuple, root: Path) -> str:
    filename, line, name = key
    if filename == "~":  # a built-in (C) function: cProfile names it in full
        return name
    return f"{_where(filename, root)}:{line}({name})"


def top_functions(profile: cProfile.Profile, wall: float, root: Path, count: int) -> dict[str, list[dict]]:
    """The ``count`` csfc functions with the largest cumulative time below the stage's own
    (wrappers that take all of it are left out) and the ``count`` with the largest own time."""
    stats = pstats.Stats(profile).stats  # {key: (primitive calls, calls, own, cumulative, callers)}
    rows = [(key, calls, own, cum) for key, (_, calls, own, cum, _) in stats.items()]

    def ours(key: tuple) -> bool:
        try:
            Path(key[0]).resolve().relative_to(root)
        except ValueError:
            return False
        return "benchmarks" not in Path(key[0]).parts

    cumulative = sorted((r for r in rows if ours(r[0]) and r[3] < 0.97 * wall), key=lambda r: -r[3])[:count]
    own = sorted(rows, key=lambda r: -r[2])[:count]

    def entry(r) -> dict:
        return {"function": _label(r[0], root), "calls": int(r[1]), "own_s": round(r[2], 3), "cumulative_s": round(r[3], 3)}

    return {"cumulative": [entry(r) for r in cumulative], "own": [entry(r) for r in own]}


def profile_job(job_name: str, count: int) -> dict:
    """Run ``job_name`` (a built-in example or a job file) stage by stage under cProfile."""
    start = time.perf_counter()
    from csfc_core.contracts.job import load_job_text
    from csfc_core.contracts.registry import default_registry
    from csfc_core.drivers import pipeline
    from csfc_core.drivers.run_state import RunState

    registry = default_registry()
    registry.load("example", "unimodal")  # plugin loading counts as start-up
    start_s = time.perf_counter() - start
    root = Path(pipeline.__file__).resolve().parents[2]
    if Path(job_name).is_file():
        from csfc_core.contracts.job import load_job

        job = load_job(Path(job_name), registry=registry)
    else:
        example = registry.load("example", job_name)
        job = load_job_text(example.text, source=f"{job_name}.toml", base_dir=Path.cwd(), registry=registry,
                            name=job_name)
    state = RunState(job, registry, plots=job["output"]["plots"], verify=True)
    state.redraws_path = True  # as run_job sets it for a whole run (an older tree ignores it)
    stages = []
    for index, row in enumerate(pipeline.STAGES):
        if row.wanted is not None and not row.wanted(state):
            continue
        profile = cProfile.Profile()
        clock, cpu = time.perf_counter(), time.process_time()
        profile.enable()
        row.run(state)
        profile.disable()
        wall, used = time.perf_counter() - clock, time.process_time() - cpu
        stages.append({"stage": row.name, "wall_s": round(wall, 3), "cpu_s": round(used, 3),
                       **top_functions(profile, wall, root, count)})
    clock = time.perf_counter()
    pipeline._finish(state)
    write_s = time.perf_counter() - clock
    counts = {
        "grid_nodes": state.report.get("grid", {}).get("nodes"),
        "adaptation_steps": state.report.get("grid", {}).get("iterations"),
        "refinement_stages": state.report.get("grid", {}).get("refinement_stages"),
        "swept_sweeps": state.report.get("strip", {}).get("sweeps"),
        "verification_samples": state.report.get("verification", {}).get("samples"),
        "verification_sub_poses": state.report.get("verification", {}).get("sub_poses"),
        "verification_pairs": state.report.get("verification", {}).get("pairs"),
        "joint_space_points": state.report.get("joint_space", {}).get("points_verified"),
        "joint_space_sub_poses": state.report.get("joint_space", {}).get("verification", {}).get("sub_poses"),
        "joint_space_pairs": state.report.get("joint_space", {}).get("verification", {}).get("pairs"),
        "verdict": state.report.get("verdict", {}).get("status"),
    }
    return {"job": job_name, "threads": os.environ.get("CSFC_THREADS"), "start_s": round(start_s, 3),
            "write_s": round(write_s, 3), "stages": stages, "counts": counts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--job", default="unimodal", help="a built-in example or a job file (default: unimodal)")
    parser.add_argument("--top", type=int, default=8, help="functions listed per stage and kind")
    parser.add_argument("--tree", type=Path, help="profile the csfc source tree in this folder")
    args = parser.parse_args()
    if args.tree is not None:  # the same script, in a child that imports the other tree
        sys.path.insert(0, str(HERE))
        from pipeline import tree_commit, tree_environment

        tree = args.tree.resolve()
        env = tree_environment(tree)
        env.setdefault("CSFC_THREADS", "1")
        done = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--job", args.job, "--top", str(args.top)],
                              env=env, cwd=tree, capture_output=True, text=True, check=True)
        result = json.loads(done.stdout)
        result["tree"] = tree_commit(tree)
        print(json.dumps(result, indent=2))
        return
    os.environ.setdefault("CSFC_THREADS", "1")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    result = profile_job(args.job, args.top)
    result["load_average"] = None if load is None else round(load, 2)
    result["tree"] = "this tree"
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
