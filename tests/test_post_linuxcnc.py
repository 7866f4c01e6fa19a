"""LinuxCNC and Fanuc G-code: accepted by rs274, one motion per CL pose, read back through FK."""

from __future__ import annotations

import os
import subprocess

import numpy as np
import pytest

from _gcode import parse_canon, parse_gcode, require_rs274, sample_request, sample_toolpath
from csfc_core.contracts.model import MoveKind
from csfc_machines.plugin import BUILTIN_MACHINES, builtin_kinematics
from csfc_post.gcode import FanucPost, LinuxcncPost

#: Motion blocks around the path: retract + position above pose 0 before it, retract after it.
PROLOGUE_MOVES, EPILOGUE_MOVES = 2, 1

CASES = [(name, tcp) for name in sorted(BUILTIN_MACHINES) for tcp in (False, True)]


def run_rs274(tmp_path, program: bytes) -> str:
    """Interpret ``program`` with LinuxCNC's rs274 -g; the canon text (fails on any error)."""
    require_rs274()
    home = tmp_path / "home"
    home.mkdir(exist_ok=True)  # rs274 writes $HOME/.tool.mmap: one HOME per run
    source, canon = tmp_path / "program.ngc", tmp_path / "program.canon"
    source.write_bytes(program)
    done = subprocess.run(
        ["rs274", "-g", str(source), str(canon)],
        env={**os.environ, "HOME": str(home)},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip() in ("", "executing"), done.stderr  # no error text
    return canon.read_text()


def check_poses(kin, tcp, xyz, angles, tips, axes, *, tip_tol, axis_tol):
    """Programmed coordinates -> CL poses: FK for joints, identity for TCP part coordinates."""
    joints = np.column_stack([xyz, angles])
    t, k = kin.forward(joints)
    if tcp:
        t = xyz
    np.testing.assert_allclose(t, tips, atol=tip_tol, rtol=0)
    np.testing.assert_allclose(k, axes, atol=axis_tol, rtol=0)


@pytest.mark.parametrize("name, tcp", CASES)
def test_linuxcnc_program_runs_in_rs274_and_reads_back(tmp_path, name, tcp):
    kin = builtin_kinematics(name, tcp=tcp, tool_length=40.0)
    path = sample_toolpath()
    n = len(path)
    program = LinuxcncPost().write(sample_request(kin))
    canon = parse_canon(run_rs274(tmp_path, program))
    assert len(canon) == PROLOGUE_MOVES + n + EPILOGUE_MOVES
    path_moves = canon[PROLOGUE_MOVES : PROLOGUE_MOVES + n]
    # One interpreter motion per CL pose, of the right kind.
    expected_calls = ["STRAIGHT_TRAVERSE" if k == MoveKind.RAPID else "STRAIGHT_FEED" for k in path.kinds]
    assert [c for c, _, _ in path_moves] == expected_calls
    letters = kin.letters
    cols = [3 + "ABC".index(letter) for letter in letters]
    values = np.array([v for _, v, _ in path_moves])
    # The canon prints 4 decimals: 8.7e-7 rad per angle, so the axis check there is 2e-6.
    check_poses(kin, tcp, values[:, :3], values[:, cols], path.tips, path.axes, tip_tol=1e-3, axis_tol=2e-6)
    unused = [i for i in (3, 4, 5) if i not in cols]
    assert np.all(values[:, unused] == 0.0)  # only the machine's rotary letters move

    # Our own reader of the emitted text: 5 decimals in degrees meet the 1e-6 axis tolerance.
    moves = parse_gcode(program.decode())
    assert len(moves) == PROLOGUE_MOVES + n + EPILOGUE_MOVES
    mine = moves[PROLOGUE_MOVES : PROLOGUE_MOVES + n]
    xyz = np.array([m.vector(("X", "Y", "Z")) for m in mine])
    ang = np.array([m.vector(letters) for m in mine])
    check_poses(kin, tcp, xyz, ang, path.tips, path.axes, tip_tol=1e-3, axis_tol=1e-6)
    assert all(m.inverse_time is (not tcp) for m in mine if m.motion == "G1")
    assert all((m.motion == "G0") == (k == MoveKind.RAPID) for m, k in zip(mine, path.kinds))

    # Feed: the tool tip moves at the programmed feed, whatever the rotary axes do.
    rates = np.array([r for _, _, r in path_moves])
    prev = np.array([v for _, v, _ in canon[PROLOGUE_MOVES - 1 : PROLOGUE_MOVES + n - 1]])
    d_xyz = np.linalg.norm(values[:, :3] - prev[:, :3], axis=1)
    prev_tips = np.vstack([kin.forward(np.column_stack([prev[:1, :3], prev[:1, cols]]))[0] if not tcp else prev[:1, :3], path.tips[:-1]])
    d_tip = np.linalg.norm(path.tips - prev_tips, axis=1)
    feed = np.where(path.kinds == MoveKind.FEED, 1000.0, 300.0)
    check = (path.kinds != MoveKind.RAPID) & (d_xyz > 0.05) & (d_tip > 0.05)
    assert check.sum() >= 5
    minutes = d_xyz[check] / rates[check]  # rs274 turns G93 F into XYZ units/min
    np.testing.assert_allclose(d_tip[check] / minutes, feed[check], rtol=2e-3)


def test_program_layout_and_safe_blocks():
    kin = builtin_kinematics("xyzac-trt")
    text = LinuxcncPost().write(sample_request(kin)).decode()
    lines = text.splitlines()
    first_motion = next(i for i, l in enumerate(lines) if l.startswith(("G0", "G1")) and "Z" in l)
    setup = "\n".join(lines[:first_motion])
    for word in ("G17 G21 G40 G49 G80 G90 G94", "T3 M6", "G43 H3", "S12000 M3"):
        assert word in setup
    assert lines[-4:] == [lines[-4], "G94", "M5", "M2"] and lines[-4].startswith("G0 Z")
    safe = float(lines[-4][4:])
    joints = kin.inverse(sample_toolpath().tips, sample_toolpath().axes)
    assert safe == pytest.approx(joints[:, 2].max() + 10.0, abs=1e-4)
    assert "G20" not in text and "B" not in "".join(l for l in lines if not l.startswith("("))
    assert "(csfc program 1234: sample)" in lines[0]


@pytest.mark.parametrize("tcp", [False, True])
def test_fanuc_uses_g43_4_only_with_tcp(tcp):
    kin = builtin_kinematics("head-table-bc", tcp=tcp, tool_length=40.0)
    path = sample_toolpath()
    text = FanucPost().write(sample_request(kin)).decode()
    lines = text.splitlines()
    assert lines[0] == "%" and lines[-1] == "%" and lines[1].startswith("O1234 (SAMPLE)")
    assert ("G43.4 H3" in text) is tcp and ("G43 H3" in text) is (not tcp)
    assert ("G93" in text) is (not tcp)
    assert lines[-5:-1] == ["G94", "G49", "M5", "M30"] if not tcp else lines[-4:-1] == ["G49", "M5", "M30"]
    moves = parse_gcode(text)[PROLOGUE_MOVES : PROLOGUE_MOVES + len(path)]
    xyz = np.array([m.vector(("X", "Y", "Z")) for m in moves])
    ang = np.array([m.vector(kin.letters) for m in moves])
    # Fanuc angles carry 4 decimals (IS-C): up to 1.2e-6 rad of axis error.
    check_poses(kin, tcp, xyz, ang, path.tips, path.axes, tip_tol=1e-3, axis_tol=2e-6)


def test_default_machine_when_request_has_none():
    text = LinuxcncPost().write(sample_request(None)).decode()
    assert "(machine xyzac-trt" in text
