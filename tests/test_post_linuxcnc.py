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

#: Motion blocks around the path: retract + position above pose 0 before it; after it the retract
#: and the return home (Z, then X Y, then the rotary axes).
PROLOGUE_MOVES, EPILOGUE_MOVES = 2, 4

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
    tip_speed = d_tip[check] / minutes
    # Every move runs at the feed unless an axis would exceed its speed: then that axis runs at its limit.
    velocity = np.array([kin.machine.velocity[a] for a in ("X", "Y", "Z", *letters)])
    joint_steps = np.abs(np.column_stack([values[:, :3] - prev[:, :3], values[:, cols] - prev[:, cols]]))[check]
    if tcp:  # part coordinates are programmed: the machine's joints come from the kinematics
        joints = kin.inverse(path.tips, path.axes)
        joint_steps = np.abs(np.diff(np.vstack([joints[:1], joints]), axis=0))[check]
    axis_load = (joint_steps / minutes[:, None] / velocity).max(axis=1)
    at_feed = np.isclose(tip_speed, feed[check], rtol=2e-3)
    at_limit = np.isclose(axis_load, 1.0, rtol=2e-3)
    assert np.all(tip_speed <= feed[check] * (1 + 2e-3)) and np.all(at_feed | at_limit)
    assert np.all(axis_load <= 1.0 + 2e-3)


def test_program_layout_and_safe_blocks():
    kin = builtin_kinematics("xyzac-trt")
    text = LinuxcncPost().write(sample_request(kin)).decode()
    lines = text.splitlines()
    first_motion = next(i for i, l in enumerate(lines) if l.startswith(("G0 X", "G1 ")))
    setup = lines[:first_motion]
    for word in ("G17 G21 G40 G49 G80 G90 G94", "G54", "T3 M6", "G43 H3", "G64 P0.00500", "S12000 M3", "M8"):
        assert word in setup
    # Spindle and coolant come on before the first move towards the part, after the tool change.
    assert setup.index("T3 M6") < setup.index("S12000 M3") < setup.index("M8")
    joints = kin.inverse(sample_toolpath().tips, sample_toolpath().axes)
    safe = joints[:, 2].max() + 5.0  # the request's clearance: 5 mm above the highest joint Z
    assert lines[-8:] == [f"Z{safe:.4f}", "G94", "M9", "M5", "G53 G0 Z0", "G53 G0 X0 Y0", "G53 G0 A0 C0", "M2"]
    assert "G20" not in text and "B" not in "".join(l for l in lines if not l.startswith("("))
    assert "(csfc program 1234: sample)" in lines[0]


@pytest.mark.parametrize(
    "options, present, absent",
    [
        ({"work_offset": "G56"}, ["G56"], ["G54"]),
        ({"coolant": "mist"}, ["M7", "M9"], ["M8"]),
        ({"coolant": "off"}, [], ["M7", "M8", "M9"]),
        ({"smoothing_tolerance": 0.02}, ["G64 P0.02000"], []),
    ],
)
def test_program_options(tmp_path, options, present, absent):
    kin = builtin_kinematics("xyzac-trt")
    lines = LinuxcncPost().write(sample_request(kin, **options)).decode().splitlines()
    assert all(word in lines for word in present) and not any(word in lines for word in absent)
    run_rs274(tmp_path, "\n".join(lines).encode() + b"\n")


def test_inch_program_is_the_same_motion(tmp_path):
    """G20: lengths in inches (angles stay degrees), the same canonical motion as the mm program."""
    kin = builtin_kinematics("xyzac-trt")
    mm = LinuxcncPost().write(sample_request(kin))
    inch = LinuxcncPost().write(sample_request(kin, units="inch"))
    assert b"G20" in inch and b"G21" not in inch and b"G64 P0.00020" in inch
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    canon_mm = parse_canon(run_rs274(tmp_path / "a", mm))
    canon_in = parse_canon(run_rs274(tmp_path / "b", inch))
    assert len(canon_mm) == len(canon_in)
    a = np.array([v for _, v, _ in canon_mm])
    b = np.array([v for _, v, _ in canon_in])
    moved = np.any(np.abs(a) > 0, axis=1)
    np.testing.assert_allclose(b[moved][:, :3] * 25.4, a[moved][:, :3], atol=2e-3)  # canon: program units
    np.testing.assert_allclose(b[:, 3:], a[:, 3:], atol=1e-4)
    # G93 F is unit-free: the same move times.
    feeds_in = [m.feed for m in parse_gcode(inch.decode()) if m.feed is not None]
    feeds_mm = [m.feed for m in parse_gcode(mm.decode()) if m.feed is not None]
    assert feeds_in == pytest.approx(feeds_mm, rel=1e-3)


@pytest.mark.parametrize("tcp", [False, True])
def test_fanuc_uses_g43_4_only_with_tcp(tcp):
    kin = builtin_kinematics("head-table-bc", tcp=tcp, tool_length=40.0)
    path = sample_toolpath()
    text = FanucPost().write(sample_request(kin)).decode()
    lines = text.splitlines()
    assert lines[0] == "%" and lines[-1] == "%" and lines[1].startswith("O1234 (SAMPLE)")
    assert ("G43.4 H3" in text) is tcp and ("G43 H3" in text) is (not tcp)
    assert ("G93" in text) is (not tcp)
    end = ["M9", "M5", "G91 G28 Z0", "G28 X0 Y0", "G28 B0 C0", "G90", "G49", "M30"]
    assert lines[-10:-1] == ["G94", *end] if not tcp else lines[-9:-1] == end
    moves = parse_gcode(text)[PROLOGUE_MOVES : PROLOGUE_MOVES + len(path)]
    xyz = np.array([m.vector(("X", "Y", "Z")) for m in moves])
    ang = np.array([m.vector(kin.letters) for m in moves])
    # Fanuc angles carry 4 decimals (IS-C): up to 1.2e-6 rad of axis error.
    check_poses(kin, tcp, xyz, ang, path.tips, path.axes, tip_tol=1e-3, axis_tol=2e-6)


def test_default_machine_when_request_has_none():
    text = LinuxcncPost().write(sample_request(None)).decode()
    assert "(machine xyzac-trt" in text
