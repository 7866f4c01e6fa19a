"""The lead the whole tool needs to clear the surface, not only its osculating section.

The strip model's gouge-free lead ``lam_min = asin(r k_max)`` (flat end) looks
at the surface's curvature at the contact point. A flat end at a small lead,
though, reaches a diameter behind that point with its heel: where the concave
curvature grows within that distance (the flanks of Example 1's ridge), the
heel digs in at ``lam_min`` and the orientation stage raises the lead (its
global gouge check). A raised lead narrows a flat end's strip, so tracks spaced
for ``lam_min`` leave scallops over the tolerance between them: on Example 1
with zigzag tracks along v, poses re-tilted from 12.8 to 15.8 degrees left
0.152 mm against 0.1 mm.

:class:`GougeFreeLead` makes that re-tilt ahead of the grid, so that the strip
widths, the swept strip and the planned orientation all use the leads the
program runs. On the swept strip's lattice (a tool radius apart; nodes where
the surface is its osculating quadric keep the local rule's lead) the tool is
posed in :data:`DIRECTIONS` feed directions, and its lead raised by
:data:`LEAD_STEP` (the orientation's re-tilt step) from the local rule's until
the orientation's own gouge measure (:class:`~csfc_core.stages.gouge_probe.GougeProbe`)
finds it within the gouge tolerance. Queries interpolate bilinearly between
nodes and linearly between directions. A width for the grid takes the larger
lead of a feed and its reverse (tracks may run either way); a pose takes its
own feed's.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from csfc_core.stages.batches import in_chunks
from csfc_core.stages.gouge_probe import POSE_SHARE, GougeProbe
from csfc_core.stages.lattice_lookup import interpolate
from csfc_core.stages.swept_strip import tangent_frame

FloatArray = NDArray[np.float64]

#: Feed directions per node, over the full turn (the heel is behind the contact point, so a
#: feed and its reverse need different leads).
DIRECTIONS = 12
#: Lead added per step (the orientation stage re-tilts in the same steps).
LEAD_STEP = math.radians(1.0)
#: Largest lead tried; where even that gouges, the node keeps the local rule's lead and the
#: orientation stage names the place (its own ``max_lead``).
MAX_LEAD = math.radians(45.0)
#: Nodes per batch, run on the strip model's threads.
CHUNK = 256


class GougeFreeLead:
    """The lead (rad) a pose needs for its whole tool to clear the surface, on a lattice.

    Parameters
    ----------
    strip : ScallopStrip
        The strip model: surface, cutter, tilt and the local lead rule.
    lattice : (ndarray, ndarray, ndarray)
        The nodes along u and along v, and the nodes screened as quadric-like
        (:func:`csfc_core.stages.swept_strip.correction_lattice`).
    tolerance : float
        The gouge tolerance (mm).
    """

    def __init__(self, strip, lattice: tuple[FloatArray, FloatArray, NDArray[np.bool_]], tolerance: float):
        self.u, self.v, screened = lattice
        nu, nv = len(self.u), len(self.v)
        U, V = np.meshgrid(self.u, self.v, indexing="ij")
        todo = np.flatnonzero(~screened.ravel())
        # Screened nodes (and the start of every search) keep the local rule's lead: interpolation
        # between nodes then runs between leads, not between a lead and "nothing needed".
        local = np.nan_to_num(strip.local_lead(strip.geometry(U.ravel(), V.ravel()), for_strip=False))
        measured = np.repeat(local[:, None], DIRECTIONS, axis=1)
        if len(todo):
            probe = GougeProbe(strip.surface, strip.cutter.cutter)
            (lead,) = in_chunks(
                lambda uu, vv: (needed_lead(strip, probe, uu, vv, POSE_SHARE * tolerance),),
                len(todo), CHUNK, U.ravel()[todo], V.ravel()[todo],
                threads=bool(getattr(strip.surface, "thread_safe", True)),
            )
            measured[todo] = np.where(np.isfinite(lead), lead, measured[todo])
        self.measured = measured.reshape(nu, nv, DIRECTIONS)
        self.raised = (measured > local[:, None] + 1e-9).any(axis=1)
        self.checked = len(todo)
        # The lead a feed needs changes abruptly with its direction (on a concave flank it is the
        # local rule's for half the turn and up to 12 degrees more for the other half), so every
        # bin takes the largest of itself and its two neighbours: interpolated between bins, a
        # lead is then never below the need of either bin. Between nodes the interpolation is
        # plain bilinear. A spatial maximum as well would raise the lead over a band two tool
        # radii wide beside every flank (Example 1, when this was written: CSFC 6169 mm of CL
        # feed against 5202 mm), while what plain interpolation leaves the orientation stage to
        # re-tilt is a degree here and there (then 193 poses of that CSFC path).
        m = self.measured
        self.table = np.maximum(m, np.maximum(np.roll(m, 1, axis=-1), np.roll(m, -1, axis=-1)))

    def __call__(self, u: ArrayLike, v: ArrayLike, theta: ArrayLike | None = None) -> FloatArray:
        """The lead (rad) at parameters ``(u, v)`` for feed angles ``theta`` (rad, from ``e_u``
        towards ``e_v``: :func:`~csfc_core.stages.swept_strip.tangent_frame`); the largest over
        every feed where ``theta`` is None (the local rule's where it is enough)."""
        table = self.table.max(axis=-1, keepdims=True) if theta is None else self.table
        u, v, theta = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float),
                                          np.asarray(0.0 if theta is None else theta, float))
        # A NaN feed angle reads bin 0; a point off the domain gets no lead (0).
        out = interpolate(table, self.u, self.v, 2.0 * np.pi, u.ravel(), v.ravel(), np.nan_to_num(theta).ravel(), 0.0)
        return out.reshape(u.shape)

    def summary(self) -> dict:
        """For report.json: how many nodes were checked, how many needed more than ``lam_min``."""
        return {
            "nodes_checked": int(self.checked),
            "nodes_raised": int(np.count_nonzero(self.raised)),
            "largest_lead_deg": float(np.degrees(self.measured.max(initial=0.0))),
        }


def needed_lead(strip, probe: GougeProbe, u: FloatArray, v: FloatArray, clearance: float) -> FloatArray:
    """The least lead (rad) at CC points ``(u, v)`` for each of :data:`DIRECTIONS` feeds (B, D),
    in steps of :data:`LEAD_STEP` from the local rule's, at which ``probe`` finds the tool no
    deeper than ``clearance`` (mm) in the surface: the orientation stage's re-tilt, made ahead.
    The local rule's lead where that is enough; NaN where no lead up to :data:`MAX_LEAD` clears
    (or the point has no gouge-free lead at all)."""
    g = strip.geometry(u, v)
    local = strip.local_lead(g, for_strip=False)
    e_u, e_v = tangent_frame(g)
    phi = 2.0 * np.pi * np.arange(DIRECTIONS) / DIRECTIONS
    node = np.repeat(np.arange(len(u)), DIRECTIONS)
    feeds = np.cos(np.tile(phi, len(u)))[:, None] * e_u[node] + np.sin(np.tile(phi, len(u)))[:, None] * e_v[node]
    out = np.full(len(node), np.nan)
    lead = local[node].copy()
    active = np.flatnonzero(np.isfinite(lead))
    while len(active):
        rows = node[active]
        tips, axes = strip.cutter.tool_pose(g.d.S[rows], g.n[rows], feeds[active], lead[active],
                                            np.full(len(active), strip.tilt_rad))
        clear = probe.depth(tips, axes) <= clearance
        out[active[clear]] = lead[active[clear]]
        active = active[~clear]
        lead[active] += LEAD_STEP
        active = active[lead[active] <= MAX_LEAD + 1e-12]
    return out.reshape(len(u), DIRECTIONS)
