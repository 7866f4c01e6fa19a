"""Where a sample lies relative to the region's boundary, in millimetres on the part.

Misses concentrate next to boundaries (track ends, islands, trimmed edges), so the
verifier reports them by *zone*:

* ``edge``: within ``edge_margin`` of a boundary (the last fraction of a
  millimetre, where the sample grid itself straddles the edge); reported,
  not judged;
* ``band``: from ``edge_margin`` to one cutter radius in from a boundary;
* ``inner``: deeper than one cutter radius.

Depths are 3-D distances from each sample to points of the boundary loops
(the outer loop, which is the domain's edge on an untrimmed surface, and
every hole) placed at most ``step`` mm apart on the surface; a kd-tree
answers them in one batch. The zones need a depth only up to the larger of the
edge margin and the cutter radius, so the search is bounded (``reach``): deeper
samples may get ``inf``. Unbounded, a
sample in the middle of a large region is about equally far from most of the
boundary and the kd-tree visits most of it.

Examples
--------
A 10 x 10 mm plane: a sample at its centre is 5 mm deep, one 1 mm from an edge 1 mm deep.

>>> import numpy as np
>>> from csfc_core.contracts.geometry import Derivatives, Surface
>>> from csfc_core.contracts.region import Region
>>> class Plane(Surface):
...     domain = ((0.0, 10.0), (0.0, 10.0))
...     def derivatives(self, u, v, order=2):
...         u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
...         o, l = np.zeros_like(u), np.ones_like(u)
...         Z = np.stack([o, o, o], -1)
...         return Derivatives(np.stack([u, v, o], -1), np.stack([l, o, o], -1), np.stack([o, l, o], -1), Z, Z, Z)
>>> region = Region.whole_domain(Plane.domain)
>>> pts = np.array([[5.0, 5.0, 0.0], [1.0, 5.0, 0.0]])
>>> np.round(BoundaryDistance(Plane(), region.boundary_curves(), step=0.05)(pts), 2).tolist()
[5.0, 1.0]
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from csfc_core.contracts.geometry import Surface

FloatArray = NDArray[np.float64]

#: Sub-points per loop edge used to measure its length on the surface.
_PROBES = 8


def boundary_points(surface: Surface, loops: Sequence[FloatArray], step: float) -> FloatArray:
    """Points of the closed (u, v) ``loops`` on the surface, at most about ``step`` mm apart."""
    out = []
    for loop in loops:
        a, b = loop[:-1], loop[1:]
        t = np.linspace(0.0, 1.0, _PROBES + 1)
        probe = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
        P = surface.point(probe[..., 0], probe[..., 1])
        length = np.linalg.norm(np.diff(P, axis=1), axis=-1).sum(axis=1)
        counts = np.maximum(1, np.ceil(length / step).astype(int))
        edge = np.repeat(np.arange(len(a)), counts)
        first = np.cumsum(counts) - counts
        frac = (np.arange(counts.sum()) - first[edge]) / counts[edge]
        uv = a[edge] + frac[:, None] * (b - a)[edge]
        out.append(surface.point(uv[:, 0], uv[:, 1]))
    return np.concatenate(out) if out else np.empty((0, 3))


class BoundaryDistance:
    """Distances (mm) to the boundary ``loops``: the boundary is placed and indexed once.

    With ``reach``, distances larger than ``reach`` may come back as ``inf`` (those up to
    ``reach`` are exact): enough for any comparison with a threshold up to ``reach``.
    """

    def __init__(self, surface: Surface, loops: Sequence[FloatArray], step: float, reach: float = np.inf):
        self.tree = cKDTree(boundary_points(surface, loops, step))
        self.reach = float(reach)

    def __call__(self, points: FloatArray) -> FloatArray:
        if len(points) == 0:
            return np.empty(0)
        # Twice the reach: the kd-tree's bound is strict, and the margin costs little.
        depth, _ = self.tree.query(points, distance_upper_bound=2.0 * self.reach)
        return depth



def zone_masks(depth: FloatArray, edge_margin: float, radius: float) -> dict[str, NDArray[np.bool_]]:
    """The samples of each zone: ``edge``, ``band`` and ``inner`` (see the module docstring)."""
    edge = depth < edge_margin
    inner = depth >= max(radius, edge_margin)
    return {"edge": edge, "band": ~edge & ~inner, "inner": inner}


def zone_report(
    s: FloatArray, area: FloatArray, mask: NDArray[np.bool_], h: float, slack: float, span: tuple[float, float]
) -> dict[str, Any]:
    """Statistics of remaining material ``s`` (mm, +inf uncut) over the samples of one zone."""
    s, a = s[mask], area[mask]
    total = float(a.sum())
    finite = np.isfinite(s)
    over = finite & (s > (1.0 + slack) * h)
    return {
        "depth_mm": [float(span[0]), None if not np.isfinite(span[1]) else float(span[1])],
        "samples": int(mask.sum()),
        "area_mm2": total,
        "uncut_samples": int((~finite).sum()),
        "uncut_fraction": float(a[~finite].sum() / total) if total > 0 else 0.0,
        "over_tolerance_samples": int(over.sum()),
        "over_tolerance_fraction": float(a[over].sum() / total) if total > 0 else 0.0,
        "max_scallop_mm": float(np.maximum(s[finite], 0.0).max(initial=0.0)),
    }
