"""Point-vector (N-buffer) virtual machining: remaining material along normals.

Every surface sample ``p`` with unit normal ``n`` (pointing to the tool side)
carries the segment ``p + s n``, ``-depth <= s <= cap``. Each tool pose
swept along the path cuts the segment down to where the line enters the tool;
the remaining material at ``p`` is the smallest entry parameter ``s*`` over
all poses: positive is scallop height, negative a gouge of depth ``-s*``, and
``s* = +inf`` (no pose reaches the segment) is uncut. A pose counts at ``p``
when its tool meets the segment anywhere (``s_out >= -depth`` and
``s_in <= cap``); its entry ``s_in`` may lie deeper than ``depth``.

Finding the pairs (kd-tree)
    A sample's segment can meet a pose's tool only if ``p`` lies within
    ``r + ext`` (``ext = max(depth, cap)``) of the tool axis between the tip
    and ``height``. Points are placed on each pose's axis every
    ``delta = r + ext``; a sample is paired with the axis point whose slab
    ``|z - z_j| <= delta / 2`` holds its own axial coordinate, which is then
    within ``sqrt((r + ext)^2 + (delta / 2)^2)`` of it. One
    ``sparse_distance_matrix`` between a chunk of samples and the tree of
    axis points returns every candidate pair in C; the slab rule keeps each
    (sample, pose) pair exactly once.

Continuous motion
    Sub-poses (:mod:`.motion`) sample the motion. Where the entry parameter of
    a sample is a local minimum over consecutive sub-poses of one run, the
    minimum of the continuous motion lies on one of the two moves beside it;
    it is found by golden-section search there. (For a translation the entry
    parameter is a convex function of the motion parameter: the set of
    (s, tau) with the line point inside the moving convex tool is convex.)
    Without this a tilted flat end would be overestimated by up to
    ``step * sin(lead)``.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .motion import SubPoses
from csfc_core.stages.tool_solid import ToolSolid

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_GOLDEN = (np.sqrt(5.0) - 1.0) / 2.0


def worker_threads() -> int:
    """Threads for the sample chunks: ``CSFC_THREADS`` if set (as for the strip
    model), else every core, at most 8. The kd-tree pair search and numpy's
    loops release the GIL, so chunks on threads use the cores."""
    try:
        wanted = int(os.environ.get("CSFC_THREADS", "0"))
    except ValueError:
        wanted = 0
    return max(1, min(wanted or (os.cpu_count() or 1), 8))
#: Differences of entry parameters below this (mm) are rounding, not shape.
_PLATEAU = 1e-9


@dataclass(frozen=True)
class Window:
    """The part of each normal line that is examined: ``-depth <= s <= cap``."""

    depth: float
    cap: float

    @property
    def extent(self) -> float:
        return max(self.depth, self.cap)


class PoseIndex:
    """A kd-tree over points on the axes of a set of sub-poses."""

    def __init__(self, poses: SubPoses, solid: ToolSolid, window: Window):
        self.poses = poses
        self.solid = solid
        self.window = window
        self.lateral = solid.radius + window.extent
        self.delta = self.lateral
        self.top_level = int(np.ceil(solid.length / self.delta))
        self.levels = self.top_level + 1
        self.reach = float(np.hypot(self.lateral, self.delta / 2.0))
        heights = np.arange(self.levels) * self.delta
        points = poses.tips[:, None, :] + heights[None, :, None] * poses.axes[:, None, :]
        self.tree = cKDTree(points.reshape(-1, 3)) if len(poses) else None
        self._tips = [np.ascontiguousarray(poses.tips[:, c]) for c in range(3)]
        self._axes = [np.ascontiguousarray(poses.axes[:, c]) for c in range(3)]

    def pairs(self, P: FloatArray, N: FloatArray) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Candidate pairs of the samples ``P`` (unit normals ``N``) with the
        sub-poses, and their dot products: ``(i, k, z0, za, dn, dd)`` with
        ``d = P[i] - tip[k]``, ``z0 = d.a``, ``za = N[i].a``, ``dn = d.N[i]``,
        ``dd = d.d`` (``a = axis[k]``)."""
        if self.tree is None or len(P) == 0:
            empty_i, empty_f = np.empty(0, np.int64), np.empty(0)
            return empty_i, empty_i, empty_f, empty_f, empty_f, empty_f
        found = cKDTree(P).sparse_distance_matrix(self.tree, self.reach, output_type="ndarray")
        i = found["i"]
        if self.levels > 1:
            k, level = np.divmod(found["j"], self.levels)
        else:
            k, level = found["j"], None
        # Component arrays: gathering 1-D arrays is several times faster than rows.
        tips, axes = self._tips, self._axes
        d = [P[:, c].take(i) - tips[c].take(k) for c in range(3)]
        a = [axes[c].take(k) for c in range(3)]
        z0 = d[0] * a[0] + d[1] * a[1] + d[2] * a[2]
        dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
        keep = dd - z0 * z0 <= self.lateral * self.lateral
        if level is not None:
            own = np.clip(np.floor(z0 * (1.0 / self.delta) + 0.5), 0, self.top_level).astype(level.dtype)
            keep &= own == level
        keep = np.flatnonzero(keep)
        i, k, z0, dd = i.take(keep), k.take(keep), z0.take(keep), dd.take(keep)
        d = [x.take(keep) for x in d]
        a = [x.take(keep) for x in a]
        n = [N[:, c].take(i) for c in range(3)]
        za = n[0] * a[0] + n[1] * a[1] + n[2] * a[2]
        dn = d[0] * n[0] + d[1] * n[1] + d[2] * n[2]
        return i, k, z0, za, dn, dd


class _LinesOnMoves:
    """Sample lines against the poses along moves ``seg -> seg + 1``, with the
    four dot products of :meth:`ToolSolid.interval` as functions of the move
    parameter ``tau`` (tip linear, axis the normalised lerp of
    :func:`.motion.interpolate`): every evaluation is a few multiplications,
    with no gathering of rows."""

    def __init__(self, p: FloatArray, n: FloatArray, poses: SubPoses, seg: IntArray):
        t0, a0 = poses.tips[seg], poses.axes[seg]
        dt, da = poses.tips[seg + 1] - t0, poses.axes[seg + 1] - a0
        d0 = p - t0

        def dot(x: FloatArray, y: FloatArray) -> FloatArray:
            return np.einsum("ij,ij->i", x, y)

        self.d0a0, self.d0da, self.dta0, self.dtda = dot(d0, a0), dot(d0, da), dot(dt, a0), dot(dt, da)
        self.na0, self.nda = dot(n, a0), dot(n, da)
        self.a0da, self.dada = dot(a0, da), dot(da, da)
        self.d0n, self.dtn = dot(d0, n), dot(dt, n)
        self.dd0, self.d0dt, self.dtdt = dot(d0, d0), dot(d0, dt), dot(dt, dt)

    def products(self, tau: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(z0, za, dn, dd)`` at ``tau`` (one value per line)."""
        inv = 1.0 / np.sqrt(1.0 + tau * (2.0 * self.a0da + tau * self.dada))
        z0 = (self.d0a0 + tau * (self.d0da - self.dta0 - tau * self.dtda)) * inv
        za = (self.na0 + tau * self.nda) * inv
        dn = self.d0n - tau * self.dtn
        dd = self.dd0 - tau * (2.0 * self.d0dt - tau * self.dtdt)
        return z0, za, dn, dd


@dataclass
class Remaining:
    """Result of :meth:`MaterialModel.remaining` for N samples."""

    s: FloatArray  #: remaining material along the normal (mm); +inf where uncut
    pose: IntArray  #: sub-pose giving the discrete minimum, -1 where uncut
    pairs: int  #: sample-pose pairs whose line-tool interval was computed
    refined: int  #: continuous-motion refinements (golden-section searches)


class MaterialModel:
    """Remaining material at arbitrary surface samples for one set of sub-poses.

    Parameters
    ----------
    poses : SubPoses
        The cutting sub-poses, in path order.
    solid : ToolSolid
        The tool.
    window : Window
        The examined part of each normal line.
    step : float
        The sub-pose step (mm): candidates for refinement are the local minima
        within ``step`` of a sample's best value.
    refine_motion : bool
        Refine minima between sub-poses (see the module docstring).
    golden_steps : int
        Golden-section iterations per refined move (0.618^steps of the move).
    """

    def __init__(
        self,
        poses: SubPoses,
        solid: ToolSolid,
        window: Window,
        *,
        step: float,
        refine_motion: bool = True,
        golden_steps: int = 10,
    ):
        self.poses = poses
        self.solid = solid
        self.window = window
        self.step = step
        self.refine_motion = refine_motion
        self.golden_steps = golden_steps
        self.index = PoseIndex(poses, solid, window)
        self.connected = poses.connected()

    # -- one line against one pose per row -----------------------------------
    def entry(self, p: FloatArray, n: FloatArray, tip: FloatArray, axis: FloatArray) -> FloatArray:
        """Entry parameter of each line into each tool, +inf where the tool
        does not meet the examined window of the line."""
        return self._windowed(*self.solid.line_interval(p, n, tip, axis))

    def _windowed(self, s_in: FloatArray, s_out: FloatArray) -> FloatArray:
        ok = (s_in <= s_out) & (s_in <= self.window.cap) & (s_out >= -self.window.depth)
        return np.where(ok, s_in, np.inf)

    # -- many samples ------------------------------------------------------
    def remaining(self, P: FloatArray, N: FloatArray, chunk: int = 2048, progress=None, threads: int | None = None) -> Remaining:
        """``s*`` at the samples ``P`` with unit normals ``N`` (each (n, 3)).

        Chunks of ``chunk`` samples are independent; they run on ``threads``
        threads (default :func:`worker_threads`) and are gathered in order, so
        the result does not depend on the thread count. Only the chunks in
        flight hold sample-pose pairs.
        """
        n = len(P)
        best = np.full(n, np.inf)
        pose = np.full(n, -1, np.int64)
        pairs = refined = 0
        starts = list(range(0, n, chunk))
        threads = worker_threads() if threads is None else max(1, int(threads))

        def work(start: int):
            return self._chunk(P[start : start + chunk], N[start : start + chunk])

        pool = ThreadPoolExecutor(threads, thread_name_prefix="csfc-nbuffer") if threads > 1 and len(starts) > 1 else None
        try:
            results = pool.map(work, starts) if pool is not None else map(work, starts)
            for c, (start, got) in enumerate(zip(starts, results)):
                stop = min(start + chunk, n)
                best[start:stop], pose[start:stop] = got[0], got[1]
                pairs += got[2]
                refined += got[3]
                if progress is not None:
                    progress(c + 1, len(starts))
        finally:
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        return Remaining(best, pose, pairs, refined)

    def _chunk(self, P: FloatArray, N: FloatArray) -> tuple[FloatArray, IntArray, int, int]:
        m = len(P)
        best = np.full(m, np.inf)
        pose = np.full(m, -1, np.int64)
        i, k, z0, za, dn, dd = self.index.pairs(P, N)
        if i.size == 0:
            return best, pose, 0, 0
        s_in, s_out = self.solid.interval(z0, za, dn, dd)
        ok = (s_in <= s_out) & (s_in <= self.window.cap) & (s_out >= -self.window.depth)
        evaluated = int(i.size)
        i, k, s = i[ok], k[ok], s_in[ok]
        if i.size == 0:
            return best, pose, evaluated, 0
        order = np.argsort(i * len(self.poses) + k)
        i, k, s = i[order], k[order], s[order]
        first = np.flatnonzero(np.r_[True, i[1:] != i[:-1]])
        rows = i[first]
        row_min = np.minimum.reduceat(s, first)
        best[rows] = row_min
        # Discrete argmin per sample: the first entry equal to the row minimum.
        at_min = s == np.repeat(row_min, np.diff(np.r_[first, s.size]))
        pick = np.flatnonzero(at_min)
        pick = pick[np.r_[True, i[pick][1:] != i[pick][:-1]]]
        pose[i[pick]] = k[pick]
        if not self.refine_motion or len(self.poses) < 2:
            return best, pose, evaluated, 0
        cand_i, cand_k = self._local_minima(i, k, s, best)
        if cand_i.size == 0:
            return best, pose, evaluated, 0
        value, searches = self._refine(P, N, cand_i, cand_k)
        np.minimum.at(best, cand_i, value)
        return best, pose, evaluated, searches

    def _local_minima(self, i: IntArray, k: IntArray, s: FloatArray, best: FloatArray) -> tuple[IntArray, IntArray]:
        """Entries (sorted by sample, then pose) that are minima along the motion."""
        # Neighbours along the motion: same sample, next sub-pose, same run.
        joined = np.r_[self.connected, False]
        adjacent = (i[1:] == i[:-1]) & (k[1:] == k[:-1] + 1) & joined[k[:-1]]
        same_prev = np.r_[False, adjacent]
        same_next = np.r_[adjacent, False]
        s_prev = np.where(same_prev, np.r_[np.inf, s[:-1]], np.inf)
        s_next = np.where(same_next, np.r_[s[1:], np.inf], np.inf)
        # The tolerance keeps rounding noise on a plateau (a flat bottom standing
        # on the surface) from making every sub-pose a minimum.
        keep = (s <= s_prev + _PLATEAU) & (s < s_next - _PLATEAU) & (s <= best[i] + self.step)
        return i[keep], k[keep]

    def _refine(self, P: FloatArray, N: FloatArray, cand_i: IntArray, cand_k: IntArray) -> tuple[FloatArray, int]:
        """Smallest entry over the moves on both sides of each candidate sub-pose."""
        K = len(self.poses)
        left = (cand_k >= 1) & self.connected[np.clip(cand_k - 1, 0, K - 2)]
        right = (cand_k <= K - 2) & self.connected[np.clip(cand_k, 0, K - 2)]
        rows = np.r_[np.flatnonzero(left), np.flatnonzero(right)]
        seg = np.r_[cand_k[left] - 1, cand_k[right]]
        value = np.full(cand_i.size, np.inf)
        if rows.size == 0:
            return value, 0
        lines = _LinesOnMoves(P[cand_i[rows]], N[cand_i[rows]], self.poses, seg)

        def f(tau: FloatArray) -> FloatArray:
            s_in, s_out = self.solid.interval(*lines.products(tau))
            return self._windowed(s_in, s_out)

        # Where both probes miss, move towards the candidate's end of the move
        # (tau = 1 on its left move, tau = 0 on its right move): it is reached there.
        towards_start = np.r_[np.zeros(int(left.sum()), bool), np.ones(int(right.sum()), bool)]
        lo, hi = np.zeros(rows.size), np.ones(rows.size)
        x1, x2 = hi - _GOLDEN, lo + _GOLDEN
        f1, f2 = f(x1), f(x2)
        for _ in range(self.golden_steps):
            left_better = (f1 < f2) | ((f1 == f2) & towards_start)
            # Keep [lo, x2] where f1 < f2, else [x1, hi]; one new point per step.
            hi = np.where(left_better, x2, hi)
            lo = np.where(left_better, lo, x1)
            x_new = np.where(left_better, hi - _GOLDEN * (hi - lo), lo + _GOLDEN * (hi - lo))
            f_new = f(x_new)
            x1, x2, f1, f2 = (
                np.where(left_better, x_new, x2),
                np.where(left_better, x1, x_new),
                np.where(left_better, f_new, f2),
                np.where(left_better, f1, f_new),
            )
        found = np.minimum(f1, f2)
        np.minimum.at(value, rows, found)
        return value, int(rows.size)

    # -- rapids --------------------------------------------------------------
    def penetrating(self, P: FloatArray, N: FloatArray, tolerance: float, chunk: int = 2048) -> NDArray[np.bool_]:
        """For each sub-pose: does its tool reach more than ``tolerance`` below
        the surface at some sample? (Used for rapid moves.)"""
        bad = np.zeros(len(self.poses), bool)
        for start in range(0, len(P), chunk):
            Pc, Nc = P[start : start + chunk], N[start : start + chunk]
            i, k, z0, za, dn, dd = self.index.pairs(Pc, Nc)
            if i.size == 0:
                continue
            s_in, s_out = self.solid.interval(z0, za, dn, dd)
            hit = (s_in <= s_out) & (s_out >= -self.window.depth) & (s_in < -tolerance)
            bad[k[hit]] = True
        return bad
