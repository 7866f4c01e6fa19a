"""Machining-time model: closed forms for lines and squares, planner invariants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_core.contracts.model import MoveKind
from csfc_core.stages.machining_time import FeedModel, estimate, junction_speed, machining_time, plan_speeds

F_MM_MIN = 1200.0
F = F_MM_MIN / 60.0  # 20 mm/s
A = 200.0  # mm/s^2: F^2 / a = 2 mm


def model(**kw) -> FeedModel:
    return FeedModel(**{"feed": F_MM_MIN, "plunge_feed": 300.0, "rapid_feed": 6000.0, "acceleration": A, **kw})


def feeds(n: int) -> np.ndarray:
    return np.full(n, int(MoveKind.FEED), np.int8)


def polyline(*corners) -> np.ndarray:
    return np.asarray(corners, float)


def test_straight_line_from_rest_to_rest():
    L = 50.0
    got = estimate(polyline([0, 0, 0], [L, 0, 0]), feeds(2), model())
    assert got["total_s"] == pytest.approx(L / F + F / A, rel=1e-12)
    assert got["nominal_s"] == pytest.approx(L / F)
    assert got["cutting_s"] == got["total_s"] and got["rapid_s"] == 0.0


def test_short_line_never_reaches_the_feed():
    L = 1.0  # < F^2 / a: triangular profile, peak sqrt(a L)
    got = estimate(polyline([0, 0, 0], [0, L, 0]), feeds(2), model())
    assert got["total_s"] == pytest.approx(2.0 * np.sqrt(L / A), rel=1e-12)


def test_collinear_subdivision_changes_nothing():
    pts = np.column_stack([np.linspace(0.0, 30.0, 301), np.zeros(301), np.zeros(301)])
    got = estimate(pts, feeds(len(pts)), model())
    assert got["total_s"] == pytest.approx(30.0 / F + F / A, rel=1e-9)


def _side(L: float, v0: float, v1: float) -> float:
    """Time of one side when the feed is reached: L/F + ((F - v0)^2 + (F - v1)^2) / (2 a F)."""
    return L / F + ((F - v0) ** 2 + (F - v1) ** 2) / (2.0 * A * F)


@pytest.mark.parametrize("tolerance", [0.0, 0.01, 0.05])
def test_square_with_ninety_degree_corners(tolerance):
    L = 40.0
    square = polyline([0, 0, 0], [L, 0, 0], [L, L, 0], [0, L, 0], [0, 0, 0])
    got = estimate(square, feeds(5), model(corner_tolerance=tolerance))
    s = np.sin(np.pi / 4)
    vc = min(F, np.sqrt(A * tolerance * s / (1 - s)))
    expected = _side(L, 0, vc) + 2 * _side(L, vc, vc) + _side(L, vc, 0)
    assert got["total_s"] == pytest.approx(expected, rel=1e-12)
    if tolerance == 0.0:  # exact stops: four separate lines
        assert got["total_s"] == pytest.approx(4 * (L / F + F / A), rel=1e-12)


def test_reversal_stops_the_tool():
    there_and_back = polyline([0, 0, 0], [10, 0, 0], [0, 0, 0])
    got = estimate(there_and_back, feeds(3), model(corner_tolerance=1.0))
    assert got["total_s"] == pytest.approx(2 * (10 / F + F / A), rel=1e-12)


def test_move_kinds_use_their_own_rates():
    pts = polyline([0, 0, 105], [0, 0, 5], [100, 0, 5])
    kinds = np.array([MoveKind.RAPID, MoveKind.RAPID, MoveKind.PLUNGE], np.int8)
    got = estimate(pts, kinds, model(corner_tolerance=0.0))
    R, P = 100.0, 5.0  # mm/s
    assert got["rapid_s"] == pytest.approx(100 / R + R / A, rel=1e-12)
    assert got["linking_s"] == pytest.approx(100 / P + P / A, rel=1e-12)
    assert got["cutting_s"] == 0.0
    assert got["total_s"] == pytest.approx(got["rapid_s"] + got["linking_s"])


def test_rotation_only_move_takes_angle_over_rotary_feed():
    pts = polyline([0, 0, 0], [0, 0, 0])
    axes = np.array([[0.0, 0, 1], [np.sin(np.radians(30)), 0, np.cos(np.radians(30))]])
    got = estimate(pts, feeds(2), model(rotary_feed=600.0), axes=axes)  # 10 deg/s
    assert got["total_s"] == pytest.approx(3.0, rel=1e-9)
    assert estimate(pts, feeds(2), model(rotary_feed=None), axes=axes)["total_s"] == 0.0


def test_fast_axis_turn_slows_the_tip():
    pts = polyline([0, 0, 0], [100, 0, 0])
    axes = np.array([[0.0, 0, 1], [1.0, 0, 0]])  # 90 deg over 100 mm
    got = estimate(pts, feeds(2), model(rotary_feed=60.0), axes=axes)  # 1 deg/s -> 90 s at least
    V = 100.0 / 90.0
    assert got["total_s"] == pytest.approx(100 / V + V / A, rel=1e-9)


def test_junction_speed_closed_form():
    angles = np.radians([10.0, 45.0, 90.0, 135.0])
    d_in = np.tile([1.0, 0.0, 0.0], (len(angles), 1))
    d_out = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
    s = np.cos(angles / 2)  # sin of half the angle between the segments
    assert np.allclose(junction_speed(d_in, d_out, A, 0.02), np.sqrt(A * 0.02 * s / (1 - s)))


def _random_path(data, n):
    steps = data.draw(st.lists(st.tuples(*[st.floats(-5, 5)] * 3), min_size=n, max_size=n))
    return np.concatenate([[[0.0, 0.0, 0.0]], np.cumsum(np.asarray(steps), axis=0)])


@settings(max_examples=60, deadline=None)
@given(st.data(), st.integers(2, 30))
def test_planner_invariants(data, n):
    pts = _random_path(data, n)
    kinds = feeds(len(pts))
    m = model(corner_tolerance=data.draw(st.floats(0.0, 0.2)))
    base = estimate(pts, kinds, m)
    assert base["total_s"] >= base["nominal_s"] - 1e-9
    # The same path backwards takes the same time (the planner is symmetric).
    assert estimate(pts[::-1], kinds, m)["total_s"] == pytest.approx(base["total_s"], rel=1e-9, abs=1e-12)
    # A better machine is never slower.
    faster = FeedModel(m.feed, m.plunge_feed, m.rapid_feed, 2 * m.acceleration, m.corner_tolerance + 0.1)
    assert estimate(pts, kinds, faster)["total_s"] <= base["total_s"] + 1e-9
    # Inserting midpoints (collinear points) changes nothing.
    mid = np.empty((2 * len(pts) - 1, 3))
    mid[0::2], mid[1::2] = pts, (pts[:-1] + pts[1:]) / 2
    assert estimate(mid, feeds(len(mid)), m)["total_s"] == pytest.approx(base["total_s"], rel=1e-9, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 10.0), min_size=1, max_size=40), st.floats(0.1, 100.0))
def test_planned_speeds_are_feasible_and_maximal(lengths, a):
    L = np.asarray(lengths)
    limits = np.concatenate([[0.0], np.full(len(L) - 1, 7.0), [0.0]])
    v = plan_speeds(L, limits, a)
    assert np.all(v <= limits + 1e-9)
    assert np.all(np.abs(np.diff(v**2)) <= 2 * a * L * (1 + 1e-9) + 1e-9)
    # Maximal: every junction is held down by its own limit or by a neighbour's reach.
    w = v**2
    forward = np.concatenate([[np.inf], w[:-1] + 2 * a * L])
    backward = np.concatenate([w[1:] + 2 * a * L, [np.inf]])
    tight = np.minimum(np.minimum(limits**2, forward), backward)
    assert np.allclose(w, tight, rtol=1e-9, atol=1e-9)


def test_machining_time_reads_the_post_section():
    from csfc_core.contracts.model import Toolpath

    pts = polyline([0, 0, 0], [60, 0, 0])
    path = Toolpath(uv=np.zeros((2, 2)), points=pts, normals=np.tile([0, 0, 1.0], (2, 1)),
                    feed=np.tile([1.0, 0, 0], (2, 1)), kinds=feeds(2))
    post = {"feed": 600.0, "plunge_feed": 300.0, "acceleration": 50.0, "rapid_feed": None, "corner_tolerance": None}
    got = machining_time(path, post)
    assert got["total_s"] == pytest.approx(60 / 10 + 10 / 50)
    assert got["rapid_feed_mm_min"] == 10000.0 and got["corner_tolerance_mm"] == 0.01
