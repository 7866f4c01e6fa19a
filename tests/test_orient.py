"""Orientation along the path: lead per point, smooth axis changes, global gouge check,
kinematic-error refinement."""

from __future__ import annotations

import numpy as np
import pytest

from csfc_core.contracts.errors import InputError
from csfc_core.stages.kinematic_error import kinematic_error, limit_kinematic_error
from csfc_core.contracts.model import MoveKind, Toolpath
from csfc_orient.gouge_free import Orienter, OrientOptions, orient_path
from csfc_core.contracts.region import Region
from csfc_core.contracts.registry import default_registry
from csfc_core.stages.strip import ScallopStrip
from csfc_cutters.flat import FlatCutter
from csfc_core.contracts.model import Cutter
from csfc_surfaces.expression import ExpressionSurfaceLoader
from csfc_core.contracts.interfaces import LoadContext


def surface(x, y, z, u=(0.0, 1.0), v=(0.0, 1.0)):
    return ExpressionSurfaceLoader().load({"x": x, "y": y, "z": z, "u": list(u), "v": list(v), "flip_normal": False},
                                          LoadContext("test", __import__("pathlib").Path(".")))


def cc_path(s, uv):
    """A feed-only CC path through parameter points ``uv``."""
    uv = np.asarray(uv, float)
    d = s.derivatives(uv[:, 0], uv[:, 1], order=1)
    n = np.cross(d.Su, d.Sv)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    feed = np.diff(d.S, axis=0, append=d.S[-1:] + (d.S[-1:] - d.S[-2:-1]))
    feed -= np.einsum("ij,ij->i", feed, n)[:, None] * n
    feed /= np.linalg.norm(feed, axis=1, keepdims=True)
    kinds = np.full(len(uv), MoveKind.FEED, np.int8)
    kinds[0] = MoveKind.PLUNGE
    return Toolpath(uv, d.S, n, feed, kinds)


def setup(s, radius=3.0, scallop=0.1, lead=2.0):
    cutter = FlatCutter(Cutter("flat", radius))
    return ScallopStrip(s, cutter, scallop, lead_deg=lead), cutter


PLANE = ("100*u", "100*v", "0*u")


def test_plane_keeps_the_default_lead_everywhere():
    s = surface(*PLANE)
    strip, cutter = setup(s, lead=5.0)
    u = np.linspace(0.1, 0.9, 40)
    path = cc_path(s, np.column_stack([u, np.full_like(u, 0.5)]))
    out = orient_path(path, s, Region.whole_domain(s.domain), strip, cutter)
    assert np.allclose(np.degrees(out.lead_rad), 5.0)
    assert out.info["retilted_poses"] == 0
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", out.axes, out.normals), -1, 1)))
    assert np.allclose(angle, 5.0, atol=1e-9)
    # The axis leans back from the feed direction (the CC point is at the front of the rim).
    assert np.all(np.einsum("ij,ij->i", out.axes, out.feed) < 0) or np.all(np.einsum("ij,ij->i", out.axes, out.feed) > 0)


def test_a_right_angle_turn_gets_intermediate_orientations():
    s = surface(*PLANE)
    strip, cutter = setup(s, lead=10.0)
    leg = np.linspace(0.2, 0.5, 16)
    uv = np.vstack([np.column_stack([leg, np.full(16, 0.2)]), np.column_stack([np.full(15, 0.5), leg[1:]])])
    path = cc_path(s, uv)
    out = orient_path(path, s, Region.whole_domain(s.domain), strip, cutter, OrientOptions(max_axis_step_deg=3.0))
    steps = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", out.axes[1:], out.axes[:-1]), -1, 1)))
    assert steps.max() <= 3.0 + 1e-6
    # The axis turns by 2 * 10 * sin(45 deg) ~ 14 deg at the corner: at least 4 points inserted.
    assert out.info["orientation_points_added"] >= 4
    # The path turns on the spot: the tool turns about the corner's contact point.
    at_corner = np.all(np.isclose(out.uv, [0.5, 0.2]), axis=1)
    assert at_corner.sum() >= 5
    on_surface = s.point(out.uv[:, 0], out.uv[:, 1])
    assert np.allclose(on_surface, out.points)


def test_global_check_retilts_where_the_local_test_is_blind():
    """On Example 1's ridge flank the curvature at the CC point is ~0 (local lead 2 deg) but the
    tool's rim reaches the concave part: the global check must lean the tool further, and the
    independent N-buffer verifier must find no gouge deeper than the chord tolerance."""
    from csfc_core.contracts.interfaces import VerifyRequest
    from csfc_verify.verifier import NBufferVerifier

    s = surface("100*u - 50", "100*v - 50", "10*exp(-40*(2*u - 0.5 - v)**2) - 15")
    strip, cutter = setup(s, lead=2.0)
    u = np.linspace(0.55, 0.72, 60)
    path = cc_path(s, np.column_stack([u, np.full_like(u, 0.8714)]))
    region = Region([[0.5, 0.82], [0.77, 0.82], [0.77, 0.92], [0.5, 0.92]], domain=s.domain)
    blind = orient_path(path, s, region, strip, cutter, OrientOptions(gouge_check=False))
    checked = orient_path(path, s, region, strip, cutter, OrientOptions(gouge_tolerance_mm=0.002))
    assert checked.info["retilted_poses"] > 0
    # The pass runs along u: compare the leads at the same places (checking inserts points).
    checked_lead = np.interp(blind.uv[:, 0], checked.uv[:, 0], checked.lead_rad)
    assert np.max(checked_lead - blind.lead_rad) > np.radians(2.0)

    def gouge(tp):
        req = VerifyRequest(s, Region([[0.56, 0.86], [0.71, 0.86], [0.71, 0.88], [0.56, 0.88]], domain=s.domain),
                            cutter.cutter, tp, 0.1, options={"gouge_tolerance": 0.002})
        return NBufferVerifier().verify(req)["max_gouge_mm"]

    assert gouge(blind) > 0.05
    assert gouge(checked) < 0.01


def test_unavoidable_gouge_names_the_place_and_suggests_a_smaller_tool():
    # A concave cylinder of radius 2 mm: a flat end of radius 3 must gouge (r k = 1.5 >= 1).
    s = surface("2*sin(u)", "10*v", "-2*cos(u)", u=(-1.0, 1.0), v=(0.0, 1.0))
    strip, cutter = setup(s)
    path = cc_path(s, np.column_stack([np.zeros(10), np.linspace(0.1, 0.9, 10)]))
    with pytest.raises(InputError) as info:
        orient_path(path, s, Region.whole_domain(s.domain), strip, cutter)
    message = str(info.value)
    assert "(u, v) = (0, 0.1)" in message and "tool radius below 2 mm" in message


def test_kinematic_error_is_bounded_by_inserted_points():
    from csfc_machines.plugin import BuiltinMachine  # noqa: F401  (registers the file machines)

    s = surface("100*u - 50", "100*v - 50", "10*exp(-40*(2*u - 0.5 - v)**2) - 15")
    strip, cutter = setup(s, lead=2.0)
    u = np.linspace(0.2, 0.8, 25)
    path = cc_path(s, np.column_stack([u, np.full_like(u, 0.5)]))
    options = OrientOptions()
    region = Region.whole_domain(s.domain)
    orienter = Orienter(s, strip, cutter, options, region=region)
    oriented = orient_path(path, s, region, strip, cutter, options, orienter=orienter)
    registry = default_registry()
    kin = registry.load("machine", "xyzac-trt")().build({"tcp": None, "tool_length": 0.0})
    J0 = kin.inverse(oriented.tips, oriented.axes)
    before = kinematic_error(kin, J0[:-1], J0[1:]).max()
    tol = before / 8
    refined, joints, report = limit_kinematic_error(oriented, kin, orienter, tol)
    after = kinematic_error(kin, joints[:-1], joints[1:])
    assert report["points_added"] > 0 and report["segments_over_tolerance"] == 0
    assert after.max() <= tol
    # New points are CC points on the surface with their own orientation.
    assert np.allclose(s.point(refined.uv[:, 0], refined.uv[:, 1]), refined.points)
    tcp = registry.load("machine", "xyzac-trt")().build({"tcp": True, "tool_length": 0.0})
    _, _, tcp_report = limit_kinematic_error(oriented, tcp, orienter, tol)
    assert tcp_report["points_added"] == 0


def test_a_path_that_asks_for_more_lead_gets_it_there_and_only_there():
    """``Toolpath.min_lead_rad`` is a floor: rows asking for 12 degrees lean 12 degrees (the axis
    12 degrees off the normal), rows asking for less than the strip's 5 degrees or nothing (NaN)
    keep 5; the points the orientation inserts (a right-angle turn, split into steps) ask as the
    segment's end does."""
    s = surface(*PLANE)
    strip, cutter = setup(s, lead=5.0)
    u = np.linspace(0.1, 0.5, 20)
    uv = np.vstack([np.column_stack([u, np.full_like(u, 0.5)]), np.column_stack([np.full(20, 0.5), np.linspace(0.52, 0.9, 20)])])
    path = cc_path(s, uv)
    floor = np.full(len(uv), np.nan)
    floor[20:] = np.radians(12.0)
    floor[5:10] = np.radians(2.0)
    path.min_lead_rad = floor
    out = orient_path(path, s, Region.whole_domain(s.domain), strip, cutter, OrientOptions(max_axis_step_deg=3.0))
    assert len(out) > len(path)  # the turn was split
    asked = np.nan_to_num(out.min_lead_rad) > np.radians(10.0)
    assert asked.sum() >= 20
    assert np.allclose(np.degrees(out.lead_rad[asked]), 12.0)
    assert np.allclose(np.degrees(out.lead_rad[~asked]), 5.0)
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", out.axes, out.normals), -1, 1)))
    assert np.allclose(angle[asked], 12.0, atol=1e-9)
    assert out.info["retilted_poses"] == 0  # a lead asked for is planned, not a re-tilt


def test_points_the_kinematic_refinement_inserts_keep_the_lead_the_path_asked_for():
    """Midpoints between two rows that ask for 15 degrees are posed at 15 degrees."""
    s = surface(*PLANE)
    strip, cutter = setup(s, lead=5.0)
    u = np.linspace(0.1, 0.9, 5)
    path = cc_path(s, np.column_stack([u, np.full_like(u, 0.5)]))
    path.min_lead_rad = np.full(len(u), np.radians(15.0))
    orienter = Orienter(s, strip, cutter, OrientOptions(), "test", Region.whole_domain(s.domain))
    oriented = orient_path(path, s, Region.whole_domain(s.domain), strip, cutter, orienter=orienter)
    from csfc_core.stages.kinematic_error import _insert_after, _midpoints

    seg = np.arange(len(oriented) - 1)
    seg = seg[np.all(np.isfinite(oriented.uv[seg]), axis=1) & np.all(np.isfinite(oriented.uv[seg + 1]), axis=1)]
    rows = _midpoints(oriented, seg, orienter)
    assert np.allclose(np.degrees(rows["lead_rad"]), 15.0)
    assert np.allclose(np.degrees(rows["min_lead_rad"]), 15.0)
    refined = _insert_after(oriented, seg, rows)
    assert len(refined) == len(oriented) + len(seg)
    assert np.allclose(np.degrees(refined.min_lead_rad[np.isfinite(refined.min_lead_rad)]), 15.0)
