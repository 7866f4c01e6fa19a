"""Where a straight line enters and leaves a milling cutter.

The cutter is a solid of revolution about its axis ``a`` (unit, tip to
spindle) from the tip ``t``. A point ``x`` has the axial coordinate
``z = (x - t) . a`` and the radial distance ``rho`` from the axis; it is inside
when ``0 <= z <= length`` and ``rho <= R(z)`` with the profile

* flat end: ``R = r``;
* ball end: ``R = sqrt(r^2 - (r - z)^2)`` for ``z < r``, ``r`` above;
* bull nose (corner radius ``rc``): ``R = (r - rc) + sqrt(rc^2 - (rc - z)^2)``
  for ``z < rc``, ``r`` above.

All three solids are convex (``R`` is a concave function of ``z``), so a line
``x(s) = p + s n`` meets the tool in one interval ``[s_in, s_out]``. Each tool
is written as a union of simple convex parts whose union is the (convex)
tool, so the interval is ``[min of entries, max of exits]`` over the parts
that are hit, intersected with the slab ``0 <= z <= length``:

* flat: the cylinder ``rho <= r``;
* ball: the sphere of radius ``r`` about ``t + r a``, and the cylinder
  ``rho <= r`` above ``z = r``;
* bull: the set within ``rc`` of the disc of radius ``r - rc`` at height
  ``rc`` (found by Newton's method, see :func:`_disc_offset_interval`), and the
  cylinder ``rho <= r`` above ``z = rc``.

Everything a line-tool pair needs is four dot products, computed once per
pair by the caller: with ``d = p - t``, ``z0 = d.a``, ``za = n.a``,
``dn = d.n`` and ``dd = d.d``. Along the line ``z(s) = z0 + s za`` and
``rho^2(s) = A s^2 + 2 B s + C`` with ``A = 1 - za^2``, ``B = dn - z0 za`` and
``C = dd - z0^2``. An empty interval is returned as ``(+inf, -inf)``.

Examples
--------
A flat end r = 3 standing on the origin, axis +z; the vertical line through
(1, 0) enters it at the bottom (s = 0) and leaves at the top (s = 50):

>>> import numpy as np
>>> tool = ToolSolid.from_cutter(Cutter("flat", 3.0))
>>> s_in, s_out = tool.line_interval(np.array([[1.0, 0, 0]]), np.array([[0, 0, 1.0]]),
...                                  np.zeros((1, 3)), np.array([[0, 0, 1.0]]))
>>> float(s_in[0]), float(s_out[0])
(0.0, 50.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import Cutter

FloatArray = NDArray[np.float64]

#: Below this ``1 - (n.a)^2`` the line counts as parallel to the tool axis
#: (its radial distance drifts by less than 1e-6 mm per mm along it).
_PARALLEL = 1e-12
#: Newton iterations for the bull-nose corner (monotone convergence, usually < 8).
_NEWTON_STEPS = 40
_NEWTON_TOL = 1e-10


def _dot(x: FloatArray, y: FloatArray) -> FloatArray:
    return x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1] + x[..., 2] * y[..., 2]


def _empty_like(x: FloatArray) -> tuple[FloatArray, FloatArray]:
    return np.full_like(x, np.inf), np.full_like(x, -np.inf)


def quadratic_interval(A: FloatArray, B: FloatArray, C: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``{s : A s^2 + 2 B s + C <= 0}`` for ``A >= 0``, as ``(lo, hi)``.

    Uses the cancellation-free root pair ``q / A`` and ``C / q``. ``A`` below
    :data:`_PARALLEL` is treated as 0 (then the set is everything or nothing).

    Examples
    --------
    >>> lo, hi = quadratic_interval(np.array([1.0]), np.array([0.0]), np.array([-4.0]))
    >>> float(lo[0]), float(hi[0])
    (-2.0, 2.0)
    """
    disc = B * B
    disc -= A * C
    miss = disc < 0.0
    np.copyto(disc, 0.0, where=miss)
    q = np.sqrt(disc, out=disc)
    np.copysign(q, B, out=q)
    q += B
    np.negative(q, out=q)
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = q / A
        r2 = np.divide(C, q, out=q)
    # fmin/fmax skip the NaN of 0/0 (a tangent line through s = 0).
    lo = np.fmin(r1, r2)
    hi = np.fmax(r1, r2, out=r2)
    parallel = A < _PARALLEL
    if parallel.any():
        np.copyto(miss, C > 0.0, where=parallel)
        np.copyto(lo, -np.inf, where=parallel)
        np.copyto(hi, np.inf, where=parallel)
    np.copyto(lo, np.inf, where=miss)
    np.copyto(hi, -np.inf, where=miss)
    return lo, hi


def slab_interval(z0: FloatArray, za: FloatArray, z_lo: float, z_hi: float) -> tuple[FloatArray, FloatArray]:
    """``{s : z_lo <= z0 + s za <= z_hi}`` as ``(lo, hi)``."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # |za| < 1e-15 is handled below
        inv = 1.0 / za
        s1 = (z_lo - z0) * inv
        s2 = (z_hi - z0) * inv
    lo = np.fmin(s1, s2)
    hi = np.fmax(s1, s2, out=s2)
    flat = np.abs(za) < 1e-15
    if flat.any():
        inside = (z0 >= z_lo) & (z0 <= z_hi)
        np.copyto(lo, np.where(inside, -np.inf, np.inf), where=flat)
        np.copyto(hi, np.where(inside, np.inf, -np.inf), where=flat)
    return lo, hi


def _intersect(a: tuple[FloatArray, FloatArray], b: tuple[FloatArray, FloatArray]) -> tuple[FloatArray, FloatArray]:
    lo, hi = np.maximum(a[0], b[0]), np.minimum(a[1], b[1])
    empty = lo > hi
    np.copyto(lo, np.inf, where=empty)
    np.copyto(hi, -np.inf, where=empty)
    return lo, hi


def _union(a: tuple[FloatArray, FloatArray], b: tuple[FloatArray, FloatArray]) -> tuple[FloatArray, FloatArray]:
    # Only valid because the union of the parts is convex (the parts overlap).
    return np.minimum(a[0], b[0]), np.maximum(a[1], b[1])


def _cylinder(z0, za, dn, dd, radius: float, z_lo: float, z_hi: float):
    A = np.maximum(1.0 - za * za, 0.0)
    side = quadratic_interval(A, dn - z0 * za, dd - z0 * z0 - radius * radius)
    return _intersect(side, slab_interval(z0, za, z_lo, z_hi))


def _sphere(z0, za, dn, dd, height: float, radius: float):
    # Centre t + height a: with e = d - height a, |e + s n|^2 <= radius^2.
    en = dn - height * za
    ee = dd - 2.0 * height * z0 + height * height
    return quadratic_interval(np.ones_like(z0), en, ee - radius * radius)


def _disc_offset_interval(z0, za, dn, dd, disc_radius: float, offset: float):
    """Line interval within ``offset`` of the disc of radius ``disc_radius`` at
    axial height ``offset`` (the bull nose's lower part: torus plus inner cylinder).

    ``g(s) = dist(x(s), disc) - offset`` is convex in ``s`` (the distance to a
    convex set along a line), so Newton's method started on the entry side of a
    bounding sphere climbs monotonically to the entry root, and started on the
    exit side to the exit root; where ``g`` stops decreasing first, the line
    misses.
    """
    A = np.maximum(1.0 - za * za, 0.0)
    B = dn - z0 * za
    C = np.maximum(dd - z0 * z0, 0.0)
    h0 = z0 - offset
    bound = _sphere(z0, za, dn, dd, offset, disc_radius + offset)

    def g_and_slope(s: FloatArray, idx: NDArray[np.intp]) -> tuple[FloatArray, FloatArray]:
        a_, b_, c_, h_, k_ = A[idx], B[idx], C[idx], h0[idx], za[idx]
        rho = np.sqrt(np.maximum(a_ * s * s + 2.0 * b_ * s + c_, 0.0))
        e = np.maximum(rho - disc_radius, 0.0)
        h = h_ + s * k_
        dist = np.sqrt(h * h + e * e)
        safe_rho = np.where(rho > 0.0, rho, 1.0)
        slope = np.where(dist > 0.0, (h * k_ + e * (a_ * s + b_) / safe_rho) / np.where(dist > 0.0, dist, 1.0), 0.0)
        return dist - offset, slope

    def newton(start: FloatArray, direction: float) -> FloatArray:
        root = np.full_like(z0, np.nan)
        idx = np.flatnonzero(np.isfinite(start))
        s = start[idx]
        for _ in range(_NEWTON_STEPS):
            if idx.size == 0:
                break
            g, slope = g_and_slope(s, idx)
            found = g <= _NEWTON_TOL
            # Moving in `direction`, g must decrease: otherwise the minimum was passed.
            lost = ~found & (direction * slope >= 0.0)
            root[idx[found]] = s[found]
            keep = ~found & ~lost
            idx, s, g, slope = idx[keep], s[keep], g[keep], slope[keep]
            s = s - g / slope
        return root

    entry = newton(bound[0], +1.0)
    exit_ = newton(np.where(np.isfinite(entry), bound[1], np.inf), -1.0)
    hit = np.isfinite(entry) & np.isfinite(exit_) & (entry <= exit_ + 1e-9)
    return np.where(hit, entry, np.inf), np.where(hit, np.maximum(exit_, entry), -np.inf)


@dataclass(frozen=True)
class ToolSolid:
    """The cutting solid of a flat, ball or bull-nose cutter.

    Parameters
    ----------
    radius : float
        Cutter radius ``r`` (mm).
    corner_radius : float
        0 for a flat end, ``radius`` for a ball end, in between for a bull nose.
    length : float
        Height of the solid above the tip (mm); the shank is a cylinder of
        radius ``r`` up to here.
    """

    radius: float
    corner_radius: float
    length: float

    @classmethod
    def from_cutter(cls, cutter: Cutter, length: float | None = None) -> "ToolSolid":
        """The solid of ``cutter``: kind ``flat`` forces ``rc = 0`` and ``ball``
        ``rc = r``; any other kind uses its ``corner_radius``."""
        r = float(cutter.radius)
        if not r > 0:
            raise InputError(f"must be > 0, got {r:g}", field="cutter.radius")
        if cutter.kind == "flat":
            rc = 0.0
        elif cutter.kind == "ball":
            rc = r
        else:
            rc = float(cutter.corner_radius)
        if not 0.0 <= rc <= r:
            raise InputError(f"must be between 0 and the radius {r:g}, got {rc:g}", field="cutter.corner_radius")
        height = float(cutter.length if length is None else min(length, cutter.length))
        if not height > rc:
            raise InputError(f"must be > the corner radius {rc:g}, got {height:g}", field="cutter.length")
        return cls(r, rc, height)

    @property
    def shape(self) -> str:
        if self.corner_radius == 0.0:
            return "flat"
        return "ball" if self.corner_radius == self.radius else "bull"

    def profile(self, z: FloatArray) -> FloatArray:
        """``R(z)``: the tool radius at axial height ``z`` (NaN outside ``[0, length]``)."""
        z = np.asarray(z, float)
        r, rc = self.radius, self.corner_radius
        corner = (r - rc) + np.sqrt(np.maximum(rc * rc - (rc - z) ** 2, 0.0))
        R = np.where(z < rc, corner, r)
        return np.where((z >= 0.0) & (z <= self.length), R, np.nan)

    def contains(self, x: FloatArray, tip: FloatArray, axis: FloatArray) -> NDArray[np.bool_]:
        """True for points ``x`` inside the tool at ``(tip, axis)`` (broadcast)."""
        d = np.asarray(x, float) - tip
        z = _dot(d, axis)
        rho2 = np.maximum(_dot(d, d) - z * z, 0.0)
        R = self.profile(z)
        return np.isfinite(R) & (rho2 <= R * R)

    def interval(self, z0: FloatArray, za: FloatArray, dn: FloatArray, dd: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(s_in, s_out)`` from the four dot products of each line-tool pair
        (see the module docstring); ``(+inf, -inf)`` where the line misses."""
        r, rc, L = self.radius, self.corner_radius, self.length
        if rc == 0.0:
            return _cylinder(z0, za, dn, dd, r, 0.0, L)
        if rc == r:
            bottom = _sphere(z0, za, dn, dd, r, r)
            if L < 2.0 * r:  # else the sphere lies within 0 <= z <= L
                bottom = _intersect(bottom, slab_interval(z0, za, 0.0, L))
        else:
            bottom = _intersect(_disc_offset_interval(z0, za, dn, dd, r - rc, rc), slab_interval(z0, za, 0.0, L))
        return _union(bottom, _cylinder(z0, za, dn, dd, r, rc, L))

    def line_interval(self, p: FloatArray, n: FloatArray, tip: FloatArray, axis: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(s_in, s_out)`` of the lines ``p + s n`` (unit ``n``) against the
        tools at ``(tip, axis)``; all arrays (..., 3), broadcast together."""
        d = np.asarray(p, float) - tip
        return self.interval(_dot(d, axis), _dot(n, axis), _dot(d, n), _dot(d, d))
