"""Point-vector (N-buffer) virtual machining: remaining material along normals.

Every surface sample ``p`` with unit normal ``n`` (pointing to the tool side)
carries the segment ``p + s n``, ``-depth <= s <= cap``. Each tool pose
swept along the path cuts the segment down to where the line enters the tool;
the remaining material at ``p`` is the smallest entry parameter ``s*`` over
all poses: positive is scallop height, negative a gouge of depth ``-s*``, and
``s* = +inf`` (no pose reaches the segment) is uncut. A pose counts at ``p``
when its tool meets the segment anywhere (``s_out >= -depth`` and
``s_in <= cap``); its entry ``s_in`` may lie deeper than ``depth``.

Finding the pairs
    A sample's segment can meet a pose's tool only if ``p`` lies within
    ``r + ext`` (``ext = max(depth, cap)``) of the tool axis between the tip
    and ``height``. Points are placed on each pose's axis every
    ``delta = r + ext``; a sample is paired with the axis point whose slab
    ``|z - z_j| <= delta / 2`` holds its own axial coordinate, which is then
    within ``sqrt((r + ext)^2 + (delta / 2)^2)`` of it, so the slab rule keeps
    each (sample, pose) pair exactly once. The axis points are sorted into
    cells of that size and a compiled loop looks round each sample
    (:mod:`.pair_search`).

Continuous motion
    Sub-poses (:mod:`.motion`) sample the motion. Where the entry parameter of
    a sample is a local minimum over consecutive sub-poses of one run, the
    minimum of the continuous motion lies on one of the two moves beside it;
    it is found by golden-section search there (:mod:`.line_kernel`, which
    runs this loop compiled). (For a translation the entry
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

from .line_kernel import SHAPES, remaining_chunk
from .motion import SubPoses
from .pair_search import AxisGrid
from csfc_core.stages.tool_solid import ToolSolid

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def worker_threads() -> int:
    """Threads for the sample chunks: ``CSFC_THREADS`` if set (as for the strip
    model), else every core, at most 8. The compiled pair search and line loop
    release the GIL, so chunks on threads use the cores."""
    try:
        wanted = int(os.environ.get("CSFC_THREADS", "0"))
    except ValueError:
        wanted = 0
    return max(1, min(wanted or (os.cpu_count() or 1), 8))


@dataclass(frozen=True)
class Window:
    """The part of each normal line that is examined: ``-depth <= s <= cap``."""

    depth: float
    cap: float

    @property
    def extent(self) -> float:
        return max(self.depth, self.cap)


class PoseIndex:
    """Points on the axes of a set of sub-poses, and the samples they pair with
    (:mod:`.pair_search`)."""

    def __init__(self, poses: SubPoses, solid: ToolSolid, window: Window):
        self.poses = poses
        self.solid = solid
        self.window = window
        self.lateral = solid.radius + window.extent
        self.delta = self.lateral
        self.top_level = int(np.ceil(solid.length / self.delta))
        self.levels = self.top_level + 1
        self.reach = float(np.hypot(self.lateral, self.delta / 2.0))
        self.grid = AxisGrid(poses.tips, poses.axes, delta=self.delta, levels=self.levels, reach=self.reach)

    def pairs(self, P: FloatArray, N: FloatArray) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Candidate pairs of the samples ``P`` (unit normals ``N``) with the
        sub-poses, sorted by sample and then pose, and their dot products:
        ``(i, k, z0, za, dn, dd)`` with ``d = P[i] - tip[k]``, ``z0 = d.a``,
        ``za = N[i].a``, ``dn = d.N[i]``, ``dd = d.d`` (``a = axis[k]``)."""
        return self.grid.pairs(P, N, lateral=self.lateral)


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
        self.connected = np.ascontiguousarray(poses.connected(), dtype=np.bool_)
        self._tips = np.ascontiguousarray(poses.tips, dtype=np.float64)
        self._axes = np.ascontiguousarray(poses.axes, dtype=np.float64)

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
        """Each sample's lines against its poses (:mod:`.line_kernel`): ``(best, pose, pairs,
        refined moves)``."""
        m = len(P)
        i, k, z0, za, dn, dd = self.index.pairs(P, N)
        if i.size == 0:
            return np.full(m, np.inf), np.full(m, -1, np.int64), 0, 0
        solid, window = self.solid, self.window
        best, pose, evaluated, searches = remaining_chunk(
            i, k, z0, za, dn, dd, m, SHAPES[solid.shape], solid.radius, solid.corner_radius, solid.length,
            window.depth, window.cap, self.step, self.connected, self._tips, self._axes,
            np.ascontiguousarray(P, dtype=np.float64), np.ascontiguousarray(N, dtype=np.float64),
            bool(self.refine_motion), int(self.golden_steps),
        )
        return best, pose, int(evaluated), int(searches)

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
