"""Regression tests for the known bug classes of CAM posts.

Rotary values converted like lengths, A and B swapped, wrong feed when rotary
axes move, and 0/360 unwinding.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _gcode import parse_canon, parse_gcode, parse_heidenhain, sample_request, toolpath_from, unit_axes
from csfc_core.contracts.model import MoveKind
from csfc_machines.plugin import builtin_kinematics
from csfc_post.gcode import FanucPost, LinuxcncPost
from csfc_post.heidenhain import HeidenhainPost
from test_post_linuxcnc import PROLOGUE_MOVES, run_rs274


def path_of(axes, tips=None, kinds=None):
    n = len(axes)
    tips = np.zeros((n, 3)) if tips is None else tips
    kinds = [MoveKind.RAPID] + [MoveKind.FEED] * (n - 1) if kinds is None else kinds
    return toolpath_from(tips, axes, kinds)


def path_moves(text, n):
    return parse_gcode(text)[PROLOGUE_MOVES : PROLOGUE_MOVES + n]


# ------------------------------------------- rotary values are not lengths
def test_rotary_words_are_degrees_never_scaled_like_lengths(tmp_path):
    """A = 25.4 deg must come out as 25.4 (not 1.0 or 645.16), in G21 programs only."""
    kin = builtin_kinematics("xyzac-trt")
    axes = unit_axes(np.array([0.0, 25.4, 25.4]), np.array([90.0, 90.0, 90.0]))  # C = 0, A = 25.4
    tips = np.array([[0.0, 0.0, 20.0], [0.0, 0.0, 2.54], [25.4, 0.0, 2.54]])
    request = sample_request(kin, path_of(axes, tips))
    text = LinuxcncPost().write(request).decode()
    first_motion = next(i for i, line in enumerate(text.splitlines()) if line.startswith("G0"))
    assert "G21" in "\n".join(text.splitlines()[:first_motion]) and "G20" not in text
    assert "A25.40000" in text
    moves = path_moves(text, 3)
    assert [m.position["A"] for m in moves] == [0.0, 25.4, 25.4]
    canon = run_rs274(tmp_path, text.encode())
    assert "STRAIGHT_FEED(" in canon and ", 25.4000, 0.0000, 0.0000)" in canon
    assert "A+25.4000" in HeidenhainPost().write(request).decode()
    assert "A25.4000" in FanucPost().write(request).decode()


def test_reader_scales_lengths_but_not_angles_under_g20():
    moves = parse_gcode("G20 G90\nG1 X1 Y2 Z0.5 A25.4 C90 F10\nG21\nG1 X1\n")
    assert moves[0].position == {"X": 25.4, "Y": 50.8, "Z": 12.7, "A": 25.4, "C": 90.0}
    assert moves[1].position["X"] == 1.0 and moves[1].position["A"] == 25.4


# -------------------------------------------------------- A/B never swapped
@pytest.mark.parametrize("post", [LinuxcncPost, FanucPost, HeidenhainPost])
def test_a_and_b_words_are_not_swapped(post):
    """On the A-B machine a tilt about X needs only A, a tilt about Y only B."""
    kin = builtin_kinematics("maho600e")
    about_x = unit_axes(np.array([0.0, 20.0, 30.0]), np.array([90.0, 90.0, 90.0]))  # K = (0, sin, cos)
    about_y = unit_axes(np.array([0.0, 20.0, 30.0]), np.array([180.0, 180.0, 180.0]))  # K = (-sin, 0, cos)
    for axes, moving, still, values in [(about_x, "A", "B", [0, 20, 30]), (about_y, "B", "A", [0, 20, 30])]:
        text = post().write(sample_request(kin, path_of(axes))).decode()
        if post is HeidenhainPost:
            positions = [p for _, p, _ in parse_heidenhain(text)[2:5]]
        else:
            positions = [m.position for m in path_moves(text, 3)]
        np.testing.assert_allclose([p[moving] for p in positions], values, atol=1e-4)
        np.testing.assert_allclose([p[still] for p in positions], 0.0, atol=1e-4)
        np.testing.assert_allclose(kin.forward(kin.inverse(np.zeros((3, 3)), axes))[1], axes, atol=1e-12)


@pytest.mark.parametrize("machine, letters, absent", [("xyzac-trt", "AC", "B"), ("xyzbc-trt", "BC", "A"), ("maho600e", "AB", "C")])
def test_only_the_machines_rotary_letters_appear(machine, letters, absent):
    kin = builtin_kinematics(machine)
    axes = unit_axes(np.array([0.0, 10.0, 20.0, 30.0]), np.array([0.0, 40.0, 80.0, 120.0]))
    text = LinuxcncPost().write(sample_request(kin, path_of(axes))).decode()
    body = [line for line in text.splitlines() if not line.startswith("(")]
    assert all(absent not in line for line in body)
    assert all(any(line.startswith(("G0", "G1")) and letter in line for line in body) for letter in letters)


# ------------------------------------------------ feed with rotary motion
def test_inverse_time_feed_is_tip_length_over_feed():
    kin = builtin_kinematics("xyzac-trt")
    tips = np.array([[0.0, 0.0, 5.0], [10.0, 0.0, 0.0], [20.0, 5.0, 1.0], [20.0, 5.0, 1.0]])
    axes = unit_axes(np.array([0.0, 10.0, 30.0, 40.0]), np.array([0.0, 20.0, 60.0, 60.0]))
    request = sample_request(kin, path_of(axes, tips), feed=800.0, rotary_feed=1800.0)
    moves = path_moves(LinuxcncPost().write(request).decode(), 4)
    assert all(m.inverse_time for m in moves[1:])
    lengths = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    # G93: F = 1 / minutes, minutes = tip length / feed (the rotary axes move too: A from 0 to 30).
    np.testing.assert_allclose([m.feed for m in moves[1:3]], 800.0 / lengths[:2], rtol=1e-6)
    # Pure reorientation at a fixed tip: minutes = rotary travel / rotary_feed.
    joints = kin.inverse(tips, axes)
    turn = np.linalg.norm(joints[3, 3:] - joints[2, 3:])
    assert moves[3].feed == pytest.approx(1800.0 / turn, rel=1e-6)


@pytest.mark.parametrize("post", [LinuxcncPost, FanucPost])
def test_equal_inverse_time_moves_each_carry_their_f(post, tmp_path):
    """G93 F acts on its own block only: equal moves have equal F, and every one must be written.

    Ten 2 mm feed moves along X with the axis upright (joints = tip): F = 1000 / 2 = 500 per
    minute on every G1, and rs274 (which rejects a G93 G1 without F) runs each at 1000 mm/min.
    """
    kin = builtin_kinematics("xyzac-trt")
    n = 11
    tips = np.column_stack([2.0 * np.arange(n), np.zeros(n), np.zeros(n)])
    axes = np.tile([0.0, 0.0, 1.0], (n, 1))
    request = sample_request(kin, path_of(axes, tips), feed=1000.0)
    text = post().write(request).decode()
    moves = path_moves(text, n)
    assert all(m.motion == "G1" and m.inverse_time for m in moves[1:])
    assert [m.feed for m in moves[1:]] == [500.0] * (n - 1)  # the reader forgets F after each G93 block
    if post is LinuxcncPost:
        canon = parse_canon(run_rs274(tmp_path, text.encode()))
        feeds = [(call, rate) for call, _, rate in canon[PROLOGUE_MOVES + 1 : PROLOGUE_MOVES + n]]
        assert feeds == [("STRAIGHT_FEED", pytest.approx(1000.0, rel=1e-6))] * (n - 1)


def test_tcp_feed_is_mm_per_minute_and_deg_per_minute_for_pure_rotation():
    kin = builtin_kinematics("head-table-bc", tool_length=40.0)  # TCP machine: G94
    tips = np.array([[0.0, 0.0, 5.0], [10.0, 0.0, 0.0], [20.0, 5.0, 1.0], [20.0, 5.0, 1.0]])
    axes = unit_axes(np.array([0.0, 10.0, 30.0, 40.0]), np.array([0.0, 20.0, 60.0, 60.0]))
    text = LinuxcncPost().write(sample_request(kin, path_of(axes, tips), feed=800.0, rotary_feed=1800.0)).decode()
    moves = path_moves(text, 4)
    assert not any(m.inverse_time for m in moves) and "G93" not in text
    assert [m.feed for m in moves[1:]] == [800.0, 800.0, 1800.0]  # RS274: F in deg/min when XYZ stay


# --------------------------------------------------------- 0/360 unwinding
@pytest.mark.parametrize("start", [170.0, 350.0])
def test_c_crossing_the_wrap_moves_the_short_way(start):
    """A path turning C through 180 (where atan2 wraps) or 360 moves +2 degrees per point, never -358."""
    kin = builtin_kinematics("xyzac-trt")
    c = start + 2.0 * np.arange(11)
    axes = np.stack([np.sin(np.radians(c)), np.cos(np.radians(c)), np.full_like(c, 1.0)], 1) / np.sqrt(2.0)
    tips = np.column_stack([np.linspace(0, 10, 11), np.zeros(11), np.zeros(11)])
    text = LinuxcncPost().write(sample_request(kin, path_of(axes, tips))).decode()
    moves = path_moves(text, 11)
    steps = np.diff([m.position["C"] for m in moves])
    np.testing.assert_allclose(steps, 2.0, atol=1e-4)
    assert all(m.position["A"] == pytest.approx(45.0) for m in moves)


# ------------------------------------------------ program name on Fanuc
def test_fanuc_program_comment_is_the_job_name_in_capitals_cut_to_32_characters():
    """Fanuc controls name a program by the comment after O (up to 32 characters, upper case)."""
    kin = builtin_kinematics("xyzac-trt")
    name = "blade_finish-pass two (left) of the turbine disc"
    request = dataclasses.replace(sample_request(kin), job_name=name)
    first = FanucPost().write(request).decode().splitlines()[1]
    expected = "BLADE_FINISH-PASS TWO LEFT OF THE TURBINE DISC"[:32].strip()  # brackets would end the comment
    assert first == f"O1234 ({expected})" and len(expected) == 32
