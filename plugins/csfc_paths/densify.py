"""Chord-tolerance densification of a CC polyline on the surface.

The machine moves in straight lines between consecutive points, while the
path should follow the surface. Between two CC points ``a`` and ``b`` the
intended curve is ``S((1 - t) a + t b)``, the image of the straight
parametric segment. Its deviation from the straight 3-D chord ``S(a) S(b)``
is sampled at ``t = 1/4, 1/2, 3/4``; while it exceeds the tolerance (with a
10 % margin for the unsampled part) the parametric midpoint is inserted and
both halves are tested again. All intervals of one bisection level are
evaluated in one vectorised surface call.

The chord tolerance comes from :attr:`PathRequest.chord_tolerance`; a job
typically sets it to a fraction of the scallop height (e.g. one tenth), so
that the chord error stays small against the cusp the cutter leaves.

Examples
--------
A quarter of a cylinder of radius 10 needs 8 chords for 0.1 mm
(the sagitta of a chord of angle ``phi`` is ``r (1 - cos(phi / 2))``):

>>> import numpy as np
>>> from csfc_core.contracts.geometry import Derivatives, Surface
>>> class Cylinder(Surface):
...     domain = ((0.0, np.pi / 2), (0.0, 1.0))
...     def derivatives(self, u, v, order=2):
...         u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
...         S = np.stack([10 * np.cos(u), 10 * np.sin(u), v], -1)
...         Su = np.stack([-10 * np.sin(u), 10 * np.cos(u), 0 * u], -1)
...         Sv = np.stack([0 * u, 0 * u, 1 + 0 * u], -1)
...         return Derivatives(S, Su, Sv)
>>> uv, original = densify_uv(Cylinder(), np.array([[0.0, 0.5], [np.pi / 2, 0.5]]), 0.1)
>>> len(uv) - 1, int(original.sum())
(8, 2)
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.geometry import Surface

FloatArray = NDArray[np.float64]

#: Fractions of an interval where the deviation from the chord is sampled.
SAMPLES = np.array([0.25, 0.5, 0.75])
#: Accept an interval when the sampled deviation is below this share of the tolerance.
MARGIN = 0.9


def chord_deviation(P0: FloatArray, P1: FloatArray, X: FloatArray) -> FloatArray:
    """Distance from points ``X`` (..., 3) to the segments ``P0 P1`` (..., 3)."""
    d = P1 - P0
    dd = np.einsum("...i,...i->...", d, d)
    t = np.einsum("...i,...i->...", X - P0, d) / np.where(dd > 0, dd, 1.0)
    t = np.clip(t, 0.0, 1.0)
    foot = P0 + t[..., None] * d
    return np.linalg.norm(X - foot, axis=-1)


def densify_uv(surface: Surface, uv: FloatArray, tolerance: float, max_depth: int = 16) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Insert parametric midpoints until every chord is within ``tolerance``.

    Parameters
    ----------
    surface : Surface
    uv : (k, 2) array
        The CC polyline in parameters.
    tolerance : float
        Largest allowed distance (mm) between a chord and the surface curve.
    max_depth : int
        At most ``2**max_depth - 1`` points are inserted into one segment.

    Returns
    -------
    uv : (k', 2) array
        The densified polyline (the input points are kept, in order).
    original : (k',) bool
        True at the input points.
    """
    uv = np.asarray(uv, dtype=float)
    k = len(uv)
    if k < 2 or not tolerance > 0:
        return uv.copy(), np.ones(k, bool)
    P = surface.point(uv[:, 0], uv[:, 1])
    seg = np.arange(k - 1)
    t0, t1 = np.zeros(k - 1), np.ones(k - 1)
    P0, P1 = P[:-1], P[1:]
    added_seg, added_t = [], []
    for _ in range(max_depth):
        if len(seg) == 0:
            break
        a, b = uv[seg], uv[seg + 1]
        ts = t0[:, None] + SAMPLES[None, :] * (t1 - t0)[:, None]  # (m, 3)
        q = a[:, None, :] + ts[..., None] * (b - a)[:, None, :]
        X = surface.point(q[..., 0], q[..., 1])
        err = chord_deviation(P0[:, None, :], P1[:, None, :], X).max(axis=1)
        split = err > MARGIN * tolerance
        if not split.any():
            break
        seg, t0, t1, P0, P1, Xm, tm = (
            seg[split], t0[split], t1[split], P0[split], P1[split], X[split, 1], ts[split, 1]
        )
        added_seg.append(seg)
        added_t.append(tm)
        # Both halves go to the next level; the midpoint is already evaluated.
        seg = np.concatenate([seg, seg])
        t0, t1 = np.concatenate([t0, tm]), np.concatenate([tm, t1])
        P0, P1 = np.concatenate([P0, Xm]), np.concatenate([Xm, P1])
    if not added_seg:
        return uv.copy(), np.ones(k, bool)
    s_all = np.concatenate([np.arange(k)] + added_seg)
    t_all = np.concatenate([np.zeros(k)] + added_t)
    order = np.lexsort((t_all, s_all))
    s_all, t_all = s_all[order], t_all[order]
    nxt = np.minimum(s_all + 1, k - 1)
    out = uv[s_all] + t_all[:, None] * (uv[nxt] - uv[s_all])
    return out, t_all == 0.0
