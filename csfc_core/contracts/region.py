"""The part of the parametric domain to machine: an outer loop with holes.

Shapely does the polygon work (validity, containment, distances); this module
adds the checks and the error messages a CAM user needs.

Examples
--------
>>> r = Region([[0, 0], [1, 0], [1, 1], [0, 1]], holes=[[[.4, .4], [.6, .4], [.6, .6], [.4, .6]]])
>>> r.contains([0.1, 0.5], [0.1, 0.5]).tolist()
[True, False]
>>> round(float(r.area), 6)
0.96
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import LinearRing, Polygon
from shapely.validation import explain_validity

from csfc_core.contracts.errors import InputError

FloatArray = NDArray[np.float64]


def _as_loop(points: ArrayLike, *, source: str | None, field: str) -> FloatArray:
    P = np.asarray(points, dtype=float)
    if P.ndim != 2 or P.shape[1] != 2:
        raise InputError("must be a list of [u, v] points", source=source, field=field)
    if len(P) > 1 and np.allclose(P[0], P[-1]):
        P = P[:-1]  # accept explicitly closed loops
    if len(P) < 3:
        raise InputError(f"a loop needs at least 3 distinct points, got {len(P)}", source=source, field=field)
    if not np.all(np.isfinite(P)):
        raise InputError("has non-finite coordinates", source=source, field=field)
    ring = LinearRing(P)
    if not ring.is_simple:
        raise InputError(f"loop intersects itself ({explain_validity(Polygon(ring))})", source=source, field=field)
    if Polygon(ring).area <= 0:
        raise InputError("loop encloses no area", source=source, field=field)
    return P


class Region:
    """A trimmed parametric region: ``outer`` loop minus ``holes``.

    Parameters
    ----------
    outer : (n, 2) array_like
        The outer boundary in (u, v), open or closed, either orientation.
    holes : sequence of (m, 2) array_like
        Keep-out loops (pockets, islands) strictly inside ``outer``.
    domain : ((u0, u1), (v0, v1)), optional
        The surface's parametric domain; every loop must lie inside it.
    source, field : str
        Used in error messages (``job.toml: region.holes[1]: ...``).
    names : sequence of str, optional
        Names for the loops in messages (e.g. DXF entity handles), outer first.
    open_holes : bool
        The holes are open air (through holes): tracks may cross them and
        nothing there is checked. Default False: holes are keep-out, no tool
        pose may finish their surface.
    """

    def __init__(
        self,
        outer: ArrayLike,
        holes: Sequence[ArrayLike] = (),
        *,
        domain: tuple[tuple[float, float], tuple[float, float]] | None = None,
        source: str | None = None,
        field: str = "region",
        names: Sequence[str] | None = None,
        open_holes: bool = False,
    ):
        def name(k: int) -> str:
            if names is not None:
                return names[k]
            return f"{field}.outer" if k == 0 else f"{field}.holes[{k - 1}]"

        loops = [_as_loop(outer, source=source, field=name(0))]
        loops += [_as_loop(h, source=source, field=name(k + 1)) for k, h in enumerate(holes)]
        # Counter-clockwise outer, clockwise holes: the orientation grids and paths expect.
        self.outer = _oriented(loops[0], ccw=True)
        self.holes = [_oriented(h, ccw=False) for h in loops[1:]]
        self.polygon = Polygon(self.outer, self.holes)
        outer_poly = Polygon(self.outer)
        if domain is not None:
            (u0, u1), (v0, v1) = domain
            box = shapely.box(u0, v0, u1, v1).buffer(1e-9 * max(u1 - u0, v1 - v0))
            for k, loop in enumerate(loops):
                if not box.covers(Polygon(loop)):
                    raise InputError(
                        f"loop leaves the surface's parametric domain u in [{u0:g}, {u1:g}], v in [{v0:g}, {v1:g}]",
                        source=source,
                        field=name(k),
                    )
        for k, hole in enumerate(self.holes):
            hp = Polygon(hole)
            if not outer_poly.contains_properly(hp):
                raise InputError("hole is not strictly inside the outer loop", source=source, field=name(k + 1))
            for m in range(k):
                if hp.intersects(Polygon(self.holes[m])):
                    raise InputError(f"hole touches or crosses {name(m + 1)}", source=source, field=name(k + 1))
        if not self.polygon.is_valid:  # pragma: no cover - the checks above should catch everything
            raise InputError(explain_validity(self.polygon), source=source, field=field)
        shapely.prepare(self.polygon)
        self.open_holes = bool(open_holes)

    @property
    def keep_out(self) -> list[FloatArray]:
        """The holes no tool may finish: all of them, or none when they are open."""
        return [] if self.open_holes else list(self.holes)

    @classmethod
    def whole_domain(cls, domain: tuple[tuple[float, float], tuple[float, float]]) -> "Region":
        """The full rectangle ``[u0, u1] x [v0, v1]``."""
        (u0, u1), (v0, v1) = domain
        return cls([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], domain=domain)

    @property
    def area(self) -> float:
        """Area in the (u, v) plane."""
        return float(self.polygon.area)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(u_min, v_min, u_max, v_max)."""
        return tuple(self.polygon.bounds)  # type: ignore[return-value]

    def is_rectangle(self) -> bool:
        """True when the region is an axis-aligned rectangle without holes."""
        return not self.holes and np.isclose(self.polygon.area, self.polygon.envelope.area, rtol=1e-12)

    def contains(self, u: ArrayLike, v: ArrayLike) -> NDArray[np.bool_]:
        """True for points inside or on the boundary (vectorised)."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        return shapely.intersects_xy(self.polygon, u, v)

    def distance_to_boundary(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Distance in (u, v) from each point to the nearest boundary loop."""
        u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
        pts = shapely.points(u, v)
        return shapely.distance(self.polygon.boundary, pts)

    def signed_distance(self, u: ArrayLike, v: ArrayLike) -> FloatArray:
        """Distance to the boundary, positive inside and negative outside."""
        d = self.distance_to_boundary(u, v)
        return np.where(self.contains(u, v), d, -d)

    def boundary_curves(self) -> list[FloatArray]:
        """Closed loops (first point repeated at the end), outer first."""
        return [np.vstack([loop, loop[:1]]) for loop in [self.outer, *self.holes]]


def _oriented(P: FloatArray, *, ccw: bool) -> FloatArray:
    is_ccw = LinearRing(P).is_ccw
    return P if is_ccw == ccw else P[::-1].copy()
