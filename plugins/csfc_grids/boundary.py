"""Boundary-conforming initial grids: four sides, Coons patches, holes.

The outer loop of the region is split into four sides at four corners (the
four sharpest convex turns, or the corners the job gives). Transfinite
(Coons) interpolation of the sides gives the initial grid; where it folds or
leaves the region (non-convex loops), Winslow elliptic smoothing sweeps with
the boundary held fixed pull the nodes back inside (the role the paper gives
to Brackbill–Saltzman iterations in §2.6, step 1), and where those do not
suffice (L- and U-shaped regions) :func:`untangle` unfolds the grid. Boundary
nodes either stay where they were put or slide along their side during the
minimisation, parametrised by arc length ``t``; the corners stay fixed
(:class:`~.minimise.Layout`).

Holes: cells masked out, not a block-structured grid
----------------------------------------------------
A hole (pocket, island) is handled by masking: a cell wholly inside the
hole is inactive (``Grid.mask`` False), in aligned 2x2 cell blocks (cells
``2I, 2I+1`` x ``2J, 2J+1``: a block is inactive when all its cells are
inside). Cells partly in a hole stay active, so the grid reaches the hole
everywhere; the path strategies move their CC points off the hole's
keep-out (the hole grown by half the strip width) and follow every hole
with a contour pass (:mod:`csfc_paths.boundary_passes`). Reasons for
masking:

* the :class:`~csfc_core.contracts.model.Grid` of the pipeline is one structured
  index space; a block-structured grid would need several index spaces and
  interface bookkeeping in every path strategy;
* it is robust: the masked grid is the outer boundary-conforming grid, which
  is valid whatever the hole looks like, whereas fitting grid lines to an
  arbitrary hole (an index-space hole whose nodes slide on the hole loop) has
  no non-folding guarantee for the initial grid;
* aligned 2x2 blocks are exactly the circuits of cover-and-merge (Dafner et
  al.), so a connected set of active blocks still gives a single Hamiltonian
  path.

Dropping every cell that touches a hole (the earlier rule) left an uncut
band of up to one 2x2 block around each hole (4 % of the ``pocket``
example). The minimisation includes the
masked cells (the whole grid stays convex), the scallop constraint only the
node pairs of active cells.

Examples
--------
>>> import numpy as np
>>> sides = split_loop(np.array([[0, 0], [2, 0], [2, 1], [0, 1.0]]))
>>> [round(s.length, 6) for s in sides]
[2.0, 1.0, 2.0, 1.0]
>>> P, t = coons(sides, (3, 2))
>>> P[:, :, 0].tolist()
[[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import LineString, Polygon

from .functional import UntangleFunctional, corner_jacobians
from .minimise import Layout, minimise

FloatArray = NDArray[np.float64]

#: Sides in the order bottom (j = 0), right (i = n - 1), top, left; each is
#: parametrised in the direction of increasing node index.
SIDE_NAMES = ("bottom", "right", "top", "left")


class Side:
    """A boundary polyline parametrised by arc length ``t`` in [0, length].

    Beyond its ends the first and last segments are extended linearly, so
    :meth:`at` is defined (and monotone) for every ``t``.
    """

    def __init__(self, points: FloatArray):
        P = np.asarray(points, float)
        keep = np.r_[True, np.linalg.norm(np.diff(P, axis=0), axis=1) > 0]
        self.points = P[keep]
        if len(self.points) < 2:
            raise ValueError("a side needs two distinct points")
        seg = np.diff(self.points, axis=0)
        self._seglen = np.linalg.norm(seg, axis=1)
        self._dir = seg / self._seglen[:, None]
        self.s = np.r_[0.0, np.cumsum(self._seglen)]
        self.length = float(self.s[-1])
        self._line = LineString(self.points)

    def _segment(self, t: FloatArray) -> NDArray[np.intp]:
        return np.clip(np.searchsorted(self.s, t, side="right") - 1, 0, len(self._seglen) - 1)

    def at(self, t: FloatArray) -> FloatArray:
        """Points at arc length ``t``, shape ``t.shape + (2,)``."""
        t = np.asarray(t, float)
        k = self._segment(t)
        return self.points[k] + (t - self.s[k])[..., None] * self._dir[k]

    def tangent(self, t: FloatArray) -> FloatArray:
        """Unit tangent ``dc/dt`` (one-sided at vertices)."""
        return self._dir[self._segment(np.asarray(t, float))]

    def project(self, points: FloatArray) -> FloatArray:
        """Arc length of the nearest point of the side to each point."""
        pts = np.asarray(points, float)
        return np.asarray(shapely.line_locate_point(self._line, shapely.points(pts[..., 0], pts[..., 1])), float)


# ------------------------------------------------------------------ corners
def _turns(loop: FloatArray) -> FloatArray:
    """Signed turning angle at every vertex of a closed CCW loop (positive: convex)."""
    d_in = loop - np.roll(loop, 1, axis=0)
    d_out = np.roll(loop, -1, axis=0) - loop
    return np.arctan2(d_in[:, 0] * d_out[:, 1] - d_in[:, 1] * d_out[:, 0], np.einsum("ij,ij->i", d_in, d_out))


def find_corners(loop: FloatArray, corners: Sequence[Sequence[float]] | None = None) -> list[int]:
    """Indices of four corner vertices of a closed CCW loop, counter-clockwise,
    the first being the grid origin (node (0, 0)).

    A corner cell has the loop's interior angle at its corner, so a corner
    must be a strictly convex vertex (a turn > 0; at a straight or concave
    vertex the corner cell cannot be convex). ``corners`` given: each moves
    to the nearest vertex of the loop, the first listed is the origin.
    Otherwise sharp vertices (turn >= 30 degrees) are taken first, largest
    turn first; then smooth bends, scored by the turning of the loop near the
    vertex (triangular weight over a sixteenth of the perimeter), at least an eighth of the
    perimeter from the corners already chosen. Every score gets a small
    bonus for distance from the chosen corners, which spreads the corners
    of a smooth loop (a circle) evenly. The origin is the corner nearest the
    lower-left of the bounding box.

    Raises
    ------
    ValueError
        When the loop has fewer than four usable convex vertices.
    """
    loop = np.asarray(loop, float)
    n = len(loop)
    turn = _turns(loop)
    if corners is not None:
        idx = [int(np.argmin(np.linalg.norm(loop - np.asarray(c, float), axis=1))) for c in corners]
        if len(set(idx)) != 4:
            raise ValueError("the four corners must be four different vertices of the outer loop")
        if any(turn[i] <= 0 for i in idx):
            raise ValueError("every corner must be a convex vertex of the outer loop (interior angle below 180 degrees)")
        first = idx[0]
        return sorted(idx, key=lambda i: (i - first) % n)
    seg = np.linalg.norm(np.roll(loop, -1, axis=0) - loop, axis=1)
    s = np.r_[0.0, np.cumsum(seg)[:-1]]
    perimeter = float(seg.sum())
    gap = np.abs(s[:, None] - s[None, :])
    gap = np.minimum(gap, perimeter - gap)
    # Turning near each vertex, weighted by a triangular kernel a sixteenth
    # of the perimeter wide (smooth, so equal bends score equally).
    window = np.maximum(0.0, 1.0 - gap / (perimeter / 16)) @ turn
    convex = turn > 1e-9
    sharp = turn >= np.radians(30.0)
    chosen: list[int] = []
    while len(chosen) < 4:
        far = gap[:, chosen].min(axis=1) if chosen else np.full(n, perimeter / 2)
        bonus = 0.5 * far / perimeter
        # Sharp vertices first (real corners, however close: a thin strip has
        # short sides), then the strongest smooth bends, kept apart.
        for allowed, score in (
            (sharp & (far >= perimeter / 32), turn),
            (convex & (far >= perimeter / 8), np.maximum(turn, window)),
            (convex & (far >= perimeter / 32), np.maximum(turn, window)),
        ):
            if np.any(allowed):
                chosen.append(int(np.argmax(np.where(allowed, score + bonus, -np.inf))))
                break
        else:
            raise ValueError(
                "the outer loop has fewer than four convex vertices apart from each other; "
                "a boundary-conforming grid needs four corners (give region.corners, or use iso-parametric)"
            )
    lower_left = loop.min(axis=0)
    first = min(chosen, key=lambda c: float(np.linalg.norm(loop[c] - lower_left)))
    return sorted(chosen, key=lambda i: (i - first) % n)


def split_loop(loop: FloatArray, corners: Sequence[Sequence[float]] | None = None) -> list[Side]:
    """The four :class:`Side` s (bottom, right, top, left) of a closed CCW loop."""
    loop = np.asarray(loop, float)
    idx = find_corners(loop, corners)
    n = len(loop)

    def path(i: int, j: int) -> FloatArray:
        steps = (j - i) % n
        return loop[[(i + m) % n for m in range(steps + 1)]]

    c0, c1, c2, c3 = idx
    # Top and left run against the loop so that t grows with the node index.
    return [Side(path(c0, c1)), Side(path(c1, c2)), Side(path(c2, c3)[::-1]), Side(path(c3, c0)[::-1])]


# -------------------------------------------------------------- initial grid
def coons(
    sides: Sequence[Side], shape: tuple[int, int], params: Sequence[FloatArray] | None = None
) -> tuple[FloatArray, list[FloatArray]]:
    """Transfinite interpolation of four sides.

    Boundary nodes sit at the arc lengths ``params = [bottom, right, top,
    left]`` (each including both corners), by default uniform in arc length.
    Returns the node array (nx, ny, 2) and the parameters used.
    """
    nx, ny = shape
    bottom, right, top, left = sides
    if params is None:
        tb, tt = np.linspace(0, bottom.length, nx), np.linspace(0, top.length, nx)
        tl, tr = np.linspace(0, left.length, ny), np.linspace(0, right.length, ny)
    else:
        tb, tr, tt, tl = (np.asarray(t, float) for t in params)
    B, T, L, R = bottom.at(tb), top.at(tt), left.at(tl), right.at(tr)
    c00, c10, c11, c01 = B[0], B[-1], T[-1], T[0]
    # Blend with the boundary nodes' own normalised positions, so that a
    # non-uniform boundary distribution carries into the interior.
    s = (0.5 * (tb / bottom.length + tt / top.length))[:, None, None]
    r = (0.5 * (tl / left.length + tr / right.length))[None, :, None]
    P = (1 - r) * B[:, None] + r * T[:, None] + (1 - s) * L[None, :] + s * R[None, :]
    P -= (1 - s) * (1 - r) * c00 + s * (1 - r) * c10 + s * r * c11 + (1 - s) * r * c01
    P[:, 0], P[:, -1], P[0, :], P[-1, :] = B, T, L, R
    return P, [tb, tr, tt, tl]


def winslow_smooth(P: FloatArray, iterations: int, *, until_valid: bool = False, inside=None) -> tuple[FloatArray, int]:
    """Jacobi sweeps of the Winslow (elliptic) equations, boundary nodes fixed.

    ``alpha x_xixi - 2 beta x_xieta + gamma x_etaeta = 0`` with central
    differences. The continuous solution is a diffeomorphism for any simply
    connected region (its inverse is harmonic onto a convex rectangle), which
    is why these sweeps untangle interpolated grids. With ``until_valid`` the
    sweeps stop as soon as every corner Jacobian is positive and (if
    ``inside`` is given, a function of the node array returning a bool array)
    every node is inside. Returns the grid and the number of sweeps done.
    """
    P = P.copy()
    for it in range(iterations):
        if until_valid and _acceptable(P, inside):
            return P, it
        xe = 0.5 * (P[1:-1, 2:] - P[1:-1, :-2])
        xx = 0.5 * (P[2:, 1:-1] - P[:-2, 1:-1])
        alpha = np.einsum("...i,...i->...", xe, xe)[..., None]
        gamma = np.einsum("...i,...i->...", xx, xx)[..., None]
        beta = np.einsum("...i,...i->...", xx, xe)[..., None]
        cross_d = P[2:, 2:] - P[2:, :-2] - P[:-2, 2:] + P[:-2, :-2]
        new = alpha * (P[2:, 1:-1] + P[:-2, 1:-1]) + gamma * (P[1:-1, 2:] + P[1:-1, :-2]) - 0.5 * beta * cross_d
        denom = 2.0 * (alpha + gamma)
        P[1:-1, 1:-1] = np.where(denom > 0, new / np.where(denom > 0, denom, 1.0), P[1:-1, 1:-1])
    return P, iterations


def untangle(P: FloatArray, *, iterations: int = 2000, fraction: float = 0.05) -> FloatArray:
    """Unfold a grid with the boundary held fixed.

    Minimises :class:`~.functional.UntangleFunctional` (every corner
    Jacobian pushed above ``fraction`` of the mean cell area) with L-BFGS,
    then a few Winslow sweeps restore smoothness where they keep it valid.
    Returns the best grid found; check it with :func:`is_valid`.
    """
    shape = P.shape[:2]
    area = float(np.abs(corner_jacobians(P)).mean())
    layout = Layout(shape, None)
    result = minimise(UntangleFunctional(shape, fraction * area), layout, P, max_iter=iterations, ftol=1e-15, gtol=0.0)
    Q = result.P
    smooth, _ = winslow_smooth(Q, 20)
    return smooth if is_valid(smooth) else Q


def _acceptable(P: FloatArray, inside) -> bool:
    if not np.all(corner_jacobians(P) > 0):
        return False
    return inside is None or bool(np.all(inside(P)))


def is_valid(P: FloatArray) -> bool:
    """True when every corner Jacobian of every cell is positive."""
    return bool(np.all(corner_jacobians(P) > 0))


# --------------------------------------------------------------------- holes
def meets_region(quads, outer, holes: Sequence[FloatArray]) -> NDArray[np.bool_]:
    """Cells (shapely quadrilaterals) whose interior meets the region's: the
    outer loop minus the holes, with positive area."""
    region = Polygon(outer, list(holes))
    shapely.prepare(region)
    return shapely.intersects(region, quads) & ~shapely.touches(region, quads)


def hole_mask(P: FloatArray, holes: Sequence[FloatArray], *, blocks: bool = True) -> NDArray[np.bool_] | None:
    """Active-cell mask: False for cells wholly inside a hole (with ``blocks``,
    for aligned 2x2 blocks wholly inside). Cells partly in a hole stay active.

    Returns None when there are no holes.
    """
    if not holes:
        return None
    quads = shapely.polygons(np.stack([P[:-1, :-1], P[1:, :-1], P[1:, 1:], P[:-1, 1:]], axis=-2))
    inside = np.zeros((P.shape[0] - 1, P.shape[1] - 1), bool)
    for hole in holes:
        hp = Polygon(hole)
        shapely.prepare(hp)
        inside |= shapely.covers(hp, quads)
    return block_expand(~inside) if blocks else ~inside


def block_expand(flags: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Set every aligned 2x2 block of cells that contains a True cell to True."""
    nx, ny = flags.shape
    px, py = nx + nx % 2, ny + ny % 2
    padded = np.zeros((px, py), bool)
    padded[:nx, :ny] = flags
    block = padded.reshape(px // 2, 2, py // 2, 2).any(axis=(1, 3))
    return np.repeat(np.repeat(block, 2, axis=0), 2, axis=1)[:nx, :ny]
