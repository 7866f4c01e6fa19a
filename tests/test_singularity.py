"""Near the singular direction: no spin of the primary axis, windup within one turn, unwinding.

The jobs run the real stages up to the kinematics stage. The checks are on the
joints the stage hands to the posts (what the machine is asked to do) and on
the tool axes it writes back to the CL path.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from _gcode import toolpath_from, unit_axes
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.job import load_job_text
from csfc_core.contracts.model import MoveKind
from csfc_core.contracts.registry import default_registry
from csfc_core.drivers.pipeline import run_job
from csfc_core.stages.kinematic_error import solve_joints
from csfc_core.stages.singularity import hold_near_singular
from csfc_machines.plugin import builtin_kinematics

#: A zigzag over a spherical cap (R = 60 mm) with lead 0 (the tool along the normal): the track
#: next to the top passes 0.1 mm from it, within 0.1 deg of the vertical, where C of an A/C table
#: is undefined; everywhere else the normal leans by asin(r / R).
CROSSING_JOB = """\
[surface]
kind = "expression"
x = "40*u - 20.1"
y = "40*v - 20"
z = "sqrt(3600 - (40*u - 20.1)**2 - (40*v - 20)**2) - 60"

[cutter]
kind = "ball"
radius = 2.0

[tolerance]
scallop = 0.3
# The kinematic refinement's points at the scallop tolerance (the default before it became a
# quarter of it): the swings below are measured over the poses within 3 deg of the vertical, and
# more of them sample more of the azimuth's natural turn on the track 1 mm from the top.
kinematic = 0.3

[orientation]
lead = 0.0

[grid]
generator = "iso-parametric"
shape = [24, 12]

[path]
strategy = "zigzag"

[machine]
model = "xyzac-trt"
"""


def crossing(cone: float):
    registry = default_registry()
    job = load_job_text(CROSSING_JOB + f"singular_cone = {cone}\n", source="job.toml", base_dir=Path("."),
                        registry=registry)
    state = run_job(job, registry, until="kinematics", plots=False)
    return state.path, state.joints, state.report["kinematics"]


def near_vertical_swings(path, joints, within_deg: float = 3.0) -> float:
    """Largest C turn (deg) over a run of consecutive poses whose tool axes stay within
    ``within_deg`` of the C axis: what the table spins while the tool hardly turns."""
    polar = np.degrees(np.arccos(np.clip(path.axes[:, 2], -1, 1)))
    near = np.append(polar < within_deg, False)
    c, worst, start = joints[:, 4], 0.0, None
    for k, flag in enumerate(near.tolist()):
        if flag and start is None:
            start = k
        elif not flag and start is not None:
            worst, start = max(worst, float(np.ptp(c[start:k]))), None
    return worst


def test_without_the_hold_the_c_axis_spins_near_the_top():
    """The baseline the hold is for: along the track 0.1 mm from the top the normal's azimuth turns
    by 2 atan(3.1 / 0.1) = 176 deg while it stays within 3 deg of the vertical (r < 3.1 mm);
    the poses there sample most of it."""
    path, joints, _ = crossing(0.0)
    assert near_vertical_swings(path, joints) > 120.0


def test_crossing_the_singular_direction_does_not_spin_c():
    path, joints, report = crossing(2.0)
    assert report["held_poses"] > 0
    assert near_vertical_swings(path, joints) <= 90.0 + 1e-6  # at most a quarter turn per crossing
    c = joints[:, 4]
    assert np.abs(c - c[0]).max() <= 360.0  # within one turn of its start
    one_turn(builtin_kinematics("xyzac-trt")).inverse(path.tips, path.axes)  # a one-turn table runs it
    assert report["rotary"]["C"]["range_deg"] == pytest.approx(float(np.ptp(c)))
    # The machine really takes these axes: FK of the joints gives the CL path the verifier sees.
    tips, axes = builtin_kinematics("xyzac-trt").forward(joints)
    np.testing.assert_allclose(tips, path.tips, atol=1e-9)
    np.testing.assert_allclose(axes, path.axes, atol=1e-9)
    # The tool axis moved by less than the cone, and the kinematic error is within tolerance.
    assert 0.0 < report["max_held_axis_change_deg"] < 2.0
    assert report["segments_over_tolerance"] == 0 and report["max_error_mm"] <= report["tolerance_mm"]


def test_hold_keeps_poses_outside_the_cone_and_bounds_the_change():
    rng = np.random.default_rng(7)
    polar = np.concatenate([[10.0], rng.uniform(0.0, 1.5, 30), [10.0]])
    azimuth = rng.uniform(-180, 180, 32)
    K = unit_axes(polar, azimuth)
    tips = np.column_stack([np.arange(32.0), np.zeros(32), np.zeros(32)])
    new, held = hold_near_singular(tips, K, np.array([0.0, 0.0, 1.0]), np.radians(2.0))
    assert held.tolist() == [False] + [True] * 30 + [False]
    np.testing.assert_array_equal(new[~held], K[~held])
    change = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", new, K), -1, 1)))
    assert np.all(change <= polar + 1e-9)  # never more than the pose's angle from the singular axis
    np.testing.assert_allclose(np.linalg.norm(new, axis=1), 1.0)


def one_turn(kin):
    """The machine with its continuous C allowed one turn from its start (the machine-file default)."""
    from dataclasses import replace

    from csfc_machines.kinematics import kinematics_for

    rotary = tuple(replace(r, turns=1.0) if r.limits_deg is None else r for r in kin.machine.rotary)
    out = kinematics_for(replace(kin.machine, rotary=rotary))
    out.singular_cone_deg = kin.singular_cone_deg
    return out


def test_a_continuous_axis_is_unwound_at_an_air_move():
    """Two cuts, each turning the tool axis once around C; between them a rapid: the second cut
    starts a whole turn back, so C stays within one turn of its start."""
    az = np.linspace(0.0, 330.0, 12)
    one = unit_axes(np.full(12, 20.0), az)
    axes = np.vstack([one, one[-1:], one[:1], one])
    n = len(axes)
    tips = np.column_stack([np.linspace(0, 30, n), np.zeros(n), np.zeros(n)])
    kinds = [MoveKind.RAPID] + [MoveKind.FEED] * 11 + [MoveKind.RETRACT, MoveKind.RAPID] + [MoveKind.FEED] * 12
    path = toolpath_from(tips, axes, kinds)
    kin = one_turn(builtin_kinematics("xyzac-trt", singular_cone=0.0))
    _, joints, _ = solve_joints(path, kin)
    c = joints[:, 4]
    assert np.ptp(c[:12]) == pytest.approx(330.0, abs=1e-6)
    assert np.abs(c - c[0]).max() <= 330.0 + 1e-6
    # Without the air move the same axes wind past the machine's one turn: an error naming the point.
    kinds_no_air = [MoveKind.RAPID] + [MoveKind.FEED] * (n - 1)
    with pytest.raises(InputError, match=r"point \d+: C = .* winds more than 1 turn"):
        solve_joints(toolpath_from(tips, axes, kinds_no_air), kin)


def written_program(job_text: str):
    """The LinuxCNC program of a job (stages up to the post) read back independently, with the
    tool axes its joints give on the job's machine."""
    from _gcode import parse_gcode

    registry = default_registry()
    job = load_job_text(job_text, source="job.toml", base_dir=Path("."), registry=registry)
    state = run_job(job, registry, until="post", plots=False)
    moves = parse_gcode(state.outputs.files["job.ngc"].decode())
    q = np.array([m.vector(("X", "Y", "Z", "A", "C")) for m in moves])
    known = np.isfinite(q).all(axis=1)
    q, feed = q[known], np.array([m.motion == "G1" for m in moves])[known]
    _, axes = state.kinematics.forward(q)
    return q, feed, axes, state.report["kinematics"]


def test_the_written_crossing_program_holds_c_and_stays_within_one_turn():
    """The crossing job with the automatic singular cone (a ball end: re-tilted about its centre),
    read from the program: C stays within one turn of its start, and no run of poses inside the
    cone turns it by more than the quarter turn a crossing allows (the unheld IK turns it by 120+ deg
    within 3 deg of the vertical, see above)."""
    q, feed, axes, report = written_program(CROSSING_JOB)
    c = q[:, 4]
    assert np.abs(c - c[0]).max() <= 360.0
    polar = np.degrees(np.arccos(np.clip(axes[:, 2], -1, 1)))
    near = polar < report["singular_cone_deg"]
    runs = np.split(np.arange(len(c)), np.flatnonzero(np.diff(near.astype(int))) + 1)
    swings = [float(np.ptp(c[r])) for r in runs if near[r[0]] and len(r) > 1]
    assert swings and max(swings) <= 90.0 + 1e-6
    # Where the track passes through the cone, A changes sign instead of C turning half a turn.
    assert np.abs(np.diff(c)[feed[1:]]).max() < 90.0
    assert report["windup"]["unwind_retracts"] == 0  # a zigzag's turns alternate: no windup


def test_a_winding_path_is_cut_and_unwound_in_the_air(tmp_path):
    """A spiral over a bump with the tool led 2 deg along the feed: C follows the feed round the
    loops and would wind past the table's one turn; the kinematics cuts the path, and the written
    program turns C by whole turns only in G0 moves, stays within one turn of its start, and
    leaves no part of the cut out: it machines what the same path on a 100-turn table does."""
    from _gcode import parse_gcode
    from _jobs import BUMP_JOB
    from csfc_machines.machine_file import MACHINES_DIR

    text = (MACHINES_DIR / "xyzac-trt.toml").read_text()
    (tmp_path / "wound.toml").write_text(text.replace("turns = 1.0", "turns = 100.0").replace(
        'name = "xyzac-trt"', 'name = "wound"'))
    registry = default_registry()
    spiral = BUMP_JOB + '\n[path]\nstrategy = "spiral"\n'
    runs = {}
    for name, extra in (("one", ""), ("hundred", '\n[machine]\nmodel = "file"\nfile = "wound.toml"\n')):
        job = load_job_text(spiral + extra, source="job.toml", base_dir=tmp_path, registry=registry)
        runs[name] = run_job(job, registry, plots=False)
    one, hundred = runs["one"], runs["hundred"]
    assert one.report["kinematics"]["windup"]["unwind_retracts"] >= 1
    assert hundred.report["kinematics"]["windup"]["unwind_retracts"] == 0
    assert np.ptp(hundred.joints[:, 4]) > 360.0  # the path winds more than a turn
    moves = parse_gcode(one.outputs.files["job.ngc"].decode())
    c = np.array([m.position.get("C", np.nan) for m in moves])
    known = np.isfinite(c)
    c, rapid = c[known], np.array([m.motion == "G0" for m in moves])[known]
    assert np.abs(c - c[0]).max() <= 360.0
    step = np.abs(np.diff(c))
    assert step[~rapid[1:]].max() < 180.0  # feed moves never unwind
    assert step[rapid[1:]].max() >= 300.0  # the unwinding: in the air
    a, b = (r.report["verification"]["judged"] for r in (one, hundred))
    assert a["uncut_samples"] == b["uncut_samples"]
    assert a["over_tolerance_fraction"] == pytest.approx(b["over_tolerance_fraction"], abs=1e-3)
    assert a["max_scallop_mm"] == pytest.approx(b["max_scallop_mm"], rel=0.02)


def test_a_retract_inside_the_cone_does_not_turn_the_primary_axis():
    """A feed enters the cone and the path retracts there (along the held tool axis), rapids across
    and plunges back into the cone, leaving it 80 deg further round. The air moves do not stretch
    the run: C is constant along the retract and the plunge (the tool axis is) and turns only in
    the rapids, where a continuous axis is unwound (it used to turn along the retract's length,
    where no unwinding happens, and an unwinding cut there only moved on along the retract)."""
    kinds = ([MoveKind.RAPID, MoveKind.PLUNGE] + [MoveKind.FEED] * 4 + [MoveKind.RETRACT] * 3 + [MoveKind.RAPID] * 2
             + [MoveKind.PLUNGE] * 3 + [MoveKind.FEED] * 4)
    polar = np.array([5.0, 5.0, 5.0, 1.0, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 1.0, 5.0, 5.0])
    azimuth = np.array([0.0] * 6 + [0.0] * 3 + [80.0] * 9)
    axes = unit_axes(polar, azimuth)
    z = np.array([9.0, 1.0, 0.0, 0, 0, 0, 1, 3, 9, 9, 9, 3, 1, 0, 0, 0, 0, 0])
    x = np.array([0.0, 0, 0, 1, 2, 3, 3, 3, 3, 6, 6, 6, 6, 6, 7, 8, 9, 10])
    tips = np.column_stack([x, np.zeros(len(x)), z])
    path = toolpath_from(tips, axes, kinds)
    kin = builtin_kinematics("xyzac-trt", singular_cone=3.0)
    held_path, joints, held = solve_joints(path, kin)
    assert held > 0
    c = joints[:, 4]
    kinds = np.asarray(kinds)
    for kind in (MoveKind.RETRACT, MoveKind.PLUNGE):
        moves = np.flatnonzero(kinds[1:] == kind) + 1  # moves ending at these points
        np.testing.assert_allclose(c[moves], c[moves - 1], atol=1e-9)
    assert np.abs(np.diff(c)[kinds[1:] == MoveKind.RAPID]).max() > 10.0  # the turn is made in the air
    tips_fk, axes_fk = kin.forward(joints)
    np.testing.assert_allclose(tips_fk, held_path.tips, atol=1e-9)
    np.testing.assert_allclose(axes_fk, held_path.axes, atol=1e-9)


#: A ripple dome (80 x 60 mm, 8 mm high) machined with a ball end along the tool normal (lead 0) on
#: a harmonic grid and an adaptive SFC: the path keeps crossing the top, where the A/C table's C is
#: undefined, and circles it, winding C. A scaled-down benchmarks/jobs/dome_ball.toml.
DOME_JOB = """\
[surface]
kind = "expression"
x = "80*u - 40"
y = "60*v - 30"
z = "8*(1 - ((80*u - 40)/50)**2 - ((60*v - 30)/40.02)**2) + 0.4*sin(0.5*(80*u - 40))*sin(0.5*(60*v - 30))"
u = [0.0, 1.0]
v = [0.0, 1.0]

[cutter]
kind = "ball"
radius = 4.0

[tolerance]
scallop = 0.2

[grid]
generator = "harmonic"

[path]
strategy = "adaptive-sfc"

[machine]
model = "xyzac-trt"
"""


def test_the_written_dome_program_winds_c_within_one_turn():
    """The dome's path winds C around the singular direction by several turns (the kinematics cuts
    it for unwinding) and crosses the cone at links: the run succeeds (it used to fail with ``C ...
    winds more than 1 turn(s)``), and in the written program C stays within one turn of its start,
    unwinds only in G0 moves and turns by at most the machine's speed limit on any move."""
    q, feed, axes, report = written_program(DOME_JOB)
    c = q[:, 4]
    assert report["windup"]["unwind_retracts"] >= 1
    assert np.abs(c - c[0]).max() <= 360.0
    step = np.abs(np.diff(c))
    assert step[feed[1:]].max() < 90.0  # no spin and no unwinding while feeding
    assert report["rotary"]["C"]["max_speed_deg_min"] <= report["rotary"]["C"]["limit_deg_min"] * (1 + 1e-9)
    assert report["segments_over_tolerance"] == 0


def test_a_piece_wholly_inside_the_cone_holds_the_line_before_it():
    """Rapids land inside the cone and leave a piece of the path with no pose outside it: its axes
    stay finite and tilt on the line of the last exact pose before it (that pose's azimuth)."""
    polar = np.array([10.0, 8.0, 1.0, 1.0, 1.0, 1.0, 8.0])
    azimuth = np.array([30.0, 40.0, 100.0, 170.0, -60.0, 0.0, 0.0])
    K = unit_axes(polar, azimuth)
    tips = np.column_stack([np.arange(7.0), np.zeros(7), np.zeros(7)])
    new, held = hold_near_singular(tips, K, np.array([0.0, 0.0, 1.0]), np.radians(2.0), breaks=np.array([2, 5]))
    assert held.tolist() == [False, False, True, True, True, True, False]
    assert np.isfinite(new).all()
    line = np.degrees(np.arctan2(new[2:5, 1], new[2:5, 0]))
    np.testing.assert_allclose(np.mod(line - 40.0 + 90.0, 180.0) - 90.0, 0.0, atol=1e-9)
    # The pose at 5 starts a piece that has a pose outside: it holds that pose's line (azimuth 0).
    assert abs(np.mod(np.degrees(np.arctan2(new[5, 1], new[5, 0])) + 90.0, 180.0) - 90.0) < 1e-9
