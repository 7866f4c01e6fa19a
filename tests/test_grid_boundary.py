"""Boundary-conforming grids: sides and corners, Coons patches, untangling, holes."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from csfc_grids.boundary import (
    Side,
    block_expand,
    coons,
    find_corners,
    hole_mask,
    is_valid,
    split_loop,
    untangle,
    winslow_smooth,
)
from csfc_grids.control import resample_grid
from csfc_grids.functional import GridFunctional, Metric
from csfc_grids.minimise import Layout, prolong


def circle(n=64, centre=(0.0, 0.0), radius=1.0, rx=None):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.stack([centre[0] + (rx or radius) * np.cos(th), centre[1] + radius * np.sin(th)], -1)


def test_side_arc_length_parametrisation():
    side = Side(np.array([[0, 0], [3, 4], [3, 10.0]]))
    assert side.length == pytest.approx(11.0)
    assert np.allclose(side.at(np.array([0.0, 2.5, 5.0, 8.0])), [[0, 0], [1.5, 2], [3, 4], [3, 7]])
    assert np.allclose(side.tangent(np.array([1.0, 6.0])), [[0.6, 0.8], [0, 1]])
    assert np.allclose(side.project(np.array([[1.5, 2.0], [5.0, 7.0]])), [2.5, 8.0])
    # Beyond the ends the end segments are extended (the barrier keeps nodes inside).
    assert np.allclose(side.at(np.array([-5.0, 12.0])), [[-3, -4], [3, 11]])


def test_rectangle_corners_and_sides():
    sides = split_loop(np.array([[0, 0], [100, 0], [100, 10], [0, 10.0]]))
    assert [s.length for s in sides] == pytest.approx([100, 10, 100, 10])
    bottom, right, top, left = sides
    assert np.allclose([bottom.points[0], bottom.points[-1]], [[0, 0], [100, 0]])
    assert np.allclose([right.points[0], right.points[-1]], [[100, 0], [100, 10]])
    assert np.allclose([top.points[0], top.points[-1]], [[0, 10], [100, 10]])
    assert np.allclose([left.points[0], left.points[-1]], [[0, 0], [0, 10]])


def test_corners_of_a_circle_are_spread_evenly():
    loop = circle(64)
    idx = find_corners(loop)
    gaps = np.diff(sorted(idx) + [sorted(idx)[0] + 64])
    assert sorted(gaps) == [16, 16, 16, 16]


def test_sharp_corners_win_over_smooth_bends():
    # A disc with a straight cut-off on the right: its two ends are the sharpest turns.
    th = np.linspace(-0.8 * np.pi, 0.8 * np.pi, 60)
    loop = np.stack([np.cos(th), np.sin(th)], -1)[::-1]  # clockwise arc ...
    loop = np.stack([-loop[:, 0], loop[:, 1]], -1)  # ... mirrored: counter-clockwise, cut on the right
    loop = np.vstack([loop, [[np.cos(0.2 * np.pi), -np.sin(0.2 * np.pi)]]])
    idx = find_corners(loop)
    ends = {i for i in idx if np.isclose(loop[i, 0], np.cos(0.2 * np.pi))}
    assert len(ends) == 2


def test_given_corners_snap_to_vertices_and_the_first_is_the_origin():
    loop = np.array([[0, 0], [50, -5], [100, 0], [100, 100], [0, 100.0]])
    idx = find_corners(loop, [[99, 99], [1, 1], [99, 1], [1, 99]])
    assert idx == [3, 4, 0, 2]
    with pytest.raises(ValueError, match="convex vertex"):
        find_corners(np.array([[0, 0], [50, 5], [100, 0], [100, 100], [0, 100.0]]), [[50, 5], [100, 0], [100, 100], [0, 100]])


def test_a_triangle_has_no_four_corners():
    with pytest.raises(ValueError, match="four corners"):
        split_loop(np.array([[0, 0], [1, 0], [0, 1.0]]))


def test_coons_reproduces_a_rectangle_and_the_boundary():
    sides = split_loop(np.array([[0, 0], [4, 0], [4, 2], [0, 2.0]]))
    P, t = coons(sides, (5, 3))
    x, y = np.meshgrid(np.arange(5.0), np.arange(3.0), indexing="ij")
    assert np.allclose(P, np.stack([x, y], -1))
    loop = circle(80, rx=2.0)
    sides = split_loop(loop)
    P, t = coons(sides, (9, 7))
    for s, ts, nodes in zip(sides, t, (P[:, 0], P[-1, :], P[:, -1], P[0, :])):
        assert np.allclose(s.at(ts), nodes)


def test_winslow_smoothing_untangles_a_folded_coons_grid_of_an_l():
    loop = np.array([[0, 0], [100, 0], [100, 50], [50, 50], [50, 100], [0, 100.0]])
    P, _ = coons(split_loop(loop), (17, 17))
    assert not is_valid(P)
    Q, sweeps = winslow_smooth(P, 5000, until_valid=True)
    assert is_valid(Q) and 0 < sweeps < 5000
    assert np.array_equal(Q[0], P[0]) and np.array_equal(Q[:, -1], P[:, -1])  # boundary untouched


@pytest.mark.parametrize("depth", [0.6, 2.0])
def test_untangling_where_smoothing_fails(depth):
    # A U with a slot from the top: Winslow sweeps alone leave folds.
    loop = np.array([[0, 0], [3, 0], [3, 3], [2, 3], [2, depth], [1, depth], [1, 3], [0, 3]], float)
    P, _ = coons(split_loop(loop, [[0, 0], [3, 0], [3, 3], [0, 3]]), (25, 9))
    assert not is_valid(winslow_smooth(P, 3000, until_valid=True)[0])
    Q = untangle(P)
    assert is_valid(Q)
    for edge in (0, -1):
        assert np.array_equal(Q[edge], P[edge]) and np.array_equal(Q[:, edge], P[:, edge])


def test_block_expand_aligns_to_two_by_two_blocks():
    flags = np.zeros((5, 6), bool)
    flags[2, 3] = True
    flags[4, 0] = True
    out = block_expand(flags)
    expected = np.zeros((5, 6), bool)
    expected[2:4, 2:4] = True
    expected[4, 0:2] = True
    assert np.array_equal(out, expected)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.2, 0.8), st.floats(0.2, 0.8), st.floats(0.02, 0.15), st.integers(6, 30), st.booleans())
def test_hole_mask_keeps_every_cell_that_meets_the_region(cx, cy, r, n, blocks):
    """Cells partly in a hole stay active (the paths keep their CC points off it);
    cells wholly inside are inactive unless their 2x2 block keeps them."""
    hole = circle(40, (cx, cy), r)
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    P = np.stack([x, y], -1)
    mask = hole_mask(P, [hole], blocks=blocks)
    quads = shapely.polygons(np.stack([P[:-1, :-1], P[1:, :-1], P[1:, 1:], P[:-1, 1:]], axis=-2))
    inside = shapely.covers(shapely.Polygon(hole), quads)
    assert np.all(mask[~inside])
    if blocks:
        assert np.array_equal(block_expand(~mask), ~mask)
        assert np.array_equal(mask, block_expand(~inside))
    else:
        assert np.array_equal(mask, ~inside)
    assert hole_mask(P, []) is None


def test_layout_chain_rule():
    loop = circle(40, rx=1.5)
    sides = split_loop(loop)
    P, _ = coons(sides, (6, 5))
    layout = Layout((6, 5), sides)
    rng = np.random.default_rng(3)
    F = GridFunctional((6, 5), Metric.from_control(rng.uniform(0, 1, (6, 5)), rng.uniform(0, 1, (6, 5))))
    x = layout.pack(P)
    _, gP = F.value_and_gradient(layout.unpack(x, P))
    gx = layout.reduce(gP, x)
    eps = 1e-6
    for k in rng.choice(x.size, 12, replace=False):
        plus, minus = x.copy(), x.copy()
        plus[k] += eps
        minus[k] -= eps
        numeric = (F.value(layout.unpack(plus, P)) - F.value(layout.unpack(minus, P))) / (2 * eps)
        assert numeric == pytest.approx(gx[k], rel=1e-5, abs=1e-7)
    assert Layout((6, 5), sides, slide=False).size == 2 * 4 * 3


def test_refining_keeps_boundary_nodes_on_their_sides():
    loop = circle(80, rx=2.0)
    sides = split_loop(loop)
    P, _ = coons(sides, (9, 7))
    fine = Layout((17, 13), sides)
    Q = prolong(P, fine)
    assert is_valid(Q) and np.allclose(Q[::2, ::2], P)
    R = resample_grid(P, (12, 10), Layout((12, 10), sides), Layout((9, 7), sides))
    assert is_valid(R)
    for grid, layout in ((Q, fine), (R, Layout((12, 10), sides))):
        for s in layout.boundary:
            pts = grid[s.index]
            assert np.allclose(s.side.at(s.side.project(pts)), pts, atol=1e-9)
