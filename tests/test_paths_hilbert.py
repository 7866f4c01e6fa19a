"""Hilbert strategy (plugins/csfc_paths/hilbert.py): classic order, gilbert, refinement."""

from __future__ import annotations

import numpy as np
import pytest
from hilbertcurve.hilbertcurve import HilbertCurve
from hypothesis import given, settings
from hypothesis import strategies as st

from _paths_surfaces import Example1, FakeStrip, Wave, request
from csfc_core.contracts.model import Grid, MoveKind
from csfc_paths.hilbert import (
    HilbertStrategy,
    curve_states,
    gilbert_order,
    grid_uv,
    hilbert_items,
    hilbert_square,
    items_adjacent,
    square_diagonals,
    split_items,
    too_wide,
)


def classic(k: int) -> np.ndarray:
    return np.array(HilbertCurve(k, 2).points_from_distances(list(range(4**k))))


@pytest.mark.parametrize("k", range(1, 7))
def test_square_order_is_the_classic_hilbert_curve(k):
    cells, ent, ext = hilbert_square(k)
    assert np.array_equal(cells, classic(k))
    # The corner propagation used on other base curves finds the same states.
    e2, x2 = curve_states(cells)
    assert np.array_equal(ent, e2) and np.array_equal(ext, x2)


@pytest.mark.parametrize("k", range(1, 6))
def test_refining_every_cell_gives_the_next_order(k):
    cells, ent, ext = hilbert_square(k)
    x, y, h, *_ = split_items(cells[:, 0] * 1.0, cells[:, 1] * 1.0, np.ones(len(cells)), ent, ext, np.ones(len(cells), bool))
    assert np.array_equal(np.column_stack([2 * x, 2 * y]).astype(int), classic(k + 1))
    assert np.all(h == 0.5)


def test_partial_refinement_keeps_the_curve_continuous():
    rng = np.random.default_rng(0)
    cells = gilbert_order(13, 9)
    ent, ext = curve_states(cells)
    x, y, h = cells[:, 0] * 1.0, cells[:, 1] * 1.0, np.ones(len(cells))
    for _ in range(3):
        x, y, h, ent, ext, _c = split_items(x, y, h, ent, ext, rng.random(len(x)) < 0.3)
    assert np.sum(h * h) == pytest.approx(13 * 9)  # the squares tile the grid
    ok = items_adjacent(np.ones((13, 9), bool), x, y, h)
    assert ok.all()


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40))
def test_gilbert_visits_every_cell_once_with_neighbour_steps(w, h):
    order = gilbert_order(w, h)
    assert len(order) == w * h
    assert len(np.unique(order[:, 0] * h + order[:, 1])) == w * h
    assert order.min() >= 0 and order[:, 0].max() < w and order[:, 1].max() < h
    step = np.abs(np.diff(order, axis=0))
    assert step.max(initial=0) <= 1
    assert np.count_nonzero(step.sum(axis=1) == 2) <= 1  # at most one diagonal step


def test_strategy_on_power_of_two_grid_follows_the_classic_order():
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (17, 17))
    tp = HilbertStrategy().plan(request(s, g, {"refine": False}, chord_tolerance=1e3))
    cc = tp.cells[tp.cells[:, 0] >= 0]
    assert np.array_equal(cc, classic(4))
    assert tp.info["pieces"] == 1 and tp.info["base_curve"] == "hilbert"


def test_refinement_only_where_the_strip_is_too_narrow():
    s = Wave()
    g = Grid.uniform((0, 1), (0, 1), (13, 11))
    # Narrow strip in the left third of the domain (u < 1/3): spacing there must halve.
    strip = FakeStrip(s, width=lambda u, v: np.where(u < 1 / 3, 2.5, 50.0))
    tp = HilbertStrategy().plan(request(s, g, {"max_depth": 4}, strip=strip, chord_tolerance=1e3))
    assert tp.info["refinement_levels"] >= 1
    cells = tp.cells[tp.cells[:, 0] >= 0]
    uv = tp.uv[tp.cells[:, 0] >= 0]
    # Only cells that reach into u < 1/3 (plus their same-level neighbours' reach) are refined.
    counts = np.zeros(g.cell_shape, int)
    np.add.at(counts, (cells[:, 0], cells[:, 1]), 1)
    assert np.all(counts[(g.U[1:, 0] > 0.5), :] == 1)
    assert np.all(counts[(g.U[:-1, 0] < 0.2), :] > 1)
    assert tp.info["pieces"] == 1  # refinement keeps the curve continuous
    assert len(uv) == tp.info["items"]


@pytest.mark.parametrize("shape, width", [((11, 11), 4.0), ((16, 16), 2.0), ((9, 14), 3.0)])
def test_refined_items_satisfy_the_spacing_rule(shape, width):
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (shape[0] + 1, shape[1] + 1))
    strip = FakeStrip(s, width=width)
    depth = 4
    x, y, h, info = hilbert_items(g, strip, True, depth)
    assert info["refinement_levels"] >= 1
    assert np.sum(h * h) == pytest.approx(shape[0] * shape[1])  # the squares tile the grid
    # Every item satisfies W <= T with its same-level neighbours, unless at the depth limit.
    bad = too_wide(g, strip, x, y, h)
    assert not np.any(bad & (h > 2.0**-depth))
    assert items_adjacent(np.ones(shape, bool), x, y, h).all()
    # Refinement is needed: the unrefined curve violates the rule somewhere.
    x0, y0, h0, _ = hilbert_items(g, strip, False)
    assert too_wide(g, strip, x0, y0, h0).any()


def test_too_wide_uses_same_level_neighbours():
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (5, 5))
    strip = FakeStrip(s, width=30.0)
    x = np.array([0.0, 1.0, 2.0])
    y = np.zeros(3)
    assert not too_wide(g, strip, x, y, np.ones(3)).any()  # 25 mm spacing < 30 mm
    assert too_wide(g, strip, x, y, np.full(3, 2.0)).all()  # 50 mm spacing > 30 mm
    assert np.allclose(grid_uv(g, np.array([0.5]), np.array([0.5])), g.cell_centres()[0, 0])


def test_masked_grid_and_non_power_of_two():
    s = Wave()
    g = Grid.uniform((0, 1), (0, 1), (22, 15))
    mask = np.ones(g.cell_shape, bool)
    mask[5:9, 3:7] = False
    g = Grid(g.U, g.V, mask)
    tp = HilbertStrategy().plan(request(s, g, {"refine": False}, chord_tolerance=1e3))
    cc = tp.cells[tp.cells[:, 0] >= 0]
    # every active cell once, plus the cells that the curve's diagonal steps go round
    assert tp.info["diagonal_corners"] >= 1
    assert len(cc) == mask.sum() + tp.info["diagonal_corners"]
    assert len(np.unique(cc[:, 0] * 100 + cc[:, 1])) == mask.sum()
    assert mask[cc[:, 0], cc[:, 1]].all()
    assert tp.info["base_curve"] == "gilbert"
    assert tp.metrics()["retracts"] == tp.info["pieces"] >= 2
    assert tp.kinds[0] == MoveKind.RAPID and tp.kinds[-1] == MoveKind.RETRACT


@pytest.mark.parametrize("shape", [(3, 3), (5, 4), (6, 7), (9, 5), (7, 11)])
def test_diagonal_steps_go_round_a_corner(shape):
    cells = gilbert_order(*shape)
    x, y = cells[:, 0].astype(float), cells[:, 1].astype(float)
    h = np.ones(len(x))
    active = np.ones(shape, bool)
    x2, y2, h2, turn_back = square_diagonals(active, x, y, h)
    added = len(x2) - len(x)
    diagonals = int((np.abs(np.diff(x)) + np.abs(np.diff(y)) == 2).sum())
    assert added == diagonals
    step = np.abs(np.diff(x2)) + np.abs(np.diff(y2))
    assert np.all(step == 1)  # every step now crosses a shared side
    # the corner is not the way the tool came, nor the way it goes on (the turns are 90 degrees),
    # except on a Z (arrival and departure parallel), which must turn back once
    P = np.column_stack([x2, y2])
    d = np.diff(P, axis=0)
    back = np.einsum("ij,ij->i", d[:-1], d[1:]) < 0
    c = cells.astype(float)
    dc = np.diff(c, axis=0)
    zs = sum(
        1
        for k in np.flatnonzero(np.abs(dc).sum(axis=1) == 2)
        if 0 < k < len(dc) - 1 and np.array_equal(dc[k - 1], dc[k + 1])
    )
    assert back.sum() == zs == turn_back.sum()
    assert np.array_equal(np.flatnonzero(back) + 1, np.flatnonzero(turn_back))
    # the cells visited are the curve's, once each, plus one per corner
    assert len(P) == len(cells) + added
    assert len(np.unique(P[:, 0] * 100 + P[:, 1])) == len(cells)


def test_diagonal_corner_needs_an_active_cell():
    x, y, h = np.array([0.0, 1.0]), np.array([0.0, 1.0]), np.ones(2)
    active = np.array([[True, False], [False, True]])
    assert len(square_diagonals(active, x, y, h)[0]) == 2  # both corner cells are holes: left to the linking
    active[1, 0] = True
    x2, y2, _, _ = square_diagonals(active, x, y, h)
    assert len(x2) == 3 and (x2[1], y2[1]) == (1.0, 0.0)


def test_turns_back_are_carried_on_to_the_cell_edge():
    s = Example1()
    g = Grid.uniform((0, 1), (0, 1), (6, 5))  # 5 x 4 cells: gilbert's curve has a Z, one turn back
    tp = HilbertStrategy().plan(request(s, g, {"refine": False}, chord_tolerance=1e3))
    assert tp.info["reversal_points"] == 1
    feed = tp.uv[tp.kinds == MoveKind.FEED]
    d = np.diff(feed, axis=0)
    k = int(np.flatnonzero(np.einsum("ij,ij->i", d[:-1], d[1:]) < -1e-12)[0]) + 1
    # the turn back happens on the edge of the cell, half a cell past the centre it came through
    centres = g.cell_centres().reshape(-1, 2)
    before = feed[k - 1]
    assert np.min(np.linalg.norm(centres - before, axis=1)) < 1e-9
    assert np.isclose(abs(feed[k][0] - before[0]), 0.5 / 5) or np.isclose(abs(feed[k][1] - before[1]), 0.5 / 4)
