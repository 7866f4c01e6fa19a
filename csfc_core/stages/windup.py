"""Windup: a continuous rotary axis stays within its turns of its start angle.

A continuous axis (no limits, e.g. C of a trunnion table) follows the azimuth
of the tool axis: a path whose feed direction keeps turning the same way (a
space-filling curve's corners, with the tool led along the feed on a flat
region) winds it up by many turns, which hoses, cables and a rotary union
do not allow. The machine file says how far it may wind (``turns``, 1 by
default). Where the path would wind an axis past ``turns`` turns from its
start, less a margin, this stage cuts the path there: the tool retracts along
its axis and up to the rapid plane, the axis unwinds by whole turns in the air
(:meth:`~csfc_machines.kinematics.RotaryKinematics.solve_angles` unwinds at
every rapid), and the cut resumes at the same point by a new entry (the job's
approach: ramp, arc or plunge). Every piece starts within half a turn of the
start angle, so a piece turns the axis by at least half a turn before the
next cut: few cuts, and always finitely many.

Examples
--------
>>> import numpy as np
>>> from csfc_core.contracts.model import MoveKind
>>> c = np.array([0.0, 100, 200, 300, 350, 400, 500, 600, 700, 800])
>>> kinds = np.full(10, MoveKind.FEED); kinds[0] = MoveKind.RAPID
>>> windup_cuts(c[:, None], kinds, np.array([360.0]), margin=10.0)   # 400 > 350; then 800 - 360 > 350
[4, 8]
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.model import MoveKind, Toolpath

FloatArray = NDArray[np.float64]

#: Degrees short of the allowed turns at which a cut is made: the points the later stages add
#: (approach, kinematic refinement) lie between poses and may turn the axis a little further.
MARGIN_DEG = 10.0


def windup_cuts(angles: FloatArray, kinds: NDArray[np.integer], reach: FloatArray, *, margin: float = MARGIN_DEG) -> list[int]:
    """Points ``k`` after which the path is cut (and resumed at ``k``) so every continuous axis stays
    within ``reach`` (deg, per column) less ``margin`` of its start.

    ``angles`` (N, M) are the continuous axes along the path in degrees, unwrapped (no jump of a
    whole turn between neighbours). At a rapid and at each cut the axis unwinds by whole turns to
    the nearest of its start angle. The cut is made before the move that would leave the reach
    (a feed, or a plunge or retract whose held axis turns near the singular direction), at the
    point it starts from; never twice at one point (a single move that turns an axis further
    than the reach cannot be helped, and the kinematics reports it).
    """
    a = np.asarray(angles, dtype=float)
    base = a[0]
    shift = np.zeros(a.shape[1])
    cuts: list[int] = []
    limit = np.asarray(reach, dtype=float) - margin
    kinds = np.asarray(kinds)
    for k in range(1, len(a)):
        if kinds[k] == MoveKind.RAPID:
            shift = 360.0 * np.round((a[k] - base) / 360.0)
            continue
        if np.any(np.abs(a[k] - shift - base) > limit) and (not cuts or cuts[-1] != k - 1):
            cuts.append(k - 1)
            shift = 360.0 * np.round((a[k - 1] - base) / 360.0)
    return cuts


def cut_for_unwinding(path: Toolpath, cuts: list[int], rapid_z: float, lift: float) -> Toolpath:
    """The path with, after every point ``k`` of ``cuts``, a retract (``lift`` mm along the tool
    axis, then up to ``rapid_z``), a rapid above ``k`` and a plunge back onto ``k`` (a copy of
    it), from where the cut goes on: no stretch of the cut is left out."""
    if not cuts:
        return path
    fields = {name: getattr(path, name) for name in ("points", *Toolpath.ROWS)}
    out = {name: (None if v is None else v.copy()) for name, v in fields.items()}
    for k in sorted(cuts, reverse=True):  # from the end: earlier indices stay valid
        off = path.tips[k] + lift * path.axes[k]
        up = off.copy()
        up[2] = max(rapid_z, off[2])
        above = path.tips[k].copy()
        above[2] = up[2]
        air = np.array([off, up, above])
        kinds = np.array([MoveKind.RETRACT, MoveKind.RETRACT, MoveKind.RAPID, MoveKind.PLUNGE], dtype=path.kinds.dtype)
        for name, value in out.items():
            if value is None:
                continue
            if name == "tips":
                block = np.vstack([air, path.tips[k : k + 1]])
            elif name == "kinds":
                block = kinds
            elif name == "axes":
                block = np.repeat(path.axes[k : k + 1], 4, axis=0)
            else:  # air points carry no CC data; the copy of k carries k's
                blank = np.full((3,) + value.shape[1:], -1 if name == "cells" else np.nan, dtype=value.dtype)
                block = np.concatenate([blank, value[k : k + 1]])
                if name == "points":
                    block[:3] = air
            out[name] = np.insert(value, k + 1, block, axis=0)
    return Toolpath(info=dict(path.info), **out)


def continuous_columns(kin) -> tuple[list[int], FloatArray]:
    """Joint columns of the machine's continuous rotary axes and how far each may wind (deg)."""
    letters = list(getattr(kin, "letters", ()))
    cols, reach = [], []
    for r in kin.machine.rotary:
        if r.limits_deg is None and r.letter in letters:
            cols.append(3 + letters.index(r.letter))
            reach.append(360.0 * float(getattr(r, "turns", np.inf)))
    return cols, np.array(reach, dtype=float)


def check_turns(joints: FloatArray, kin) -> None:
    """Raise :class:`~csfc_core.contracts.errors.InputError` naming the first point where a continuous
    axis of ``joints`` (unwound at the rapids, as the kinematics solves them) is more than the
    machine's turns from its start."""
    from csfc_core.contracts.errors import InputError

    cols, reach = continuous_columns(kin)
    letters = list(getattr(kin, "letters", ()))
    for col, most in zip(cols, reach.tolist()):
        c = joints[:, col]
        far = np.flatnonzero(np.abs(c - c[0]) > most + 1e-6)
        if far.size:
            k, letter = int(far[0]), letters[col - 3]
            raise InputError(
                f"point {k}: {letter} = {c[k]:.3f} deg winds more than {most / 360.0:g} turn(s) from its start "
                f"{c[0]:.3f} deg on machine {kin.machine.name} (the path turns the tool axis around the "
                f"{letter} axis; the machine file's turns of the {letter} axis allow more)",
                field="machine",
            )


def unwind_at_cuts(
    path: Toolpath, joints: FloatArray, kin, *, rapid_z: float, lift: float
) -> tuple[Toolpath, NDArray[np.intp], dict[str, Any]]:
    """Cut ``path`` where its ``joints`` (solved without a limit on the turns) would wind a
    continuous axis past the machine's turns: the path, the indices of its new entry points (the
    plunges after the cuts) and a report (``unwind_retracts``, the first cut points)."""
    cols, reach = continuous_columns(kin)
    report: dict[str, Any] = {"unwind_retracts": 0}
    if not cols or not np.isfinite(reach).any():
        return path, np.empty(0, np.intp), report
    cuts = windup_cuts(joints[:, cols], path.kinds, reach)
    report["unwind_retracts"] = len(cuts)
    if cuts:
        report["unwind_at_points"] = cuts[:20]
    entries = np.asarray(cuts, dtype=np.intp) + 4 * np.arange(1, len(cuts) + 1)  # the plunges' new rows
    return cut_for_unwinding(path, cuts, rapid_z, lift), entries, report


def rapid_plane(path: Toolpath, clearance: float) -> float:
    """z of the path's rapid plane: its highest air point, or ``clearance`` above its highest tip."""
    air = np.isin(path.kinds, (MoveKind.RAPID, MoveKind.RETRACT))
    z = path.tips[:, 2]
    return float(z[air].max()) if air.any() else float(z.max() + clearance)

