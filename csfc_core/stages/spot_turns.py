"""Where the tool turns on the spot: the rule the built-in orientation follows and the paths' strip cover counts on.

A path turns at its vertices. The ``gouge-free`` orientation takes a turn of more than
:data:`PIVOT_TURN_DEG` on the spot: the tool arrives with the feed it came with and turns about
its contact point, swinging its footprint round the outside of the turn; a smaller turn it takes
while feeding along the segment before the vertex. At the end of a chain it turns on the spot a
quarter turn either way (the crescent ahead of a trailing footprint). Beside a keep-out hole it
does neither: a turn on the spot swings the whole footprint round the CC point, and within
:data:`KEEP_OUT_FRACTION` of the footprint's reach of a hole (only the passes that follow a
hole run there) that could finish the hole. What a path's strips finish
(``csfc_paths.strip_cover``) depends on which turns the tool takes on the spot, so both ask
:class:`SpotTurns`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]

#: A change of feed direction (deg) larger than this is a turn of the path, taken on the spot.
PIVOT_TURN_DEG = 20.0
#: A CC point nearer to a keep-out hole than this fraction of the footprint's reach does not
#: turn on the spot (the pattern's own points are at the full reach, up to the chord of the offset).
KEEP_OUT_FRACTION = 0.95


class SpotTurns:
    """Which CC points of one job may turn on the spot (:meth:`allowed`)."""

    def __init__(self, surface, region, strip):
        self.surface, self.strip = surface, strip
        self._keep_out = keep_out_tree(surface, region)

    def allowed(self, uv: FloatArray, points: FloatArray | None = None) -> NDArray[np.bool_]:
        """True where turning the tool about its contact point at ``uv`` (surface points
        ``points``, computed when not given) cannot finish a keep-out hole: the point is at least
        :data:`KEEP_OUT_FRACTION` of the footprint's reach (:meth:`StripModel.footprint_reach`)
        from every hole, in space."""
        uv = np.asarray(uv, float)
        if self._keep_out is None or len(uv) == 0:
            return np.ones(len(uv), bool)
        if points is None:
            points = self.surface.point(uv[:, 0], uv[:, 1])
        distance, _ = self._keep_out.query(points)
        reach = np.asarray(self.strip.footprint_reach(uv[:, 0], uv[:, 1]), float)
        return ~(distance < KEEP_OUT_FRACTION * np.nan_to_num(reach, nan=np.inf))


def keep_out_tree(surface, region) -> cKDTree | None:
    """A kd-tree of the keep-out holes' loops, sampled every 0.1 mm or so in space (None: no hole)."""
    if region is None or not region.keep_out:
        return None
    pts = []
    for loop in region.keep_out:
        P = np.vstack([loop, loop[:1]])
        S = surface.point(P[:, 0], P[:, 1])
        for k in range(len(loop)):
            n = max(1, int(np.ceil(np.linalg.norm(S[k + 1] - S[k]) / 0.1)))
            t = np.arange(n)[:, None] / n
            pts.append(P[k] + t * (P[k + 1] - P[k]))
    uv = np.vstack(pts)
    return cKDTree(surface.point(uv[:, 0], uv[:, 1]))
