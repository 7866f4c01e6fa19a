"""Ball-end and bull-nose strips: the §3.4 table, the law of cosines, and the limits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.registry import default_registry
from csfc_cutters._common import virtual_arc
from csfc_cutters.ball import BallCutter
from csfc_cutters.bull import BullCutter
from csfc_cutters.flat import FlatCutter

R, H = 3.0, 0.1
BALL = BallCutter(Cutter("ball", R, R))
FLAT = FlatCutter(Cutter("flat", R))


def total(cutter, kappa, lead=0.0, tilt=0.0, h=H):
    wl, wr = cutter.strip_halfwidths(kappa, h, np.radians(lead), np.radians(tilt))
    return np.asarray(wl) + np.asarray(wr)


def bull(rc, radius=R):
    return BullCutter(Cutter("bull", radius, rc))


# --------------------------------------------------------------------- ball
@pytest.mark.parametrize(
    "kappa, expected",
    [(0.0, 1.536), (-1 / 20, 1.429), (1 / 20, 1.671), (-1 / 5, 1.203), (1 / 5, 2.460)],
)
def test_ball_table_of_section_3_4(kappa, expected):
    assert round(float(total(BALL, kappa)), 3) == expected


def law_of_cosines(Rs, r=R, h=H):
    """Step-over 2 R arccos(...) of docs/algorithms.md#strip-width-of-a-ball-end (signed radius: > 0 concave)."""
    if Rs < 0:
        Rc = -Rs
        c = ((Rc + r) ** 2 + (Rc + h) ** 2 - r * r) / (2 * (Rc + r) * (Rc + h))
    else:
        Rc = Rs
        c = ((Rc - r) ** 2 + (Rc - h) ** 2 - r * r) / (2 * (Rc - r) * (Rc - h))
    return 2 * Rc * math.acos(c)


@pytest.mark.parametrize("Rs", [-2.0, -5.0, -20.0, -200.0, 5.0, 8.0, 20.0, 200.0])
def test_ball_equals_the_law_of_cosines(Rs):
    assert float(total(BALL, 1 / Rs)) == pytest.approx(law_of_cosines(Rs), rel=1e-9)


def test_ball_flat_section_and_continuity_through_zero():
    flat = 2 * math.sqrt(2 * R * H - H * H)
    assert float(total(BALL, 0.0)) == pytest.approx(flat, abs=1e-12)
    for k in (1e-14, -1e-14, 1e-9, -1e-9):
        assert float(total(BALL, k)) == pytest.approx(flat, abs=1e-7)


def test_ball_ignores_orientation():
    k = np.linspace(-0.3, 0.3, 7)
    w0 = total(BALL, k)
    for lead, tilt in [(10, 0), (30, 45), (70, -60)]:
        np.testing.assert_array_equal(total(BALL, k, lead, tilt), w0)


def test_ball_gouges_when_the_concave_radius_is_not_larger_than_r():
    w = total(BALL, np.array([1 / 3.2, 1 / 3.0, 1 / 2.0]))
    assert np.isfinite(w[0]) and np.isnan(w[1:]).all()
    np.testing.assert_array_equal(BALL.min_lead(np.array([-1.0, 0.0, 0.3, 1 / 3, 1.0])), [0, 0, 0, np.nan, np.nan])


def test_ball_cusp_above_the_equator_is_capped_at_the_equator():
    # Concave radius 3.05 > r: the cusp would be above the ball's equator, so the
    # equator point (Y = r, Z = r) bounds the strip: 2 R atan2(r, R - r).
    Rs = 3.05
    assert float(total(BALL, 1 / Rs)) == pytest.approx(2 * Rs * math.atan2(R, Rs - R), rel=1e-12)


def cusp_or_equator_width(Rs, r=R, h=H):
    """Step-over on a concave section of radius ``Rs > r`` from the two circles' crossing.

    Cross-section with the CC point at the origin: the ball's circle has centre
    (0, r), radius r; the points at scallop height h lie on the circle of centre
    (0, Rs), radius Rs - h. The crossing is ``a`` above the ball's centre along
    the line of centres (the usual two-circle formula). Below the equator
    (a <= 0) the strip ends at the cusp; above it the ball's side is not on the
    cutting end and the equator point (r, r) bounds the strip. The width is the
    arc on the section, 2 Rs times the angle about its centre.
    """
    d = Rs - r
    a = (r * r - (Rs - h) ** 2 + d * d) / (2 * d)
    if a <= 0:
        Y, Z = math.sqrt(r * r - a * a), r + a
    else:
        Y, Z = r, r
    return 2 * Rs * math.atan2(Y, Rs - Z), a


def test_ball_near_the_equator_on_concave_radii_just_above_r():
    # Radii from 3.001 to 3.4 mm: the cusp passes from far above the equator,
    # through it (at about 3.1015 mm), to well below; the cusp height is sampled
    # within 5 % of r on either side of the equator.
    radii = np.concatenate([np.linspace(3.001, 3.2, 400), np.linspace(3.2, 3.4, 21)])
    expected, heights = zip(*(cusp_or_equator_width(Rs) for Rs in radii))
    heights = np.array(heights)
    assert ((heights > 0) & (heights < 0.05 * R)).sum() >= 3 and ((heights < 0) & (heights > -0.05 * R)).sum() >= 3
    np.testing.assert_allclose(total(BALL, 1 / radii), expected, rtol=1e-9)


def test_ball_on_a_tight_convex_section_stops_at_the_tangent_ray():
    # A big scallop on a convex radius of 2 mm: the cusp lies beyond the point
    # where rays from the section's centre stop meeting the ball, so the strip
    # is the arc under the tangent rays, 2 R asin(r / (R + r)), whatever h.
    for h in (2.0, 2.5, 3.0):
        assert float(total(BALL, -0.5, h=h)) == pytest.approx(2 * 2.0 * math.asin(3.0 / 5.0), rel=1e-12)
    assert float(total(BALL, -0.5, h=1.5)) < 2 * 2.0 * math.asin(3.0 / 5.0)


# --------------------------------------------------------------------- bull
GRID = [(k, lead, tilt) for k in (-0.4, -0.05, 0.0, 0.05, 0.2, 0.3) for lead in (0.0, 1.0, 10.0, 40.0) for tilt in (0.0, 25.0, -60.0)]


def test_bull_with_full_corner_is_the_ball():
    k, lead, tilt = (np.array(c) for c in zip(*GRID))
    np.testing.assert_allclose(total(bull(R), k, lead, tilt), total(BALL, k), atol=1e-9)


def test_bull_tends_to_the_flat_end_as_the_corner_vanishes():
    k, lead, tilt = (np.array(c) for c in zip(*GRID))
    lead = np.maximum(lead, np.degrees(FLAT.min_lead(k)))  # gouge-free for the flat end
    flat = total(FLAT, k, lead, tilt)
    np.testing.assert_allclose(total(bull(0.0), k, lead, tilt), flat, atol=1e-9)
    errors = [np.max(np.abs(total(bull(rc), k, lead, tilt) - flat)) for rc in (1e-1, 1e-2, 1e-3, 1e-4)]
    assert errors[-1] < 1e-3
    # First-order convergence: each tenfold smaller corner is about ten times closer.
    for a, b in zip(errors, errors[1:]):
        assert b < 0.2 * a


def test_bull_on_a_plane_without_lead_is_ring_plus_corner():
    # lam = 0: the flat bottom (radius R0) touches, the corner rises to h at
    # R0 + sqrt(rc^2 - (rc - h)^2) from the axis on either side.
    for rc in (0.5, 1.0, 2.0):
        expected = 2 * ((R - rc) + math.sqrt(rc * rc - (rc - H) ** 2))
        assert float(total(bull(rc), 0.0, 0.0, 0.0)) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("lead_deg", [0.0, 0.3, 0.6])
def test_bull_whose_whole_profile_is_within_tolerance_ends_at_the_corner_equator(lead_deg):
    # A small corner (0.04 mm) at a small lead on a concave section: the profile's
    # highest point, the extreme point (R, rc + R0 sin lam), is below h = 0.1 mm, and on a
    # concave section G(Y, Z) >= (Z - h) (kappa (Z + h) - 2) > 0 for Z < h, so all of the
    # profile is within tolerance and each half-width is the arc to the foot of the extreme
    # point, exactly (module notes); the corner above its equator is not part of the profile.
    R0, rc = 3.0 - 0.04, 0.04
    lam = math.radians(lead_deg)
    for k in (0.01, 0.1, 0.2):
        Y, Z = 3.0, rc + R0 * math.sin(lam)
        assert Z < 0.1 and virtual_arc(Y, Z, k, 0.1) > 0
        wl, wr = bull(rc, 3.0).strip_halfwidths(k, 0.1, lam, 0.0)
        expected = math.atan2(k * Y, 1 - k * Z) / k
        assert float(wl) == pytest.approx(expected, abs=1e-12)
        assert float(wr) == pytest.approx(expected, abs=1e-12)


def test_bull_is_continuous_as_the_lead_goes_to_zero():
    c = bull(1.0)
    for k in (-0.2, 0.0, 0.1):
        for tilt in (0.0, 30.0):
            w = total(c, k, np.degrees([0.0, 1e-12, 1e-10, 1e-8, 1e-6]), tilt)
            np.testing.assert_allclose(w, w[0], atol=1e-5)


def test_bull_min_lead_reduces_to_the_flat_and_ball_rules():
    k = np.array([-0.5, 0.0, 0.05, 0.1, 0.2, 1 / 3, 0.5])
    np.testing.assert_allclose(bull(0.0).min_lead(k), FLAT.min_lead(k), equal_nan=True)
    np.testing.assert_allclose(bull(R).min_lead(k), BALL.min_lead(k), equal_nan=True)
    # rc = 1: the disc of radius 2 on the offset surface of curvature k / (1 - k).
    got = bull(1.0).min_lead(np.array([0.1, 0.2]))
    np.testing.assert_allclose(got, np.arcsin([2 * 0.1 / 0.9, 2 * 0.2 / 0.8]))


def test_bull_has_no_strip_where_the_section_is_tighter_than_the_tool_or_the_pose_is_nan():
    # R k >= 1: no lead avoids gouging (min_lead is NaN there too); a NaN lead or tilt
    # is NaN at its point only, the others keep the widths they have on their own.
    tool = bull(1.0)
    kappa = np.array([0.3, 1 / 3, 0.5, 0.0, 0.0, 0.05])
    lead = np.radians([30.0, 30.0, 30.0, np.nan, 10.0, 12.0])
    tilt = np.radians([0.0, 0.0, 0.0, 20.0, np.nan, 5.0])
    wl, wr = tool.strip_halfwidths(kappa, H, lead, tilt)
    assert np.isnan(tool.min_lead(kappa[1:3])).all()
    assert np.isnan(wl[1:5]).all() and np.isnan(wr[1:5]).all()
    for i in (0, 5):
        alone = tool.strip_halfwidths(kappa[i], H, lead[i], tilt[i])
        assert (float(wl[i]), float(wr[i])) == pytest.approx((float(alone[0]), float(alone[1])), abs=1e-12)
        assert np.isfinite(alone).all()


def test_bull_options():
    cls = default_registry().load("cutter", "bull")
    assert cls is BullCutter
    assert cls.from_options({"radius": 5, "corner_radius": 1}).cutter == Cutter("bull", 5.0, 1.0, 50.0)
    for rc in (0, 5):  # both limits are allowed: flat end and ball end
        assert cls.from_options({"radius": 5, "corner_radius": rc}).cutter.corner_radius == rc
    with pytest.raises(InputError, match=r"cutter.corner_radius: must be <= radius \(5 mm\), got 6"):
        cls.from_options({"radius": 5, "corner_radius": 6})
    with pytest.raises(InputError, match="cutter.corner_radius: must be >= 0"):
        cls.from_options({"radius": 5, "corner_radius": -1})
    with pytest.raises(InputError, match=r"cutter.length: must be >= the corner radius \(2 mm\), got 1"):
        cls.from_options({"radius": 5, "corner_radius": 2, "length": 1})
    ball = default_registry().load("cutter", "ball").from_options({"radius": 4})
    assert ball.cutter == Cutter("ball", 4.0, 4.0, 50.0)
    assert BallCutter.from_options({"radius": 4, "length": 4}).cutter.length == 4  # equal is enough
    assert cls.from_options({"radius": 5, "corner_radius": 2, "length": 2}).cutter.length == 2
    with pytest.raises(InputError, match=r"cutter.length: must be >= the radius \(4 mm\), got 3"):
        BallCutter.from_options({"radius": 4, "length": 3})


def test_ball_centre_is_r_along_the_normal_whatever_the_orientation():
    """The ball touches the CC point from the normal side: centre = cc + r n, tip = centre - r axis."""
    rng = np.random.default_rng(7)
    cc = rng.uniform(-10, 10, (20, 3))
    normal = rng.normal(size=(20, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    feed = np.cross(normal, rng.normal(size=(20, 3)))
    lead, tilt = np.radians(rng.uniform(0, 60, 20)), np.radians(rng.uniform(-60, 60, 20))
    tip, axis = BALL.tool_pose(cc, normal, feed, lead, tilt)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(tip + R * axis, cc + R * normal, atol=1e-12)
    # The axis leans away from the normal by the inclination (lead and tilt, both > 0 somewhere).
    assert np.all(np.einsum("ij,ij->i", axis, normal) < 1.0 - 1e-6)


# --------------------------------------------------------------- properties
def bound(kappa, radius=R, h=H):
    if kappa <= 1e-9:
        return 2 * radius + 1e-8
    Rk = 1 / kappa
    return 2 * Rk * math.asin(min(1.0, radius / (Rk - h)))


@settings(max_examples=60, deadline=None)
@given(
    kappa=st.floats(-0.5, 0.32),
    rc=st.floats(0.0, 1.0),
    lead=st.floats(0.0, 70.0),
    tilt=st.floats(-70.0, 70.0),
    h=st.floats(0.001, 0.5),
)
def test_bull_and_ball_widths_are_positive_and_bounded(kappa, rc, lead, tilt, h):
    cutter = bull(rc * R)
    lead = max(lead, math.degrees(cutter.min_lead(kappa)))
    for c in (cutter, BALL):
        w = float(total(c, kappa, lead, tilt, h))
        assert 0 < w <= bound(kappa, h=h) + 1e-9
        if kappa <= 0:
            assert w <= 2 * R + 1e-12


@settings(max_examples=50, deadline=None)
@given(
    kappa=st.floats(-0.5, 0.3),
    rc=st.floats(0.0, 1.0),
    lead=st.floats(0.0, 70.0),
    tilt=st.floats(-70.0, 70.0),
    h=st.floats(0.001, 0.4),
    dh=st.floats(0.0, 0.2),
)
def test_bull_and_ball_widths_grow_with_h_and_are_continuous_in_lead(kappa, rc, lead, tilt, h, dh):
    cutter = bull(rc * R)
    lead = max(lead, math.degrees(cutter.min_lead(kappa)))
    for c in (cutter, BALL):
        a = c.strip_halfwidths(kappa, h, math.radians(lead), math.radians(tilt))
        b = c.strip_halfwidths(kappa, h + dh, math.radians(lead), math.radians(tilt))
        assert np.all(np.array(b) >= np.array(a) - 1e-9)
        d = c.strip_halfwidths(kappa, h, math.radians(lead + 1e-7), math.radians(tilt))
        assert np.all(np.abs(np.array(d) - np.array(a)) <= 20 * R * math.sqrt(math.radians(1e-7)))
