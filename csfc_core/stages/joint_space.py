"""Joint-space verification: machine virtually the motion the controller makes from a program.

Without tool-centre-point control the controller moves every joint linearly
between two blocks; the tool then follows ``FK(J(t))`` in part coordinates,
not the straight CL segment (with TCP the tip is linear in part coordinates
and the rotary angles are linear, so the axis follows ``orientation(θ(t))``,
not the great circle). This stage

1. takes the program's moves (:class:`~csfc_core.contracts.interfaces.ProgramMotion`,
   read back from the written text) as joints of the job's machine;
2. measures, per cutting move, the *deviation*: the largest distance of the
   joint-interpolated tip from the straight segment between the move's end
   tips (golden-section refined from ``samples`` values of ``t``), and the
   largest angle of the tool axis from the great circle between its end axes;
3. samples each move finely enough that straight pieces between the samples
   stay within :data:`PIECE_TOLERANCE` of the curve (``m = ceil(sqrt(dev /
   PIECE_TOLERANCE))`` pieces, the sagitta shrinking as ``1/m^2``), maps the
   samples into part coordinates and hands them to the job's verifier as a
   CL path: scallop, gouge, uncut area and rapids of the motion as executed.

Examples
--------
>>> import numpy as np
>>> from csfc_core.contracts.registry import default_registry
>>> kin = default_registry().load("machine", "xyzac-trt")().build({})   # pivot at the origin
>>> J = np.array([[10.0, 0, 0, 0, 0], [10.0, 0, 0, 0, 90]])   # C turns 90 deg with the tip on a 10 mm radius
>>> dev, axis_dev = deviation(kin, J, np.array([True, False]), tcp=False)
>>> round(float(dev[1]), 4), float(axis_dev[1])               # the sagitta 10 (1 - cos 45 deg)
(2.9289, 0.0)
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.interfaces import Kinematics
from csfc_core.contracts.model import MoveKind, Toolpath
from csfc_core.stages.kinematic_error import chord_distance, off_great_circle

FloatArray = NDArray[np.float64]

#: Largest distance (mm) of the straight pieces handed to the verifier from the joint-interpolated
#: curve: 1 um, below the verifier's default gouge tolerance.
PIECE_TOLERANCE = 1e-3
#: Most pieces per move (a guard; a move needing more deviates by over 4 mm and fails anyway).
MAX_PIECES = 64
#: Slack of the deviation limit over the kinematic tolerance: the kinematics stage measures a move
#: at 12 interior samples, which under-estimates a smooth bulge by up to (1/13)^2 = 0.6 %.
DEVIATION_SLACK = 0.01


def poses_along(kin: Kinematics, joints: FloatArray, tcp: bool) -> tuple[FloatArray, FloatArray]:
    """Tool tips and axes in part coordinates of joint rows (TCP: X, Y, Z already are the tip)."""
    tips, axes = kin.forward(joints)
    if tcp:
        tips = np.asarray(joints, dtype=float)[..., :3]
    return tips, axes


def _curve(kin: Kinematics, a: FloatArray, b: FloatArray, t: FloatArray, tcp: bool):
    """Poses at parameters ``t`` (M, S) of the moves from joints ``a`` to ``b`` (M, 5)."""
    J = a[:, None, :] + t[..., None] * (b - a)[:, None, :]
    tips, axes = poses_along(kin, J.reshape(-1, 5), tcp)
    return tips.reshape(J.shape[:2] + (3,)), axes.reshape(J.shape[:2] + (3,))


def _off_chord(kin, a, b, t, tcp, ends):
    """Distance of the tip from the chord and angle (rad) of the axis from the great circle at ``t``."""
    (pa, ka), (pb, kb) = ends
    p, k = _curve(kin, a, b, t, tcp)
    dist = chord_distance(p, pa, pb)
    angle = off_great_circle(k, ka, kb)
    return dist, angle


def deviation(
    kin: Kinematics, joints: FloatArray, rapid: NDArray[np.bool_], *, tcp: bool, samples: int = 16, chunk: int = 4096
) -> tuple[FloatArray, FloatArray]:
    """Per row, the deviation of the move arriving there (0 for rapids and the first row): the tip's
    largest distance from the straight segment (mm) and the axis's largest angle from the great
    circle between the end axes (degrees). The maximum over ``samples`` interior values of ``t``
    is refined by a golden-section search between its neighbours."""
    J = np.asarray(joints, dtype=float)
    tip_dev = np.zeros(len(J))
    axis_dev = np.zeros(len(J))
    moves = np.flatnonzero(~np.asarray(rapid, bool)[1:]) + 1
    grid = np.arange(1, samples + 1) / (samples + 1)
    for s in range(0, len(moves), chunk):
        rows = moves[s : s + chunk]
        a, b = J[rows - 1], J[rows]
        ends = (poses_along(kin, a, tcp), poses_along(kin, b, tcp))
        t = np.broadcast_to(grid, (len(rows), samples))
        dist, angle = _off_chord(kin, a, b, t, tcp, ends)
        tip_dev[rows] = _golden_max(lambda x: _off_chord(kin, a, b, x, tcp, ends)[0], grid, dist)
        axis_dev[rows] = np.degrees(_golden_max(lambda x: _off_chord(kin, a, b, x, tcp, ends)[1], grid, angle))
    return tip_dev, axis_dev


def _golden_max(f, grid: FloatArray, values: FloatArray, iterations: int = 24) -> FloatArray:
    """Per row, the maximum of ``f`` refined by golden sections around the best grid value."""
    best = np.argmax(values, axis=1)
    step = grid[1] - grid[0] if len(grid) > 1 else 0.5
    lo = np.clip(grid[best] - step, 0.0, 1.0)
    hi = np.clip(grid[best] + step, 0.0, 1.0)
    r = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - r * (hi - lo), lo + r * (hi - lo)
    f1, f2 = f(x1[:, None])[:, 0], f(x2[:, None])[:, 0]
    for _ in range(iterations):
        left = f1 >= f2  # the maximum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x1, x2 = hi - r * (hi - lo), lo + r * (hi - lo)
        f1, f2 = f(x1[:, None])[:, 0], f(x2[:, None])[:, 0]
    return np.maximum(values.max(axis=1), np.maximum(f1, f2))


def executed_path(
    kin: Kinematics, joints: FloatArray, rapid: NDArray[np.bool_], tip_dev: FloatArray, axis_dev: FloatArray,
    *, tcp: bool, lever: float,
) -> tuple[Toolpath, NDArray[np.int64]]:
    """The motion as a CL path of straight pieces within :data:`PIECE_TOLERANCE` of the executed
    curve, and per point the program row its move arrives at. ``lever`` (mm, the tool's reach from
    the tip) turns an axis deviation into a distance."""
    J = np.asarray(joints, dtype=float)
    bulge = tip_dev + np.radians(axis_dev) * lever
    pieces = np.clip(np.ceil(np.sqrt(bulge / PIECE_TOLERANCE)), 1, MAX_PIECES).astype(np.int64)
    pieces[0] = 1
    count = np.where(np.arange(len(J)) == 0, 1, pieces)
    row = np.repeat(np.arange(len(J)), count)
    within = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count) + 1
    tau = np.where(row == 0, 1.0, within / np.maximum(pieces[row], 1))
    start = J[np.maximum(row - 1, 0)]
    dense = start + tau[:, None] * (J[row] - start)
    tips, axes = poses_along(kin, dense, tcp)
    kinds = np.where(np.asarray(rapid, bool)[row], MoveKind.RAPID, MoveKind.FEED).astype(np.int8)
    n = len(tips)
    nan3 = np.full((n, 3), np.nan)
    path = Toolpath(uv=np.full((n, 2), np.nan), points=tips, normals=nan3, feed=nan3, kinds=kinds,
                    axes=axes, tips=tips, info={"source": "joint-space motion"})
    return path, row.astype(np.int64)


def verify_motion(verify, kin: Kinematics, joints: FloatArray, rapid: NDArray[np.bool_], lines: NDArray[np.int64], *,
                  tolerance: float, lever: float, program: str) -> dict[str, Any]:
    """Deviation and virtual machining of a program's moves; ``verify(toolpath)`` runs the job's
    verifier and returns its report. The report's ``max_deviation_mm`` is judged against
    ``tolerance`` (the kinematic tolerance) with :data:`DEVIATION_SLACK`."""
    clock = time.perf_counter()
    tcp = bool(kin.machine.tcp)
    tip_dev, axis_dev = deviation(kin, joints, rapid, tcp=tcp)
    path, row = executed_path(kin, joints, rapid, tip_dev, axis_dev, tcp=tcp, lever=lever)
    machined = verify(path)
    worst = int(np.argmax(tip_dev))
    report = {
        "program": program,
        "status": "done",
        "tcp": tcp,
        "moves": int(len(joints)),
        "points_verified": int(len(path)),
        "max_deviation_mm": float(tip_dev.max(initial=0.0)),
        "max_deviation_line": int(lines[worst]) if tip_dev.max(initial=0.0) > 0 else None,
        "deviation_limit_mm": float(tolerance * (1.0 + DEVIATION_SLACK)),
        "moves_over_deviation": int((tip_dev > tolerance * (1.0 + DEVIATION_SLACK)).sum()),
        "max_axis_deviation_deg": float(axis_dev.max(initial=0.0)),
        "verification": machined,
    }
    if machined.get("max_gouge_cl_index") is not None:
        report["max_gouge_line"] = int(lines[row[int(machined["max_gouge_cl_index"])]])
    report["time_s"] = time.perf_counter() - clock
    return report
