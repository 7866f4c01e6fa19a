"""Minimisers of the discrete grid functional that never fold a cell.

Three methods, all starting from a convex grid and never accepting a step
that makes a corner Jacobian non-positive (the functional is +inf there):

``"lbfgs"`` (default)
    Limited-memory BFGS in numpy over all unknowns of a
    :class:`Layout` (interior node coordinates and the arc-length
    parameters of sliding boundary nodes). The initial inverse Hessian is
    the inverse of the Hessian's 2x2 node blocks; the line search halves the
    step while the trial grid folds, then backtracks to the Armijo condition.
``"lbfgs-b"``
    scipy's L-BFGS-B, sliding parameters bounded to their side. The objective
    is guarded: at a folded trial point it returns a value far above the best
    one, with the last good gradient, so the Moré–Thuente line search
    backtracks; the best feasible point seen is returned.
``"newton"``
    Ivanenko's per-node quasi-Newton, vectorised: nodes are coloured by the
    parity of ``(i, j)`` (four colours; two nodes of one colour never share a
    cell, so their local energies are independent) and every node of a colour
    takes a 2x2 Newton step (1-D for a sliding node) with per-node step
    halving until its local energy decreases with all its Jacobians positive.

Measured (``benchmarks/grids.py``, 2 shared cores, Example 1 ridge control,
to a relative decrease below 1e-9): 65x65 nodes, one level — lbfgs 0.37 s,
lbfgs-b 1.1 s, newton 56 s; 257x257 nodes with :func:`minimise_nested` —
lbfgs 3.1 s, lbfgs-b 7.6 s (one level: lbfgs 27 s; without the block
preconditioner the nested lbfgs took 14 s). Coloured Newton sweeps are
Gauss–Seidel: they remove smooth error in O(n^2) sweeps, hence the default.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from .functional import CORNERS, GridFunctional, Metric, node_slice

FloatArray = NDArray[np.float64]

METHODS = ("lbfgs", "lbfgs-b", "newton")


# -------------------------------------------------------------------- layout
class Curve(Protocol):
    """What a :class:`Layout` needs of a boundary side, e.g. a
    :class:`~.boundary.Side`; a protocol, so that this module does not
    import the boundary module, which imports it."""

    length: float

    def at(self, t: FloatArray) -> FloatArray:
        """Points at arc length ``t``, shape ``t.shape + (2,)``."""

    def tangent(self, t: FloatArray) -> FloatArray:
        """Unit tangent ``dc/dt``: the chain rule of a sliding node."""

    def project(self, points: FloatArray) -> FloatArray:
        """Arc length of the nearest point of the curve to each point."""


@dataclass
class _SideNodes:
    """A side with the grid nodes on it, so that the node order of ``x`` is fixed once."""

    side: Curve
    index: tuple[NDArray[np.intp], NDArray[np.intp]]  # node indices without the corners


class Layout:
    """The unknowns of a grid: interior nodes free, boundary nodes on their side.

    ``x = [interior (u, v) ..., t of each side's non-corner nodes ...]``.
    Corners are fixed. With ``sides=None`` or ``slide=False`` every boundary
    node is fixed (``boundary`` still lists the sides for resampling).

    Examples
    --------
    >>> import numpy as np
    >>> from csfc_grids.boundary import coons, split_loop
    >>> sides = split_loop(np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]]))
    >>> P, _ = coons(sides, (4, 3))
    >>> lay = Layout(P.shape[:2], sides)
    >>> x = lay.pack(P)
    >>> x.size  # 2 interior nodes x 2 + 2 + 1 + 2 + 1 boundary parameters
    10
    >>> bool(np.allclose(lay.unpack(x, P), P))
    True
    """

    def __init__(self, shape: tuple[int, int], sides: Sequence[Curve] | None, *, slide: bool = True):
        nx, ny = shape
        self.shape = (nx, ny)
        self.interior = np.zeros(shape, bool)
        self.interior[1:-1, 1:-1] = True
        self.n_interior = int(self.interior.sum())
        self.boundary: list[_SideNodes] = []
        if sides is not None:
            i_in, j_in = np.arange(1, nx - 1), np.arange(1, ny - 1)
            bottom, right, top, left = sides
            self.boundary = [
                _SideNodes(bottom, (i_in, np.zeros_like(i_in))),
                _SideNodes(right, (np.full_like(j_in, nx - 1), j_in)),
                _SideNodes(top, (i_in, np.full_like(i_in, ny - 1))),
                _SideNodes(left, (np.zeros_like(j_in), j_in)),
            ]
        self.sides = self.boundary if slide else []
        self.size = 2 * self.n_interior + sum(len(s.index[0]) for s in self.sides)

    def side_parameters(self, P: FloatArray, *, every: bool = False) -> list[FloatArray]:
        """Arc-length parameters of the sliding nodes (of all boundary nodes
        with ``every``), by projection onto each side."""
        return [s.side.project(P[s.index]) for s in (self.boundary if every else self.sides)]

    def pack(self, P: FloatArray, t: Sequence[FloatArray] | None = None) -> FloatArray:
        t = self.side_parameters(P) if t is None else t
        return np.concatenate([P[self.interior].ravel(), *t])

    def unpack(self, x: FloatArray, P: FloatArray) -> FloatArray:
        """Node array with the unknowns ``x`` set (``P`` supplies the fixed nodes)."""
        Q = P.copy()
        Q[self.interior] = x[: 2 * self.n_interior].reshape(-1, 2)
        k = 2 * self.n_interior
        for s in self.sides:
            m = len(s.index[0])
            Q[s.index] = s.side.at(x[k : k + m])
            k += m
        return Q

    def reduce(self, grad: FloatArray, x: FloatArray) -> FloatArray:
        """Gradient with respect to ``x`` from the node gradient (chain rule)."""
        out = [grad[self.interior].ravel()]
        k = 2 * self.n_interior
        for s in self.sides:
            m = len(s.index[0])
            out.append(np.einsum("ij,ij->i", grad[s.index], s.side.tangent(x[k : k + m])))
            k += m
        return np.concatenate(out)

    def bounds(self) -> list[tuple[float | None, float | None]]:
        """Box bounds for L-BFGS-B: interior free, ``0 <= t <= length``."""
        b: list[tuple[float | None, float | None]] = [(None, None)] * (2 * self.n_interior)
        for s in self.sides:
            b += [(0.0, s.side.length)] * len(s.index[0])
        return b


@dataclass
class MinimiseResult:
    """The minimised grid and how it was obtained."""

    P: FloatArray
    value: float
    initial_value: float
    iterations: int
    evaluations: int
    converged: bool
    seconds: float
    method: str


def minimise(
    functional: GridFunctional,
    layout: Layout,
    P0: FloatArray,
    *,
    method: str = "lbfgs",
    max_iter: int = 200,
    ftol: float = 1e-7,
    gtol: float = 1e-6,
    callback: Callable[[FloatArray], None] | None = None,
) -> MinimiseResult:
    """Minimise ``functional`` over the unknowns of ``layout`` starting at ``P0``.

    ``P0`` must be convex (all corner Jacobians > 0). Convergence: the
    relative decrease of the functional per iteration (sweep) falls below
    ``ftol`` (three times running for L-BFGS), or the largest gradient
    component, scaled by the mean cell size, falls below ``gtol`` times the
    functional per cell. ``callback(P)`` sees every accepted iterate.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; expected one of {METHODS}")
    start = time.perf_counter()
    f0 = functional.value(P0)
    if not np.isfinite(f0):
        raise ValueError("the initial grid has folded cells (a corner Jacobian <= 0)")
    if layout.size == 0 or max_iter <= 0:
        return MinimiseResult(P0, f0, f0, 0, 1, True, time.perf_counter() - start, method)
    run = {"lbfgs": _lbfgs, "lbfgs-b": _lbfgs_b, "newton": _newton}[method]
    P, f, iterations, evaluations, converged = run(functional, layout, P0, f0, max_iter, ftol, gtol, callback or _ignore)
    return MinimiseResult(P, f, f0, iterations, evaluations, converged, time.perf_counter() - start, method)


def _ignore(P: FloatArray) -> None:
    """The default callback."""


def _scale(P: FloatArray) -> float:
    """Mean cell edge length: turns gradients into energy changes per cell size."""
    X = P[1:, :] - P[:-1, :]
    Y = P[:, 1:] - P[:, :-1]
    return float(0.5 * (np.linalg.norm(X, axis=-1).mean() + np.linalg.norm(Y, axis=-1).mean()))


# -------------------------------------------------------- L-BFGS (numpy)
def _dot(a: FloatArray, b: FloatArray) -> float:
    """Dot product without BLAS: a multithreaded BLAS ``ddot`` on shared,
    loaded cores was measured up to five times slower than this loop."""
    return float(np.einsum("i,i->", a, b))


def _preconditioner(functional, layout: Layout, P: FloatArray) -> Callable[[FloatArray], FloatArray] | None:
    """Inverse of the block diagonal of the Hessian (2x2 per interior node,
    ``c^T H c`` per sliding node), or None if the functional has no blocks."""
    if not hasattr(functional, "node_hessians"):
        return None
    H = functional.node_hessians(P)
    Hi = H[layout.interior]
    det = Hi[:, 0, 0] * Hi[:, 1, 1] - Hi[:, 0, 1] * Hi[:, 1, 0]
    if not np.all(det > 0) or not np.all(Hi[:, 0, 0] > 0):
        return None
    inv = np.stack([np.stack([Hi[:, 1, 1], -Hi[:, 0, 1]], -1), np.stack([-Hi[:, 1, 0], Hi[:, 0, 0]], -1)], -2) / det[:, None, None]
    x = layout.pack(P)
    k = 2 * layout.n_interior
    diag = []
    for s in layout.sides:
        m = len(s.index[0])
        c = s.side.tangent(x[k : k + m])
        diag.append(np.einsum("ij,ijk,ik->i", c, H[s.index], c))
        k += m
    t_scale = 1.0 / np.concatenate(diag) if diag else np.zeros(0)
    if not np.all(np.isfinite(t_scale)) or np.any(t_scale <= 0):
        return None
    n = 2 * layout.n_interior

    def apply(q: FloatArray) -> FloatArray:
        out = np.empty_like(q)
        out[:n] = np.einsum("ijk,ik->ij", inv, q[:n].reshape(-1, 2)).ravel()
        out[n:] = t_scale * q[n:]
        return out

    return apply


class _Memory:
    """The last ``size`` L-BFGS pairs ``(s, y, 1 / s.y)``: the curvature the
    two-loop recursion turns into a quasi-Newton direction."""

    def __init__(self, size: int):
        self.size = size
        self.S: list[FloatArray] = []
        self.Y: list[FloatArray] = []
        self.rho: list[float] = []

    def direction(self, g: FloatArray, M: Callable[[FloatArray], FloatArray] | None, h: float) -> tuple[FloatArray, float]:
        """Search direction and its slope ``g.q`` by the two-loop recursion.

        A direction that is not downhill (curvature pairs gone stale) empties
        the memory and falls back to steepest descent.
        """
        S, Y, rho = self.S, self.Y, self.rho
        q = -g
        alphas = []
        for s_k, y_k, r_k in zip(reversed(S), reversed(Y), reversed(rho)):
            a_k = r_k * _dot(s_k, q)
            alphas.append(a_k)
            q -= a_k * y_k
        if M is not None:
            q = M(q)
            if S:
                q *= _dot(S[-1], Y[-1]) / _dot(Y[-1], M(Y[-1]))
        elif S:
            q *= _dot(S[-1], Y[-1]) / _dot(Y[-1], Y[-1])
        else:
            q *= 0.1 * h / max(float(np.abs(q).max()), 1e-300)  # first step: move nodes 0.1 cell
        for (s_k, y_k, r_k), a_k in zip(zip(S, Y, rho), reversed(alphas)):
            q += (a_k - r_k * _dot(y_k, q)) * s_k
        slope = _dot(g, q)
        if slope >= 0:
            S.clear(), Y.clear(), rho.clear()
            q = -g * (0.1 * h / max(float(np.abs(g).max()), 1e-300))
            slope = _dot(g, q)
        return q, slope

    def add(self, s_vec: FloatArray, y_vec: FloatArray) -> None:
        """Keep the pair unless its curvature ``s.y`` is not clearly positive
        (it would make the inverse-Hessian model indefinite)."""
        sy = _dot(s_vec, y_vec)
        if sy > 1e-12 * np.sqrt(_dot(s_vec, s_vec) * _dot(y_vec, y_vec)):
            self.S.append(s_vec), self.Y.append(y_vec), self.rho.append(1.0 / sy)
            if len(self.S) > self.size:
                self.S.pop(0), self.Y.pop(0), self.rho.pop(0)


def _line_search(functional, layout, P0, x, f, q, slope, tries: int = 40):
    """Barrier-aware backtracking along ``q`` from ``x``.

    The step halves while the trial grid folds (+inf, no gradient) and
    otherwise shrinks by safeguarded quadratic interpolation until the Armijo
    condition holds. Returns ``(x_new, f_new, node gradient, evaluations)``,
    with ``x_new`` None when no step of ``tries`` was acceptable.
    """
    step = 1.0
    for n in range(1, tries + 1):
        x_new = x + step * q
        f_new, gP = functional.value_and_gradient(layout.unpack(x_new, P0))
        if gP is None:
            step *= 0.5
            continue
        if f_new <= f + 1e-4 * step * slope:
            return x_new, f_new, gP, n
        denom = 2.0 * (f_new - f - slope * step)
        step = float(np.clip(-slope * step * step / denom, 0.1 * step, 0.5 * step)) if denom > 0 else 0.5 * step
    return None, f, None, tries


def _lbfgs(functional, layout, P0, f0, max_iter, ftol, gtol, callback, memory: int = 10, refresh: int = 50):
    """Limited-memory BFGS with a barrier-aware backtracking line search.

    The initial inverse Hessian is the inverse of the Hessian's 2x2 node
    blocks (refreshed every ``refresh`` iterations): on anisotropic metrics
    it cuts the iteration count several times over a scalar scaling. The
    line search (:func:`_line_search`) accepts only unfolded trial grids
    that satisfy the Armijo condition, so every accepted iterate is convex
    and lower.
    """
    h = _scale(P0)
    M = _preconditioner(functional, layout, P0)
    cells = (P0.shape[0] - 1) * (P0.shape[1] - 1)
    x = layout.pack(P0)
    f, gP = functional.value_and_gradient(P0)
    g = layout.reduce(gP, x)
    evaluations = 1
    pairs = _Memory(memory)
    converged = False
    small = 0
    it = 0
    for it in range(1, max_iter + 1):
        if float(np.abs(g).max()) * h <= gtol * f / cells:
            converged = True
            break
        q, slope = pairs.direction(g, M, h)
        x_new, f_new, gP, tried = _line_search(functional, layout, P0, x, f, q, slope)
        evaluations += tried
        if x_new is None:
            break  # no acceptable step: at the numerical minimum
        g_new = layout.reduce(gP, x_new)
        pairs.add(x_new - x, g_new - g)
        decrease = f - f_new
        x, f, g = x_new, f_new, g_new
        P_now = layout.unpack(x, P0)
        callback(P_now)
        if M is not None and it % refresh == 0:
            M = _preconditioner(functional, layout, P_now) or M
        small = small + 1 if decrease <= ftol * abs(f) else 0
        if small >= 3:
            converged = True
            break
    return layout.unpack(x, P0), f, it, evaluations, converged


# ------------------------------------------------------------------ L-BFGS-B
def _lbfgs_b(functional, layout, P0, f0, max_iter, ftol, gtol, callback):
    # Imported on use: scipy.optimize costs most of a second to import, and the
    # default minimiser does not need it.
    from scipy.optimize import minimize

    h = _scale(P0)
    cells = (P0.shape[0] - 1) * (P0.shape[1] - 1)
    best = {"f": f0, "x": layout.pack(P0), "g": None}
    evaluations = 0

    def fun(x):
        nonlocal evaluations
        evaluations += 1
        P = layout.unpack(x, P0)
        f, g = functional.value_and_gradient(P)
        if g is None:
            # Guard of the barrier: far above the best value, so the line
            # search backtracks; the last good gradient keeps it well defined.
            return best["f"] * 4.0 + 1.0, best["g"] if best["g"] is not None else np.zeros_like(x)
        gx = layout.reduce(g, x)
        if f < best["f"] or best["g"] is None:
            best.update(f=f, x=x.copy(), g=gx)
        return f, gx

    res = minimize(
        fun,
        best["x"],
        jac=True,
        callback=lambda xk: callback(layout.unpack(xk, P0)),
        method="L-BFGS-B",
        bounds=layout.bounds() if layout.sides else None,
        options={"maxiter": max_iter, "ftol": ftol, "gtol": gtol * f0 / cells / max(h, 1e-300), "maxcor": 12},
    )
    P = layout.unpack(best["x"], P0)
    f = functional.value(P)
    converged = bool(res.success) or res.status == 0
    return P, f, int(res.nit), evaluations, converged


# ------------------------------------------------------ coloured 2x2 Newton
def _colour_masks(shape: tuple[int, int]):
    """Per colour: node mask, and per cell corner the cells whose corner has that colour."""
    nx, ny = shape
    I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    ci, cj = np.meshgrid(np.arange(nx - 1), np.arange(ny - 1), indexing="ij")
    out = []
    for pi in (0, 1):
        for pj in (0, 1):
            nodes = (I % 2 == pi) & (J % 2 == pj)
            corners = [((ci + di) % 2 == pi) & ((cj + dj) % 2 == pj) for di, dj in CORNERS]
            out.append((nodes, corners))
    return out


def _local_energy(E: FloatArray, shape, corners) -> FloatArray:
    """Per node of one colour: the sum of the energies of its cells (inf if folded)."""
    out = np.zeros(shape)
    for corner, mask in enumerate(corners):
        out[node_slice(shape, corner)] += np.where(mask, E, 0.0)
    return out


def _interior_steps(gi: FloatArray, Hi: FloatArray) -> FloatArray:
    """Full 2x2 Newton steps ``-H^-1 g`` of interior nodes, by Cramer's rule
    (one vectorised expression instead of a batched solve)."""
    det = Hi[:, 0, 0] * Hi[:, 1, 1] - Hi[:, 0, 1] * Hi[:, 1, 0]
    return -np.stack([Hi[:, 1, 1] * gi[:, 0] - Hi[:, 0, 1] * gi[:, 1], Hi[:, 0, 0] * gi[:, 1] - Hi[:, 1, 0] * gi[:, 0]], -1) / det[:, None]


def _side_steps(layout: Layout, nodes, t: list[FloatArray], g: FloatArray, H: FloatArray, gmax: float):
    """1-D Newton steps in the arc-length parameter of one colour's sliding nodes.

    A sliding node may only move along its side, so its step uses the
    gradient and curvature along the side's tangent. Returns, per side,
    ``None`` (no node of the colour) or ``(sel, idx, t, dt)``, and ``gmax``
    updated with the tangential gradients.
    """
    steps = []
    for k, s in enumerate(layout.sides):
        sel = nodes[s.index]
        if not np.any(sel):
            steps.append(None)
            continue
        idx = (s.index[0][sel], s.index[1][sel])
        tk = t[k][sel]
        c = s.side.tangent(tk)
        gt = np.einsum("ij,ij->i", g[idx], c)
        ht = np.einsum("ij,ijk,ik->i", c, H[idx], c)
        gmax = max(gmax, float(np.abs(gt).max(initial=0.0)))
        steps.append((sel, idx, tk, -gt / ht))
    return steps, gmax


def _trial(layout: Layout, base: FloatArray, inner, pending, tau: FloatArray, step_i: FloatArray, side_steps) -> FloatArray:
    """``base`` with every pending node moved by its step damped by ``tau``."""
    trial = base.copy()
    sel_i = pending[inner]
    trial_inner = base[inner]
    trial_inner[sel_i] += tau[inner][sel_i, None] * step_i[sel_i]
    trial[inner] = trial_inner
    for k, entry in enumerate(side_steps):
        if entry is None:
            continue
        sel, idx, tk, dt = entry
        tau_k = tau[idx]
        new_t = np.clip(tk + tau_k * dt, 0.0, layout.sides[k].side.length)
        pend = pending[idx]
        pts = base[idx]
        pts[pend] = layout.sides[k].side.at(new_t[pend])
        trial[idx] = pts
    return trial


def _accept_sides(layout: Layout, t: list[FloatArray], side_steps, ok, tau: FloatArray) -> None:
    """Store the parameters of the accepted side moves in ``t``: the next
    colour and sweep start from where the nodes now are."""
    for k, entry in enumerate(side_steps):
        if entry is None:
            continue
        sel, idx, tk, dt = entry
        acc = ok[idx]
        t_new = t[k].copy()
        positions = np.flatnonzero(sel)
        t_new[positions[acc]] = np.clip(tk[acc] + tau[idx][acc] * dt[acc], 0.0, layout.sides[k].side.length)
        t[k] = t_new


def _newton_colour(functional, layout: Layout, P: FloatArray, t: list[FloatArray], colour, free, gmax: float, halvings: int):
    """Newton steps of every node of one colour at once, halved per node until
    its local energy decreases with all its Jacobians positive.

    The nodes of one colour share no cell, so their local energies, and the
    acceptance of their steps, are independent. Returns the new grid,
    ``gmax`` updated and the number of functional evaluations.
    """
    nodes, corners = colour
    shape = P.shape[:2]
    _, g = functional.value_and_gradient(P)
    H = functional.node_hessians(P)
    inner = nodes & layout.interior
    gi, Hi = g[inner], H[inner]
    gmax = max(gmax, float(np.abs(gi).max(initial=0.0)))
    step_i = _interior_steps(gi, Hi)
    side_steps, gmax = _side_steps(layout, nodes, t, g, H, gmax)
    E_old = _local_energy(functional.cell_energies(P), shape, corners)
    evaluations = 1
    tau = np.ones(shape)
    pending = nodes.copy()
    base = P.copy()
    for _ in range(halvings):
        trial = _trial(layout, base, inner, pending, tau, step_i, side_steps)
        E_new = _local_energy(functional.cell_energies(trial), shape, corners)
        evaluations += 1
        ok = pending & np.isfinite(E_new) & (E_new <= E_old)
        base[ok] = trial[ok]
        _accept_sides(layout, t, side_steps, ok, tau)
        pending &= ~ok
        if not np.any(pending & free):
            break
        tau[pending] *= 0.5
    return base, gmax, evaluations


def _newton(functional, layout, P0, f0, max_iter, ftol, gtol, callback, halvings: int = 12):
    """Coloured per-node Newton sweeps (see the module notes)."""
    shape = P0.shape[:2]
    colours = _colour_masks(shape)
    t = layout.side_parameters(P0)
    free = layout.interior.copy()  # nodes that can move: interior and sliding
    for s in layout.sides:
        free[s.index] = True
    P = P0.copy()
    f = f0
    h = _scale(P0)
    cells = (shape[0] - 1) * (shape[1] - 1)
    evaluations = 1
    converged = False
    it = 0
    for it in range(1, max_iter + 1):
        f_start = f
        gmax = 0.0
        for colour in colours:
            P, gmax, used = _newton_colour(functional, layout, P, t, colour, free, gmax, halvings)
            evaluations += used
        callback(P)
        f = functional.value(P)
        evaluations += 1
        if f_start - f <= ftol * max(abs(f), 1e-300) or gmax * h <= gtol * f / cells:
            converged = True
            break
    return P, f, it, evaluations, converged


# ------------------------------------------------------------ nested levels
@dataclass
class Problem:
    """What defines a functional, so that it can be rebuilt on coarser levels."""

    metric: "Metric | None" = None
    volume_weight: FloatArray | None = None
    volume_scale: float = 0.0
    reference_area: float = 1.0

    def functional(self, shape: tuple[int, int]) -> GridFunctional:
        return GridFunctional(
            shape,
            self.metric,
            volume_weight=self.volume_weight,
            volume_scale=self.volume_scale,
            reference_area=self.reference_area,
        )

    def coarsen(self) -> "Problem":
        """The same problem on every other node (cells four times larger)."""
        m = self.metric
        coarse = None if m is None else Metric(m.g11[::2, ::2], m.g12[::2, ::2], m.g22[::2, ::2])
        w = None if self.volume_weight is None else self.volume_weight[::2, ::2]
        return Problem(coarse, w, self.volume_scale, 4.0 * self.reference_area)


def prolong(P: FloatArray, layout_fine: Layout) -> FloatArray:
    """Refine a grid by inserting a line between every two: bilinear interior,
    boundary nodes at the arc-length midpoints of their side."""
    nx, ny = 2 * P.shape[0] - 1, 2 * P.shape[1] - 1
    Q = np.empty((nx, ny, 2))
    Q[::2, ::2] = P
    Q[1::2, ::2] = 0.5 * (P[1:, :] + P[:-1, :])
    Q[::2, 1::2] = 0.5 * (P[:, 1:] + P[:, :-1])
    Q[1::2, 1::2] = 0.25 * (P[1:, 1:] + P[1:, :-1] + P[:-1, 1:] + P[:-1, :-1])
    for s in layout_fine.boundary:
        i, j = s.index
        coarse_pos = (i % 2 == 0) & (j % 2 == 0)
        t = s.side.project(Q[i, j])
        # Odd (new) nodes: midpoint of the neighbours' parameters.
        full = np.r_[0.0, t, s.side.length]
        new = ~coarse_pos
        k = np.flatnonzero(new) + 1
        full[k] = 0.5 * (full[k - 1] + full[k + 1])
        Q[i, j] = s.side.at(full[1:-1])
    return Q


def minimise_nested(
    problem: Problem,
    sides,
    P0: FloatArray,
    *,
    min_nodes: int = 17,
    **kwargs,
) -> MinimiseResult:
    """:func:`minimise` preceded by solves on coarser grids (nested iteration).

    While both node counts are odd (``n - 1`` even) and the coarse grid keeps
    at least ``min_nodes`` nodes per direction, the problem is first solved
    on every other node of ``P0`` and the result, refined by
    :func:`prolong`, replaces ``P0`` when it is convex. Smooth error is
    removed on the coarse grid for a quarter of the price, so the fine grid
    needs few iterations.
    """
    start = time.perf_counter()
    nx, ny = P0.shape[:2]
    layout = Layout((nx, ny), sides)
    functional = problem.functional((nx, ny))
    iterations = evaluations = 0
    if (nx - 1) % 2 == 0 and (ny - 1) % 2 == 0 and min(nx, ny) >= 2 * min_nodes - 1:
        coarse = minimise_nested(problem.coarsen(), sides, P0[::2, ::2], min_nodes=min_nodes, **kwargs)
        iterations, evaluations = coarse.iterations, coarse.evaluations
        guess = prolong(coarse.P, layout)
        if np.isfinite(functional.value(guess)):
            P0 = guess
    result = minimise(functional, layout, P0, **kwargs)
    result.iterations += iterations
    result.evaluations += evaluations
    result.seconds = time.perf_counter() - start
    return result
