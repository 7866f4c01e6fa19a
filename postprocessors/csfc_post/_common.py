"""What every postprocessor shares: the CL poses, the process data, feeds and number formatting.

Number formatting is vectorised: a column of values is rounded once with
numpy and formatted with one ``str.format`` per value, and words whose text
equals the previous block's are left out (modal coordinates). Rounding goes
through ``np.round(x, d) + 0.0`` so ``-0.0000`` never appears.

Feed rates (:func:`move_minutes`): a cutting move of tip length ``L`` at feed
``f`` takes ``L / f`` minutes; a move that only turns the rotary axes (``L =
0``) takes ``|Δθ| / rotary_feed`` (the Euclidean norm of the rotary steps in
degrees). Then the machine's axis limits decide (:mod:`csfc_core.stages.axis_limits`):
a move takes at least ``max_i |Δq_i| / v_i``, the limiting axis setting the time
where the feed would drive an axis past its speed. Inverse-time programs write
``F = 1 / time``; units-per-minute programs write ``F = |Δ programmed XYZ| /
time`` (so the *tip* moves at ``f`` even when joint coordinates are
programmed), or ``|Δθ| / time`` in deg/min when the programmed XYZ do not
move, as RS274 defines it. F is rounded *down*, so no written move is faster
than planned.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import Kinematics, PostRequest
from csfc_core.contracts.job import section_default
from csfc_core.contracts.model import MoveKind, air_breaks
from csfc_core.stages.axis_limits import axis_rates, check_travel, limited_minutes

FloatArray = NDArray[np.float64]

#: Decimals of lengths (mm) in every program.
LENGTH_DECIMALS = 4
#: Decimals of rotary angles (degrees). 4 decimals (the usual controller resolution, 1e-4 deg) leave
#: up to 1.2e-6 rad of tool-axis error from two rounded angles; LinuxCNC programs carry 5.
ANGLE_DECIMALS = 4
#: Decimals of unit tool-axis components (CLDATA, Sinumerik orientation vectors).
VECTOR_DECIMALS = 7
#: Time (minutes) of a feed block that moves no axis at all as written (a repeated pose): 60 ms.
#: Every other move takes the time its feed or its limiting axis sets.
IDLE_MOVE_TIME = 1e-3
#: Moves shorter than this (mm) count as pure rotary moves.
ZERO_LENGTH = 1e-9


# ------------------------------------------------------------------ poses
@dataclass
class Poses:
    """The CL path of a request, checked, with joints when a kinematics is known."""

    tips: FloatArray
    axes: FloatArray
    kinds: NDArray[np.int8]
    kinematics: Kinematics | None
    joints: FloatArray | None

    @property
    def letters(self) -> tuple[str, str]:
        return tuple(getattr(self.kinematics, "letters", ("A", "C")))  # type: ignore[return-value]

    @property
    def tcp(self) -> bool:
        return bool(self.kinematics is not None and self.kinematics.machine.tcp)

    def __len__(self) -> int:
        return len(self.tips)


def poses_of(request: PostRequest, *, need_kinematics: bool) -> Poses:
    """Check the request's CL path and solve the inverse kinematics.

    Raises InputError when the path has no orientation, a non-finite pose or
    a pose the machine cannot reach (rotary limits, travel); the message
    names the point.
    """
    path = request.toolpath
    if path.tips is None or path.axes is None:
        raise InputError("the tool path has no tool tips and axes: run the orientation stage first", field="toolpath")
    tips = np.asarray(path.tips, dtype=float)
    axes = np.asarray(path.axes, dtype=float)
    kinds = np.asarray(path.kinds, dtype=np.int8)
    if len(tips) == 0:
        raise InputError("the tool path is empty", field="toolpath")
    norms = np.linalg.norm(axes, axis=1)
    bad = np.flatnonzero(~np.isfinite(tips).all(axis=1) | ~np.isfinite(norms) | (abs(norms - 1.0) > 1e-6))
    if bad.size:
        raise InputError(f"point {bad[0]}: tool tip not finite or tool axis not a unit vector", field="toolpath")
    axes = axes / norms[:, None]
    kin = request.kinematics
    if kin is None and need_kinematics:
        kin = _default_kinematics()
    joints = kin.inverse(tips, axes, breaks=air_breaks(kinds)) if kin is not None else None
    return Poses(tips, axes, kinds, kin, joints)


def _default_kinematics():
    """The job file's default machine, built through the registry (a post imports no machine plugin)."""
    from csfc_core.contracts.registry import default_registry

    return default_registry().load("machine", section_default("machine", "model"))().build({})


def post_value(request: PostRequest, key: str) -> Any:
    """A [post] value, or the job schema's default when the key is absent or None."""
    value = request.post.get(key)
    return section_default("post", key) if value is None else value


def feeds_of(kinds: NDArray[np.int8], request: PostRequest) -> FloatArray:
    """Feed (mm/min) of the move arriving at each point; NaN for rapids."""
    feed = float(post_value(request, "feed"))
    plunge = float(post_value(request, "plunge_feed"))
    out = np.where(kinds == MoveKind.FEED, feed, plunge).astype(float)
    out[kinds == MoveKind.RAPID] = np.nan
    return out


# ------------------------------------------------------------- formatting
def rounded(values: FloatArray, decimals: int) -> FloatArray:
    """Values rounded to ``decimals`` with negative zeros removed."""
    return np.round(np.asarray(values, dtype=float), decimals) + 0.0


def format_column(values: FloatArray, decimals: int, prefix: str = "", signed: bool = False) -> list[str]:
    """``prefix`` + each value with ``decimals`` decimals (``+`` sign when ``signed``).

    Examples
    --------
    >>> format_column(np.array([1.0, -0.00001, 2.5]), 4, "X")
    ['X1.0000', 'X0.0000', 'X2.5000']
    >>> format_column(np.array([3.0, -1.0]), 1, "Y", signed=True)
    ['Y+3.0', 'Y-1.0']
    """
    spec = f"{prefix.replace('{', '{{').replace('}', '}}')}{{:{'+' if signed else ''}.{decimals}f}}"
    return list(map(spec.format, rounded(values, decimals).tolist()))


def join_blocks(columns: Sequence[Sequence[str]]) -> list[str]:
    """Join word columns (each word with a leading space, or empty) into blocks."""
    return [line[1:] for line in map("".join, zip(*columns))]


def comment_text(text: str) -> str:
    """Text safe inside any program comment: printable ASCII, no brackets or semicolons."""
    text = re.sub(r"[()\[\];$\r\n\t]", " ", str(text))
    text = text.encode("ascii", "replace").decode("ascii")
    return re.sub(r"\s+", " ", text).strip()


def lines_bytes(lines: Iterable[str]) -> bytes:
    """The program text: one block per line, ``\\n`` line ends, ASCII."""
    return ("\n".join(lines) + "\n").encode("ascii")


def cutter_summary(request: PostRequest) -> str:
    c = request.cutter
    return f"{c.kind} cutter D{c.diameter:.4f} R{c.corner_radius:.4f} L{c.length:.4f}"


def tool_and_spindle(request: PostRequest) -> tuple[int, str]:
    """The tool number and the spindle speed as the programs write them."""
    tool = int(post_value(request, "tool_number"))
    return tool, trim_number(float(post_value(request, "spindle")))


def machine_summary(poses: Poses, mode: str) -> str:
    """``machine NAME, chain CHAIN: MODE`` for a program's header comment."""
    machine = poses.kinematics.machine
    return f"machine {comment_text(machine.name)}, chain {comment_text(machine.chain)}: {mode}"


def quantized(values: FloatArray, decimals: int) -> NDArray[np.int64]:
    """The integers ``values * 10**decimals`` are rounded to: equal exactly when the texts are."""
    return np.rint(np.asarray(values, dtype=float) * 10.0**decimals).astype(np.int64)


def changed_mask(keys: Sequence) -> NDArray[np.bool_]:
    """True where a key differs from the previous block's (always for the first block)."""
    arr = np.asarray(keys)
    out = np.ones(len(arr), bool)
    if len(arr) > 1:
        out[1:] = arr[1:] != arr[:-1]
    return out


def word_column(values: FloatArray, decimals: int, prefix: str, mask: NDArray[np.bool_], *, signed: bool = False) -> list[str]:
    """``" " + prefix + value`` where ``mask``, else ``""``; only the written values are formatted."""
    out = np.full(len(values), "", dtype=object)
    idx = np.flatnonzero(mask)
    out[idx] = format_column(np.asarray(values)[idx], decimals, " " + prefix, signed)
    return out.tolist()


def words(texts: Sequence[str], mask: NDArray[np.bool_]) -> list[str]:
    """Each word with a leading space where ``mask``, else ``""``."""
    return [(" " + t) if m else "" for t, m in zip(texts, mask.tolist())]


@dataclass
class CoordinateWords:
    """Coordinate words of a block table, written only where their text changes (modal)."""

    values: FloatArray
    prefixes: Sequence[str]
    decimals: int
    signed: bool
    changed: list[NDArray[np.bool_]]

    @classmethod
    def build(
        cls, values: FloatArray, prefixes: Sequence[str], decimals: int, *, signed: bool = False, together: bool = False
    ) -> "CoordinateWords":
        changed = [changed_mask(quantized(values[:, c], decimals)) for c in range(len(prefixes))]
        if together:  # e.g. orientation vectors: unprogrammed components would read as 0
            any_changed = np.logical_or.reduce(changed)
            changed = [any_changed] * len(prefixes)
        return cls(values, prefixes, decimals, signed, changed)

    def any_changed(self) -> NDArray[np.bool_]:
        return np.logical_or.reduce(self.changed)

    def force(self, rows: NDArray[np.bool_]) -> None:
        """Write the first word in ``rows`` (blocks that would otherwise carry no motion)."""
        self.changed[0] = self.changed[0] | rows

    def columns(self) -> list[list[str]]:
        return [
            word_column(self.values[:, c], self.decimals, p, m, signed=self.signed)
            for c, (p, m) in enumerate(zip(self.prefixes, self.changed))
        ]


@dataclass
class BlockTable:
    """Programmed rows of a program: the start above pose 0, every CL pose, the final retract.

    ``coords`` are the programmed X, Y, Z in mm (joint positions, or tips in
    part coordinates under TCP), ``angles`` the rotary joints (deg),
    ``joints`` the machine joints of every row (None without a machine),
    ``tips``/``axes`` the tool pose of every row in part coordinates,
    ``rapid`` per row, ``times`` the minutes of the move arriving at each row
    (NaN for rapids and the first row), ``limiting`` the joint column whose
    speed limit set that time (-1: the programmed feed did), ``safe_z`` the
    clearance height (mm) and ``scale`` the millimetres per program length
    unit (25.4 in inch programs).
    """

    coords: FloatArray
    angles: FloatArray
    joints: FloatArray | None
    tips: FloatArray
    axes: FloatArray
    rapid: NDArray[np.bool_]
    times: FloatArray
    limiting: NDArray[np.intp]
    safe_z: float
    tcp: bool
    scale: float = 1.0
    length_decimals: int = LENGTH_DECIMALS
    angle_decimals: int = ANGLE_DECIMALS

    def written(self) -> tuple[FloatArray, FloatArray]:
        """The programmed lengths (program units) and angles, rounded as the program text has them."""
        return rounded(self.coords / self.scale, self.length_decimals), rounded(self.angles, self.angle_decimals)

    def inverse_time(self, decimals: int) -> FloatArray:
        """G93 F of each row (NaN for rapids), rounded down so no move runs faster than planned."""
        return floor_feed(1.0 / self.times, decimals)

    def per_minute(self, decimals: int) -> FloatArray:
        """G94 F of each row: programmed XYZ length per minute (program units), or deg/min for
        moves whose written XYZ do not change (NaN for rapids), rounded down."""
        xyz, ang = self.written()
        d_xyz = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
        d_rot = np.linalg.norm(np.diff(ang, axis=0), axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(d_xyz > 0, d_xyz, d_rot) / self.times[1:]
        return floor_feed(np.concatenate([[np.nan], f]), decimals)


def floor_feed(values: FloatArray, decimals: int) -> FloatArray:
    """Feeds rounded down to ``decimals`` (a move never runs faster than its time allows), at least
    one unit of the last decimal."""
    q = 10.0**decimals
    with np.errstate(invalid="ignore"):
        return np.maximum(np.floor(np.asarray(values, dtype=float) * q * (1 + 1e-12)) / q, 1.0 / q)


def orientation_arc(axes: FloatArray) -> FloatArray:
    """Accumulated angle (deg) between consecutive unit axes, starting at 0."""
    cos = np.clip(np.einsum("ij,ij->i", axes[1:], axes[:-1]), -1.0, 1.0)
    return np.degrees(np.concatenate([[0.0], np.cumsum(np.arccos(cos))]))


def program_scale(request: PostRequest) -> float:
    """Millimetres per program length unit: 25.4 for ``[post] units = "inch"``, else 1."""
    return 25.4 if post_value(request, "units") == "inch" else 1.0


def clearance(request: PostRequest) -> float:
    """The job's one clearance (mm): ``[path] safe_height``, carried by the request."""
    return float(request.safe_height)


def block_table(poses: Poses, request: PostRequest, *, tcp: bool, angle_decimals: int = ANGLE_DECIMALS) -> BlockTable:
    """Rows to program for ``poses``: part coordinates when ``tcp``, else joint coordinates.

    The first row is the rapid to ``safe_z`` above pose 0 (with pose 0's rotary angles), the last
    the retract to ``safe_z`` above the last pose: the program's own moves, checked against the
    machine's travel like the path.
    """
    safe = clearance(request)
    kin = poses.kinematics
    if poses.joints is not None:
        joints = np.vstack([poses.joints[:1], poses.joints, poses.joints[-1:]])
        safe_z = float((poses.tips if tcp else poses.joints)[:, 2].max()) + safe
        if not tcp:
            joints[[0, -1], 2] = safe_z
        else:  # TCP: the programmed tip rises in part z; the joints follow the kinematics
            for row, pose in ((0, 0), (-1, -1)):
                end = poses.tips[pose].copy()
                end[2] = safe_z
                joints[row] = kin.inverse(end[None], poses.axes[pose][None], previous=poses.joints[pose])[0]
        _check_rows(joints, kin, len(poses))
        angles = joints[:, 3:5]
    else:  # no machine: the turn of the tool axis stands for the rotary motion
        assert tcp, "joint coordinates need a kinematics"
        joints = None
        safe_z = float(poses.tips[:, 2].max()) + safe
        angles = orientation_arc(np.vstack([poses.axes[:1], poses.axes, poses.axes[-1:]]))[:, None]
    axes = np.vstack([poses.axes[:1], poses.axes, poses.axes[-1:]])
    ends = poses.tips[[0, -1]].copy()
    ends[:, 2] = safe_z
    if tcp:
        tips = np.vstack([ends[:1], poses.tips, ends[1:]])
        coords = tips
    else:
        coords = joints[:, :3]
        tips = np.vstack([kin.forward(joints[:1])[0], poses.tips, kin.forward(joints[-1:])[0]])
    kinds = np.concatenate([[MoveKind.RAPID], poses.kinds, [MoveKind.RAPID]]).astype(np.int8)
    scale = program_scale(request)
    length_decimals = LENGTH_DECIMALS if scale == 1.0 else LENGTH_DECIMALS + 1  # 1e-5 inch = 0.25 um
    table = BlockTable(coords, angles, joints, tips, axes, kinds == MoveKind.RAPID, np.empty(0), np.empty(0, np.intp),
                       safe_z, tcp, scale, length_decimals, angle_decimals)
    table.times, table.limiting = move_minutes(table, kinds, request, kin)
    return table


def _check_rows(joints: FloatArray, kin: Kinematics, n: int) -> None:
    """The start and end rows of the program within the machine's travel (the path's were checked)."""
    names = ["start above pose 0", *[f"pose {k}" for k in range(n)], "final retract"]
    check_travel(joints, kin.machine, "program", rows=names)


def move_minutes(
    table: BlockTable, kinds: NDArray[np.int8], request: PostRequest, kin: Kinematics | None
) -> tuple[FloatArray, NDArray[np.intp]]:
    """Minutes of the move arriving at each row: its feed, unless an axis would exceed its speed.

    The nominal time is ``L / feed`` for a tip move of length ``L`` and ``|Δθ| / rotary_feed`` for a
    move that only turns; the axis time ``max_i |Δq_i| / v_i`` uses the steps as written (joint
    programs) or the machine joints (TCP programs). A move with no motion at all gets
    :data:`IDLE_MOVE_TIME`. Rapids (NaN) move at the machine's rapid rates.
    """
    feed = np.concatenate([[np.nan], feeds_of(kinds[1:], request)])
    length = np.concatenate([[0.0], np.linalg.norm(np.diff(table.tips, axis=0), axis=1)])
    turn = np.concatenate([[0.0], np.linalg.norm(np.diff(table.angles, axis=0), axis=1)])
    rotary_feed = float(post_value(request, "rotary_feed"))
    with np.errstate(invalid="ignore", divide="ignore"):
        nominal = np.where(length > ZERO_LENGTH, length / feed, turn / rotary_feed)
    if kin is None:
        deltas, velocity = np.zeros((len(length), 0)), np.zeros(0)
    else:
        if table.tcp:
            steps = np.diff(table.joints, axis=0)
        else:
            xyz, ang = table.written()
            steps = np.diff(np.column_stack([xyz * table.scale, ang]), axis=0)
        deltas = np.vstack([np.zeros((1, 5)), steps])
        velocity = axis_rates(kin.machine)[0]
    minutes, limiting = limited_minutes(deltas, nominal, velocity)
    minutes = np.where(minutes > 0, minutes, IDLE_MOVE_TIME)
    minutes[np.isnan(feed)] = np.nan
    return minutes, limiting


#: Smoothing tolerance (mm) of a request that names none (a job passes its chord tolerance).
DEFAULT_SMOOTHING_TOLERANCE = 0.005
_COOLANT = {"flood": "M8", "mist": "M7"}


def smoothing_tolerance(request: PostRequest) -> float:
    """``[post] smoothing_tolerance`` (mm): how far the controller's blending may leave the path."""
    value = request.post.get("smoothing_tolerance")
    return float(value) if value is not None else DEFAULT_SMOOTHING_TOLERANCE


def coolant_on(request: PostRequest) -> list[str]:
    """``M8`` (flood), ``M7`` (mist) or nothing (``coolant = "off"``)."""
    code = _COOLANT.get(str(post_value(request, "coolant")))
    return [code] if code else []


def coolant_off(request: PostRequest) -> list[str]:
    """``M9`` when the program turned coolant on."""
    return ["M9"] if coolant_on(request) else []


def trim_number(value: float, decimals: int = 3) -> str:
    """A number without trailing zeros: ``12000`` or ``12000.5``."""
    text = f"{value:.{decimals}f}".rstrip("0").rstrip(".")
    return text if text not in ("", "-0") else "0"
