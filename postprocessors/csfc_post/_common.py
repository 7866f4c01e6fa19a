"""What every postprocessor shares: the CL poses, the process data, feeds and number formatting.

Number formatting is vectorised: a column of values is rounded once with
numpy and formatted with one ``str.format`` per value, and words whose text
equals the previous block's are left out (modal coordinates). Rounding goes
through ``np.round(x, d) + 0.0`` so ``-0.0000`` never appears.

Feed rates (:func:`segment_times`): a cutting move of tip length ``L`` at feed
``f`` takes ``L / f`` minutes; a move that only turns the rotary axes (``L =
0``) takes ``|Δθ| / rotary_feed`` (the Euclidean norm of the rotary steps in
degrees). Inverse-time programs write ``F = 1 / time``; units-per-minute
programs write ``F = |Δ programmed XYZ| / time`` (so the *tip* moves at ``f``
even when joint coordinates are programmed), or ``|Δθ| / time`` in deg/min
when the programmed XYZ do not move, as RS274 defines it.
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
from csfc_core.contracts.model import MoveKind

FloatArray = NDArray[np.float64]

#: Decimals of lengths (mm) in every program.
LENGTH_DECIMALS = 4
#: Decimals of rotary angles (degrees). 4 decimals (the usual controller resolution, 1e-4 deg) leave
#: up to 1.2e-6 rad of tool-axis error from two rounded angles; LinuxCNC programs carry 5.
ANGLE_DECIMALS = 4
#: Decimals of unit tool-axis components (CLDATA, Sinumerik orientation vectors).
VECTOR_DECIMALS = 7
#: Shortest time of a feed move (minutes): bounds inverse-time F for zero-length moves.
MIN_MOVE_TIME = 1e-5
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
    joints = kin.inverse(tips, axes) if kin is not None else None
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


def segment_times(tips: FloatArray, angles: FloatArray, feeds: FloatArray, rotary_feed: float) -> FloatArray:
    """Minutes of each move ``k - 1 -> k`` (``tips``/``angles`` have one row more than ``feeds``).

    ``angles`` are the rotary joints in degrees. Rapid moves (NaN feed) get NaN.
    """
    length = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    turn = np.linalg.norm(np.diff(angles, axis=0), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(length > ZERO_LENGTH, length / feeds, turn / rotary_feed)
    return np.where(np.isnan(feeds), np.nan, np.maximum(t, MIN_MOVE_TIME))


def units_per_minute(coords: FloatArray, angles: FloatArray, times: FloatArray) -> FloatArray:
    """G94 F word of each move: programmed XYZ length per minute, or deg/min for rotary-only moves."""
    d_xyz = np.linalg.norm(np.diff(coords, axis=0), axis=1)
    d_rot = np.linalg.norm(np.diff(angles, axis=0), axis=1)
    return np.where(d_xyz > ZERO_LENGTH, d_xyz, d_rot) / times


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
    """Programmed rows of a program: an approach row above pose 0, then every CL pose.

    ``coords`` are the programmed X, Y, Z (joint positions, or tips in part
    coordinates under TCP), ``angles`` the rotary joints (deg), ``tips`` the
    tool tip of every row in part coordinates, ``rapid`` per row, ``times``
    the minutes of every path move (NaN for rapids), ``safe_z`` the
    programmed clearance height.
    """

    coords: FloatArray
    angles: FloatArray
    tips: FloatArray
    axes: FloatArray
    rapid: NDArray[np.bool_]
    feeds: FloatArray
    times: FloatArray
    safe_z: float
    tcp: bool

    def inverse_time(self) -> FloatArray:
        """G93 F of each row (NaN for the approach row and rapids)."""
        return np.concatenate([[np.nan], 1.0 / self.times])

    def per_minute(self) -> FloatArray:
        """G94 F of each row (NaN for the approach row and rapids)."""
        return np.concatenate([[np.nan], units_per_minute(self.coords, self.angles, self.times)])


def orientation_arc(axes: FloatArray) -> FloatArray:
    """Accumulated angle (deg) between consecutive unit axes, starting at 0."""
    cos = np.clip(np.einsum("ij,ij->i", axes[1:], axes[:-1]), -1.0, 1.0)
    return np.degrees(np.concatenate([[0.0], np.cumsum(np.arccos(cos))]))


def block_table(poses: Poses, request: PostRequest, *, tcp: bool) -> BlockTable:
    """Rows to program for ``poses``: part coordinates when ``tcp``, else joint coordinates."""
    safe = float(post_value(request, "safe_height"))
    rotary_feed = float(post_value(request, "rotary_feed"))
    if poses.joints is not None:
        angles = np.vstack([poses.joints[:1, 3:5], poses.joints[:, 3:5]])
    else:  # no machine: the turn of the tool axis stands for the rotary motion
        assert tcp, "joint coordinates need a kinematics"
        angles = orientation_arc(np.vstack([poses.axes[:1], poses.axes]))[:, None]
    axes = np.vstack([poses.axes[:1], poses.axes])
    if tcp:
        safe_z = float(poses.tips[:, 2].max()) + safe
        approach = np.array([[poses.tips[0, 0], poses.tips[0, 1], safe_z]])
        coords = np.vstack([approach, poses.tips])
        tips = coords
    else:
        assert poses.kinematics is not None
        safe_z = float(poses.joints[:, 2].max()) + safe
        approach = poses.joints[:1].copy()
        approach[0, 2] = safe_z
        coords = np.vstack([approach[:, :3], poses.joints[:, :3]])
        tips = np.vstack([poses.kinematics.forward(approach)[0], poses.tips])
    feeds = feeds_of(poses.kinds, request)
    times = segment_times(tips, angles, feeds, rotary_feed)
    rapid = np.concatenate([[True], poses.kinds == MoveKind.RAPID])
    return BlockTable(coords, angles, tips, axes, rapid, np.concatenate([[np.nan], feeds]), times, safe_z, tcp)


def trim_number(value: float, decimals: int = 3) -> str:
    """A number without trailing zeros: ``12000`` or ``12000.5``."""
    text = f"{value:.{decimals}f}".rstrip("0").rstrip(".")
    return text if text not in ("", "-0") else "0"
