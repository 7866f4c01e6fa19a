"""Near the singular direction: hold the primary rotary axis instead of spinning it.

When the tool axis ``K`` is close to the machine's singular direction ``n``
(the primary rotary axis, e.g. C of an A/C trunnion: part +Z), the primary
angle is the azimuth of ``K`` about ``n``; a path passing near ``n`` swings
that azimuth - and the axis - by up to 180 degrees over a short distance,
though the tool axis itself hardly turns. Within the cone of half-angle
``cone`` around ``n`` this stage replaces the azimuth by a smooth one:

* each run of consecutive poses inside the cone is bounded by the last pose
  before it and the first pose after it (exact poses, outside the cone);
  a run does not reach across an air move (``pieces``: the path's stretches
  between rapids): the tool is in the air there and the axis turns at the
  rapid, not while the tool retracts or plunges along a constant axis;
* the *line* ``u`` of the tilt (a direction perpendicular to ``n``, taken
  modulo 180 degrees, so the tool may tilt through zero to the other side)
  turns linearly with the tip's arc length from the entry line to the exit
  line, by at most 90 degrees; a run at an end of a piece holds its one line,
  and a piece wholly inside the cone the line of the pose before it;
* the tool axis becomes ``K' = (K·n) n + (K·u) u``, normalised: the tilt of
  ``K`` projected on that line.

The tip stays where the CL path puts it (the joints are solved for ``K'``
with the same tip), the primary axis then turns at most 90 degrees per
crossing of the cone and no faster than the tip moves along it, and the
tool axis moves by at most the angle of ``K`` from ``n`` (``< cone``). The
changed axes are written back to the CL path, so the verifier judges the
orientation the machine really has.

Examples
--------
>>> import numpy as np
>>> t = np.radians(np.array([150.0, 60.0, 0.0, -60.0, 30.0]))            # azimuths: a near-vertical swing
>>> K = np.column_stack([0.3 * np.cos(t), 0.3 * np.sin(t), np.ones(5)])
>>> K[1:4, :2] *= 0.02                                                   # the middle three inside 1 deg
>>> K /= np.linalg.norm(K, axis=1)[:, None]
>>> tips = np.column_stack([np.arange(5.0), np.zeros(5), np.zeros(5)])
>>> new, held = hold_near_singular(tips, K, np.array([0.0, 0, 1]), np.radians(1.0))
>>> held.tolist(), bool(np.allclose(new[[0, 4]], K[[0, 4]]))
([False, True, True, True, False], True)
>>> bool(np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", new, K), -1, 1))).max() < 1.0)
True
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

TWO_PI = 2.0 * np.pi


def _frame(n: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors completing ``n`` to a right-handed frame."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def pieces_of(n: int, breaks: NDArray | None) -> NDArray[np.intp]:
    """Piece index per pose of an ``n``-pose path cut before each of ``breaks`` (the points a rapid
    reaches, :func:`~csfc_core.contracts.model.air_breaks`); all zeros without breaks.

    >>> pieces_of(6, np.array([2, 4])).tolist()
    [0, 0, 1, 1, 2, 2]
    """
    piece = np.zeros(n, dtype=np.intp)
    if breaks is not None and len(breaks):
        b = np.asarray(breaks, dtype=np.intp)
        piece[b[(b > 0) & (b < n)]] = 1
    return np.cumsum(piece)


def cone_runs(
    axes: FloatArray, direction: FloatArray, cone: float, breaks: NDArray | None = None
) -> tuple[NDArray[np.bool_], NDArray[np.intp], NDArray[np.intp]]:
    """Poses inside the cone, and per pose the last pose outside at or before it (-1: none) and the
    first outside at or after it (``len``: none), both within the pose's piece of the path (cut
    before each of ``breaks``, :func:`pieces_of`): the bounds of its run."""
    K = np.asarray(axes, dtype=float)
    n = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    along = K @ n
    inside = (along > 0) & (np.arccos(np.clip(along, -1.0, 1.0)) < cone) if cone > 0 else np.zeros(len(K), bool)
    idx = np.arange(len(K))
    entry = np.maximum.accumulate(np.where(~inside, idx, -1))
    exit_ = np.minimum.accumulate(np.where(~inside, idx, len(K))[::-1])[::-1]
    piece = pieces_of(len(K), breaks)
    # A bound in another piece is no bound: the run ends (or starts) with its piece.
    entry = np.where((entry >= 0) & (piece[np.maximum(entry, 0)] == piece), entry, -1)
    exit_ = np.where((exit_ < len(K)) & (piece[np.minimum(exit_, len(K) - 1)] == piece), exit_, len(K))
    return inside, entry, exit_


def hold_near_singular(
    tips: FloatArray, axes: FloatArray, direction: FloatArray, cone: float, half_turns: NDArray | None = None,
    breaks: NDArray | None = None,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Tool axes with the azimuth about ``direction`` smoothed inside the cone (radians); the mask of
    the poses changed. ``cone <= 0`` or no pose inside: the axes unchanged.

    ``breaks`` (the points a rapid reaches) cut the runs: a run inside the cone across a retract,
    rapid and plunge would turn its line, and the primary axis, along the air moves' length
    while the tool retracts along a constant axis, where the axis is not unwound (that happens
    at the rapid); each piece's part of the run holds its own line instead.

    ``half_turns`` (per pose, the same within a run) adds that many half turns to the line's turn
    across a run: the tool still tilts through zero, but the primary axis turns further, e.g. to
    unwind towards its start (:func:`unwinding_half_turns`).
    """
    K = np.asarray(axes, dtype=float)
    n = np.asarray(direction, dtype=float)
    n = n / np.linalg.norm(n)
    along = K @ n
    inside, entry, exit_ = cone_runs(K, n, cone, breaks)
    if not inside.any():
        return K.copy(), inside
    e1, e2 = _frame(n)
    psi = np.arctan2(K @ e2, K @ e1)  # azimuth of the tilt (undefined at the singular pose itself)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(tips, axis=0), axis=1) + 1e-9)])
    has_in, has_out = entry >= 0, exit_ < len(K)
    psi_in = np.where(has_in, psi[np.maximum(entry, 0)], psi[np.minimum(exit_, len(K) - 1)])
    psi_out = np.where(has_out, psi[np.minimum(exit_, len(K) - 1)], psi_in)
    # Lines, not directions: the exit line within +-90 deg of the entry line.
    turn = np.mod(psi_out - psi_in + np.pi / 2, np.pi) - np.pi / 2
    both = has_in & has_out
    if half_turns is not None:
        turn = turn + np.pi * np.where(both, half_turns, 0)
    a_in = arc[np.maximum(entry, 0)]
    a_out = arc[np.minimum(exit_, len(K) - 1)]
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(both & (a_out > a_in), (arc - a_in) / (a_out - a_in), 0.0)  # a pose outside: its own line
    line = psi_in + turn * np.clip(s, 0.0, 1.0)
    line = _carry_unbounded(line, has_in | has_out, psi[0])
    u = np.cos(line)[:, None] * e1 + np.sin(line)[:, None] * e2
    new = along[:, None] * n + np.einsum("ij,ij->i", K, u)[:, None] * u
    new /= np.linalg.norm(new, axis=1)[:, None]
    out = K.copy()
    out[inside] = new[inside]
    return out, inside


def _carry_unbounded(line: FloatArray, bounded: NDArray[np.bool_], first: float) -> FloatArray:
    """Lines of the poses in runs without a bound (a piece, or the whole path, inside the cone): the
    line of the last bounded pose before them, else of the first one after them, else ``first``."""
    if bounded.all():
        return line
    if not bounded.any():
        return np.full(len(line), first)
    idx = np.arange(len(line))
    before = np.maximum.accumulate(np.where(bounded, idx, -1))
    after = int(np.flatnonzero(bounded)[0])
    return np.where(bounded, line, line[np.where(before >= 0, before, after)])


def unwinding_half_turns(
    primary: FloatArray, entry: NDArray[np.intp], exit_: NDArray[np.intp], inside: NDArray[np.bool_],
    sense: float, *, most: int = 2, breaks: NDArray | None = None,
) -> NDArray[np.int64]:
    """Half turns to add to each run of the cone so that the primary angle (radians, along the path,
    from the joints solved without them) leaves every run as near its start value as it can.

    Inside the cone the axis may turn by any number of half turns at the cost of turning there
    (the tool tilts through zero): runs are taken in path order and a run whose end would be more
    than a quarter turn from the start chooses ``k`` in ``[-most, most]`` bringing it nearest (the
    others keep ``k = 0``: no turn more than needed), the earlier choices carried on. ``sense``
    is ``d(primary) / d(line azimuth)`` (+1 or -1). At each of ``breaks`` (the points a rapid
    reaches) the kinematics unwinds the axis by whole turns to start nearest its start angle
    (:meth:`~csfc_machines.kinematics.RotaryKinematics.solve_angles`): the turns carried on are
    reduced there the same way, so the choices after it see the angle the machine will have.

    Examples
    --------
    A run ends near +pi (a half turn back), a rapid reaches the point 5 at -3 rad and a second run
    ends there. After the first half turn back the axis is at -3 - pi at 5, unwound by a whole turn
    to 0.14: the second run needs no turn (without the unwinding it would seem to need a whole one).

    >>> c = np.array([0.0, 3.0, 3.0, 3.0, 3.0, -3.0, -3.0, -3.0])
    >>> inside = np.array([False, True, False, False, False, False, True, False])
    >>> entry = np.array([0, 0, 2, 3, 4, 5, 5, 7]); exit_ = np.array([0, 2, 2, 3, 4, 5, 7, 7])
    >>> unwinding_half_turns(c, entry, exit_, inside, 1.0, breaks=np.array([5])).tolist()
    [0, -1, 0, 0, 0, 0, 0, 0]
    >>> unwinding_half_turns(c, entry, exit_, inside, 1.0).tolist()
    [0, -1, 0, 0, 0, 0, 2, 0]
    """
    out = np.zeros(len(primary), dtype=np.int64)
    runs = np.flatnonzero(inside & (entry >= 0) & (exit_ < len(primary)))
    if not len(runs):
        return out
    starts = runs[np.r_[True, np.diff(runs) > 1]]
    air = np.zeros(0, dtype=np.intp) if breaks is None else np.sort(np.asarray(breaks, dtype=np.intp))
    home, offset, done = float(primary[0]), 0.0, 0
    for s in starts.tolist():
        for b in air[(air > done) & (air <= s)].tolist():  # unwound in the air before this run
            offset -= TWO_PI * round((float(primary[b]) + offset - home) / TWO_PI)
        done = s
        after = float(primary[exit_[s]]) + offset
        if abs(after - home) <= np.pi / 2:
            continue
        k = np.arange(-most, most + 1)
        best = int(k[np.argmin(np.abs(after + sense * np.pi * k - home))])
        out[s : exit_[s]] = best
        offset += sense * np.pi * best
    return out
