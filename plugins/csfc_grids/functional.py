"""The discrete harmonic (Winslow) grid functional on corner triangles.

Every cell of a structured grid of nodes ``P[i, j] = (x, y)`` is split into
its four corner triangles (docs/algorithms.md#discrete-functional-on-corner-triangles). At corner ``k`` the two cell
edges leaving that corner in the xi and eta directions are ``a_k`` and
``b_k`` (oriented so that ``J_k = a_k x b_k > 0`` for a right-handed cell) and

.. math::

    F_k = \\frac{a_k^T G_k a_k + b_k^T G_k b_k}{J_k \\sqrt{\\det G_k}},
    \\qquad I_h = \\sum_{cells} \\tfrac14 \\sum_{k=1}^4 F_k ,

with the metric ``G_k`` frozen at the corner node. ``G = I + p p^T`` with
``p = (f_u, f_v)`` is the paper's Eq. (1) with the corrected cross term; with
``G = I`` it is exactly the discrete Winslow functional. ``I_h`` is ``+inf``
as soon as one ``J_k <= 0``: the infinite barrier that keeps every cell
strictly convex during any descent.

An optional Brackbill–Saltzman volume term ``¼ lam Σ_k w_k (J_k / A)^2``
(per node weight ``w``, reference area ``A``) turns the functional into the
adaptive Winslow functional used by the ``winslow`` generator.

The value is vectorised over cells with numpy slicing; the gradient and the
Hessian's node blocks, which the minimiser asks for far more often, are
compiled loops over the cells (:mod:`csfc_grids.functional_kernel`). Both are
linear in the size.

Examples
--------
A uniform grid of squares: every corner term is 2, so ``I_h`` is twice the
number of cells, and the gradient vanishes at interior nodes.

>>> import numpy as np
>>> x, y = np.meshgrid(np.arange(4.0), np.arange(3.0), indexing="ij")
>>> P = np.stack([x, y], -1)
>>> f = GridFunctional.winslow(P.shape[:2])
>>> float(f.value(P))
12.0
>>> value, grad = f.value_and_gradient(P)
>>> float(abs(grad[1:-1, 1:-1]).max())
0.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from . import functional_kernel as kernel

FloatArray = NDArray[np.float64]

#: Node offsets (di, dj) inside a cell of its corners 00, 10, 11, 01.
CORNERS = ((0, 0), (1, 0), (1, 1), (0, 1))

#: For each corner triangle k: (corner index of its metric, which xi-edge
#: (0 bottom, 1 top), which eta-edge (0 left, 1 right)).
TRIANGLES = ((0, 0, 0), (1, 0, 1), (2, 1, 1), (3, 1, 0))

#: Role of every node of a triangle: (corner of the cell, alpha, beta), where
#: ``a`` changes by ``alpha * dx`` and ``b`` by ``beta * dx`` when that node
#: moves by ``dx``. Order follows :data:`TRIANGLES`.
ROLES = (
    ((0, -1, -1), (1, 1, 0), (3, 0, 1)),
    ((1, 1, -1), (0, -1, 0), (2, 0, 1)),
    ((2, 1, 1), (3, -1, 0), (1, 0, -1)),
    ((3, -1, 1), (2, 1, 0), (0, 0, -1)),
)


#: The same tables as arrays, for the compiled gradient and Hessians
#: (:mod:`csfc_grids.functional_kernel`): each triangle's xi- and eta-edge, and its
#: nodes' roles as (di, dj, alpha, beta).
_TOP = np.array([t[1] for t in TRIANGLES], np.int64)
_RIGHT = np.array([t[2] for t in TRIANGLES], np.int64)
_ROLES = np.array([[(*CORNERS[corner], alpha, beta) for corner, alpha, beta in roles] for roles in ROLES], np.int64)


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """z-component of the 2-D cross product over the last axis."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def cell_edges(P: FloatArray) -> tuple[FloatArray, FloatArray]:
    """xi-edges ``P[i+1, j] - P[i, j]`` and eta-edges ``P[i, j+1] - P[i, j]``."""
    return P[1:, :] - P[:-1, :], P[:, 1:] - P[:, :-1]


def triangle_edges(X: FloatArray, Y: FloatArray, k: int) -> tuple[FloatArray, FloatArray]:
    """Edges ``a_k, b_k`` of corner triangle ``k`` of every cell, each (nx-1, ny-1, 2)."""
    _, top, right = TRIANGLES[k]
    a = X[:, 1:] if top else X[:, :-1]
    b = Y[1:, :] if right else Y[:-1, :]
    return a, b


def corner_jacobians(P: FloatArray) -> FloatArray:
    """``J_k`` of the four corner triangles of every cell, shape (4, nx-1, ny-1)."""
    X, Y = cell_edges(P)
    return np.stack([cross(*triangle_edges(X, Y, k)) for k in range(4)])


def node_slice(shape: tuple[int, int], corner: int) -> tuple[slice, slice]:
    """Slice of a node array that lines up a cell corner with the cell array."""
    di, dj = CORNERS[corner]
    nx, ny = shape
    return slice(di, nx - 1 + di), slice(dj, ny - 1 + dj)


@dataclass
class Metric:
    """A symmetric positive definite 2x2 metric per node: ``[[g11, g12], [g12, g22]]``."""

    g11: FloatArray
    g12: FloatArray
    g22: FloatArray

    @classmethod
    def identity(cls, shape: tuple[int, int]) -> "Metric":
        one = np.ones(shape)
        return cls(one, np.zeros(shape), one.copy())

    @classmethod
    def from_control(
        cls,
        f_u: FloatArray,
        f_v: FloatArray,
        *,
        cross_term: bool = True,
        base: "Metric | None" = None,
    ) -> "Metric":
        """``base + p p^T`` with ``p = (f_u, f_v)`` (the graph-surface metric of Eq. 1).

        ``cross_term=False`` drops the off-diagonal ``f_u f_v``:
        ``base + diag(f_u^2, f_v^2)``.
        """
        f_u, f_v = np.asarray(f_u, float), np.asarray(f_v, float)
        b = base if base is not None else cls.identity(f_u.shape)
        g12 = b.g12 + (f_u * f_v if cross_term else 0.0)
        return cls(b.g11 + f_u * f_u, np.broadcast_to(g12, f_u.shape).copy(), b.g22 + f_v * f_v)

    @classmethod
    def rank_one_sum(cls, base: "Metric", vectors: list[tuple[FloatArray, FloatArray]]) -> "Metric":
        """``base + Σ q q^T`` over the per-node vectors ``q = (q_x, q_y)``."""
        g11, g12, g22 = base.g11.copy(), base.g12.copy(), base.g22.copy()
        for qx, qy in vectors:
            g11 += qx * qx
            g12 += qx * qy
            g22 += qy * qy
        return cls(g11, g12, g22)

    def det(self) -> FloatArray:
        return self.g11 * self.g22 - self.g12 * self.g12


class GridFunctional:
    """The discrete functional ``I_h`` over node arrays of one shape.

    Parameters
    ----------
    shape : (nx, ny)
        Node counts.
    metric : Metric, optional
        Per-node metric; identity (the Winslow functional) when omitted.
    cell_weight : (nx-1, ny-1) array, optional
        Multiplies each cell's contribution (default 1).
    volume_weight : (nx, ny) array, optional
        Node weight ``w`` of the Brackbill–Saltzman volume term.
    volume_scale : float
        ``lam`` of the volume term.
    reference_area : float
        ``A`` of the volume term (a typical corner Jacobian).
    """

    def __init__(
        self,
        shape: tuple[int, int],
        metric: Metric | None = None,
        *,
        cell_weight: FloatArray | None = None,
        volume_weight: FloatArray | None = None,
        volume_scale: float = 0.0,
        reference_area: float = 1.0,
    ):
        self.shape = (int(shape[0]), int(shape[1]))
        cw = 0.25 * (np.ones((self.shape[0] - 1, self.shape[1] - 1)) if cell_weight is None else np.asarray(cell_weight, float))
        self.is_winslow = metric is None
        # Per triangle k (stacked for the compiled kernels): the metric (g11, g12, g22) frozen at
        # its corner node (G = I without a metric), the factor 1/(4 sqrt(det G)) and the volume weight.
        cells = (self.shape[0] - 1, self.shape[1] - 1)
        self._g = np.empty((4, 3) + cells)
        self._c = np.empty((4,) + cells)
        self._vol = np.zeros((4,) + cells)
        self._has_vol = volume_weight is not None and volume_scale > 0
        for k in range(4):
            sl = node_slice(self.shape, TRIANGLES[k][0])
            if metric is None:
                self._g[k] = np.array([1.0, 0.0, 1.0])[:, None, None]
                self._c[k] = cw
            else:
                g11, g12, g22 = metric.g11[sl], metric.g12[sl], metric.g22[sl]
                det = g11 * g22 - g12 * g12
                if np.any(~(det > 0)) or np.any(~(g11 > 0)):
                    raise ValueError("metric must be positive definite at every node")
                self._g[k] = (g11, g12, g22)
                self._c[k] = cw / np.sqrt(det)
            if self._has_vol:
                self._vol[k] = cw * (volume_scale / reference_area**2) * np.asarray(volume_weight, float)[sl]

    @classmethod
    def winslow(cls, shape: tuple[int, int]) -> "GridFunctional":
        """The plain discrete Winslow functional (``G = I``)."""
        return cls(shape)

    def cell_energies(self, P: FloatArray) -> FloatArray:
        """Each cell's ``¼ Σ_k F_k`` (+inf for a cell with some ``J_k <= 0``)."""
        X, Y = cell_edges(P)
        E = np.zeros((self.shape[0] - 1, self.shape[1] - 1))
        bad = np.zeros(E.shape, bool)
        for k in range(4):
            a, b = triangle_edges(X, Y, k)
            (ax, ay), (bx, by) = np.moveaxis(a, -1, 0), np.moveaxis(b, -1, 0)
            J = ax * by - ay * bx
            g11, g12, g22 = self._g[k]
            N = ax * (g11 * ax + g12 * ay) + ay * (g12 * ax + g22 * ay) + bx * (g11 * bx + g12 * by) + by * (g12 * bx + g22 * by)
            bad |= ~(J > 0)
            with np.errstate(divide="ignore", invalid="ignore"):
                E += self._c[k] * N / J
            if self._has_vol:
                E += self._vol[k] * J * J
        E[bad] = np.inf
        return E

    def value(self, P: FloatArray) -> float:
        """``I_h(P)``; +inf when any corner Jacobian is <= 0."""
        return float(self.cell_energies(P).sum())

    def value_and_gradient(self, P: FloatArray) -> tuple[float, FloatArray | None]:
        """``(I_h, dI_h/dP)``; ``(inf, None)`` when any corner Jacobian is <= 0 (compiled:
        :mod:`csfc_grids.functional_kernel`)."""
        grad = np.zeros(P.shape)
        total, ok = kernel.value_and_gradient(np.ascontiguousarray(P, np.float64), self._c, self._g, self._vol,
                                              self._has_vol, _TOP, _RIGHT, grad)
        return (float(total), grad) if ok else (np.inf, None)

    def node_hessians(self, P: FloatArray) -> FloatArray:
        """The 2x2 diagonal blocks ``d^2 I_h / dP_n^2`` per node, shape (nx, ny, 2, 2).

        Each block is the Hessian of the node's local energy (the corner
        triangles that contain it), which is convex where all ``J_k > 0``
        (quadratic over linear), so the blocks are positive definite there.
        """
        H = np.zeros(P.shape[:2] + (2, 2))
        kernel.node_hessians(np.ascontiguousarray(P, np.float64), self._c, self._g, self._vol, self._has_vol,
                             _TOP, _RIGHT, _ROLES, H)
        return H


class UntangleFunctional:
    """``Σ_k max(0, delta - J_k)^2`` over all corner triangles: zero exactly when
    every corner Jacobian is at least ``delta`` (Knupp-style untangling).

    Smooth and finite everywhere, so a quasi-Newton method can start from a
    folded grid; it has the ``value`` / ``value_and_gradient`` interface of
    :class:`GridFunctional`.
    """

    def __init__(self, shape: tuple[int, int], delta: float):
        self.shape = (int(shape[0]), int(shape[1]))
        self.delta = float(delta)

    def value(self, P: FloatArray) -> float:
        return float((np.maximum(0.0, self.delta - corner_jacobians(P)) ** 2).sum())

    def value_and_gradient(self, P: FloatArray) -> tuple[float, FloatArray]:
        X, Y = cell_edges(P)
        gX, gY = np.zeros_like(X), np.zeros_like(Y)
        total = 0.0
        for k in range(4):
            _, top, right = TRIANGLES[k]
            a, b = triangle_edges(X, Y, k)
            short = np.maximum(0.0, self.delta - cross(a, b))
            total += float((short * short).sum())
            q = (-2.0 * short)[..., None]  # dE/dJ
            ga = q * np.stack([b[..., 1], -b[..., 0]], -1)
            gb = q * np.stack([-a[..., 1], a[..., 0]], -1)
            if top:
                gX[:, 1:] += ga
            else:
                gX[:, :-1] += ga
            if right:
                gY[1:, :] += gb
            else:
                gY[:-1, :] += gb
        grad = np.zeros_like(P)
        grad[1:, :] += gX
        grad[:-1, :] -= gX
        grad[:, 1:] += gY
        grad[:, :-1] -= gY
        return total, grad
