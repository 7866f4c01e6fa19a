"""Strip widths of the swept tool on the true surface (a check of the local model).

The cutter models give the strip from the surface's second-order geometry at
the CC point and the tool's section across the feed there (the paper's and
Lee's model). The strip's edges, though, are cut where the tool's footprint is
widest: a flat end at a small lead cuts them about a tool radius *behind* its
contact point. Where the surface changes within that distance (a ridge crossed
at an angle, a fillet's end) the true strip differs from the local one, and
it need not be symmetric: on the ridge of Example 1, crossed along u, the
local model gives 1.52 mm either side and the swept tool cuts 0.98 mm on one
side and 2.69 mm on the other.

:func:`swept_halfwidths` measures the strip as the verifier would: the tool
is posed, by the strip model's own rule, along a straight pass through the CC
point (a pose every eighth of the tool radius, from one radius ahead to two
behind), and every point of the surface's section across the pass is raised
along its normal until it meets the tool (:class:`~csfc_core.stages.tool_solid.ToolSolid`);
the minimum over the poses (refined by a golden-section search about the best) is
the height ``s*`` that the pass leaves there. The half width on each side is
where ``s*`` first exceeds the tolerance: a scan every eleventh of the tool
radius, then bisection.

Examples
--------
A flat end r = 3 mm at a 5 degree lead on a plane: the local model's closed
form ``2 r sqrt(1 - s^2)``, ``s = 1 - h / (r sin lam)``, is 4.719 mm for
h = 0.1; the swept tool cuts the same (to the bisection's 5 um per side).

>>> import numpy as np
>>> from csfc_core.contracts.geometry import Derivatives, Surface
>>> from csfc_core.contracts.model import Cutter
>>> from csfc_core.contracts.registry import default_registry
>>> from csfc_core.stages.strip import ScallopStrip
>>> class Plane(Surface):
...     domain = ((0.0, 100.0), (0.0, 100.0))
...     def derivatives(self, u, v, order=2):
...         u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
...         o, l = np.zeros_like(u), np.ones_like(u)
...         Z = np.stack([o, o, o], -1)
...         return Derivatives(np.stack([u, v, o], -1), np.stack([l, o, o], -1), np.stack([o, l, o], -1), Z, Z, Z)
>>> flat = default_registry().load("cutter", "flat")(Cutter("flat", 3.0))
>>> strip = ScallopStrip(Plane(), flat, 0.1, lead_deg=5.0)
>>> wl, wr = swept_halfwidths(strip, np.array([50.0]), np.array([50.0]), np.array([0.0]))
>>> round(float(wl[0] + wr[0]), 2)
4.72
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from csfc_core.contracts.geometry import uv_step
from csfc_core.stages.batches import in_chunks
from csfc_core.stages.lattice_lookup import interpolate
from csfc_core.stages.tool_solid import ToolSolid

FloatArray = NDArray[np.float64]

#: Pose spacing along the pass, in tool radii.
POSE_STEP = 1.0 / 8.0
#: The pass runs from this far ahead of the section (tool radii) ...
AHEAD = 1.0
#: ... to this far behind it: the widest part of a flat end's footprint
#: trails its contact point by up to a diameter.
BEHIND = 2.0
#: The section is scanned out to this many tool radii on each side ...
REACH = 1.1
#: ... in this many steps, then the first crossing is bisected this often.
SCAN = 10
BISECT = 6
#: Evaluations per batch (each is 2 (SCAN + BISECT) section points x 25 poses), run on the
#: strip model's threads.
CHUNK = 256


def _unit(a: FloatArray) -> FloatArray:
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.einsum("...i,...i->...", a, b)


def _uv_of(g, vec: FloatArray) -> FloatArray:
    """The (u, v) step whose image is the tangent vector ``vec``."""
    return uv_step(g.d.Su, g.d.Sv, vec)


def tangent_frame(g) -> tuple[FloatArray, FloatArray]:
    """An orthonormal tangent frame ``(e_u, e_v)``: ``e_u`` along ``Su``, ``e_v = n x e_u``.
    Feed angles are measured from ``e_u`` towards ``e_v``."""
    e_u = _unit(g.d.Su)
    return e_u, np.cross(g.n, e_u)


def swept_halfwidths(strip, u: ArrayLike, v: ArrayLike, theta: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Left and right half widths (mm) of a straight pass through ``S(u, v)``.

    Parameters
    ----------
    strip : ScallopStrip
        The strip model: surface, cutter, tolerance and the pose rule.
    u, v : array_like
        The CC points (parameters), broadcast with ``theta``.
    theta : array_like
        Feed direction (rad) in the tangent plane, from ``e_u`` towards
        ``e_v`` (:func:`tangent_frame`). Left is ``n x feed``.

    Returns
    -------
    (ndarray, ndarray)
        ``(w_l, w_r)``; NaN where the surface or the pose is undefined.
    """
    u, v, theta = np.broadcast_arrays(*(np.asarray(a, float) for a in (u, v, theta)))
    shape = u.shape
    u, v, theta = u.ravel(), v.ravel(), theta.ravel()
    solid = ToolSolid.from_cutter(strip.cutter.cutter)
    if u.size == 0:
        return np.empty(shape), np.empty(shape)
    wl, wr = in_chunks(
        lambda uu, vv, tt: _chunk(strip, solid, uu, vv, tt), u.size, CHUNK, u, v, theta,
        threads=bool(getattr(strip.surface, "thread_safe", True)),
    )
    return wl.reshape(shape), wr.reshape(shape)


class _Pass:
    """Straight passes through the CC points (B of them) and the sections across them there."""

    def __init__(self, strip, solid: ToolSolid, u: FloatArray, v: FloatArray, theta: FloatArray):
        g = strip.geometry(u, v)
        e_u, e_v = tangent_frame(g)
        feed = np.cos(theta)[:, None] * e_u + np.sin(theta)[:, None] * e_v
        left = np.cross(g.n, feed)
        self.f_uv, self.y_uv = _uv_of(g, feed), _uv_of(g, left)
        self.u, self.v = u, v
        self.strip, self.solid, self.surface = strip, solid, strip.surface
        self.R = solid.radius
        # The section at t = 0 is finished by the poses that have passed it (t > 0).
        self.t = self.R * np.arange(-AHEAD, BEHIND + 0.5 * POSE_STEP, POSE_STEP)
        self.tips, self.axes = self.poses(np.broadcast_to(self.t, (len(u), len(self.t))))

    def poses(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Tips and axes (B, ..., 3) of the poses ``t`` mm along the passes (B, ...)."""
        extra = (None,) * (t.ndim - 1)
        U = self.u[(slice(None),) + extra] + t * self.f_uv[(slice(None), 0) + extra]
        V = self.v[(slice(None),) + extra] + t * self.f_uv[(slice(None), 1) + extra]
        g = self.strip.geometry(U, V)
        fu, fv = self.f_uv[(slice(None), 0) + extra + (None,)], self.f_uv[(slice(None), 1) + extra + (None,)]
        tips, axes, _, _ = self.strip.pose(U, V, fu * g.d.Su + fv * g.d.Sv)
        return tips, axes

    def height(self, y: FloatArray, above: float = -np.inf) -> FloatArray:
        """``s*`` (mm) that the pass leaves at lateral offsets ``y`` (B, J) of the section: the
        best of the sampled poses, then a golden-section search between its neighbours.

        The search only lowers the sampled best, so where that is already at most ``above`` it
        is skipped (the value returned there is the sampled best, still <= ``above``): a
        comparison with ``above`` comes out as with the full search, at a fraction of the cost
        (most section points inside the strip are finished by a sampled pose)."""
        U = self.u[:, None] + y * self.y_uv[:, 0, None]
        V = self.v[:, None] + y * self.y_uv[:, 1, None]
        P, N = self.surface.point(U, V), self.surface.normal(U, V)
        s = self._entry(P[:, :, None, :], N[:, :, None, :], self.tips[:, None], self.axes[:, None])  # (B, J, K)
        k = np.argmin(s, axis=-1)
        best = np.take_along_axis(s, k[..., None], -1)[..., 0]
        todo = ~(best <= above)  # NaN (undefined pose) is searched, as before
        if not todo.any():
            return best
        rows = np.broadcast_to(np.arange(len(self.u))[:, None], best.shape)[todo]
        P, N, k = P[todo], N[todo], k[todo]
        lo = self.t[np.clip(k - 1, 0, len(self.t) - 1)]
        hi = self.t[np.clip(k + 1, 0, len(self.t) - 1)]
        x1, x2 = hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo)
        f1, f2 = self._at(P, N, rows, x1), self._at(P, N, rows, x2)
        found = best[todo]
        for _ in range(GOLDEN):
            left = f1 <= f2  # the minimum lies in [lo, x2]
            hi, lo = np.where(left, x2, hi), np.where(left, lo, x1)
            x_new = np.where(left, hi - _GOLD * (hi - lo), lo + _GOLD * (hi - lo))
            f_new = self._at(P, N, rows, x_new)
            x1, x2, f1, f2 = (np.where(left, x_new, x2), np.where(left, x1, x_new),
                              np.where(left, f_new, f2), np.where(left, f1, f_new))
            found = np.minimum(found, f_new)
        best = best.copy()
        best[todo] = np.minimum(found, np.minimum(f1, f2))
        return best

    def _at(self, P: FloatArray, N: FloatArray, rows: NDArray[np.intp], t: FloatArray) -> FloatArray:
        """``s*`` at section points (M, 3) of the passes ``rows`` (M,) for the poses ``t`` (M,)
        between the sampled ones, interpolated as a controller moves between two program points
        (tip linear, axis normalised)."""
        x = (t - self.t[0]) / (self.t[1] - self.t[0])
        k = np.clip(np.floor(x).astype(int), 0, len(self.t) - 2)
        w = (x - k)[..., None]
        tips = (1.0 - w) * self.tips[rows, k] + w * self.tips[rows, k + 1]
        axes = _unit((1.0 - w) * self.axes[rows, k] + w * self.axes[rows, k + 1])
        return self._entry(P, N, tips, axes)

    def _entry(self, P, N, tips, axes) -> FloatArray:
        P, N, tips, axes = np.broadcast_arrays(P, N, tips, axes)
        shape = P.shape[:-1]
        s_in, s_out = self.solid.line_interval(*(x.reshape(-1, 3) for x in (P, N, tips, axes)))
        return np.where(s_out >= s_in, s_in, np.inf).reshape(shape)


#: Golden-section iterations on each section point's best pose (the bracket, two pose steps,
#: shrinks to 0.618^GOLDEN of that: 6 um for a 3 mm tool; a flat end's minimum is a kink, where
#: the point leaves the bottom disc) and the golden ratio's conjugate.
GOLDEN = 10
_GOLD = 0.5 * (np.sqrt(5.0) - 1.0)


def _chunk(strip, solid: ToolSolid, u, v, theta) -> tuple[FloatArray, FloatArray]:
    p = _Pass(strip, solid, u, v, theta)
    h = strip.scallop
    out = []
    for side in (1.0, -1.0):
        step = REACH * p.R / SCAN
        y = side * step * np.arange(1, SCAN + 1)[None, :] * np.ones((len(u), 1))
        over = p.height(y, above=h) > h
        first = np.where(over.any(axis=1), np.argmax(over, axis=1), SCAN)
        lo = step * first.astype(float)  # |y| still within h
        hi = lo + step
        open_ = first < SCAN
        for _ in range(BISECT):
            mid = 0.5 * (lo + hi)
            ok = p.height(side * mid[:, None], above=h)[:, 0] <= h
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        w = np.where(open_, 0.5 * (lo + hi), REACH * p.R)
        out.append(np.where(np.isfinite(p.tips).all(axis=(1, 2)), w, np.nan))
    return out[0], out[1]


# --------------------------------------------------------------------- correction of T(n, m)
#: Lattice spacing of the correction, in tool radii (the footprint's scale).
LATTICE_STEP = 1.0
#: At most this many lattice nodes along u and along v.
MAX_NODES = 240
#: Feed-direction bins over [0, pi) (a track's sense is not known to the grid).
BINS = 6
#: A node is screened out (ratio 1) where the surface departs from its osculating quadric by
#: less than this share of the tolerance within two tool radii, and bends by less than this
#: angle (rad) over a tool radius: there the local model *is* the swept tool's strip.
QUADRIC_SHARE = 0.02
BEND = 0.02


def correction_lattice(strip) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """The nodes along u and along v (about :data:`LATTICE_STEP` tool radii apart on the
    surface, at most :data:`MAX_NODES` each) and which nodes are screened as quadric-like."""
    (u0, u1), (v0, v1) = strip.surface.domain
    su, sv = np.linspace(u0, u1, 9), np.linspace(v0, v1, 9)
    U, V = np.meshgrid(su, sv, indexing="ij")
    d = strip.surface.derivatives(U.ravel(), V.ravel(), order=1)
    step = LATTICE_STEP * float(strip.cutter.cutter.radius)
    nu = int(min(MAX_NODES, max(2, np.ceil((u1 - u0) * np.nanmean(np.linalg.norm(d.Su, axis=-1)) / step) + 1)))
    nv = int(min(MAX_NODES, max(2, np.ceil((v1 - v0) * np.nanmean(np.linalg.norm(d.Sv, axis=-1)) / step) + 1)))
    u, v = np.linspace(u0, u1, nu), np.linspace(v0, v1, nv)
    U, V = np.meshgrid(u, v, indexing="ij")
    return u, v, _quadric_like(strip, U.ravel(), V.ravel()).reshape(U.shape)


class SweptCorrection:
    """The factor by which the swept tool's strip is narrower than the local model's.

    For a feed direction ``theta`` (mod pi: the pass may run either way) the
    swept strip between two neighbouring tracks is bounded by the narrower side
    each track turns to the other, whichever sense it runs in:
    ``min(w_l(theta), w_r(theta + pi)) + min(w_r(theta), w_l(theta + pi))``.
    The factor is that over the local model's ``w_l + w_r``, at most 1. It is
    measured on a lattice of the domain a tool radius apart, in :data:`BINS`
    feed directions, once. Nodes where the surface is its osculating quadric
    over the footprint and the pass is straight keep the factor 1 without a
    sweep. Each node then takes the smallest factor of itself and its eight
    neighbours, and queries interpolate that (bilinear in ``(u, v)``, linear
    between bins): continuous for the grid's minimiser, and never above the
    factor measured at any corner of the lattice cell a query falls in.
    """

    def __init__(self, strip, lattice: tuple[FloatArray, FloatArray, NDArray[np.bool_]] | None = None):
        self.strip = strip
        self.u, self.v, self.screened = lattice if lattice is not None else correction_lattice(strip)
        nu, nv = len(self.u), len(self.v)
        measured = np.ones((nu, nv, BINS))
        todo = np.flatnonzero(~self.screened.ravel())
        if len(todo):
            ii, jj = np.divmod(todo, nv)
            for b in range(BINS):
                measured[ii, jj, b] = facing_ratio(strip, self.u[ii], self.v[jj], np.full(len(todo), b * np.pi / BINS))
        self.sweeps = 2 * BINS * len(todo)
        self.measured = measured
        padded = np.pad(measured, ((1, 1), (1, 1), (0, 0)), mode="edge")
        self.table = np.min(
            [padded[1 + di : 1 + di + nu, 1 + dj : 1 + dj + nv] for di in (-1, 0, 1) for dj in (-1, 0, 1)], axis=0
        )

    def __call__(self, u: FloatArray, v: FloatArray, theta: FloatArray) -> FloatArray:
        """The factor (<= 1) at parameters ``(u, v)`` for feed angles ``theta`` (rad)."""
        u, v, theta = (np.asarray(a, float).ravel() for a in (u, v, theta))
        # Where nothing is known (off the domain, no direction) the strip is not narrowed.
        return interpolate(self.table, self.u, self.v, np.pi, u, v, theta, 1.0)


def facing_ratio(strip, u: FloatArray, v: FloatArray, theta: FloatArray) -> FloatArray:
    """The swept strip between neighbouring tracks of either sense over the local model's (<= 1)."""
    both_u, both_v = np.concatenate([u, u]), np.concatenate([v, v])
    wl, wr = swept_halfwidths(strip, both_u, both_v, np.concatenate([theta, theta + np.pi]))
    n = len(u)
    facing = np.fmin(wl[:n], wr[n:]) + np.fmin(wr[:n], wl[n:])
    g = strip.geometry(u, v)
    e_u, e_v = tangent_frame(g)
    feed = np.cos(theta)[:, None] * e_u + np.sin(theta)[:, None] * e_v
    ml, mr = strip._halfwidths_from(g, feed, strip._lead_from(g, u, v, feed))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = facing / (ml + mr)
    return np.where(np.isfinite(ratio), np.minimum(ratio, 1.0), 1.0)


def _quadric_like(strip, u: FloatArray, v: FloatArray) -> NDArray[np.bool_]:
    """Where the surface is its osculating quadric within ``QUADRIC_SHARE h`` over two tool
    radii and bends by less than ``BEND`` over one (see :data:`QUADRIC_SHARE`)."""
    R = float(strip.cutter.cutter.radius)
    g = strip.geometry(u, v)
    e_u, e_v = tangent_frame(g)
    worst = np.zeros(u.shape)
    for rho in (R, 2.0 * R):
        for phi in np.linspace(0.0, 2.0 * np.pi, 12, endpoint=False):
            step = rho * (np.cos(phi) * e_u + np.sin(phi) * e_v)
            duv = _uv_of(g, step)
            (u0, u1), (v0, v1) = strip.surface.domain
            uu, vv = np.clip(u + duv[:, 0], u0, u1), np.clip(v + duv[:, 1], v0, v1)
            du, dv = uu - u, vv - v
            quad = 0.5 * (g.L * du * du + 2.0 * g.M * du * dv + g.N * dv * dv)
            first = du[:, None] * g.d.Su + dv[:, None] * g.d.Sv
            rise = _dot(strip.surface.point(uu, vv) - g.d.S - first, g.n)
            worst = np.fmax(worst, np.abs(rise - quad))
    k1, k2, _, _ = strip.surface.principal_curvatures(u, v)
    bend = np.fmax(np.abs(k1), np.abs(k2)) * R
    return (worst <= QUADRIC_SHARE * strip.scallop) & (bend <= BEND)
