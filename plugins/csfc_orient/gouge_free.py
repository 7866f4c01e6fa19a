"""Tool orientation along a CC path: lead and tilt per point, smooth axis changes,
and a global gouge check of the tool body against the surface.

For every cutter-contact point on the surface the strip model gives the lead
(inclination) lambda = max(lambda0, lambda_min) and the tilt omega relative to
the local feed direction; the cutter model turns them into the CL point (tool
tip) and the unit tool axis. Space-filling curves turn by 90 degrees, so the
feed direction - and with it the axis - jumps at every corner: where two
consecutive axes differ by more than ``max_axis_step``, intermediate CC
points are inserted on the segment with the feed direction turned gradually,
each with its own orientation. Points in the air (retract, rapid, plunge)
keep the orientation of the cut they leave or approach.

The local curvature test behind lambda_min looks only at the osculating
section; the global check samples the surface near every pose (kd-tree) and
measures how far surface points lie inside the tool's lower envelope. A pose
that gouges is re-tilted (the lead raised step by step); if no lead up to
``max_lead`` clears it, the job fails with an error that names the place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.geometry import Surface
from csfc_core.contracts.interfaces import CutterModel, OrientationPolicy, OrientRequest, StripModel
from csfc_core.contracts.model import Cutter, MoveKind, Poses, Toolpath
from csfc_core.contracts.region import Region
from csfc_core.contracts.schema import BOOLEAN, NUMBER, Option, Schema
from csfc_core.stages.gouge_probe import POSE_SHARE, GougeProbe
from csfc_core.stages.spot_turns import PIVOT_TURN_DEG, SpotTurns

FloatArray = NDArray[np.float64]


#: The ``[orientation]`` keys of this policy (besides the core's lead, tilt, fixed_lead, gouge_tolerance).
OPTIONS = Schema(
    [
        Option(
            "max_axis_step",
            NUMBER,
            "Largest change of the tool axis between consecutive points; where a turn of the "
            "path would exceed it, intermediate orientations are inserted.",
            3.0,
            unit="deg",
            gt=0,
        ),
        Option(
            "gouge_check",
            BOOLEAN,
            "Check every pose's tool body against the surface near it and re-tilt poses that gouge.",
            True,
        ),
        Option(
            "max_lead",
            NUMBER,
            "Largest lead the automatic re-tilt may use before the job fails.",
            45.0,
            unit="deg",
            gt=0,
            lt=90,
        ),
    ]
)
_DEFAULTS = OPTIONS.defaults()


@dataclass(frozen=True)
class OrientOptions:
    """Orientation settings (from ``[orientation]``), in degrees and mm; defaults from :data:`OPTIONS`."""

    max_axis_step_deg: float = _DEFAULTS["max_axis_step"]
    gouge_check: bool = _DEFAULTS["gouge_check"]
    gouge_tolerance_mm: float = 0.005
    #: Lead added per re-tilt step of a gouging pose.
    retilt_step_deg: float = 1.0
    max_lead_deg: float = _DEFAULTS["max_lead"]

    @classmethod
    def from_request(cls, request: OrientRequest) -> "OrientOptions":
        o = request.options
        return cls(
            max_axis_step_deg=o["max_axis_step"],
            gouge_check=o["gouge_check"],
            gouge_tolerance_mm=request.gouge_tolerance,
            max_lead_deg=o["max_lead"],
        )


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _angle(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0))


class Orienter:
    """Orients CC points of one job: ``pose(uv, feed)`` -> :class:`~csfc_core.contracts.model.Poses`.

    With the gouge check on, every pose is checked against surface samples
    near it and re-tilted (lead raised by ``retilt_step``) until it is clear.
    """

    def __init__(
        self,
        surface: Surface,
        strip: StripModel,
        cutter: CutterModel,
        options: OrientOptions,
        source: str = "job",
        region: Region | None = None,
    ):
        self.surface, self.strip, self.cutter, self.options, self.source = surface, strip, cutter, options, source
        self.retilted = 0
        self.checks_gouges = options.gouge_check
        self._spot_turns = SpotTurns(surface, region, strip)
        self._probe = GougeProbe(surface, cutter.cutter, region) if options.gouge_check else None

    def _raw_pose(self, uv: FloatArray, feed: FloatArray, extra_lead: FloatArray | None = None,
                  min_lead: FloatArray | None = None) -> Poses:
        u, v = uv[:, 0], uv[:, 1]
        d = self.surface.derivatives(u, v, order=1)
        normal = _unit(np.cross(d.Su, d.Sv))
        feed = _unit(feed - np.einsum("ij,ij->i", feed, normal)[:, None] * normal)
        lead, tilt = self.strip.orientation(u, v, feed)
        lead = np.broadcast_to(np.asarray(lead, float), u.shape).copy()
        tilt = np.broadcast_to(np.asarray(tilt, float), u.shape).copy()
        if min_lead is not None:
            lead = np.where(lead < min_lead, min_lead, lead)  # NaN stays NaN, and asks for nothing
        if extra_lead is not None:
            lead = lead + extra_lead
        tips, axes = self.cutter.tool_pose(d.S, normal, feed, lead, tilt)
        return Poses(d.S, normal, feed, tips, axes, lead, tilt)

    def pose(self, uv: FloatArray, feed: FloatArray, min_lead: FloatArray | None = None) -> Poses:
        """Gouge-free orientation of CC points ``uv`` (N, 2) with 3-D feed directions (N, 3), the
        lead at least ``min_lead`` (N,) rad where it is finite."""
        out = self._raw_pose(uv, feed, min_lead=min_lead)
        if self._probe is None or len(uv) == 0:
            return out
        opts = self.options
        clear = POSE_SHARE * opts.gouge_tolerance_mm
        bad = np.flatnonzero(self.gouge_depth(out.tips, out.axes) > clear)
        self.retilted += len(bad)
        extra = np.zeros(len(uv))
        step, limit = np.radians(opts.retilt_step_deg), np.radians(opts.max_lead_deg)
        while len(bad):
            too_far = bad[out.lead[bad] + step > limit]
            if len(too_far):
                u, v = uv[too_far[0]]
                r = self.cutter.cutter.radius
                raise InputError(
                    f"the tool gouges the surface near u={u:.4g}, v={v:.4g} at every lead up to "
                    f"{opts.max_lead_deg:g} deg; use a smaller cutter radius than {r:g} mm",
                    source=self.source,
                    field="cutter.radius",
                )
            extra[bad] += step
            out.assign(bad, self._raw_pose(uv[bad], feed[bad], extra_lead=extra[bad],
                                           min_lead=None if min_lead is None else min_lead[bad]))
            bad = bad[self.gouge_depth(out.tips[bad], out.axes[bad]) > clear]
        return out

    def gouge_depth(self, tips: FloatArray, axes: FloatArray) -> FloatArray:
        """Deepest penetration (mm) of the tool's lower surface into the design surface at each
        pose (:class:`~csfc_core.stages.gouge_probe.GougeProbe`)."""
        return self._probe.depth(tips, axes)

    def may_turn_on_the_spot(self, uv: FloatArray, points: FloatArray) -> NDArray[np.bool_]:
        """True where turning the tool about its contact point cannot finish a keep-out hole
        (:meth:`csfc_core.stages.spot_turns.SpotTurns.allowed`: the boundary passes that follow
        a hole run nearer to it than the footprint's reach, feeding along it, and must not turn
        there; the pattern itself keeps that far from the holes)."""
        return self._spot_turns.allowed(uv, points)


def orient_path(
    path: Toolpath,
    surface: Surface,
    region: Region,
    strip: StripModel,
    cutter: CutterModel,
    options: OrientOptions = OrientOptions(),
    source: str = "job",
    orienter: Orienter | None = None,
) -> Toolpath:
    """Return ``path`` with tips, axes, lead and tilt for every point."""
    orienter = orienter or Orienter(surface, strip, cutter, options, source, region)
    on = np.all(np.isfinite(path.uv), axis=1)
    if not np.any(on):
        raise InputError("the path has no point on the surface", source=source, field="path")
    strip.check_gouge_free(path.uv[on, 0], path.uv[on, 1])
    path, poses = _smooth(path, orienter)
    on = np.all(np.isfinite(path.uv), axis=1)
    _orient_air_moves(path, on, poses.tips, poses.axes)
    out = path.with_orientation(poses.tips, poses.axes, poses.lead, poses.tilt)
    planned = _planned_lead(orienter, path, on)
    out.info = {**path.info, "retilted_poses": int(np.count_nonzero(poses.lead[on] > planned + 1e-9))}
    return out


def _planned_lead(orienter: Orienter, path: Toolpath, on: NDArray[np.bool_]) -> FloatArray:
    lead, _ = orienter.strip.orientation(path.uv[on, 0], path.uv[on, 1], path.feed[on])
    lead = np.asarray(lead, float)
    return lead if path.min_lead_rad is None else np.fmax(lead, path.min_lead_rad[on])


#: A segment is split where its halfway pose gouges deeper than this share of the tolerance, the
#: share a pose may use (:data:`~csfc_core.stages.gouge_probe.POSE_SHARE`): the deepest point
#: between two poses need not be halfway, nor on a sampled point of the tool (the pocket example:
#: 2.0 um at the CC chord, 2.50 um halfway, 2.55 um at the deepest), and the probe's share keeps
#: the margin for the points it does not sample.
MID_SHARE = POSE_SHARE
#: Largest change of feed direction between consecutive poses of a turn on the spot. The tool
#: arrives at the corner with the feed it came with (its strip ends there, not a tool radius
#: before) and turns about the contact point; between two poses the tip moves on the chord, which
#: falls short of the circle of tip positions by ``r (1 - cos(step / 2))``, under 1 % of r here.
PIVOT_STEP_DEG = 15.0


def _smooth(path: Toolpath, orienter: Orienter, passes: int = 6) -> tuple[Toolpath, Poses]:
    """Insert CC points where consecutive axes differ by more than the allowed step,
    and where the tool gouges halfway between two poses (tip moving straight, axis
    turning uniformly, as a tool-centre-point controller moves it).

    Returns the path and its poses (NaN rows in the air); only inserted points
    are oriented again in later passes.
    """
    step = np.radians(orienter.options.max_axis_step_deg)
    path = _sweep_chain_ends(path, orienter)
    on = np.all(np.isfinite(path.uv), axis=1)
    poses = _poses(orienter, path, Poses.empty(len(path)), np.flatnonzero(on))
    mid = np.full(max(len(path) - 1, 0), np.nan)  # gouge depth halfway along each segment (NaN: not known)
    added_total = 0
    for level in range(passes + 1):
        T, A = poses.tips, poses.axes
        k = np.arange(1, len(path))
        feed_seg = on[k] & on[k - 1] & (path.kinds[k] == MoveKind.FEED)
        ang = np.zeros(len(path) - 1)
        ang[feed_seg] = _angle(A[k[feed_seg] - 1], A[k[feed_seg]])
        splits = np.where(feed_seg, np.ceil(ang / step).astype(int), 1)
        # A turn of the path (not a change of the surface) is taken by turning about the contact
        # point, however little the axis changes: a CC point carries the feed of the segment it
        # starts, so without the arrival pose the tool would leave the incoming track a tool radius
        # early (the disc trails the contact point) and cut the chord across the corner instead.
        turn = np.zeros(len(path) - 1)
        turn[feed_seg] = _angle(path.feed[k[feed_seg] - 1], path.feed[k[feed_seg]])
        pivot = turn > np.radians(PIVOT_TURN_DEG)
        if pivot.any():
            rows = k[pivot]
            free = orienter.may_turn_on_the_spot(path.uv[rows], path.points[rows])
            free &= orienter.may_turn_on_the_spot(path.uv[rows - 1], path.points[rows - 1])
            pivot[np.flatnonzero(pivot)[~free]] = False
        turn_steps = np.ceil(turn / np.radians(PIVOT_STEP_DEG)).astype(int)
        splits = np.where(pivot, np.maximum(splits, turn_steps) + 1, splits)  # + the arrival pose
        if orienter.checks_gouges:
            mid = _mid_depths(orienter, T, A, k[feed_seg] - 1, mid)
            gouging = np.zeros(len(path) - 1, bool)
            gouging[feed_seg] = mid[feed_seg] > MID_SHARE * orienter.options.gouge_tolerance_mm
            splits = np.where(gouging, np.maximum(splits, 2), splits)
        splits = np.maximum(splits, 1)
        if np.all(splits <= 1) or level == passes:
            break
        path, source_row = _insert(path, splits, orienter.surface, pivot)
        mid = _carried_mid_depths(mid, source_row)
        added_total += int(np.count_nonzero(source_row < 0))
        on = np.all(np.isfinite(path.uv), axis=1)
        poses = _poses(orienter, path, poses.gather(source_row), np.flatnonzero(on & (source_row < 0)))
    path.info = {**path.info, "orientation_points_added": added_total}
    return path, poses


def _mid_depths(orienter: Orienter, T: FloatArray, A: FloatArray, segments: NDArray[np.int_], mid: FloatArray) -> FloatArray:
    """Gouge depth halfway along the feed segments ``segments`` (segment ``s`` joins rows ``s`` and
    ``s + 1``), computed only where ``mid`` does not know it yet; ``mid`` is updated and returned."""
    todo = segments[np.isnan(mid[segments])]
    if len(todo):
        mid[todo] = orienter.gouge_depth(0.5 * (T[todo] + T[todo + 1]), _unit(A[todo] + A[todo + 1]))
    return mid


def _carried_mid_depths(mid: FloatArray, source_row: NDArray[np.int_]) -> FloatArray:
    """The halfway depths of a path after :func:`_insert`: a segment between two old rows that were
    neighbours keeps its depth (both poses are kept, so the halfway pose is the same); the others
    are unknown (NaN)."""
    a, b = source_row[:-1], source_row[1:]
    kept = (a >= 0) & (b == a + 1)
    out = np.full(len(source_row) - 1, np.nan)
    out[kept] = mid[a[kept]]
    return out


def _sweep_chain_ends(path: Toolpath, orienter: Orienter) -> Toolpath:
    """At the last CC point of every chain, turn the tool on the spot a quarter turn to the left,
    back, and a quarter turn to the right before it retracts.

    Not where the chain is closed (it ends where it began, and its start cut
    that crescent), nor where turning on the spot could finish a keep-out hole
    (:meth:`Orienter.may_turn_on_the_spot`).

    The bottom of the tool trails its contact point, so a pass that simply stops leaves a
    crescent ahead of its strip: at the side offset ``y`` the cut ends ``r - sqrt(r^2 - y^2)``
    before the last point. Turning about the contact point swings the tool over that crescent on
    both sides (the turns are split into poses by :func:`_smooth` like any turn on the spot).
    """
    on = np.all(np.isfinite(path.uv), axis=1)
    n = len(path)
    nxt = np.r_[on[1:], False]
    ends = np.flatnonzero(on & ~nxt)
    starts = np.flatnonzero(on & ~np.r_[False, on[:-1]])
    closed = np.linalg.norm(path.points[ends] - path.points[starts], axis=1) < 1e-6
    ends = ends[~closed]
    if len(ends):
        ends = ends[orienter.may_turn_on_the_spot(path.uv[ends], path.points[ends])]
    if len(ends) == 0:
        return path
    f, nrm = path.feed[ends], path.normals[ends]
    left = _unit(np.cross(nrm, f))
    turned = np.stack([left, f, -left], axis=1)  # (ends, 3, 3): the feeds of the added rows
    counts = np.ones(n, int)
    counts[ends] += 3
    src = np.repeat(np.arange(n), counts)
    first = np.cumsum(counts) - counts
    extra = np.arange(len(src)) - first[src]  # 0: the original row, 1..3: added after it
    feed = path.feed[src].copy()
    kinds = path.kinds[src].copy()
    added = extra > 0
    which = np.searchsorted(ends, src[added])
    feed[added] = turned[which, extra[added] - 1]
    kinds[added] = MoveKind.FEED
    cells = path.cells[src].copy() if path.cells is not None else None
    if cells is not None:
        cells[added] = -1
    min_lead = path.min_lead_rad[src] if path.min_lead_rad is not None else None
    return Toolpath(path.uv[src], path.points[src], path.normals[src], feed, kinds, cells=cells, min_lead_rad=min_lead,
                    info=dict(path.info))


def _poses(orienter: Orienter, path: Toolpath, poses: Poses, rows: NDArray[np.int_]) -> Poses:
    """Orient the points ``rows`` of ``path`` into ``poses`` (in place) and return it."""
    if len(rows):
        floor = None if path.min_lead_rad is None else path.min_lead_rad[rows]
        poses.assign(rows, orienter.pose(path.uv[rows], path.feed[rows], min_lead=floor))
    return poses


def _insert(
    path: Toolpath, splits: NDArray[np.int_], surface: Surface, pivot: NDArray[np.bool_] | None = None
) -> tuple[Toolpath, NDArray[np.int_]]:
    """Split segment k -> k+1 into ``splits[k]`` parts, the feed direction turned gradually.

    The new points run along the segment (linear in uv) - or, where ``pivot[k]``
    (the path turns at point k+1), they all sit on point k+1: the segment is cut
    with its own orientation and the tool then turns about the contact point,
    so its strip sweeps the inside of the corner. Returns the new path and, per
    row, the row of ``path`` it is (-1 for new points).
    """
    n = len(path)
    counts = np.ones(n, int)
    counts[1:] = splits  # point k is preceded by splits[k-1] - 1 new points
    total = int(counts.sum())
    seg = np.repeat(np.arange(n), counts)  # for each output row: the original point it ends at
    first = np.cumsum(counts) - counts
    j = np.arange(total) - first[seg] + 1  # 1..counts[seg]
    t = (j / counts[seg])[:, None]
    prev = np.maximum(seg - 1, 0)
    turning = np.zeros(total, bool)
    if pivot is not None:
        turning = np.concatenate([[False], pivot])[seg]
    t_uv = np.where(turning[:, None], 1.0, t)
    # Turning on the spot: the first new point arrives with the old feed, the last row has the new one.
    t_feed = np.where(turning[:, None], (j[:, None] - 1) / np.maximum(counts[seg] - 1, 1)[:, None], t)
    uv = (1 - t_uv) * path.uv[prev] + t_uv * path.uv[seg]
    feed = _unit((1 - t_feed) * path.feed[prev] + t_feed * path.feed[seg])
    if np.any(turning):  # a turn on the spot: uniform steps of angle (also through a reversal)
        feed[turning] = _turned(path.feed[prev[turning]], path.feed[seg[turning]], path.normals[seg[turning]], t_feed[turning, 0])
    original = j == counts[seg]
    uv[original] = path.uv[seg[original]]
    feed[original] = path.feed[seg[original]]
    kinds = path.kinds[seg].copy()
    new = ~original
    points = path.points[seg].copy()
    normals = path.normals[seg].copy()
    if np.any(new):
        d = surface.derivatives(uv[new, 0], uv[new, 1], order=1)
        points[new] = d.S
        normals[new] = _unit(np.cross(d.Su, d.Sv))
    cells = path.cells[seg] if path.cells is not None else None
    min_lead = path.min_lead_rad[seg] if path.min_lead_rad is not None else None  # a segment's points ask as its end does
    source_row = np.where(original, seg, -1)
    return Toolpath(uv, points, normals, feed, kinds, cells=cells, min_lead_rad=min_lead, info=dict(path.info)), source_row


def _turned(f0: FloatArray, f1: FloatArray, normal: FloatArray, t: FloatArray) -> FloatArray:
    """Unit directions turned from ``f0`` towards ``f1`` by the fraction ``t`` of the angle between
    them, about their common normal (about ``normal`` where they are opposite)."""
    axis = np.cross(f0, f1)
    s = np.linalg.norm(axis, axis=1)
    c = np.einsum("ij,ij->i", f0, f1)
    opposite = s < 1e-9
    axis = np.where(opposite[:, None], normal, axis / np.where(opposite, 1.0, s)[:, None])
    phi = t * np.arctan2(s, c)
    phi = np.where(opposite & (c < 0), t * np.pi, phi)
    side = np.cross(axis, f0)
    return _unit(np.cos(phi)[:, None] * f0 + np.sin(phi)[:, None] * side)


def _orient_air_moves(path: Toolpath, on: NDArray[np.bool_], T: FloatArray, A: FloatArray) -> None:
    """Retract keeps the orientation of the cut it leaves; rapid and plunge take the next cut's."""
    n = len(path)
    pos = np.arange(n)
    prev_on = np.maximum.accumulate(np.where(on, pos, -1))
    next_on = np.minimum.accumulate(np.where(on, pos, n)[::-1])[::-1]
    air = np.flatnonzero(~on)
    use_prev = (path.kinds[air] == MoveKind.RETRACT) & (prev_on[air] >= 0)
    use_prev |= next_on[air] >= n
    src = np.where(use_prev, prev_on[air], next_on[air])
    A[air] = A[src]
    T[air] = path.points[air] + (T[src] - path.points[src])


class GougeFreeOrientation(OrientationPolicy):
    """Lead ``max(lead, lambda_min)`` from the strip model, the axis turned gradually at turns, and a
    global gouge check of the tool body that re-tilts gouging poses.

    The local curvature test behind ``lambda_min`` looks only at the osculating section; the global
    check samples the surface near every pose and raises the lead where the tool body would still
    cut into it, up to ``max_lead``; past that the job fails naming the place.
    """

    name = "gouge-free"
    description = "Lead from the strip model, gradual axis turns, global gouge check with re-tilt"
    options = OPTIONS

    def __init__(self) -> None:
        self._orienter: Orienter | None = None

    def orient(self, request: OrientRequest) -> Toolpath:
        options = OrientOptions.from_request(request)
        self._orienter = Orienter(request.surface, request.strip, request.cutter, options, request.source, request.region)
        return orient_path(
            request.toolpath, request.surface, request.region, request.strip, request.cutter, options,
            source=request.source, orienter=self._orienter,
        )

    def pose(self, uv: FloatArray, feed: FloatArray, min_lead: FloatArray | None = None) -> Poses:
        if self._orienter is None:
            raise RuntimeError("orient() must run before pose()")
        return self._orienter.pose(uv, feed, min_lead)
