"""Surface samples for virtual machining: a (u, v) grid at a given spacing in mm.

The grid is uniform in (u, v) over the region's bounding box, with steps
``du = spacing / max|Su|`` and ``dv = spacing / max|Sv|`` (maxima over a
65 x 65 probe of the box), so neighbouring samples are at most about
``spacing`` apart on the surface everywhere; where the parametrisation is
compressed they are closer. Samples outside the region or at singular points
are masked out. Each sample carries its area element ``|Su x Sv| du dv`` so
that fractions are fractions of surface area, not of sample counts.

Examples
--------
>>> import numpy as np
>>> from csfc_core.contracts.geometry import Derivatives, Surface
>>> from csfc_core.contracts.region import Region
>>> class Square(Surface):  # 10 x 10 mm
...     domain = ((0.0, 1.0), (0.0, 1.0))
...     def derivatives(self, u, v, order=2):
...         u, v = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float))
...         o, l = np.zeros_like(u), np.ones_like(u)
...         return Derivatives(np.stack([10 * u, 10 * v, o], -1), np.stack([10 * l, o, o], -1),
...                            np.stack([o, 10 * l, o], -1))
>>> g = sample_grid(Square(), Region.whole_domain(Square.domain), spacing=0.5)
>>> g.shape, int(g.mask.sum()), round(float(g.area.sum()), 6)
((20, 20), 400, 100.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.geometry import Surface, singular_mask
from csfc_core.contracts.region import Region

FloatArray = NDArray[np.float64]

_PROBE = 65


@dataclass
class SampleGrid:
    """Cell-centred samples ``u[i]``, ``v[j]``; ``mask`` (nu, nv) marks the used
    ones; ``points``, ``normals``, ``area`` and ``uv`` list the used samples in
    row-major order of the grid."""

    u: FloatArray
    v: FloatArray
    mask: NDArray[np.bool_]
    uv: FloatArray
    points: FloatArray
    normals: FloatArray
    area: FloatArray
    spacing: float
    limited: bool
    du: float
    dv: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.mask.shape  # type: ignore[return-value]

    def to_grid(self, values: FloatArray, fill: float = np.nan) -> FloatArray:
        """Scatter per-sample values back to the (nu, nv) grid."""
        out = np.full(self.mask.shape, fill)
        out[self.mask] = values
        return out


def _metric_maxima(surface: Surface, bounds: tuple[float, float, float, float]) -> tuple[float, float]:
    u0, v0, u1, v1 = bounds
    U, V = np.meshgrid(np.linspace(u0, u1, _PROBE), np.linspace(v0, v1, _PROBE), indexing="ij")
    d = surface.derivatives(U, V, order=1)
    su = np.linalg.norm(d.Su, axis=-1)
    sv = np.linalg.norm(d.Sv, axis=-1)
    su, sv = su[np.isfinite(su)], sv[np.isfinite(sv)]
    return float(su.max(initial=0.0)), float(sv.max(initial=0.0))


def _axis(lo: float, hi: float, step: float) -> FloatArray:
    count = max(1, int(np.ceil((hi - lo) / step - 1e-9)))
    return lo + (np.arange(count) + 0.5) * (hi - lo) / count


def sample_grid(surface: Surface, region: Region, spacing: float, max_samples: int = 2_000_000) -> SampleGrid:
    """Samples of ``region`` at about ``spacing`` mm; coarser (and ``limited``)
    if more than ``max_samples`` would be needed."""
    bounds = region.bounds
    u0, v0, u1, v1 = bounds
    su, sv = _metric_maxima(surface, bounds)
    su, sv = max(su, 1e-300), max(sv, 1e-300)
    box_fraction = region.area / max((u1 - u0) * (v1 - v0), 1e-300)
    limited = False
    while True:
        u = _axis(u0, u1, spacing / su)
        v = _axis(v0, v1, spacing / sv)
        expected = len(u) * len(v) * box_fraction
        if expected <= max_samples:
            break
        spacing *= 1.02 * np.sqrt(expected / max_samples)
        limited = True
    U, V = np.meshgrid(u, v, indexing="ij")
    mask = region.contains(U, V)
    d = surface.derivatives(U[mask], V[mask], order=1)
    regular = ~singular_mask(d)
    mask[mask] = regular
    d = surface.derivatives(U[mask], V[mask], order=1)
    cross = np.cross(d.Su, d.Sv)
    length = np.linalg.norm(cross, axis=-1)
    du = (u1 - u0) / len(u)
    dv = (v1 - v0) / len(v)
    return SampleGrid(
        u=u,
        v=v,
        mask=mask,
        uv=np.column_stack([U[mask], V[mask]]),
        points=d.S,
        normals=cross / length[:, None],
        area=length * du * dv,
        spacing=float(spacing),
        limited=limited,
        du=float(du),
        dv=float(dv),
    )
