"""Joint-space verification: the program read back as the controller's moves, the joints
interpolated linearly, mapped through the machine's forward kinematics and machined virtually."""

from __future__ import annotations

import json

import numpy as np
import pytest

from _gcode import parse_canon, require_rs274
from _jobs import SMALL_JOB
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.registry import default_registry
from csfc_core.stages.joint_space import deviation, executed_path, poses_along
from csfc_post.rs274_reader import read_rs274

REGISTRY = default_registry()


def machine(name: str):
    return REGISTRY.load("machine", name)().build({})


@pytest.fixture(scope="module")
def small_program(tmp_path_factory):
    """The small job run with its program written (verification skipped: the tests verify)."""
    from csfc_core.drivers.cli import main

    folder = tmp_path_factory.mktemp("joint")
    (folder / "small.toml").write_text(SMALL_JOB)
    assert main(["run", str(folder / "small.toml"), "--out", str(folder / "out"), "--no-verify"]) == 0
    return folder


# ------------------------------------------------------------------ the reader
def test_the_reader_gives_the_moves_rs274_makes(small_program, tmp_path):
    from test_post_linuxcnc import run_rs274

    require_rs274()
    program = (small_program / "out" / "small.ngc").read_bytes()
    mine = read_rs274(program, "small.ngc")
    canon = parse_canon(run_rs274(tmp_path, program))
    # rs274 starts at 0 and also reports the first G0 Z (X, Y unknown to csfc) and the G53 homing.
    assert canon[0][0] == "STRAIGHT_TRAVERSE" and canon[0][1][:2].tolist() == [0.0, 0.0]
    interpreted = canon[1 : 1 + len(mine)]
    assert len(interpreted) == len(mine) == len(canon) - 4
    np.testing.assert_allclose(np.array([c[1] for c in interpreted])[:, [0, 1, 2, 3, 5]],
                               mine.positions[:, [0, 1, 2, 3, 5]], atol=5.001e-5)  # canon: 4 decimals
    assert [c[0] == "STRAIGHT_TRAVERSE" for c in interpreted] == mine.rapid.tolist()


def test_the_reader_reads_inch_and_incremental_programs():
    m = read_rs274(b"G20 G90\nG0 X1 Y0 Z2 A0 C0\nG91 G1 X0.5 C10 F5\nM30\n", "i.nc")
    np.testing.assert_allclose(m.positions[:, [0, 2, 5]], [[25.4, 50.8, 0.0], [38.1, 50.8, 10.0]])


@pytest.mark.parametrize("text, message", [
    (b"G0 X0 Y0 Z5 A0 C0\nG2 X1 Y1 I1 J0\n", "line 2: G2 is not read"),
    (b"G0 X0 Y0 Z5 A0 C0\nG1 U3 F10\n", "line 2: the word U3 is not read"),
    (b"#1 = 3\n", "line 1: cannot read"),
])
def test_the_reader_refuses_what_it_does_not_follow(text, message):
    with pytest.raises(InputError, match=message):
        read_rs274(text, "p.ngc")


def test_a_program_moving_an_axis_the_machine_lacks_is_refused():
    m = read_rs274(b"G0 X0 Y0 Z5 A0 B10 C0\nM2\n", "p.ngc")
    with pytest.raises(InputError, match="line 1: B is programmed but the machine has rotary axes A, C"):
        m.joints(("A", "C"))


# --------------------------------------------------------- deviation, closed forms
def test_an_a_turn_about_a_tip_off_the_axis_deviates_by_its_sagitta():
    kin = machine("xyzac-trt")  # pivot at the origin: the tip 10 mm above the A axis
    J = np.array([[0.0, 0.0, 10.0, 0.0, 0.0], [0.0, 0.0, 10.0, 60.0, 0.0]])
    tip, axis = deviation(kin, J, np.array([True, False]), tcp=False)
    assert tip[1] == pytest.approx(10.0 * (1.0 - np.cos(np.radians(30.0))), rel=1e-9)
    assert axis[1] == pytest.approx(0.0, abs=1e-9)  # A alone turns the axis on a great circle


def test_under_tcp_the_tip_is_straight_and_the_axis_follows_the_angles():
    kin = machine("xyzac-trt")
    J = np.array([[0.0, 0.0, 0.0, 30.0, 0.0], [5.0, 0.0, 0.0, 30.0, 180.0]])
    tip, axis = deviation(kin, J, np.array([True, False]), tcp=True)
    # C turns the axis on the 30-degree cone; the great circle between its ends passes through +Z.
    assert tip[1] <= 1e-12 and axis[1] == pytest.approx(30.0, rel=1e-9)


def test_the_executed_path_stays_within_a_micrometre_of_the_joint_curve():
    kin = machine("xyzac-trt")
    J = np.array([[20.0, 0.0, 0.0, 0.0, 0.0], [20.0, 0.0, 0.0, 0.0, 40.0]])
    rapid = np.array([True, False])
    tip, axis = deviation(kin, J, rapid, tcp=False)
    path, row = executed_path(kin, J, rapid, tip, axis, tcp=False, lever=6.0)
    # The tip runs on the circle of radius 20 about the C axis: the pieces' middles lie inside it
    # by their sagitta, at most the piece tolerance.
    mids = 0.5 * (path.tips[1:] + path.tips[:-1])
    assert 20.0 - np.linalg.norm(mids[:, :2], axis=1).min() <= 1e-3
    np.testing.assert_allclose(np.linalg.norm(path.tips[:, :2], axis=1), 20.0)
    assert row.tolist() == [0] + [1] * (len(path) - 1)
    assert np.allclose(path.tips[-1], poses_along(kin, J[1:], False)[0][0])


# --------------------------------------------------------------------- runs
def test_csfc_run_verifies_the_program_in_joint_space(tmp_path, cli):
    (tmp_path / "small.toml").write_text(SMALL_JOB)
    result = cli("run", tmp_path / "small.toml", "--out", tmp_path / "out")
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    joint = report["joint_space"]
    assert joint["status"] == "done" and joint["program"] == "small.ngc"
    # The program's deviation (golden-refined, from the text) is the kinematics stage's (12 samples
    # per move, internal joints) to the refinement and rounding.
    assert joint["max_deviation_mm"] == pytest.approx(report["kinematics"]["max_error_mm"], rel=0.01, abs=1e-3)
    assert joint["max_deviation_mm"] <= joint["deviation_limit_mm"]
    assert "joint_space" in report["verdict"]
    assert result.code == (0 if report["verdict"]["status"] == "pass" else 3)


def test_joint_moves_that_leave_the_cl_path_fail_with_the_deviation(tmp_path, cli):
    # A program written with refinement in effect disabled (50 mm kinematic and gouge tolerances: the
    # joints may leave the CL moves and sink towards the surface by that much), verified against the
    # job's own tolerances: the C turns over long moves swing the tip off the CL moves.
    loose = SMALL_JOB.replace("scallop = 0.2", "scallop = 0.2\nkinematic = 50.0").replace(
        "lead = 2.0", "lead = 2.0\ngouge_tolerance = 50.0")
    (tmp_path / "loose.toml").write_text(loose)
    (tmp_path / "small.toml").write_text(SMALL_JOB)
    assert cli("run", tmp_path / "loose.toml", "--out", tmp_path / "loose", "--no-verify").code == 0
    stage = json.loads((tmp_path / "loose" / "report.json").read_text())["kinematics"]
    assert stage["points_added"] == 0
    result = cli("verify", tmp_path / "small.toml", tmp_path / "loose" / "loose.ngc", "--out", tmp_path / "v")
    assert result.code == 3
    report = json.loads((tmp_path / "v" / "verify.json").read_text())
    assert report["max_deviation_mm"] == pytest.approx(stage["max_error_mm"], rel=0.01)
    assert report["max_deviation_mm"] > 0.2
    line = report["max_deviation_line"]
    assert f"joint-space deviation {report['max_deviation_mm']:.4g} mm over the limit" in result.err
    assert f"at line {line} of" in result.err
    # The line named is a feed move of the program.
    text = (tmp_path / "loose" / "loose.ngc").read_text().splitlines()
    assert text[line - 1].startswith(("G1", "X", "Y", "Z", "A", "C"))


@pytest.mark.parametrize("scallop, gouge, status", [(0.105, 0.004, "pass"), (0.115, 0.004, "fail"), (0.05, 0.006, "fail")])
def test_the_executed_motion_is_judged_by_the_cl_paths_own_limits(scallop, gouge, status):
    """The surface the machine leaves must be within the tolerances: no allowance for the joints'
    deviation (which the kinematics stage bounds) is added to the scallop or gouge limit."""
    from csfc_core.stages.verdict import judge

    clean = {"judged": {"max_scallop_mm": 0.05, "uncut_samples": 0}, "scallop_limit_mm": 0.11, "max_gouge_mm": 0.0}
    executed = {"judged": {"max_scallop_mm": scallop, "uncut_samples": 0}, "scallop_limit_mm": 0.11,
                "max_gouge_mm": gouge}
    joint = {"status": "done", "verification": executed, "max_deviation_mm": 0.09, "deviation_limit_mm": 0.101,
             "program": "job.ngc", "max_deviation_line": 7, "moves_over_deviation": 0}
    verdict = judge(clean, scallop=0.1, gouge_limit=0.005, joint_space=joint)
    assert verdict["status"] == status
    assert all(r.startswith("joint space: ") for r in verdict["reasons"])
    assert verdict["joint_space"]["max_gouge_mm"] == gouge
