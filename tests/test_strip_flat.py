"""Flat-end machining strip (Lee 1998, docs/algorithms.md#strip-width-of-a-flat-end): closed forms and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.registry import default_registry
from csfc_cutters.flat import FlatCutter

R, H = 3.0, 0.1
FLAT = FlatCutter(Cutter("flat", R))


def widths(kappa, lead_deg, tilt_deg=0.0, h=H, cutter=FLAT):
    wl, wr = cutter.strip_halfwidths(kappa, h, np.radians(lead_deg), np.radians(tilt_deg))
    return np.asarray(wl), np.asarray(wr)


def closed_form(lead_deg, r=R, h=H):
    """w = 2 r sqrt(1 - s^2), s = 1 - h / (r sin lam), or 2 r when the rim stays below h."""
    rs = r * math.sin(math.radians(lead_deg))
    if rs < h:
        return 2 * r
    s = 1 - h / rs
    return 2 * r * math.sqrt(1 - s * s)


@pytest.mark.parametrize("lead, expected", [(3.0, 5.59), (5.0, 4.72), (10.0, 3.53), (1.0, 6.00)])
def test_flat_surface_closed_form_and_quoted_numbers(lead, expected):
    wl, wr = widths(0.0, lead)
    assert float(wl + wr) == pytest.approx(closed_form(lead), abs=1e-10)
    assert round(float(wl + wr), 2) == expected
    assert float(wl) == pytest.approx(float(wr), abs=1e-12)  # no tilt: symmetric


def test_closed_form_over_many_leads():
    leads = np.linspace(0.0, 60.0, 241)
    wl, wr = widths(np.zeros_like(leads), leads)
    expected = [closed_form(x) for x in leads]
    np.testing.assert_allclose(wl + wr, expected, atol=1e-9)


@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_closed_form_when_the_edge_is_within_one_grid_step_of_the_cc_point(h):
    # A fine finish (small h) at a steep lead puts the edge within the first
    # 2.8-degree step of the sampling grid: the bracket then starts at the CC node
    # itself, whose cos and sin are set exactly.
    leads = np.array([10.0, 30.0, 60.0, 80.0])
    wl, wr = widths(np.zeros_like(leads), leads, 0.0, h)
    np.testing.assert_allclose(wl + wr, [closed_form(x, h=h) for x in leads], rtol=1e-9)


def test_tilt_makes_the_strip_asymmetric_and_left_is_plus_y():
    # With om > 0 the tool turns from x_l towards y_l, its disc centre moves to -y_l
    # (right), and the lower arc is flatter on the right: the right strip is wider.
    # (docs/algorithms.md#strip-width-of-a-flat-end: the pair is also quoted as w_l = 1.855,
    # w_r = 1.467, the same numbers with the sides swapped; tests/test_strip_numeric.py confirms this
    # naming by brute force in 3-D.)
    wl, wr = widths(0.0, 10.0, 20.0)
    assert float(wl) == pytest.approx(1.467, abs=5e-4)
    assert float(wr) == pytest.approx(1.855, abs=5e-4)
    wl2, wr2 = widths(0.0, 10.0, -20.0)
    assert float(wl2) == pytest.approx(float(wr), abs=1e-12)
    assert float(wr2) == pytest.approx(float(wl), abs=1e-12)


def _ellipse(theta, lead, tilt, r=R):
    cl, sl, cw, sw = np.cos(lead), np.sin(lead), np.cos(tilt), np.sin(tilt)
    return r * (cw * np.cos(theta) - cl * sw * (1 - np.sin(theta))), r * sl * (1 - np.sin(theta))


def test_naive_root_search_would_pick_the_far_intersection():
    # lam = 1 deg: the lower arc never rises to h, so the strip is the whole
    # diameter; the upper arc does cross Z = h and a root search over the full
    # ellipse finds it (2.49 mm), which is wrong.
    lead = math.radians(1.0)
    theta = np.linspace(-np.pi / 2, 3 * np.pi / 2, 200001)
    Y, Z = _ellipse(theta, lead, 0.0)
    upper = (theta > np.pi / 2 + np.pi / 2) | (theta < 0)  # the far half, beyond the extreme points
    far = np.flatnonzero(np.diff(np.sign(Z - H)) != 0)
    assert far.size and np.all(upper[far])
    naive = 2 * np.abs(Y[far[0]])
    assert naive == pytest.approx(2.49, abs=0.01)
    wl, wr = widths(0.0, 1.0)
    assert float(wl + wr) == pytest.approx(6.0, abs=1e-12)


def _independent_edges(kappa, lead, tilt, h=H, r=R, n=400001):
    """Edges by a dense scan of the lower arc against the circle written with R = 1/kappa."""
    t0 = math.atan(math.cos(lead) * math.tan(tilt))
    out = []
    for end in (t0, t0 + math.pi):
        theta = np.linspace(np.pi / 2, end, n)
        Y, Z = _ellipse(theta, lead, tilt, r)
        if kappa == 0:
            inside = Z < h
        else:
            Rk = 1 / kappa
            dist = np.hypot(Y, Z - Rk)
            inside = dist > Rk - h if kappa > 0 else dist < abs(Rk) + h
        k = np.argmin(inside) if not inside.all() else n - 1
        Ye, Ze = Y[k], Z[k]
        if kappa == 0:
            out.append(abs(Ye))
        else:
            out.append(abs(math.atan2(abs(kappa) * abs(Ye), 1 - kappa * Ze)) / abs(kappa))
    return out


@pytest.mark.parametrize(
    "kappa, lead, tilt",
    [(0.05, 12.0, 0.0), (0.2, 40.0, 15.0), (-0.05, 5.0, 0.0), (-0.3, 2.0, -25.0), (0.1, 20.0, 50.0), (-0.1, 0.0, 30.0)],
)
def test_edges_match_a_dense_scan_with_the_plain_circle_equation(kappa, lead, tilt):
    wl, wr = widths(kappa, lead, tilt)
    el, er = _independent_edges(kappa, math.radians(lead), math.radians(tilt))
    assert float(wl) == pytest.approx(el, abs=2e-4)
    assert float(wr) == pytest.approx(er, abs=2e-4)


@settings(max_examples=40, deadline=None)
@given(kappa=st.just(0.0) | st.floats(1e-4, 0.3), lead=st.floats(0.0, 60.0), tilt=st.floats(-75.0, 75.0),
       h=st.floats(0.005, 0.4))
@example(kappa=0.0, lead=1.0, tilt=75.0, h=0.071)   # no crossing on the lower arc: scanned to the extreme point
@example(kappa=0.0, lead=1.0, tilt=-75.0, h=0.071)
@example(kappa=0.0, lead=1.0, tilt=88.0, h=0.071)   # the right side scans to the grid's last nodes
@example(kappa=0.05, lead=10.0, tilt=89.0, h=0.1)
def test_edges_match_the_dense_scan_anywhere(kappa, lead, tilt, h):
    """Any concave or flat section, lead, tilt and tolerance: where the scan stops, the bracket
    it hands the root finder and the extreme point all decide the edge (a bracket one node off,
    or the grid's angles shifted, gives another root). The reference writes the circle with
    R = 1 / kappa, so a curvature below 1e-4 / mm is drawn as 0."""
    wl, wr = widths(kappa, lead, tilt, h=h)
    el, er = _independent_edges(kappa, math.radians(lead), math.radians(tilt), h=h)
    assert float(wl) == pytest.approx(el, abs=2e-4)
    assert float(wr) == pytest.approx(er, abs=2e-4)


def test_a_crossing_just_past_the_extreme_point_is_not_the_edge_in_a_mixed_batch():
    # Lead 1 deg, tilt +-20 deg: the lower arc stays under h = 0.071 (its highest
    # point, the extreme point, is at 0.0703 mm) and the rim crosses h on its upper
    # arc 1 degree further on. In a batch with steeper tilts the grid covers more
    # nodes than these points' lower arcs: the nodes past their extreme points must
    # not be read as a crossing (it would move the edge by 3.4e-4 mm).
    cases = [(1.0, 20.0), (1.0, -20.0), (1.0, 70.0), (1.0, -70.0)]
    lead, tilt = (np.array(c) for c in zip(*cases))
    wl, wr = widths(np.zeros(len(cases)), lead, tilt, h=0.071)
    for i, (lam, om) in enumerate(cases):
        el, er = _independent_edges(0.0, math.radians(lam), math.radians(om), h=0.071)
        assert float(wl[i]) == pytest.approx(el, abs=5e-5)
        assert float(wr[i]) == pytest.approx(er, abs=5e-5)


def test_virtual_arc_form_is_continuous_through_zero_curvature():
    for lead, tilt in [(5.0, 0.0), (10.0, 20.0), (0.0, 0.0), (1.0, 30.0)]:
        w0 = np.array(widths(0.0, lead, tilt))
        for k in (1e-12, -1e-12, 1e-8, -1e-8):
            np.testing.assert_allclose(np.array(widths(k, lead, tilt)), w0, atol=1e-6)


def test_strip_widens_with_concave_and_narrows_with_convex_curvature():
    # Not monotone in kappa in general (the arc measure of a fixed extreme point
    # is not), but a concave section gives more than a flat one, a convex less.
    for lead in (10.0, 20.0, 40.0):
        for tilt in (0.0, 20.0):
            w = [float(sum(widths(k, lead, tilt))) for k in (-0.05, 0.0, 0.03)]
            assert w[0] < w[1] < w[2]


def test_min_lead():
    k = np.array([-1.0, 0.0, 0.1, 0.2, 1 / 3 - 1e-9, 1 / 3, 0.5])
    lam = FLAT.min_lead(k)
    np.testing.assert_allclose(lam[:5], [0, 0, math.asin(0.3), math.asin(0.6), math.asin(3 * (1 / 3 - 1e-9))])
    assert np.isnan(lam[5:]).all()


def test_no_gouge_free_strip_where_the_section_is_tighter_than_the_tool():
    wl, wr = widths(np.array([0.3, 1 / 3, 0.5]), 30.0)
    assert np.isfinite(wl[0]) and np.isnan(wl[1:]).all() and np.isnan(wr[1:]).all()


def test_a_nan_lead_or_tilt_is_nan_at_that_point_only():
    # Orientation can leave NaN where no gouge-free lead exists; the other points
    # of the batch keep the widths they have on their own.
    kappa = np.array([0.0, 0.0, 0.0, 0.05])
    lead, tilt = np.array([10.0, np.nan, 10.0, 12.0]), np.array([20.0, 20.0, np.nan, 0.0])
    wl, wr = widths(kappa, lead, tilt)
    assert np.isnan(wl[1:3]).all() and np.isnan(wr[1:3]).all()
    for i in (0, 3):
        alone = widths(kappa[i], lead[i], tilt[i])
        assert (float(wl[i]), float(wr[i])) == pytest.approx((float(alone[0]), float(alone[1])), abs=1e-12)


def test_vectorised_over_mixed_shapes():
    kappa = np.linspace(-0.2, 0.2, 12).reshape(3, 4)
    lead = np.radians(15.0)
    tilt = np.radians(np.linspace(-30, 30, 4))
    wl, wr = FLAT.strip_halfwidths(kappa, H, lead, tilt)
    assert wl.shape == wr.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            a, b = FLAT.strip_halfwidths(kappa[i, j], H, lead, tilt[j])
            assert float(wl[i, j]) == pytest.approx(float(a), abs=1e-12)
            assert float(wr[i, j]) == pytest.approx(float(b), abs=1e-12)


# ------------------------------------------------------------ properties
def bound(kappa, r=R, h=H):
    """Largest possible strip: the arc under the tool's extreme points (see _common.surface_arc)."""
    if kappa <= 1e-9:
        return 2 * r + 1e-8
    Rk = 1 / kappa
    return 2 * Rk * math.asin(min(1.0, r / (Rk - h)))


lead_strategy = st.floats(0.0, 80.0)
tilt_strategy = st.floats(-75.0, 75.0)


@settings(max_examples=80, deadline=None)
@given(kappa=st.floats(-0.5, 0.3), lead=lead_strategy, tilt=tilt_strategy, h=st.floats(0.001, 0.5))
def test_widths_are_positive_and_bounded(kappa, lead, tilt, h):
    lam_min = math.degrees(FLAT.min_lead(kappa))
    lead = max(lead, lam_min)  # a gouge-free orientation
    wl, wr = widths(kappa, lead, tilt, h)
    assert wl > 0 and wr > 0
    assert wl + wr <= bound(kappa, h=h) + 1e-9
    if kappa <= 0:
        assert wl + wr <= FLAT.cutter.diameter + 1e-12


@settings(max_examples=80, deadline=None)
@given(kappa=st.floats(-0.5, 0.3), lead=lead_strategy, tilt=tilt_strategy, h=st.floats(0.001, 0.5))
def test_widths_are_continuous_in_lead(kappa, lead, tilt, h):
    lead = max(lead, math.degrees(FLAT.min_lead(kappa)))
    a = np.array(widths(kappa, lead, tilt, h))
    b = np.array(widths(kappa, lead + 1e-7, tilt, h))
    # Where the crossing appears the width has a square-root onset: |dw| <= C sqrt(dlam).
    assert np.all(np.abs(a - b) <= 20 * R * math.sqrt(math.radians(1e-7)))


@settings(max_examples=80, deadline=None)
@given(kappa=st.floats(-0.5, 0.3), lead=lead_strategy, tilt=tilt_strategy, h=st.floats(0.001, 0.4), dh=st.floats(0.0, 0.2))
@example(kappa=-0.5, lead=7.0, tilt=43.0, h=0.3125, dh=0.125)  # the edge passes the polar-angle peak
def test_widths_grow_with_the_scallop_tolerance(kappa, lead, tilt, h, dh):
    lead = max(lead, math.degrees(FLAT.min_lead(kappa)))
    a = np.array(widths(kappa, lead, tilt, h))
    b = np.array(widths(kappa, lead, tilt, h + dh))
    assert np.all(b >= a - 1e-9)


def test_the_rim_touches_the_cc_point_from_above_the_tangent_plane():
    # The bottom rim (centre: the tip, radius r, square to the axis) has its lowest
    # point along the normal at the CC point, and the axis is
    # (sin lam cos om, sin lam sin om, cos lam) in (feed, normal x feed, normal).
    rng = np.random.default_rng(11)
    n_poses = 20
    cc = rng.uniform(-10, 10, (n_poses, 3))
    normal = rng.normal(size=(n_poses, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    feed = np.cross(normal, rng.normal(size=(n_poses, 3)))
    feed /= np.linalg.norm(feed, axis=1, keepdims=True)
    lead, tilt = np.radians(rng.uniform(1, 60, n_poses)), np.radians(rng.uniform(-60, 60, n_poses))
    tip, axis = FLAT.tool_pose(cc, normal, feed, lead, tilt)
    left = np.cross(normal, feed)
    expected_axis = (np.sin(lead) * np.cos(tilt))[:, None] * feed + (np.sin(lead) * np.sin(tilt))[:, None] * left
    expected_axis += np.cos(lead)[:, None] * normal
    np.testing.assert_allclose(axis, expected_axis, atol=1e-12)
    phi = np.linspace(0.0, 2.0 * np.pi, 3601)
    for i in range(n_poses):
        u = np.cross(axis[i], normal[i])
        u /= np.linalg.norm(u)
        v = np.cross(axis[i], u)
        rim = tip[i] + R * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
        height = (rim - cc[i]) @ normal[i]
        assert abs(float(np.dot(tip[i] - cc[i], axis[i]))) < 1e-12  # the CC point is in the rim's plane
        assert height.min() == pytest.approx(0.0, abs=1e-5)  # nothing of the rim below the tangent plane
        assert np.linalg.norm(rim[np.argmin(height)] - cc[i]) < 2e-2  # the lowest rim point is the CC point


def test_the_pose_depends_on_the_feed_only_through_its_tangent_direction():
    # The local frame's x_l is the feed projected onto the tangent plane: a feed with
    # a component along the normal, or of another length, gives the same pose, and so
    # does a normal of another length.
    rng = np.random.default_rng(5)
    cc = rng.uniform(-10, 10, (10, 3))
    normal = rng.normal(size=(10, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    tangent = np.cross(normal, rng.normal(size=(10, 3)))
    lead, tilt = np.radians(rng.uniform(1, 60, 10)), np.radians(rng.uniform(-60, 60, 10))
    tip, axis = FLAT.tool_pose(cc, normal, tangent, lead, tilt)
    skewed = 2.5 * tangent + rng.uniform(-3, 3, (10, 1)) * normal
    tip2, axis2 = FLAT.tool_pose(cc, 3.0 * normal, skewed, lead, tilt)
    np.testing.assert_allclose(tip2, tip, atol=1e-12)
    np.testing.assert_allclose(axis2, axis, atol=1e-12)


# ----------------------------------------------------------------- plugin
def test_options_and_registration():
    cls = default_registry().load("cutter", "flat")
    assert cls is FlatCutter
    model = cls.from_options({"radius": 3})
    assert model.cutter == Cutter("flat", 3.0, 0.0, 50.0)
    with pytest.raises(InputError, match="cutter.radius: must be > 0"):
        cls.from_options({"radius": -3})
    with pytest.raises(InputError, match="cutter.radius: is required"):
        cls.from_options({})
    assert {"flat", "ball", "bull"} <= set(default_registry().names("cutter"))
