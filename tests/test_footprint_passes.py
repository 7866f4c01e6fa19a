"""Contour and rest passes placed by their own footprint and their own strip.

A contour pass knows its feed, so it is kept off an island by the tool's
footprint for that feed (``footprint_outline``, ``footprint_clear``), not by
the any-feed reach; its distance from a loop and the strip a rest pass counts
use the strip one pass cuts (``pass_width_uv``, the swept model's).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from _surfaces import Plane
from csfc_core.contracts.geometry import Derivatives, Surface
from csfc_core.contracts.interfaces import PathRequest
from csfc_core.contracts.model import Cutter, Grid
from csfc_core.contracts.region import Region
from csfc_core.stages.footprint import footprint_outline
from csfc_core.stages.strip import ScallopStrip
from csfc_cutters.ball import BallCutter
from csfc_cutters.flat import FlatCutter
from csfc_paths.boundary_passes import finish_boundaries, footprint_clear

R = 3.0


def _hull(points: np.ndarray) -> shapely.Geometry:
    return shapely.convex_hull(shapely.multipoints(points))


@pytest.mark.parametrize("lead_deg, h", [(1.0, 0.05), (2.0, 0.05), (5.0, 0.1), (1.0, 0.2)])
def test_a_flat_ends_outline_on_a_plane_is_its_tongue(lead_deg, h):
    """On a plane the bottom disc rises at sin(lead) behind the contact point, so the footprint is
    the part of the disc (projected: an ellipse of semi-axes r cos(lead) along the feed and r across)
    within a = h / sin(lead) of the contact point's height: it reaches a cos(lead) behind (at most
    the disc's length) and, across, the disc's half chord there, sqrt(2 r b - b^2) with b = a (at
    most r). The outline holds it, by no more than the sampling margin (0.12 mm)."""
    lam = math.radians(lead_deg)
    a = min(h / math.sin(lam), 2 * R)
    back = a * math.cos(lam)
    across = math.sqrt(2 * R * a - a * a) if a < R else R
    o = footprint_outline(R, 0.0, lam, 0.0, 0.0, h, directions=4)
    assert o.shape == (4, 2)
    ahead, left, behind, right = o[0, 0], o[1, 1], -o[2, 0], -o[3, 1]
    assert 0.0 < ahead <= 0.13
    assert back <= behind <= back + 0.13
    assert across <= left <= across + 0.13 and right == pytest.approx(left)


@settings(max_examples=40, deadline=None)
@given(kappa=st.floats(0.0, 0.08), h=st.floats(0.005, 0.3))
def test_a_ball_ends_outline_holds_the_disc_where_it_is_within_h(kappa, h):
    """A ball r on a surface rising as kappa d^2 / 2 about the contact point (a concave bowl):
    the gap at distance d is r - sqrt(r^2 - d^2) - kappa d^2 / 2, within h out to a radius found by
    bisection. Every direction's outline point lies at that radius at least, and no farther out
    than it plus the sampling margin (0.15 mm): the footprint is a disc, the same whatever the lead."""
    def gap(d):
        return R - math.sqrt(max(R * R - d * d, 0.0)) - 0.5 * kappa * d * d
    lo, hi = 0.0, R
    if gap(hi) <= h:
        lo = hi
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if gap(mid) <= h else (lo, mid)
    o = footprint_outline(0.0, R, math.radians(3.0), 0.0, kappa, h, directions=16)
    radius = np.linalg.norm(o, axis=-1)
    assert (radius >= lo - 1e-9).all()
    assert (radius <= lo + 0.15 + 1e-9).all()


def _plate(surface, holes, strip) -> PathRequest:
    grid = Grid.uniform((0, 1), (0, 1), (4, 4))
    region = Region([[0, 0], [1, 0], [1, 1], [0, 1]], holes=holes, domain=surface.domain)
    return PathRequest(surface=surface, region=region, grid=grid, strip=strip, options={}, source="test.toml")


PLATE = 40.0  # mm to the unit of (u, v)
ISLAND = [[0.4, 0.4], [0.6, 0.4], [0.6, 0.6], [0.4, 0.6]]  # 8 mm square, edges along u and v


def _flat_plate_request(lead_deg=1.0, h=0.2):
    plane = Plane(a=PLATE, b=PLATE, c=0.0, d=0.0)
    strip = ScallopStrip(plane, FlatCutter(Cutter("flat", R)), h, lead_deg=lead_deg)
    return _plate(plane, [ISLAND], strip)


@pytest.mark.parametrize("gap_mm, clear", [(2.8, False), (3.3, True), (4.0, True)])
def test_a_pass_feeding_past_an_island_is_kept_off_it_by_its_own_footprint(gap_mm, clear):
    """A flat end r = 3 mm at 1 degree and h = 0.2 mm: the whole bottom disc finishes, and led by
    its trail (3 mm) the disc lies about the reference point, r + the margin across a pass that
    runs along the island's edge. 4 mm off is clear, though the any-feed reach (6.1 mm: the tongue
    swung round) is not; 2.8 mm off the footprint is over the island."""
    req = _flat_plate_request()
    reach = float(req.strip.footprint_reach(0.5, 0.5))
    assert reach > 6.0
    y = 0.6 + gap_mm / PLATE
    line = np.column_stack([np.linspace(0.45, 0.55, 11), np.full(11, y)])  # beside the top edge
    ok = footprint_clear(req, line, shapely.Polygon(ISLAND))
    assert ok.all() if clear else not ok.any()


def test_a_pass_heading_away_from_an_island_is_kept_off_by_the_tongue_behind_it():
    """A pass leaving the island's top edge straight up: the disc trails it (either way: the order of
    the passes is decided later), so the footprint is about the reference point, and points nearer
    the island than r + margin are not clear, farther ones are."""
    req = _flat_plate_request(lead_deg=1.0, h=0.05)  # tongue 2.9 mm, trail 2.8 mm
    y = 0.6 + np.arange(1.0, 8.0, 0.25) / PLATE
    line = np.column_stack([np.full(len(y), 0.5), y])
    ok = footprint_clear(req, line, shapely.Polygon(ISLAND))
    gap = (y - 0.6) * PLATE
    o = footprint_outline(R, 0.0, math.radians(1.0), 0.0, 0.0, 0.05, directions=32)
    trail = float(req.strip.footprint_trail(0.5, 0.7)[0])
    # The farthest the footprint reaches about the reference point, along the pass, either way.
    reach_along = max(float(-o[:, 0].min()) - trail, float(o[:, 0].max()) + trail)
    assert not ok[gap < reach_along - 0.3].any()
    assert ok[gap > reach_along + 0.3].all()


class Saddle(Surface):
    """``z = k (x^2 - y^2) / 2`` over a 40 mm square centred on the saddle point: concave along x,
    convex along y (principal radii 1/k there)."""

    domain = ((0.0, 1.0), (0.0, 1.0))

    def __init__(self, k=0.04):
        self.k = k

    def derivatives(self, u, v, order=2):
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        x, y = PLATE * (u - 0.5), PLATE * (v - 0.5)
        o, one = np.zeros_like(u), np.ones_like(u)
        S = np.stack([x, y, 0.5 * self.k * (x * x - y * y)], -1)
        Su = np.stack([PLATE * one, o, PLATE * self.k * x], -1)
        Sv = np.stack([o, PLATE * one, -PLATE * self.k * y], -1)
        Suu = np.stack([o, o, PLATE**2 * self.k * one], -1)
        Svv = np.stack([o, o, -PLATE**2 * self.k * one], -1)
        return Derivatives(S, Su, Sv, Suu, np.stack([o, o, o], -1), Svv)


def test_on_a_saddle_a_pass_cuts_no_more_than_the_swept_tool():
    """Fed along the saddle's convex direction, a flat end's trailing disc meets the surface falling
    away behind it, which the local model (curvature across the feed only) does not see: the strip
    one pass cuts is narrower, and no wider than the tool swept over the true surface measures on
    its narrower side. On a plane the two models agree."""
    from csfc_core.stages.swept_strip import swept_halfwidths, tangent_frame

    flat = FlatCutter(Cutter("flat", R))
    strip = ScallopStrip(Saddle(), flat, 0.2, swept=True)
    u, v = np.array([0.3, 0.5, 0.62]), np.array([0.45, 0.5, 0.55])
    local = strip.width_uv(u, v, 0.0, 1.0)
    one = strip.pass_width_uv(u, v, 0.0, 1.0)
    assert (one < 0.98 * local).all()
    g = strip.geometry(u, v)
    e_u, e_v = tangent_frame(g)
    feed = g.d.Sv / np.linalg.norm(g.d.Sv, axis=-1, keepdims=True)
    theta = np.arctan2(np.einsum("ij,ij->i", feed, e_v), np.einsum("ij,ij->i", feed, e_u))
    wl, wr = swept_halfwidths(strip, u, v, theta)
    assert (0.5 * one <= np.minimum(wl, wr) + 0.02).all()
    plane = ScallopStrip(Plane(a=PLATE, b=PLATE, c=0.0, d=0.0), flat, 0.2, swept=True)
    assert plane.pass_width_uv(u, v, 0.0, 1.0) == pytest.approx(plane.width_uv(u, v, 0.0, 1.0))


def _round_island_plate():
    """The 40 mm plate with a round island (radius 6.8 mm), a 4 mm strip, and its boundary plan."""
    from _paths_surfaces import FakeStrip
    from csfc_paths.boundary_passes import boundary_plan

    plane = Plane(a=PLATE, b=PLATE, c=0.0, d=0.0)
    n = 24
    island = [[0.45 + 0.17 * math.cos(2 * math.pi * k / n), 0.5 + 0.17 * math.sin(2 * math.pi * k / n)] for k in range(n)]
    req = _plate(plane, [island], FakeStrip(plane, 4.0))
    return req, boundary_plan(req)


def test_a_move_across_an_island_keeps_its_parts_outside_the_keep_out():
    """A zigzag track is one move from end to end: where it crosses an island's keep-out, the
    parts before and after it stay (ending and starting on the keep-out's edge), not the whole
    track dropped."""
    req, plan = _round_island_plate()
    track = np.array([[0.02, 0.5], [0.98, 0.5]])
    out, _, info = finish_boundaries(req, [(track, np.array([[0, 0], [9, 0]]))], plan)
    pieces = [uv for uv, _ in out[: len(out) - len(plan.passes)]]
    assert info["chain_splits"] == 1 and len(pieces) == 2
    (a, ca), (b, cb) = out[0], out[1]
    np.testing.assert_allclose(a[0], track[0])
    np.testing.assert_allclose(b[-1], track[1])
    assert ca[0].tolist() == [0, 0] and cb[-1].tolist() == [9, 0]  # the grid's cells kept at the ends
    inside = shapely.LineString(track).intersection(plan.keep_out).length
    kept = sum(shapely.LineString(p).length for p in pieces)
    assert kept == pytest.approx(shapely.LineString(track).length - inside, abs=1e-9)
    for p in pieces:
        assert not shapely.LineString(p).crosses(plan.keep_out)
        assert shapely.LineString(p).intersection(plan.keep_out).length < 1e-9


def test_a_stub_the_cuts_leave_by_the_keep_out_is_dropped():
    """A chain whose middle point lies just off an island's keep-out, both its moves crossing it:
    the piece left about that point (from where the first move leaves the keep-out to where the
    second enters it) is shorter than a strip width, and is dropped; the contour passes finish
    there. The parts at the chain's ends stay."""
    req, plan = _round_island_plate()
    top = max(y for x, y in shapely.get_coordinates(plan.keep_out.exterior) if abs(x - 0.45) < 0.01)
    chain = np.array([[0.02, 0.5], [0.45, top + 0.2 / PLATE], [0.98, 0.5]])
    moves = shapely.linestrings(np.stack([chain[:-1], chain[1:]], axis=1))
    assert shapely.crosses(moves, plan.keep_out).all()
    out, _, info = finish_boundaries(req, [(chain, None)], plan)
    pieces = [uv for uv, _ in out[: len(out) - len(plan.passes)]]
    assert info["chain_splits"] == 2 and len(pieces) == 2
    np.testing.assert_allclose(pieces[0][0], chain[0])
    np.testing.assert_allclose(pieces[1][-1], chain[-1])
    assert min(np.linalg.norm(p - chain[1], axis=1).min() for p in pieces) > 1.0 / PLATE  # mm
