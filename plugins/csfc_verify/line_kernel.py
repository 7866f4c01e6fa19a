"""The N-buffer's inner loop, compiled: each sample's lines against its poses, the minimum and
its refinement on the continuous motion.

:meth:`csfc_verify.nbuffer.MaterialModel.remaining` does, per sample and with the pairs of
:mod:`.pair_search` (sorted by pose):

1. the entry and exit of its line into each pose's tool (:mod:`csfc_core.stages.tool_solid`,
   whose numpy functions are the reference this module follows operation by operation, NaN
   and infinity included: ``np.fmin`` / ``np.fmax`` skip a NaN, ``np.minimum`` / ``np.maximum``
   keep it);
2. the smallest entry within the examined window, and the first pose that gives it;
3. the local minima along the motion within ``step`` of it, each refined by golden-section
   search on the moves either side (tip linear, axis the normalised lerp, as
   :func:`csfc_verify.motion.interpolate`).

Written as numpy it made and gathered arrays of every pair several times over; here each pair is
a few dozen flops in registers. ``error_model="numpy"``: a division by zero gives an infinity or
NaN, as numpy does, instead of raising.
"""

from __future__ import annotations

import math

import numpy as np

from csfc_core.stages._numba import njit

#: Cutter shapes (:attr:`ToolSolid.shape`).
FLAT, BALL, BULL = 0, 1, 2
SHAPES = {"flat": FLAT, "ball": BALL, "bull": BULL}

_INF = math.inf
#: As in :mod:`csfc_core.stages.tool_solid`.
_PARALLEL = 1e-12
_NEWTON_STEPS = 40
_NEWTON_TOL = 1e-10
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
#: Differences of entry parameters below this (mm) are rounding, not shape.
_PLATEAU = 1e-9

_jit = njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _fmin(a, b):
    if a != a:
        return b
    if b != b:
        return a
    return a if a <= b else b


@_jit
def _fmax(a, b):
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


@_jit
def _minimum(a, b):
    if a != a or b != b:
        return math.nan
    return a if a <= b else b


@_jit
def _maximum(a, b):
    if a != a or b != b:
        return math.nan
    return a if a >= b else b


@_jit
def _quadratic(A, B, C):
    """``tool_solid.quadratic_interval`` for one line."""
    disc = B * B
    disc -= A * C
    miss = disc < 0.0
    if miss:
        disc = 0.0
    q = math.copysign(math.sqrt(disc), B)
    q += B
    q = -q
    r1 = q / A
    r2 = C / q
    lo = _fmin(r1, r2)
    hi = _fmax(r1, r2)
    if A < _PARALLEL:
        miss = C > 0.0
        lo = -_INF
        hi = _INF
    if miss:
        return _INF, -_INF
    return lo, hi


@_jit
def _slab(z0, za, z_lo, z_hi):
    inv = 1.0 / za
    s1 = (z_lo - z0) * inv
    s2 = (z_hi - z0) * inv
    lo, hi = _fmin(s1, s2), _fmax(s1, s2)
    if abs(za) < 1e-15:
        inside = (z0 >= z_lo) and (z0 <= z_hi)
        return (-_INF, _INF) if inside else (_INF, -_INF)
    return lo, hi


@_jit
def _intersect(a0, a1, b0, b1):
    lo, hi = _maximum(a0, b0), _minimum(a1, b1)
    if lo > hi:
        return _INF, -_INF
    return lo, hi


@_jit
def _cylinder(z0, za, dn, dd, radius, z_lo, z_hi):
    A = _maximum(1.0 - za * za, 0.0)
    s0, s1 = _quadratic(A, dn - z0 * za, dd - z0 * z0 - radius * radius)
    t0, t1 = _slab(z0, za, z_lo, z_hi)
    return _intersect(s0, s1, t0, t1)


@_jit
def _sphere(z0, za, dn, dd, height, radius):
    en = dn - height * za
    ee = dd - 2.0 * height * z0 + height * height
    return _quadratic(1.0, en, ee - radius * radius)


@_jit
def _g_and_slope(s, A, B, C, h0, za, disc_radius, offset):
    rho = math.sqrt(_maximum(A * s * s + 2.0 * B * s + C, 0.0))
    e = _maximum(rho - disc_radius, 0.0)
    h = h0 + s * za
    dist = math.sqrt(h * h + e * e)
    safe_rho = rho if rho > 0.0 else 1.0
    slope = (h * za + e * (A * s + B) / safe_rho) / dist if dist > 0.0 else 0.0
    return dist - offset, slope


@_jit
def _newton(start, direction, A, B, C, h0, za, disc_radius, offset):
    if not math.isfinite(start):
        return math.nan
    s = start
    for _ in range(_NEWTON_STEPS):
        g, slope = _g_and_slope(s, A, B, C, h0, za, disc_radius, offset)
        if g <= _NEWTON_TOL:
            return s
        if direction * slope >= 0.0:  # moving in `direction` g must decrease: the minimum was passed
            return math.nan
        s = s - g / slope
    return math.nan


@_jit
def _disc_offset(z0, za, dn, dd, disc_radius, offset):
    """``tool_solid._disc_offset_interval`` for one line."""
    A = _maximum(1.0 - za * za, 0.0)
    B = dn - z0 * za
    C = _maximum(dd - z0 * z0, 0.0)
    h0 = z0 - offset
    b0, b1 = _sphere(z0, za, dn, dd, offset, disc_radius + offset)
    entry = _newton(b0, 1.0, A, B, C, h0, za, disc_radius, offset)
    exit_ = _newton(b1 if math.isfinite(entry) else _INF, -1.0, A, B, C, h0, za, disc_radius, offset)
    if math.isfinite(entry) and math.isfinite(exit_) and entry <= exit_ + 1e-9:
        return entry, _maximum(exit_, entry)
    return _INF, -_INF


@_jit
def interval(shape, r, rc, length, z0, za, dn, dd):
    """``ToolSolid.interval`` for one line-tool pair: ``(s_in, s_out)``."""
    if shape == FLAT:
        return _cylinder(z0, za, dn, dd, r, 0.0, length)
    if shape == BALL:
        b0, b1 = _sphere(z0, za, dn, dd, r, r)
        if length < 2.0 * r:
            t0, t1 = _slab(z0, za, 0.0, length)
            b0, b1 = _intersect(b0, b1, t0, t1)
    else:
        d0, d1 = _disc_offset(z0, za, dn, dd, r - rc, rc)
        t0, t1 = _slab(z0, za, 0.0, length)
        b0, b1 = _intersect(d0, d1, t0, t1)
    c0, c1 = _cylinder(z0, za, dn, dd, r, rc, length)
    return _minimum(b0, c0), _maximum(b1, c1)


@_jit
def _windowed(shape, r, rc, length, depth, cap, z0, za, dn, dd):
    s_in, s_out = interval(shape, r, rc, length, z0, za, dn, dd)
    if (s_in <= s_out) and (s_in <= cap) and (s_out >= -depth):
        return s_in
    return _INF


@_jit
def move_coefficients(p, n, t0, a0, t1, a1):
    """The dot products of the line ``p + s n`` with the poses along the move from ``(t0, a0)``
    to ``(t1, a1)`` are polynomials in the move parameter ``tau`` (tip linear, axis the
    normalised lerp): their coefficients, computed once per move."""
    dt0, dt1, dt2 = t1[0] - t0[0], t1[1] - t0[1], t1[2] - t0[2]
    da0, da1, da2 = a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2]
    d00, d01, d02 = p[0] - t0[0], p[1] - t0[1], p[2] - t0[2]
    return (
        d00 * a0[0] + d01 * a0[1] + d02 * a0[2],  # d0.a0
        d00 * da0 + d01 * da1 + d02 * da2,  # d0.da
        dt0 * a0[0] + dt1 * a0[1] + dt2 * a0[2],  # dt.a0
        dt0 * da0 + dt1 * da1 + dt2 * da2,  # dt.da
        n[0] * a0[0] + n[1] * a0[1] + n[2] * a0[2],  # n.a0
        n[0] * da0 + n[1] * da1 + n[2] * da2,  # n.da
        a0[0] * da0 + a0[1] * da1 + a0[2] * da2,  # a0.da
        da0 * da0 + da1 * da1 + da2 * da2,  # da.da
        d00 * n[0] + d01 * n[1] + d02 * n[2],  # d0.n
        dt0 * n[0] + dt1 * n[1] + dt2 * n[2],  # dt.n
        d00 * d00 + d01 * d01 + d02 * d02,  # d0.d0
        d00 * dt0 + d01 * dt1 + d02 * dt2,  # d0.dt
        dt0 * dt0 + dt1 * dt1 + dt2 * dt2,  # dt.dt
    )


@_jit
def move_products(c, tau):
    """``(z0, za, dn, dd)`` at ``tau`` from :func:`move_coefficients` ``c``."""
    d0a0, d0da, dta0, dtda, na0, nda, a0da, dada, d0n, dtn, dd0, d0dt, dtdt = c
    inv = 1.0 / math.sqrt(1.0 + tau * (2.0 * a0da + tau * dada))
    z0 = (d0a0 + tau * (d0da - dta0 - tau * dtda)) * inv
    za = (na0 + tau * nda) * inv
    dn = d0n - tau * dtn
    dd = dd0 - tau * (2.0 * d0dt - tau * dtdt)
    return z0, za, dn, dd


@_jit
def _golden(shape, r, rc, length, depth, cap, p, n, tips, axes, seg, towards_start, steps):
    """Smallest entry found by golden-section search on the move ``seg -> seg + 1``. Where both
    probes miss it moves towards ``tau = 0`` if ``towards_start``, else towards 1: the
    candidate's end of the move, where the line is known to meet the tool."""
    c = move_coefficients(p, n, tips[seg], axes[seg], tips[seg + 1], axes[seg + 1])
    lo, hi = 0.0, 1.0
    x1, x2 = hi - _GOLDEN, lo + _GOLDEN
    f1 = _windowed(shape, r, rc, length, depth, cap, *move_products(c, x1))
    f2 = _windowed(shape, r, rc, length, depth, cap, *move_products(c, x2))
    for _ in range(steps):
        left_better = (f1 < f2) or ((f1 == f2) and towards_start)
        # Keep [lo, x2] where f1 < f2, else [x1, hi]; one new point per step.
        if left_better:
            hi = x2
            tau = hi - _GOLDEN * (hi - lo)
        else:
            lo = x1
            tau = lo + _GOLDEN * (hi - lo)
        f = _windowed(shape, r, rc, length, depth, cap, *move_products(c, tau))
        if left_better:
            x1, x2, f1, f2 = tau, x1, f, f1
        else:
            x1, x2, f1, f2 = x2, tau, f2, f
    return _minimum(f1, f2)


@_jit
def remaining_chunk(I, K, Z0, ZA, DN, DD, m, shape, r, rc, length, depth, cap, step,
                    connected, tips, axes, P, N, refine, steps):
    """Per sample of a chunk of ``m``: the smallest entry (``inf`` where uncut), the first pose
    giving the discrete minimum (-1), and the numbers of pairs and refined moves."""
    best = np.full(m, _INF)
    pose = np.full(m, -1, np.int64)
    total = I.shape[0]
    S = np.empty(total)
    n_poses = tips.shape[0]
    searches = 0
    a = 0
    while a < total:
        i = I[a]
        b = a
        while b < total and I[b] == i:
            b += 1
        lowest = _INF
        first = -1
        for j in range(a, b):
            s = _windowed(shape, r, rc, length, depth, cap, Z0[j], ZA[j], DN[j], DD[j])
            S[j] = s
            if s < lowest:
                lowest = s
                first = K[j]
        best[i] = lowest
        pose[i] = first
        if refine and n_poses >= 2 and first >= 0:
            value = _INF
            prev = -1  # the previous entry that met the window
            for j in range(a, b):
                s = S[j]
                if s == _INF:
                    continue
                k = K[j]
                s_prev = S[prev] if prev >= 0 and K[prev] == k - 1 and connected[k - 1] else _INF
                nxt = j + 1
                while nxt < b and S[nxt] == _INF:
                    nxt += 1
                s_next = S[nxt] if nxt < b and K[nxt] == k + 1 and connected[k] else _INF
                prev = j
                # The plateau tolerance keeps rounding noise on a flat bottom standing on the
                # surface from making every sub-pose a minimum.
                if not ((s <= s_prev + _PLATEAU) and (s < s_next - _PLATEAU) and (s <= lowest + step)):
                    continue
                if k >= 1 and connected[k - 1]:
                    value = _minimum(value, _golden(shape, r, rc, length, depth, cap, P[i], N[i], tips, axes, k - 1, False, steps))
                    searches += 1
                if k <= n_poses - 2 and connected[k]:
                    value = _minimum(value, _golden(shape, r, rc, length, depth, cap, P[i], N[i], tips, axes, k, True, steps))
                    searches += 1
            best[i] = _minimum(best[i], value)
        a = b
    return best, pose, total, searches
