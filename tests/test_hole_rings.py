"""Passes round a hole placed by their footprint's sweep, fed in one sense, carried past corners.

The first pass round an island must finish the band beside it without finishing the island: its
footprint (every tool point within h of the surface) swept along it stops a clearance short of
the island's edge (``edge_offset``). A flat end at a small lead trails its contact point, so on a
straight edge the offset is the footprint's widest point, round a convex island less (the
footprint swings wide of it), inside a concave loop more; at an island's corner the pass runs on
straight to a mitre, its trail past the corner, before it turns.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from _surfaces import Plane
from csfc_core.contracts.model import Cutter
from csfc_core.stages.footprint import edge_offset
from csfc_core.stages.strip import ScallopStrip
from csfc_cutters.flat import FlatCutter
from csfc_paths import boundary_passes as bp
from csfc_paths import hole_rings
from csfc_paths import pass_points as pp
from test_footprint_passes import PLATE, R, Saddle, _plate

#: edge_offset samples the tool finely but does not pad: it is within this of the closed forms (mm).
SAMPLING = 0.04
FLAT = (0.0, 0.0, 0.0)  # no bend


@pytest.mark.parametrize("lead_deg, h", [(5.0, 0.1), (7.0, 0.2), (10.0, 0.3), (3.0, 0.05)])
def test_a_flat_end_on_a_plane_runs_its_tongues_half_width_off_a_straight_edge(lead_deg, h):
    """On a plane the bottom disc rises at sin(lead) behind its front (the contact point): it is
    within h for a = h / sin(lead) (less than r here), where the disc's half chord is
    sqrt(2 r a - a^2), a cos(lead) behind the contact point on the tangent plane."""
    lam = math.radians(lead_deg)
    a = h / math.sin(lam)
    assert a < R
    for side in (1.0, -1.0):
        offset, trail = edge_offset(R, 0.0, lam, 0.0, FLAT, h, 0.0, 0.25, side)
        assert offset == pytest.approx(math.sqrt(2 * R * a - a * a) + 0.25, abs=SAMPLING)
        assert trail == pytest.approx(a * math.cos(lam), abs=SAMPLING)


@settings(max_examples=30, deadline=None)
@given(r=st.floats(1.0, 6.0), rho=st.floats(1.0, 30.0), clearance=st.floats(0.0, 0.5))
def test_a_trailing_disc_swept_round_a_convex_island_runs_nearer_it(r, rho, clearance):
    """At a tiny lead the whole disc finishes: a disc of radius r centred r behind the contact point.
    Swept round an island of radius rho (the CC path concentric, rho + o from the centre), the disc's
    centre runs sqrt((rho + o)^2 + r^2) from it and its nearest point r nearer: that is rho +
    clearance for o = sqrt((rho + clearance + r)^2 - r^2) - rho, less than the straight edge's
    r + clearance."""
    lam = math.radians(0.2)
    offset, trail = edge_offset(r, 0.0, lam, 0.0, FLAT, 0.2, 1.0 / rho, clearance, 1.0)
    expected = math.sqrt((rho + clearance + r) ** 2 - r**2) - rho
    assert offset == pytest.approx(expected, abs=SAMPLING * r / 3)
    assert offset < r + clearance
    assert trail == pytest.approx(r, abs=SAMPLING)


@settings(max_examples=30, deadline=None)
@given(r=st.floats(1.0, 6.0), extra=st.floats(1.0, 30.0), clearance=st.floats(0.0, 0.5))
def test_a_trailing_disc_inside_a_concave_loop_runs_farther_off_it(r, extra, clearance):
    """Inside a loop of radius Rc (the CC path Rc - o from its centre) the disc's farthest point
    runs sqrt((Rc - o)^2 + r^2) + r from the centre: Rc - clearance for
    o = Rc - sqrt((Rc - clearance - r)^2 - r^2), more than r + clearance."""
    Rc = 2 * r + clearance + extra
    offset, _ = edge_offset(r, 0.0, math.radians(0.2), 0.0, FLAT, 0.2, -1.0 / Rc, clearance, -1.0)
    expected = Rc - math.sqrt((Rc - clearance - r) ** 2 - r**2)
    assert offset == pytest.approx(expected, abs=SAMPLING * r / 3)
    assert offset > r + clearance


def test_on_a_saddle_the_offset_is_the_swept_tools_width_on_that_side():
    """Independently: the swept model machines a straight pass over the true saddle with the poses
    the orientation gives, and measures where the scallop reaches h on each side. On a straight edge
    (no clearance) the offset is that width, on either side and for every feed, within the two
    models' sampling: fed along the concave direction about 2.2 mm, across it up to 3 mm, and the
    sense of feed matters (1.0 rad: 3.0 mm on the left, 2.4 on the right)."""
    from csfc_core.stages.swept_strip import swept_halfwidths, tangent_frame

    strip = ScallopStrip(Saddle(), FlatCutter(Cutter("flat", R)), 0.2, swept=True)
    u, v = np.array([0.3, 0.5, 0.62, 0.4]), np.array([0.45, 0.5, 0.55, 0.7])
    e_u, e_v = tangent_frame(strip.geometry(u, v))
    for theta in (0.0, 0.5 * np.pi, np.pi, 1.0, 2.5):
        feed = np.cos(theta) * e_u + np.sin(theta) * e_v
        wl, wr = swept_halfwidths(strip, u, v, np.full(len(u), theta))
        left, _ = strip.edge_offset(u, v, feed, 1.0, 0.0, 0.0)
        right, _ = strip.edge_offset(u, v, feed, -1.0, 0.0, 0.0)
        assert left == pytest.approx(wl, abs=0.08)
        assert right == pytest.approx(wr, abs=0.08)
    feed = np.cos(1.0) * e_u + np.sin(1.0) * e_v
    left, _ = strip.edge_offset(u, v, feed, 1.0, 0.0, 0.0)
    right, _ = strip.edge_offset(u, v, feed, -1.0, 0.0, 0.0)
    assert (left - right > 0.5).all()


# ------------------------------------------------------------------ corners
def _circle(radius: float, n: int, closed: bool = True) -> np.ndarray:
    t = 2 * np.pi * np.arange(n + (1 if closed else 0)) / n
    return np.column_stack([0.5 + radius * np.cos(t), 0.5 + radius * np.sin(t)]) / 1.0


def test_corners_are_the_sharp_turns_not_a_round_loops_vertices_nor_a_jog():
    """A square ring has its four corners; a 3 mm circle drawn with 64 vertices none; a straight
    pass with a 0.3 mm step in it none (the turn is measured over 1.5 mm either side); an L one."""
    plane = Plane(a=PLATE, b=PLATE, c=0.0, d=0.0)
    square = np.array([[0.3, 0.3], [0.7, 0.3], [0.7, 0.7], [0.3, 0.7], [0.3, 0.3]])
    assert pp._corners(square, plane, True).tolist() == [0, 1, 2, 3]
    assert len(pp._corners(_circle(3.0 / PLATE, 64), plane, True)) == 0
    jog = np.array([[0.1, 0.5], [0.45, 0.5], [0.45, 0.5 + 0.3 / PLATE], [0.9, 0.5 + 0.3 / PLATE]])
    assert len(pp._corners(jog, plane, False)) == 0
    ell = np.array([[0.1, 0.5], [0.3, 0.5], [0.5, 0.5], [0.5, 0.7], [0.5, 0.9]])
    assert pp._corners(ell, plane, False).tolist() == [2]


def _square_loop(request, d_mm):
    island = [[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]
    lp = bp._sample_loop(np.asarray(island), request, hole=True)
    return island, lp, np.full(len(lp.P), d_mm)


def _plane_request(lead_deg=5.0, h=0.2):
    plane = Plane(a=PLATE, b=PLATE, c=0.0, d=0.0)
    strip = ScallopStrip(plane, FlatCutter(Cutter("flat", R)), h, lead_deg=lead_deg)
    return _plate(plane, [[[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]], strip)


def test_a_mitred_band_round_a_square_reaches_its_mitre_points():
    """Offset by d round an 8 mm square, the mitred band's outline is the square grown by d with
    sharp corners (d sqrt 2 from the island's corners); the round one's corners are d from them."""
    req = _plane_request()
    island, lp, dist = _square_loop(req, 3.0)
    seam = 1e-6
    square = shapely.Polygon(np.asarray(island) * PLATE)
    for mitre, farthest in [(True, 3.0 * math.sqrt(2)), (False, 3.0)]:
        grown = bp._grown_hole(island, bp._band(lp, dist, req.surface, seam, mitre))
        outline = np.asarray(grown.exterior.coords) * PLATE
        assert max(square.distance(shapely.Point(p)) for p in outline) == pytest.approx(farthest, abs=0.01)
    expected = square.buffer(3.0, join_style="mitre")
    grown = bp._grown_hole(island, bp._band(lp, dist, req.surface, seam, True))
    assert shapely.Polygon(np.asarray(grown.exterior.coords) * PLATE).symmetric_difference(expected).area < 0.01


def test_a_ring_round_a_square_runs_its_trail_past_every_corner_and_turns_outside_it():
    """Carried past its corners, each leg of a square ring at 3 mm runs on by the trail along its
    own line, and starts the trail along the next: no CC point comes nearer the island than the
    ring itself, and each corner of the ring is passed by the trail either way."""
    ring = np.array([[0.3, 0.3], [0.7, 0.3], [0.7, 0.7], [0.3, 0.7], [0.3, 0.3]])
    req = _plane_request()
    trail = 1.5
    out = pp._carried_past_corners(req, ring, trail)
    assert np.allclose(out[0], out[-1])
    pts = out * PLATE
    island = shapely.Polygon(np.array([[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]) * PLATE)
    ring_gap = 0.1 * PLATE  # its legs' distance from the island
    assert min(island.exterior.distance(shapely.Point(p)) for p in pts) >= ring_gap - 1e-9
    for corner, (a, b) in zip(ring[1:] * PLATE, [((1, 0), (0, 1)), ((0, 1), (-1, 0)), ((-1, 0), (0, -1)), ((0, -1), (1, 0))]):
        past = corner + trail * np.asarray(a, float)   # the incoming leg carried on
        on = corner + trail * np.asarray(b, float)     # the next leg's first point
        assert np.min(np.linalg.norm(pts - past, axis=1)) < 1e-6
        assert np.min(np.linalg.norm(pts - on, axis=1)) < 1e-6


def test_passes_round_a_hole_keep_their_sense_when_ordered():
    """An open pass with a fixed sense starts at its first point even when its last is nearer the
    tool; without, it is reversed. A closed one keeps its orientation, only its start moves."""
    line = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    here = np.array([2.1, 0.0])
    (kept, _, _), = bp._ordered_passes([line], here, [True])
    (free, _, _), = bp._ordered_passes([line], here, [False])
    assert np.array_equal(kept, line) and np.array_equal(free, line[::-1])
    ring = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
    (rolled, _, _), = bp._ordered_passes([ring], np.array([1.1, 1.1]), [True])
    assert np.allclose(rolled[0], [1.0, 1.0])
    assert shapely.LinearRing(rolled).is_ccw == shapely.LinearRing(ring).is_ccw


def test_a_pass_is_fed_round_its_hole_in_the_loops_sense():
    """_fed_along reverses a piece that runs against the loop's edges (times its sense)."""
    req = _plane_request()
    _, lp, _ = _square_loop(req, 3.0)
    piece = np.array([[0.45, 0.3], [0.5, 0.3], [0.55, 0.3]])  # below the square, along +u
    along = bp._fed_along(piece, lp)
    tangent = lp.sense * (np.roll(lp.P, -1, axis=0) - lp.P)
    nearest = int(np.argmin(np.linalg.norm(lp.P - [0.5, 0.4], axis=1)))
    assert np.dot(along[-1] - along[0], tangent[nearest]) > 0
    assert np.array_equal(bp._fed_along(along[::-1], lp), along)


def test_the_first_ring_round_a_round_island_is_the_swept_discs_offset():
    """On a plate, a flat end at 0.2 degrees (the whole disc finishes) round a round island of radius
    6 mm: the loop's bend is 1/6 per mm on every edge, and the first ring's offset is the closed
    form of the disc swept round it, 0.25 mm clear, for either sense (a plane has no preferred one)."""
    rho = 6.0
    island = _circle(rho / PLATE, 48, closed=False)
    plane = Plane(a=PLATE, b=PLATE, c=0.0, d=0.0)
    strip = ScallopStrip(plane, FlatCutter(Cutter("flat", R)), 0.2, lead_deg=0.2)
    req = _plate(plane, [island.tolist()], strip)
    lp = bp._sample_loop(island, req, hole=True)
    P = lp.P
    into = np.column_stack([lp.normal * PLATE, np.zeros(len(P))])
    bend = hole_rings.edge_bend(plane, P, into)
    inscribed = rho * math.cos(math.pi / 48)  # the 48-gon's edges lie a little inside the circle
    assert bend == pytest.approx(np.full(len(P), 1.0 / rho), rel=0.02)
    expected = math.sqrt((inscribed + bp.HOLE_CLEARANCE_MM + R) ** 2 - R**2) - inscribed
    assert lp.side == pytest.approx(np.full(len(P), expected), abs=SAMPLING)
    assert bp._hole_distances(lp)[0] == pytest.approx(lp.side)


def test_a_straight_loop_on_a_curved_surface_does_not_bend():
    """The loop's bend is its turn within the surface: the edges of a square island on the saddle
    (straight in (u, v), so nearly geodesic where the saddle is gentle) turn by next to nothing,
    though their images in space bend with the surface (curvature up to 0.04 per mm)."""
    saddle = Saddle()
    island = np.array([[0.45, 0.45], [0.55, 0.45], [0.55, 0.55], [0.45, 0.55]])
    strip = ScallopStrip(saddle, FlatCutter(Cutter("flat", R)), 0.2)
    req = _plate(saddle, [island.tolist()], strip)
    lp = bp._sample_loop(island, req, hole=True)
    d = saddle.derivatives(lp.P[:, 0], lp.P[:, 1], order=1)
    into = lp.normal[:, :1] * d.Su + lp.normal[:, 1:] * d.Sv
    bend = hole_rings.edge_bend(saddle, lp.P, into)
    assert np.abs(bend).max() < 0.01


def test_a_first_pass_swings_sideways_by_its_trail_times_its_offsets_slope():
    """Round a circle of radius rho on the plate, an offset ``a + b sin(theta)`` changes by at most
    ``b / rho`` per mm along the loop, and a footprint trailing t behind its contact point swings
    sideways by t b / rho; over the smoothing window (1 mm either side) the range of the offset
    gives no more than that."""
    plane = Plane(a=PLATE, b=PLATE, c=0.0, d=0.0)
    rho, n, a, b, t = 6.0, 96, 1.5, 0.4, 0.8
    P = _circle(rho / PLATE, n, closed=False)
    theta = 2 * math.pi * (np.arange(n) + 0.5) / n
    swing = hole_rings.sideways_swing(plane, P, a + b * np.sin(theta), np.full(n, t))
    inscribed = rho * math.cos(math.pi / n)
    assert swing == pytest.approx(t * b / inscribed, rel=0.01)
    assert hole_rings.sideways_swing(plane, P, np.full(n, a), np.full(n, t)) == pytest.approx(0.0, abs=1e-12)


def test_at_a_corner_the_swing_is_the_offsets_step_over_the_smoothing_window():
    """A square island whose sides ask for offsets a and a + step alternately: away from the
    corners the offset is constant, but the smoothed pass cannot take the step faster than over
    the window (2 mm): the swing is t step / 2 mm."""
    plane = Plane(a=PLATE, b=PLATE, c=0.0, d=0.0)
    corners = np.array([[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]])
    P = bp._resample(corners, plane, 0.3)
    mid = P + 0.5 * (np.roll(P, -1, axis=0) - P)
    side_of = np.floor(4 * ((np.arctan2(mid[:, 1] - 0.5, mid[:, 0] - 0.5) + 3 * math.pi / 4) % (2 * math.pi)) / (2 * math.pi))
    a, step, t = 1.3, 1.2, 1.5
    side = np.where(side_of % 2 == 0, a, a + step)
    assert set(np.round(side, 6)) == {a, a + step}
    swing = hole_rings.sideways_swing(plane, P, side, np.full(len(P), t))
    assert swing == pytest.approx(t * step / (2 * pp.PASS_SMOOTHING_WINDOW_MM))


def test_passes_round_a_hole_on_a_plane_keep_the_strips_own_lead():
    """On a plane a flat end's footprint is the same whichever way the loop runs: no swing, no extra lead."""
    island = _circle(6.0 / PLATE, 48, closed=False)
    plane = Plane(a=PLATE, b=PLATE, c=0.0, d=0.0)
    strip = ScallopStrip(plane, FlatCutter(Cutter("flat", R)), 0.05, lead_deg=3.0)
    lp = bp._sample_loop(island, _plate(plane, [island.tolist()], strip), hole=True)
    assert lp.lead == 0.0


def test_passes_round_a_hole_on_the_saddle_lean_just_far_enough_to_stop_swinging():
    """On the saddle at h = 0.05 mm a flat end at the strip's lead trails its contact point by up
    to 1.8 mm where the loop runs one way and hardly at all the other: the first pass would
    swing sideways by more than the clearance. The passes lean further, by the least step that
    stops it, and cut narrower strips (their spacing is their own strip's)."""
    saddle = Saddle()
    island = _circle(2.6 / PLATE, 24, closed=False) + np.array([0.34 - 0.5, 0.58 - 0.5])
    strip = ScallopStrip(saddle, FlatCutter(Cutter("flat", R)), 0.05)
    req = _plate(saddle, [island.tolist()], strip)
    lp = bp._sample_loop(island, req, hole=True)
    P = lp.P
    mid, tang = P + 0.5 * (np.roll(P, -1, axis=0) - P), np.roll(P, -1, axis=0) - P
    own_side, own_trail, _ = hole_rings.hole_side(req, P, mid, tang, lp.normal)
    assert hole_rings.sideways_swing(saddle, P, own_side, own_trail) > bp.HOLE_CLEARANCE_MM
    assert lp.lead > 0
    side, trail, _ = hole_rings.hole_side(req, P, mid, tang, lp.normal, lp.lead)
    assert hole_rings.sideways_swing(saddle, P, side, trail) <= bp.HOLE_CLEARANCE_MM
    less = lp.lead - math.radians(hole_rings.LEAD_STEP_DEG)
    side, trail, _ = hole_rings.hole_side(req, P, mid, tang, lp.normal, less)
    own = float(np.nanmax(strip.orientation(mid[:, 0], mid[:, 1], tang[:, :1] * saddle.derivatives(mid[:, 0], mid[:, 1], order=1).Su
                                            + tang[:, 1:] * saddle.derivatives(mid[:, 0], mid[:, 1], order=1).Sv)[0]))
    assert less < own or hole_rings.sideways_swing(saddle, P, side, trail) > bp.HOLE_CLEARANCE_MM
    own_half = 0.5 * strip.pass_width_uv(mid[:, 0], mid[:, 1], tang[:, 0], tang[:, 1])
    assert np.all(lp.half <= own_half + 1e-12) and np.any(lp.half < own_half - 1e-3)
    # A job that fixes its lead keeps it round the hole too.
    fixed = ScallopStrip(saddle, FlatCutter(Cutter("flat", R)), 0.05, lead_deg=8.0, fixed_lead=True)
    assert bp._sample_loop(island, _plate(saddle, [island.tolist()], fixed), hole=True).lead == 0.0
