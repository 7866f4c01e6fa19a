"""Fields measured on a lattice of the domain and over feed directions, interpolated (compiled).

The swept strip's factor (:class:`~csfc_core.stages.swept_strip.SweptCorrection`) and the whole
tool's gouge-free lead (:class:`~csfc_core.stages.gouge_free_lead.GougeFreeLead`) are measured
once, at the nodes of a ``(u, v)`` lattice and in ``nd`` feed directions spread over one
``period`` (pi for a factor that holds for both senses of a pass, 2 pi for a lead that does
not). Every strip width the grid generator asks for looks both up, thousands of times per
adaptation step: bilinear between the four lattice nodes round ``(u, v)`` (clamped to the
lattice), linear between the two direction bins round ``theta`` (bins wrap round the period).
With numpy those were two dozen whole-array operations a query; here one compiled loop does
each point in the same order of operations, so the values are the same to the last bit.

Examples
--------
A field that is 1 at direction bin 0 and 3 at bin 1 (of 2, over pi), the same at every node:

>>> import numpy as np
>>> table = np.zeros((2, 2, 2)); table[..., 0] = 1.0; table[..., 1] = 3.0
>>> nodes = np.array([0.0, 1.0])
>>> theta = np.array([0.0, np.pi / 4, np.pi / 2, np.pi])
>>> interpolate(table, nodes, nodes, np.pi, np.full(4, 0.5), np.full(4, 0.5), theta, 0.0).tolist()
[1.0, 2.0, 3.0, 1.0]
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from csfc_core.stages._numba import njit

FloatArray = NDArray[np.float64]


def interpolate(table: FloatArray, u_nodes: FloatArray, v_nodes: FloatArray, period: float,
                u: FloatArray, v: FloatArray, theta: FloatArray, fill: float) -> FloatArray:
    """``table`` (nu, nv, nd) at the points ``(u, v, theta)`` (1-D arrays, broadcast together).

    ``fill`` where a value is not finite: a point off the domain (NaN parameters), a NaN
    direction, or a NaN in the table.
    """
    table = np.ascontiguousarray(table, dtype=np.float64)
    u, v, theta = (np.ascontiguousarray(a, dtype=np.float64).ravel()
                   for a in np.broadcast_arrays(*(np.asarray(a, np.float64) for a in (u, v, theta))))
    out = np.empty(len(u))
    _interpolate(table, np.asarray(u_nodes, np.float64), np.asarray(v_nodes, np.float64), float(period),
                 u, v, theta, float(fill), out)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _cell(nodes, x):  # pragma: no cover - compiled
    """Index ``i`` of the lattice interval ``[nodes[i], nodes[i + 1]]`` for ``x``, clamped to the
    lattice (numpy's ``searchsorted(side="right") - 1``, clipped), and the weight of its end."""
    lo, hi = 0, len(nodes)
    while lo < hi:  # first index with nodes[index] > x
        mid = (lo + hi) // 2
        if nodes[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    i = min(max(lo - 1, 0), len(nodes) - 2)
    w = (x - nodes[i]) / (nodes[i + 1] - nodes[i])
    return i, min(max(w, 0.0), 1.0)


@njit(cache=True, nogil=True, error_model="numpy")
def _interpolate(table, u_nodes, v_nodes, period, u, v, theta, fill, out):  # pragma: no cover - compiled
    nd = table.shape[2]
    for p in range(len(u)):
        if not (math.isfinite(u[p]) and math.isfinite(v[p]) and math.isfinite(theta[p])):
            out[p] = fill
            continue
        i, wu = _cell(u_nodes, u[p])
        j, wv = _cell(v_nodes, v[p])
        x = (theta[p] % period) / (period / nd)
        b0 = int(math.floor(x)) % nd
        b1 = (b0 + 1) % nd
        wb = x - math.floor(x)
        total = 0.0
        for di in range(2):
            fu = wu if di else 1.0 - wu
            for dj in range(2):
                fv = wv if dj else 1.0 - wv
                total += fu * fv * ((1.0 - wb) * table[i + di, j + dj, b0] + wb * table[i + di, j + dj, b1])
        out[p] = total if math.isfinite(total) else fill
