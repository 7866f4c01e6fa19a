"""Geometry shared by the built-in cutter models.

Conventions (docs/algorithms.md#local-frame-at-a-contact-point, Lee 1998): at a cutter-contact (CC) point the
local frame is ``x_l`` = feed projected onto the tangent plane, ``z_l`` = the
surface normal (towards the tool) and ``y_l = z_l x x_l`` (the *left* side of
the pass). The tool is rotated by the inclination (lead) ``lam`` about ``y_l``
and then by the tilt ``om`` about ``z_l``, ``R = Rz(om) Ry(lam)``; the tool axis
is ``R (0, 0, 1) = (sin lam cos om, sin lam sin om, cos lam)``.

The strip is evaluated in the cross-section plane ``(y_l, z_l)``: the tool
swept along ``x_l`` leaves the lower envelope of its projection onto that plane,
the surface section is approximated by its osculating circle (signed curvature
``kappa`` across the feed, positive when concave) and the scallop limit by the
concentric *virtual arc* ``h`` above it. The cutting profile is the tool's
end (rim, ball, corner torus) up to its extreme points across the feed; the
shank's flank is left out, which can only underestimate a strip.

Every cutter measures a half-width the same way: as arc length on the
surface section, from the CC point to the radial foot of the strip edge. The
scallop is material along the section's normals, i.e. the rays from its
centre; every ray that meets the profile before the edge (the first crossing
with the virtual arc, scanned outwards from the CC point) meets it within
tolerance, so the strip reaches the largest polar angle on the profile up to
the edge, usually the edge itself (on a tight convex section it can be the
point where the rays stop meeting the profile). On a flat section the
measure is the paper's ``|Y|``; on curved ones it is what neighbouring tracks
must be apart along the surface (``|Y|`` overstates it on convex sections).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.schema import NUMBER, REQUIRED, Option

FloatArray = NDArray[np.float64]

RADIUS = Option("radius", NUMBER, "Cutter radius (half the diameter).", REQUIRED, unit="mm", gt=0)
LENGTH = Option("length", NUMBER, "Flute length, used for the tool drawing and holder clearance.", 50.0, unit="mm", gt=0)


def as_float(*arrays: ArrayLike) -> list[FloatArray]:
    """Broadcast the arguments to one shape as float arrays."""
    return [np.asarray(a, dtype=float) for a in np.broadcast_arrays(*[np.asarray(a, dtype=float) for a in arrays])]


def check_length_covers(table: dict[str, Any], needed: float, what: str) -> None:
    """Cross-key rule: the flutes must be at least as long as ``needed``."""
    if table["length"] < needed:
        raise InputError(f"must be >= the {what} ({needed:g} mm), got {table['length']:g}", field="length")


# ---------------------------------------------------------------- tool frame
def local_frame(normal: ArrayLike, feed: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(x_l, y_l, z_l): feed projected onto the tangent plane, left, normal.

    A feed along the normal has no tangent projection and gives NaN.
    """
    z = np.asarray(normal, dtype=float)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    f = np.asarray(feed, dtype=float)
    x = f - np.sum(f * z, axis=-1, keepdims=True) * z
    length = np.linalg.norm(x, axis=-1, keepdims=True)
    x = x / np.where(length > 1e-300, length, np.nan)
    return x, np.cross(z, x), z


def tool_directions(
    x: FloatArray, y: FloatArray, z: FloatArray, lead: ArrayLike, tilt: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """``e1 = R (1, 0, 0)`` and the tool axis ``a = R (0, 0, 1)`` in 3-D.

    ``e1`` points from the centre of a tool circle to its lowest point: for
    ``lam > 0`` that circle point is the one touching the surface.
    """
    lam = np.asarray(lead, dtype=float)[..., None]
    om = np.asarray(tilt, dtype=float)[..., None]
    cl, sl, cw, sw = np.cos(lam), np.sin(lam), np.cos(om), np.sin(om)
    e1 = cl * cw * x + cl * sw * y - sl * z
    axis = sl * cw * x + sl * sw * y + cl * z
    return e1, axis


def pose_from_offsets(
    cc: ArrayLike,
    normal: ArrayLike,
    feed: ArrayLike,
    lead: ArrayLike,
    tilt: ArrayLike,
    ring_radius: float,
    corner_radius: float,
) -> tuple[FloatArray, FloatArray]:
    """Tip and axis of a torus-family cutter touching ``cc``.

    Every built-in cutter is a disc of radius ``ring_radius`` (the circle of
    corner centres, at height ``corner_radius`` above the tip) thickened by a
    ball of radius ``corner_radius``: flat end ``(r, 0)``, ball ``(0, r)``,
    bull nose ``(R - rc, rc)``. Its lowest point in the direction ``-n`` is the
    lowest point of that circle, ``centre + ring_radius e1``, moved down by
    ``corner_radius``; so ``tip = cc + rc n - ring_radius e1 - rc a``.
    """
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    x, y, z = local_frame(n, feed)
    e1, axis = tool_directions(x, y, z, lead, tilt)
    tip = np.asarray(cc, dtype=float) + corner_radius * z - ring_radius * e1 - corner_radius * axis
    return tip, axis


# ----------------------------------------------------- cross-section helpers
def virtual_arc(Y: ArrayLike, Z: ArrayLike, kappa: ArrayLike, h: float) -> FloatArray:
    """``G = kappa (Y^2 + Z^2 - h^2) - 2 (Z - h)``: > 0 within the scallop tolerance.

    The circle ``Y^2 + (Z - R)^2 = (R - h)^2`` with ``kappa = 1/R`` written so
    that it stays valid through ``kappa = 0`` (then it is the line ``Z = h``).
    """
    Y, Z, kappa = np.asarray(Y), np.asarray(Z), np.asarray(kappa)
    return kappa * (Y * Y + Z * Z - h * h) - 2.0 * (Z - h)


def surface_arc(Y: ArrayLike, Z: ArrayLike, kappa: ArrayLike) -> FloatArray:
    """Arc length along the surface section from the CC point to the foot of (Y, Z).

    The foot is the radial projection of the point onto the osculating circle
    of curvature ``kappa`` (centre ``(0, 1/kappa)``), so the result is
    ``|R| * angle``; on a flat section it is ``|Y|``. Written as
    ``atan2(|k| |Y|, 1 - k Z) / |k|`` with a series where ``|k|`` is tiny, so
    it is continuous through ``kappa = 0``.

    Examples
    --------
    >>> float(surface_arc(3.0, 0.0, 0.0))
    3.0
    >>> round(float(surface_arc(1.0, 0.0, 1.0)), 6)  # a quarter of the unit circle
    0.785398
    """
    Y, Z, kappa = np.broadcast_arrays(np.abs(np.asarray(Y, float)), np.asarray(Z, float), np.asarray(kappa, float))
    k = np.abs(kappa)
    # atan2(k Y, b) / k keeps full relative precision for small k (no
    # cancellation); only k = 0 (and denormal k) needs the flat limit Y.
    curved = k > 1e-200
    k = np.where(curved, k, 1.0)
    return np.where(curved, np.arctan2(k * Y, 1.0 - kappa * Z) / k, Y)


# -------------------------------------------------- first root along a path
def first_crossing(
    evaluate,
    rows: int,
    fractions: ArrayLike,
    *,
    iterations: int = 80,
    tol: float = 1e-15,
    sampled: FloatArray | None = None,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """First sign change (from > 0 to <= 0) of a function along a path, per row.

    ``evaluate(index, t)`` returns ``G`` for the rows ``index`` (shape (n,)) at
    path parameters ``t`` (shape (n, m)); a row with ``G <= 0`` at the first
    fraction crosses there. The path is scanned at the sorted ``fractions`` of ``[0, 1]`` and the first
    bracket is refined by the Illinois variant of regula falsi, which is
    superlinear and never leaves the bracket. Returns ``t`` (1.0 for rows
    without a sign change) and the mask of rows that have one. ``sampled``
    passes G at the fractions when the caller has it already.
    """
    fractions = np.asarray(fractions, dtype=float)
    everything = np.arange(rows)
    G = sampled if sampled is not None else evaluate(everything, np.broadcast_to(fractions, (rows, len(fractions))))
    bad = G <= 0
    first = np.argmax(bad, axis=1)
    found = bad[everything, first]
    t = np.ones(rows)
    t[found & (first == 0)] = fractions[0]  # already outside where the path starts
    refine = found & (first > 0)
    if not refine.any():
        return t, found
    idx = everything[refine]
    j = first[refine]
    a, b = fractions[j - 1], fractions[j]
    ga, gb = G[idx, j - 1], G[idx, j]
    noise = 1e-14 * np.abs(G[idx, 0])  # G at rounding level: the root is found
    kept = np.zeros(len(idx))  # +1: b was kept last time, -1: a was kept
    active = np.arange(len(idx))
    for _ in range(iterations):
        aa, bb, fa, fb, kk = a[active], b[active], ga[active], gb[active], kept[active]
        c = np.clip(aa + fa * (bb - aa) / (fa - fb), aa, bb)
        gc = evaluate(idx[active], c[:, None])[:, 0]
        inside = gc > 0
        # Illinois: halve the value of an end that is kept twice in a row.
        ga[active] = np.where(inside, gc, np.where(kk == -1, 0.5 * fa, fa))
        gb[active] = np.where(inside, np.where(kk == 1, 0.5 * fb, fb), gc)
        a[active], b[active] = np.where(inside, c, aa), np.where(inside, bb, c)
        kept[active] = np.where(inside, 1, -1)
        done = (np.abs(gc) <= noise[active]) | (b[active] - a[active] <= tol)
        t[idx[active[done]]] = c[done]
        active = active[~done]
        if active.size == 0:
            break
    t[idx[active]] = np.where(ga[active] < -gb[active], a[active], b[active])
    return t, found


_GOLD = 0.5 * (np.sqrt(5.0) - 1.0)


def peak_along(
    measure,
    rows: int,
    fractions: ArrayLike,
    t_end: FloatArray,
    *,
    iterations: int = 40,
    sampled: FloatArray | None = None,
) -> FloatArray:
    """Largest value of ``measure(index, t)`` over ``t in [0, t_end]`` per row.

    Used for the strip measure: every ray from the section's centre that meets
    the profile before the edge meets it within tolerance, so the strip
    reaches the largest polar angle (arc length) on the profile up to the
    edge, which is not always the edge itself. Sampled at ``fractions``
    (clipped to ``t_end``, which is always included), then refined by golden
    section next to the best sample. ``sampled`` passes the measure at the
    (unclipped) fractions when the caller has it already.
    """
    fractions = np.asarray(fractions, dtype=float)
    everything = np.arange(rows)
    F = np.minimum(np.broadcast_to(fractions, (rows, len(fractions))), t_end[:, None])
    F = np.concatenate([F, t_end[:, None]], axis=1)
    if sampled is None:
        values = measure(everything, F)
    else:  # samples beyond t_end are replaced by the value at t_end
        at_end = measure(everything, t_end[:, None])
        values = np.concatenate([np.where(fractions[None, :] <= t_end[:, None], sampled, at_end), at_end], axis=1)
    j = np.argmax(values, axis=1)
    best = values[everything, j]
    interior = (F[everything, j] < t_end) & (j < len(fractions))
    if interior.any():
        idx = everything[interior]
        jj = j[interior]
        lo = F[idx, np.maximum(jj - 1, 0)]
        hi = F[idx, np.minimum(jj + 1, F.shape[1] - 1)]
        x1, x2 = hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo)
        f1, f2 = measure(idx, x1[:, None])[:, 0], measure(idx, x2[:, None])[:, 0]
        for _ in range(iterations):
            left = f1 >= f2
            lo, hi = np.where(left, lo, x1), np.where(left, x2, hi)
            x_new = np.where(left, hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo))
            f_new = measure(idx, x_new[:, None])[:, 0]
            x1, x2, f1, f2 = (
                np.where(left, x_new, x2),
                np.where(left, x1, x_new),
                np.where(left, f_new, f2),
                np.where(left, f1, f_new),
            )
        best[idx] = np.maximum(best[idx], np.maximum(f1, f2))
    return best
