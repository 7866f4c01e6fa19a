"""The scallop constraint on a grid, the artificial derivatives and track insertion.

Node pairs: a *xi-pair* joins nodes ``(i, j)`` and ``(i+1, j)``, an *eta-pair*
``(i, j)`` and ``(i, j+1)``. For every pair ``W`` is the 3-D chord between
the two CC points and ``T`` the strip width at the chord's midpoint for the
feed across it (``strip.spacing_limit``), i.e. the widest allowed distance
between the two tracks through the nodes. The constraint is ``W <= T``.

A pair is *active* when one of its two cells is active (cells masked out
around holes or outside the region do not count). ``families`` says which
pairs are constrained: ``"both"`` for a space-filling curve, ``"xi"`` for
tracks along eta (neighbouring tracks are xi-neighbours), ``"eta"`` for
tracks along xi.

Artificial derivatives (docs/algorithms.md#artificial-derivatives): ``f_u`` grows by ``lambda_plus``
at nodes whose xi-neighbours are too far apart (``s_u > 0``) and shrinks by
``lambda_minus`` elsewhere, clamped at 0; the same for ``f_v`` with the
eta-neighbours.

Track insertion, Eqs. (2)–(3): the excess ``W - T`` summed along a grid line,
divided by the widest strip, is the number of lines that must cross it; the
worst line decides, scaled by the rate of release ``alpha_rel``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import map_coordinates

FloatArray = NDArray[np.float64]

FAMILIES = ("both", "xi", "eta")


def active_pairs(active_cells: NDArray[np.bool_]) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Active xi-pairs (nx-1, ny) and eta-pairs (nx, ny-1) from the cell mask."""
    nc, mc = active_cells.shape
    xi = np.zeros((nc, mc + 1), bool)
    xi[:, :-1] |= active_cells
    xi[:, 1:] |= active_cells
    eta = np.zeros((nc + 1, mc), bool)
    eta[:-1, :] |= active_cells
    eta[1:, :] |= active_cells
    return xi, eta


@dataclass
class PairField:
    """``W`` and ``T`` on the pairs of one family; NaN on pairs not evaluated."""

    W: FloatArray
    T: FloatArray
    active: NDArray[np.bool_]
    a: FloatArray  # (u, v) of the first node of every pair
    b: FloatArray  # (u, v) of the second node

    @property
    def excess(self) -> FloatArray:
        """``W - T`` (NaN on inactive pairs)."""
        return self.W - self.T

    @property
    def ratio(self) -> FloatArray:
        return self.W / self.T

    def violated(self) -> NDArray[np.bool_]:
        with np.errstate(invalid="ignore"):
            return self.active & (self.W > self.T)


def evaluate_pairs(uv_a: FloatArray, uv_b: FloatArray, active: NDArray[np.bool_], strip) -> PairField:
    """``W`` and ``T`` of the active pairs (one vectorised strip call)."""
    W = np.full(active.shape, np.nan)
    T = np.full(active.shape, np.nan)
    if np.any(active):
        a, b = uv_a[active], uv_b[active]
        W[active] = np.asarray(strip.chord(a, b), float)
        T[active] = np.asarray(strip.spacing_limit(a, b), float)
        no_strip = ~np.isfinite(T[active])
        if np.any(no_strip):
            # No width where no gouge-free pose exists: say where, and which tool fits, not a NaN later.
            mid = 0.5 * (a[no_strip] + b[no_strip])
            strip.check_gouge_free(mid[:, 0], mid[:, 1])
    return PairField(W, T, active, uv_a, uv_b)


def grid_pairs(uv: FloatArray, active_cells: NDArray[np.bool_], strip, families: str = "both") -> tuple[PairField, PairField]:
    """Pair fields (xi, eta) of a node array ``uv`` (nx, ny, 2) in parameters.

    A family that ``families`` leaves unconstrained gets no active pairs.
    """
    if families not in FAMILIES:
        raise ValueError(f"families must be one of {FAMILIES}, got {families!r}")
    act_xi, act_eta = active_pairs(active_cells)
    if families == "eta":
        act_xi = np.zeros_like(act_xi)
    if families == "xi":
        act_eta = np.zeros_like(act_eta)
    xi, eta = _evaluate_families([(uv[:-1, :], uv[1:, :], act_xi), (uv[:, :-1], uv[:, 1:], act_eta)], strip)
    return xi, eta


def _evaluate_families(families, strip) -> list[PairField]:
    """:func:`evaluate_pairs` of several pair families with one strip call for all of them: an
    adaptation step evaluates both families of every grid, and a strip call has a fixed cost
    of its own (several ms) beside its cost per pair."""
    picked = [(uv_a[active], uv_b[active]) for uv_a, uv_b, active in families]
    a = np.concatenate([x for x, _ in picked]) if picked else np.empty((0, 2))
    b = np.concatenate([y for _, y in picked]) if picked else np.empty((0, 2))
    # Broadcast as evaluate_pairs' assignment does (a strip model may answer with one number).
    W_all = np.broadcast_to(np.asarray(strip.chord(a, b), float), (len(a),)) if len(a) else np.empty(0)
    T_all = np.broadcast_to(np.asarray(strip.spacing_limit(a, b), float), (len(a),)) if len(a) else np.empty(0)
    out, start = [], 0
    for (uv_a, uv_b, active), (fa, fb) in zip(families, picked):
        W = np.full(active.shape, np.nan)
        T = np.full(active.shape, np.nan)
        stop = start + len(fa)
        W[active], T[active] = W_all[start:stop], T_all[start:stop]
        no_strip = ~np.isfinite(T_all[start:stop])
        if np.any(no_strip):
            # As evaluate_pairs: say where, and which tool fits, family by family.
            mid = 0.5 * (fa[no_strip] + fb[no_strip])
            strip.check_gouge_free(mid[:, 0], mid[:, 1])
        out.append(PairField(W, T, active, uv_a, uv_b))
        start = stop
    return out


def node_excess(xi: PairField, eta: PairField, shape: tuple[int, int]) -> tuple[FloatArray, FloatArray]:
    """``s_u(n)`` and ``s_v(n)``: the largest ``W - T`` over each node's xi- and
    eta-neighbours (``-inf`` where a node has no active pair of that family)."""
    ex = np.where(xi.active, xi.excess, -np.inf)
    ee = np.where(eta.active, eta.excess, -np.inf)
    s_u = np.full(shape, -np.inf)
    s_v = np.full(shape, -np.inf)
    s_u[:-1, :] = np.maximum(s_u[:-1, :], ex)
    s_u[1:, :] = np.maximum(s_u[1:, :], ex)
    s_v[:, :-1] = np.maximum(s_v[:, :-1], ee)
    s_v[:, 1:] = np.maximum(s_v[:, 1:], ee)
    return s_u, s_v


def update_control(
    f_u: FloatArray, f_v: FloatArray, s_u: FloatArray, s_v: FloatArray, lambda_plus: float, lambda_minus: float
) -> tuple[FloatArray, FloatArray]:
    """One step of the artificial derivatives (§2.2), clamped at 0.

    Examples
    --------
    >>> import numpy as np
    >>> f_u, f_v = update_control(np.array([0.0, 0.5]), np.array([0.0, 0.0]),
    ...                           np.array([1.0, -1.0]), np.array([-1.0, -1.0]), 0.2, 0.02)
    >>> f_u.tolist(), f_v.tolist()
    ([0.2, 0.48], [0.0, 0.0])
    """
    f_u = np.maximum(0.0, np.where(s_u > 0, f_u + lambda_plus, f_u - lambda_minus))
    f_v = np.maximum(0.0, np.where(s_v > 0, f_v + lambda_plus, f_v - lambda_minus))
    return f_u, f_v


def lines_to_add(field: PairField, along_axis: int, divisor: float, *, positive: bool = False) -> int:
    """Eqs. (2)–(3): lines that must cross the worst grid line of one family.

    ``along_axis`` is the axis of the pair array that runs along one grid
    line: 0 for xi-pairs (a line of constant ``j``; the result adds nodes
    along xi), 1 for eta-pairs (adds nodes along eta). The paper labels
    Eq. (2) "rows"; what it counts are the lines crossing the worst line.
    ``positive`` sums only the violations ``(W - T)_+`` instead of the net
    excess. At least one line is added when the family has a violation.

    Examples
    --------
    >>> import numpy as np
    >>> W = np.array([[4.0, 4.0, 4.0]]); T = np.array([[3.0, 3.0, 5.0]])
    >>> f = PairField(W, T, np.ones_like(W, bool), None, None)
    >>> lines_to_add(f, 1, 6.0), lines_to_add(f, 1, 6.0, positive=True)
    (1, 1)
    """
    excess = np.where(field.active, field.excess, 0.0)
    if positive:
        excess = np.maximum(excess, 0.0)
    if not np.any(field.violated()):
        return 0
    worst = float(excess.sum(axis=along_axis).max())
    return max(1, math.ceil(worst / divisor))


def released(n_add: int, alpha_rel: float) -> int:
    """``ceil(alpha_rel * n_add)`` lines, at least one when any are needed."""
    return 0 if n_add <= 0 else max(1, math.ceil(alpha_rel * n_add))


def resample_index(field: FloatArray, shape: tuple[int, int]) -> FloatArray:
    """Bilinear resampling of a node field (nx, ny[, k]) at a new uniform index grid."""
    nx, ny = field.shape[:2]
    xi = np.linspace(0.0, nx - 1.0, shape[0])
    eta = np.linspace(0.0, ny - 1.0, shape[1])
    XI, ETA = np.meshgrid(xi, eta, indexing="ij")
    coords = np.stack([XI, ETA])
    if field.ndim == 2:
        return map_coordinates(field, coords, order=1, mode="nearest")
    return np.stack([map_coordinates(field[..., k], coords, order=1, mode="nearest") for k in range(field.shape[2])], -1)


def resample_grid(P: FloatArray, shape: tuple[int, int], layout_new=None, layout_old=None) -> FloatArray:
    """Resample the mapping ``(xi, eta) -> P`` at a new uniform index grid.

    With layouts (sliding sides), boundary nodes are placed by interpolating
    their arc-length parameters, so they stay exactly on their side.
    """
    Q = resample_index(P, shape)
    if layout_new is not None and layout_old is not None and layout_new.boundary:
        t_old = layout_old.side_parameters(P, every=True)
        for s_old, s_new, t in zip(layout_old.boundary, layout_new.boundary, t_old):
            full = np.r_[0.0, t, s_old.side.length]
            pos_old = np.linspace(0.0, 1.0, len(full))
            pos_new = np.linspace(0.0, 1.0, len(s_new.index[0]) + 2)
            t_new = np.interp(pos_new, pos_old, full)[1:-1]
            Q[s_new.index] = s_new.side.at(t_new)
    return Q
