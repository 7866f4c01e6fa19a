"""The ``hilbert`` strategy: Hilbert curve over the grid's cells with local refinement.

Base curve. On a ``2^k x 2^k`` grid of cells it is the classic Hilbert curve
(the same visiting order as the ``hilbertcurve`` package: it starts at cell
(0, 0) and ends at cell (2^k - 1, 0)). Other sizes use the generalised
Hilbert curve of Červený (the "gilbert" algorithm, 2018, BSD-2-Clause): for
any rectangle consecutive cells are neighbours except for at most one
diagonal step, which is better for machining than embedding the grid in the
next power of two (whose skipped cells would cost many retracts); the path
goes round that step's corner (:func:`square_diagonals`). Inactive
cells are skipped; where that breaks the curve the pieces are joined by a
move on the surface when adjacent, else by retract, rapid and plunge.

Refinement (Griffiths, CAD 26(11) 1994). A cell visited by the curve is
entered at one corner and left at an adjacent corner (its *state*). It is
replaced by its four quarter cells, visited by the Hilbert pattern of that
state: ``Sa -> Sa' -> Sb' -> Sb`` for entry corner ``a``, exit corner ``b``
and the other two corners ``a'`` (next to ``a``) and ``b'``, with states
``(a, a'), (a, b), (a, b), (b', b)``. The sub-curve thus enters and leaves
through the same sides, and refining every cell of the order-k curve gives
exactly the order-(k+1) curve. A cell (or sub-cell) is split when the
strip model says the spacing to a neighbour at its own level is too wide:
``W > T`` with ``W = strip.chord`` and ``T = strip.spacing_limit`` between
the centres of neighbouring (sub-)cells, up to ``max_depth`` levels. The
states of the base curve come from the corner propagation in
:func:`curve_states`. (u, v) of a sub-cell centre is bilinear in the cell's
corner parameters.

Examples
--------
>>> hilbert_square(1)[0].tolist()
[[0, 0], [0, 1], [1, 1], [1, 0]]
>>> gilbert_order(3, 2).tolist()
[[0, 0], [0, 1], [1, 1], [2, 1], [2, 0], [1, 0]]
"""

from __future__ import annotations

import sys
from typing import ClassVar

import numpy as np

from csfc_core.contracts.interfaces import PathRequest, PathStrategy
from csfc_core.contracts.model import Grid, Toolpath
from csfc_core.contracts.schema import BOOLEAN, INTEGER, Option, Schema

from ._common import Chain, assemble, carry_on_reversals, cell_steps_on_surface, read_options, require_active, runs
from .linking import SAFE_HEIGHT

#: Corner k of a square at offset CORNER[k] (counter-clockwise from (0, 0)).
CORNER = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.int64)


# ----------------------------------------------------------------- the curves
def split_items(x, y, h, ent, ext, split):
    """Replace the items where ``split`` by their four Hilbert quarters, in place of order.

    Items are squares with lower corner (x, y), side h and state (entry
    corner ``ent``, exit corner ``ext``). Returns the new arrays and a bool
    array marking the children.
    """
    if split.all():  # whole level: no interleaving needed
        a, b = ent, ext
    else:
        a, b = ent[split], ext[split]
    a2, b2 = (2 * a - b) % 4, (2 * b - a) % 4
    quads = np.stack([a, a2, b2, b], axis=1)
    c_ent = np.stack([a, a, a, b2], axis=1)
    c_ext = np.stack([a2, b, b, b], axis=1)
    half = (h[split] / 2)[:, None]
    cx = x[split][:, None] + CORNER[quads, 0] * half
    cy = y[split][:, None] + CORNER[quads, 1] * half
    if split.all():
        hh = np.broadcast_to(half, cx.shape)
        return cx.ravel(), cy.ravel(), hh.ravel().copy(), c_ent.ravel(), c_ext.ravel(), np.ones(cx.size, bool)
    counts = np.where(split, 4, 1)
    pos = np.cumsum(counts) - counts
    child_pos = (pos[split][:, None] + np.arange(4)).ravel()
    out = [np.repeat(arr, counts) for arr in (x, y, h, ent, ext)]
    for arr, val in zip(out, (cx, cy, np.repeat(half, 4, axis=1), c_ent, c_ext)):
        arr[child_pos] = val.ravel()
    is_child = np.zeros(len(out[0]), bool)
    is_child[child_pos] = True
    return (*out, is_child)


def hilbert_square(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Classic Hilbert order of the 2^k x 2^k cells: ``(cells (4^k, 2), entry, exit)``."""
    x, y, h = np.zeros(1), np.zeros(1), np.full(1, float(2**k))
    ent, ext = np.zeros(1, np.int64), np.ones(1, np.int64)
    for _ in range(k):
        x, y, h, ent, ext, _c = split_items(x, y, h, ent, ext, np.ones(len(x), bool))
    return np.column_stack([x, y]).astype(np.int64), ent, ext


def gilbert_order(width: int, height: int) -> np.ndarray:
    """Generalised Hilbert order of a width x height rectangle of cells, shape (w*h, 2).

    Červený's recursive template ("gilbert", 2018): split the rectangle into
    parts of even size where possible and recurse until a part is one cell
    wide; each such part is a straight run, emitted as (start, step, count)
    and expanded with numpy.
    """
    width, height = int(width), int(height)
    runs_: list[tuple[int, int, int, int, int]] = []

    def sgn(v: int) -> int:
        return (v > 0) - (v < 0)

    def gen(x: int, y: int, ax: int, ay: int, bx: int, by: int) -> None:
        w, h = abs(ax + ay), abs(bx + by)
        dax, day, dbx, dby = sgn(ax), sgn(ay), sgn(bx), sgn(by)
        if h == 1:
            runs_.append((x, y, dax, day, w))
            return
        if w == 1:
            runs_.append((x, y, dbx, dby, h))
            return
        ax2, ay2, bx2, by2 = ax // 2, ay // 2, bx // 2, by // 2
        w2, h2 = abs(ax2 + ay2), abs(bx2 + by2)
        if 2 * w > 3 * h:
            if w2 % 2 and w > 2:  # keep the halves even where possible
                ax2, ay2 = ax2 + dax, ay2 + day
            gen(x, y, ax2, ay2, bx, by)
            gen(x + ax2, y + ay2, ax - ax2, ay - ay2, bx, by)
        else:
            if h2 % 2 and h > 2:
                bx2, by2 = bx2 + dbx, by2 + dby
            gen(x, y, bx2, by2, ax2, ay2)
            gen(x + bx2, y + by2, ax, ay, bx - bx2, by - by2)
            gen(x + (ax - dax) + (bx2 - dbx), y + (ay - day) + (by2 - dby), -bx2, -by2, -(ax - ax2), -(ay - ay2))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10000))
    try:
        if width >= height:
            gen(0, 0, width, 0, 0, height)
        else:
            gen(0, 0, 0, height, width, 0)
    finally:
        sys.setrecursionlimit(limit)
    R = np.array(runs_, dtype=np.int64)
    counts = R[:, 4]
    step = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(R[:, 0:2], counts, axis=0) + step[:, None] * np.repeat(R[:, 2:4], counts, axis=0)


def curve_states(cells: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit corners of every cell of a curve through unit cells.

    The entry corner is the corner nearest to the previous cell's exit corner
    (for the first cell: the corner farthest from the next cell); the exit
    corner is the neighbour of the entry corner nearest to the next cell's
    centre. For consecutive edge-neighbours this puts the exit on the shared
    side, so the quarters of consecutive refined cells touch; on the classic
    Hilbert curve it reproduces the classic states. (A sequential scan in
    plain Python: it runs only when a cell has to be refined.)
    """
    K = len(cells)
    ent = [0] * K
    ext = [1] * K
    xy = cells.tolist()
    offsets = CORNER.tolist()

    def d2(p, q) -> float:
        return (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2

    prev_exit = None
    for k in range(K):
        x, y = xy[k]
        corners = [(x + ox, y + oy) for ox, oy in offsets]
        if k + 1 < K:
            target = (xy[k + 1][0] + 0.5, xy[k + 1][1] + 0.5)
        elif K > 1:  # last cell: continue in the direction of arrival
            target = (2 * x - xy[k - 1][0] + 0.5, 2 * y - xy[k - 1][1] + 0.5)
        else:
            target = (x + 1.5, y + 0.5)
        if prev_exit is None:
            dist = [-d2(c, target) for c in corners]
        else:
            dist = [d2(c, prev_exit) for c in corners]
        e = dist.index(min(dist))
        c1, c2 = (e + 1) % 4, (e + 3) % 4
        out = c1 if d2(corners[c1], target) <= d2(corners[c2], target) else c2
        ent[k], ext[k] = e, out
        prev_exit = corners[out]
    return np.array(ent, np.int64), np.array(ext, np.int64)


def base_curve(shape: tuple[int, int]) -> tuple[np.ndarray, str, tuple[np.ndarray, np.ndarray] | None]:
    """Cell order of the base curve, its name and (for 2^k squares) its states."""
    n, m = shape
    k = int(round(np.log2(n))) if n > 0 else 0
    if n == m and 2**k == n:
        cells, ent, ext = hilbert_square(k)
        return cells, "hilbert", (ent, ext)
    return gilbert_order(n, m), "gilbert", None


# --------------------------------------------------------------- refinement
def grid_uv(grid: Grid, xi: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """(u, v) at fractional cell coordinates, bilinear in each cell's corners."""
    n, m = grid.cell_shape
    i = np.clip(np.floor(xi).astype(np.int64), 0, n - 1)
    j = np.clip(np.floor(eta).astype(np.int64), 0, m - 1)
    s, t = (xi - i)[..., None], (eta - j)[..., None]
    P = grid.nodes()
    return (1 - s) * (1 - t) * P[i, j] + s * (1 - t) * P[i + 1, j] + s * t * P[i + 1, j + 1] + (1 - s) * t * P[i, j + 1]


def too_wide(grid: Grid, strip, x: np.ndarray, y: np.ndarray, h: np.ndarray) -> np.ndarray:
    """True for items whose spacing to a same-level neighbour violates W <= T."""
    n, m = grid.cell_shape
    xc, yc = x + h / 2, y + h / 2
    centre = grid_uv(grid, xc, yc)
    bad = np.zeros(len(x), bool)
    for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        xn, yn = xc + dx * h, yc + dy * h
        inside = (xn > 0) & (xn < n) & (yn > 0) & (yn < m)
        if not inside.any():
            continue
        a = centre[inside]
        b = grid_uv(grid, xn[inside], yn[inside])
        W = np.asarray(strip.chord(a, b), float)
        T = np.asarray(strip.spacing_limit(a, b), float)
        bad[inside] |= W > T * (1 + 1e-12)
    return bad


def items_adjacent(active, x, y, h) -> np.ndarray:
    """True where consecutive items touch and the move between them stays on active cells."""
    x1, y1, h1 = x[:-1], y[:-1], h[:-1]
    x2, y2, h2 = x[1:], y[1:], h[1:]
    eps = 1e-9
    ox = np.minimum(x1 + h1, x2 + h2) - np.maximum(x1, x2)
    oy = np.minimum(y1 + h1, y2 + h2) - np.maximum(y1, y2)
    touch = (ox > -eps) & (oy > -eps)
    ca = np.column_stack([np.floor(x1 + h1 / 2), np.floor(y1 + h1 / 2)]).astype(np.int64)
    cb = np.column_stack([np.floor(x2 + h2 / 2), np.floor(y2 + h2 / 2)]).astype(np.int64)
    same = np.all(ca == cb, axis=1)
    return touch & (same | cell_steps_on_surface(active, ca, cb))


def square_diagonals(active, x, y, h) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Items with each diagonal step of the curve turned into two sides of a square.

    Gilbert's curve on an odd-sized rectangle has a diagonal step (and refining its two cells
    keeps a shorter one). The tool arriving at the first of the two cells then turns back by
    135 degrees: nothing cuts the part of that cell ahead of its contact point, and a flat end
    left 1.25 h there on a concave cylinder. Going round the corner through the centre of a
    neighbouring (sub-)cell, the one that retraces neither the arrival nor the departure, makes
    the turns 90 degrees and cuts it. Only items at corner contact (not overlapping sides) are
    changed, and only through an active cell. Where both corners retrace (a Z: arrival and
    departure parallel) one turn back is left, and marked. Returns the items and, per item, True
    where the path still turns back (one item per Z).
    """
    if len(x) < 2:
        return x, y, h, np.zeros(len(x), bool)
    eps = 1e-9
    xc, yc = x + h / 2, y + h / 2
    ox = np.minimum(x[:-1] + h[:-1], x[1:] + h[1:]) - np.maximum(x[:-1], x[1:])
    oy = np.minimum(y[:-1] + h[:-1], y[1:] + h[1:]) - np.maximum(y[:-1], y[1:])
    diagonal = np.flatnonzero((np.abs(ox) < eps) & (np.abs(oy) < eps))
    if len(diagonal) == 0:
        return x, y, h, np.zeros(len(x), bool)
    n, m = active.shape
    inserts: list[tuple[int, float, float, float]] = []
    back_at: list[int] = []  # items (old numbering) where the path turns back
    for k in diagonal.tolist():
        a, b = np.array([xc[k], yc[k]]), np.array([xc[k + 1], yc[k + 1]])
        s = float(min(h[k], h[k + 1]))
        sx, sy = np.sign(b - a)
        # the corner's centre, a step of the smaller item from a towards b along one axis
        options = [a + [sx * s, 0.0], a + [0.0, sy * s]] if h[k] <= h[k + 1] else [b - [sx * s, 0.0], b - [0.0, sy * s]]
        arrival = a - np.array([xc[k - 1], yc[k - 1]]) if k > 0 else None
        departure = np.array([xc[k + 2], yc[k + 2]]) - b if k + 2 < len(x) else None

        def fits(c) -> bool:
            i, j = int(np.floor(c[0])), int(np.floor(c[1]))
            return 0 <= i < n and 0 <= j < m and bool(active[i, j])

        def back(c) -> bool:
            return arrival is not None and bool(np.dot(c - a, arrival) < -eps)

        def forth(c) -> bool:
            return departure is not None and bool(np.dot(b - c, departure) < -eps)

        # Stable sort: the first option that retraces neither end.
        good = [c for c in options if fits(c)]
        good.sort(key=lambda c: back(c) or forth(c))
        if good:
            c = good[0]
            inserts.append((k + 1, c[0] - s / 2, c[1] - s / 2, s))
            back_at += [k] if back(c) else [k + 1] if forth(c) else []
    turn_back = np.zeros(len(x), bool)
    turn_back[back_at] = True
    if not inserts:
        return x, y, h, turn_back
    at = np.array([i for i, *_ in inserts])
    vals = np.array([v for _, *v in inserts])
    xs, ys, hs = (np.insert(arr, at, vals[:, c]) for c, arr in enumerate((x, y, h)))
    return xs, ys, hs, np.insert(turn_back, at, False)


def hilbert_items(grid: Grid, strip, refine: bool = True, max_depth: int = 3):
    """The ordered squares of the (refined) curve over the grid's active cells.

    Returns ``(x, y, h, info)``: lower corners and sides in cell units, in
    visiting order, and a dict describing the base curve and refinement.
    """
    active = grid.active
    cells, curve, states = base_curve(grid.cell_shape)
    keep = active[cells[:, 0], cells[:, 1]]
    cells = cells[keep]
    x, y = cells[:, 0].astype(float), cells[:, 1].astype(float)
    h = np.ones(len(cells))
    levels: list[int] = []
    if refine and max_depth > 0 and len(cells):
        need = too_wide(grid, strip, x, y, h)
        if need.any():
            if states is not None and keep.all():
                ent, ext = states
            else:
                ent, ext = curve_states(cells)
            for _ in range(max_depth):
                if not need.any():
                    break
                x, y, h, ent, ext, child = split_items(x, y, h, ent, ext, need)
                levels.append(int(child.sum()))
                need = np.zeros(len(x), bool)
                need[child] = too_wide(grid, strip, x[child], y[child], h[child])
    info = {
        "base_curve": curve,
        "base_cells": int(len(cells)),
        "items": int(len(x)),
        "refinement_levels": len(levels),
        "refined_items_per_level": levels,
    }
    return x, y, h, info


class HilbertStrategy(PathStrategy):
    """Hilbert curve over the cells, refined where the strip is too narrow."""

    name: ClassVar[str] = "hilbert"
    description: ClassVar[str] = "Hilbert curve over the grid cells with strip-driven local refinement (Griffiths 1994)."
    options: ClassVar[Schema] = Schema(
        [
            Option(
                "refine",
                BOOLEAN,
                "Split cells where the spacing to a neighbour exceeds the allowed strip spacing.",
                default=True,
            ),
            Option(
                "max_depth",
                INTEGER,
                "Largest number of refinement levels (each halves the spacing).",
                default=3,
                ge=0,
                le=10,
            ),
            SAFE_HEIGHT,
        ]
    )

    def plan(self, request: PathRequest) -> Toolpath:
        opts = read_options(self.options, request)
        grid = request.grid
        active = require_active(grid, request.source)
        request.progress(0, 2, "hilbert: curve and refinement")
        x, y, h, info = hilbert_items(grid, request.strip, opts["refine"], opts["max_depth"])
        n_items = len(x)
        x, y, h, turn_back = square_diagonals(active, x, y, h)
        info["diagonal_corners"] = len(x) - n_items
        request.progress(1, 2, "hilbert: linking")
        xc, yc = x + h / 2, y + h / 2
        uv = grid_uv(grid, xc, yc)
        base = np.column_stack([np.floor(xc), np.floor(yc)]).astype(np.int64)
        ok = items_adjacent(active, x, y, h)
        chains, info["reversal_points"] = [], 0
        for a, b in runs(ok):
            chain, added = carry_on_reversals(request, Chain(uv=uv[a:b], cells=base[a:b]), turn_back[a:b])
            chains.append(chain)
            info["reversal_points"] += added
        request.progress(2, 2, "hilbert: done")
        return assemble(request, chains, strategy=self.name, safe_height=opts["safe_height"], info=info)
