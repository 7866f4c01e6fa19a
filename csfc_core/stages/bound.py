"""Lower bound on the length of any tool path that machines a region (docs/algorithms.md#lower-bound-on-path-length).

Tracks may be at most ``w_max(x)`` apart, the widest strip over all feed
directions at ``x``, so the path length per unit surface area is at least
``1 / w_max`` and

    L >= integral over the region of dA / w_max,   dA = |Su x Sv| du dv.

The bound ignores turn-arounds and boundary effects; it is the yardstick that
comparisons quote (``length / bound``).

Quadrature: adaptive over cells of the parameter plane. A cell inside the
region uses the 3 x 3 Gauss-Legendre rule; a cell cut by the boundary is
clipped to the region exactly (shapely), triangulated, and uses a degree-5
triangle rule, so holes and curved (flattened) boundaries cost nothing extra
in accuracy. Each cell is compared with the sum of its four children; the
cells with the largest disagreement are split until the summed disagreement
is below ``rel_tol`` of the integral (the children's sum is far more accurate
than that estimate, so the result is conservative).

Examples
--------
A plane with a constant strip: the bound is area / w.

>>> import numpy as np
>>> from csfc_core.contracts.region import Region
>>> class FakeStrip:
...     class surface:
...         domain = ((0.0, 1.0), (0.0, 1.0))
...         @staticmethod
...         def derivatives(u, v, order=1):
...             from csfc_core.contracts.geometry import Derivatives
...             u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
...             o, l = np.zeros_like(u), np.ones_like(u)
...             return Derivatives(np.stack([u, v, o], -1), np.stack([10 * l, o, o], -1), np.stack([o, 10 * l, o], -1))
...     def best_direction(self, u, v, samples=36):
...         return np.zeros(np.shape(u) + (3,)), np.full(np.shape(u), 2.0)
>>> result = lower_bound(FakeStrip(), Region.whole_domain(((0.0, 1.0), (0.0, 1.0))))
>>> round(result["lower_bound_mm"], 9), round(result["area_mm2"], 9)
(50.0, 100.0)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.region import Region

if TYPE_CHECKING:  # pragma: no cover
    from csfc_core.contracts.interfaces import StripModel

FloatArray = NDArray[np.float64]

_GL_X = np.array([-np.sqrt(0.6), 0.0, np.sqrt(0.6)])
_GL_W = np.array([5.0, 8.0, 5.0]) / 9.0
#: Dunavant's 7-point rule, exact to degree 5: barycentric points and weights.
_A1, _B1, _W1 = 0.059715871789770, 0.470142064105115, 0.132394152788506
_A2, _B2, _W2 = 0.797426985353087, 0.101286507323456, 0.125939180544827
_TRI_BARY = np.array(
    [[1 / 3, 1 / 3, 1 / 3], [_A1, _B1, _B1], [_B1, _A1, _B1], [_B1, _B1, _A1], [_A2, _B2, _B2], [_B2, _A2, _B2], [_B2, _B2, _A2]]
)
_TRI_W = np.array([0.225, _W1, _W1, _W1, _W2, _W2, _W2])


class _Cells:
    """A batch of parameter-plane boxes: full (inside the region) or cut by it."""

    def __init__(self, boxes: FloatArray, region: Region):
        self.boxes = boxes.reshape(-1, 4)
        geoms = shapely.box(*self.boxes.T)
        full = shapely.covers(region.polygon, geoms)
        touching = shapely.intersects(region.polygon, geoms)
        cut = touching & ~full
        self.full = full
        self.keep = full | cut
        # Cut cells: clip to the region and triangulate the pieces.
        self.triangles = np.empty((0, 3, 2))
        self.triangle_cell = np.empty(0, dtype=np.int64)
        if cut.any():
            index = np.flatnonzero(cut)
            clipped = shapely.intersection(geoms[index], region.polygon)
            tris = shapely.constrained_delaunay_triangles(clipped)
            parts, owner = shapely.get_parts(tris, return_index=True)
            if len(parts):
                coords = shapely.get_coordinates(shapely.get_exterior_ring(parts)).reshape(-1, 4, 2)[:, :3]
                self.triangles = coords
                self.triangle_cell = index[owner]
            has_area = np.zeros(len(self.boxes), bool)
            has_area[self.triangle_cell] = True
            self.keep = full | (cut & has_area)

    def points(self) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
        """Quadrature points (P, 2), weights (P,) in du dv, and the cell of each."""
        pts, wts, owner = [], [], []
        full = np.flatnonzero(self.full)
        if full.size:
            b = self.boxes[full]
            cu, cv = 0.5 * (b[:, 0] + b[:, 2]), 0.5 * (b[:, 1] + b[:, 3])
            hu, hv = 0.5 * (b[:, 2] - b[:, 0]), 0.5 * (b[:, 3] - b[:, 1])
            X, Y = np.meshgrid(_GL_X, _GL_X, indexing="ij")
            W = np.outer(_GL_W, _GL_W).ravel()
            u = cu[:, None] + hu[:, None] * X.ravel()
            v = cv[:, None] + hv[:, None] * Y.ravel()
            pts.append(np.stack([u.ravel(), v.ravel()], -1))
            wts.append((W[None, :] * (hu * hv)[:, None]).ravel())
            owner.append(np.repeat(full, 9))
        if len(self.triangles):
            T = self.triangles
            area = 0.5 * np.abs(
                (T[:, 1, 0] - T[:, 0, 0]) * (T[:, 2, 1] - T[:, 0, 1]) - (T[:, 2, 0] - T[:, 0, 0]) * (T[:, 1, 1] - T[:, 0, 1])
            )
            P = np.einsum("qk,tkd->tqd", _TRI_BARY, T)
            pts.append(P.reshape(-1, 2))
            wts.append((_TRI_W[None, :] * area[:, None]).ravel())
            owner.append(np.repeat(self.triangle_cell, 7))
        if not pts:
            return np.empty((0, 2)), np.empty(0), np.empty(0, dtype=np.int64)
        return np.concatenate(pts), np.concatenate(wts), np.concatenate(owner)


def _children(boxes: FloatArray) -> FloatArray:
    """The four quarters of each box, shape (n, 4, 4)."""
    u0, v0, u1, v1 = boxes.T
    um, vm = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    return np.stack(
        [
            np.stack([u0, v0, um, vm], -1),
            np.stack([um, v0, u1, vm], -1),
            np.stack([u0, vm, um, v1], -1),
            np.stack([um, vm, u1, v1], -1),
        ],
        axis=1,
    )


class _Integrand:
    """``|Su x Sv|`` and ``|Su x Sv| / w_max`` at points; counts evaluations."""

    def __init__(self, strip: "StripModel", samples: int):
        self.strip, self.samples, self.evaluations = strip, samples, 0

    def __call__(self, uv: FloatArray) -> tuple[FloatArray, FloatArray]:
        if len(uv) == 0:
            return np.empty(0), np.empty(0)
        u, v = uv[:, 0], uv[:, 1]
        d = self.strip.surface.derivatives(u, v, order=1)
        jac = np.linalg.norm(np.cross(d.Su, d.Sv), axis=-1)
        _, w = self.strip.best_direction(u, v, samples=self.samples)
        self.evaluations += len(uv)
        bad = ~np.isfinite(w) | ~(w > 0)
        if bad.any():
            check = getattr(self.strip, "check_gouge_free", None)
            if check is not None:
                check(u[bad], v[bad])  # raises with the place and a smaller radius
            k = np.flatnonzero(bad)[0]
            raise InputError(
                f"the strip width is undefined at (u, v) = ({u[k]:.6g}, {v[k]:.6g}); the lower bound needs it everywhere",
                source=getattr(self.strip, "source", None),
            )
        return jac, jac / w


def _integrate(cells: _Cells, f: _Integrand) -> tuple[FloatArray, FloatArray]:
    """Per-cell integrals of the area element and of dA / w_max."""
    pts, wts, owner = cells.points()
    jac, g = f(pts)
    n = len(cells.boxes)
    return np.bincount(owner, wts * jac, n), np.bincount(owner, wts * g, n)


def _initial_boxes(region: Region, n: int) -> FloatArray:
    """The first, uniform level: ``n`` x ``n`` cells over the region's bounds, those touching it."""
    u0, v0, u1, v1 = region.bounds
    cu = np.linspace(u0, u1, n + 1)
    cv = np.linspace(v0, v1, n + 1)
    U0, V0 = np.meshgrid(cu[:-1], cv[:-1], indexing="ij")
    U1, V1 = np.meshgrid(cu[1:], cv[1:], indexing="ij")
    first = _Cells(np.stack([U0.ravel(), V0.ravel(), U1.ravel(), V1.ravel()], -1), region)
    return first.boxes[first.keep]


@dataclass
class _Leaves:
    """The leaves of the quadtree: each box's own estimate and, once evaluated, its four children's.

    Comparing the two is the error estimate that decides which leaves to split.
    """

    boxes: FloatArray
    value: FloatArray
    kid_area: FloatArray
    kid_value: FloatArray
    kid_keep: NDArray[np.bool_]

    @classmethod
    def start(cls, boxes: FloatArray, value: FloatArray) -> "_Leaves":
        n = len(boxes)
        return cls(boxes, value, np.full((n, 4), np.nan), np.full((n, 4), np.nan), np.zeros((n, 4), bool))

    def evaluate_children(self, region: Region, f: "_Integrand") -> None:
        """Integrate the children of the leaves that do not know theirs yet."""
        todo = np.flatnonzero(np.isnan(self.kid_value[:, 0]))
        if todo.size:
            kids = _Cells(_children(self.boxes[todo]).reshape(-1, 4), region)
            a, g = _integrate(kids, f)
            self.kid_area[todo], self.kid_value[todo] = a.reshape(-1, 4), g.reshape(-1, 4)
            self.kid_keep[todo] = kids.keep.reshape(-1, 4)

    def split(self, refine: NDArray[np.bool_]) -> None:
        """Replace the ``refine`` leaves by their children inside the region (estimates known)."""
        keep = self.kid_keep[refine]
        n_new = int(keep.sum())
        self.boxes = np.concatenate([self.boxes[~refine], _children(self.boxes[refine])[keep]])
        self.value = np.concatenate([self.value[~refine], self.kid_value[refine][keep]])
        self.kid_area = np.concatenate([self.kid_area[~refine], np.full((n_new, 4), np.nan)])
        self.kid_value = np.concatenate([self.kid_value[~refine], np.full((n_new, 4), np.nan)])
        self.kid_keep = np.concatenate([self.kid_keep[~refine], np.zeros((n_new, 4), bool)])


def lower_bound(
    strip: "StripModel",
    region: Region,
    *,
    rel_tol: float = 0.005,
    samples: int = 36,
    initial_cells: int = 16,
    max_evaluations: int = 2_000_000,
) -> dict[str, Any]:
    """``integral of dA / w_max`` over ``region`` by adaptive quadrature.

    Parameters
    ----------
    strip : StripModel
        Gives the surface (``strip.surface``) and ``best_direction``.
    region : Region
        The part of the parameter domain to machine.
    rel_tol : float
        Target relative accuracy (the estimate of the error of the coarse
        rule; the returned value, from the finer rule, is better).
    samples : int
        Feed directions sampled per point before refinement (36 = every 5 degrees).
    initial_cells : int
        Cells per side of the first, uniform level over the region's bounds.
    max_evaluations : int
        Stop refining (``converged: False``) after this many integrand points.

    Returns
    -------
    dict
        ``lower_bound_mm``, ``area_mm2`` (surface area of the region),
        ``parameter_area``, ``error_estimate_mm``, ``evaluations``, ``cells``,
        ``levels``, ``converged``, ``rel_tol``.
    """
    f = _Integrand(strip, samples)
    boxes = _initial_boxes(region, initial_cells)
    _, value = _integrate(_Cells(boxes, region), f)
    leaves = _Leaves.start(boxes, value)
    levels, converged = 1, False
    while True:
        leaves.evaluate_children(region, f)
        err = np.abs(leaves.value - leaves.kid_value.sum(axis=1))
        total = leaves.kid_value.sum()
        target = rel_tol * abs(total)
        if err.sum() <= target:
            converged = True
            break
        if f.evaluations >= max_evaluations:
            break
        # Split the cells above a quarter of the equidistributed share of the target.
        leaves.split(err > 0.25 * target / len(err))
        levels += 1
    kid_area, boxes = leaves.kid_area, leaves.boxes
    return {
        "lower_bound_mm": float(total),
        "area_mm2": float(kid_area.sum()),
        "parameter_area": float(region.area),
        "error_estimate_mm": float(err.sum()),
        "evaluations": int(f.evaluations),
        "cells": int(len(boxes)),
        "levels": levels,
        "converged": converged,
        "rel_tol": rel_tol,
    }
