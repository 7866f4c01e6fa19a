"""Composite surfaces: a structured grid of B-spline/NURBS patches machined as one surface.

.. code-block:: toml

    [surface]
    kind = "composite"
    layout = [2, 1]            # patches along u, along v (default: one row along u)

    [[surface.patches]]        # patches in order, u fastest: (0,0), (1,0), ..., (0,1), ...
    file = "left.json"
    [[surface.patches]]
    degree = [3, 3]            # or inline, with the keys of kind = "bspline"
    ...

What is supported
-----------------
Patches that form a *structured* arrangement: an ``n_u x n_v`` grid in which
neighbours share a whole edge. The patches are merged **exactly** into one
B-spline surface on a global (u, v): each patch keeps its own parameter
length, shifted so that it starts where its left/lower neighbour ends (the
global domain starts at (0, 0)), and the
join becomes a knot of multiplicity ``degree`` (C0 as a spline; a G1/C1 join
stays G1/C1, and two halves of one surface split at a knot give back that
surface). Every later stage then sees a single surface: the grid, the path and
the region (the whole global domain) cross the joins without special cases.

Requirements, each checked with an error naming the patch and key:

* all patches have the same degrees;
* patches of one column have the same u knots, patches of one row the same v
  knots (up to a shift of the parameter), and the knot vectors are clamped;
* a shared edge has the same control points (within ``gap_tolerance`` mm) and
  proportional weights, i.e. the two patches meet along the same curve (C0).

Creases (G1 breaks) are allowed and reported as ``composite_info``
``max_crease_deg``; ``max_crease`` turns large ones into an error.

Not supported: patches whose shared edges have different knots (insert knots
in the CAD system first), patches of different degrees (no degree elevation),
T-junctions or unstructured patch layouts, and trimmed patches (STEP/IGES faces
with their own loops). Such parts are machined as one job per patch.

Examples
--------
Two bilinear patches side by side make one surface over u in [0, 2]:

>>> left = {"degree": [1, 1], "knots_u": [0, 0, 1, 1], "knots_v": [0, 0, 1, 1],
...         "control_points": [[[0, 0, 0], [0, 10, 0]], [[10, 0, 0], [10, 10, 0]]]}
>>> right = dict(left, control_points=[[[10, 0, 0], [10, 10, 0]], [[20, 0, 5], [20, 10, 5]]])
>>> s = merge_patches([left, right], (2, 1))
>>> s.domain, s.point(1.5, 0.5).tolist()
(((0.0, 2.0), (0.0, 1.0)), [15.0, 5.0, 2.5])
>>> round(s.composite_info["max_crease_deg"], 2)
26.57
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, ClassVar, Sequence

import numpy as np

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import LoadContext, SurfaceLoader
from csfc_core.contracts.schema import BOOLEAN, INTEGER, NUMBER, PATH, REQUIRED, TABLE, ListOf, Option, Schema

from ._net_input import Net, check_net
from .bspline import NET_KEYS, BSplineSurface, _check_inline_or_file, _net_options, read_net_file

#: Samples along each shared edge for the crease angle.
EDGE_SAMPLES = 65

PATCH_OPTIONS = Schema(
    [Option("file", PATH, "JSON or npz file of the patch's net (instead of the inline keys)."), *_net_options()],
    check=_check_inline_or_file,
)


def _transposed(net: Net) -> Net:
    """The same net with u and v swapped (so that one routine merges along both)."""
    W = None if net.weights is None else net.weights.T
    return Net(net.degree[::-1], net.knots_v, net.knots_u, net.control_points.transpose(1, 0, 2), W)


def _is_clamped(t: np.ndarray, p: int) -> bool:
    return bool(np.all(t[: p + 1] == t[0]) and np.all(t[-p - 1:] == t[-1]))


class _Merge:
    """Merges nets along u; ``names[k]`` and ``axis`` word the errors."""

    def __init__(self, gap_tolerance: float, source: str | None):
        self.gap_tolerance = gap_tolerance
        self.source = source
        self.max_gap = 0.0
        self.creases: list[float] = []

    def fail(self, name: str, reason: str) -> InputError:
        return InputError(reason, source=self.source, field=name)

    def along_u(self, nets: Sequence[Net], names: Sequence[str], axis: str = "u") -> Net:
        other = "v" if axis == "u" else "u"
        first = nets[0]
        p, q = first.degree
        for net, name in zip(nets, names):
            if net.degree != first.degree:
                raise self.fail(f"{name}.degree", f"is {list(_oriented(net.degree, axis))}, {names[0]} has "
                                f"{list(_oriented(first.degree, axis))}: all patches need the same degrees")
            if not _is_clamped(net.knots_u, p):
                raise self.fail(f"{name}.knots_{axis}", f"must be clamped (first and last knot repeated "
                                f"degree + 1 = {p + 1} times) for the patch to join its neighbours")
            tv, tv0 = net.knots_v - net.knots_v[q], first.knots_v - first.knots_v[q]
            if tv.shape != tv0.shape or not np.allclose(tv, tv0, rtol=0, atol=1e-12 * max(1.0, np.ptp(tv0))):
                raise self.fail(f"{name}.knots_{other}", f"must equal the {other} knots of {names[0]} (up to a "
                                f"shift): patches that meet along {axis} share their {other} knots; insert knots "
                                "in the CAD system to make them match")
        knots = [nets[0].knots_u - nets[0].knots_u[p]]
        points, weights = [nets[0].control_points], [_weights(nets[0])]
        for k in range(1, len(nets)):
            net, prev_w = nets[k], weights[-1]
            offset = knots[-1][-1]
            w = _weights(net)
            # Scaling all weights of a patch leaves it unchanged: match the neighbour's edge.
            ratio = prev_w[-1] / w[0]
            if not np.allclose(ratio, ratio[0], rtol=1e-9, atol=0):
                raise self.fail(f"{names[k]}.weights", f"the weights of the edge shared with {names[k - 1]} are "
                                "not proportional to its: the patches do not meet along the same curve")
            w = w * ratio[0]
            gap = float(np.linalg.norm(points[-1][-1] - net.control_points[0], axis=-1).max())
            self.max_gap = max(self.max_gap, gap)
            if gap > self.gap_tolerance:
                raise self.fail(f"{names[k]}.control_points", f"its first {axis} edge is {gap:.3g} mm away from the "
                                f"last {axis} edge of {names[k - 1]} (gap_tolerance = {self.gap_tolerance:g} mm): "
                                f"the patches must share that edge")
            self.creases.append(_crease(nets[k - 1], net, axis))
            shared = 0.5 * (points[-1][-1] + net.control_points[0])
            points[-1] = np.concatenate([points[-1][:-1], shared[None]])
            points.append(net.control_points[1:])
            weights.append(w[1:])
            t = net.knots_u - net.knots_u[p] + offset
            knots[-1] = knots[-1][:-1]  # the join keeps multiplicity p (C0)
            knots.append(t[p + 1:])
        W = np.concatenate(weights)
        rational = any(n.weights is not None for n in nets)
        return Net(first.degree, np.concatenate(knots), first.knots_v - first.knots_v[q],
                   np.concatenate(points), W if rational else None)


def _oriented(degree: tuple[int, int], axis: str) -> tuple[int, int]:
    return degree if axis == "u" else degree[::-1]


def _weights(net: Net) -> np.ndarray:
    return np.ones(net.control_points.shape[:2]) if net.weights is None else net.weights


def _crease(a: Net, b: Net, axis: str) -> float:
    """Largest angle (deg) between the normals of ``a`` at its last u and ``b`` at its first u."""
    sa, sb = BSplineSurface.from_net(a), BSplineSurface.from_net(b)
    t = np.linspace(*sa.domain[1], EDGE_SAMPLES)
    # Each patch on its own edge: the merged spline would give right-hand derivatives only.
    na = sa.normal(np.full_like(t, sa.domain[0][1]), t)
    nb = sb.normal(np.full_like(t, sb.domain[0][0]), np.linspace(*sb.domain[1], EDGE_SAMPLES))
    # atan2 of |cross| and dot: arccos(dot) loses half the digits near 0 deg.
    angle = np.arctan2(np.linalg.norm(np.cross(na, nb), axis=-1), np.einsum("ij,ij->i", na, nb))
    return float(np.degrees(angle).max())


def merge_patches(patches: Sequence[dict[str, Any] | Net], layout: tuple[int, int], *, gap_tolerance: float = 1e-6,
                  source: str | None = None, section: str = "surface") -> BSplineSurface:
    """One B-spline surface from ``layout = (n_u, n_v)`` patches given u fastest.

    ``patches`` are nets or dicts with the keys of the ``bspline`` kind.
    """
    n_u, n_v = layout
    prefix = f"{section}." if section else ""
    names = [f"{prefix}patches[{k}]" for k in range(len(patches))]
    if len(patches) != n_u * n_v:
        raise InputError(f"layout = [{n_u}, {n_v}] needs {n_u * n_v} patches, got {len(patches)}",
                         source=source, field=f"{prefix}layout")
    nets = [p if isinstance(p, Net) else check_net(*(p.get(k) for k in NET_KEYS), source=source, prefix=name)
            for p, name in zip(patches, names)]
    merge = _Merge(gap_tolerance, source)
    rows = [merge.along_u(nets[j * n_u:(j + 1) * n_u], names[j * n_u:(j + 1) * n_u], "u") for j in range(n_v)]
    row_names = [names[j * n_u] if n_u == 1 else f"{prefix}patches[{j * n_u}..{(j + 1) * n_u - 1}]"
                 for j in range(n_v)]
    merged = _transposed(merge.along_u([_transposed(r) for r in rows], row_names, "v"))
    surface = BSplineSurface.from_net(merged, ": ".join(p for p in (source, section) if p))
    (u0, u1), (v0, v1) = surface.domain
    surface.composite_info = {
        "patches": len(nets),
        "layout": [n_u, n_v],
        "u_breaks": np.unique(merged.knots_u[(merged.knots_u > u0) & (merged.knots_u < u1)]).tolist(),
        "v_breaks": np.unique(merged.knots_v[(merged.knots_v > v0) & (merged.knots_v < v1)]).tolist(),
        "max_gap_mm": merge.max_gap,
        "max_crease_deg": max(merge.creases, default=0.0),
    }
    return surface


def _check_layout(table: dict[str, Any]) -> None:
    if table["layout"] is not None and table["layout"][0] * table["layout"][1] != len(table["patches"]):
        n_u, n_v = table["layout"]
        raise InputError(f"layout = [{n_u}, {n_v}] needs {n_u * n_v} patches, got {len(table['patches'])}",
                         field="layout")


class CompositeSurfaceLoader(SurfaceLoader):
    """The ``composite`` surface kind."""

    name: ClassVar[str] = "composite"
    description: ClassVar[str] = "Structured grid of B-spline/NURBS patches merged exactly into one surface"
    options: ClassVar[Schema] = Schema(
        [
            Option("patches", ListOf(TABLE, min_length=1), "The patches, u fastest; each has the keys of "
                   "kind = \"bspline\" (inline net or file).", default=REQUIRED),
            Option("layout", ListOf(INTEGER, length=2), "Patches along u and along v (default: [count, 1]).", ge=1),
            Option("gap_tolerance", NUMBER, "Largest distance between the control points of a shared edge.",
                   default=1e-6, unit="mm", gt=0),
            Option("max_crease", NUMBER, "Largest angle between the normals on the two sides of a join.",
                   default=180.0, unit="deg", ge=0, le=180),
            Option("flip_normal", BOOLEAN, "Reverse the normal (tool side) by running the global v backwards.",
                   default=False),
        ],
        check=_check_layout,
    )

    def load(self, options: dict[str, Any], context: LoadContext) -> BSplineSurface:
        table = {k: val for k, val in options.items() if k != "kind" and val is not None}
        o = self.options.validate(table, source=context.source, section=context.section, base_dir=context.base_dir)
        prefix = f"{context.section}." if context.section else ""
        nets = []
        for k, patch in enumerate(o["patches"]):
            where = f"{prefix}patches[{k}]"
            p = PATCH_OPTIONS.validate(patch, source=context.source, section=where, base_dir=context.base_dir)
            if p["file"] is not None:
                data, shown = read_net_file(p["file"], replace(context, section=where))
                nets.append(check_net(**data, source=shown, prefix=""))
            else:
                nets.append(check_net(*(p[key] for key in NET_KEYS), source=context.source, prefix=where))
        layout = tuple(o["layout"]) if o["layout"] is not None else (len(nets), 1)
        surface = merge_patches(nets, layout, gap_tolerance=o["gap_tolerance"], source=context.source,
                                section=context.section)
        crease = surface.composite_info["max_crease_deg"]
        if crease > o["max_crease"]:
            raise InputError(f"the patches meet at a crease of {crease:.3g} deg, more than max_crease = "
                             f"{o['max_crease']:g} deg", source=context.source, field=f"{prefix}patches")
        if o["flip_normal"]:
            info = surface.composite_info
            surface = surface.reversed_v()
            (v0, v1) = surface.domain[1]
            surface.composite_info = {**info, "v_breaks": sorted(v0 + v1 - b for b in info["v_breaks"])}
        return surface
