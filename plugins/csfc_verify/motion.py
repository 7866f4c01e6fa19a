"""Continuous tool motion between CL poses, sampled as sub-poses.

Between consecutive CL points the controller moves the tip along the straight
segment and turns the axis along the great circle (slerp). A move is cut into
``m`` equal parameter steps so that no point of the cutting part of the tool
(within ``lever`` of the tip) moves more than ``step`` between sub-poses:
``m = ceil((|tip_1 - tip_0| + angle * lever) / step)``.

Sub-poses are grouped into *runs*: maximal sequences of consecutive moves of
the selected kinds. Within a run, consecutive sub-poses are connected by
continuous motion, which the verifier uses to refine a minimum between them
(:func:`interpolate`).

Examples
--------
>>> import numpy as np
>>> from csfc_core.contracts.model import MoveKind
>>> tips = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 0, 5]])
>>> axes = np.tile([0.0, 0, 1], (3, 1))
>>> kinds = np.array([MoveKind.RAPID, MoveKind.FEED, MoveKind.RETRACT])
>>> cut = sub_poses(tips, axes, kinds, {MoveKind.FEED}, step=0.25, lever=3.0)
>>> len(cut), cut.tips[:, 0].tolist()
(5, [0.0, 0.25, 0.5, 0.75, 1.0])
>>> cut.segment.tolist(), cut.run.tolist()
([1, 1, 1, 1, 1], [0, 0, 0, 0, 0])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Largest number of sub-poses per move: a guard against absurd input
#: (a 10 m rapid at 0.1 mm steps is 100,000).
MAX_SUBSTEPS = 200_000


@dataclass(frozen=True)
class SubPoses:
    """Sampled tool poses: ``tips`` and unit ``axes`` (K, 3); ``segment[k]``
    is the index of the CL point the move of sub-pose k arrives at; ``run[k]``
    numbers the continuous runs (equal for connected neighbours)."""

    tips: FloatArray
    axes: FloatArray
    segment: NDArray[np.int64]
    run: NDArray[np.int64]

    def __len__(self) -> int:
        return len(self.tips)

    def connected(self) -> NDArray[np.bool_]:
        """``connected()[k]``: sub-poses k and k + 1 are joined by motion, shape (K - 1,)."""
        return self.run[1:] == self.run[:-1]


def slerp(a0: FloatArray, a1: FloatArray, tau: FloatArray) -> FloatArray:
    """Great-circle interpolation of unit vectors (normalised lerp for tiny angles).

    Examples
    --------
    >>> import numpy as np
    >>> v = slerp(np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]]), np.array([0.5]))
    >>> np.round(v, 6).tolist()
    [[0.707107, 0.707107, 0.0]]
    """
    tau = np.asarray(tau, float)[..., None]
    cos = np.clip(np.sum(a0 * a1, axis=-1, keepdims=True), -1.0, 1.0)
    angle = np.arccos(cos)
    sin = np.sin(angle)
    small = sin < 1e-6
    safe = np.where(small, 1.0, sin)
    w0 = np.where(small, 1.0 - tau, np.sin((1.0 - tau) * angle) / safe)
    w1 = np.where(small, tau, np.sin(tau * angle) / safe)
    v = w0 * a0 + w1 * a1
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def sub_poses(
    tips: FloatArray,
    axes: FloatArray,
    kinds: NDArray[np.integer],
    selected: set[int] | frozenset[int],
    *,
    step: float,
    lever: float,
    include_start: bool = True,
) -> SubPoses:
    """Sub-poses of every move whose kind (``kinds[k]``, the kind of the move
    arriving at point k) is in ``selected``.

    ``include_start`` adds the start pose of each run (the point the first
    move of the run leaves from): right for cutting moves, whose start pose
    cuts; wrong for rapids, whose start pose belongs to the previous move.
    A path of a single selected point gives that point.
    """
    tips = np.asarray(tips, float)
    axes = np.asarray(axes, float)
    kinds = np.asarray(kinds)
    n = len(tips)
    chosen = np.isin(kinds, list(selected))
    if n == 1:
        keep = np.flatnonzero(chosen)
        return SubPoses(tips[keep], axes[keep], keep.astype(np.int64), np.zeros(len(keep), np.int64))
    moving = chosen[1:]  # move k-1 -> k, for k = 1..n-1
    seg = np.flatnonzero(moving) + 1
    t0, t1, a0, a1 = tips[seg - 1], tips[seg], axes[seg - 1], axes[seg]
    angle = np.arccos(np.clip(np.sum(a0 * a1, axis=1), -1.0, 1.0))
    travel = np.linalg.norm(t1 - t0, axis=1) + angle * lever
    m = np.clip(np.ceil(travel / step), 1, MAX_SUBSTEPS).astype(np.int64)
    # Runs: a move starts a new run unless the previous move was selected too.
    starts_run = ~np.concatenate([[False], moving[:-1]])[seg - 1]
    run_of_move = np.cumsum(starts_run) - 1
    # Each move contributes tau = j/m, j = 1..m, plus j = 0 when it starts a run.
    first_j = np.where(starts_run & include_start, 0, 1)
    count = m - first_j + 1
    move_index = np.repeat(np.arange(len(seg)), count)
    offset = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    j = first_j[move_index] + offset
    tau = j / m[move_index]
    tip = t0[move_index] + tau[:, None] * (t1 - t0)[move_index]
    axis = slerp(a0[move_index], a1[move_index], tau)
    return SubPoses(tip, axis, seg[move_index].astype(np.int64), run_of_move[move_index].astype(np.int64))


def interpolate(poses: SubPoses, k: NDArray[np.intp], tau: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Tip and axis a fraction ``tau`` of the way from sub-pose ``k`` to ``k + 1``.

    Between neighbouring sub-poses of one move this is the move's own
    interpolation (tips are linear; the axes lie on one great circle and are
    close, so the normalised lerp stands in for the slerp to ~1e-8).
    """
    tau = np.asarray(tau, float)[:, None]
    tip = poses.tips[k] + tau * (poses.tips[k + 1] - poses.tips[k])
    axis = poses.axes[k] + tau * (poses.axes[k + 1] - poses.axes[k])
    return tip, axis / np.linalg.norm(axis, axis=1, keepdims=True)
