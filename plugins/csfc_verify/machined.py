"""The virtually machined surface as a triangle mesh (``[output] stl``).

Each used sample of the verifier's grid moves along its normal (the tool
side) by the material left there, ``s*``: up by a scallop, down by a gouge.
A sample no cutting pose reached (``s* = +inf``) is drawn at the uncut
height, the least material it may carry. Neighbouring samples of a grid cell
make two triangles, or one where a corner is not a sample (the region's edge),
and a triangle is kept only if its centre in (u, v) lies in the region, so a
hole narrower than a cell stays open too. Triangles are counter-clockwise in
(u, v), hence counter-clockwise seen from the tool side: their normals point
away from the material.

Examples
--------
>>> import numpy as np
>>> from csfc_core.contracts.region import Region
>>> mask = np.ones((3, 2), bool)
>>> tri = cell_triangles(mask, np.array([0.5, 1.5, 2.5]), np.array([0.5, 1.5]), Region.whole_domain(((0, 3), (0, 2))))
>>> tri.tolist()  # 2 cells, 2 triangles each; samples numbered row-major (u, then v)
[[0, 2, 3], [0, 3, 1], [2, 4, 5], [2, 5, 3]]
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.region import Region

from .sampling import SampleGrid

FloatArray = NDArray[np.float64]


def machined_points(samples: SampleGrid, remaining: FloatArray, uncut_height: float) -> FloatArray:
    """Each sample moved along its normal by ``s*`` (mm); uncut samples by ``uncut_height``."""
    height = np.where(np.isfinite(remaining), remaining, uncut_height)
    return samples.points + height[:, None] * samples.normals


def cell_triangles(mask: NDArray[np.bool_], u: FloatArray, v: FloatArray, region: Region) -> NDArray[np.int64]:
    """Triangles (indices into the used samples, row-major) over the cells of the sample grid.

    A cell's corners a = (i, j), b = (i+1, j), c = (i+1, j+1), d = (i, j+1)
    are counter-clockwise in (u, v); all four used give (a, b, c) and
    (a, c, d), three used give those three in the same cyclic order.
    """
    index = np.full(mask.shape, -1, np.int64)
    index[mask] = np.arange(int(mask.sum()))
    corners = np.stack([index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]], axis=-1).reshape(-1, 4)
    cell = np.arange(len(corners))
    present = corners >= 0
    count = present.sum(axis=1)
    full = count == 4
    parts = [(cell[full], corners[full][:, [0, 1, 2]]), (cell[full], corners[full][:, [0, 2, 3]])]
    for missing in range(4):
        keep = [k for k in range(4) if k != missing]  # the cyclic order of the other three
        pick = (count == 3) & ~present[:, missing]
        parts.append((cell[pick], corners[pick][:, keep]))
    cells = np.concatenate([p[0] for p in parts])
    triangles = np.concatenate([p[1] for p in parts]).reshape(-1, 3)
    triangles = triangles[np.argsort(cells, kind="stable")]  # cell by cell, as the grid runs
    if not len(triangles):
        return triangles
    U, V = np.meshgrid(u, v, indexing="ij")
    centre_u = U[mask][triangles].mean(axis=1)
    centre_v = V[mask][triangles].mean(axis=1)
    return triangles[np.asarray(region.contains(centre_u, centre_v), bool)]


def machined_mesh(samples: SampleGrid, remaining: FloatArray, uncut_height: float,
                  region: Region) -> tuple[FloatArray, NDArray[np.int64]]:
    """Vertices (mm) and triangles of the machined surface over ``region``."""
    return (machined_points(samples, remaining, uncut_height),
            cell_triangles(samples.mask, samples.u, samples.v, region))
