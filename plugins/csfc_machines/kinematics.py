"""Vectorised inverse and forward kinematics of five-axis machines with two rotary axes.

Every chain here is one instance of the same structure (docs/algorithms.md#tool-axis-of-a-two-rotary-chain):
a *primary* rotary axis (the one whose angle is undefined when the tool axis
lies along it, e.g. C of a trunnion table) and a *tilt* axis. With the tool
fixed along the machine Z axis (table–table) or turned by a head axis, the
unit tool axis in part coordinates is

.. math::  K = R_{n_1}(\\varepsilon_1\\theta_1)\\,R_{n_2}(\\varepsilon_2\\theta_2)\\,e_z ,

``n_1`` the primary axis direction, ``n_2`` the tilt axis direction and
``ε = -sense`` for a table axis (the table turns the part, so the tool turns
the other way relative to it) and ``ε = +sense`` for a head axis.

Table–table chains follow LinuxCNC's trt parametrisation: the primary (inner)
axis passes through the pivot ``p = (x_r, y_r, z_r)``, the tilt (outer) axis
through ``p + d`` with ``d = (dx, dy, dz)``:

.. math::  J = R_o\\big(R_i (P - p) - d\\big) + d + p .

With ``sense = +1`` this is exactly LinuxCNC's ``xyzac-trt`` / ``xyzbc-trt``
inverse with the tool-length term ``d_t = 0``: csfc's joints are the machine
positions of the tool *tip* (G43 active, tool along machine Z), so the tool
length does not enter a table–table chain. Head–table chains (tilting head
``h``, rotary table ``t`` through ``p``, head pivot at distance ``L`` above the
tip) use ``J = R_t (P - p) + p + L (t - e_z)`` with ``t = R_h e_z``.

Inverse kinematics picks, for a whole path at once, among the solutions:

* the two branches (tilt mirrored, primary ``+π``): between consecutive poses
  the branch changes exactly when that moves the rotary axes less (a
  vectorised local test, see :meth:`RotaryKinematics._choose_branches`), so
  a tool axis sweeping through or near the singular pose tilts through zero
  instead of spinning the primary axis; each run between changes may take
  the other branch when the tilt limits require it (tried before an error);
* the singular pose (tool axis along the primary axis): the primary angle is
  held at its previous value, so there is no spin;
* unwinding: the primary and tilt angles are unwrapped along the path
  (``c + 2πk`` nearest the previous point) and shifted as a whole by ``2πk``
  into the axis limits. A path that cannot fit raises
  :class:`~csfc_core.contracts.errors.InputError` naming the point and the limit.

Angles are radians inside; joints at the interface are ``(X, Y, Z, R1, R2)``
in mm and degrees, ``R1, R2`` the rotary letters in alphabetical order.

Examples
--------
>>> from csfc_core.contracts.model import Machine, RotaryAxis
>>> m = Machine("demo", "xyzac-trt", (RotaryAxis("A", "X", "table", (-90.0, 90.0)),
...             RotaryAxis("C", "Z", "table", None)), {})
>>> kin = XyzacTrt(m)
>>> tips = np.array([[10.0, 0.0, 5.0]]); axes = np.array([[0.0, 0.6, 0.8]])
>>> joints = kin.inverse(tips, axes)
>>> np.round(joints, 4).tolist()
[[10.0, -3.0, 4.0, 36.8699, 0.0]]
>>> t, k = kin.forward(joints)
>>> bool(np.allclose(t, tips) and np.allclose(k, axes))
True
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import Kinematics
from csfc_core.contracts.model import Machine, RotaryAxis
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}
#: RS274: A, B, C turn about lines parallel to X, Y, Z. A file saying otherwise is rejected.
LETTER_AXIS = {"A": "X", "B": "Y", "C": "Z"}
TWO_PI = 2.0 * math.pi

#: |component of the tool axis across the primary axis| below which the primary
#: angle is undefined (held at its previous value). Holding a wrong angle there
#: moves the axis by at most twice this (radians): far below any tolerance.
SINGULAR_TOL = 1e-10

#: Slack on the rotary limits (radians) so a pose exactly at a limit is reachable
#: despite rounding in the angle recovery.
LIMIT_SLACK = 1e-9


def rotate(v: FloatArray, axis: int, theta: FloatArray) -> FloatArray:
    """Rotate vectors ``v`` (..., 3) by ``theta`` (...) about coordinate ``axis`` (right hand).

    Examples
    --------
    >>> np.round(rotate(np.array([1.0, 0.0, 0.0]), 2, np.array(np.pi / 2)), 12).tolist()
    [0.0, 1.0, 0.0]
    """
    i, j = (axis + 1) % 3, (axis + 2) % 3
    c, s = np.cos(theta), np.sin(theta)
    out = np.array(v, dtype=float, copy=True)
    out[..., i] = c * v[..., i] - s * v[..., j]
    out[..., j] = s * v[..., i] + c * v[..., j]
    return out


def wrap(angle: FloatArray) -> FloatArray:
    """Angles reduced to (-π, π]."""
    return np.pi - np.mod(np.pi - angle, TWO_PI)


def _fmt_limits(limits: tuple[float, float]) -> str:
    return f"[{limits[0]:g}, {limits[1]:g}] deg"


class RotaryKinematics(Kinematics):
    """Shared machinery of the two-rotary chains; subclasses fix the structure.

    Subclasses set :attr:`chain`, the primary and tilt letters, which of them
    sits in a head, and implement :meth:`_joints_xyz` / :meth:`_tips_from`.
    """

    chain: ClassVar[str]
    primary: ClassVar[str]  #: letter of the axis that is undefined at the singular pose
    tilt: ClassVar[str]  #: letter of the tilting axis
    head_axes: ClassVar[frozenset[str]] = frozenset()
    offset_keys: ClassVar[tuple[str, ...]] = ()

    def __init__(self, machine: Machine):
        super().__init__(machine)
        by_letter = {r.letter: r for r in machine.rotary}
        if set(by_letter) != {self.primary, self.tilt} or len(machine.rotary) != 2:
            letters = ", ".join(r.letter for r in machine.rotary)
            raise InputError(
                f"chain {self.chain} needs rotary axes {self.primary} and {self.tilt}, got {letters or 'none'}",
                source=machine.name,
                field="rotary",
            )
        for r in machine.rotary:
            if LETTER_AXIS[r.letter] != r.about:
                raise InputError(f"{r.letter} turns about {LETTER_AXIS[r.letter]} in RS274, not {r.about}", source=machine.name, field="rotary")
        #: Rotary letters in joint order (alphabetical, as in a G-code block).
        self.letters: tuple[str, str] = tuple(sorted(by_letter))  # type: ignore[assignment]
        self._col = {letter: 3 + k for k, letter in enumerate(self.letters)}
        self._axes = {k: by_letter[k] for k in by_letter}
        self._n1 = AXIS_INDEX[by_letter[self.primary].about]
        self._n2 = AXIS_INDEX[by_letter[self.tilt].about]
        if self._n2 == 2:
            raise InputError("the tilt axis must not turn about Z", source=machine.name, field="rotary")
        self._eps = {k: self._epsilon(by_letter[k]) for k in by_letter}
        self.pivot = np.asarray(machine.pivot_mm, dtype=float)
        off = machine.offsets_mm
        self.d = np.array([off.get("dx", 0.0), off.get("dy", 0.0), off.get("dz", 0.0)])
        self.tool_length = float(off.get("tool_length", 0.0))
        # Tilt solution: n1 . R_{n2}(phi2) e_z = alpha cos(phi2) + beta sin(phi2); with n1 and n2 two
        # different coordinate axes and n2 horizontal, (alpha, beta) is a unit vector.
        e_z = np.array([0.0, 0.0, 1.0])
        n1, n2 = np.eye(3)[self._n1], np.eye(3)[self._n2]
        self._tilt_base = math.atan2(float(n1 @ np.cross(n2, e_z)), float(n1 @ e_z))

    def _epsilon(self, axis: RotaryAxis) -> float:
        sense = float(getattr(axis, "sense", 1))
        return sense if axis.letter in self.head_axes else -sense

    # ------------------------------------------------------------ helpers
    def limits_rad(self, letter: str) -> tuple[float, float] | None:
        lim = self._axes[letter].limits_deg
        return None if lim is None else (math.radians(lim[0]), math.radians(lim[1]))

    def orientation(self, theta1: FloatArray, theta2: FloatArray) -> FloatArray:
        """Unit tool axes in part coordinates for primary/tilt angles (radians)."""
        shape = np.broadcast(theta1, theta2).shape
        e_z = np.zeros(shape + (3,))
        e_z[..., 2] = 1.0
        v = rotate(e_z, self._n2, self._eps[self.tilt] * theta2)
        return rotate(v, self._n1, self._eps[self.primary] * theta1)

    def _split(self, joints: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        J = np.asarray(joints, dtype=float)
        if J.shape[-1] != 5:
            raise ValueError(f"joints must have 5 columns, got shape {J.shape}")
        t1 = np.radians(J[..., self._col[self.primary]])
        t2 = np.radians(J[..., self._col[self.tilt]])
        return J[..., :3], t1, t2

    def _assemble(self, xyz: FloatArray, theta1: FloatArray, theta2: FloatArray) -> FloatArray:
        J = np.empty(xyz.shape[:-1] + (5,))
        J[..., :3] = xyz
        J[..., self._col[self.primary]] = np.degrees(theta1)
        J[..., self._col[self.tilt]] = np.degrees(theta2)
        return J

    # ------------------------------------------------------------ forward
    def forward(self, joints: FloatArray) -> tuple[FloatArray, FloatArray]:
        xyz, t1, t2 = self._split(joints)
        return self._tips_from(xyz, t1, t2), self.orientation(t1, t2)

    # ------------------------------------------------------------ inverse
    def singular_direction(self) -> FloatArray:
        """The primary rotary axis in part coordinates: a tool axis along it leaves the primary angle
        undefined (C of a trunnion or a head-table machine: +Z; A of the A-B table: +X)."""
        return np.eye(3)[self._n1]

    def inverse(
        self, tips: FloatArray, axes: FloatArray, previous: FloatArray | None = None, breaks: NDArray | None = None
    ) -> FloatArray:
        tips = np.atleast_2d(np.asarray(tips, dtype=float))
        K = np.atleast_2d(np.asarray(axes, dtype=float))
        if tips.shape != K.shape or tips.shape[-1] != 3:
            raise ValueError(f"tips and axes must both be (N, 3), got {tips.shape} and {K.shape}")
        norm = np.linalg.norm(K, axis=1)
        bad = np.flatnonzero(~np.isfinite(norm) | (norm < 0.5) | ~np.isfinite(tips).all(axis=1))
        if bad.size:
            raise InputError(f"point {bad[0]}: tool tip or axis is not finite or not a unit vector", field="toolpath")
        K = K / norm[:, None]
        prev = None
        if previous is not None:
            p = np.asarray(previous, dtype=float)
            prev = (math.radians(p[self._col[self.primary]]), math.radians(p[self._col[self.tilt]]))
        theta1, theta2 = self.solve_angles(K, prev, breaks)
        J = self._assemble(self._joints_xyz(tips, theta1, theta2), theta1, theta2)
        self._check_travel(J)
        return J

    def solve_angles(
        self, K: FloatArray, previous: tuple[float, float] | None = None, breaks: NDArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Primary and tilt angles (radians) for unit axes ``K`` (N, 3) along a path; a continuous
        axis is unwound towards its start at the points ``breaks`` (air moves)."""
        n = len(K)
        if n == 0:
            return np.empty(0), np.empty(0)
        i, j = (self._n1 + 1) % 3, (self._n1 + 2) % 3
        kappa = K[:, self._n1]
        rho = np.hypot(K[:, i], K[:, j])
        singular = rho < SINGULAR_TOL
        delta = np.arctan2(rho, kappa)  # arccos(kappa), accurate near 0 and π
        eps1, eps2 = self._eps[self.primary], self._eps[self.tilt]
        # Branch 0: phi2 = base + delta; branch 1 mirrors it (base - delta) and turns phi1 by π.
        phi2 = self._tilt_base + delta
        e_z = np.zeros((n, 3))
        e_z[:, 2] = 1.0
        v = rotate(e_z, self._n2, phi2)
        phi1 = np.arctan2(v[:, i] * K[:, j] - v[:, j] * K[:, i], v[:, i] * K[:, i] + v[:, j] * K[:, j])
        theta1 = wrap(phi1 / eps1)
        theta1 = self._hold_singular(theta1, singular, None if previous is None else previous[0])
        theta2 = wrap(phi2 / eps2)
        mirror = 2.0 * self._tilt_base / eps2  # branch-1 tilt = mirror - branch-0 tilt
        both1 = np.stack([theta1, wrap(theta1 + np.pi)])
        both2 = np.stack([theta2, wrap(mirror - theta2)])
        branch = self._choose_branches(both1, both2, mirror, previous)
        rows = np.arange(n)
        t1 = self._unwind(both1[branch, rows], self.primary, None if previous is None else previous[0], breaks)
        t2 = self._unwind(both2[branch, rows], self.tilt, None if previous is None else previous[1], breaks)
        return t1, t2

    @staticmethod
    def _hold_singular(theta1: FloatArray, singular: FloatArray, previous: float | None) -> FloatArray:
        """Give singular poses (primary angle undefined) the last defined primary angle."""
        if not singular.any():
            return theta1
        n = len(theta1)
        valid = ~singular
        if not valid.any():
            return np.full(n, previous if previous is not None else 0.0)
        idx = np.maximum.accumulate(np.where(valid, np.arange(n), -1))
        first = int(np.flatnonzero(valid)[0])
        lead = previous if previous is not None else theta1[first]
        return np.where(idx >= 0, theta1[np.maximum(idx, 0)], lead)

    def _choose_branches(
        self, theta1: FloatArray, theta2: FloatArray, mirror: float, previous: tuple[float, float] | None
    ) -> NDArray[np.intp]:
        """Branch index (0 or 1) per point.

        Because branch 1 mirrors branch 0, the joint motion between two
        consecutive poses costs the same on either branch if both poses stay
        on one branch, and the same if they change branch: whether to change
        is a local decision, and the branch sequence is its running parity.
        That gives the least total rotary motion (no C spin when the axis
        passes through or near the singular pose). The runs between changes
        then get absolute branches, each the continuous one unless the tilt
        limits force the other (the other branch is tried before an error).
        """
        n = theta1.shape[1]
        t1, t2 = theta1[0], theta2[0]
        stay = np.abs(wrap(np.diff(t1))) + np.abs(wrap(np.diff(t2)))
        change = np.abs(wrap(t1[1:] + np.pi - t1[:-1])) + np.abs(wrap(mirror - t2[1:] - t2[:-1]))
        flips = np.flatnonzero(change < stay - 1e-12) + 1
        lim = self.limits_rad(self.tilt)
        if lim is None:
            ok = np.ones((2, n), bool)
            centre = 0.0
        else:
            span = lim[1] - lim[0]
            ok = np.mod(theta2 - lim[0] + LIMIT_SLACK, TWO_PI) <= span + 2 * LIMIT_SLACK
            centre = 0.5 * (lim[0] + lim[1])
        starts = np.concatenate([[0], flips])
        ends = np.concatenate([flips, [n]])
        bad_counts = np.add.reduceat((~ok).astype(np.int64), starts, axis=1)
        if previous is not None:
            cost = np.abs(wrap(theta1[:, 0] - previous[0])) + np.abs(wrap(theta2[:, 0] - previous[1]))
        else:  # nearest the middle of the tilt range over the first run; a tie goes to positive tilts
            first = theta2[:, : ends[0]]
            cost = np.abs(first - centre).mean(axis=1) + np.where(first.mean(axis=1) < 0, 1e-9, 0.0)
        order = [int(np.argmin(cost)), int(np.argmax(cost))] if cost[0] != cost[1] else [0, 1]
        branch = np.empty(n, dtype=np.intp)
        chosen = order[0]
        for r, (s, e) in enumerate(zip(starts.tolist(), ends.tolist())):
            if r > 0:
                order = [1 - chosen, chosen]  # continuity across a change, else stay
            feasible = [b for b in order if bad_counts[b, r] == 0]
            if not feasible:
                b = order[0]
                k = s + int(np.flatnonzero(~ok[b, s:e])[0])
                other = s + int(np.flatnonzero(~ok[1 - b, s:e])[0])
                self._limit_error(
                    k, self.tilt, theta2[b, k],
                    f"; on the other branch {self.tilt} = {math.degrees(theta2[1 - b, other]):.3f} deg at point {other}",
                )
            chosen = feasible[0]
            branch[s:e] = chosen
        return branch

    def _unwind(self, theta: FloatArray, letter: str, previous: float | None, breaks: NDArray | None = None) -> FloatArray:
        """Unwrap along the path, start nearest ``previous`` and fit the limits by a 2πk shift; a
        continuous axis is unwound at ``breaks`` and must stay within its turns of the start."""
        steps = wrap(np.diff(theta))
        start = theta[0]
        if previous is not None:
            start = previous + wrap(start - previous)
        out = start + np.concatenate([[0.0], np.cumsum(steps)])
        lim = self.limits_rad(letter)
        if lim is None:
            return self._unwound(out, letter, breaks)
        lo, hi = lim[0] - LIMIT_SLACK, lim[1] + LIMIT_SLACK
        k_min = math.ceil((lo - out.min()) / TWO_PI)
        k_max = math.floor((hi - out.max()) / TWO_PI)
        if k_min <= k_max:
            k = min(max(0, k_min), k_max)
            return out + k * TWO_PI
        # No shift fits: report the first point outside for the shift that keeps the start inside.
        k = math.ceil((lo - out[0]) / TWO_PI)
        shifted = out + k * TWO_PI
        first = int(np.flatnonzero((shifted < lo) | (shifted > hi))[0])
        span = math.degrees(out.max() - out.min())
        self._limit_error(first, letter, shifted[first], f"; the path turns {letter} through {span:.1f} deg")
        raise AssertionError("unreachable")  # pragma: no cover

    def _unwound(self, out: FloatArray, letter: str, breaks: NDArray | None) -> FloatArray:
        """A continuous axis: each piece after an air move shifted by whole turns to start nearest the
        path's start angle, then checked to stay within ``turns`` turns of it."""
        if breaks is not None and len(breaks):
            b = np.asarray(breaks, dtype=np.intp)
            b = b[(b > 0) & (b < len(out))]
            piece = np.zeros(len(out), dtype=np.intp)
            piece[b] = 1
            piece = np.cumsum(piece)
            firsts = np.concatenate([[0], b])
            shift = -TWO_PI * np.round((out[firsts] - out[0]) / TWO_PI)
            out = out + shift[piece]
        turns = float(getattr(self._axes[letter], "turns", math.inf))  # a plain RotaryAxis: unlimited
        reach = turns * TWO_PI + LIMIT_SLACK
        far = np.flatnonzero(np.abs(out - out[0]) > reach)
        if far.size:
            k = int(far[0])
            raise InputError(
                f"point {k}: {letter} = {math.degrees(out[k]):.3f} deg winds more than {turns:g} turn(s) from its "
                f"start {math.degrees(out[0]):.3f} deg on machine {self.machine.name} (the path turns the tool "
                f"axis around the {letter} axis; the machine file's turns of the {letter} axis allow more)",
                field="machine",
            )
        return out

    def _limit_error(self, point: int, letter: str, value: float, extra: str = "") -> None:
        limits = self._axes[letter].limits_deg
        raise InputError(
            f"point {point}: {letter} = {math.degrees(value):.3f} deg is outside the {letter}-axis limits "
            f"{_fmt_limits(limits)} of machine {self.machine.name}{extra}",
            field="machine",
        )

    def _check_travel(self, J: FloatArray) -> None:
        for col, name in enumerate("XYZ"):
            lim = self.machine.linear_limits_mm.get(name)
            if lim is None or len(J) == 0:
                continue
            out = np.flatnonzero((J[:, col] < lim[0] - 1e-9) | (J[:, col] > lim[1] + 1e-9))
            if out.size:
                k = int(out[0])
                raise InputError(
                    f"point {k}: {name} = {J[k, col]:.3f} mm is outside the {name} travel "
                    f"[{lim[0]:g}, {lim[1]:g}] mm of machine {self.machine.name}",
                    field="machine",
                )

    # ------------------------------------------------------------ chain-specific
    def _joints_xyz(self, tips: FloatArray, theta1: FloatArray, theta2: FloatArray) -> FloatArray:
        raise NotImplementedError

    def _tips_from(self, xyz: FloatArray, theta1: FloatArray, theta2: FloatArray) -> FloatArray:
        raise NotImplementedError

    def info(self) -> dict:
        """JSON description of the configured machine (for reports)."""
        m = self.machine
        return {
            "name": m.name,
            "chain": self.chain,
            "tcp": m.tcp,
            "rotary": {r.letter: {"about": r.about, "carrier": r.carrier, "limits_deg": r.limits_deg} for r in m.rotary},
            "pivot_mm": list(m.pivot_mm),
            "offsets_mm": dict(m.offsets_mm),
        }


class TableTable(RotaryKinematics):
    """Two rotary tables: the primary (inner) one carries the part, the tilt (outer) one carries it.

    ``J = R_o(R_i (P - p) - d) + d + p``: the inner axis through the pivot
    ``p``, the outer one through ``p + d`` (LinuxCNC trt parameters).
    """

    offset_keys = ("dx", "dy", "dz")

    def _table(self, letter: str, v: FloatArray, theta: FloatArray, inverse: bool = False) -> FloatArray:
        axis = AXIS_INDEX[self._axes[letter].about]
        sense = float(getattr(self._axes[letter], "sense", 1))
        return rotate(v, axis, (-sense if inverse else sense) * theta)

    def _joints_xyz(self, tips, theta1, theta2):
        q = self._table(self.primary, tips - self.pivot, theta1) - self.d
        return self._table(self.tilt, q, theta2) + self.d + self.pivot

    def _tips_from(self, xyz, theta1, theta2):
        q = self._table(self.tilt, xyz - self.pivot - self.d, theta2, inverse=True) + self.d
        return self._table(self.primary, q, theta1, inverse=True) + self.pivot


class HeadTable(RotaryKinematics):
    """A tilting head (tilt axis) and a rotary table (primary axis) through the pivot.

    ``J = R_t (P - p) + p + L (t - e_z)`` with ``t = R_h e_z`` the tool
    direction in the machine frame and ``L = pivot_length + tool_length`` the
    distance from the head pivot to the tool tip; at tilt 0 the joints are the
    tip position. (docs/algorithms.md#head-table-chain.)
    """

    offset_keys = ("pivot_length",)

    @property
    def lever(self) -> float:
        return float(self.machine.offsets_mm.get("pivot_length", 0.0)) + self.tool_length

    def _tool_direction(self, theta2: FloatArray) -> FloatArray:
        e_z = np.zeros(np.shape(theta2) + (3,))
        e_z[..., 2] = 1.0
        return rotate(e_z, self._n2, self._eps[self.tilt] * theta2)

    def _joints_xyz(self, tips, theta1, theta2):
        sense = float(getattr(self._axes[self.primary], "sense", 1))
        turned = rotate(tips - self.pivot, self._n1, sense * theta1)
        t = self._tool_direction(theta2)
        t[..., 2] -= 1.0
        return turned + self.pivot + self.lever * t

    def _tips_from(self, xyz, theta1, theta2):
        sense = float(getattr(self._axes[self.primary], "sense", 1))
        t = self._tool_direction(theta2)
        t[..., 2] -= 1.0
        return rotate(xyz - self.pivot - self.lever * t, self._n1, -sense * theta1) + self.pivot


class XyzacTrt(TableTable):
    """LinuxCNC ``xyzac-trt``: a tilting A table (about X) carrying a C rotary (about Z)."""

    chain = "xyzac-trt"
    primary, tilt = "C", "A"


class XyzbcTrt(TableTable):
    """LinuxCNC ``xyzbc-trt``: a tilting B table (about Y) carrying a C rotary (about Z)."""

    chain = "xyzbc-trt"
    primary, tilt = "C", "B"


class XyzabTrt(TableTable):
    """Table–table A–B: a B rotary (about Y) carrying an A rotary (about X) with the part.

    This is the chain assumed for the MAHO 600E (docs/algorithms.md#the-maho-600e-chain): the
    machine's chain is not published; the model follows LinuxCNC's Maho 600C
    (``maho600gui``: B table on the main table, angle plate, A rotary with
    the workpiece). ``sense = -1`` on both axes with ``p' = p + d, d' = -d``
    gives LinuxCNC's ``xyzab-tdr`` convention. The primary axis is A: its
    singular pose is a horizontal tool along X.
    """

    chain = "xyzab-trt"
    primary, tilt = "A", "B"


class HeadTableBC(HeadTable):
    """Head–table: a B head (about Y) tilts the spindle, a C table (about Z) turns the part."""

    chain = "head-table-bc"
    primary, tilt = "C", "B"
    head_axes = frozenset({"B"})


#: chain name -> kinematics class.
CHAINS: dict[str, type[RotaryKinematics]] = {c.chain: c for c in (XyzacTrt, XyzbcTrt, XyzabTrt, HeadTableBC)}


def kinematics_for(machine: Machine) -> RotaryKinematics:
    """The kinematics of ``machine`` (its ``chain`` names the class)."""
    try:
        cls = CHAINS[machine.chain]
    except KeyError:
        raise InputError(
            f"unknown kinematic chain {machine.chain!r} (known: {', '.join(CHAINS)})", source=machine.name, field="chain"
        ) from None
    return cls(machine)
