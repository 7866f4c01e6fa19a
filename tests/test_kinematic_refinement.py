"""Kinematic-error refinement ends within tolerance, or the run fails naming where and how much."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _gcode import toolpath_from, unit_axes
from csfc_core.contracts.model import Cutter, MoveKind, Poses, Toolpath
from csfc_core.stages.kinematic_error import REFINE_SHARE, kinematic_error, limit_kinematic_error
from csfc_core.stages.verdict import judge, kinematic_reason, unverified
from csfc_machines.plugin import builtin_kinematics


class FixedOrienter:
    """An orientation policy that gives every CC point the same pose (as a real one does for one
    CC point: the pose depends on the point and the feed only)."""

    def __init__(self, tip, axis):
        self.tip, self.axis = np.asarray(tip, float), np.asarray(axis, float)

    def orient(self, request):  # pragma: no cover - not used
        raise NotImplementedError

    def pose(self, uv, feed):
        n = len(uv)
        p = Poses.empty(n)
        p.tips[:] = self.tip
        p.axes[:] = self.axis
        p.points[:] = self.tip
        p.normals[:] = [0.0, 0.0, 1.0]
        p.feed[:] = feed
        p.lead[:] = 0.0
        p.tilt[:] = 0.0
        return p


def reorientation_at_one_point() -> Toolpath:
    """A pure reorientation 55 mm from the C axis, 1 deg off vertical: C turns 47 deg while the
    tool hardly turns - the harmonic-zigzag cell of Example 1 had such a move left at 4.66 mm."""
    tip = np.array([0.0, -55.0, -6.0])
    axes = unit_axes(np.array([1.0, 1.0, 1.0]), np.array([20.0, 20.0, 67.0]))
    tips = np.vstack([tip + [0.0, 0.0, 10.0], tip, tip])
    path = toolpath_from(tips, axes, [MoveKind.RAPID, MoveKind.PLUNGE, MoveKind.FEED])
    path.uv[1:] = [0.25, 0.0]
    path.points[1:] = tip
    path.normals[1:] = [0.0, 0.0, 1.0]
    path.feed[1:] = [1.0, 0.0, 0.0]
    path.lead_rad = np.zeros(3)
    path.tilt_rad = np.zeros(3)
    return path


def test_a_reorientation_about_one_cc_point_is_refined_within_tolerance():
    kin = builtin_kinematics("xyzac-trt", singular_cone=0.0)
    path = reorientation_at_one_point()
    joints = kin.inverse(path.tips, path.axes)
    before = kinematic_error(kin, joints[1:2], joints[2:3])[0]
    assert before > 2.0  # the sagitta of a 47 deg arc of radius 55 mm: 55 (1 - cos 23.5 deg) = 4.6 mm
    # The policy would give the midpoint the pose of the first end: splitting must blend instead.
    orienter = FixedOrienter(path.tips[1], path.axes[1])
    refined, J, report = limit_kinematic_error(path, kin, orienter, 0.01)
    assert report["segments_over_tolerance"] == 0 and report["max_error_mm"] <= REFINE_SHARE * 0.01
    # Measured four times as densely as the refinement does, the moves keep the margin's worth.
    err = kinematic_error(kin, J[1:-1], J[2:], samples=48)
    assert err.max() <= 0.01
    # Sagitta scaling: n sub-moves of the arc leave 55 (1 - cos(23.5 / n deg)) <= 0.01 mm -> n >= 17.
    assert report["points_added"] >= 16
    assert kinematic_reason(report) is None
    # The inserted rows stay on the spot with the ends' feed and normal, blending the axis.
    np.testing.assert_allclose(refined.tips[1:], np.tile(path.tips[1], (len(refined) - 1, 1)), atol=1e-12)
    np.testing.assert_allclose(refined.points[1:], np.tile(path.tips[1], (len(refined) - 1, 1)), atol=1e-12)
    np.testing.assert_allclose(refined.feed[1:], np.tile([1.0, 0.0, 0.0], (len(refined) - 1, 1)), atol=1e-12)
    np.testing.assert_allclose(refined.normals[1:], np.tile([0.0, 0.0, 1.0], (len(refined) - 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(refined.axes, axis=1), 1.0, atol=1e-12)
    tilt = np.degrees(np.arccos(np.clip(refined.axes[1:] @ path.axes[1], -1.0, 1.0)))
    assert np.all(np.diff(tilt) >= -1e-9)  # moving steadily from one end's axis to the other's
    assert report["held_poses"] == 0  # no singular cone on this machine


def test_inserted_rows_blend_lead_and_tilt_and_belong_to_no_cell():
    kin = builtin_kinematics("xyzac-trt", singular_cone=0.0)
    path = reorientation_at_one_point()
    path.lead_rad = np.array([0.0, 0.1, 0.3])
    path.tilt_rad = np.array([0.0, -0.2, 0.1])
    path.cells = np.array([-1, 7, 7])
    orienter = FixedOrienter(path.tips[1], path.axes[1])
    refined, _, report = limit_kinematic_error(path, kin, orienter, 0.01)
    assert report["points_added"] >= 16
    for name, (start, end) in (("lead_rad", (0.1, 0.3)), ("tilt_rad", (-0.2, 0.1))):
        values = getattr(refined, name)[1:]
        assert values[0] == start and values[-1] == end
        assert np.all(np.diff(values) > 0), name  # between the ends' values, in order
    np.testing.assert_array_equal(refined.cells, [-1, 7, *[-1] * (len(refined) - 3), 7])



def test_refinement_that_cannot_finish_fails_the_run_naming_where():
    kin = builtin_kinematics("xyzac-trt", singular_cone=0.0)
    path = reorientation_at_one_point()
    orienter = FixedOrienter(path.tips[1], path.axes[1])
    _, _, report = limit_kinematic_error(path, kin, orienter, 0.01, max_levels=2)
    assert report["segments_over_tolerance"] > 0 and report["max_error_mm"] > 0.01
    reason = kinematic_reason(report)
    assert reason.startswith(f"kinematic error {report['worst_segment']['error_mm']:.4g} mm over the tolerance 0.01 mm")
    assert "u=0.25, v=0" in reason and "after 2 levels" in reason
    # Never silent: without verification the verdict fails, and with a passing verification too.
    assert unverified("verification skipped", report)["status"] == "fail"
    passing = {"judged": {"max_scallop_mm": 0.0, "uncut_samples": 0}, "scallop_limit_mm": 0.11, "max_gouge_mm": 0.0}
    verdict = judge(passing, scallop=0.1, gouge_limit=0.005, kinematics=report)
    assert verdict["status"] == "fail" and verdict["reasons"] == [reason]
    assert judge(passing, scallop=0.1, gouge_limit=0.005, kinematics={**report, "segments_over_tolerance": 0})[
        "status"] == "pass"


class CurveKinematics:
    """A stand-in machine: joint 0 runs s from 0 to 1 and the tip follows ``curve(s)``
    (``kinematic_error`` needs only a vectorised ``forward``)."""

    def __init__(self, curve):
        self.curve = curve

    def forward(self, joints):
        joints = np.atleast_2d(joints)
        tips = self.curve(joints[:, 0])
        return tips, np.tile([0.0, 0.0, 1.0], (len(joints), 1))


def arc(radius, angle):
    """Joint s turns the tip through ``angle`` on a circle of ``radius`` about the z axis."""
    return lambda s: radius * np.column_stack([np.cos(angle * s), np.sin(angle * s), np.zeros_like(s)])


def joint_segment():
    a, b = np.zeros((1, 5)), np.zeros((1, 5))
    b[0, 0] = 1.0
    return a, b


@pytest.mark.parametrize("radius", [0.2, 0.5, 3.0, 40.0])
def test_kinematic_error_of_an_arc_is_its_sagitta_for_short_and_long_chords(radius):
    """The tip on a 60-degree arc: the largest distance from the chord is the sagitta
    R (1 - cos 30 deg), found to about (1 / (samples + 1))^2 relative accuracy (the docstring's
    claim; 5 % margin on it), whatever the chord length (0.2 to 40 mm: chords under 1 mm are
    common between CL points)."""
    angle = np.radians(60.0)
    sagitta = radius * (1.0 - np.cos(angle / 2))
    err = kinematic_error(CurveKinematics(arc(radius, angle)), *joint_segment())[0]
    assert sagitta * (1.0 - 1.05 / 17.0**2) <= err <= sagitta * (1.0 + 1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_kinematic_error_counts_a_tip_that_runs_past_the_segment_ends(sign):
    """The tip runs along the chord's line but past its end (or back before its start):
    g(s) = s + 2 sign s (1 - s) peaks at 1.125 (dips to -0.125) at s = 0.75 (0.25), 0.125 mm
    outside the segment [0, 1] -- distance to the segment, not to its line."""
    curve = lambda s: np.column_stack([s + 2.0 * sign * s * (1.0 - s), np.zeros_like(s), np.zeros_like(s)])  # noqa: E731
    err = kinematic_error(CurveKinematics(curve), *joint_segment())[0]
    assert 0.125 * (1.0 - 1.05 / 17.0**2) <= err <= 0.125 * (1.0 + 1e-12)


def test_kinematic_error_of_a_reorientation_on_the_spot_is_the_tip_excursion():
    """Both ends at the same tip (a zero-length chord): the error is the distance the tip wanders."""
    curve = lambda s: np.column_stack([np.sin(np.pi * s), np.zeros_like(s), np.zeros_like(s)])  # noqa: E731
    err = kinematic_error(CurveKinematics(curve), *joint_segment())[0]
    assert np.cos(np.pi / 34) <= err <= 1.0  # sin(pi t) at the samples nearest t = 1/2


def test_kinematic_error_rejects_segments_of_different_counts():
    with pytest.raises(ValueError, match=r"^joints_a and joints_b differ in shape: \(2, 5\) and \(3, 5\)$"):
        kinematic_error(CurveKinematics(arc(1.0, 1.0)), np.zeros((2, 5)), np.zeros((3, 5)))


# ------------------------------------------------------------ sink towards the surface
class TurningKinematics:
    """A stand-in machine whose tip follows ``curve(s)`` while its axis turns about y by
    ``turn(s)`` (joint 0 runs s from 0 to 1)."""

    def __init__(self, curve, turn=lambda s: np.zeros_like(s)):
        self.curve, self.turn = curve, turn

    def forward(self, joints):
        s = np.atleast_2d(joints)[:, 0]
        b = self.turn(s)
        return self.curve(s), np.column_stack([np.sin(b), np.zeros_like(b), np.cos(b)])


def bulge(height):
    """The tip leaves the chord from (0, 0, 0) to (10, 0, 0) by ``height sin(pi s)`` in z."""
    return lambda s: np.column_stack([10.0 * s, np.zeros_like(s), height * np.sin(np.pi * s)])


@pytest.mark.parametrize("up", [1.0, -1.0])
def test_the_sink_is_the_part_of_the_deviation_towards_the_surface(up):
    """A tip that bulges 0.02 mm off the chord in z: with the surface normal +z, a bulge down
    sinks the tool by 0.02 mm and a bulge up by nothing; the deviation is 0.02 mm either way."""
    from csfc_core.stages.kinematic_error import motion_error

    kin = TurningKinematics(bulge(0.02 * up))
    n = np.array([[0.0, 0.0, 1.0]])
    err, sink = motion_error(kin, *joint_segment(), samples=63, normals_a=n, normals_b=n)
    assert err[0] == pytest.approx(0.02, rel=1e-3)
    assert sink[0] == (0.0 if up > 0 else pytest.approx(0.02, rel=1e-3))
    # Without normals there is no surface to sink towards.
    assert motion_error(kin, *joint_segment(), samples=63)[1][0] == 0.0


def test_the_sink_counts_the_axis_turning_off_the_straight_move_at_the_cutter_radius():
    """The tip stays on the chord, the axis turns from 0 to 10 deg about y, but not uniformly:
    ``b(s) = 10 deg s^2``. The straight move blends the end axes linearly, so at s the axis is
    off it by ``atan``-blend angle; a rim 3 mm from the tip moves by 3 mm times that angle."""
    from csfc_core.stages.kinematic_error import motion_error

    total = np.radians(10.0)
    kin = TurningKinematics(bulge(0.0), turn=lambda s: total * s**2)
    n = np.array([[0.0, 0.0, 1.0]])
    s = np.linspace(0.0, 1.0, 20001)
    blend = np.arctan2(s * np.sin(total), (1 - s) + s * np.cos(total))  # the angle of the blended axis
    expected = 3.0 * np.max(np.abs(total * s**2 - blend))
    err, sink = motion_error(kin, *joint_segment(), samples=255, normals_a=n, normals_b=n, reach=3.0)
    assert err[0] == pytest.approx(0.0, abs=1e-12)
    assert sink[0] == pytest.approx(expected, rel=1e-3)
    # With TCP the tip is on the chord whatever FK says; the axis part stays.
    kin_off = TurningKinematics(bulge(-0.05), turn=lambda s: total * s**2)
    err_tcp, sink_tcp = motion_error(kin_off, *joint_segment(), samples=255, normals_a=n, normals_b=n, reach=3.0,
                                     tcp=True)
    assert err_tcp[0] == 0.0 and sink_tcp[0] == pytest.approx(expected, rel=1e-3)


@pytest.mark.parametrize("machine", ["xyzac-trt", "head-table-bc"])
def test_refinement_holds_the_sink_within_its_share_of_the_gouge_tolerance(machine):
    """A reorientation 55 mm from the C axis, refined with a gouge tolerance: afterwards every
    segment, measured at 4 times the refinement's samples, sinks by at most the share of it
    (with the 12-sample under-estimate of the kinematic error's own margin), on a table machine
    and on a TCP machine (tip exact, axis turned by the rotary joints)."""
    from csfc_core.stages.kinematic_error import SINK_SHARE, motion_error

    kin = builtin_kinematics(machine, singular_cone=0.0)
    path = reorientation_at_one_point()
    orienter = FixedOrienter(path.tips[1], path.axes[1])
    gouge = 0.005
    refined, J, report = limit_kinematic_error(path, kin, orienter, 1.0, gouge_tolerance=gouge,
                                               cutter=Cutter("flat", 3.0))
    assert report["points_added"] > 0
    cut = np.flatnonzero(refined.kinds[1:] != MoveKind.RAPID)
    err, sink = motion_error(kin, J[cut], J[cut + 1], 48, refined.normals[cut], refined.normals[cut + 1],
                             reach=3.0, tcp=bool(kin.machine.tcp))
    assert report["max_sink_mm"] <= SINK_SHARE * gouge
    assert sink.max() <= SINK_SHARE * gouge * (1 + 1.05 / 13.0**2)


def test_a_sink_that_refinement_cannot_bring_within_the_gouge_tolerance_fails_naming_it():
    """On the TCP machine only the axis's turn sinks the tool: with two levels of halving it stays
    over a 1 um gouge tolerance, and the reason says it is the sink, how deep and where."""
    kin = builtin_kinematics("head-table-bc", singular_cone=0.0)
    path = reorientation_at_one_point()
    orienter = FixedOrienter(path.tips[1], path.axes[1])
    _, _, report = limit_kinematic_error(path, kin, orienter, 1.0, max_levels=2, gouge_tolerance=0.001,
                                         cutter=Cutter("flat", 3.0))
    assert report["segments_over_tolerance"] > 0 and report["max_sink_mm"] > 0.001
    reason = kinematic_reason(report)
    sink = report["worst_segment"]["sink_mm"]
    assert reason.startswith(f"kinematic error: the joint-interpolated tool sinks {sink:.4g} mm towards the surface, "
                             "over the gouge tolerance 0.001 mm, at point ")
    assert "u=0.25, v=0" in reason and "after 2 levels" in reason


def test_a_ball_turned_about_its_centre_does_not_sink():
    """The tool turns by 10 deg about y with its ball's centre fixed 2 mm above the origin (the tip
    swings round it): measured at the centre, the ball's surface does not move; measured at the
    tip with the radius as reach (a flat end's rule) the same motion would count as a sink."""
    from csfc_core.stages.kinematic_error import motion_error

    r, total = 2.0, np.radians(10.0)
    turn = lambda s: total * s**2  # noqa: E731  (not uniform: off the blended axis in between)
    centre = np.array([0.0, 0.0, r])
    kin = TurningKinematics(lambda s: centre - r * np.column_stack([np.sin(turn(s)), 0 * s, np.cos(turn(s))]), turn)
    n = np.array([[0.0, 0.0, 1.0]])
    _, at_centre = motion_error(kin, *joint_segment(), samples=63, normals_a=n, normals_b=n, centre=r)
    _, at_tip = motion_error(kin, *joint_segment(), samples=63, normals_a=n, normals_b=n, reach=r)
    assert at_centre[0] == pytest.approx(0.0, abs=1e-12)
    assert at_tip[0] > 1e-3


# ------------------------------------------------------------ a sideways slip on a curved surface
def sideways(height):
    """The tip leaves the chord from (0, 0, 0) to (10, 0, 0) by ``height sin(pi s)`` in y, along
    the tangent plane of a surface whose normal is +z."""
    return lambda s: np.column_stack([10.0 * s, height * np.sin(np.pi * s), np.zeros_like(s)])


def test_a_sideways_slip_sinks_the_tool_by_the_bend_times_its_reach():
    """Slipped 0.19 mm sideways on a surface of concave curvature 1/40 mm, a flat end r = 3 counts
    a sink of (1/40) 0.19 (3 + 0.19 / 2) mm; on a flat surface (bend 0), or without a bend, none."""
    from csfc_core.stages.kinematic_error import motion_error

    kin = TurningKinematics(sideways(0.19))
    n = np.array([[0.0, 0.0, 1.0]])
    for bend, expected in [(1 / 40, 0.19 * (3.0 + 0.095) / 40), (0.0, 0.0)]:
        err, sink = motion_error(kin, *joint_segment(), samples=63, normals_a=n, normals_b=n, reach=3.0,
                                 bend=np.array([bend]))
        assert err[0] == pytest.approx(0.19, rel=1e-3)
        assert sink[0] == pytest.approx(expected, rel=1e-3, abs=1e-15)
    assert motion_error(kin, *joint_segment(), samples=63, normals_a=n, normals_b=n, reach=3.0)[1][0] == 0.0


def disc_penetration(R: float, r: float, lead: float, slip: float) -> float:
    """How deep a flat end of radius ``r`` (its axis led by ``lead`` along a concave cylinder of
    radius ``R``, the cylinder's axis along x, its lowest line through the origin) cuts into the
    cylinder when its tip, at the origin when it touches, slips by ``slip`` along y (mm)."""
    axis = np.array([np.sin(lead), 0.0, np.cos(lead)])
    down = np.array([np.cos(lead), 0.0, -np.sin(lead)])  # in the disc's plane, towards its lowest rim point
    centre = np.array([0.0, slip, 0.0]) - r * down
    phi = np.linspace(0.0, 2 * np.pi, 1441)
    rho = np.linspace(0.0, r, 121)[:, None, None]
    points = centre + rho * (np.cos(phi)[:, None] * down + np.sin(phi)[:, None] * [0.0, 1.0, 0.0])
    assert abs(float(np.dot(points[-1, 0] - centre, axis))) < 1e-12
    y, z = points[..., 1], points[..., 2]
    return float(np.max(R - np.sqrt(R**2 - np.minimum(y**2, R**2)) - z, initial=0.0))


def least_clear_lead(R: float, r: float) -> float:
    """The smallest lead at which the flat end clears the concave cylinder (bisection)."""
    lo, hi = 0.0, 0.6
    for _ in range(40):
        lo, hi = ((lo + hi) / 2, hi) if disc_penetration(R, r, (lo + hi) / 2, 0.0) > 1e-12 else (lo, (lo + hi) / 2)
    return hi


@given(R=st.floats(15.0, 200.0), r=st.floats(1.0, 6.0), slip=st.floats(0.005, 0.3), extra=st.floats(0.0, 0.03))
@settings(max_examples=25, deadline=None)
def test_the_slip_term_bounds_what_a_flat_end_cuts_into_a_concave_cylinder(R, r, slip, extra):
    """Independently of the formula: a flat end at (or just above) its least gouge-free lead on a
    concave cylinder, slipped sideways, cuts in by no more than ``bend * slip * (r + slip / 2)``."""
    lead = least_clear_lead(R, r) + extra
    assert disc_penetration(R, r, lead, slip) <= slip * (r + slip / 2) / R


def test_concave_bend_is_the_concave_curvature_and_nothing_where_the_surface_is_convex():
    """A cylinder of radius 40 mm seen from inside: 1/40; from outside (normals flipped): 0; a saddle
    with principal curvatures +-0.04 at its centre: 0.04 (its convex slope counts too); NaN in the air."""
    from csfc_core.stages.kinematic_error import concave_bend
    from csfc_surfaces.expression import ExpressionSurface

    def path_on(surface, uv):
        uv = np.asarray(uv, dtype=float)
        path = toolpath_from(np.zeros((len(uv), 3)), np.tile([0.0, 0.0, 1.0], (len(uv), 1)),
                             [MoveKind.FEED] * len(uv))
        path.uv[:] = uv
        on = np.all(np.isfinite(uv), axis=1)
        path.normals[on] = surface.normal(uv[on, 0], uv[on, 1])
        return path

    for flip, expected in [(False, 1 / 40), (True, 0.0)]:
        cylinder = ExpressionSurface(x="40*u", y="40*v", z="-sqrt(1600 - (40*u - 20)**2)", u=(0.0, 1.0), v=(0.0, 1.0),
                                     flip_normal=flip)
        bend = concave_bend(cylinder, path_on(cylinder, [[0.5, 0.5], [0.3, 0.1], [np.nan, np.nan]]))
        assert bend[:2] == pytest.approx([expected, expected], rel=1e-6, abs=1e-12)
        assert np.isnan(bend[2])
    saddle = ExpressionSurface(x="40*u", y="40*v", z="0.02*((40*u - 20)**2 - (40*v - 20)**2)", u=(0.0, 1.0),
                               v=(0.0, 1.0))
    assert concave_bend(saddle, path_on(saddle, [[0.5, 0.5]]))[0] == pytest.approx(0.04, rel=1e-6)
