"""The grid functional's gradient and node Hessians, one cell at a time (compiled).

:class:`~csfc_grids.functional.GridFunctional` defines the terms: per cell, four corner
triangles with edges ``a_k`` (xi) and ``b_k`` (eta), ``J_k = a_k x b_k``, the metric ``G_k``
frozen at the triangle's corner, ``F_k = c_k (a^T G a + b^T G b) / J_k`` and an optional volume
term ``v_k J_k^2``. The minimiser asks for the value and gradient several times per adaptation
step and for the Hessian's 2x2 node blocks once: with numpy each was a few dozen passes over
arrays of the cell count and their temporaries; here one loop over the cells does the four
triangles in registers and adds each edge's derivative to its two end nodes.

The arrays: ``P`` (nx, ny, 2) nodes; ``c`` (4, nx-1, ny-1) the factor ``c_k`` of every
triangle; ``g`` (4, 3, nx-1, ny-1) its metric ``(g11, g12, g22)``; ``vol`` (4, nx-1, ny-1) the
volume weight ``v_k`` (ignored unless ``has_vol``); ``top``, ``right`` (4,) which xi- and
eta-edge each triangle takes, ``roles`` (4, 3, 4) each triangle's nodes as (di, dj, alpha,
beta) (:data:`~csfc_grids.functional.ROLES`). ``value_and_gradient`` adds into ``grad``
(zeros, like ``P``) and returns ``(I_h, True)``, or ``(inf, False)`` as soon as a corner Jacobian
is not positive; ``node_hessians`` adds into ``H`` (zeros, (nx, ny, 2, 2)).
"""

from __future__ import annotations

import numpy as np

from csfc_core.stages._numba import njit

__all__ = ["node_hessians", "value_and_gradient"]


@njit(cache=True, nogil=True, error_model="numpy")
def _triangle(P, g, i, j, k, top, right):  # pragma: no cover - compiled
    """Triangle ``k`` of cell ``(i, j)``: its edges ``a``, ``b``, ``J = a x b``, ``G a``, ``G b`` and
    ``N = a^T G a + b^T G b``."""
    jt, ir = j + top[k], i + right[k]
    ax, ay = P[i + 1, jt, 0] - P[i, jt, 0], P[i + 1, jt, 1] - P[i, jt, 1]
    bx, by = P[ir, j + 1, 0] - P[ir, j, 0], P[ir, j + 1, 1] - P[ir, j, 1]
    g11, g12, g22 = g[k, 0, i, j], g[k, 1, i, j], g[k, 2, i, j]
    Gax, Gay = g11 * ax + g12 * ay, g12 * ax + g22 * ay
    Gbx, Gby = g11 * bx + g12 * by, g12 * bx + g22 * by
    N = ax * Gax + ay * Gay + bx * Gbx + by * Gby
    return ax, ay, bx, by, ax * by - ay * bx, Gax, Gay, Gbx, Gby, N


@njit(cache=True, nogil=True, error_model="numpy")
def value_and_gradient(P, c, g, vol, has_vol, top, right, grad):  # pragma: no cover - compiled
    total = 0.0
    for i in range(P.shape[0] - 1):
        for j in range(P.shape[1] - 1):
            for k in range(4):
                ax, ay, bx, by, J, Gax, Gay, Gbx, Gby, N = _triangle(P, g, i, j, k, top, right)
                if not J > 0.0:
                    return np.inf, False
                inv = c[k, i, j] / J
                F = N * inv
                total += F
                # dF/da = 2 c G a / J - (F / J) dJ/da with dJ/da = (b_y, -b_x), dJ/db = (-a_y, a_x).
                q = F / J
                if has_vol:
                    vJ = vol[k, i, j] * J
                    total += vJ * J
                    q -= 2.0 * vJ
                inv *= 2.0
                dax, day = inv * Gax - q * by, inv * Gay + q * bx
                dbx, dby = inv * Gbx + q * ay, inv * Gby - q * ax
                jt, ir = j + top[k], i + right[k]
                grad[i + 1, jt, 0] += dax
                grad[i + 1, jt, 1] += day
                grad[i, jt, 0] -= dax
                grad[i, jt, 1] -= day
                grad[ir, j + 1, 0] += dbx
                grad[ir, j + 1, 1] += dby
                grad[ir, j, 0] -= dbx
                grad[ir, j, 1] -= dby
    return total, True


@njit(cache=True, nogil=True, error_model="numpy")
def node_hessians(P, c, g, vol, has_vol, top, right, roles, H):  # pragma: no cover - compiled
    """Each block is the Hessian of the node's local energy (the corner triangles that contain
    it), convex where all ``J_k > 0`` (quadratic over linear)."""
    for i in range(P.shape[0] - 1):
        for j in range(P.shape[1] - 1):
            for k in range(4):
                ax, ay, bx, by, J, Gax, Gay, Gbx, Gby, N = _triangle(P, g, i, j, k, top, right)
                g11, g12, g22 = g[k, 0, i, j], g[k, 1, i, j], g[k, 2, i, j]
                invJ = 1.0 / J
                cJ = c[k, i, j] * invJ
                cJ2 = cJ * invJ
                w = 2.0 * N * cJ2 * invJ
                if has_vol:
                    w += 2.0 * vol[k, i, j]
                for r in range(3):
                    di, dj, alpha, beta = roles[k, r, 0], roles[k, r, 1], roles[k, r, 2], roles[k, r, 3]
                    dNx, dNy = 2.0 * (alpha * Gax + beta * Gbx), 2.0 * (alpha * Gay + beta * Gby)
                    dJx, dJy = alpha * by - beta * ay, -alpha * bx + beta * ax
                    s = 2.0 * (alpha * alpha + beta * beta) * cJ
                    n_i, n_j = i + di, j + dj
                    H[n_i, n_j, 0, 0] += s * g11 - 2.0 * cJ2 * dNx * dJx + w * dJx * dJx
                    hxy = s * g12 - cJ2 * (dNx * dJy + dNy * dJx) + w * dJx * dJy
                    H[n_i, n_j, 0, 1] += hxy
                    H[n_i, n_j, 1, 0] += hxy
                    H[n_i, n_j, 1, 1] += s * g22 - 2.0 * cJ2 * dNy * dJy + w * dJy * dJy
