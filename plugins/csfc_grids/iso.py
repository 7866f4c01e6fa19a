"""The iso-parametric grid: uniform in (u, v), as coarse as the scallop constraint allows.

Nodes are uniform over the bounding box of the region; cells that do not
meet the region (outside the outer loop or wholly inside a hole) are masked
out, in aligned 2x2 blocks by default. Cells partly inside stay active; the
path strategies keep their CC points off the holes and add contour passes
along the loops (:mod:`csfc_paths.boundary_passes`). The node count per direction is the coarsest for which every
constrained pair of neighbouring nodes satisfies ``W <= T``:

* ``direction = "both"`` (space-filling curve): both families; the two counts
  are searched alternately (each by bisection, each check one vectorised
  strip call) until neither changes;
* ``direction = "v"`` (zigzag tracks along v): the constraint applies across
  the tracks, between u-neighbours, and fixes ``n_u``; along the tracks
  ``W <= T`` is meaningless (the strip is swept continuously), what matters
  there is that the straight moves between CC points stay within
  ``chord_tolerance`` of the surface (or a given ``along_step``), which fixes
  ``n_v``. ``"u"`` is the same with the roles swapped.

The search is "coarsest" in the sense tested: the returned count is
feasible and one node fewer along either constrained direction is not.
"""

from __future__ import annotations

import math
import time
from typing import ClassVar

import numpy as np
import shapely

from csfc_core.contracts.interfaces import GridGenerator, GridRequest
from csfc_core.contracts.model import Grid
from csfc_core.contracts.schema import Schema

from .boundary import block_expand, meets_region
from ._common import FAMILY_OF_DIRECTION, along_track_nodes, coarsest, direction_options, line_lengths, region_options, validated, widest_strip
from .control import grid_pairs
from .report import grid_report, summary_line


class IsoParametricGrid(GridGenerator):
    """Uniform (u, v) grid with the coarsest feasible spacing."""

    name: ClassVar[str] = "iso-parametric"
    description: ClassVar[str] = "Uniform grid in (u, v), the coarsest that satisfies the scallop constraint."
    options: ClassVar[Schema] = Schema([*direction_options(), *region_options()])

    def generate(self, request: GridRequest) -> Grid:
        opts = validated(self.options, request)
        start = time.perf_counter()
        family = FAMILY_OF_DIRECTION[opts["direction"]]
        region = request.region
        u0, v0, u1, v1 = region.bounds
        hi = int(opts["max_nodes"])
        checks = 0

        def nodes(shape: tuple[int, int]) -> np.ndarray:
            u = np.linspace(u0, u1, shape[0])
            v = np.linspace(v0, v1, shape[1])
            U, V = np.meshgrid(u, v, indexing="ij")
            return np.stack([U, V], -1)

        def feasible(shape: tuple[int, int], fam: str) -> bool:
            nonlocal checks
            checks += 1
            uv = nodes(shape)
            mask = cell_mask(uv, region, opts["hole_blocks"])
            if not mask.any():  # too coarse to have a single cell inside the region
                return False
            xi, eta = grid_pairs(uv, mask, request.strip, fam)
            request.progress(checks, checks + 1, f"trying {shape[0]}x{shape[1]} nodes")
            return not (np.any(xi.violated()) or np.any(eta.violated()))

        if request.shape is not None:
            shape = (int(request.shape[0]), int(request.shape[1]))
        else:
            sample = nodes((33, 33))
            lx, ly = line_lengths(request.surface, sample)
            t_max = widest_strip(request.strip, sample, cell_mask(sample, region, opts["hole_blocks"]))
            nx = max(2, math.ceil(lx / t_max) + 1)
            ny = max(2, math.ceil(ly / t_max) + 1)
            if family == "both":
                for _ in range(6):
                    old = (nx, ny)
                    nx, _ = coarsest(lambda n: feasible((n, ny), "xi"), 2, hi)
                    ny, _ = coarsest(lambda n: feasible((nx, n), "eta"), 2, hi)
                    if (nx, ny) == old:
                        break
            else:
                across, along_axis = (0, 1) if family == "xi" else (1, 0)
                counts = [nx, ny]
                for _ in range(3):
                    old = tuple(counts)

                    def make(n: int) -> np.ndarray:
                        c = list(counts)
                        c[along_axis] = n
                        return nodes((c[0], c[1]))

                    counts[along_axis] = along_track_nodes(request.surface, make, along_axis, opts)
                    if not region.is_rectangle():
                        # Resolve the region's outline along the tracks at least as finely as across them.
                        span = [u1 - u0, v1 - v0]
                        step = span[across] / max(counts[across] - 1, 1)
                        counts[along_axis] = max(counts[along_axis], min(hi, math.ceil(span[along_axis] / step) + 1))

                    def across_ok(n: int) -> bool:
                        c = list(counts)
                        c[across] = n
                        return feasible((c[0], c[1]), family)

                    counts[across], _ = coarsest(across_ok, 2, hi)
                    if tuple(counts) == old:
                        break
                nx, ny = counts
            shape = (nx, ny)
        uv = nodes(shape)
        mask = cell_mask(uv, region, opts["hole_blocks"])
        grid = Grid(uv[..., 0], uv[..., 1], None if mask.all() else mask)
        grid.info["report"] = grid_report(
            grid, request.strip, time.perf_counter() - start, families=family, iterations=checks, extra={"feasibility_checks": checks}
        )
        request.progress(1, 1, summary_line(grid.info["report"]))
        return grid


def cell_mask(uv: np.ndarray, region, hole_blocks: bool = True) -> np.ndarray:
    """Active cells of a bounding-box grid: cells meeting the region's interior
    (the outer loop minus the holes, with positive area). A cell partly in a
    hole or outside the outer loop stays active: the path strategies keep its
    CC points off the holes and finish the band along every loop with a
    contour pass (:mod:`csfc_paths.boundary_passes`). With ``hole_blocks`` the
    decision is made per aligned 2x2 block (active when one of its cells
    meets the region), so cover-and-merge circuits stay whole."""
    quads = shapely.polygons(np.stack([uv[:-1, :-1], uv[1:, :-1], uv[1:, 1:], uv[:-1, 1:]], axis=-2))
    meets = meets_region(quads, region.outer, region.keep_out)
    return block_expand(meets) if hole_blocks else meets
