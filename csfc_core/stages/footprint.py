"""How far from its contact point a tool finishes the surface: the footprint reach.

A pose finishes (comes within the scallop tolerance ``h`` of) every surface
point under the part of the tool that is less than ``h`` above the surface.
For a ball end that is a small disc about the CC point; for a flat end at a
small lead it is a long tongue behind the contact point (the bottom disc
rises only at the rate ``sin(lead)``), and wherever the orientation pivots
the tool about the contact point the tongue sweeps a whole disc. The *reach*
is the radius of the smallest disc about the CC point, on the tangent plane,
that holds the footprint of every feed direction: a CC point farther than
that from a keep-out loop cannot finish anything inside it, whatever the path
does there.

The tool is the torus family of every built-in cutter (a disc of radius
``ring`` thickened by a ball of radius ``corner``: flat ``(r, 0)``, ball
``(0, r)``, bull ``(R - rc, rc)``), posed by the cutter model on a local
surface that rises towards the tool as fast as its largest concave curvature
allows in every direction (``z = k+ d^2 / 2``), the worst case over the feed
directions. The lower half of the tool is sampled (every 2 degrees round the axis)
and the sample spacing is added to the result, so the reach is an upper
bound.

Examples
--------
A flat end r = 3 mm at a 1 degree lead on a plane with h = 0.05 mm: the disc
is within h of the plane up to a = h / sin(lead) = 2.86 mm behind the contact
point, where the disc is sqrt(2 r a - a^2) = 3.0 mm wide, so the reach is
sqrt(2 r a) = 4.15 mm (plus the sampling margin):

>>> import numpy as np
>>> round(float(footprint_reach(3.0, 0.0, np.radians(1.0), 0.0, 0.0, 0.05)), 1)
4.2

A ball end r = 3 mm on a plane: sqrt(2 r h - h^2) = 0.55 mm, plus the margin:

>>> round(float(footprint_reach(0.0, 3.0, 0.0, 0.0, 0.0, 0.05)), 2)
0.64
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_PHI = np.radians(np.arange(0.0, 360.0, 2.0))  # around the tool axis
_RADIAL = 48  # samples across the disc and down the corner
_CHUNK = 256  # poses per batch (180 x 96 tool points each)


#: The poses on which the footprint is evaluated: the lead rounded down to a step of 0.5 % (a
#: smaller lead lengthens a flat end's footprint) and the concave curvature up to 1e-4 /mm (a
#: surface 0.002 mm higher over a tool diameter of 6 mm), so that results stay upper bounds and a
#: path's thousands of points share a few hundred poses.
LEAD_RATIO = 1.005
KAPPA_QUANTUM = 1e-4


def _distinct(lead: FloatArray, tilt: FloatArray, kappa: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.intp]]:
    """The distinct quantised poses of flat ``lead``, ``tilt``, ``kappa`` and, per input, its pose."""
    tiny = np.radians(1e-3)
    step = np.where(lead > tiny, np.floor(np.log(np.maximum(lead, tiny) / tiny) / np.log(LEAD_RATIO)), -1.0)
    bend = np.ceil(np.maximum(kappa, 0.0) / KAPPA_QUANTUM)
    keys, inverse = np.unique(np.stack([step, tilt, bend], axis=-1), axis=0, return_inverse=True)
    lead_q = np.where(keys[:, 0] < 0, 0.0, tiny * LEAD_RATIO ** keys[:, 0])
    return lead_q, keys[:, 1], keys[:, 2] * KAPPA_QUANTUM, inverse.ravel()


def _tool_points(ring: float, corner: float, samples: int = _RADIAL) -> tuple[FloatArray, FloatArray]:
    """Lower half of a torus-family tool in its own frame: radial distance from
    the axis and height above the tip, for every (angle, profile) sample."""
    rho = np.linspace(0.0, ring, samples) if ring > 0 else np.zeros(1)
    psi = np.linspace(0.5 * np.pi, 0.0, samples) if corner > 0 else np.zeros(0)
    radial = np.r_[rho, ring + corner * np.cos(psi)]
    height = np.r_[np.zeros_like(rho), corner * (1.0 - np.sin(psi))]
    return radial, height


def _spacing(ring: float, corner: float) -> float:
    """Largest distance between neighbouring tool samples (the result's margin)."""
    outer = ring + corner
    around = outer * (_PHI[1] - _PHI[0])
    across = max(ring / max(_RADIAL - 1, 1), corner * 0.5 * np.pi / max(_RADIAL - 1, 1))
    return float(np.hypot(around, across))


def footprint_reach(ring: float, corner: float, lead: ArrayLike, tilt: ArrayLike, kappa: ArrayLike, scallop: float) -> FloatArray:
    """Upper bound of the distance from the CC point at which the tool finishes the surface.

    Parameters
    ----------
    ring, corner : float
        The tool: a disc of radius ``ring`` thickened by a ball of radius
        ``corner`` (mm).
    lead, tilt : array_like
        Inclination and tilt of the tool (rad), as the cutter models use them.
    kappa : array_like
        Largest concave normal curvature at the CC point (1/mm; negative
        values count as 0).
    scallop : float
        The tolerance ``h`` (mm).

    Returns
    -------
    ndarray
        The reach (mm), at most the tool's diameter plus the sampling margin.
    """
    lead, tilt, kappa = np.broadcast_arrays(*(np.asarray(a, float) for a in (lead, tilt, kappa)))
    shape = lead.shape
    lead, tilt, kappa, inverse = _distinct(lead.ravel(), tilt.ravel(), kappa.ravel())
    radial, height = _tool_points(ring, corner)
    out = np.empty(lead.size)
    for s in range(0, lead.size, _CHUNK):
        out[s : s + _CHUNK] = _reach_chunk(ring, corner, radial, height, lead[s : s + _CHUNK], tilt[s : s + _CHUNK], kappa[s : s + _CHUNK], scallop)
    return (out[inverse] + _spacing(ring, corner)).reshape(shape)


def _posed_points(ring, corner, radial, height, lead, tilt, phi: FloatArray = _PHI) -> list[FloatArray]:
    """x, y, z (each (poses, 360, samples)) of the tool's lower half posed at the origin."""
    cl, sl, cw, sw = (x[:, None, None] for x in (np.cos(lead), np.sin(lead), np.cos(tilt), np.sin(tilt)))
    # Local frame: feed x, left y, normal z. e1 points from the axis to the
    # tool's lowest circle point (the contact side), e2 = a x e1.
    e1 = np.stack(np.broadcast_arrays(cl * cw, cl * sw, -sl), axis=-1)
    axis = np.stack(np.broadcast_arrays(sl * cw, sl * sw, cl), axis=-1)
    e2 = np.cross(axis, e1)
    # The contact point is at the origin: tip = rc n - ring e1 - rc a (see the cutter models).
    n = np.array([0.0, 0.0, 1.0])
    tip = corner * n - ring * e1 - corner * axis
    c, s = np.cos(phi)[None, :, None], np.sin(phi)[None, :, None]
    r, z = radial[None, None, :], height[None, None, :]
    return [tip[..., k] + r * (c * e1[..., k] + s * e2[..., k]) + z * axis[..., k] for k in range(3)]


def _reach_chunk(ring, corner, radial, height, lead, tilt, kappa, h) -> FloatArray:
    """:func:`footprint_reach` for one batch of poses (no margin)."""
    pts = _posed_points(ring, corner, radial, height, lead, tilt)
    d2 = pts[0] ** 2 + pts[1] ** 2
    above = pts[2] - 0.5 * kappa[:, None, None] * d2
    inside = above <= h
    return np.sqrt(np.where(inside, d2, 0.0).reshape(len(lead), -1).max(axis=1))


def footprint_trail(ring: float, corner: float, lead: ArrayLike, tilt: ArrayLike, scallop: float) -> tuple[FloatArray, FloatArray]:
    """How far behind the CC point the footprint is widest, on each side.

    The footprint's leftmost and rightmost points (on the tangent plane, the
    feed along +x) are where a pass's strip edges are cut; a flat end at a
    small lead cuts them a tool radius behind its contact point, a ball end
    beside it. Returns ``(left, right)``: the distances (mm, >= 0) behind
    the CC point of those two points.

    >>> import numpy as np
    >>> [round(float(x), 2) for x in footprint_trail(3.0, 0.0, np.radians(1.0), 0.0, 0.2)]
    [3.0, 3.0]
    >>> [round(float(x), 2) for x in footprint_trail(0.0, 3.0, 0.0, 0.0, 0.05)]
    [0.0, 0.0]
    """
    lead, tilt = np.broadcast_arrays(np.asarray(lead, float), np.asarray(tilt, float))
    shape = lead.shape
    lead, tilt, _, inverse = _distinct(lead.ravel(), tilt.ravel(), np.zeros(lead.size))
    radial, height = _tool_points(ring, corner)
    left, right = np.empty(lead.size), np.empty(lead.size)
    for s in range(0, lead.size, _CHUNK):
        x, y, z = (p.reshape(len(lead[s : s + _CHUNK]), -1) for p in _posed_points(ring, corner, radial, height, lead[s : s + _CHUNK], tilt[s : s + _CHUNK]))
        inside = z <= scallop
        rows = np.arange(len(x))
        left[s : s + _CHUNK] = -x[rows, np.argmax(np.where(inside, y, -np.inf), axis=1)]
        right[s : s + _CHUNK] = -x[rows, np.argmin(np.where(inside, y, np.inf), axis=1)]
    return np.maximum(left[inverse], 0.0).reshape(shape), np.maximum(right[inverse], 0.0).reshape(shape)


def footprint_outline(
    ring: float, corner: float, lead: ArrayLike, tilt: ArrayLike, kappa: ArrayLike, scallop: float, directions: int = 32
) -> FloatArray:
    """The footprint's outline on the tangent plane, about the CC point (feed along +x, left +y).

    For each of ``directions`` angles ``beta`` round the contact point, the
    footprint's farthest point along ``(cos beta, sin beta)`` (its support
    point), pushed that way by the sampling margin: the convex polygon
    through them holds the footprint (of a tool posed as in
    :func:`footprint_reach`, on a surface rising as ``kappa`` allows). A
    path that knows its feed can keep this polygon off a keep-out loop,
    where :func:`footprint_reach` has to allow for every feed.

    Returns
    -------
    ndarray
        ``(..., directions, 2)`` points (mm), ``...`` the broadcast shape of
        ``lead``, ``tilt`` and ``kappa``.

    A flat end r = 3 mm at a 1 degree lead on a plane with h = 0.2 mm: the
    whole bottom disc is within h (it rises by 2 r sin(lead) = 0.1 mm), so the
    outline is that disc, centred a radius behind the contact point:

    >>> import numpy as np
    >>> o = footprint_outline(3.0, 0.0, np.radians(1.0), 0.0, 0.0, 0.2, directions=4)
    >>> np.round(o, 1).tolist()
    [[0.1, 0.0], [-3.0, 3.1], [-6.1, 0.0], [-3.0, -3.1]]
    """
    lead, tilt, kappa = np.broadcast_arrays(*(np.asarray(a, float) for a in (lead, tilt, kappa)))
    shape = lead.shape
    lead, tilt, kappa, inverse = _distinct(lead.ravel(), tilt.ravel(), kappa.ravel())
    radial, height = _tool_points(ring, corner)
    beta = 2.0 * np.pi * np.arange(directions) / directions
    margin = _spacing(ring, corner)
    out = np.empty((lead.size, directions, 2))
    for s in range(0, lead.size, _CHUNK):
        n = len(lead[s : s + _CHUNK])
        x, y, z = (p.reshape(n, -1) for p in _posed_points(ring, corner, radial, height, lead[s : s + _CHUNK], tilt[s : s + _CHUNK]))
        inside = z - 0.5 * kappa[s : s + _CHUNK, None] * (x * x + y * y) <= scallop
        rows = np.arange(n)
        for k, b in enumerate(beta):
            # The contact point (the origin) is always in the footprint: it touches the surface.
            support = np.where(inside, x * np.cos(b) + y * np.sin(b), 0.0)
            best = np.argmax(support, axis=1)
            far = support[rows, best] > 0
            out[s : s + _CHUNK, k, 0] = np.where(far, x[rows, best], 0.0) + margin * np.cos(b)
            out[s : s + _CHUNK, k, 1] = np.where(far, y[rows, best], 0.0) + margin * np.sin(b)
    return out[inverse].reshape(*shape, directions, 2)


def edge_offset(
    ring: float, corner: float, lead: ArrayLike, tilt: ArrayLike, bend: tuple[ArrayLike, ArrayLike, ArrayLike],
    scallop: float, edge_kappa: ArrayLike, clearance: float, side: ArrayLike, coarse: bool = False,
) -> tuple[FloatArray, FloatArray]:
    """How far from a boundary edge a pass along it runs so that what it finishes stops
    ``clearance`` short of the edge, and how far behind its contact point it cuts nearest.

    The pass is fed along the edge (+x, left +y) with its CC points on the offset curve, the
    boundary on the ``side`` (+1 left, -1 right). The footprint is every tool point (posed as
    the cutter models pose it) within ``scallop`` of the local quadric surface
    ``z = (kff x^2 + 2 kfl x y + kll y^2) / 2`` (``bend`` = (kff, kfl, kll), 1/mm, positive
    where it bends towards the tool). The boundary is, locally, a circle of curvature
    ``edge_kappa`` (1/mm; > 0 where it turns round the boundary's inside, as a convex island's
    loop does; 0 straight), and the CC path runs on the concentric circle the offset away, so
    the footprint sweeps round the same centre: a point ``y`` towards the boundary and ``x``
    along the feed comes within ``sqrt((rho + o - y)^2 + x^2)`` of it (``rho = 1 / kappa``).
    On a straight edge that is ``o - y``: the offset is the footprint's widest point plus the
    clearance. Round a convex island a footprint that trails the contact point (a flat end at
    a small lead) swings wide of it and must run nearer; inside a concave loop, further off.
    Turned with the pass, a trailing point also lies over another part of the surface when it
    comes abreast of the contact point than on a straight pass (:func:`_swept_surface`), so
    round a curved edge the footprint is taken as the turned pose sees the surface.

    The tool is sampled finely, since the offset must not fall short of the footprint (the pass
    would then reach into the edge's clearance: within about 0.03 mm); ``coarse`` samples it as
    the reach does, about four times faster (within about 0.08 mm, either way), for comparing
    offsets sampled alike. Where the rounds round a curved edge alternate, ``coarse`` takes the
    nearer offset, else the farther.

    Returns ``(offset, trail)`` (mm): the offset, and how far behind the CC point the
    footprint's widest point towards the boundary is (its trail, which a pass must carry past a
    corner). NaN where no tool point is within ``scallop``.

    A ball end r = 3 mm on a plane, h = 0.05 mm, 0.25 mm clear of a straight edge: its footprint
    is the disc of radius sqrt(2 r h - h^2) = 0.546 mm about the contact point (found to the
    sampling's 0.02 mm), so the pass runs 0.80 mm off the edge:

    >>> import numpy as np
    >>> o, a = edge_offset(0.0, 3.0, 0.0, 0.0, (0.0, 0.0, 0.0), 0.05, 0.0, 0.25, 1.0)
    >>> round(float(o), 2), round(float(a), 2)
    (0.77, 0.0)
    """
    lead, tilt, kff, kfl, kll, edge_kappa, side = np.broadcast_arrays(
        *(np.asarray(a, float) for a in (lead, tilt, *bend, edge_kappa, side)))
    shape = lead.shape
    args = [a.ravel() for a in (lead, tilt, kff, kfl, kll, edge_kappa, side)]
    radial, height = _tool_points(ring, corner, _RADIAL if coarse else _EDGE_RADIAL)
    phi = _PHI if coarse else _EDGE_PHI
    offset, trail = np.empty(lead.size), np.empty(lead.size)
    for s in range(0, lead.size, _EDGE_CHUNK):
        chunk = [a[s : s + _EDGE_CHUNK] for a in args]
        offset[s : s + _EDGE_CHUNK], trail[s : s + _EDGE_CHUNK] = _edge_chunk(ring, corner, radial, height, phi, *chunk, scallop, clearance, coarse)
    return offset.reshape(shape), trail.reshape(shape)


#: Bisection steps of :func:`edge_offset` round a curved edge (the offset to 1e-6 of the tool's size).
_EDGE_BISECT = 30
#: :func:`edge_offset` samples the tool three times as densely across its profile, and 4/3 as densely round
#: its axis, as the reach does: the offset is not padded by the sampling's spacing (it would move
#: the pass off the edge as much as onto it), so it is measured finely (within about 0.03 mm).
_EDGE_RADIAL = 3 * _RADIAL
_EDGE_PHI = np.radians(np.arange(0.0, 360.0, 1.5))
_EDGE_CHUNK = 16


def _edge_chunk(ring, corner, radial, height, phi, lead, tilt, kff, kfl, kll, kappa, side, h, clearance, lower=False):
    x, y, z = (p.reshape(len(lead), -1) for p in _posed_points(ring, corner, radial, height, lead, tilt, phi))
    y = y * side[:, None]  # towards the boundary
    kfl = kfl * side  # the surface in the mirrored frame
    surface = 0.5 * (kff[:, None] * x**2 + 2.0 * kfl[:, None] * x * y + kll[:, None] * y**2)
    inside = z - surface <= h
    rows = np.arange(len(lead))
    widest = np.argmax(np.where(inside, y, -np.inf), axis=1)
    y_max, x_at = y[rows, widest], x[rows, widest]
    found = inside.any(axis=1)
    offset = y_max + clearance
    curved = found & (np.abs(kappa) * (ring + corner) > 1e-3)
    if curved.any():
        c = np.flatnonzero(curved)
        rho = 1.0 / kappa[c]
        xs, ys, zs = x[c], y[c], z[c]
        # Turned, the quadric under a point is the same form at the same distance: no point
        # higher above the tangent plane than h plus the largest principal curvature's rise can
        # come within h (most of a tilted tool), so only the others are turned.
        k1 = 0.5 * np.abs(kff[c] + kll[c]) + np.hypot(0.5 * (kff[c] - kll[c]), kfl[c])
        rows, cols = np.nonzero(zs - 0.5 * k1[:, None] * (xs**2 + ys**2) <= h)
        rounds = []
        for _ in range(_SWEEP_ROUNDS):
            # Swept round a centre, the footprint comes nearest it (or, round a concave edge, goes
            # farthest from it) at its upper envelope: the largest y over each strip of x; each
            # point as the turned pose sees the surface under it, the pass's centre at the last
            # round's offset (the sweep moves only slightly as the offset changes).
            centre = (rho + offset[c])[rows]
            px, py = xs[rows, cols], ys[rows, cols]
            lifted = _swept_surface(px, py, centre, kff[c][rows], kfl[c][rows], kll[c][rows])
            near = zs[rows, cols] - lifted <= h
            # The strips of x span every row's points, so that the envelopes line up.
            px_all = np.r_[px, xs.min(), xs.max()]
            xc, env = _upper_envelope(px_all, np.r_[np.where(near, py, -np.inf), -np.inf, -np.inf],
                                      np.r_[rows, 0, 0], len(c))
            offset[c] = _curved_offset(xc, env, rho, clearance)
            rounds.append(offset[c].copy())
        # Round a tight loop the rounds can alternate between two offsets: the farther one keeps
        # the clearance; a lower bound of what the pass finishes takes the nearer.
        offset[c] = (np.min if lower else np.max)(np.stack(rounds[-2:]), axis=0)
    trail = np.maximum(-x_at, 0.0)
    return np.where(np.isfinite(offset) & found, offset, np.nan), np.where(found, trail, np.nan)


#: Rounds of :func:`edge_offset`'s offset round a curved edge, each with the sweep's centre where
#: the last one put the pass (the first at the straight edge's offset); the last two are compared
#: (on random poses round radii of 2.5 to 20 mm the even rounds agreed to 1e-4 mm from the second
#: on, and two rows of 200 alternated by up to 0.06 mm).
_SWEEP_ROUNDS = 3


def _swept_surface(x: FloatArray, y: FloatArray, centre: FloatArray, kff: FloatArray, kfl: FloatArray,
                   kll: FloatArray) -> FloatArray:
    """The surface's height under the tool points ``(x, y)`` (pass frame: feed +x, towards the
    edge +y) at the moment they pass abreast of the contact point, the pass turning round a centre
    ``centre`` away on +y (negative: on -y); the surface ``(kff, kfl, kll)`` of each point's pose
    (all arrays of one shape).

    A pass that turns within the surface turns the tool with it: a point ``x`` behind the
    contact point comes abreast of it once the pass has turned by ``theta`` with
    ``tan theta = -x / (centre - y)``, and then lies ``R(theta) (x, y)`` from the contact point
    of that moment, on whose quadric its height is measured. Fed along a cylinder's axis, the
    surface across the feed rises by ``y^2 / (2 R)``; turned by a few degrees, less of that rise
    lies under the point, and a flat end's trailing edge, within h of the surface on a straight
    pass, is not on a bent one.
    """
    # cos theta = |centre - y| / D, sin theta = -x sign(centre - y) / D, D = hypot(x, centre - y).
    gap = centre - y
    sign_over_d = np.where(gap >= 0.0, 1.0, -1.0) / np.maximum(np.hypot(x, gap), 1e-12)
    xr = x * centre * sign_over_d
    yr = (y * gap - x * x) * sign_over_d
    return 0.5 * (kff * xr**2 + 2.0 * kfl * xr * yr + kll * yr**2)


#: Width (mm) of the strips of x over which :func:`_upper_envelope` takes the largest y.
_ENVELOPE_BIN = 0.02


def _upper_envelope(x: FloatArray, y: FloatArray, row: NDArray[np.intp] | None = None,
                    rows: int | None = None) -> tuple[FloatArray, FloatArray]:
    """Per row, the largest ``y`` (NaN: none) in each strip of ``x`` :data:`_ENVELOPE_BIN` wide,
    at the strip's x nearest the contact point (the points' x within the strip's width, 0.02 mm:
    next to nothing in a distance swept round a centre millimetres away). ``x`` and ``y`` are
    ``(rows, points)``, or flat with each point's ``row`` of ``rows``."""
    if row is None:
        rows = len(x)
        row = np.broadcast_to(np.arange(rows)[:, None], x.shape).ravel()
        x, y = x.ravel(), y.ravel()
    lo = np.floor(np.min(x) / _ENVELOPE_BIN)
    bins = (np.floor(x / _ENVELOPE_BIN) - lo).astype(np.intp)
    count = int(bins.max()) + 1
    env = np.full(rows * count, -np.inf)
    some = np.isfinite(y)
    key = (row * count + bins)[some]
    order = np.argsort(key, kind="stable")
    key, values = key[order], y[some][order]
    if len(key):
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        env[key[starts]] = np.maximum.reduceat(values, starts)
    env = env.reshape(rows, count)
    edges = (lo + np.arange(count)) * _ENVELOPE_BIN
    xc = np.where(edges + _ENVELOPE_BIN <= 0.0, edges + _ENVELOPE_BIN, np.where(edges >= 0.0, edges, 0.0))
    return np.broadcast_to(xc, env.shape), np.where(np.isfinite(env), env, np.nan)


def _curved_offset(x: FloatArray, y: FloatArray, rho: FloatArray, clearance: float) -> FloatArray:
    """Per row, the offset ``o`` at which the footprint points ``(x, y)`` (NaN: none) swept round
    a centre ``rho`` beyond the edge (negative: on the pass's side) come no nearer the edge than
    ``clearance`` (bisection: the nearest approach grows with ``o``)."""
    r = rho[:, None]
    convex = r > 0

    def margin(o: FloatArray) -> FloatArray:
        o = o[:, None]
        near = np.nanmin(np.hypot(r + o - y, x), axis=1) - (rho + clearance)  # centre inside the boundary
        far = (-rho - clearance) - np.nanmax(np.hypot(-r - o + y, x), axis=1)  # centre on the pass's side
        return np.where(convex[:, 0], near, far)

    lo = -np.nanmax(np.abs(y), axis=1) - 1.0
    hi = np.nanmax(y, axis=1) + clearance + np.nanmax(np.abs(x), axis=1) + 1.0
    hi = np.where(convex[:, 0], hi, np.minimum(hi, -rho))
    for _ in range(_EDGE_BISECT):
        mid = 0.5 * (lo + hi)
        ok = margin(mid) >= 0
        lo, hi = np.where(ok, lo, mid), np.where(ok, mid, hi)
    return hi
