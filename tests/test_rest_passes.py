"""Rest passes: the strips a chain finishes, and what is left of the region finished last."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from _paths_surfaces import FakeStrip
from _surfaces import Plane
from csfc_core.contracts.interfaces import PathRequest
from csfc_core.contracts.model import Grid
from csfc_core.contracts.region import Region
from csfc_paths.boundary_passes import boundary_plan
from csfc_paths.rest_passes import rest_passes, rest_patches
from csfc_paths.strip_cover import strip_cover

W = 6.0


def plate_request(surface, holes=(), width=W) -> PathRequest:
    grid = Grid.uniform((0, 1), (0, 1), (4, 4))
    region = Region([[0, 0], [1, 0], [1, 1], [0, 1]], holes=holes, domain=surface.domain)
    return PathRequest(surface=surface, region=region, grid=grid, strip=FakeStrip(surface, width), options={},
                       source="test.toml")


def test_the_strip_of_a_straight_segment_is_its_length_times_the_width_and_its_end_discs():
    """On a tilted plane the (u, v) cover of one segment, mapped to the surface, is a rectangle
    of the segment's 3-D length by the strip width, with the half discs of half the width beyond
    both ends: the test strip's footprint is a disc about the contact point (a ball end's)."""
    plane = Plane()
    req = plate_request(plane)
    uv = np.array([[0.2, 0.3], [0.7, 0.6]])
    cover = strip_cover(req, uv)
    length = float(np.linalg.norm(plane.point(*uv[1]) - plane.point(*uv[0])))
    # The half discs are 16-gons: their area is that of the disc times sin(2 pi / 32) / (2 pi / 32).
    polygon = np.sin(2 * np.pi / 32) / (2 * np.pi / 32)
    assert cover.area * plane.area_element == pytest.approx(length * W + polygon * np.pi * (W / 2) ** 2, rel=1e-9)


def test_every_point_within_half_a_strip_of_a_bent_chain_is_covered():
    """Points whose 3-D distance from an L-shaped chain is under half the strip (2 % less, for the
    16-gon inscribed at the vertex), away from the chain's two ends, lie in its cover."""
    plane = Plane(a=24.0, b=24.0, c=0.0, d=0.0)  # (u, v) is 24 mm to the unit both ways
    req = plate_request(plane)
    uv = np.array([[0.2, 0.2], [0.7, 0.2], [0.7, 0.8]])
    cover = strip_cover(req, uv)
    rng = np.random.default_rng(7)
    pts = rng.uniform(0.0, 1.0, (20000, 2))
    line = shapely.LineString(uv)
    dist_mm = shapely.distance(shapely.points(pts), line) * 24.0
    ends = np.minimum(*(np.linalg.norm(pts - uv[k], axis=1) for k in (0, -1))) * 24.0
    near = (dist_mm < 0.98 * W / 2) & (ends > W)  # off the end caps, which the cover leaves out
    assert near.sum() > 1000
    assert shapely.contains_xy(cover, pts[near, 0], pts[near, 1]).all()
    # And nothing much farther than half a strip is.
    far = dist_mm > W / 2 * 1.001
    assert not shapely.contains_xy(cover, pts[far, 0], pts[far, 1]).any()


def test_a_spur_finishes_round_its_tip():
    """A chain that goes out and comes back the same way (a spur) turns by pi at its tip: the
    tool turns on the spot there, and the cover holds the half disc beyond the tip."""
    plane = Plane(a=24.0, b=24.0, c=0.0, d=0.0)
    req = plate_request(plane)
    uv = np.array([[0.2, 0.5], [0.6, 0.5], [0.2, 0.5]])
    cover = strip_cover(req, uv)
    angles = np.linspace(-0.5 * np.pi, 0.5 * np.pi, 41)
    ahead = np.array([0.6, 0.5]) + 0.98 * (W / 2) / 24.0 * np.c_[np.cos(angles), np.sin(angles)]
    assert shapely.contains_xy(cover, ahead[:, 0], ahead[:, 1]).all()


def _island(cx=0.45, cy=0.5, r=0.17, n=24):
    return [[cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n)] for k in range(n)]


def test_the_rest_passes_leave_nothing_of_the_region_uncovered():
    """A 36 mm plate with an island, finished only by the boundary plan's contour passes and the
    plate's edge: patches are left between them, and after the rest passes none is."""
    plane = Plane(a=36.0, b=36.0, c=0.0, d=0.0)
    req = plate_request(plane, holes=[_island()])
    plan = boundary_plan(req)
    assert plan is not None
    edge = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], float)
    chains = [edge, *plan.passes]
    before = rest_patches(req, chains)
    assert before.area * 36.0**2 > 1.0  # mm^2: the plate's corners and beyond the island's band
    added = rest_passes(req, chains, plan)
    assert added
    after = rest_patches(req, chains + added)
    # What is left lies outside the pattern's zone (the band round the island, which only its
    # contour passes finish), not in it.
    assert shapely.intersection(after, plan.zone).area * 36.0**2 < 1e-3
    # No rest pass comes nearer the island than the zone lets the pattern.
    hole = shapely.Polygon(_island())
    assert min(shapely.distance(hole, shapely.LineString(p)) for p in added) * 36.0 >= W / 2


def test_a_covered_region_needs_no_rest_pass():
    """Tracks a strip width apart over the whole plate: nothing is left, nothing added."""
    plane = Plane(a=24.0, b=24.0, c=0.0, d=0.0)
    req = plate_request(plane, holes=[[[0.9, 0.9], [0.95, 0.9], [0.95, 0.95]]])
    plan = boundary_plan(req)
    ys = np.arange(0.0, 1.0 + 1e-9, W / 24.0 * 0.9)
    tracks = [np.array([[-0.1, y], [1.1, y]]) for y in ys]
    assert rest_passes(req, tracks, plan) == []
