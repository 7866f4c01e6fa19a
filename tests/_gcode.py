"""A small independent reader of the programs the posts write (tests only).

``parse_gcode`` follows RS274 modal state the way a controller does: G0/G1
motion, G93/G94 feed mode, G20/G21 units (only X, Y, Z are lengths), F,
coordinates X Y Z A B C (and Sinumerik ``A3=`` style assignments). Every
block with an axis word is one move carrying the full modal position.
``parse_canon`` reads the canonical calls of LinuxCNC's ``rs274 -g``;
``parse_heidenhain`` the ``L`` blocks of a TNC conversational program.
"""

from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass, field

import numpy as np

AXES = ("X", "Y", "Z", "A", "B", "C", "A3", "B3", "C3")
_WORD = re.compile(r"([A-Z][A-Z0-9]*=|[A-Z])\s*([+-]?(?:\d+\.?\d*|\.\d+))")
_COMMENT = re.compile(r"\([^)]*\)|;.*$")


@dataclass
class Move:
    line: int  # 1-based source line
    motion: str  # "G0" or "G1"
    position: dict[str, float]
    feed: float | None
    inverse_time: bool
    words: set[str] = field(default_factory=set)  # axis words written on the block

    def vector(self, names: tuple[str, ...]) -> np.ndarray:
        return np.array([self.position.get(n, np.nan) for n in names])


def parse_gcode(text: str) -> list[Move]:
    """The moves of a G-code program (LinuxCNC, Fanuc or Sinumerik style)."""
    motion, inverse_time, scale, feed = None, False, 1.0, None
    position: dict[str, float] = {}
    moves: list[Move] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = _COMMENT.sub("", raw.upper()).strip()
        if not line or line == "%":
            continue
        written: set[str] = set()
        for letter, value in _WORD.findall(line):
            letter = letter.rstrip("=")
            x = float(value)
            if letter == "G":
                code = round(x, 1)
                if code in (0, 1):
                    motion = f"G{int(code)}"
                elif code == 93:
                    inverse_time = True
                elif code == 94:
                    inverse_time = False
                elif code == 20:
                    scale = 25.4
                elif code in (21, 71):
                    scale = 1.0
            elif letter == "F":
                feed = x
            elif letter in AXES:
                position[letter] = x * scale if letter in ("X", "Y", "Z") else x  # angles never scale
                written.add(letter)
        if written and motion is not None:
            moves.append(Move(number, motion, dict(position), feed if motion == "G1" else None, inverse_time, written))
        if inverse_time:
            feed = None  # G93: F acts on its own block only
    return moves


_CANON = re.compile(r"(STRAIGHT_FEED|STRAIGHT_TRAVERSE|SET_FEED_RATE)\(([^)]*)\)")


def parse_canon(text: str) -> list[tuple[str, np.ndarray, float]]:
    """(call, [x, y, z, a, b, c], current feed rate) for every straight move of an rs274 canon file."""
    rate = 0.0
    out = []
    for line in text.splitlines():
        m = _CANON.search(line)
        if not m:
            continue
        call, args = m.group(1), [float(a) for a in m.group(2).split(",")]
        if call == "SET_FEED_RATE":
            rate = args[0]
        else:
            out.append((call, np.array(args[:6]), rate))
    return out


_HEID_WORD = re.compile(r"\b([XYZABC])([+-]\d+\.\d+)")


def parse_heidenhain(text: str) -> list[tuple[bool, dict[str, float], float | None]]:
    """(rapid, modal position, F) for every ``L`` block of a TNC program."""
    position: dict[str, float] = {}
    out = []
    for raw in text.splitlines():
        parts = raw.split(None, 1)
        if len(parts) < 2 or not parts[1].startswith("L "):
            continue
        body = parts[1]
        for letter, value in _HEID_WORD.findall(body):
            position[letter] = float(value)
        rapid = "FMAX" in body
        f = re.search(r"\bF(\d+\.?\d*)", body)
        out.append((rapid, dict(position), None if rapid or not f else float(f.group(1))))
    return out


# ----------------------------------------------------------- test CL paths
def unit_axes(polar_deg, azimuth_deg) -> np.ndarray:
    """Unit vectors at polar angles from +Z and azimuths from +X (degrees)."""
    p, a = np.radians(polar_deg), np.radians(azimuth_deg)
    return np.stack([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)], axis=-1)


#: A small hand-made CL path: rapid, plunge, feed moves with varying axes (one a pure
#: reorientation at a fixed tip), retract, rapid. (tip x, y, z, polar, azimuth, kind)
SAMPLE_ROWS = [
    (0.0, 0.0, 25.0, 0.0, 0.0, 0),
    (0.0, 0.0, 3.0, 0.0, 0.0, 1),
    (0.0, 0.0, 0.0, 0.0, 0.0, 2),
    (6.0, 1.0, 0.3, 8.0, 0.0, 2),
    (12.0, 3.0, 0.8, 15.0, 30.0, 2),
    (18.0, 6.0, 1.0, 22.0, 60.0, 2),
    (22.0, 10.0, 0.6, 25.0, 100.0, 2),
    (24.0, 15.0, 0.0, 20.0, 140.0, 2),
    (24.0, 15.0, 0.0, 24.0, 150.0, 2),
    (24.0, 15.0, 8.0, 24.0, 150.0, 3),
    (30.0, 20.0, 25.0, 24.0, 150.0, 0),
]

SAMPLE_POST = {
    "formats": ["linuxcnc"],
    "feed": 1000.0,
    "plunge_feed": 300.0,
    "spindle": 12000.0,
    "safe_height": 10.0,
    "tool_number": 3,
    "program_number": 1234,
}


def toolpath_from(tips, axes, kinds):
    """A Toolpath with CL data only (CC data NaN): what the posts read."""
    from csfc_core.contracts.model import Toolpath

    tips = np.asarray(tips, dtype=float)
    n = len(tips)
    nan3 = lambda: np.full((n, 3), np.nan)  # noqa: E731  (one array each: tests fill them in separately)
    return Toolpath(uv=np.full((n, 2), np.nan), points=nan3(), normals=nan3(), feed=nan3(),
                    kinds=np.asarray(kinds, dtype=np.int8), axes=np.asarray(axes, dtype=float), tips=tips)


def sample_toolpath():
    rows = np.array(SAMPLE_ROWS)
    return toolpath_from(rows[:, :3], unit_axes(rows[:, 3], rows[:, 4]), rows[:, 5].astype(int))


def sample_request(kinematics, toolpath=None, **post):
    from csfc_core.contracts.interfaces import PostRequest
    from csfc_core.contracts.model import Cutter

    return PostRequest(
        toolpath=toolpath if toolpath is not None else sample_toolpath(),
        cutter=Cutter("bull", radius=5.0, corner_radius=1.0, length=40.0),
        kinematics=kinematics,
        post={**SAMPLE_POST, **post},
        job_name="sample",
    )


def require_rs274() -> None:
    """Skip without LinuxCNC's ``rs274`` on a developer's machine; fail under CI, which installs it."""
    import pytest

    if shutil.which("rs274") is None:
        message = "LinuxCNC's rs274 interpreter is not installed (apt-get install linuxcnc-uspace)"
        if os.environ.get("CI"):
            pytest.fail(f"{message}, and CI must run the G-code checks")
        pytest.skip(message)
