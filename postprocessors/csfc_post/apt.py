"""APT CLDATA (.cl): the machine-independent cutter-location file, and a reader for it.

Written statements::

    PARTNO/<job> <program number>
    UNITS/MM
    MULTAX/ON
    CUTTER/d, r, e, f, a, b, h        (APT seven-parameter cutter, mm and degrees)
    LOADTL/<tool>
    SPINDL/RPM, <speed>, CLW
    RAPID                             (the next GOTO only)
    FEDRAT/MMPM, <feed>               (modal, written when the feed changes)
    PPRINT/CSFC <KIND>                (move kind of the following GOTOs: PLUNGE, FEED, RETRACT)
    GOTO/x, y, z, i, j, k             (tool tip and unit tool axis in part coordinates, mm)
    SPINDL/OFF
    END
    FINI

:func:`read_cldata` reads this back, and CLDATA of other systems as far as
``GOTO``, ``FROM``, ``RAPID``, ``FEDRAT``, ``UNITS`` (only lengths are scaled
for inches: tool axes are directions) and ``$`` continuation lines go.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import Postprocessor, PostRequest
from csfc_core.contracts.model import MoveKind, Toolpath

from ._common import (
    LENGTH_DECIMALS,
    VECTOR_DECIMALS,
    comment_text,
    feeds_of,
    format_column,
    lines_bytes,
    poses_of,
    post_value,
)

FloatArray = NDArray[np.float64]

_KIND_NAMES = {MoveKind.PLUNGE: "PLUNGE", MoveKind.FEED: "FEED", MoveKind.RETRACT: "RETRACT"}


def cutter_statement(request: PostRequest) -> str:
    """``CUTTER/d, r, e, f, a, b, h`` for a flat, ball or bull-nose cutter."""
    c = request.cutter
    r = c.corner_radius
    e = c.radius - r  # corner centre: distance from the axis ...
    f = r  # ... and height above the tip
    values = (c.diameter, r, e, f, 0.0, 0.0, c.length)
    return "CUTTER/" + ", ".join(f"{v:.{LENGTH_DECIMALS}f}" for v in values)


class AptClPost(Postprocessor):
    """APT CLDATA: tool tips and unit tool axes in part coordinates (GOTO/x,y,z,i,j,k)."""

    name = "apt-cl"
    description = "APT CLDATA (.cl): GOTO/x,y,z,i,j,k tool tips and axes in part coordinates, mm"
    extension = ".cl"

    def read(self, data: bytes, source: str) -> Toolpath:
        """The CL path of a CLDATA file: tips, unit axes and move kinds (no CC points)."""
        tips, axes, kinds, _ = read_cldata(data.decode("utf-8", errors="replace"))
        if len(tips) < 2:
            raise InputError("has fewer than two GOTO statements", source=source)
        step = np.diff(tips, axis=0, append=tips[-1:] + (tips[-1:] - tips[-2:-1]))
        length = np.linalg.norm(step, axis=1, keepdims=True)
        feed = np.divide(step, length, out=np.zeros_like(step), where=length > 0)
        uv = np.full((len(tips), 2), np.nan)  # CLDATA carries no cutter-contact points
        return Toolpath(uv, tips, axes, feed, kinds, axes=axes, tips=tips, info={"source": source})

    def write(self, request: PostRequest) -> bytes:
        poses = poses_of(request, need_kinematics=False)
        n = len(poses)
        kinds = poses.kinds
        feeds = feeds_of(kinds, request)
        cols = [format_column(poses.tips[:, c], LENGTH_DECIMALS) for c in range(3)]
        cols += [format_column(poses.axes[:, c], VECTOR_DECIMALS) for c in range(3)]
        gotos = ["GOTO/" + ", ".join(row) for row in zip(*cols)]
        feed_text = format_column(np.nan_to_num(feeds), LENGTH_DECIMALS)
        number = int(post_value(request, "program_number"))
        tool = int(post_value(request, "tool_number"))
        spindle = float(post_value(request, "spindle"))
        lines = [
            f"PARTNO/{comment_text(request.job_name)[:60]} {number}",
            "UNITS/MM",
            "MULTAX/ON",
            cutter_statement(request),
            f"LOADTL/{tool}",
            f"SPINDL/RPM, {spindle:.{LENGTH_DECIMALS}f}, CLW",
        ]
        current_feed, current_kind = None, None
        kinds_list = kinds.tolist()
        for k in range(n):
            kind = kinds_list[k]
            if kind == MoveKind.RAPID:
                lines.append("RAPID")
            else:
                if feed_text[k] != current_feed:
                    lines.append(f"FEDRAT/MMPM, {feed_text[k]}")
                    current_feed = feed_text[k]
                if kind != current_kind:
                    lines.append(f"PPRINT/CSFC {_KIND_NAMES[MoveKind(kind)]}")
                    current_kind = kind
            lines.append(gotos[k])
        lines += ["SPINDL/OFF", "END", "FINI"]
        return lines_bytes(lines)


# ------------------------------------------------------------------ reader
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def _statements(text: str):
    """(line number, major word, [arguments]) per statement; ``$$`` comments, ``$`` continuations."""
    pending, start = "", 0
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("$$", 1)[0].rstrip()
        if not pending:
            start = number
        if line.endswith("$"):
            pending += line[:-1] + " "
            continue
        line, pending = (pending + line).strip(), ""
        if not line:
            continue
        major, _, rest = line.partition("/")
        yield start, major.strip().upper(), [a.strip() for a in rest.split(",")] if rest.strip() else []


def read_cldata(source: str | Path) -> tuple[FloatArray, FloatArray, NDArray[np.int8], FloatArray]:
    """Read APT CLDATA: ``(tips (N, 3) mm, axes (N, 3) unit, kinds (N,) MoveKind, feeds (N,) mm/min)``.

    ``source`` is a file path or the CLDATA text itself. Feeds are NaN for
    rapid moves and before the first FEDRAT; a 3-value GOTO keeps the
    previous tool axis (+Z at first).

    Examples
    --------
    >>> tips, axes, kinds, feeds = read_cldata("UNITS/MM\\nRAPID\\nGOTO/1,2,3,0,0,1\\n"
    ...     "FEDRAT/MMPM,500\\nGOTO/1,2,0,0.6,0,0.8\\nFINI\\n")
    >>> tips.tolist(), axes[1].tolist(), kinds.tolist(), feeds.tolist()
    ([[1.0, 2.0, 3.0], [1.0, 2.0, 0.0]], [0.6, 0.0, 0.8], [0, 2], [nan, 500.0])
    """
    if isinstance(source, Path) or ("\n" not in source and Path(source).is_file()):
        where = str(source)
        try:
            text = Path(source).read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            raise InputError(f"cannot read CL file: {exc.strerror}", source=where) from None
    else:
        where, text = "CLDATA", source
    scale = 1.0
    axis = np.array([0.0, 0.0, 1.0])
    feed = np.nan
    rapid_next = False
    kind = MoveKind.FEED
    tips, axes, kinds, feeds = [], [], [], []
    for line, major, args in _statements(text):
        if major in ("GOTO", "FROM"):
            nums = args
            if len(nums) not in (3, 6) or not all(_NUMBER.match(a) for a in nums):
                raise InputError(f"{major} needs 3 or 6 numbers, got {'/'.join(args) or 'none'}", source=where, field=f"line {line}")
            values = [float(a) for a in nums]
            if len(values) == 6:
                axis = np.array(values[3:])
                norm = float(np.linalg.norm(axis))
                if not np.isfinite(norm) or norm < 1e-9:
                    raise InputError("tool axis (i, j, k) is zero", source=where, field=f"line {line}")
                axis = axis / norm
            tips.append(np.array(values[:3]) * scale)
            axes.append(axis)
            is_rapid = rapid_next or major == "FROM"
            kinds.append(MoveKind.RAPID if is_rapid else kind)
            feeds.append(np.nan if is_rapid else feed)
            rapid_next = False
        elif major == "RAPID":
            rapid_next = True
        elif major == "FEDRAT":
            value = [a for a in args if _NUMBER.match(a)]
            if not value:
                raise InputError("FEDRAT without a feed value", source=where, field=f"line {line}")
            unit = [a.upper() for a in args if not _NUMBER.match(a)]
            inch_feed = "IPM" in unit or (scale != 1.0 and "MMPM" not in unit)
            feed = float(value[0]) * (25.4 if inch_feed else 1.0)
        elif major == "UNITS":
            unit = args[0].upper() if args else "MM"
            if unit not in ("MM", "INCHES", "INCH"):
                raise InputError(f"unknown UNITS/{unit}", source=where, field=f"line {line}")
            scale = 1.0 if unit == "MM" else 25.4
        elif major == "PPRINT" and args:
            words = args[0].upper().split()
            if len(words) == 2 and words[0] == "CSFC" and words[1] in ("PLUNGE", "FEED", "RETRACT"):
                kind = MoveKind[words[1]]
        elif major == "FINI":
            break
    if not tips:
        raise InputError("no GOTO statements", source=where)
    return (
        np.array(tips, dtype=float),
        np.array(axes, dtype=float),
        np.array(kinds, dtype=np.int8),
        np.array(feeds, dtype=float),
    )
