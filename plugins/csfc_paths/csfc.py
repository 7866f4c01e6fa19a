"""The ``csfc`` strategy: curvilinear space-filling curve (Makhanov 2009, section 3).

Every active cell of the grid becomes a vertex at its centre (the mean of the
cell's four corner parameters); the vertex is a CC point ``S(centre)`` and
the weight of an edge between neighbouring cells is the 3-D distance
between their CC points. Cover-and-merge (:mod:`.cover_merge`) with a
minimum spanning tree of the dual graph of 2x2 circuits gives the shortest
Hamiltonian cycle that construction can make; it is opened into a path at
its longest edge or next to a requested start. Where holes or a mask that is
not aligned with the 2x2 blocks make one path impossible, the fewest pieces
are produced and joined by retract/rapid/plunge moves (``info["pieces"]``).

Kinematic weight (beyond the paper)
-----------------------------------
A merge also pays for the direction changes it creates: one 90-degree turn
costs ``kinematic_weight = k`` times the mean edge length (``k = 0`` is the
paper's pure length cost). The CC length is the paper's measure, but the
machine travels the tool tip's: the tool turns on the spot about its contact
point (``csfc_core.stages.spot_turns``), so a quarter turn adds the tip's
quarter circle round the surface normal while the CC point stands still. By
default a turn costs exactly that, measured from the strip model's poses at
the cells (:func:`quarter_turn_travel`): about ``r pi / 2`` for a flat end,
next to nothing for a ball end, whose centre lies on the normal. The merge
cost is then the tip's feed length (docs/algorithms.md#turn-cost has the
figures). Whether a
vertex of the merged cycle is a turn depends on both of its block sides
(straight exactly when one of the two was merged), so the penalty is not a
fixed edge weight. The tree minimising length + turn cost is searched from
three starts (the plain MST and two MSTs biased towards one merge family,
which seed straight two-row strips), each improved by rounds of "penalise
each merge by the turns it creates minus those it removes, given the
current tree, and recompute the MST"; the best tree seen is kept
(:func:`.cover_merge.cover_and_merge`). On the paper's Example 1 this cuts
the turns of the iso-parametric 60 x 60 CSFC to about a fifth at the same
length (measured: docs/algorithms.md#turn-cost), because its flat parts have
many equally short trees. Rotary-axis
travel is not in this cost yet (the path is planned before orientation).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import PathRequest, PathStrategy
from csfc_core.contracts.model import Toolpath
from csfc_core.contracts.schema import BOOLEAN, NUMBER, POINT2, STRING, Option, Schema

from ._common import (
    Chain,
    assemble,
    cell_cc_points,
    cell_steps_on_surface,
    neighbour_distances,
    order_pieces,
    read_options,
    require_active,
)
from .cover_merge import cover_and_merge, piece_length
from .linking import SAFE_HEIGHT


def _closed(cells: np.ndarray) -> np.ndarray:
    """Append the first cell when a piece's ends are grid neighbours (it was a cycle)."""
    if len(cells) > 2 and np.abs(cells[0] - cells[-1]).sum() == 1:
        return np.vstack([cells, cells[:1]])
    return cells


def _check_start(table: dict[str, Any]) -> None:
    if table.get("open_at") == "start" and table.get("start") is None:
        raise InputError("open_at = 'start' needs start = [u, v]", field="open_at")


COVER_MERGE_OPTIONS = [
    Option("start", POINT2, "Parameters [u, v] where the path should begin (the nearest active cell is used).", default=None),
    Option(
        "open_at",
        STRING,
        "Where the Hamiltonian cycle is opened into a path: at its longest edge, or next to `start`.",
        default="longest",
        choices=("longest", "start"),
    ),
    Option(
        "close_cycle",
        BOOLEAN,
        "Also cut the edge where the Hamiltonian cycle was opened (the path ends where it began), so the strip "
        "between the two ends is not left uncut; false gives the paper's open path.",
        default=True,
    ),
    Option(
        "kinematic_weight",
        NUMBER,
        "Cost of one 90-degree turn of the path, in mean grid steps, added to the merge cost "
        "(default: what the tool tip travels on a quarter turn on the spot, from the strip model's "
        "poses; 0: the paper's pure length cost).",
        default=None,
        ge=0,
    ),
    SAFE_HEIGHT,
]


class CsfcStrategy(PathStrategy):
    """The paper's CSFC: merge costs from 3-D distances between CC points.

    Subclasses may choose other merge weights (:meth:`merge_weights`).
    """

    name: ClassVar[str] = "csfc"
    description: ClassVar[str] = (
        "Curvilinear space-filling curve: cover-and-merge Hamiltonian path through the cell centres (Makhanov 2009, section 3)."
    )
    options: ClassVar[Schema] = Schema(COVER_MERGE_OPTIONS, check=_check_start)

    def merge_weights(self, request: PathRequest, uv, P, w_xi, w_eta, opts) -> tuple[Any, Any, dict[str, Any]]:
        """Weights that decide the merges (default: the 3-D lengths themselves)."""
        return w_xi, w_eta, {}

    def plan(self, request: PathRequest) -> Toolpath:
        opts = read_options(self.options, request)
        active = require_active(request.grid, request.source)
        request.progress(0, 3, f"{self.name}: CC points")
        uv, P = cell_cc_points(request)
        w_xi, w_eta = neighbour_distances(P)
        cost_xi, cost_eta, extra = self.merge_weights(request, uv, P, w_xi, w_eta, opts)
        both = np.concatenate([cost_xi[active[:-1] & active[1:]], cost_eta[active[:, :-1] & active[:, 1:]]])
        mean_step = float(both.mean()) if both.size else 0.0
        weight = opts["kinematic_weight"]
        turn_cost = weight * mean_step if weight is not None else quarter_turn_travel(request, uv, active)
        start = None
        if opts["start"] is not None:
            d2 = ((uv - np.asarray(opts["start"])) ** 2).sum(axis=-1)
            start = int(np.argmin(np.where(active, d2, np.inf)))
        request.progress(1, 3, f"{self.name}: cover and merge")
        result = cover_and_merge(
            active,
            w_xi,
            w_eta,
            start=start,
            open_at=opts["open_at"],
            turn_cost=turn_cost,
            cost_xi=None if cost_xi is w_xi else cost_xi,
            cost_eta=None if cost_eta is w_eta else cost_eta,
        )
        request.progress(2, 3, f"{self.name}: linking")
        n, m = active.shape
        ij = [np.column_stack(np.divmod(pc, m)) for pc in result.pieces]
        first = np.array([P[c[0, 0], c[0, 1]] for c in ij])
        last = np.array([P[c[-1, 0], c[-1, 1]] for c in ij])
        start_point = P[divmod(start, m)] if start is not None else None
        ordered = [ij[k][::-1] if rev else ij[k] for k, rev in order_pieces(first, last, start_point)]
        if opts["close_cycle"]:
            ordered = [_closed(c) for c in ordered]
        chains = _join_adjacent(active, ordered, uv)
        weighted = cost_xi is not w_xi
        info: dict[str, Any] = {
            "cover_pieces": result.n_pieces,
            "components": result.n_components,
            "block_phase": list(result.phase),
            "cc_path_length_mm": piece_length([c[:, 0] * m + c[:, 1] for c in ordered], (n, m), w_xi, w_eta),
            "closed_cycles": int(sum(len(c) > 2 and np.array_equal(c[0], c[-1]) for c in ordered)),
            "turns_grid": int(sum(_grid_turns(c) for c in ordered)),
            "kinematic_weight": turn_cost / mean_step if mean_step > 0 else 0.0,
            "turn_cost_mm": turn_cost,
        }
        key = "weighted_" if weighted else ""
        info.update(
            {
                f"{key}cycle_length": result.cycle_length,
                f"{key}circuit_length": result.circuit_length,
                f"{key}merge_cost": result.merge_cost,
            }
        )
        # The cover-and-merge bookkeeping; "turns_model" is the turn count the merge cost saw.
        info.update({("turns_model" if k == "turns" else k): v for k, v in result.info.items()})
        info.update(extra)
        info.update(centre_spacing(request, uv, active))
        request.progress(3, 3, f"{self.name}: done")
        return assemble(request, chains, strategy=self.name, safe_height=opts["safe_height"], info=info)


#: Cells sampled for :func:`quarter_turn_travel` (evenly along the active cells, in order).
TURN_SAMPLES = 1024


def quarter_turn_travel(request: PathRequest, uv: np.ndarray, active: np.ndarray) -> float:
    """What the tool tip travels (mm) while the tool turns a quarter turn on the spot about its
    contact point: ``rho pi / 2``, with ``rho`` the tip's distance from the surface normal through
    the CC point in the strip model's pose (feed along the first grid family), averaged over up
    to :data:`TURN_SAMPLES` active cells. A flat end's tip, the centre of its bottom, is
    ``r cos(lead)`` from the normal; a ball end's centre is on it, so its tip swings only
    ``r sin(lead)`` out.

    >>> from types import SimpleNamespace
    >>> from csfc_core.contracts.geometry import Derivatives
    >>> class Plane:
    ...     def derivatives(self, u, v, order=1):
    ...         u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
    ...         one, zero = np.ones(u.shape + (1,)), np.zeros(u.shape + (1,))
    ...         return Derivatives(S=np.stack([u, v, 0 * u], -1), Su=one * [1.0, 0, 0], Sv=one * [0, 1.0, 0])
    >>> class TrailingTip:  # a tip 3 mm behind the contact point, 1 mm up the normal
    ...     def pose(self, u, v, feed):
    ...         S = np.stack([u, v, 0 * u], -1)
    ...         return S - 3.0 * feed + [0, 0, 1.0], None, None, None
    >>> uv = np.stack(np.meshgrid([0.5, 1.5], [0.5, 1.5], indexing="ij"), -1)
    >>> request = SimpleNamespace(surface=Plane(), strip=TrailingTip())
    >>> round(quarter_turn_travel(request, uv, np.ones((2, 2), bool)), 6)  # 3 pi / 2
    4.712389
    """
    cells = np.flatnonzero(active.ravel())
    if cells.size == 0:
        return 0.0
    pick = cells[np.unique(np.linspace(0, cells.size - 1, min(TURN_SAMPLES, cells.size)).round().astype(int))]
    u, v = uv[..., 0].ravel()[pick], uv[..., 1].ravel()[pick]
    d = request.surface.derivatives(u, v, order=1)
    normal = np.cross(d.Su, d.Sv)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    feed = d.Su / np.linalg.norm(d.Su, axis=-1, keepdims=True)
    tips = np.asarray(request.strip.pose(u, v, feed)[0], float)
    offset = tips - d.S
    radial = offset - np.einsum("ij,ij->i", offset, normal)[:, None] * normal
    rho = np.linalg.norm(radial, axis=-1)
    rho = rho[np.isfinite(rho)]
    return float(rho.mean() * np.pi / 2) if rho.size else 0.0


def centre_spacing(request: PathRequest, uv: np.ndarray, active: np.ndarray) -> dict[str, Any]:
    """The scallop constraint ``W <= T`` between neighbouring active cell *centres*.

    A grid checks it between its nodes (the tracks of a zigzag); the tracks of a cover-and-merge
    path run through the cell centres, a grid shifted by half a cell, where T differs: on the
    30 x 30 mm bump of the tests the centre pair astride the top is 1.016 T while every node pair
    is at most 0.954 T, and the verified scallop there is 1.18 h. Reported as
    ``cc_worst_ratio`` and ``cc_violating_pairs`` (pairs without a strip are skipped).
    """
    worst, violating = 0.0, 0
    for a, b, both in ((uv[:-1], uv[1:], active[:-1] & active[1:]), (uv[:, :-1], uv[:, 1:], active[:, :-1] & active[:, 1:])):
        if not both.any():
            continue
        A, B = a[both], b[both]
        W = np.asarray(request.strip.chord(A, B), float)
        T = np.asarray(request.strip.spacing_limit(A, B), float)
        ok = np.isfinite(T) & (T > 0)
        if not ok.any():
            continue
        ratio = W[ok] / T[ok]
        worst = max(worst, float(ratio.max()))
        violating += int(np.count_nonzero(ratio > 1 + 1e-12))
    return {"cc_worst_ratio": worst, "cc_violating_pairs": violating}


def _grid_turns(ij: np.ndarray) -> int:
    """90-degree turns in index space along one piece."""
    if len(ij) < 3:
        return 0
    d = np.diff(ij, axis=0)
    return int(np.count_nonzero(np.any(d[1:] != d[:-1], axis=1)))


def _join_adjacent(active: np.ndarray, pieces: list[np.ndarray], uv: np.ndarray) -> list[Chain]:
    """Chains of pieces; consecutive pieces whose ends are neighbours stay on the surface."""
    chains: list[Chain] = []
    current: list[np.ndarray] = []
    for piece in pieces:
        if current:
            ok = cell_steps_on_surface(active, current[-1][-1:], piece[:1])[0]
            if not ok:
                chains.append(_chain(current, uv))
                current = []
        current.append(piece)
    if current:
        chains.append(_chain(current, uv))
    return chains


def _chain(pieces: list[np.ndarray], uv: np.ndarray) -> Chain:
    ij = np.vstack(pieces)
    return Chain(uv=uv[ij[:, 0], ij[:, 1]], cells=ij)
