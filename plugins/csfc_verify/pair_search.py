"""Sample-pose pairs of the N-buffer, found in a uniform grid of axis points (compiled).

:class:`~csfc_verify.nbuffer.PoseIndex` puts points on each sub-pose's axis every ``delta``
(levels ``0 .. top``) and pairs a sample with pose ``k`` when

* the sample lies within ``reach`` of the axis point ``(k, level)``,
* its axial coordinate ``z0`` rounds to that level (``level = clip(round(z0 / delta), 0, top)``),
  so that each (sample, pose) pair is found once, and
* its distance from the axis is at most ``lateral``.

A kd-tree's ``sparse_distance_matrix`` found the candidates in C but handed them back as arrays
that numpy then gathered from twelve times and sorted: most of a verification's time. Here the
axis points are sorted into cubic cells (a third of ``reach``), and one compiled loop per sample
looks at the cells its sphere of radius ``reach`` meets, applies the three rules and writes each kept pair's four dot
products at once, sorted by sample and then pose (what the local minima along the motion need).
The rules are the same, so the pairs are the same.

Examples
--------
Two upright poses 1 mm apart; a sample 2 mm from the first is within ``lateral = 2.5`` of it only:

>>> import numpy as np
>>> tips = np.array([[0.0, 0, 0], [4.0, 0, 0]])
>>> axes = np.array([[0.0, 0, 1], [0.0, 0, 1]])
>>> grid = AxisGrid(tips, axes, delta=2.5, levels=2, reach=2.8)
>>> i, k, z0, za, dn, dd = grid.pairs(np.array([[2.0, 0, 0]]), np.array([[0.0, 0, 1]]), lateral=2.5)
>>> i.tolist(), k.tolist(), dd.tolist()
([0, 0], [0, 1], [4.0, 4.0])
"""

from __future__ import annotations

import numpy as np
from csfc_core.stages._numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Cells per ``reach``: a sample looks at the cells that its sphere of radius ``reach`` meets.
#: Finer cells hug the sphere closer, at the cost of more ranges to look up: on a plane with
#: zigzag tracks, 3 took 0.10 s for 2.0 million pairs where 2 took 0.13 s and 6 took 0.14 s.
CELLS_PER_REACH = 3
#: Most cells in the table of cells (8 bytes each).
MAX_CELLS = 4_000_000


class AxisGrid:
    """Points ``tip + level * delta * axis`` (``level < levels``) of each pose, in cubic cells
    of side ``reach / CELLS_PER_REACH``."""

    def __init__(self, tips: FloatArray, axes: FloatArray, *, delta: float, levels: int, reach: float):
        self.tips = np.ascontiguousarray(tips, dtype=np.float64)
        self.axes = np.ascontiguousarray(axes, dtype=np.float64)
        self.delta, self.levels, self.reach = float(delta), int(levels), float(reach)
        heights = np.arange(self.levels) * self.delta
        points = (self.tips[:, None, :] + heights[None, :, None] * self.axes[:, None, :]).reshape(-1, 3)
        self.origin = points.min(axis=0) if len(points) else np.zeros(3)
        extent = points.max(axis=0) - self.origin if len(points) else np.zeros(3)
        # Cells of reach / CELLS_PER_REACH, coarser where the table of cells would be too large.
        cell = self.reach / CELLS_PER_REACH
        cell = max(cell, float(np.prod(extent + cell)) ** (1.0 / 3.0) / MAX_CELLS ** (1.0 / 3.0))
        self.cell = cell
        self.within = int(np.ceil(self.reach / cell))  # cells a sample looks beyond its own
        ijk = np.floor((points - self.origin) / cell).astype(np.int64)
        self.dims = np.floor(extent / cell).astype(np.int64) + 1
        key = ijk[:, 0] + self.dims[0] * (ijk[:, 1] + self.dims[1] * ijk[:, 2])
        order = np.argsort(key, kind="stable")  # by cell, then by pose and level
        self.points = np.ascontiguousarray(points[order])  # read in cell order: contiguous
        self.index = order.astype(np.int64)
        # Where each cell's points start in that order (cell c holds start[c] .. start[c + 1]).
        self.start = np.searchsorted(key[order], np.arange(int(np.prod(self.dims)) + 1)).astype(np.int64)

    def pairs(self, P: FloatArray, N: FloatArray, *, lateral: float) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(i, k, z0, za, dn, dd)`` of every pair, sorted by sample ``i`` and then pose ``k``."""
        P = np.ascontiguousarray(P, dtype=np.float64)
        N = np.ascontiguousarray(N, dtype=np.float64)
        if len(P) == 0 or len(self.points) == 0:
            empty_i, empty_f = np.empty(0, np.int64), np.empty(0)
            return empty_i, empty_i, empty_f, empty_f, empty_f, empty_f
        i, k, z0, za, dn, dd = _pairs(P, N, self.points, self.tips, self.axes, self.start, self.index, self.origin,
                                      self.dims, self.cell, self.within, self.reach, self.delta, self.levels, float(lateral))
        return i, k, z0, za, dn, dd


@njit(cache=True, nogil=True)
def _kept(p0, p1, p2, t, points, index, tips, axes, reach2, delta, levels, lateral2):
    """Pose of the ``t``-th axis point in cell order if it pairs with the sample ``p``, else -1;
    and ``d = p - tip``."""
    q0, q1, q2 = points[t, 0] - p0, points[t, 1] - p1, points[t, 2] - p2
    if q0 * q0 + q1 * q1 + q2 * q2 > reach2:
        return -1, 0.0, 0.0, 0.0, 0.0
    j = index[t]
    k = j // levels
    d0, d1, d2 = p0 - tips[k, 0], p1 - tips[k, 1], p2 - tips[k, 2]
    z0 = d0 * axes[k, 0] + d1 * axes[k, 1] + d2 * axes[k, 2]
    if d0 * d0 + d1 * d1 + d2 * d2 - z0 * z0 > lateral2:
        return -1, 0.0, 0.0, 0.0, 0.0
    if levels > 1:
        own = np.floor(z0 * (1.0 / delta) + 0.5)
        own = min(max(own, 0.0), levels - 1.0)
        if int(own) != j - k * levels:
            return -1, 0.0, 0.0, 0.0, 0.0
    return k, d0, d1, d2, z0


@njit(cache=True, nogil=True)
def _ranges(p0, p1, p2, start, origin, dims, cell, w, reach, out):
    """Fill ``out`` with the (start, stop) ranges of sorted axis points in the cells that the
    sphere of radius ``reach`` about ``p`` meets: per (y, z) row of cells within ``w`` of the
    sample's, the run of cells along x that the sphere's chord through the row spans (contiguous
    in key order). Returns the number of ranges and the number of points in them."""
    c1 = int(np.floor((p1 - origin[1]) / cell))
    c2 = int(np.floor((p2 - origin[2]) / cell))
    reach2 = reach * reach
    r = 0
    total = 0
    for e2 in range(max(c2 - w, 0), min(c2 + w, dims[2] - 1) + 1):
        z_lo = origin[2] + e2 * cell
        gz = max(0.0, z_lo - p2, p2 - z_lo - cell)  # from p to the row's slab in z
        for e1 in range(max(c1 - w, 0), min(c1 + w, dims[1] - 1) + 1):
            y_lo = origin[1] + e1 * cell
            gy = max(0.0, y_lo - p1, p1 - y_lo - cell)
            rest = reach2 - gy * gy - gz * gz
            if rest < 0.0:
                continue
            half = np.sqrt(rest)
            lo0 = max(int(np.floor((p0 - half - origin[0]) / cell)), 0)
            hi0 = min(int(np.floor((p0 + half - origin[0]) / cell)), dims[0] - 1)
            if lo0 > hi0:
                continue
            base = dims[0] * (e1 + dims[1] * e2)
            a, b = start[base + lo0], start[base + hi0 + 1]
            if b > a:
                out[r, 0] = a
                out[r, 1] = b
                r += 1
                total += b - a
    return r, total


@njit(cache=True, nogil=True)
def _pairs(P, N, points, tips, axes, start, index, origin, dims, cell, w, reach, delta, levels, lateral):
    n = P.shape[0]
    rows = 2 * w + 1
    ranges = np.zeros((n, rows * rows, 2), np.int64)
    used = np.zeros(n, np.int64)
    capacity = 0
    for i in range(n):
        used[i], total = _ranges(P[i, 0], P[i, 1], P[i, 2], start, origin, dims, cell, w, reach, ranges[i])
        capacity += total
    I = np.empty(capacity, np.int64)
    K = np.empty(capacity, np.int64)
    Z0 = np.empty(capacity)
    ZA = np.empty(capacity)
    DN = np.empty(capacity)
    DD = np.empty(capacity)
    reach2, lateral2 = reach * reach, lateral * lateral
    m = 0
    for i in range(n):
        p0, p1, p2 = P[i, 0], P[i, 1], P[i, 2]
        n0, n1, n2 = N[i, 0], N[i, 1], N[i, 2]
        a = m
        for q in range(used[i]):
            for t in range(ranges[i, q, 0], ranges[i, q, 1]):
                k, d0, d1, d2, z0 = _kept(p0, p1, p2, t, points, index, tips, axes, reach2, delta, levels, lateral2)
                if k < 0:
                    continue
                I[m] = i
                K[m] = k
                Z0[m] = z0
                ZA[m] = n0 * axes[k, 0] + n1 * axes[k, 1] + n2 * axes[k, 2]
                DN[m] = d0 * n0 + d1 * n1 + d2 * n2
                DD[m] = d0 * d0 + d1 * d1 + d2 * d2
                m += 1
        # By pose within the sample (each pose is kept at one level only).
        _shell_sort(K, Z0, ZA, DN, DD, a, m)
    return I[:m].copy(), K[:m].copy(), Z0[:m].copy(), ZA[:m].copy(), DN[:m].copy(), DD[:m].copy()


#: Ciura's gaps for Shell sort.
_GAPS = np.array([701, 301, 132, 57, 23, 10, 4, 1], np.int64)


@njit(cache=True, nogil=True)
def _shell_sort(K, Z0, ZA, DN, DD, a, m):
    """Sort ``K[a:m]`` (distinct values) and the four columns with it, in place. (A Shell sort:
    a few lines to compile, and fast for the tens to hundreds of pairs of one sample.)"""
    for gap in _GAPS:
        for x in range(a + gap, m):
            kx, z0x, zax, dnx, ddx = K[x], Z0[x], ZA[x], DN[x], DD[x]
            y = x
            while y - gap >= a and K[y - gap] > kx:
                K[y], Z0[y], ZA[y], DN[y], DD[y] = K[y - gap], Z0[y - gap], ZA[y - gap], DN[y - gap], DD[y - gap]
                y -= gap
            K[y], Z0[y], ZA[y], DN[y], DD[y] = kx, z0x, zax, dnx, ddx
