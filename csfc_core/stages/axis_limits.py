"""Axis limits of a machine: the time of a move when no axis may exceed its speed.

A machine file declares, per axis, the largest speed (mm/min for X, Y, Z,
deg/min for the rotary axes) and acceleration (mm/s^2, deg/s^2). A
controller moving the joints linearly between two blocks runs every axis at
a constant speed ``|Δq_i| / t`` over the block's time ``t``, so the block is
within the limits exactly when

.. math::  t \\ge t_\\text{axes} = \\max_i |Δq_i| / v_i .

The postprocessors and the machining-time estimate both take the time of a
move as ``max(t_feed, t_axes)``: the programmed feed when every axis can
follow it, else the *limiting axis* decides (the tip then moves slower than
the feed). Along the move the path acceleration ``s''`` moves axis ``i`` at
``|Δq_i| / L * s''``, so ``s'' <= min_i a_i L / |Δq_i|``
(:func:`path_acceleration`).

Examples
--------
>>> import numpy as np
>>> v = np.array([20000.0, 20000.0, 15000.0, 5400.0, 9000.0])
>>> d = np.array([[10.0, 0, 0, 0, 0], [1.0, 0, 0, 0, 90.0]])   # 10 mm of X; 1 mm of X with 90 deg of C
>>> minutes, axis = limited_minutes(d, np.array([0.01, 0.001]), v)
>>> minutes.round(5).tolist(), axis.tolist()                  # the feed decides; C decides
([0.01, 0.01], [-1, 4])
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.model import Machine

FloatArray = NDArray[np.float64]

#: Joint order of every joint array: X, Y, Z, then the rotary letters in alphabetical order.
LINEAR = ("X", "Y", "Z")


def joint_letters(machine: Machine) -> tuple[str, ...]:
    """``("X", "Y", "Z", R1, R2)``: the machine's joints in the order of joint arrays."""
    return (*LINEAR, *sorted(r.letter for r in machine.rotary))


def axis_rates(machine: Machine | None, letters: Sequence[str] | None = None) -> tuple[FloatArray, FloatArray]:
    """Largest speed (per minute) and acceleration (per s^2) of each joint; ``inf`` where not limited.

    Examples
    --------
    >>> from csfc_core.contracts.model import Machine, RotaryAxis
    >>> m = Machine("m", "xyzac-trt", (RotaryAxis("A", "X", "table", None), RotaryAxis("C", "Z", "table", None)),
    ...             {}, velocity={"X": 1000.0, "C": 3600.0})
    >>> axis_rates(m)[0].tolist()
    [1000.0, inf, inf, inf, 3600.0]
    """
    if machine is None:
        n = len(letters) if letters is not None else 5
        return np.full(n, np.inf), np.full(n, np.inf)
    names = tuple(letters) if letters is not None else joint_letters(machine)
    velocity = np.array([float(machine.velocity.get(a, np.inf)) for a in names])
    acceleration = np.array([float(machine.acceleration.get(a, np.inf)) for a in names])
    return velocity, acceleration


def axis_minutes(deltas: FloatArray, velocity: FloatArray) -> tuple[FloatArray, NDArray[np.intp]]:
    """Shortest time (min) of each move within the speed limits, and the limiting axis (column)."""
    d = np.abs(np.atleast_2d(np.asarray(deltas, dtype=float)))
    with np.errstate(invalid="ignore"):
        per_axis = np.where(np.isfinite(velocity), d / velocity, 0.0)
    if per_axis.shape[1] == 0:
        return np.zeros(len(d)), np.full(len(d), -1, dtype=np.intp)
    return per_axis.max(axis=1), per_axis.argmax(axis=1)


def limited_minutes(deltas: FloatArray, nominal: FloatArray, velocity: FloatArray) -> tuple[FloatArray, NDArray[np.intp]]:
    """Time (min) of each move: the nominal (feed) time, or longer where an axis would be too fast.

    Parameters
    ----------
    deltas : (N, k) array
        Joint steps of the moves (mm and degrees).
    nominal : (N,) array
        Minutes at the programmed feed (NaN: no feed, e.g. a rapid: the axes decide).
    velocity : (k,) array
        Largest axis speeds per minute (``inf``: not limited).

    Returns
    -------
    minutes : (N,) array
    limiting : (N,) int array
        The column of the axis that set the time, or -1 where the feed did.
    """
    t_axes, column = axis_minutes(deltas, velocity)
    nominal = np.asarray(nominal, dtype=float)
    feed_wins = np.isfinite(nominal) & (nominal >= t_axes)
    minutes = np.where(feed_wins, nominal, t_axes)
    return minutes, np.where(feed_wins, -1, column).astype(np.intp)


def path_acceleration(deltas: FloatArray, lengths: FloatArray, acceleration: FloatArray) -> FloatArray:
    """Largest tip acceleration (mm/s^2) along each move that keeps every axis within its limit.

    Axis ``i`` moves ``|Δq_i| / L`` per mm of the tip, so ``s'' <= min_i a_i L / |Δq_i|``
    (``inf`` when no limited axis moves).
    """
    d = np.abs(np.atleast_2d(np.asarray(deltas, dtype=float)))
    L = np.asarray(lengths, dtype=float)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        per_axis = np.where((d > 0) & np.isfinite(acceleration), acceleration * L / d, np.inf)
    return per_axis.min(axis=1) if per_axis.shape[1] else np.full(len(d), np.inf)


def check_travel(joints: FloatArray, machine: Machine, what: str, *, rows: Sequence[str] | None = None) -> None:
    """InputError naming the first row of ``joints`` outside the machine's linear travel."""
    J = np.atleast_2d(np.asarray(joints, dtype=float))
    for col, name in enumerate(LINEAR):
        lim = machine.linear_limits_mm.get(name)
        if lim is None or len(J) == 0:
            continue
        out = np.flatnonzero((J[:, col] < lim[0] - 1e-9) | (J[:, col] > lim[1] + 1e-9))
        if out.size:
            k = int(out[0])
            where = rows[k] if rows is not None else f"row {k}"
            raise InputError(
                f"{what} {where}: {name} = {J[k, col]:.3f} mm is outside the {name} travel "
                f"[{lim[0]:g}, {lim[1]:g}] mm of machine {machine.name}",
                field="machine",
            )


def rotary_motion(joints: FloatArray, minutes: FloatArray, machine: Machine) -> dict[str, dict[str, float]]:
    """Per rotary axis: largest speed (deg/min), total travel (deg) and the range turned (deg).

    ``minutes`` are the times of the moves ``k -> k + 1`` (NaN moves are left out of the speed).
    """
    out = {}
    letters = joint_letters(machine)[3:]
    for col, letter in enumerate(letters, start=3):
        q = np.asarray(joints, dtype=float)[:, col]
        step = np.abs(np.diff(q))
        with np.errstate(divide="ignore", invalid="ignore"):
            speed = np.where(np.asarray(minutes) > 0, step / minutes, 0.0)
        speed = speed[np.isfinite(speed)]
        out[letter] = {
            "max_speed_deg_min": float(speed.max(initial=0.0)),
            "limit_deg_min": float(machine.velocity.get(letter, math.inf)),
            "travel_deg": float(step.sum()),
            "range_deg": float(q.max() - q.min()) if len(q) else 0.0,
        }
    return out


def path_minutes(tips: FloatArray, joints: FloatArray, kinds: NDArray[np.integer], post: dict, machine: Machine) -> FloatArray:
    """Minutes of each move ``k -> k + 1`` of a CL path as the posts time it: the feed of its kind
    (``[post] feed``, ``plunge_feed``; ``rotary_feed`` for a move that only turns), or longer where
    an axis would exceed its speed; a rapid takes its slowest axis' time at full speed."""
    from csfc_core.contracts.model import MoveKind

    kinds = np.asarray(kinds)[1:]
    feed = np.where(kinds == MoveKind.FEED, float(post["feed"]), float(post["plunge_feed"]))
    feed = np.where(kinds == MoveKind.RAPID, np.nan, feed)
    length = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    steps = np.diff(np.asarray(joints, dtype=float), axis=0)
    turn = np.linalg.norm(steps[:, 3:], axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        nominal = np.where(length > 1e-9, length / feed, turn / float(post["rotary_feed"]))
    return limited_minutes(steps, nominal, axis_rates(machine)[0])[0]
