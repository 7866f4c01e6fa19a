"""Lee's flat-end strip edges, one point at a time (compiled).

See :mod:`csfc_cutters.flat` for the geometry. Per point, ``G(t)`` (the lower arc against the
virtual arc) is a trigonometric polynomial of degree 2 with five Fourier coefficients. From the
CC point ``t = pi/2`` each side is scanned over the nodes of a fixed grid of
:data:`GRID_INTERVALS` intervals over the circle that lie strictly inside the lower arc; the
first node where ``G <= 0`` brackets the edge, and so does the arc's extreme point when ``G <= 0``
there. The bracket is polished by a safeguarded Newton iteration in the half-angle variable
``q = tan(phi / 2)`` (cos and sin of ``t`` are rational in ``q``: no trigonometric calls inside
the loop) to 1e-12 of the bracket or until ``G`` is at rounding level. With no crossing on a side
the extreme point bounds the strip there. The half-width is then the arc on the section to the
edge's radial foot, or to the point before it where the polar angle about the section's centre
peaks (:func:`_measure`).

The scan stops at the first node outside, so a point costs a few dozen multiplications where the
whole grid, evaluated for every point at once with numpy, cost a 5 x 129 matrix row and a dozen
passes over arrays of every point.
"""

from __future__ import annotations

import math

import numpy as np

from csfc_core.stages._numba import njit

#: Intervals of the sampling grid over the full circle (step 2.8 degrees). G has at most four
#: roots on the circle, so only near-tangential pairs of roots closer than one step could be missed.
GRID_INTERVALS = 128
_STEP = 2.0 * math.pi / GRID_INTERVALS
_MID = GRID_INTERVALS // 2  # the node t = pi/2 (the CC point)
_THETA = -0.5 * np.pi + np.arange(GRID_INTERVALS + 1) * _STEP
_COS, _SIN = np.cos(_THETA), np.sin(_THETA)
_COS[_MID], _SIN[_MID] = 0.0, 1.0  # exact values at the CC node
#: Newton steps at most (each at least halves the bracket when it falls back to bisection).
_NEWTON_STEPS = 60


def lee_halfwidths(r: float, kappa, h: float, lead, tilt) -> tuple[np.ndarray, np.ndarray]:
    """Left and right half-widths (arc lengths) of the flat-end strip; 1-D float arrays of equal
    length (finite: :meth:`~csfc_cutters.flat.FlatCutter.strip_halfwidths` masks the rest)."""
    kappa, lead, tilt = (np.ascontiguousarray(a, dtype=np.float64) for a in (kappa, lead, tilt))
    out = np.empty((2, kappa.size))
    _halfwidths(float(r), kappa, float(h), lead, tilt, _THETA, _COS, _SIN, out)
    return out[0], out[1]


@njit(cache=True, nogil=True, error_model="numpy")
def _halfwidths(r, kappa, h, lead, tilt, theta, cos_t, sin_t, out):  # pragma: no cover - compiled
    C = np.empty(5)
    for p in range(kappa.size):
        k = kappa[p]
        cl, sl, cw, sw = math.cos(lead[p]), math.sin(lead[p]), math.cos(tilt[p]), math.sin(tilt[p])
        alpha, beta, gamma = r * cw, r * cl * sw, r * sl
        delta = beta * beta + gamma * gamma
        C[0] = k * (0.5 * alpha * alpha + 1.5 * delta - h * h) - 2.0 * gamma + 2.0 * h
        C[1] = -2.0 * k * alpha * beta
        C[2] = 2.0 * gamma - 2.0 * k * delta
        C[3] = 0.5 * k * (alpha * alpha - delta)
        C[4] = k * alpha * beta
        noise = 4e-16 * (abs(C[0]) + abs(C[1]) + abs(C[2]) + abs(C[3]) + abs(C[4]))
        # Extreme points of the lower arc: t0* in (-pi/2, pi/2) (left), t1* = t0* + pi (right).
        t0 = math.atan2(cl * sw, cw)
        norm = math.hypot(cw, cl * sw)
        c0, s0 = cw / norm, cl * sw / norm
        x = (t0 + 0.5 * math.pi) / _STEP
        # Grid nodes strictly inside (t0*, pi/2) on the left and (pi/2, t1*) on the right.
        n_left = max(_MID - 1 - int(math.floor(x)), 0)
        n_right = max(int(math.ceil(x)) - 1, 0)
        out[0, p] = _side(r, k, cl, sl, cw, sw, C, noise, -1, n_left, c0, s0, t0, theta, cos_t, sin_t)
        if sw == 0.0:  # without tilt the lower arc is symmetric about the CC point
            out[1, p] = out[0, p]
        else:
            out[1, p] = _side(r, k, cl, sl, cw, sw, C, noise, 1, n_right, -c0, -s0, t0 + math.pi,
                              theta, cos_t, sin_t)


@njit(cache=True, nogil=True, error_model="numpy")
def _g(C, c, s):  # pragma: no cover - compiled
    return C[0] + C[1] * c + C[2] * s + C[3] * (c * c - s * s) + C[4] * (2.0 * s * c)


@njit(cache=True, nogil=True, error_model="numpy")
def _side(r, k, cl, sl, cw, sw, C, noise, direction, count, c_end, s_end, t_end,
          theta, cos_t, sin_t):  # pragma: no cover - compiled
    """Half-width on one side (``direction`` -1: left, 1: right)."""
    a = _MID  # the last node inside the tolerance (the CC node, G > 0, to start with)
    g_a = _g(C, cos_t[a], sin_t[a])
    crossed = False
    for j in range(1, count + 1):
        node = _MID + direction * j
        g_node = _g(C, cos_t[node], sin_t[node])
        if g_node <= 0.0:
            crossed = True
            break
        a, g_a = node, g_node
    if crossed:
        width, g_b = _STEP, g_node
    else:
        g_b = _g(C, c_end, s_end)
        width = abs(t_end - theta[a])
    if crossed or g_b <= 0.0:
        c_edge, s_edge = _refine(C, cos_t[a], sin_t[a], width, direction, g_a, g_b, noise)
    else:  # no crossing: the extreme point bounds the strip
        c_edge, s_edge = c_end, s_end
    return _measure(r, k, cl, sl, cw, sw, c_edge, s_edge, direction)


@njit(cache=True, nogil=True, error_model="numpy")
def _rational(q, ca, sa, direction):  # pragma: no cover - compiled
    """cos and sin of ``a + direction * 2 atan(q)`` from cos a, sin a."""
    q2 = q * q
    inv = 1.0 / (1.0 + q2)
    cphi, sphi = (1.0 - q2) * inv, 2.0 * q * inv
    return ca * cphi - direction * sa * sphi, sa * cphi + direction * ca * sphi


@njit(cache=True, nogil=True, error_model="numpy")
def _refine(C, ca, sa, width, direction, g_a, g_b, noise):  # pragma: no cover - compiled
    """Root of G in the bracket from angle ``a`` (G > 0) over ``width`` in ``direction``:
    safeguarded Newton in ``q = tan(phi / 2)``, regula falsi start. Returns cos t, sin t."""
    hi = math.tan(0.5 * width)
    lo = 0.0
    q = hi * g_a / (g_a - g_b)
    tol = 1e-12 * hi
    for _ in range(_NEWTON_STEPS):
        c, s = _rational(q, ca, sa, direction)
        c2, s2 = c * c - s * s, 2.0 * s * c
        g = C[0] + C[1] * c + C[2] * s + C[3] * c2 + C[4] * s2
        dg = -C[1] * s + C[2] * c - 2.0 * C[3] * s2 + 2.0 * C[4] * c2
        if g > 0.0:
            lo = q
        else:
            hi = q
        step = q - g / (dg * direction * 2.0 / (1.0 + q * q))
        q_new = step if lo <= step <= hi else 0.5 * (lo + hi)  # a NaN step bisects
        done = abs(q_new - q) <= tol or abs(g) <= noise
        q = q_new
        if done:
            break
    return _rational(q, ca, sa, direction)


@njit(cache=True, nogil=True, error_model="numpy")
def _arc(Y, Z, kappa):  # pragma: no cover - compiled
    """:func:`csfc_cutters._common.surface_arc` of one point."""
    k = abs(kappa)
    if k > 1e-200:
        return math.atan2(k * abs(Y), 1.0 - kappa * Z) / k
    return abs(Y)


@njit(cache=True, nogil=True, error_model="numpy")
def _measure(r, k, cl, sl, cw, sw, c_edge, s_edge, direction):  # pragma: no cover - compiled
    """Half-width: the arc to the radial foot of the edge, or of the point before it where the
    polar angle about the section's centre peaks.

    Rays from the centre of the osculating circle that meet the lower arc before the edge all
    meet it within tolerance, so the strip reaches the largest polar angle on the arc up to the
    edge. With ``q = |Y| / (1 - kappa Z)`` (the tangent of that angle over ``|kappa|``), ``dq/dt``
    outwards has the sign of ``D(t) = kappa g a - b cos t + (1 - kappa g) a sin t``
    (``a = r cos om``, ``b = r cos lam sin om``, ``g = r sin lam``), which is ``a > 0`` at the CC
    point. On a concave or flat section q only grows along the lower arc (|Y| and Z both grow).
    On a convex one D < 0 on an arc longer than pi, so on each side D changes sign at most once:
    q peaks at the root ``t_c`` of D, and only an edge with ``D < 0`` lies beyond it.
    """
    Y, Z = abs(r * (cw * c_edge - cl * sw * (1.0 - s_edge))), r * sl * (1.0 - s_edge)
    arc = _arc(Y, Z, k)
    a, b, g = r * cw, r * cl * sw, r * sl
    if not (k < 0.0 and k * g * a - b * c_edge + (1.0 - k * g) * a * s_edge < 0.0):
        return arc
    a1 = (1.0 - k * g) * a  # D = k g a + amp sin(t - phi0)
    amp = math.hypot(a1, b)
    phi0, shift = math.atan2(b, a1), math.asin(-k * g * a / amp)
    # D falls through zero going outwards at phi0 + shift (left, t decreasing) or
    # phi0 + pi - shift (right, t increasing).
    t = phi0 + shift if direction < 0 else phi0 + math.pi - shift
    ct, st = math.cos(t), math.sin(t)
    Yc, Zc = abs(r * (cw * ct - cl * sw * (1.0 - st))), r * sl * (1.0 - st)
    return max(arc, _arc(Yc, Zc, k))
