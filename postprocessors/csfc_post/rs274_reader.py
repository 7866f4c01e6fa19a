"""Read an RS274 program (LinuxCNC, Fanuc style) back as the moves its controller makes.

The reader follows the modal state a controller keeps, for the subset the csfc
posts write and plain hand-written programs use:

* motion ``G0`` / ``G1`` with the axis words ``X Y Z A B C`` (modal: a block
  with any axis word is one move to the full modal position);
* ``G20`` / ``G21`` (inch / mm: only X, Y, Z are lengths), ``G90`` / ``G91``
  (absolute / incremental);
* ``G53`` (one block in machine coordinates) and ``G28`` / ``G30`` (return
  home) move axes in machine coordinates: those axes become unknown in part
  coordinates, and no row is recorded until X, Y and Z are known again;
* codes that do not move the tool are accepted and ignored (plane, cutter
  compensation and length offsets - csfc's joints are tool-tip positions with
  the length offset active -, work offsets, path-control modes, feed modes,
  canned-cycle cancel, dwell, F S T H D P Q words, M codes);
* ``M2`` / ``M30`` end the program.

Anything else (arcs, other canned cycles, parameters, expressions,
subroutines, U V W) is refused with the line number: a move that is not read
cannot be verified.

Examples
--------
>>> m = read_rs274(b"G21 G90\\nG0 X1 Y2 Z30 A0 C0\\nG1 Z0 F100\\nG91 G1 X5 C90\\nG53 G0 Z0\\nM2\\n", "p.ngc")
>>> m.positions.tolist()
[[1.0, 2.0, 30.0, 0.0, nan, 0.0], [1.0, 2.0, 0.0, 0.0, nan, 0.0], [6.0, 2.0, 0.0, 0.0, nan, 90.0]]
>>> m.rapid.tolist(), m.lines.tolist()
([True, False, False], [2, 3, 4])
"""

from __future__ import annotations

import re

import numpy as np

from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import ProgramMotion

_COMMENT = re.compile(r"\([^)]*\)|;.*$")
_WORD = re.compile(r"([A-Z])\s*([+-]?(?:\d+\.?\d*|\.\d+))")
_AXES = "XYZABC"
#: G codes that change nothing the reader follows (modal groups of plane, compensation, length
#: offset, work offset, path control, feed mode, canned-cycle cancel, dwell, Fanuc AI contour).
_QUIET_G = {4.0, 5.1, 17.0, 18.0, 19.0, 40.0, 43.0, 43.1, 43.4, 49.0, 61.0, 61.1, 64.0, 80.0, 93.0, 94.0, 95.0,
            54.0, 55.0, 56.0, 57.0, 58.0, 59.0, 59.1, 59.2, 59.3, 98.0, 99.0}
_QUIET_LETTERS = set("FSTHDPQMN")


def _refuse(source: str, line: int, what: str) -> InputError:
    return InputError(f"line {line}: {what} (the reader follows G0/G1 moves only)", source=source)


def read_rs274(data: bytes, source: str) -> ProgramMotion:
    """The moves of an RS274 program: positions in mm and degrees per move (see the module)."""
    text = data.decode("ascii", errors="replace")
    position = np.full(6, np.nan)
    motion: str | None = None
    scale, incremental = 1.0, False
    rows: list[np.ndarray] = []
    rapid: list[bool] = []
    lines: list[int] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = _COMMENT.sub("", raw.upper()).strip()
        if not line or line == "%":
            continue
        if re.match(r"O\d", line) and number <= 3:  # a Fanuc program number (O0001 ...)
            continue
        rest = _WORD.sub("", line).strip()
        if rest:
            raise _refuse(source, number, f"cannot read {rest.split()[0]!r}")
        machine_coordinates, ended = False, False
        target: dict[str, float] = {}
        for letter, value in _WORD.findall(line):
            x = float(value)
            if letter == "G":
                code = round(x, 1)
                if code in (0.0, 1.0):
                    motion = f"G{int(code)}"
                elif code in (20.0, 21.0):
                    scale = 25.4 if code == 20.0 else 1.0
                elif code in (90.0, 91.0):
                    incremental = code == 91.0
                elif code in (28.0, 30.0, 53.0):
                    machine_coordinates = True
                elif code not in _QUIET_G:
                    raise _refuse(source, number, f"G{value} is not read")
            elif letter in _AXES:
                target[letter] = x
            elif letter == "M" and x in (2.0, 30.0):
                ended = True
            elif letter not in _QUIET_LETTERS:
                raise _refuse(source, number, f"the word {letter}{value} is not read")
        if target and machine_coordinates:
            for letter in target:  # moved in machine coordinates: unknown in part coordinates
                position[_AXES.index(letter)] = np.nan
        elif target:
            if motion is None:
                raise _refuse(source, number, "an axis word before any G0 or G1")
            for letter, x in target.items():
                col = _AXES.index(letter)
                value = x * scale if col < 3 else x
                position[col] = position[col] + value if incremental else value
            if np.isfinite(position[:3]).all():
                rows.append(position.copy())
                rapid.append(motion == "G0")
                lines.append(number)
        if ended:
            break
    if not rows:
        raise InputError("has no move with X, Y and Z known", source=source)
    return ProgramMotion(np.array(rows), np.array(rapid, bool), np.array(lines, np.int64), source)
