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
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .errors import InputError
from .geometry import Surface
from .interfaces import CutterModel
from .model import Cutter, MoveKind, Toolpath
from .region import Region

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OrientOptions:
    """Orientation settings (from ``[orientation]``), in degrees and mm."""

    max_axis_step_deg: float = 3.0
    gouge_check: bool = True
    gouge_tolerance_mm: float = 0.005
    retilt_step_deg: float = 1.0
    max_lead_deg: float = 45.0


def _unit(v: FloatArray) -> FloatArray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def _angle(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0))


class Orienter:
    """Orients CC points of one job: ``pose(uv, feed)`` -> tips, axes, lead, tilt."""

    def __init__(self, surface: Surface, strip: Any, cutter: CutterModel, options: OrientOptions, source: str = "job"):
        self.surface, self.strip, self.cutter, self.options, self.source = surface, strip, cutter, options, source

    def pose(self, uv: FloatArray, feed: FloatArray, extra_lead: FloatArray | None = None):
        """Orientation of CC points ``uv`` (N, 2) with 3-D feed directions (N, 3)."""
        u, v = uv[:, 0], uv[:, 1]
        d = self.surface.derivatives(u, v, order=1)
        normal = _unit(np.cross(d.Su, d.Sv))
        feed = _unit(feed - np.einsum("ij,ij->i", feed, normal)[:, None] * normal)
        lead, tilt = self.strip.orientation(u, v, feed)
        lead = np.broadcast_to(np.asarray(lead, float), u.shape).copy()
        tilt = np.broadcast_to(np.asarray(tilt, float), u.shape).copy()
        if extra_lead is not None:
            lead = lead + extra_lead
        tips, axes = self.cutter.tool_pose(d.S, normal, feed, lead, tilt)
        return d.S, normal, feed, tips, axes, lead, tilt


def orient_path(
    path: Toolpath,
    surface: Surface,
    region: Region,
    strip: Any,
    cutter: CutterModel,
    options: OrientOptions = OrientOptions(),
    source: str = "job",
) -> Toolpath:
    """Return ``path`` with tips, axes, lead and tilt for every point."""
    orienter = Orienter(surface, strip, cutter, options, source)
    on = np.all(np.isfinite(path.uv), axis=1)
    if not np.any(on):
        raise InputError("the path has no point on the surface", source=source, field="path")
    strip.check_gouge_free(path.uv[on, 0], path.uv[on, 1])
    path = _smooth(path, orienter, on)
    on = np.all(np.isfinite(path.uv), axis=1)
    S, normal, feed, tips, axes, lead, tilt = orienter.pose(path.uv[on], path.feed[on])
    T = np.full_like(path.points, np.nan)
    A = np.full_like(path.points, np.nan)
    L = np.full(len(path), np.nan)
    W = np.full(len(path), np.nan)
    T[on], A[on], L[on], W[on] = tips, axes, lead, tilt
    retilted = 0
    if options.gouge_check:
        retilted = _fix_gouges(path, on, orienter, region, T, A, L, W)
    _orient_air_moves(path, on, T, A)
    out = path.with_orientation(A, T, L, W)
    out.info = {**path.info, "retilted_poses": retilted}
    return out


def _smooth(path: Toolpath, orienter: Orienter, on: NDArray[np.bool_]) -> Toolpath:
    """Insert CC points where consecutive axes differ by more than the allowed step."""
    step = np.radians(orienter.options.max_axis_step_deg)
    added_total = 0
    for _ in range(4):  # the feed turns linearly, so one pass nearly always suffices
        idx = np.flatnonzero(on)
        _, _, _, _, axes, _, _ = orienter.pose(path.uv[on], path.feed[on])
        A = np.full_like(path.points, np.nan)
        A[idx] = axes
        k = np.arange(1, len(path))
        feed_seg = on[k] & on[k - 1] & (path.kinds[k] == MoveKind.FEED)
        ang = np.zeros(len(path) - 1)
        ang[feed_seg] = _angle(A[k[feed_seg] - 1], A[k[feed_seg]])
        splits = np.where(feed_seg, np.ceil(ang / step).astype(int), 1)
        splits = np.maximum(splits, 1)
        if np.all(splits <= 1):
            break
        path, added = _insert(path, splits, orienter.surface)
        added_total += added
        on = np.all(np.isfinite(path.uv), axis=1)
    path.info = {**path.info, "orientation_points_added": added_total}
    return path


def _insert(path: Toolpath, splits: NDArray[np.int_], surface: Surface) -> tuple[Toolpath, int]:
    """Split segment k -> k+1 into ``splits[k]`` parts (linear in uv, feed turned gradually)."""
    n = len(path)
    counts = np.ones(n, int)
    counts[1:] = splits  # point k is preceded by splits[k-1] - 1 new points
    total = int(counts.sum())
    seg = np.repeat(np.arange(n), counts)  # for each output row: the original point it ends at
    first = np.cumsum(counts) - counts
    j = np.arange(total) - first[seg] + 1  # 1..counts[seg]
    t = (j / counts[seg])[:, None]
    prev = np.maximum(seg - 1, 0)
    uv = (1 - t) * path.uv[prev] + t * path.uv[seg]
    feed = _unit((1 - t) * path.feed[prev] + t * path.feed[seg])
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
    return Toolpath(uv, points, normals, feed, kinds, cells=cells, info=dict(path.info)), total - n


def tool_profile_depth(cutter: Cutter, points: FloatArray, tips: FloatArray, axes: FloatArray) -> FloatArray:
    """How far each point lies above the tool's lower envelope, inside the tool (mm).

    Positive values mean the point is inside the tool body (material that the
    tool would remove below the design surface: a gouge); points outside the
    tool's radius or below its bottom give negative values.
    """
    rel = points - tips
    z = np.einsum("...i,...i->...", rel, axes)
    rho = np.linalg.norm(rel - z[..., None] * axes, axis=-1)
    r, rc = cutter.radius, min(cutter.corner_radius, cutter.radius)
    flat_r = r - rc
    over = np.clip(rho - flat_r, 0.0, None)
    bottom = np.where(over < rc, rc - np.sqrt(np.clip(rc * rc - over * over, 0.0, None)), rc)
    depth = z - bottom
    inside = (rho < r) & (z < cutter.length)
    return np.where(inside, depth, -np.inf)


def _fix_gouges(path, on, orienter: Orienter, region: Region, T, A, L, W) -> int:
    """Check every on-surface pose against nearby surface samples; re-tilt gougers."""
    opts = orienter.options
    cutter = orienter.cutter.cutter
    samples = _surface_samples(orienter.surface, region, spacing=cutter.radius / 6.0)
    tree = cKDTree(samples)
    k = int(min(len(samples), 256))
    idx = np.flatnonzero(on)

    def depth(rows: NDArray[np.int_]) -> FloatArray:
        _, nb = tree.query(T[rows], k=k, distance_upper_bound=1.2 * cutter.radius + opts.gouge_tolerance_mm)
        valid = nb < len(samples)
        pts = samples[np.where(valid, nb, 0)]
        d = tool_profile_depth(cutter, pts, T[rows][:, None, :], A[rows][:, None, :])
        return np.where(valid, d, -np.inf).max(axis=1)

    bad = idx[depth(idx) > opts.gouge_tolerance_mm]
    retilted = len(bad)
    extra = np.zeros(len(path))
    limit = np.radians(opts.max_lead_deg)
    while len(bad):
        extra[bad] += np.radians(opts.retilt_step_deg)
        too_far = bad[(L[bad] + np.radians(opts.retilt_step_deg)) > limit]
        if len(too_far):
            i = int(too_far[0])
            u, v = path.uv[i]
            raise InputError(
                f"the tool gouges the surface near u={u:.4g}, v={v:.4g} (path point {i}) at every lead up to "
                f"{opts.max_lead_deg:g} deg; use a smaller cutter radius than {cutter.radius:g} mm",
                source=orienter.source,
                field="cutter.radius",
            )
        _, _, _, tips, axes, lead, tilt = orienter.pose(path.uv[bad], path.feed[bad], extra_lead=extra[bad])
        T[bad], A[bad], L[bad], W[bad] = tips, axes, lead, tilt
        bad = bad[depth(bad) > opts.gouge_tolerance_mm]
    return retilted


def _surface_samples(surface: Surface, region: Region | None, spacing: float) -> FloatArray:
    (u0, u1), (v0, v1) = surface.domain
    if region is not None:
        u0, v0, u1, v1 = region.bounds
    probe_u, probe_v = np.meshgrid(np.linspace(u0, u1, 17), np.linspace(v0, v1, 17), indexing="ij")
    P = surface.point(probe_u, probe_v)
    du = np.linalg.norm(np.diff(P, axis=0), axis=-1).max() * 16
    dv = np.linalg.norm(np.diff(P, axis=1), axis=-1).max() * 16
    nu = int(np.clip(np.ceil(du / spacing), 16, 1500)) + 1
    nv = int(np.clip(np.ceil(dv / spacing), 16, 1500)) + 1
    U, V = np.meshgrid(np.linspace(u0, u1, nu), np.linspace(v0, v1, nv), indexing="ij")
    return surface.point(U, V).reshape(-1, 3)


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
