"""Machining-time estimate of a CL path: feed limits, acceleration and slow-down at corners.

The tool tip moves along the polyline of CL points. Each segment ``k`` (from
point ``k`` to ``k + 1``) has a speed limit set by the kind of the move that
arrives at ``k + 1``: the cutting feed ``F`` (``[post] feed``) for FEED, the
plunge feed for PLUNGE and RETRACT, the rapid rate (``[post] rapid_feed``)
for RAPID. Where the tool axis turns, the limit is lowered further so that
the axis turns no faster than ``[post] rotary_feed`` (the angle between the
tool axes is a lower bound on the joints' motion; a segment that only turns
the axis takes ``angle / rotary_feed`` with the tip at rest).

The speed along the path follows the usual look-ahead planner of CNC
controllers (grbl, LinuxCNC's trajectory planner):

* at every junction the speed is at most ``sqrt(a * r)``, the centripetal
  limit on the arc of radius ``r = delta sin(phi/2) / (1 - sin(phi/2))``
  that blends the two segments while staying within the corner tolerance
  ``delta`` (``[post] corner_tolerance``) of the corner, ``phi`` being the
  angle between the segments (180 degrees: straight on, no limit; 0: a
  reversal, full stop). This is grbl's "junction deviation".
* the path starts and ends at rest;
* between junctions the speed changes at most at the acceleration ``a``
  (``[post] acceleration``): ``v1^2 <= v0^2 + 2 a L``.

The largest speed profile under these limits is found by one forward and one
backward pass, each a cumulative minimum (vectorised): in squared speeds
``w_i = v_i^2`` and distances ``D_i = sum_{k<i} 2 a L_k``, the forward pass
``w_i = min(c_i, w_{i-1} + 2 a L_{i-1})`` is ``D_i + cummin(c - D)_i``, and
the backward pass is the same from the end. Each segment is then run with a
trapezoidal (or triangular) velocity profile between its junction speeds:

    t = (V - v0)/a + (V - v1)/a + (L - (2V^2 - v0^2 - v1^2)/(2a)) / V   if the cruise speed V is reached,
    t = (2 vp - v0 - v1)/a,  vp = sqrt(a L + (v0^2 + v1^2)/2)          otherwise.

With the machine known (from the kinematics stage on), its axis limits
apply as in the posts (:mod:`csfc_core.stages.axis_limits`): a move's cruise
speed is at most ``L / max_i(|Δq_i| / v_i)`` and its acceleration at most
``min_i a_i L / |Δq_i|`` (``[post] acceleration`` stays as the path limit on
top, like LinuxCNC's ``[TRAJ]`` limits over its joints').

A straight line of length ``L`` from rest to rest thus takes ``L/F + F/a``
(when ``L >= F^2/a``). Jerk limits, the controller's own look-ahead depth
and its interpolation cycle are not modelled, so real machines are somewhat
slower on dense paths; the estimate is meant for comparing paths.

Examples
--------
>>> import numpy as np
>>> model = FeedModel(feed=600.0, plunge_feed=300.0, rapid_feed=6000.0, acceleration=100.0)
>>> line = np.array([[0.0, 0, 0], [100.0, 0, 0]])
>>> round(estimate(line, np.array([0, 2]), model)["total_s"], 6)   # 100/10 + 10/100
10.1
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.job import section_default
from csfc_core.contracts.model import Machine, MoveKind, Toolpath
from csfc_core.stages.axis_limits import axis_minutes, axis_rates, path_acceleration

FloatArray = NDArray[np.float64]

#: Defaults of the ``[post]`` keys this model reads, taken from the job schema (declared there only).
DEFAULT_ACCELERATION = section_default("post", "acceleration")  # mm/s^2
DEFAULT_RAPID_FEED = section_default("post", "rapid_feed")  # mm/min
DEFAULT_CORNER_TOLERANCE = section_default("post", "corner_tolerance")  # mm
DEFAULT_ROTARY_FEED = section_default("post", "rotary_feed")  # deg/min

_EPS_LENGTH = 1e-9  # mm: shorter segments are points (the tip does not move)
_EPS_ANGLE = 1e-9  # rad


@dataclass(frozen=True)
class FeedModel:
    """Speed limits of the machine. Feeds in mm/min, acceleration in mm/s^2.

    ``corner_tolerance`` (mm) is the largest distance the blended path may
    keep from a corner; 0 means an exact stop at every corner that is not
    straight on. ``rotary_feed`` (deg/min) bounds the turning rate of the
    tool axis; ``None`` ignores it.
    """

    feed: float
    plunge_feed: float
    rapid_feed: float = DEFAULT_RAPID_FEED
    acceleration: float = DEFAULT_ACCELERATION
    corner_tolerance: float = DEFAULT_CORNER_TOLERANCE
    rotary_feed: float | None = DEFAULT_ROTARY_FEED

    def __post_init__(self) -> None:
        for name in ("feed", "plunge_feed", "rapid_feed", "acceleration"):
            if not getattr(self, name) > 0:
                raise ValueError(f"FeedModel.{name} must be > 0, got {getattr(self, name)!r}")
        if not self.corner_tolerance >= 0:
            raise ValueError(f"FeedModel.corner_tolerance must be >= 0, got {self.corner_tolerance!r}")
        if self.rotary_feed is not None and not self.rotary_feed > 0:
            raise ValueError(f"FeedModel.rotary_feed must be > 0, got {self.rotary_feed!r}")

    @classmethod
    def from_post(cls, post: Mapping[str, Any]) -> "FeedModel":
        """The model of a job's validated ``[post]`` section (missing keys: the defaults)."""

        def get(key: str, default: float | None) -> float | None:
            value = post.get(key)
            return default if value is None else float(value)

        return cls(
            feed=float(post["feed"]),
            plunge_feed=float(post["plunge_feed"]),
            rapid_feed=get("rapid_feed", DEFAULT_RAPID_FEED),  # type: ignore[arg-type]
            acceleration=get("acceleration", DEFAULT_ACCELERATION),  # type: ignore[arg-type]
            corner_tolerance=get("corner_tolerance", DEFAULT_CORNER_TOLERANCE),  # type: ignore[arg-type]
            rotary_feed=get("rotary_feed", DEFAULT_ROTARY_FEED),
        )

    def speed_of_kind(self, kinds: NDArray[np.integer]) -> FloatArray:
        """Largest tip speed (mm/s) of moves of each :class:`MoveKind`."""
        kinds = np.asarray(kinds)
        speed = np.full(kinds.shape, self.plunge_feed / 60.0)
        speed[kinds == MoveKind.FEED] = self.feed / 60.0
        speed[kinds == MoveKind.RAPID] = self.rapid_feed / 60.0
        return speed


def junction_speed(d_in: FloatArray, d_out: FloatArray, acceleration: float, corner_tolerance: float) -> FloatArray:
    """Largest speed (mm/s) through the corner between unit directions ``d_in`` and ``d_out``.

    ``sqrt(a r)`` on the blending arc of radius ``r = delta s / (1 - s)``,
    ``s = sin(phi / 2) = sqrt((1 + d_in . d_out) / 2)``; infinite straight on.

    Examples
    --------
    >>> import numpy as np
    >>> x, y = np.array([[1.0, 0, 0]]), np.array([[0.0, 1, 0]])
    >>> r = 0.01 * np.sqrt(0.5) / (1 - np.sqrt(0.5))
    >>> bool(np.isclose(junction_speed(x, y, 500.0, 0.01)[0], np.sqrt(500 * r)))
    True
    >>> float(junction_speed(x, -x, 500.0, 0.01)[0]), float(junction_speed(x, x, 500.0, 0.01)[0])
    (0.0, inf)
    """
    cos_turn = np.clip(np.einsum("ij,ij->i", d_in, d_out), -1.0, 1.0)
    s = np.sqrt((1.0 + cos_turn) / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = corner_tolerance * s / (1.0 - s)
        v = np.sqrt(acceleration * radius)
    v = np.where(s >= 1.0 - 1e-12, np.inf, v)
    return np.where(np.isnan(v), 0.0, v)


def plan_speeds(lengths: FloatArray, limits: FloatArray, acceleration: float) -> FloatArray:
    """Largest junction speeds ``v_0 .. v_n`` with ``v <= limits`` and ``|dv^2| <= 2 a L``.

    ``lengths`` are the ``n`` segment lengths, ``limits`` the ``n + 1``
    junction limits (give 0 at the ends to start and stop at rest).

    Examples
    --------
    >>> import numpy as np
    >>> plan_speeds(np.array([1.0, 1.0]), np.array([0.0, np.inf, 0.0]), 2.0)  # triangle: peak sqrt(2 a L)
    array([0., 2., 0.])
    """
    d = 2.0 * acceleration * np.asarray(lengths, float)
    c = np.square(np.asarray(limits, float))
    D = np.concatenate([[0.0], np.cumsum(d)])
    w = D + np.minimum.accumulate(c - D)  # forward: w_i = min(c_i, w_{i-1} + d_{i-1})
    E = D[-1] - D  # distance to the end
    w = E + np.minimum.accumulate((w - E)[::-1])[::-1]  # backward: w_i = min(w_i, w_{i+1} + d_i)
    return np.sqrt(np.maximum(w, 0.0))


def segment_times(lengths: FloatArray, v0: FloatArray, v1: FloatArray, cruise: FloatArray, acceleration: float) -> FloatArray:
    """Time of each segment with a trapezoidal profile from ``v0`` to ``v1``, top speed ``cruise``.

    Examples
    --------
    >>> import numpy as np
    >>> segment_times(np.array([100.0]), np.array([0.0]), np.array([0.0]), np.array([10.0]), 100.0)
    array([10.1])
    """
    L, v0, v1, V = (np.asarray(x, float) for x in (lengths, v0, v1, cruise))
    a = acceleration
    peak = np.sqrt(a * L + (v0 * v0 + v1 * v1) / 2.0)
    reached = peak >= V
    with np.errstate(divide="ignore", invalid="ignore"):
        cruise_len = L - (2.0 * V * V - v0 * v0 - v1 * v1) / (2.0 * a)
        trapezoid = (2.0 * V - v0 - v1) / a + cruise_len / V
    triangle = (2.0 * peak - v0 - v1) / a
    return np.where(reached, trapezoid, triangle)


def _moves(
    tips: FloatArray, kinds: NDArray[np.integer], axes: FloatArray | None, model: FeedModel, joints: FloatArray | None = None
) -> tuple[FloatArray, FloatArray, NDArray[np.integer], FloatArray, FloatArray | None]:
    """(length, vector, kind, axis turn in rad, joint steps) of each move that moves the tip or turns the axis."""
    P = np.asarray(tips, float)
    kinds = np.asarray(kinds)
    keep = np.all(np.isfinite(P), axis=1)
    if axes is not None:
        A = np.asarray(axes, float)
        keep &= np.all(np.isfinite(A), axis=1)
    P, kinds = P[keep], kinds[keep]
    steps = None if joints is None else np.diff(np.asarray(joints, float)[keep], axis=0)
    seg = np.diff(P, axis=0)
    L = np.linalg.norm(seg, axis=1)
    seg_kind = kinds[1:]
    turn = np.zeros_like(L)
    if axes is not None and model.rotary_feed is not None:
        A = A[keep]
        A = A / np.linalg.norm(A, axis=1, keepdims=True)
        turn = np.arccos(np.clip(np.einsum("ij,ij->i", A[:-1], A[1:]), -1.0, 1.0))
    # Duplicate points carry no motion and no direction: drop them.
    moving = (L > _EPS_LENGTH) | (turn > _EPS_ANGLE)
    if steps is not None:  # a rotary axis may turn while the tool axis does not (at the singular pose)
        moving |= np.abs(steps[:, 3:]).max(axis=1, initial=0.0) > np.degrees(_EPS_ANGLE)
    return L[moving], seg[moving], seg_kind[moving], turn[moving], None if steps is None else steps[moving]


def _axis_limited(
    L: FloatArray, steps: FloatArray, cruise: FloatArray, rotate_only: NDArray[np.bool_], rotation_s: FloatArray,
    model: FeedModel, machine: Machine,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Cruise speeds, rotation seconds and path accelerations (per move) within the machine's axis
    limits (:mod:`csfc_core.stages.axis_limits`): no axis faster than its speed, none accelerating
    faster than its acceleration."""
    velocity, acceleration = axis_rates(machine)
    t_axes = axis_minutes(steps, velocity)[0] * 60.0  # s
    with np.errstate(divide="ignore", invalid="ignore"):
        cruise = np.where(t_axes > 0, np.minimum(cruise, L / t_axes), cruise)
    rotation_s = np.where(rotate_only, np.maximum(rotation_s, t_axes), rotation_s)
    accel = np.minimum(model.acceleration, path_acceleration(steps, L, acceleration))
    return cruise, rotation_s, accel


def _cruise_speeds(
    L: FloatArray, turn: FloatArray, seg_kind: NDArray[np.integer], model: FeedModel
) -> tuple[FloatArray, NDArray[np.bool_], FloatArray]:
    """(cruise speed, rotate-only flag, rotation seconds) per move: the feed of its kind, lowered
    where the axis would turn faster than the rotary feed; moves that only turn take turn / rate."""
    cruise = model.speed_of_kind(seg_kind)
    rotate_only = np.zeros(L.shape, bool)
    rotation_s = np.zeros_like(L)
    if model.rotary_feed is not None:
        omega = np.radians(model.rotary_feed) / 60.0  # rad/s
        rotate_only = L <= _EPS_LENGTH
        rotation_s[rotate_only] = turn[rotate_only] / omega
        with np.errstate(divide="ignore"):
            cruise = np.minimum(cruise, np.where(turn > 0, L * omega / np.maximum(turn, 1e-300), np.inf))
    return np.where(rotate_only, 0.0, cruise), rotate_only, rotation_s


def estimate(
    tips: FloatArray,
    kinds: NDArray[np.integer],
    model: FeedModel,
    axes: FloatArray | None = None,
    joints: FloatArray | None = None,
    machine: Machine | None = None,
) -> dict[str, Any]:
    """Estimated time (s) to run a CL path, total and by kind of move.

    Parameters
    ----------
    tips : (n, 3) array
        Tool-tip positions (mm); rows with non-finite values are skipped.
    kinds : (n,) array of MoveKind
        Kind of the move arriving at each point.
    model : FeedModel
        Speed and acceleration limits.
    axes : (n, 3) array, optional
        Unit tool axes; with ``model.rotary_feed`` they bound the speed where the axis turns.
    joints : (n, 5) array, optional
        The machine joints of every point (mm, degrees); with ``machine``, no axis moves faster
        than its speed nor accelerates faster than its acceleration (the limits the posts use).
    machine : Machine, optional
        The machine whose ``velocity`` and ``acceleration`` limit the axes.

    Returns
    -------
    dict
        ``total_s``; ``cutting_s``, ``linking_s`` (plunge and retract) and
        ``rapid_s`` by kind of move; ``nominal_s`` (every move at its full
        feed, no acceleration); ``mean_cutting_feed_mm_min``; and the model's
        parameters.
    """
    L, seg, seg_kind, turn, steps = _moves(tips, kinds, axes, model, None if machine is None else joints)
    cruise, rotate_only, rotation_s = _cruise_speeds(L, turn, seg_kind, model)
    accel = np.full(len(L), model.acceleration)
    if steps is not None:
        cruise, rotation_s, accel = _axis_limited(L, steps, cruise, rotate_only, rotation_s, model, machine)
        cruise = np.where(rotate_only, 0.0, cruise)

    limits = np.zeros(len(L) + 1)
    if len(L):
        direction = np.divide(seg, L[:, None], out=np.zeros_like(seg), where=L[:, None] > 0)
        corner_accel = np.minimum(accel[:-1], accel[1:])
        corner = junction_speed(direction[:-1], direction[1:], corner_accel, model.corner_tolerance)
        limits[1:-1] = np.minimum(np.minimum(cruise[:-1], cruise[1:]), corner)
    v = plan_speeds(L, limits, accel)
    t = np.where(rotate_only, rotation_s, 0.0)
    move = ~rotate_only
    t[move] = segment_times(L[move], v[:-1][move], v[1:][move], cruise[move], accel[move])

    def by(kind_set: tuple[MoveKind, ...]) -> float:
        return float(t[np.isin(seg_kind, [int(k) for k in kind_set])].sum())

    cutting_s = by((MoveKind.FEED,))
    cutting_len = float(L[seg_kind == MoveKind.FEED].sum())
    nominal = np.divide(L, model.speed_of_kind(seg_kind))
    return {
        "total_s": float(t.sum()),
        "cutting_s": cutting_s,
        "linking_s": by((MoveKind.PLUNGE, MoveKind.RETRACT)),
        "rapid_s": by((MoveKind.RAPID,)),
        "nominal_s": float(nominal.sum() + rotation_s.sum()),
        "mean_cutting_feed_mm_min": 60.0 * cutting_len / cutting_s if cutting_s > 0 else 0.0,
        "feed_mm_min": model.feed,
        "acceleration_mm_s2": model.acceleration,
        "corner_tolerance_mm": model.corner_tolerance,
        "rapid_feed_mm_min": model.rapid_feed,
    }


def machining_time(
    path: Toolpath, post: Mapping[str, Any], joints: FloatArray | None = None, machine: Machine | None = None
) -> dict[str, Any]:
    """:func:`estimate` for a tool path (its CL tips, else its CC points) and a job's ``[post]``;
    with the machine's joints, within its axis limits."""
    tips = path.tips if path.tips is not None else path.points
    out = estimate(tips, path.kinds, FeedModel.from_post(post), axes=path.axes, joints=joints, machine=machine)
    out["axis_limits"] = "machine" if machine is not None and joints is not None else "none (no machine yet)"
    return out
