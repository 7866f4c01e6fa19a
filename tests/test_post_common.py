"""What every postprocessor shares (``csfc_post._common``): the checked CL poses, the block table's
start and end rows, move times, feeds and number formatting, each against values worked out by hand.

Written to kill the mutants that ``benchmarks/mutation.py postprocessors/csfc_post/_common.py``
found surviving the post tests (docs/mutation.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from _gcode import sample_request, toolpath_from, unit_axes
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import MoveKind
from csfc_machines.plugin import builtin_kinematics
from csfc_post import _common as common

FEED, PLUNGE, RAPID = MoveKind.FEED, MoveKind.PLUNGE, MoveKind.RAPID


def _request(tips, axes, kinds, kinematics=None, **post):
    return sample_request(kinematics, toolpath_from(tips, axes, kinds), **post)


def _straight(n=4, step=5.0, z=1.0):
    """Feed moves along +X at height z, the axis vertical, after a plunge."""
    tips = np.column_stack([step * np.arange(n), np.zeros(n), np.full(n, z)])
    kinds = [PLUNGE] + [FEED] * (n - 1)
    return tips, np.tile([0.0, 0.0, 1.0], (n, 1)), kinds


def _with_machine(kin, **changes):
    """The same chain on a machine with some fields changed (travel, speeds)."""
    return type(kin)(dataclasses.replace(kin.machine, **changes))


# ----------------------------------------------------------------- poses_of
def test_a_path_without_tips_or_without_axes_is_refused_naming_the_toolpath():
    tips, axes, kinds = _straight()
    for missing in ("tips", "axes"):
        path = toolpath_from(tips, axes, kinds)
        setattr(path, missing, None)
        with pytest.raises(InputError) as err:
            common.poses_of(sample_request(None, path), need_kinematics=False)
        assert err.value.field == "toolpath"
        assert err.value.reason == "the tool path has no tool tips and axes: run the orientation stage first"


def test_a_single_pose_is_a_path_and_no_pose_is_not():
    tips, axes, kinds = _straight(1)
    poses = common.poses_of(_request(tips, axes, kinds), need_kinematics=False)
    assert len(poses) == 1
    with pytest.raises(InputError) as err:
        common.poses_of(_request(np.zeros((0, 3)), np.zeros((0, 3)), []), need_kinematics=False)
    assert (err.value.field, err.value.reason) == ("toolpath", "the tool path is empty")


@pytest.mark.parametrize("row, bad", [(2, "tip"), (1, "axis"), (3, "long axis")])
def test_a_non_finite_pose_or_an_axis_that_is_not_unit_is_named(row, bad):
    tips, axes, kinds = _straight()
    if bad == "tip":
        tips[row, 1] = np.nan
    elif bad == "axis":
        axes[row] = [np.nan, 0.0, 1.0]
    else:
        axes[row] = [0.0, 0.0, 1.0 + 1.5e-6]  # 1.5e-6 too long: more than the 1e-6 allowed
    with pytest.raises(InputError) as err:
        common.poses_of(_request(tips, axes, kinds), need_kinematics=False)
    assert err.value.field == "toolpath"
    assert err.value.reason == f"point {row}: tool tip not finite or tool axis not a unit vector"


def test_axes_within_the_allowance_are_made_unit():
    tips, axes, kinds = _straight()
    axes[1] = [0.0, 0.0, 1.0 + 8e-7]
    poses = common.poses_of(_request(tips, axes, kinds), need_kinematics=False)
    assert np.allclose(np.linalg.norm(poses.axes, axis=1), 1.0, atol=1e-15, rtol=0)


def test_without_a_kinematics_the_letters_are_a_and_c():
    tips, axes, kinds = _straight()
    poses = common.poses_of(_request(tips, axes, kinds), need_kinematics=False)
    assert poses.kinematics is None and poses.joints is None
    assert poses.letters == ("A", "C")


# --------------------------------------------------------------- formatting
def test_a_prefix_with_braces_is_written_as_it_is():
    assert common.format_column(np.array([1.25, -2.0]), 2, "{A}") == ["{A}1.25", "{A}-2.00"]


def test_comment_text_replaces_non_ascii_and_drops_brackets():
    assert common.comment_text("Ø6 (flat) [r=3]; naïve\tend") == "?6 flat r=3 na?ve end"


def test_quantized_is_the_value_in_units_of_the_last_decimal():
    assert common.quantized(np.array([1.23456, -0.00004, 2.0]), 4).tolist() == [12346, 0, 20000]


def test_a_repeated_key_is_not_changed():
    assert common.changed_mask([5, 5]).tolist() == [True, False]
    assert common.changed_mask([5, 6, 6, 5]).tolist() == [True, True, False, True]
    assert common.changed_mask([7]).tolist() == [True]


def test_feeds_round_down_to_at_least_one_unit_of_the_last_decimal():
    assert common.floor_feed(np.array([0.00001, 2.71828, 100.0]), 3).tolist() == [0.001, 2.718, 100.0]


def test_numbers_lose_their_trailing_zeros_and_negative_zero():
    assert common.trim_number(12000.0) == "12000"
    assert common.trim_number(12000.5) == "12000.5"
    assert common.trim_number(1.23456) == "1.235"
    assert common.trim_number(-0.0001) == "0"
    assert common.trim_number(0.0) == "0"


def test_the_orientation_arc_adds_the_angles_between_consecutive_axes():
    axes = unit_axes(np.array([0.0, 10.0, 30.0, 30.0]), np.zeros(4))
    assert common.orientation_arc(axes) == pytest.approx([0.0, 10.0, 30.0, 30.0])
    # Equal unit vectors whose dot product rounds above 1: the arc stays finite (0).
    v = np.array([0.6, 0.8, 1e-3])
    v /= np.linalg.norm(v)
    same = np.array([v, v])
    arc = common.orientation_arc(same)
    assert np.all(np.isfinite(arc)) and arc[-1] == pytest.approx(0.0, abs=1e-5)


def test_the_orientation_arc_is_finite_where_rounding_puts_the_dot_product_past_one():
    rng = np.random.default_rng(5)
    v = rng.normal(size=(2000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    dots = np.einsum("ij,ij->i", v, v)
    pick = v[np.flatnonzero(dots > 1.0)[0]]
    pick_neg = v[np.flatnonzero(dots > 1.0)[0]]
    assert np.isfinite(common.orientation_arc(np.array([pick, pick]))).all()
    assert np.isfinite(common.orientation_arc(np.array([pick_neg, -pick_neg]))).all()
    assert common.orientation_arc(np.array([pick_neg, -pick_neg]))[-1] == pytest.approx(180.0)


# --------------------------------------------------------------- block table
def test_without_a_machine_the_table_starts_and_ends_safe_height_above_the_path():
    tips, axes, kinds = _straight(z=2.0)
    tips[1, 2] = 4.0  # the highest point
    request = _request(tips, axes, kinds)
    poses = common.poses_of(request, need_kinematics=False)
    table = common.block_table(poses, request, tcp=True)
    assert table.joints is None
    assert table.safe_z == pytest.approx(4.0 + request.safe_height)
    assert table.tips[0].tolist() == [tips[0, 0], tips[0, 1], table.safe_z]  # above pose 0
    assert table.tips[-1].tolist() == [tips[-1, 0], tips[-1, 1], table.safe_z]  # above the last pose
    assert table.rapid.tolist() == [True] + [False] * len(tips) + [True]
    # No machine: a feed move takes its length over the feed.
    feed = float(common.post_value(request, "feed"))
    assert table.times[2:-1] == pytest.approx(np.linalg.norm(np.diff(tips, axis=0), axis=1) / feed)
    assert np.isnan(table.times[[0, 1, -1]]).tolist() == [True, False, True]  # rapids have no feed time


@pytest.mark.parametrize("tcp", [False, True])
def test_the_first_and_last_rows_rise_straight_up_the_tool_axis_from_the_poses(tcp):
    """On a table-table machine the head moves straight up in machine Z: in part coordinates the
    tool then rises along its own axis (rotary joints unchanged), the joint Z distance."""
    kin = builtin_kinematics("xyzac-trt", tcp=tcp) if tcp else builtin_kinematics("xyzac-trt")
    kin = kin if kin.machine.tcp == tcp else _with_machine(kin, tcp=tcp)
    tips, _, kinds = _straight()
    axes = unit_axes(np.array([0.0, 10.0, 20.0, 20.0]), np.array([0.0, 30.0, 60.0, 60.0]))
    request = _request(tips, axes, kinds, kin)
    poses = common.poses_of(request, need_kinematics=True)
    table = common.block_table(poses, request, tcp=tcp)
    assert np.allclose(table.axes[[0, -1]], poses.axes[[0, -1]])
    assert np.allclose(table.angles[[0, -1]], poses.joints[[0, -1], 3:5])
    for row, pose in ((0, 0), (-1, -1)):
        rise = table.tips[row] - poses.tips[pose]
        if tcp:  # the programmed tip rises in part Z
            assert rise[:2] == pytest.approx([0.0, 0.0], abs=1e-9)
            assert table.tips[row][2] == pytest.approx(table.safe_z)
            # The machine joints of the raised rows are the ones that put the tool there; the poses' own
            # rows keep theirs.
            assert np.allclose(kin.forward(table.joints[[row]])[0][0], table.tips[row], atol=1e-6)
        else:
            lift = table.safe_z - poses.joints[pose, 2]
            assert np.linalg.norm(rise) == pytest.approx(lift, abs=1e-9)
            assert table.joints[row, 2] == pytest.approx(table.safe_z)
            assert np.allclose(table.joints[row, [0, 1, 3, 4]], poses.joints[pose, [0, 1, 3, 4]])
    assert np.allclose(table.joints[1:-1], poses.joints)


def test_a_start_above_the_travel_is_named_in_the_error():
    kin = builtin_kinematics("xyzac-trt")
    tips, axes, kinds = _straight()
    request = _request(tips, axes, kinds, kin)
    joints = kin.inverse(tips, axes)
    limits = dict(kin.machine.linear_limits_mm)
    limits["Z"] = (limits["Z"][0], float(joints[:, 2].max()) + 1.0)  # the poses fit, safe height does not
    tight = _with_machine(kin, linear_limits_mm=limits)
    poses = common.poses_of(dataclasses.replace(request, kinematics=tight), need_kinematics=True)
    with pytest.raises(InputError, match=r"^machine: program start above pose 0: Z = .* is outside the Z travel"):
        common.block_table(poses, dataclasses.replace(request, kinematics=tight), tcp=False)


def test_inch_programs_write_lengths_to_a_hundred_thousandth_of_an_inch():
    tips, axes, kinds = _straight()
    tips[1, 0] = 25.4 * 1.2345678
    request = _request(tips, axes, kinds, units="inch")
    table = common.block_table(common.poses_of(request, need_kinematics=False), request, tcp=True)
    assert table.scale == 25.4
    assert table.written()[0][2, 0] == pytest.approx(1.23457, abs=1e-12)


def test_a_block_table_defaults_to_millimetres_and_the_usual_decimals():
    table = common.BlockTable(np.array([[1.234567, 0.0, 0.0]]), np.array([[12.345678]]), None, np.zeros((1, 3)),
                              np.array([[0.0, 0.0, 1.0]]), np.array([True]), np.array([np.nan]), np.array([-1]), 10.0, True)
    xyz, angles = table.written()
    assert xyz.tolist() == [[1.2346, 0.0, 0.0]] and angles.tolist() == [[12.3457]]


# ----------------------------------------------------------------- move times
def test_a_repeated_pose_takes_the_idle_time_of_60_ms():
    tips, axes, kinds = _straight()
    tips = np.vstack([tips, tips[-1:]])
    axes = np.vstack([axes, axes[-1:]])
    request = _request(tips, axes, [*kinds, FEED])
    table = common.block_table(common.poses_of(request, need_kinematics=False), request, tcp=True)
    assert table.times[-2] * 60.0 == pytest.approx(0.060)


def test_per_minute_feed_is_the_programmed_xyz_length_over_the_time_even_below_a_millimetre():
    """A 0.5 mm move that also turns 20 degrees: F is 0.5 / time (mm/min), not the turn's deg/min."""
    tips = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    axes = unit_axes(np.array([0.0, 20.0]), np.zeros(2))
    request = _request(tips, axes, [PLUNGE, FEED])
    table = common.block_table(common.poses_of(request, need_kinematics=False), request, tcp=True)
    f = table.per_minute(3)
    assert f[2] == pytest.approx(np.floor(0.5 / table.times[2] * 1000) / 1000)


def test_in_an_inch_program_the_axis_limit_uses_the_move_in_millimetres():
    """Joint programs written in inches: X limited to 100 mm/min, a 10 mm X move takes 0.1 min."""
    kin = builtin_kinematics("xyzac-trt")
    kin = _with_machine(kin, velocity={**kin.machine.velocity, "X": 100.0})
    tips, axes, kinds = _straight(n=3, step=10.0)
    request = _request(tips, axes, kinds, kin, units="inch", feed=10000.0)
    table = common.block_table(common.poses_of(request, need_kinematics=True), request, tcp=False)
    dx = np.abs(np.diff(table.joints[:, 0]))
    assert dx[-2] == pytest.approx(10.0, abs=1e-6)  # the last feed move (the row after it is the retract)
    assert table.times[-2] == pytest.approx(10.0 / 100.0, rel=1e-4)
