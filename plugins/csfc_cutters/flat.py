"""Flat-end cutter: Lee's machining-strip evaluation (docs/algorithms.md#strip-width-of-a-flat-end).

The bottom rim of radius ``r`` touches the surface at the CC point; swept
along the feed it leaves, in the cross-section plane, the lower arc of the
projected rim, the ellipse

    Y(t) = r [cos om cos t - cos lam sin om (1 - sin t)],
    Z(t) = r sin lam (1 - sin t)

(the CC point is ``t = pi/2``). The strip edge on each side is the first point
of the lower arc, scanned from ``t = pi/2`` towards the extreme points
``t0* = atan(cos lam tan om)`` (left, +y_l) and ``t1* = t0* + pi`` (right),
where the arc leaves the tolerance, i.e. crosses the virtual arc
``G(t) = kappa (Y^2 + Z^2 - h^2) - 2 (Z - h) = 0``. With no crossing on a side,
the extreme point bounds the strip there. Restricting the scan to the lower
arc is essential: a naive root search finds the far intersection. The width
is measured as arc length on the section (see :mod:`csfc_cutters._common`);
on a flat section that is the paper's ``w = |Y(t)|``.

Vectorisation: ``G`` is a trigonometric polynomial of degree 2 in ``t``, so
its five Fourier coefficients per point times a fixed table of
``(1, cos t, sin t, cos 2t, sin 2t)`` samples the whole circle with one matrix
product; the first sign change is bracketed on that grid and polished by a
safeguarded Newton iteration in the half-angle variable (no trigonometric
calls inside the loop) to 1e-12 of a grid step (about 5e-14 rad) or until G
is at rounding level. Without tilt only one side is computed (symmetry).

Examples
--------
>>> from csfc_core.contracts.model import Cutter
>>> import numpy as np
>>> flat = FlatCutter(Cutter("flat", 3.0))
>>> wl, wr = flat.strip_halfwidths(0.0, 0.1, np.radians(5.0), 0.0)
>>> round(float(wl + wr), 2)   # closed form 2 r sqrt(1 - s^2), s = 1 - h / (r sin lam)
4.72
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from csfc_core.contracts.interfaces import CutterModel
from csfc_core.contracts.model import Cutter
from csfc_core.contracts.schema import Schema

from ._common import LENGTH, RADIUS, FloatArray, as_float, pose_from_offsets, surface_arc

#: Intervals of the sampling grid over the full circle (step 2.8 degrees). G has
#: at most four roots on the circle, so only near-tangential pairs of roots
#: closer than one step could be missed.
GRID_INTERVALS = 128
_THETA = -0.5 * np.pi + np.arange(GRID_INTERVALS + 1) * (2.0 * np.pi / GRID_INTERVALS)
_STEP = 2.0 * np.pi / GRID_INTERVALS
_MID = GRID_INTERVALS // 2  # the node t = pi/2 (the CC point)
_BASIS = np.stack([np.ones_like(_THETA), np.cos(_THETA), np.sin(_THETA), np.cos(2 * _THETA), np.sin(2 * _THETA)])
_BASIS[:, _MID] = (1.0, 0.0, 1.0, -1.0, 0.0)  # exact values at the CC node
_COS, _SIN = _BASIS[1], _BASIS[2]
#: Points per batch: the (batch, grid) matrix of G stays a few MB.
CHUNK = 16384


def _coefficients(r: float, kappa, h: float, cl, sl, cw, sw) -> FloatArray:
    """Fourier coefficients (A0, A1, B1, A2, B2) of G(t) per point, shape (N, 5)."""
    alpha, beta, gamma = r * cw, r * cl * sw, r * sl
    delta = beta * beta + gamma * gamma
    return np.stack(
        [
            kappa * (0.5 * alpha * alpha + 1.5 * delta - h * h) - 2.0 * gamma + 2.0 * h,
            -2.0 * kappa * alpha * beta,
            2.0 * gamma - 2.0 * kappa * delta,
            0.5 * kappa * (alpha * alpha - delta),
            kappa * alpha * beta,
        ],
        axis=-1,
    )


def _g_and_slope(C: FloatArray, c: FloatArray, s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """G and dG/dt from the coefficients, given cos t and sin t."""
    c2, s2 = c * c - s * s, 2.0 * s * c
    g = C[:, 0] + C[:, 1] * c + C[:, 2] * s + C[:, 3] * c2 + C[:, 4] * s2
    dg = -C[:, 1] * s + C[:, 2] * c - 2.0 * C[:, 3] * s2 + 2.0 * C[:, 4] * c2
    return g, dg


def _refine(C, ca, sa, width, direction, g_a, g_b):
    """Root of G in the bracket from angle ``a`` (G > 0) over ``width`` in ``direction``.

    Safeguarded Newton in ``q = tan(phi / 2)``, ``t = a + direction * phi``:
    cos and sin of ``t`` are rational in ``q``, so the loop has no
    trigonometric calls. A row stops when its step is below 1e-12 of the
    bracket or G is at rounding level. Returns cos t and sin t at the root.
    """
    hi = np.tan(0.5 * width)
    lo = np.zeros_like(hi)
    q = hi * g_a / (g_a - g_b)  # regula falsi start
    tol = 1e-12 * hi
    noise = 4e-16 * np.abs(C).sum(axis=1)
    active = np.arange(len(q))
    for _ in range(60):
        qa, ha, la = q[active], hi[active], lo[active]
        c, s = _rational(qa, ca[active], sa[active], direction)
        g, dg = _g_and_slope(C[active], c, s)
        inside = g > 0
        la = np.where(inside, qa, la)
        ha = np.where(inside, ha, qa)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = qa - g / (dg * direction * 2.0 / (1.0 + qa * qa))
        ok = (step >= la) & (step <= ha)  # NaN fails too
        q_new = np.where(ok, step, 0.5 * (la + ha))
        q[active], lo[active], hi[active] = q_new, la, ha
        done = (np.abs(q_new - qa) <= tol[active]) | (np.abs(g) <= noise[active])
        active = active[~done]
        if active.size == 0:
            break
    return _rational(q, ca, sa, direction)


def _rational(q, ca, sa, direction):
    """cos and sin of ``a + direction * 2 atan(q)`` from cos a, sin a."""
    q2 = q * q
    inv = 1.0 / (1.0 + q2)
    cphi, sphi = (1.0 - q2) * inv, 2.0 * q * inv
    return ca * cphi - direction * sa * sphi, sa * cphi + direction * ca * sphi


def lee_halfwidths(r: float, kappa, h: float, lead, tilt) -> tuple[FloatArray, FloatArray]:
    """Left and right half-widths (arc lengths) of the flat-end strip, 1-D arrays of equal length."""
    n = kappa.size
    out = np.empty((2, n))
    for start in range(0, n, CHUNK):
        part = slice(start, min(n, start + CHUNK))
        out[:, part] = _lee_chunk(r, kappa[part], h, lead[part], tilt[part])
    return out[0], out[1]


def _lee_chunk(r, kappa, h, lead, tilt):
    cl, sl, cw, sw = np.cos(lead), np.sin(lead), np.cos(tilt), np.sin(tilt)
    C = _coefficients(r, kappa, h, cl, sl, cw, sw)
    # Extreme points of the lower arc: t0* in (-pi/2, pi/2), t1* = t0* + pi.
    t0 = np.arctan2(cl * sw, cw)
    norm = np.hypot(cw, cl * sw)
    c0, s0 = cw / norm, cl * sw / norm
    x = (t0 + 0.5 * np.pi) * (1.0 / _STEP)
    # Only grid nodes on some point's lower arc are sampled (half the circle
    # when the tilt is the same everywhere, the usual case).
    first_node = int(np.clip(np.floor(x.min()), 0, _MID - 1))
    last_node = int(np.clip(np.ceil(x.max()) + _MID, _MID + 1, 2 * _MID))
    # Without tilt the lower arc is symmetric about the CC point: one side will do.
    symmetric = not np.any(tilt)
    if symmetric:
        last_node = _MID
    G = C @ _BASIS[:, first_node : last_node + 1]  # column j is node first_node + j
    outside = G <= 0
    # Grid nodes strictly inside (t0*, pi/2) and (pi/2, t1*) on each side.
    n_left = np.clip(_MID - 1 - np.floor(x), 0, _MID - 1 - first_node).astype(np.int64)
    n_right = np.clip(np.ceil(x) - 1, 0, last_node - _MID - 1).astype(np.int64)
    rows = np.arange(len(kappa))
    mid = _MID - first_node
    widths = []
    sides = [(-1, n_left, c0, s0, t0), (1, n_right, -c0, -s0, t0 + np.pi)]
    for direction, count, c_end, s_end, t_end in sides[:1] if symmetric else sides:
        # Column j of the side is the j-th node after the CC node in this
        # direction; the first node outside overall is the first valid one
        # when it lies within the side's count.
        if direction < 0:
            cols = np.arange(mid - 1, 0, -1)
            first = np.argmax(outside[:, mid - 1 : 0 : -1], axis=1) if mid > 1 else np.zeros(len(rows), np.int64)
        else:
            cols = np.arange(mid + 1, G.shape[1])
            first = np.argmax(outside[:, mid + 1 :], axis=1) if len(cols) else np.zeros(len(rows), np.int64)
        cols = cols if len(cols) else np.array([mid])
        b_col = cols[np.minimum(first, len(cols) - 1)]
        on_grid = outside[rows, b_col] & (first < count)
        # Bracket start: the node before (the CC node for j = 0), or the last
        # valid node when the crossing lies between it and the extreme point.
        last_good = np.where(on_grid, first - 1, count - 1)
        a_col = np.where(last_good >= 0, cols[np.clip(last_good, 0, len(cols) - 1)], mid)
        g_end, _ = _g_and_slope(C, c_end, s_end)
        need = np.flatnonzero(on_grid | (g_end <= 0))
        c_edge, s_edge = c_end.copy(), s_end.copy()  # no crossing: the extreme point
        if need.size:
            a, grid = a_col[need] + first_node, on_grid[need]
            width = np.where(grid, _STEP, np.abs(t_end[need] - _THETA[a]))
            g_b = np.where(grid, G[need, b_col[need]], g_end[need])
            c_edge[need], s_edge[need] = _refine(C[need], _COS[a], _SIN[a], width, direction, G[need, a_col[need]], g_b)
        widths.append(_measure(r, kappa, cl, sl, cw, sw, c_edge, s_edge, direction))
    return widths + widths if symmetric else widths


def _point(r, cl, sl, cw, sw, c, s):
    return np.abs(r * (cw * c - cl * sw * (1.0 - s))), r * sl * (1.0 - s)


def _measure(r, kappa, cl, sl, cw, sw, c_edge, s_edge, direction):
    """Half-width: the arc to the radial foot of the edge, or of the point
    before it where the polar angle about the section's centre peaks.

    Rays from the centre of the osculating circle that meet the lower arc
    before the edge all meet it within tolerance, so the strip reaches the
    largest polar angle on the arc up to the edge. With
    ``q = |Y| / (1 - kappa Z)`` (the tangent of that angle over ``|kappa|``),
    ``dq/dt`` outwards has the sign of
    ``D(t) = kappa g a - b cos t + (1 - kappa g) a sin t``
    (``a = r cos om``, ``b = r cos lam sin om``, ``g = r sin lam``), which is
    ``a > 0`` at the CC point. On a concave or flat section q only grows
    along the lower arc (|Y| and Z both grow). On a convex one D < 0 on an arc
    longer than pi, so on each side D changes sign at most once: q peaks at
    the root ``t_c`` of D, and only an edge with ``D < 0`` lies beyond it.
    """
    Y, Z = _point(r, cl, sl, cw, sw, c_edge, s_edge)
    arc = surface_arc(Y, Z, kappa)
    a, b, g = r * cw, r * cl * sw, r * sl
    beyond = (kappa < 0) & (kappa * g * a - b * c_edge + (1.0 - kappa * g) * a * s_edge < 0)
    if not beyond.any():
        return arc
    i = np.flatnonzero(beyond)
    k, a, b, g = kappa[i], a[i], b[i], g[i]
    a1 = (1.0 - k * g) * a  # D = k g a + amp sin(t - phi0)
    amp = np.hypot(a1, b)
    phi0, shift = np.arctan2(b, a1), np.arcsin(-k * g * a / amp)
    # D falls through zero going outwards at phi0 + shift (left, t decreasing)
    # or phi0 + pi - shift (right, t increasing).
    theta = phi0 + shift if direction < 0 else phi0 + np.pi - shift
    Yc, Zc = _point(r, cl[i], sl[i], cw[i], sw[i], np.cos(theta), np.sin(theta))
    arc[i] = np.maximum(arc[i], surface_arc(Yc, Zc, k))
    return arc


class FlatCutter(CutterModel):
    """Flat-end (cylindrical) cutter of radius ``r``."""

    name = "flat"
    description = "Flat-end cutter: Lee's machining strip of the inclined bottom rim."
    options = Schema([RADIUS, LENGTH])

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "FlatCutter":
        o = cls.options.validate(options, source=None, section="cutter")
        return cls(Cutter("flat", radius=o["radius"], corner_radius=0.0, length=o["length"]))

    @property
    def radius(self) -> float:
        return self.cutter.radius

    def strip_halfwidths(self, kappa: ArrayLike, scallop: float, lead: ArrayLike, tilt: ArrayLike):
        """Left and right strip widths (mm) as arc lengths on the surface section.

        NaN where the concave section is tighter than the cutter
        (``r kappa >= 1``): no inclination avoids gouging there.
        """
        kappa, lead, tilt = as_float(kappa, lead, tilt)
        shape = kappa.shape
        k, lam, om = kappa.ravel(), lead.ravel(), tilt.ravel()
        bad = ~(self.radius * k < 1.0) | ~np.isfinite(lam) | ~np.isfinite(om)
        if bad.any():  # keep the kernel's index arithmetic finite; masked below
            k, lam, om = (np.where(bad, 0.0, a) for a in (k, lam, om))
        wl, wr = lee_halfwidths(self.radius, k, float(scallop), lam, om)
        wl, wr = np.where(bad, np.nan, wl), np.where(bad, np.nan, wr)
        return wl.reshape(shape), wr.reshape(shape)

    def min_lead(self, k_max: ArrayLike) -> np.ndarray:
        """``asin(r k_max)`` for a concave section, 0 if convex, NaN if ``r k_max >= 1``.

        The rim then stays above the osculating surface in every direction
        (docs/algorithms.md#gouge-free-lead); the tilt does not change that, as ``Rz(om)``
        turns the whole pose about the normal through the CC point.
        """
        rk = self.radius * np.maximum(np.asarray(k_max, dtype=float), 0.0)
        with np.errstate(invalid="ignore"):
            return np.where(rk < 1.0, np.arcsin(np.minimum(rk, 1.0)), np.nan)

    def tool_pose(self, cc, normal, feed, lead, tilt):
        """Tip = centre of the bottom disc, ``cc - r e1`` (the rim point at t = pi/2 is the CC point)."""
        return pose_from_offsets(cc, normal, feed, lead, tilt, self.radius, 0.0)
