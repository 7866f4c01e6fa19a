"""Cover-and-merge (plugins/csfc_paths/cover_merge.py): invariants over random grids, masks and trees."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import label

from csfc_paths.cover_merge import (
    build_cover,
    cover_and_merge,
    merge,
    random_spanning_tree,
    spanning_tree,
    tree_key,
    tree_turns,
)

SIZES = st.integers(1, 13)
SEEDS = st.integers(0, 2**32 - 1)
FAST = settings(max_examples=80, deadline=None)


def weights(rng, n, m):
    return rng.uniform(0.5, 2.0, (n - 1, m)), rng.uniform(0.5, 2.0, (n, m - 1))


def edge_w(w_xi, w_eta, m, a, b):
    """Weight of the grid edge between flat vertices a and b (independent of the module)."""
    (ia, ja), (ib, jb) = divmod(int(a), m), divmod(int(b), m)
    assert abs(ia - ib) + abs(ja - jb) == 1, "not grid neighbours"
    return w_xi[min(ia, ib), ja] if ja == jb else w_eta[ia, min(ja, jb)]


def check_pieces(result, mask, w_xi, w_eta):
    """Every active vertex exactly once, grid-neighbour steps; returns the cycle length."""
    n, m = mask.shape
    seen = np.concatenate(result.pieces) if result.pieces else np.zeros(0, np.int64)
    assert np.array_equal(np.sort(seen), np.flatnonzero(mask.ravel())), "not every active vertex exactly once"
    total = 0.0
    for piece, closed in zip(result.pieces, result.closed):
        steps = list(zip(piece[:-1], piece[1:])) + ([(piece[-1], piece[0])] if closed and len(piece) > 1 else [])
        total += sum(edge_w(w_xi, w_eta, m, a, b) for a, b in steps)
    return total


@FAST
@given(SIZES, SIZES, SEEDS)
def test_full_grid_gives_one_piece_and_the_length_identity(n, m, seed):
    rng = np.random.default_rng(seed)
    mask = np.ones((n, m), bool)
    w_xi, w_eta = weights(rng, n, m)
    r = cover_and_merge(mask, w_xi, w_eta)
    cycle = check_pieces(r, mask, w_xi, w_eta)
    assert r.n_pieces == 1
    # Even sizes: a closed Hamiltonian cycle; odd: one path (the virtual run removed).
    assert bool(r.closed[0]) == (n % 2 == 0 and m % 2 == 0 and n * m > 1)
    assert cycle == pytest.approx(r.circuit_length + r.merge_cost, abs=1e-9)
    assert r.cycle_length == pytest.approx(cycle, abs=1e-9)


@FAST
@given(SIZES, SIZES, SEEDS, st.integers(0, 6))
def test_block_aligned_holes_give_one_cycle_per_component(n2, m2, seed, holes):
    rng = np.random.default_rng(seed)
    n, m = 2 * ((n2 + 1) // 2), 2 * ((m2 + 1) // 2)  # even sizes: holes are whole blocks
    blocks = np.ones((n // 2, m // 2), bool)
    blocks[rng.integers(0, n // 2, holes), rng.integers(0, m // 2, holes)] = False
    mask = np.repeat(np.repeat(blocks, 2, 0), 2, 1)
    w_xi, w_eta = weights(rng, n, m)
    r = cover_and_merge(mask, w_xi, w_eta, phase=(0, 0))
    cycle = check_pieces(r, mask, w_xi, w_eta)
    assert r.n_pieces == label(blocks)[1] == r.n_components
    assert r.closed.all()
    assert cycle == pytest.approx(r.circuit_length + r.merge_cost, abs=1e-9)


@FAST
@given(SIZES, SIZES, SEEDS, st.floats(0.0, 0.35))
def test_any_mask_is_covered_and_mst_has_fewest_pieces_then_shortest(n, m, seed, hole_share):
    rng = np.random.default_rng(seed)
    mask = rng.random((n, m)) >= hole_share
    if not mask.any():
        mask[0, 0] = True
    w_xi, w_eta = weights(rng, n, m)
    r = cover_and_merge(mask, w_xi, w_eta)
    cycle = check_pieces(r, mask, w_xi, w_eta)
    assert cycle == pytest.approx(r.circuit_length + r.merge_cost, abs=1e-9)
    # Against random spanning trees of the cover the MST used: never more pieces; never longer if as many.
    cover = build_cover(mask, w_xi, w_eta, r.phase)
    for _ in range(5):
        other = merge(cover, random_spanning_tree(cover, rng))
        cycle_other = check_pieces(other, mask, w_xi, w_eta)
        assert cycle_other == pytest.approx(other.circuit_length + other.merge_cost, abs=1e-9)
        assert r.n_pieces <= other.n_pieces
        if r.n_pieces == other.n_pieces:
            assert r.merge_cost <= other.merge_cost + 1e-9


@FAST
@given(SIZES, SIZES, SEEDS)
def test_every_spanning_tree_gives_one_hamiltonian_cycle_and_mst_is_shortest(n, m, seed):
    rng = np.random.default_rng(seed)
    mask = np.ones((n, m), bool)
    w_xi, w_eta = weights(rng, n, m)
    cover = build_cover(mask, w_xi, w_eta)
    best = merge(cover, spanning_tree(cover, tree_key(cover)))
    for _ in range(5):
        tree = random_spanning_tree(cover, rng)
        assert len(tree) == cover.n_nodes - 1
        r = merge(cover, tree)
        cycle = check_pieces(r, mask, w_xi, w_eta)
        assert cycle == pytest.approx(cover.circuit_length + cover.cost[tree].sum(), abs=1e-9)
        if n % 2 == 0 and m % 2 == 0:  # no virtual vertex: any tree merges into one cycle
            assert r.n_pieces == 1
        # Odd sizes: a tree that does not merge the virtual circuits first leaves
        # several pieces; the MST has one and is the shortest among one-piece trees.
        assert best.n_pieces == 1 <= r.n_pieces
        if r.n_pieces == 1:
            assert best.cycle_length <= r.cycle_length + 1e-9


@FAST
@given(st.integers(1, 7), st.integers(1, 7), SEEDS)
def test_turn_model_counts_the_turns_of_the_cycle(n2, m2, seed):
    rng = np.random.default_rng(seed)
    n, m = 2 * n2, 2 * m2
    mask = np.ones((n, m), bool)
    w_xi, w_eta = weights(rng, n, m)
    cover = build_cover(mask, w_xi, w_eta)
    tree = random_spanning_tree(cover, rng)
    r = merge(cover, tree)
    ij = np.column_stack(np.divmod(r.pieces[0], m))
    d = np.diff(np.vstack([ij, ij[:1]]), axis=0)  # closed cycle
    turns = int(np.count_nonzero(np.any(d != np.roll(d, 1, axis=0), axis=1)))
    assert tree_turns(cover, tree) == turns


def test_open_at_longest_removes_the_longest_cycle_edge():
    rng = np.random.default_rng(3)
    n, m = 8, 10
    w_xi, w_eta = weights(rng, n, m)
    w_xi[3, 4] = 50.0  # an outstanding edge the path must not use if it is on the cycle
    r = cover_and_merge(np.ones((n, m), bool), w_xi, w_eta)
    piece = r.pieces[0]
    closing = edge_w(w_xi, w_eta, m, piece[-1], piece[0])
    steps = [edge_w(w_xi, w_eta, m, a, b) for a, b in zip(piece[:-1], piece[1:])]
    assert closing >= max(steps)
    assert r.length == pytest.approx(sum(steps))


@pytest.mark.parametrize("shape", [(6, 6), (4, 10)])
def test_open_at_start_begins_at_the_start_vertex(shape):
    """Even sizes: one closed cycle, opened at the longer of its two edges at the start."""
    rng = np.random.default_rng(4)
    n, m = shape
    w_xi, w_eta = weights(rng, n, m)
    start = (n // 2) * m + m // 2
    r = cover_and_merge(np.ones(shape, bool), w_xi, w_eta, start=start, open_at="start")
    piece = r.pieces[0]
    assert r.n_pieces == 1 and r.closed[0] and piece[0] == start
    cycle = check_pieces(r, np.ones(shape, bool), w_xi, w_eta)  # includes the closing edge
    into, out = edge_w(w_xi, w_eta, m, piece[-1], start), edge_w(w_xi, w_eta, m, start, piece[1])
    assert into >= out  # the kept edge at the start is the shorter one
    assert r.length == pytest.approx(cycle - into)


@pytest.mark.parametrize("shape", [(7, 6), (5, 9), (9, 4)])
def test_odd_grid_is_one_open_path_ending_by_the_padding(shape):
    """An odd side: the cycle through the padding is cut there, so one open path covers the grid,
    both its ends on the last row or column (the neighbours of the padding), whatever the start."""
    rng = np.random.default_rng(4)
    n, m = shape
    w_xi, w_eta = weights(rng, n, m)
    start = (n // 2) * m + m // 2
    r = cover_and_merge(np.ones(shape, bool), w_xi, w_eta, start=start, open_at="start")
    assert r.n_pieces == 1 and not r.closed[0]
    piece = r.pieces[0]
    assert sorted(piece.tolist()) == list(range(n * m))
    steps = [edge_w(w_xi, w_eta, m, a, b) for a, b in zip(piece[:-1], piece[1:])]  # asserts neighbour steps
    assert r.length == pytest.approx(sum(steps))
    for end in (piece[0], piece[-1]):
        i, j = divmod(int(end), m)
        assert (n % 2 and i == n - 1) or (m % 2 and j == m - 1), (i, j)
    longest = cover_and_merge(np.ones(shape, bool), w_xi, w_eta)
    np.testing.assert_array_equal(np.sort([piece[0], piece[-1]]), np.sort([longest.pieces[0][0], longest.pieces[0][-1]]))
    assert longest.length == pytest.approx(r.length)


def test_kinematic_cost_never_worsens_the_combined_objective():
    rng = np.random.default_rng(5)
    n, m = 24, 30
    w_xi, w_eta = weights(rng, n, m)
    w_xi[:], w_eta[:] = 1.0 + 0.05 * w_xi, 1.0 + 0.05 * w_eta  # nearly uniform: many ties in length
    mask = np.ones((n, m), bool)
    plain = cover_and_merge(mask, w_xi, w_eta)
    cover = build_cover(mask, w_xi, w_eta)
    plain_turns = tree_turns(cover, plain.tree)
    kin = cover_and_merge(mask, w_xi, w_eta, turn_cost=1.0)
    assert kin.info["turns_plain_mst"] == plain_turns
    assert kin.merge_cost + kin.info["turns"] <= plain.merge_cost + plain_turns + 1e-9
    assert kin.info["turns"] < 0.5 * plain_turns  # on a nearly uniform grid the turns drop markedly
    check_pieces(kin, mask, w_xi, w_eta)


def test_bad_inputs_raise():
    with pytest.raises(ValueError):
        cover_and_merge(np.ones((3, 3), bool), np.ones((3, 3)), np.ones((3, 2)))
    with pytest.raises(ValueError):
        w = np.ones((2, 3))
        w[0, 0] = np.nan
        cover_and_merge(np.ones((3, 3), bool), w, np.ones((3, 2)))
    r = cover_and_merge(np.zeros((3, 3), bool), np.ones((2, 3)), np.ones((3, 2)))
    assert r.n_pieces == 0
