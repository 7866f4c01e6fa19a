"""Tool orientation: effective radius, gouge-free lead, tool pose, and the StripModel on surfaces."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import Cutter
from csfc_core.stages.strip import ScallopStrip
from csfc_cutters.ball import BallCutter
from csfc_cutters.bull import BullCutter
from csfc_cutters.flat import FlatCutter

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _surfaces import Cylinder, Plane, Sphere  # noqa: E402

R, H = 3.0, 0.1
FLAT = FlatCutter(Cutter("flat", R))
BALL = BallCutter(Cutter("ball", R, R))
BULL = BullCutter(Cutter("bull", R, 1.0))


def Ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def Rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


# ------------------------------------------------------- effective radius
def effective_radius(r, lam, om):
    return r * math.cos(om) ** 2 / math.sin(lam)


def garbled_formula(r, lam, om):
    a, b = math.sin(lam) * math.cos(om), math.tan(lam) * math.sin(om)
    return r * a * a * ((1 + b * b) / (a * a + b * b)) ** 1.5


def projected_rim_curvature_radius(r, lam, om, d=1e-4):
    """Radius of curvature at the CC point of the rim projected onto (y_l, z_l),
    by finite differences of the rotated 3-D rim (independent of the Y, Z formulas)."""
    A = Rz(om) @ Ry(lam)
    e1, e2 = A[:, 0], A[:, 1]

    def point(phi):  # rim point at angle phi from the contact point, relative to it
        return r * ((math.cos(phi) - 1) * e1 + math.sin(phi) * e2)

    p0, pp, pm = point(0.0), point(d), point(-d)
    y1, z1 = (pp[1] - pm[1]) / (2 * d), (pp[2] - pm[2]) / (2 * d)
    y2, z2 = (pp[1] - 2 * p0[1] + pm[1]) / d**2, (pp[2] - 2 * p0[2] + pm[2]) / d**2
    return (y1 * y1 + z1 * z1) ** 1.5 / abs(y1 * z2 - z1 * y2)


@settings(max_examples=80, deadline=None)
@given(lam=st.floats(0.01, 1.5), om=st.floats(-1.4, 1.4))
def test_effective_radius_identity(lam, om):
    re = effective_radius(R, lam, om)
    assert garbled_formula(R, lam, om) == pytest.approx(re, rel=1e-9)
    assert projected_rim_curvature_radius(R, lam, om) == pytest.approx(re, rel=1e-5)


@pytest.mark.parametrize("lam, om, ratio", [(45, 45, 0.7071), (20, 30, 2.1929), (60, 10, 1.1199)])
def test_effective_radius_numbers(lam, om, ratio):
    assert effective_radius(1.0, math.radians(lam), math.radians(om)) == pytest.approx(ratio, abs=1e-4)


# ----------------------------------------------------------- gouging
@settings(max_examples=80, deadline=None)
@given(rk=st.floats(0.0, 0.99), frac=st.floats(-1.0, 1.0), phi=st.floats(-math.pi / 2, math.pi / 2))
def test_min_lead_passes_the_chord_test(rk, frac, phi):
    # docs/algorithms.md#gouge-free-lead: no gouge iff sin lam >= r k_phi (cos^2 phi cos^2 lam + sin^2 phi)
    # for every chord direction phi and its normal curvature k_phi <= k_max.
    k_max = rk / R
    lam = float(FLAT.min_lead(k_max))
    k_phi = frac * k_max
    rhs = R * k_phi * (math.cos(phi) ** 2 * math.cos(lam) ** 2 + math.sin(phi) ** 2)
    assert math.sin(lam) >= rhs - 1e-12


def rim_clearance(lam, k1, k2, beta, r=R, n=4001):
    """Height of the rim above the osculating paraboloid (principal direction d1 at
    angle beta from the feed); the rim touches at the CC point, omega = 0."""
    phi = np.linspace(-np.pi, np.pi, n)
    x = r * (np.cos(phi) - 1) * math.cos(lam)
    y = r * np.sin(phi)
    z = r * (1 - np.cos(phi)) * math.sin(lam)
    a = x * math.cos(beta) + y * math.sin(beta)
    b = -x * math.sin(beta) + y * math.cos(beta)
    return z - 0.5 * (k1 * a * a + k2 * b * b)


@settings(max_examples=80, deadline=None)
@given(rk1=st.floats(0.001, 0.95), k2_frac=st.floats(-1.0, 1.0), beta=st.floats(0.0, math.pi))
def test_min_lead_keeps_the_rim_above_the_osculating_surface(rk1, k2_frac, beta):
    k1 = rk1 / R
    lam = float(FLAT.min_lead(k1))
    assert rim_clearance(lam, k1, k2_frac * k1, beta).min() >= -1e-12


def test_min_lead_is_tight_across_the_feed():
    k1 = 0.2 / R
    lam = float(FLAT.min_lead(k1))
    assert rim_clearance(0.95 * lam, k1, 0.0, math.pi / 2).min() < -1e-9  # d1 along y_l: gouges


# ----------------------------------------------------------- tool pose
def random_frame(seed):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    feed = rng.normal(size=3)
    cc = rng.normal(size=3) * 10
    x = feed - feed @ n * n
    x /= np.linalg.norm(x)
    return cc, n, feed, x, np.cross(n, x)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("cutter", [FLAT, BALL, BULL], ids=["flat", "ball", "bull"])
def test_tool_axis(cutter, seed):
    cc, n, feed, x, y = random_frame(seed)
    lam, om = 0.1 + 0.2 * seed, -0.5 + 0.2 * seed
    tip, axis = cutter.tool_pose(cc, n, feed, lam, om)
    assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-14)
    assert math.acos(axis @ n) == pytest.approx(lam, abs=1e-12)  # angle to the normal is the lead
    assert math.atan2(axis @ y, axis @ x) == pytest.approx(om, abs=1e-12)  # leans towards the tilted feed


@pytest.mark.parametrize("seed", range(6))
def test_flat_pose_puts_the_rim_point_at_theta_pi_2_on_the_cc_point(seed):
    cc, n, feed, x, y = random_frame(seed)
    lam, om = 0.05 + 0.2 * seed, 0.4 - 0.15 * seed
    tip, axis = FLAT.tool_pose(cc, n, feed, lam, om)
    assert (cc - tip) @ axis == pytest.approx(0.0, abs=1e-12)  # cc lies in the bottom plane...
    assert np.linalg.norm(cc - tip) == pytest.approx(R, abs=1e-12)  # ...on the rim
    # ... and it is the rim's lowest point in the normal direction (the contact point).
    u = np.cross(axis, n)
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    phi = np.linspace(0, 2 * np.pi, 20001)
    rim = tip + R * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * w)
    height = (rim - cc) @ n
    assert height.min() >= -1e-12
    assert np.linalg.norm(rim[np.argmin(height)] - cc) < 1e-3
    # With om = 0 the disc centre trails the CC point along the feed.
    if abs(om) < 1e-15:
        np.testing.assert_allclose(tip, cc - R * (math.cos(lam) * x - math.sin(lam) * n), atol=1e-12)


def test_flat_pose_without_lead_keeps_the_disc_in_the_tangent_plane():
    # lam = 0: the whole disc touches; the pose is the limit lam -> 0+ (continuous),
    # with the rim point at theta = pi/2 on the CC point, so tip = cc - r (cos om x + sin om y).
    cc, n, feed, x, y = random_frame(7)
    for om in (0.0, 0.3):
        tip, axis = FLAT.tool_pose(cc, n, feed, 0.0, om)
        np.testing.assert_allclose(axis, n, atol=1e-15)
        np.testing.assert_allclose(tip, cc - R * (math.cos(om) * x + math.sin(om) * y), atol=1e-12)
        near, _ = FLAT.tool_pose(cc, n, feed, 1e-9, om)
        np.testing.assert_allclose(near, tip, atol=1e-8)


@pytest.mark.parametrize("seed", range(4))
def test_ball_pose_centre_is_r_above_the_cc_point(seed):
    cc, n, feed, x, y = random_frame(seed)
    tip, axis = BALL.tool_pose(cc, n, feed, 0.3, -0.2)
    np.testing.assert_allclose(tip + R * axis, cc + R * n, atol=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_bull_pose_touches_at_the_cc_point_and_stays_above_the_tangent_plane(seed):
    cc, n, feed, x, y = random_frame(seed)
    lam, om = 0.1 + 0.25 * seed, 0.3 - 0.2 * seed
    tip, axis = BULL.tool_pose(cc, n, feed, lam, om)
    rc, ring = BULL.corner_radius, BULL.ring_radius
    u = np.cross(axis, n) if abs(axis @ n) < 1 - 1e-12 else x
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    a, b = np.meshgrid(np.linspace(0, 2 * np.pi, 1441), np.linspace(0, np.pi / 2, 181), indexing="ij")
    radial = np.cos(a)[..., None] * u + np.sin(a)[..., None] * w
    torus = tip + rc * axis + (ring + rc * np.sin(b))[..., None] * radial - (rc * np.cos(b))[..., None] * axis
    height = (torus - cc) @ n
    assert height.min() >= -1e-12
    assert np.linalg.norm(torus.reshape(-1, 3) - cc, axis=1).min() < 0.01  # it touches at cc


# -------------------------------------------------- StripModel on surfaces
def trough(Rc=20.0, **kw):
    return ScallopStrip(Cylinder(Rc, concave=True), FLAT, H, **kw)


def test_lead_is_max_of_default_and_gouge_free_minimum():
    along = [1.0, 0.0, 0.0]
    lead, tilt = trough(lead_deg=1.0).orientation(50.0, 0.0, along)
    assert float(lead) == pytest.approx(math.asin(R / 20.0), abs=1e-12) and float(tilt) == 0.0
    lead, _ = trough(lead_deg=10.0, tilt_deg=5.0).orientation(50.0, 0.0, along)
    assert float(lead) == pytest.approx(math.radians(10.0))
    lead, _ = trough(lead_deg=1.0, fixed_lead=True).orientation(50.0, 0.0, along)
    assert float(lead) == pytest.approx(math.radians(1.0))
    ridge = ScallopStrip(Cylinder(20.0, concave=False), FLAT, H, lead_deg=2.0)
    lead, _ = ridge.orientation(np.full(3, 50.0), np.zeros(3), along)
    np.testing.assert_allclose(lead, math.radians(2.0))
    bowl = ScallopStrip(Sphere(10.0), BULL, H, lead_deg=0.0)
    expected = math.asin(2.0 * 0.1 / (1 - 0.1))  # R0 k / (1 - rc k)
    assert float(bowl.orientation(0.0, 0.0, along)[0]) == pytest.approx(expected, abs=1e-9)


def test_strip_widths_on_surfaces_use_the_curvature_across_the_feed():
    model = trough(lead_deg=1.0)
    lam = math.asin(R / 20.0)
    along, across = [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]
    w_along = float(model.width(50.0, 0.0, along))  # section across the feed: concave 1/20
    w_across = float(model.width(50.0, 0.0, across))  # section along the axis: straight
    assert w_along == pytest.approx(float(sum(FLAT.strip_halfwidths(1 / 20, H, lam, 0.0))), abs=1e-12)
    assert w_across == pytest.approx(float(sum(FLAT.strip_halfwidths(0.0, H, lam, 0.0))), abs=1e-12)
    # A feed with a normal component is projected onto the tangent plane first.
    assert float(model.width(50.0, 0.0, [2.0, 0.0, 5.0])) == pytest.approx(w_along, abs=1e-12)
    # Parameter-space feeds: Su is along x here.
    assert float(model.width_uv(50.0, 0.0, 1.0, 0.0)) == pytest.approx(w_along, abs=1e-12)
    # Tilt: left is +y_l = n x x_l, as in the cutter.
    tilted = trough(lead_deg=12.0, tilt_deg=20.0)
    wl, wr = tilted.halfwidths(50.0, 0.0, along)
    el, er = FLAT.strip_halfwidths(1 / 20, H, math.radians(12.0), math.radians(20.0))
    assert (float(wl), float(wr)) == pytest.approx((float(el), float(er)), abs=1e-12)


def test_unavoidable_gouge_names_the_place_and_a_smaller_radius():
    model = ScallopStrip(Cylinder(2.5, concave=True), FLAT, H, source="job.toml")
    assert np.isnan(model.width(10.0, 0.2, [1.0, 0.0, 0.0]))
    with pytest.raises(InputError) as info:
        model.check_gouge_free(np.array([10.0, 20.0]), np.array([0.2, -0.1]))
    text = str(info.value)
    assert text.startswith("job.toml: cutter.radius: the cutter gouges at (u, v) = (10, 0.2)")
    assert "radius 2.5 mm" in text and "use a tool radius below 2.5 mm" in text and "2 of 2 points" in text
    np.testing.assert_allclose(model.gouge_free_radius(10.0, 0.2), 2.5)
    # Convex or roomy enough: no error, the leads come back.
    leads = trough().check_gouge_free(np.array([10.0, 20.0]), np.array([0.2, -0.1]))
    np.testing.assert_allclose(leads, math.asin(R / 20.0))


def test_fixed_lead_that_gouges_is_an_error():
    model = trough(lead_deg=1.0, fixed_lead=True)
    with pytest.raises(InputError, match=r"orientation.lead: the fixed lead of 1 degrees gouges at \(u, v\) = \(50, 0\)"):
        model.check_gouge_free(50.0, 0.0)
    trough(lead_deg=10.0, fixed_lead=True).check_gouge_free(50.0, 0.0)


def test_best_direction():
    lam = math.asin(R / 20.0)
    # Trough: the widest strip has the concave section across the feed: feed along the axis.
    feed, w = trough().best_direction(np.array([30.0, 60.0]), np.array([0.1, -0.3]))
    np.testing.assert_allclose(np.abs(feed[:, 0]), 1.0, atol=1e-6)
    np.testing.assert_allclose(w, float(sum(FLAT.strip_halfwidths(1 / 20, H, lam, 0.0))), rtol=1e-9)
    # Ridge: the straight section across the feed: feed across the ridge.
    ridge = ScallopStrip(Cylinder(20.0, concave=False), FLAT, H, lead_deg=5.0)
    feed, w = ridge.best_direction(50.0, 0.0)
    assert abs(feed[1]) == pytest.approx(1.0, abs=1e-6)
    assert float(w) == pytest.approx(float(sum(FLAT.strip_halfwidths(0.0, H, math.radians(5.0), 0.0))), rel=1e-9)
    # Unit feeds in the tangent plane, any sampling.
    surf = Sphere(10.0)
    model = ScallopStrip(surf, BALL, H)
    feed, w = model.best_direction(np.array([1.0, -2.0]), np.array([0.5, 3.0]), samples=12)
    np.testing.assert_allclose(np.linalg.norm(feed, axis=-1), 1.0)
    np.testing.assert_allclose(np.einsum("ij,ij->i", feed, surf.normal([1.0, -2.0], [0.5, 3.0])), 0.0, atol=1e-12)
    np.testing.assert_allclose(w, float(sum(BALL.strip_halfwidths(0.1, H, 0.0, 0.0))), rtol=1e-9)


def test_spacing_limit_and_chord():
    model = trough(lead_deg=1.0)
    lam = math.asin(R / 20.0)
    concave = float(sum(FLAT.strip_halfwidths(1 / 20, H, lam, 0.0)))
    straight = float(sum(FLAT.strip_halfwidths(0.0, H, lam, 0.0)))
    # Nodes side by side across the trough: tracks along the axis, concave section.
    a, b = np.array([50.0, -0.1]), np.array([50.0, 0.1])
    assert float(model.spacing_limit(a, b)) == pytest.approx(concave, abs=1e-12)
    assert float(model.chord(a, b)) == pytest.approx(2 * 20.0 * math.sin(0.1), abs=1e-12)
    # Nodes one behind the other along the axis: tracks across, straight section.
    a, b = np.array([[40.0, 0.0]]), np.array([[60.0, 0.0]])
    np.testing.assert_allclose(model.spacing_limit(a, b), [straight], atol=1e-12)
    np.testing.assert_allclose(model.chord(a, b), [20.0])
    plane = ScallopStrip(Plane(), FLAT, H, lead_deg=5.0)
    uv = np.array([[0.1, 0.2], [0.5, 0.5]])
    np.testing.assert_allclose(plane.spacing_limit(uv, uv[::-1]), 2 * [float(sum(FLAT.strip_halfwidths(0.0, H, math.radians(5.0), 0.0)))])


def test_pose_of_the_strip_model():
    model = trough(lead_deg=1.0)
    tips, axes, lead, tilt = model.pose(np.array([50.0, 50.0]), np.array([0.0, 0.0]), [1.0, 0.0, 0.0])
    assert tips.shape == axes.shape == (2, 3)
    np.testing.assert_allclose(lead, math.asin(R / 20.0))
    cc = model.surface.point(50.0, 0.0)
    np.testing.assert_allclose(np.linalg.norm(tips - cc, axis=1), R)


def test_bad_orientation_options():
    with pytest.raises(InputError, match="orientation.lead"):
        trough(lead_deg=90.0)
    with pytest.raises(InputError, match="orientation.tilt"):
        trough(tilt_deg=-90.0)
    with pytest.raises(InputError, match="tolerance.scallop"):
        ScallopStrip(Plane(), FLAT, 0.0)


def test_fixed_lead_that_gouges_gives_no_width():
    model = trough(lead_deg=1.0, fixed_lead=True)
    assert np.isnan(model.width(50.0, 0.0, [1.0, 0.0, 0.0]))
    assert float(model.orientation(50.0, 0.0, [1.0, 0.0, 0.0])[0]) == pytest.approx(math.radians(1.0))
    assert np.isfinite(trough(lead_deg=10.0, fixed_lead=True).width(50.0, 0.0, [1.0, 0.0, 0.0]))


def test_large_batches_run_on_threads_with_the_same_results(monkeypatch):
    import csfc_core.stages.batches as batches
    import csfc_core.stages.strip as strip_module

    surface = Sphere(10.0)
    model = ScallopStrip(surface, BULL, H, lead_deg=2.0)
    rng = np.random.default_rng(3)
    n = 3 * strip_module.CHUNK_POINTS + 17
    u, v = rng.uniform(-4, 4, n), rng.uniform(-4, 4, n)
    feed = rng.normal(size=(n, 3))
    monkeypatch.setattr(batches, "THREADS", 2)
    threaded = model.halfwidths(u, v, feed)
    serial = ScallopStrip(surface, BULL, H, lead_deg=2.0)
    serial._threads = False
    np.testing.assert_array_equal(np.array(threaded), np.array(serial.halfwidths(u, v, feed)))
