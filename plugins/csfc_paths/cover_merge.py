"""Cover-and-merge Hamiltonian cycles on a grid of vertices (Dafner, Cohen-Or & Matias 2000).

This module is the pure graph algorithm: it knows a boolean mask of vertices
and the weights of the edges between grid neighbours, nothing about surfaces.
The path strategies (``csfc``, ``adaptive-sfc``) supply cell-centre CC points
as vertices and 3-D distances as weights (Makhanov 2009, section 3).

The construction
----------------
1. **Cover.** The vertex grid is split into 2x2 blocks; each block is a
   4-cycle, a *circuit*, oriented counter-clockwise in (i, j).
2. **Dual graph.** One node per circuit; an edge between circuits whose
   blocks share a side.
3. **Merge.** Merging A and B removes the facing parallel edges e (of A) and
   f (of B) and adds the two connecting edges s and t; the cycle grows by
   ``Cost(A, B) = |s| + |t| - |e| - |f|`` (Eq. 4 of the paper).
4. **Tree.** The merges along a spanning tree of the dual graph give one
   Hamiltonian cycle whose length is the sum of the circuit lengths plus the
   tree's merge costs; the minimum spanning tree gives the shortest one.

Representation (why it is fast). Every vertex is the tail of exactly one side
of its block, so each merge rewrites the successors of two vertices that no
other merge touches: with the cycle stored as a successor array, *all* the
merges of a tree are applied at once by two vectorised assignments, in any
order. The cycles are then read off with one depth-first traversal in
scipy's C code. 10^6 vertices take well under a second plus the MST.

Odd sizes, masks and virtual vertices
-------------------------------------
The grid is padded to even sizes with *virtual* vertices, and inactive
(masked) vertices are virtual too; a block with no real vertex is deleted
from the dual graph. Where a cycle passes through virtual vertices it is cut
there, so it splits into ``B / 2`` pieces, where ``B`` is the number of cycle
edges joining a real and a virtual vertex. ``B`` is additive over the merges
exactly like the length (each merge swaps edges no other merge touches), so
the tree is chosen by the *lexicographic* key (change of ``B``, merge cost):
the spanning tree first minimises the number of pieces, then the length.
For odd grid sizes this reproduces the paper's rule "the cost of merging two
virtual circuits is -inf": those merges are exactly the ones that reduce
``B`` (by 2), so they are taken first and the virtual vertices end up in one
run; cutting it leaves one Hamiltonian path on the real vertices. For masks
that are unions of whole blocks nothing is virtual and each connected part
of the dual graph gives one closed cycle. For masks that are not aligned
with the blocks the same rule gives the fewest pieces this cover allows;
:func:`cover_and_merge` also tries the four block phases (shifting the 2x2
partition by one vertex in i and/or j) and keeps the one with fewest pieces,
then the shortest. The lexicographic key is realised with positive float
weights (``csgraph`` treats 0 as "no edge"): ``key = (c - min c) + 1 +
(span + 1) * (dB - min dB)``, which orders the edges exactly as
(dB, c) does; Kruskal's tree depends only on that order.

Examples
--------
A 4x4 grid with unit weights gives one cycle through all 16 vertices:

>>> import numpy as np
>>> r = cover_and_merge(np.ones((4, 4), bool), np.ones((3, 4)), np.ones((4, 3)))
>>> r.n_pieces, len(r.pieces[0]), r.cycle_length, r.circuit_length + r.merge_cost
(1, 16, 16.0, 16.0)
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Sequence

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components, depth_first_order, minimum_spanning_tree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


# ------------------------------------------------------------------ the cover
@dataclass
class Cover:
    """The 2x2 cover of a padded vertex grid and its dual graph.

    Vertex ids are flat indices ``i * M + j`` into the padded ``(N, M)`` grid;
    original vertex ``(i, j)`` sits at padded ``(i + offset[0], j + offset[1])``.
    Dual edge ``k`` merges circuits ``a[k] < b[k]`` by setting
    ``succ[p[k]] = s[k]`` and ``succ[r[k]] = q[k]``; dual edges ``[0, n_j)``
    join blocks along j, the others blocks along i.
    """

    shape: tuple[int, int]
    offset: tuple[int, int]
    N: int
    M: int
    real: BoolArray  # (N*M,) vertex is an active vertex of the input
    all_real: bool  # no virtual vertex at all
    succ0: IntArray  # (N*M,) successor in the initial circuits, -1 outside the cover
    w0: FloatArray  # (N*M,) weight of the edge v -> succ0[v] (0 at virtual vertices)
    block_node: IntArray  # (N/2 * M/2,) dual node of each block, -1 if deleted
    n_nodes: int
    n_j: int
    a: IntArray
    b: IntArray
    p: IntArray
    q: IntArray
    r: IntArray
    s: IntArray
    w_ps: FloatArray  # weight of the new edge p -> s
    w_rq: FloatArray  # weight of the new edge r -> q
    cost: FloatArray  # Eq. (4) for every dual edge
    d_boundary: IntArray  # change of the number of real-virtual cycle edges
    circuit_length: float
    circuit_boundary: int

    @property
    def n_edges(self) -> int:
        return int(len(self.a))

    def to_padded(self, vertex: IntArray) -> IntArray:
        """Original flat vertex ids (``i * n_eta + j``) to padded ids."""
        i, j = np.divmod(np.asarray(vertex, dtype=np.int64), self.shape[1])
        return (i + self.offset[0]) * self.M + (j + self.offset[1])

    def to_original(self, vertex: IntArray) -> IntArray:
        """Padded vertex ids to original flat ids."""
        vertex = np.asarray(vertex, dtype=np.int64)
        if self.offset == (0, 0) and self.M == self.shape[1]:
            return vertex
        i, j = np.divmod(vertex, self.M)
        return (i - self.offset[0]) * self.shape[1] + (j - self.offset[1])

    def sides(self) -> tuple[IntArray, IntArray]:
        """Per vertex: the dual edge through its side along j (an i-merge) and
        through its side along i (a j-merge); -1 where there is none."""
        side_i = np.full(self.N * self.M, -1, dtype=np.int64)
        side_j = np.full(self.N * self.M, -1, dtype=np.int64)
        ids = np.arange(self.n_edges, dtype=np.int64)
        j_edge = ids < self.n_j
        for v in (self.p, self.q, self.r, self.s):
            side_j[v[j_edge]] = ids[j_edge]
            side_i[v[~j_edge]] = ids[~j_edge]
        return side_i, side_j


def _check_inputs(mask: BoolArray, w_xi: FloatArray, w_eta: FloatArray) -> tuple[BoolArray, FloatArray, FloatArray]:
    mask = np.asarray(mask, dtype=bool)
    if mask.ndim != 2 or min(mask.shape) < 1:
        raise ValueError(f"mask must be a non-empty 2-D array, got shape {mask.shape}")
    n, m = mask.shape
    w_xi = np.asarray(w_xi, dtype=float)
    w_eta = np.asarray(w_eta, dtype=float)
    if w_xi.shape != (n - 1, m) or w_eta.shape != (n, m - 1):
        raise ValueError(f"w_xi must be {(n - 1, m)} and w_eta {(n, m - 1)}, got {w_xi.shape} and {w_eta.shape}")
    if mask.all():
        finite = np.isfinite(w_xi).all() and np.isfinite(w_eta).all()
    else:
        finite = np.isfinite(w_xi[mask[:-1] & mask[1:]]).all() and np.isfinite(w_eta[mask[:, :-1] & mask[:, 1:]]).all()
    if not finite:
        raise ValueError("edge weights between active vertices must be finite")
    return mask, w_xi, w_eta


@dataclass
class _Padded:
    """The vertex grid padded to even sizes, so that 2x2 blocks tile it exactly."""

    N: int
    M: int
    all_real: bool
    R: BoolArray  # (N, M) real vertices
    WX: FloatArray  # (N - 1, M) weights along i, 0 at virtual vertices
    WE: FloatArray  # (N, M - 1) weights along j, 0 at virtual vertices


def _pad(mask: BoolArray, w_xi: FloatArray, w_eta: FloatArray, a0: int, b0: int) -> _Padded:
    """Embed the input at offset ``(a0, b0)``; virtual vertices get weight-0 edges."""
    n, m = mask.shape
    N = a0 + n + ((a0 + n) % 2)
    M = b0 + m + ((b0 + m) % 2)
    if (N, M) == (n, m) and mask.all():
        return _Padded(N, M, True, mask, w_xi, w_eta)
    R = np.zeros((N, M), bool)
    R[a0 : a0 + n, b0 : b0 + m] = mask
    WX = np.zeros((N - 1, M))
    WE = np.zeros((N, M - 1))
    WX[a0 : a0 + n - 1, b0 : b0 + m] = w_xi
    WE[a0 : a0 + n, b0 : b0 + m - 1] = w_eta
    # Edges that touch a virtual vertex are not machined: weight 0 (where, not *: NaN outside).
    WX = np.where(R[:-1, :] & R[1:, :], WX, 0.0)
    WE = np.where(R[:, :-1] & R[:, 1:], WE, 0.0)
    return _Padded(N, M, False, R, WX, WE)


@dataclass
class _Blocks:
    """Vertex ids and the 2x2 blocks that keep a real vertex (the dual nodes)."""

    idx: IntArray  # (N, M) flat vertex ids
    real: BoolArray  # (N/2, M/2) block has a real vertex
    node: IntArray  # (N/2, M/2) dual node of the block, -1 if deleted
    full: bool  # no block deleted: the selections below can be skipped
    n_nodes: int


def _blocks(pad: _Padded) -> _Blocks:
    """Number vertices and surviving blocks; a block without a real vertex has no circuit."""
    N, M = pad.N, pad.M
    NB, MB = N // 2, M // 2
    # 32-bit ids halve the memory traffic of the gathers and scatters below.
    ids = np.int32 if N * M < 2**31 - 1 else np.int64
    idx = np.arange(N * M, dtype=ids).reshape(N, M)
    if pad.all_real:
        block_real = np.ones((NB, MB), bool)
        node = np.arange(NB * MB, dtype=ids).reshape(NB, MB)
    else:
        block_real = pad.R.reshape(NB, 2, MB, 2).any(axis=(1, 3))
        node = np.full((NB, MB), -1, dtype=ids)
        node[block_real] = np.arange(int(block_real.sum()), dtype=ids)
    return _Blocks(idx, block_real, node, bool(block_real.all()), int(block_real.sum()))


def _circuits(pad: _Padded, blocks: _Blocks) -> tuple[IntArray, FloatArray]:
    """Flat successor array and out-edge weights of the initial 4-cycles (the cover)."""
    idx, WX, WE = blocks.idx, pad.WX, pad.WE
    # Counter-clockwise circuits in (i, j): (0,0) -> (1,0) -> (1,1) -> (0,1) -> (0,0).
    succ0 = np.full((pad.N, pad.M), -1, dtype=idx.dtype)
    w0 = np.zeros((pad.N, pad.M))
    succ0[0::2, 0::2], w0[0::2, 0::2] = idx[1::2, 0::2], WX[0::2, 0::2]  # down the side j = 2J
    succ0[1::2, 0::2], w0[1::2, 0::2] = idx[1::2, 1::2], WE[1::2, 0::2]  # along the side i = 2I + 1
    succ0[1::2, 1::2], w0[1::2, 1::2] = idx[0::2, 1::2], WX[0::2, 1::2]  # up the side j = 2J + 1
    succ0[0::2, 1::2], w0[0::2, 1::2] = idx[0::2, 0::2], WE[0::2, 0::2]  # back along i = 2I
    if not blocks.full:
        b2 = np.repeat(np.repeat(blocks.real, 2, axis=0), 2, axis=1)
        succ0[~b2] = -1
        w0[~b2] = 0.0
    return succ0.ravel(), w0.ravel()


@dataclass
class _Merges:
    """The dual edges of one direction (fields as in :class:`Cover`)."""

    a: IntArray
    b: IntArray
    p: IntArray
    q: IntArray
    r: IntArray
    s: IntArray
    w_ps: FloatArray
    w_rq: FloatArray
    cost: FloatArray


def _pick(x: NDArray, sel: BoolArray | None) -> NDArray:
    """Flatten, or keep the merges between surviving blocks; a full cover skips the gather."""
    return x.ravel() if sel is None else x[sel]


def _j_merges(pad: _Padded, blocks: _Blocks) -> _Merges:
    """Merges of A = (I, J) and B = (I, J + 1): e = A's side j = 2J+1, f = B's side j = 2J+2."""
    idx, node, WX, WE = blocks.idx, blocks.node, pad.WX, pad.WE
    sel = None if blocks.full else blocks.real[:, :-1] & blocks.real[:, 1:]
    w_ps, w_rq = _pick(WE[1::2, 1::2], sel), _pick(WE[0::2, 1::2], sel)
    return _Merges(
        a=_pick(node[:, :-1], sel),
        b=_pick(node[:, 1:], sel),
        p=_pick(idx[1::2, 1:-1:2], sel),
        q=_pick(idx[0::2, 1:-1:2], sel),
        r=_pick(idx[0::2, 2::2], sel),
        s=_pick(idx[1::2, 2::2], sel),
        w_ps=w_ps,
        w_rq=w_rq,
        cost=w_ps + w_rq - _pick(WX[0::2, 1:-1:2], sel) - _pick(WX[0::2, 2::2], sel),
    )


def _i_merges(pad: _Padded, blocks: _Blocks) -> _Merges:
    """Merges of A = (I, J) and B = (I + 1, J): e = A's side i = 2I+1, f = B's side i = 2I+2."""
    idx, node, WX, WE = blocks.idx, blocks.node, pad.WX, pad.WE
    sel = None if blocks.full else blocks.real[:-1, :] & blocks.real[1:, :]
    w_ps, w_rq = _pick(WX[1::2, 0::2], sel), _pick(WX[1::2, 1::2], sel)
    return _Merges(
        a=_pick(node[:-1, :], sel),
        b=_pick(node[1:, :], sel),
        p=_pick(idx[1:-1:2, 0::2], sel),
        q=_pick(idx[1:-1:2, 1::2], sel),
        r=_pick(idx[2::2, 1::2], sel),
        s=_pick(idx[2::2, 0::2], sel),
        w_ps=w_ps,
        w_rq=w_rq,
        cost=w_ps + w_rq - _pick(WE[1:-1:2, 0::2], sel) - _pick(WE[2::2, 0::2], sel),
    )


def _concat(j: _Merges, i: _Merges) -> _Merges:
    """All dual edges, the j-merges first: :class:`Cover` numbers them ``[0, n_j)``."""
    return _Merges(**{f.name: np.concatenate((getattr(j, f.name), getattr(i, f.name))) for f in fields(_Merges)})


def _boundary_counts(real: BoolArray, succ0: IntArray, merges: _Merges) -> tuple[IntArray, int]:
    """Real-virtual cycle edges: each merge's change and the circuits' total.

    Half their number is the number of pieces, so they rank the trees first.
    """

    def crossing(x: IntArray, y: IntArray) -> IntArray:
        """1 where the edge x -> y joins a real and a virtual vertex."""
        return (real[x] != real[y]).astype(np.int64)

    m = merges
    d_boundary = crossing(m.p, m.s) + crossing(m.r, m.q) - crossing(m.p, m.q) - crossing(m.r, m.s)
    present = np.flatnonzero(succ0 >= 0)
    return d_boundary, int(np.count_nonzero(real[present] != real[succ0[present]]))


def build_cover(mask: BoolArray, w_xi: FloatArray, w_eta: FloatArray, phase: tuple[int, int] = (0, 0)) -> Cover:
    """Pad, cover with 2x2 circuits and build the dual graph with merge costs.

    Parameters
    ----------
    mask : (n_xi, n_eta) bool
        Active vertices.
    w_xi : (n_xi - 1, n_eta) float
        Weight of the edge between vertices (i, j) and (i + 1, j).
    w_eta : (n_xi, n_eta - 1) float
        Weight of the edge between vertices (i, j) and (i, j + 1).
    phase : (0 | 1, 0 | 1)
        Shift of the 2x2 partition: one virtual row (column) is prepended.
    """
    mask, w_xi, w_eta = _check_inputs(mask, w_xi, w_eta)
    a0, b0 = int(phase[0]), int(phase[1])
    pad = _pad(mask, w_xi, w_eta, a0, b0)
    blocks = _blocks(pad)
    succ0, w0 = _circuits(pad, blocks)
    j = _j_merges(pad, blocks)
    m = _concat(j, _i_merges(pad, blocks))
    real = pad.R.ravel()
    if pad.all_real:
        d_boundary, circuit_boundary = np.zeros(len(m.p), dtype=np.int64), 0
    else:
        d_boundary, circuit_boundary = _boundary_counts(real, succ0, m)
    return Cover(
        shape=mask.shape,
        offset=(a0, b0),
        N=pad.N,
        M=pad.M,
        real=real,
        all_real=pad.all_real,
        succ0=succ0,
        w0=w0,
        block_node=blocks.node.ravel(),
        n_nodes=blocks.n_nodes,
        n_j=len(j.p),
        a=m.a,
        b=m.b,
        p=m.p,
        q=m.q,
        r=m.r,
        s=m.s,
        w_ps=m.w_ps,
        w_rq=m.w_rq,
        cost=m.cost,
        d_boundary=d_boundary,
        circuit_length=float(w0.sum()),
        circuit_boundary=circuit_boundary,
    )


# --------------------------------------------------------------- spanning tree
def dual_matrix(cover: Cover, weights: FloatArray) -> sp.csr_matrix:
    """The dual graph as an upper-triangular CSR matrix (weights must be > 0)."""
    return sp.csr_matrix((weights, (cover.a, cover.b)), shape=(cover.n_nodes, cover.n_nodes))


def tree_key(cover: Cover, extra: FloatArray | None = None) -> FloatArray:
    """Positive weights that order the dual edges by (d_boundary, cost + extra)."""
    c = cover.cost if extra is None else cover.cost + extra
    if len(c) == 0:
        return c
    lo, span = float(c.min()), float(c.max() - c.min())
    key = c - (lo - 1.0)
    if not cover.all_real:
        key += (span + 1.0) * (cover.d_boundary - cover.d_boundary.min())
    return key


def spanning_tree(cover: Cover, weights: FloatArray) -> IntArray:
    """Dual-edge ids of the minimum spanning forest for positive ``weights``."""
    if cover.n_edges == 0:
        return np.zeros(0, dtype=np.int64)
    T = minimum_spanning_tree(dual_matrix(cover, weights)).tocoo()
    # csgraph keeps the (row < col) orientation of the input; a node has at
    # most one j-merge (to node + 1) and one i-merge, so (row, col) -> edge id
    # is two table look-ups.
    row, col = T.row, T.col
    j_of = np.full(cover.n_nodes, -1, dtype=np.int64)
    i_of = np.full(cover.n_nodes, -1, dtype=np.int64)
    j_of[cover.a[: cover.n_j]] = np.arange(cover.n_j)
    i_of[cover.a[cover.n_j :]] = np.arange(cover.n_j, cover.n_edges)
    jj = j_of[row]
    is_j = (jj >= 0) & (col == row + 1)
    return np.where(is_j, jj, i_of[row])


def random_spanning_tree(cover: Cover, rng: np.random.Generator) -> IntArray:
    """A random spanning forest of the dual graph (MST of random weights)."""
    return spanning_tree(cover, rng.random(cover.n_edges) + 1.0)


# ------------------------------------------------------------------ the merge
@dataclass
class CoverMergeResult:
    """Pieces of the merged cycle(s) and the bookkeeping of the construction.

    ``pieces[k]`` lists original flat vertex ids (``i * n_eta + j``) in path
    order; consecutive vertices are grid neighbours. ``closed[k]`` is True
    when the piece came from a cycle of real vertices only (its last and first
    vertices are neighbours too). Lengths are in the units of the weights;
    ``cycle_length == circuit_length + merge_cost`` up to rounding, where
    edges at virtual vertices count 0. ``length`` is the sum over the pieces
    (without the edges the opening removed).
    """

    pieces: list[IntArray]
    closed: BoolArray
    cycle_length: float
    circuit_length: float
    merge_cost: float
    length: float
    tree: IntArray
    n_components: int
    phase: tuple[int, int]
    boundary_edges: int
    info: dict = field(default_factory=dict)

    @property
    def n_pieces(self) -> int:
        return len(self.pieces)


def merged_successors(cover: Cover, tree: IntArray) -> tuple[IntArray, FloatArray]:
    """Successor array and out-edge weights after the merges of ``tree``.

    All merges are applied at once: see the module notes.
    """
    succ = cover.succ0.copy()
    ew = cover.w0.copy()
    succ[cover.p[tree]] = cover.s[tree]
    succ[cover.r[tree]] = cover.q[tree]
    ew[cover.p[tree]] = cover.w_ps[tree]
    ew[cover.r[tree]] = cover.w_rq[tree]
    return succ, ew


def tree_turns(cover: Cover, tree: IntArray, sides: tuple[IntArray, IntArray] | None = None) -> int:
    """Number of 90-degree turns at real vertices of the merged cycle.

    At a vertex the cycle runs straight exactly when one, and only one, of its
    two block sides was merged: merging a side replaces that side by an edge
    that continues the other side in a straight line.
    """
    side_i, side_j = cover.sides() if sides is None else sides
    in_tree = np.zeros(cover.n_edges + 1, bool)  # last slot: "no merge" (-1)
    in_tree[tree] = True
    present = (cover.succ0 >= 0) & cover.real
    return int(np.count_nonzero(in_tree[side_i[present]] == in_tree[side_j[present]]))


def turn_penalty(cover: Cover, tree: IntArray, sides: tuple[IntArray, IntArray] | None = None) -> FloatArray:
    """Turns each merge would create minus those it would remove, given ``tree``.

    For dual edge k at each of its 4 vertices: +1 if the vertex's other side
    is merged in ``tree`` (the merge would bend a straight run), -1 if not (it
    would straighten a corner). Virtual vertices do not count.
    """
    side_i, side_j = cover.sides() if sides is None else sides
    in_tree = np.zeros(cover.n_edges + 1, bool)
    in_tree[tree] = True
    pen = np.zeros(cover.n_edges)
    is_j = np.arange(cover.n_edges) < cover.n_j
    for v in (cover.p, cover.q, cover.r, cover.s):
        other = np.where(is_j, side_i[v], side_j[v])
        pen += np.where(cover.real[v], 2.0 * in_tree[other] - 1.0, 0.0)
    return pen


def _result(
    cover: Cover, tree: IntArray, pieces: Sequence[IntArray], closed: BoolArray, ew: FloatArray, length: float, n_components: int
) -> CoverMergeResult:
    """The one place a :class:`CoverMergeResult` is built, so every exit of
    :func:`merge` reports the totals the same way (``pieces`` in padded ids)."""
    return CoverMergeResult(
        pieces=[cover.to_original(pc) for pc in pieces],
        closed=np.asarray(closed, bool),
        cycle_length=float(ew.sum()),
        circuit_length=cover.circuit_length,
        merge_cost=float(cover.cost[tree].sum()),
        length=length,
        tree=tree,
        n_components=int(n_components),
        phase=cover.offset,
        boundary_edges=int(cover.circuit_boundary + cover.d_boundary[tree].sum()),
    )


def _virtual_cuts(cover: Cover, succ: IntArray) -> tuple[IntArray | None, BoolArray]:
    """Vertices on a cycle (None: all of them) and the edges to cut because
    they touch a virtual vertex: those edges are not machined."""
    cut = np.zeros(len(succ), bool)
    if cover.all_real:
        return None, cut
    present = np.flatnonzero(succ >= 0)
    cut[present] = ~cover.real[present] | ~cover.real[succ[present]]
    return present, cut


def _cycle_labels(cover: Cover, tree: IntArray, n: int) -> tuple[int, IntArray | None]:
    """Number of merged cycles and each vertex's cycle (None: one cycle, -1: no cycle).

    The cycles are the components of the dual forest, which is far smaller
    than the successor graph.
    """
    if len(tree) == cover.n_nodes - 1:
        return 1, None
    n_comp, node_label = connected_components(
        sp.csr_matrix((np.ones(len(tree)), (cover.a[tree], cover.b[tree])), shape=(cover.n_nodes,) * 2),
        directed=False,
    )
    I, J = np.divmod(np.arange(n), cover.M)
    bn = cover.block_node[(I // 2) * (cover.M // 2) + (J // 2)]
    return n_comp, np.where(bn >= 0, node_label[np.maximum(bn, 0)], -1)


def _closed_cycles(cut: BoolArray, vlabel: IntArray | None, n_comp: int) -> tuple[BoolArray, IntArray]:
    """Per cycle: True when no edge of it was cut (it still has to be opened);
    and the cycle label per vertex."""
    if vlabel is None:
        return np.array([not cut.any()]), np.zeros(len(cut), dtype=np.int64)
    ok = vlabel >= 0
    return np.bincount(vlabel[ok], weights=cut[ok], minlength=n_comp) == 0, vlabel


def _start_vertex(cover: Cover, succ: IntArray, start: int | None) -> int | None:
    """Padded id of ``start``, checked before any work depends on it."""
    if start is None:
        return None
    start_pad = int(cover.to_padded(np.array([start]))[0])
    if not (0 <= start_pad < len(succ)) or succ[start_pad] < 0 or not cover.real[start_pad]:
        raise ValueError(f"start vertex {start} is not an active vertex")
    return start_pad


def _openings(
    succ: IntArray,
    ew: FloatArray,
    vlabel: IntArray | None,
    closed_label: BoolArray,
    lab_of: IntArray,
    start_pad: int | None,
) -> IntArray:
    """The edge (tail vertex) at which each closed cycle is opened: its
    longest, or with ``start_pad`` the longer edge at the start."""
    openings: dict[int, int] = {}
    if vlabel is None:
        openings[0] = int(np.argmax(ew))
    else:
        in_closed = np.flatnonzero((vlabel >= 0) & closed_label[np.maximum(vlabel, 0)])
        lab = vlabel[in_closed]
        order = np.lexsort((ew[in_closed], lab))
        last = np.r_[np.flatnonzero(np.diff(lab[order])), len(order) - 1]
        openings = {int(lab[order[k]]): int(in_closed[order[k]]) for k in last}
    if start_pad is not None and closed_label[lab_of[start_pad]]:
        pred = int(np.flatnonzero(succ == start_pad)[0])
        # Cut the longer edge at the start; the piece is turned to begin there by the caller.
        openings[int(lab_of[start_pad])] = pred if ew[pred] >= ew[start_pad] else start_pad
    return np.fromiter(openings.values(), dtype=np.int64)


def _walk_cycle(succ: IntArray, cut: BoolArray, start_pad: int | None) -> tuple[IntArray, int]:
    """The piece of a single cycle through every vertex, and its opening.

    A depth-first traversal from the vertex after the opening walks the whole
    cycle and stops at the opening (the edge back leads to a visited vertex),
    in scipy's C code instead of a Python loop.
    """
    opening = int(np.flatnonzero(cut)[0])
    head = int(succ[opening])
    n = len(succ)
    ring = sp.csr_matrix((np.ones(n), succ, np.arange(n + 1, dtype=succ.dtype)), shape=(n, n))
    piece = depth_first_order(ring, head, directed=True, return_predecessors=False).astype(np.int64)
    if start_pad is not None and piece[-1] == start_pad:
        piece = piece[::-1]
    return piece, opening


def _cut_paths(succ: IntArray, cut: BoolArray, present: IntArray | None, real: BoolArray) -> tuple[list[IntArray], IntArray]:
    """Pieces of the cut cycles on real vertices, and the tails of their edges.

    Path graph: v -> succ[v] unless cut; heads have a cut incoming edge.
    """
    is_head = np.zeros(len(succ), bool)
    if present is None:
        src = np.flatnonzero(~cut)
        is_head[succ[cut]] = True
    else:
        real_present = present[real[present]]
        src = real_present[~cut[real_present]]
        is_head[real_present] = True
        is_head[succ[src]] = False
    return _read_paths(len(succ), src, succ[src], np.flatnonzero(is_head)), src


def merge(
    cover: Cover,
    tree: IntArray,
    *,
    start: int | None = None,
    open_at: str = "longest",
) -> CoverMergeResult:
    """Merge the circuits along ``tree`` and cut the cycles into paths.

    Cycles are cut at every edge that touches a virtual vertex; a cycle of
    real vertices only is opened at its longest edge, or (``open_at="start"``)
    next to the original vertex ``start`` so that its piece begins there.
    """
    tree = np.asarray(tree, dtype=np.int64)
    if cover.n_nodes == 0:
        return _result(cover, tree, [], np.zeros(0, bool), np.zeros(0), 0.0, 0)
    succ, ew = merged_successors(cover, tree)
    present, cut = _virtual_cuts(cover, succ)
    n_comp, vlabel = _cycle_labels(cover, tree, len(succ))
    closed_label, lab_of = _closed_cycles(cut, vlabel, n_comp)
    start_pad = _start_vertex(cover, succ, start)
    if closed_label.any():
        cut[_openings(succ, ew, vlabel, closed_label, lab_of, start_pad if open_at == "start" else None)] = True

    if present is None and vlabel is None:
        piece, opening = _walk_cycle(succ, cut, start_pad)
        return _result(cover, tree, [piece], np.ones(1, bool), ew, float(ew.sum() - ew[opening]), 1)

    pieces, src = _cut_paths(succ, cut, present, cover.real)
    closed_piece = closed_label[lab_of[np.array([pc[0] for pc in pieces], dtype=np.int64)]]
    if start_pad is not None:  # a piece that ends at the start is walked the other way
        for k, piece in enumerate(pieces):
            if piece[-1] == start_pad and piece[0] != start_pad:
                pieces[k] = piece[::-1]
    return _result(cover, tree, pieces, closed_piece, ew, float(ew[src].sum()), n_comp)


def _read_paths(n: int, src: IntArray, dst: IntArray, heads: IntArray) -> list[IntArray]:
    """Vertex order of disjoint directed paths src -> dst starting at ``heads``.

    ``src`` must be increasing (each vertex has at most one successor). One
    depth-first traversal in scipy's C code lists the paths: from the head
    itself when there is one path, else from a super-source linked to every
    head, which visits the paths one after the other.
    """
    if len(heads) == 0:
        return []
    one = len(heads) == 1
    size = n if one else n + 1
    has_next = np.zeros(size, bool)
    has_next[src] = True
    indptr = np.empty(size + 1, dtype=dst.dtype)  # csgraph works in 32 bits where it can
    indptr[0] = 0
    np.cumsum(has_next, out=indptr[1:])
    if one:
        indices = dst
    else:
        indptr[-1] += len(heads)  # the super-source's row, last
        indices = np.concatenate([dst, heads.astype(dst.dtype)])
    graph = sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(size, size))
    if one:
        return [depth_first_order(graph, int(heads[0]), directed=True, return_predecessors=False).astype(np.int64)]
    visit = depth_first_order(graph, n, directed=True, return_predecessors=False)[1:].astype(np.int64)
    is_head = np.zeros(n, bool)
    is_head[heads] = True
    return np.split(visit, np.flatnonzero(is_head[visit])[1:])


# ------------------------------------------------------------------ front end
def cover_and_merge(
    mask: BoolArray,
    w_xi: FloatArray,
    w_eta: FloatArray,
    *,
    start: int | None = None,
    open_at: str = "longest",
    turn_cost: float = 0.0,
    phase: tuple[int, int] | str = "auto",
    cost_xi: FloatArray | None = None,
    cost_eta: FloatArray | None = None,
    max_iterations: int = 4,
) -> CoverMergeResult:
    """Hamiltonian path(s) through the active vertices by cover-and-merge.

    Parameters
    ----------
    mask : (n_xi, n_eta) bool
        Active vertices (cells to machine).
    w_xi, w_eta : arrays
        Edge lengths along xi ``(n_xi - 1, n_eta)`` and eta ``(n_xi, n_eta - 1)``.
    start : int, optional
        Original flat vertex id ``i * n_eta + j`` where the path should begin.
    open_at : {"longest", "start"}
        Where a closed cycle is opened.
    turn_cost : float
        Cost of one 90-degree turn in weight units (0: the paper's merge cost).
        The turns of a merged cycle are a pairwise function of the merges
        (:func:`tree_turns`), so no fixed edge weight captures them; with
        ``turn_cost > 0`` the tree minimising ``length + turn_cost * turns``
        (after the piece count) is searched heuristically: from three starts
        (the plain MST, and MSTs with a bias of ``4 * turn_cost`` against
        j-merges or against i-merges, which seed straight strips) a few
        fixed-point rounds add to every merge cost ``turn_cost`` times the
        turns the merge creates minus those it removes given the current tree
        (:func:`turn_penalty`) and recompute the MST; the best tree seen wins.
    max_iterations : int
        Fixed-point rounds per start.
    phase : (0 | 1, 0 | 1) or "auto"
        Block partition shift; "auto" uses (0, 0) for an all-active mask and
        otherwise tries all four and keeps the fewest pieces, then the
        shortest.
    cost_xi, cost_eta : arrays, optional
        Weights used to *choose* the merges, when they differ from the
        lengths (e.g. direction-weighted for the adaptive SFC). The reported
        lengths then are in these weights too; measure the true length of the
        pieces with :func:`piece_length`.
    """
    mask = np.asarray(mask, dtype=bool)
    cx = w_xi if cost_xi is None else cost_xi
    ce = w_eta if cost_eta is None else cost_eta
    if phase == "auto":
        phases: Sequence[tuple[int, int]] = [(0, 0)] if mask.all() else [(0, 0), (1, 0), (0, 1), (1, 1)]
    else:
        phases = [tuple(int(x) for x in phase)]  # type: ignore[misc]
    best: CoverMergeResult | None = None
    for ph in phases:
        cover = build_cover(mask, cx, ce, ph)
        result = _best_tree(cover, start=start, open_at=open_at, turn_cost=turn_cost, max_iterations=max_iterations)
        if best is None or (result.n_pieces, result.length) < (best.n_pieces, best.length):
            best = result
    assert best is not None
    best.info["phases_tried"] = len(phases)
    return best


def _best_tree(cover: Cover, *, start, open_at, turn_cost, max_iterations) -> CoverMergeResult:
    tree = spanning_tree(cover, tree_key(cover))
    if turn_cost <= 0 or cover.n_edges == 0:
        return merge(cover, tree, start=start, open_at=open_at)

    sides = cover.sides()

    def objective(t: IntArray) -> tuple[int, float]:
        boundary = int(cover.circuit_boundary + cover.d_boundary[t].sum())
        return boundary, float(cover.cost[t].sum()) + turn_cost * tree_turns(cover, t, sides)

    turns0 = tree_turns(cover, tree, sides)
    best_tree, best_obj, best_seed = tree, objective(tree), "plain"
    # Three starts: no bias, and a bias of 4 turns (what a merge across two
    # straight runs costs) against one merge family, which seeds the straight
    # two-row strips of a boustrophedon; each is improved by fixed-point rounds.
    is_j = np.arange(cover.n_edges) < cover.n_j
    seeds = {"plain": np.zeros(cover.n_edges), "along_j": 4.0 * turn_cost * ~is_j, "along_i": 4.0 * turn_cost * is_j}
    rounds = 0
    for name, bias in seeds.items():
        tree = spanning_tree(cover, tree_key(cover, bias))
        for _ in range(max_iterations + 1):
            obj = objective(tree)
            if obj < best_obj:
                best_tree, best_obj, best_seed = tree, obj, name
            new = spanning_tree(cover, tree_key(cover, bias + turn_cost * turn_penalty(cover, tree, sides)))
            rounds += 1
            if np.array_equal(np.sort(new), np.sort(tree)):
                break
            tree = new
    result = merge(cover, best_tree, start=start, open_at=open_at)
    result.info.update(
        {
            "turns_plain_mst": turns0,
            "turns": tree_turns(cover, best_tree, sides),
            "kinematic_rounds": rounds,
            "kinematic_seed": best_seed,
        }
    )
    return result


def piece_length(pieces: Sequence[IntArray], shape: tuple[int, int], w_xi: FloatArray, w_eta: FloatArray) -> float:
    """Sum of the edge weights along every piece (original flat vertex ids)."""
    n, m = shape
    total = 0.0
    w_xi = np.asarray(w_xi, float).reshape(max(n - 1, 0), m)
    w_eta = np.asarray(w_eta, float).reshape(n, max(m - 1, 0))
    for piece in pieces:
        if len(piece) < 2:
            continue
        i, j = np.divmod(np.asarray(piece), m)
        di = np.diff(i)
        a_i, a_j = i[:-1], j[:-1]
        along_i = di != 0
        total += float(w_xi[np.minimum(a_i, i[1:])[along_i], a_j[along_i]].sum())
        total += float(w_eta[a_i[~along_i], np.minimum(a_j, j[1:])[~along_i]].sum())
    return total
