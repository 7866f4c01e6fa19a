"""Every built-in example on every built-in machine: the LinuxCNC program LinuxCNC accepts, its
moves within the machine's axis limits - speeds, travels, rotary limits and turns - read back from
the written text, and the motion its joints make verified in joint space.

Each example is oriented once; each machine then runs the stages that depend on it (approach,
kinematics with its refinement, post) on a copy of that state, as ``csfc run`` would.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from _gcode import parse_canon, parse_gcode
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers import steps
from csfc_core.drivers.pipeline import run_job
from csfc_machines.plugin import BUILTIN_MACHINES
from test_post_linuxcnc import run_rs274

REGISTRY = default_registry()
EXAMPLES = REGISTRY.names("example")


@pytest.fixture(scope="module")
def oriented():
    """Each example's state after the orientation stage (the machine-independent part of a run)."""
    out = {}
    for name in EXAMPLES:
        text = REGISTRY.load("example", name).text
        job = load_job_text(text, source=f"{name}.toml", base_dir=Path("."), registry=REGISTRY, name=name)
        out[name] = run_job(job, REGISTRY, until="orient", plots=False)
    return out


def program_for(state, machine: str):
    """The LinuxCNC program of an oriented example on ``machine``, and the state after the post."""
    run = copy.copy(state)
    run.report = copy.deepcopy(state.report)
    run.outputs = copy.deepcopy(state.outputs)
    run.job = state.job.with_overrides(REGISTRY, machine={"model": machine})
    steps.kinematics_stage(run)
    steps.post_stage(run)
    return run.outputs.files[f"{run.job.name}.ngc"], run


@pytest.mark.parametrize("machine", sorted(BUILTIN_MACHINES))
def test_every_example_program_runs_in_rs274_within_the_axis_limits(oriented, machine, tmp_path):
    for name, state in oriented.items():
        program, run = program_for(state, machine)
        folder = tmp_path / name
        folder.mkdir()
        canon = parse_canon(run_rs274(folder, program))
        moves = parse_gcode(program.decode())
        assert len(canon) == len(moves)  # every block we write is one interpreter motion
        kin = run.kinematics
        kinematics = run.report["kinematics"]
        assert kinematics["segments_over_tolerance"] == 0, f"{name} on {machine}: {kinematics.get('worst_segment')}"
        for letter, motion in kinematics["rotary"].items():
            assert motion["max_speed_deg_min"] <= kin.machine.velocity[letter] * (1 + 1e-9)
        if kin.machine.tcp:  # part coordinates: tests/test_axis_limits.py reads those back through the chain
            continue
        names = ("X", "Y", "Z", *kin.letters)
        velocity = np.array([kin.machine.velocity[a] for a in names])
        q = np.array([m.vector(names) for m in moves])
        feed_moves = np.array([m.motion == "G1" for m in moves])[1:]
        minutes = np.array([1.0 / m.feed if m.motion == "G1" else np.nan for m in moves])[1:]
        load = (np.abs(np.diff(q, axis=0))[feed_moves] / minutes[feed_moves, None] / velocity).max()
        assert load <= 1.0 + 1e-9, f"{name} on {machine}: an axis at {load:.4f} x its limit"
        travel = kin.machine.linear_limits_mm
        for col, axis in enumerate("XYZ"):
            assert travel[axis][0] - 1e-9 <= np.nanmin(q[:, col]) and np.nanmax(q[:, col]) <= travel[axis][1] + 1e-9
        for col, rotary in zip((3, 4), sorted(kin.machine.rotary, key=lambda r: r.letter)):
            angles = q[np.isfinite(q[:, col]), col]
            if rotary.limits_deg is not None:
                low, high = rotary.limits_deg
                assert low - 1e-9 <= angles.min() and angles.max() <= high + 1e-9, f"{name} on {machine}: {rotary.letter}"
            else:  # a continuous axis within its turns of where the program starts it
                assert np.abs(angles - angles[0]).max() <= 360.0 * rotary.turns + 1e-6, f"{name} on {machine}"


#: Coarse virtual machining for the joint-space runs (1 mm samples, no peak sharpening): the test
#: is about the motion the program makes, which the deviation measures exactly.
COARSE = {"spacing": 1.0, "refine_peaks": 0}


@pytest.mark.parametrize("machine", sorted(BUILTIN_MACHINES))
def test_every_example_program_passes_joint_space_verification(oriented, machine):
    from dataclasses import replace

    from csfc_core.stages.verdict import judge_program

    for name, state in oriented.items():
        program, run = program_for(state, machine)
        job = run.job.with_overrides(REGISTRY, verify=COARSE)
        motion = REGISTRY.load("post", "linuxcnc")().read_motion(program, f"{name}.ngc")
        report, _ = steps.verify_program_motion(replace(run.setup, job=job), motion, run.kinematics, REGISTRY)
        # The program's moves, read from its text, are the kinematics stage's rows (start and end
        # rows added), and their deviation is the one the stage refined within its tolerance.
        assert report["moves"] == len(run.path) + 2
        assert report["max_deviation_mm"] <= report["deviation_limit_mm"], f"{name} on {machine}"
        verdict = judge_program(report, scallop=job.scallop, gouge_limit=job.chord_tolerance)
        assert verdict["status"] == "pass", f"{name} on {machine}: {verdict['reasons']}"
