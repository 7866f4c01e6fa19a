"""Axis limits from the machine file, checked on the written programs (not on internal data).

Every G1 / L move of a LinuxCNC, Fanuc or Heidenhain program is read back with
the independent readers of ``_gcode``; its time follows RS274 (G93: ``1/F``
minutes; G94 / Klartext: programmed XYZ length over F, or the rotary length
when XYZ do not move) and every axis' speed over that time must be within the
machine file's ``[velocity]``. The moves the feed does not decide must have
their limiting axis at its limit (no needless slow-down), the others run at
the programmed feed.
"""

from __future__ import annotations

import numpy as np
import pytest

from _gcode import parse_gcode, parse_heidenhain, sample_request, toolpath_from, unit_axes
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import MoveKind
from csfc_core.stages.machining_time import FeedModel, estimate
from csfc_machines.plugin import BUILTIN_MACHINES, builtin_kinematics
from csfc_post.gcode import FanucPost, LinuxcncPost
from csfc_post.heidenhain import HeidenhainPost

POSTS = {"linuxcnc": LinuxcncPost, "fanuc": FanucPost, "heidenhain": HeidenhainPost}


def fast_path():
    """A finishing line whose tool axis, 3 deg off vertical, swings its azimuth by 150 deg over 6 mm,
    then tilts from 3 to 45 deg over 6 mm, then runs 40 mm straight: the rotary axes must limit the
    first moves (the primary near its singular pose, the tilt on any chain), the feed the rest."""
    n = 7
    x = np.concatenate([np.linspace(0.0, 12.0, 2 * n - 1), [52.0]])
    tips = np.column_stack([x, np.full(len(x), 10.0), np.full(len(x), 2.0)])
    tips = np.vstack([tips[:1] + [0.0, 0.0, 20.0], tips])
    polar = np.concatenate([[3.0], np.full(n, 3.0), np.linspace(3.0, 45.0, n)[1:], [45.0]])
    azimuth = np.concatenate([[0.0], np.linspace(0.0, 150.0, n), np.full(n, 150.0)])
    kinds = [MoveKind.RAPID, MoveKind.PLUNGE] + [MoveKind.FEED] * (len(x) - 1)
    return toolpath_from(tips, unit_axes(polar, azimuth), kinds)


def written_moves(post: str, text: str, letters: tuple[str, ...]):
    """(G1 or L feed move?, position X Y Z R1 R2, minutes of the move arriving there) per move."""
    names = ("X", "Y", "Z", *letters)
    if post == "heidenhain":
        rows = [(not rapid, np.array([pos.get(a, 0.0) for a in names]), f, False) for rapid, pos, f in parse_heidenhain(text)]
    else:
        rows = [(m.motion == "G1", m.vector(names), m.feed, m.inverse_time) for m in parse_gcode(text)]
    out = []
    for (feed_move, q, f, inverse), (_, q0, _, _) in zip(rows[1:], rows[:-1]):
        if not feed_move:
            continue
        d_xyz = np.linalg.norm(q[:3] - q0[:3])
        minutes = 1.0 / f if inverse else (d_xyz if d_xyz > 0 else np.linalg.norm(q[3:] - q0[3:])) / f
        out.append((q0, q, minutes))
    return out


def joints_of(kin, q: np.ndarray, tcp: bool) -> np.ndarray:
    """Machine joints of a programmed position: itself, or (TCP) the chain's joints for the tip and angles."""
    if not tcp:
        return q
    t1 = np.radians(q[3 + kin.letters.index(kin.primary)])
    t2 = np.radians(q[3 + kin.letters.index(kin.tilt)])
    return np.concatenate([kin._joints_xyz(q[None, :3], np.array([t1]), np.array([t2]))[0], q[3:]])


@pytest.mark.parametrize("post", sorted(POSTS))
@pytest.mark.parametrize("machine", sorted(BUILTIN_MACHINES))
@pytest.mark.parametrize("tcp", [False, True])
def test_no_written_move_exceeds_an_axis_limit(post, machine, tcp):
    kin = builtin_kinematics(machine, tcp=tcp, tool_length=40.0)
    velocity = np.array([kin.machine.velocity[a] for a in ("X", "Y", "Z", *kin.letters)])
    text = POSTS[post]().write(sample_request(kin, fast_path())).decode()
    moves = written_moves(post, text, kin.letters)
    assert len(moves) >= 12
    loads, tip_speeds = [], []
    for q0, q, minutes in moves:
        step = np.abs(joints_of(kin, q, tcp) - joints_of(kin, q0, tcp))
        # TCP joints come from 4-decimal text: allow the rounding of two positions.
        slack = np.array([2e-4] * 3 + [2e-4] * 2) * (4.0 if tcp else 0.0)
        loads.append(((step - slack).clip(0) / minutes / velocity).max())
        tips = [kin.forward(joints_of(kin, p, tcp)[None])[0][0] if not tcp else p[:3] for p in (q0, q)]
        tip_speeds.append(np.linalg.norm(tips[1] - tips[0]) / minutes)
    loads, tip_speeds = np.array(loads), np.array(tip_speeds)
    assert loads.max() <= 1.0 + 1e-6, f"an axis runs at {loads.max():.3f} x its limit"
    # The swing is too fast for the machine: some axis runs at its limit there ...
    assert loads.max() >= 0.98
    # ... and no move is slower than both its feed and its axes allow (none needlessly slow).
    fast_enough = (loads >= 0.98) | (tip_speeds >= np.where(np.arange(len(moves)) == 0, 300.0, 1000.0) * 0.98)
    assert fast_enough.all()


def test_the_limiting_axis_sets_the_feed_exactly():
    """One G93 move turning C by 90 deg on the xyzac-trt (C at 9000 deg/min): F = 9000 / 90 = 100."""
    kin = builtin_kinematics("xyzac-trt")
    tips = np.array([[0.0, 0.0, 30.0], [0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    axes = unit_axes(np.array([10.0, 10.0, 10.0]), np.array([0.0, 0.0, 90.0]))
    text = LinuxcncPost().write(sample_request(kin, toolpath_from(tips, axes, [0, 1, 2]))).decode()
    c_move = [m for m in parse_gcode(text) if m.motion == "G1"][-1]
    assert c_move.position["C"] - 90.0 == pytest.approx(-90.0, abs=1e-9) or abs(c_move.position["C"]) == 90.0
    assert c_move.feed == pytest.approx(kin.machine.velocity["C"] / 90.0, rel=1e-6)


def test_a_program_row_beyond_travel_is_an_error():
    """The clearance height is a programmed move too: above the Z travel it is refused, naming the row."""
    kin = builtin_kinematics("xyzac-trt")
    z_max = kin.machine.linear_limits_mm["Z"][1]
    tips = np.array([[0.0, 0.0, z_max - 2.0], [0.0, 0.0, z_max - 3.0]])
    request = sample_request(kin, toolpath_from(tips, unit_axes(np.zeros(2), np.zeros(2)), [0, 1]))
    with pytest.raises(InputError, match=r"program start above pose 0: Z = .* outside the Z travel"):
        LinuxcncPost().write(request)


def test_machining_time_uses_the_axis_limits():
    """A 1 mm move turning C by 90 deg: at the feed it takes 0.06 s, C needs 90 / 9000 min = 0.6 s."""
    kin = builtin_kinematics("xyzac-trt")
    tips = np.array([[20.0, 0.0, 0.0], [21.0, 0.0, 0.0]])
    axes = unit_axes(np.array([10.0, 10.0]), np.array([0.0, 90.0]))
    joints = kin.inverse(tips, axes)
    model = FeedModel(feed=1000.0, plunge_feed=300.0, acceleration=1e9, rotary_feed=None)
    kinds = np.array([MoveKind.PLUNGE, MoveKind.FEED])
    free = estimate(tips, kinds, model, axes=axes)["total_s"]
    limited = estimate(tips, kinds, model, axes=axes, joints=joints, machine=kin.machine)["total_s"]
    assert free == pytest.approx(0.06, rel=1e-3)
    c_turn = abs(joints[1, 4] - joints[0, 4])
    axis_s = max(np.abs(np.diff(joints, axis=0))[0] / [kin.machine.velocity[a] for a in "XYZAC"]) * 60.0
    assert axis_s == pytest.approx(c_turn / 9000.0 * 60.0)
    # The machine's own accelerations add the time to reach and leave that speed: never below the axis time.
    assert limited >= axis_s and limited == pytest.approx(axis_s, rel=0.35)
