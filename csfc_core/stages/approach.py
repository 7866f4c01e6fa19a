"""Approach moves: how the tool reaches each cut from the rapid plane.

A path plugin joins its pieces through the rapid plane: a rapid above the
first point ``E`` of a piece, then a straight plunge onto it. This stage (run
at the start of the kinematics stage, so the new poses get joints, kinematic
error and verification like every other) replaces each such plunge by
``[post] approach``:

* ``ramp``: the rapid above ``E`` moves above the ramp's start
  ``S = E + h a - (h / tan α) f`` and continues down to ``S``; a straight
  ramp at the plunge feed descends from ``S`` to ``E`` at the angle ``α``
  (``ramp_angle``) against the cut's direction ``f``;
* ``arc``: the same, with ``S = E + h a - h f`` and a quarter circle of
  radius ``h`` in the plane of ``f`` and the tool axis ``a``, tangent to the
  cut at ``E`` (cut into chords within the chord tolerance);
* ``plunge``: unchanged (straight down onto ``E`` at the plunge feed).

``h`` is ``approach_height``; ``a`` the tool axis and ``f`` the unit
direction of the first cutting move, perpendicular to ``a``. Every new pose
keeps the entry's tool axis.

Examples
--------
>>> import numpy as np
>>> ramp_points(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), "ramp", 2.0, 30.0, 0.01).round(4).tolist()
[[-3.4641, 0.0, 2.0]]
>>> arc = arc_points(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), 2.0, 0.01)
>>> bool(np.allclose(np.linalg.norm(arc - [0, 0, 2.0], axis=1), 2.0)), arc[0].round(6).tolist()
(True, [-2.0, 0.0, 2.0])
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.model import MoveKind, Toolpath

FloatArray = NDArray[np.float64]


def arc_points(entry: FloatArray, axis: FloatArray, direction: FloatArray, height: float, chord: float) -> FloatArray:
    """The quarter arc from ``entry + h a - h f`` down to ``entry`` (excluded), within ``chord``."""
    step = 2.0 * math.acos(max(-1.0, 1.0 - chord / height)) if chord < height else math.pi / 2
    n = max(2, math.ceil((math.pi / 2) / max(step, 1e-6)))
    phi = np.linspace(math.pi / 2, 0.0, n + 1)[:-1]
    centre = entry + height * axis
    return centre - height * (np.sin(phi)[:, None] * direction + np.cos(phi)[:, None] * axis)


def ramp_points(
    entry: FloatArray, axis: FloatArray, direction: FloatArray, kind: str, height: float, angle_deg: float, chord: float
) -> FloatArray:
    """Points of the approach before ``entry``: the ramp's start, or the arc's points."""
    if kind == "arc":
        return arc_points(entry, axis, direction, height, chord)
    back = height / math.tan(math.radians(angle_deg)) if angle_deg < 90 else 0.0
    return (entry + height * axis - back * direction)[None, :]


def _direction(path: Toolpath, k: int) -> FloatArray:
    """Unit direction of the cut leaving point ``k``, perpendicular to its tool axis."""
    a = path.axes[k]
    for j in range(k + 1, min(k + 50, len(path))):
        d = path.tips[j] - path.tips[k]
        d = d - (d @ a) * a
        if np.linalg.norm(d) > 1e-6:
            return d / np.linalg.norm(d)
        if path.kinds[j] != MoveKind.FEED:
            break
    f = np.nan_to_num(path.feed[k])
    f = f - (f @ a) * a
    if np.linalg.norm(f) > 1e-9:
        return f / np.linalg.norm(f)
    helper = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    f = np.cross(a, np.cross(helper, a))
    return f / np.linalg.norm(f)


def add_approaches(
    path: Toolpath, post: dict[str, Any], chord: float, only: NDArray[np.intp] | None = None
) -> tuple[Toolpath, dict[str, Any]]:
    """The path with every rapid-then-plunge entry (or those among ``only``) replaced by the job's
    approach, and a report."""
    kind = str(post.get("approach") or "ramp")
    report: dict[str, Any] = {"kind": kind, "entries": 0, "points_added": 0}
    if kind == "plunge" or path.tips is None or path.axes is None:
        return path, report
    kinds = np.asarray(path.kinds)
    entries = np.flatnonzero((kinds[1:] == MoveKind.PLUNGE) & (kinds[:-1] == MoveKind.RAPID)) + 1
    if only is not None:
        entries = np.intersect1d(entries, only)
    height, angle = float(post.get("approach_height") or 2.0), float(post.get("ramp_angle") or 30.0)
    tips, rows = path.tips.copy(), []
    for k in entries.tolist():
        a = path.axes[k] / np.linalg.norm(path.axes[k])
        points = ramp_points(path.tips[k], a, _direction(path, k), kind, height, angle, chord)
        if tips[k - 1, 2] <= points[0, 2]:  # the rapid plane is not above the approach: keep the plunge
            continue
        tips[k - 1, :2] = points[0, :2]  # the rapid goes above the approach's start
        rows.append((k, points))
    fields = {name: getattr(path, name) for name in ("points", *Toolpath.ROWS) if name not in ("tips", "axes", "kinds")}
    out = {name: (None if v is None else v.copy()) for name, v in fields.items()}
    out.update(tips=tips, axes=path.axes.copy(), kinds=kinds.copy())
    for k, points in reversed(rows):  # insert from the end: earlier indices stay valid
        new_kinds = np.full(len(points), MoveKind.PLUNGE, dtype=kinds.dtype)
        new_kinds[0] = MoveKind.RAPID  # rapid down to the approach's start
        for name, value in out.items():
            if value is None:
                continue
            if name == "tips":
                block = points
            elif name == "axes":
                block = np.repeat(value[k : k + 1], len(points), axis=0)
            elif name == "kinds":
                block = new_kinds
            elif name == "cells":
                block = np.full((len(points),) + value.shape[1:], -1, dtype=value.dtype)
            else:
                block = np.full((len(points),) + value.shape[1:], np.nan)
            out[name] = np.insert(value, k, block, axis=0)
        report["points_added"] += len(points)
    report["entries"] = len(rows)
    return Toolpath(info=dict(path.info), **out), report
