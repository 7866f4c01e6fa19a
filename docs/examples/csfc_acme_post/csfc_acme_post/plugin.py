"""The ``acme`` postprocessor: programs for the Acme CNC-5 controller.

The Acme CNC-5 (a fictional controller, the dialect of this tutorial) reads
one move per line in machine joint coordinates, and times each cutting move
instead of giving a feed rate (inverse-time feed: the controller moves all
five joints together and arrives after ``T`` seconds)::

    PROGRAM 1000 "plate"
    TOOL 1 FLAT R3.000
    SPINDLE 12000
    RAPID X.. Y.. Z.. A.. C..
    MOVE X.. Y.. Z.. A.. C.. T0.250
    ...
    SPINDLE OFF
    END

The rotary letters are the machine's (``A C`` on an A/C trunnion, ``B C`` on
a B/C one). ``T`` is the tool-tip path length divided by the feed of
``[post]`` (``feed`` for cutting, ``plunge_feed`` for plunges and retracts),
or the rotation divided by ``rotary_feed`` for moves that only turn.
"""

from __future__ import annotations

import numpy as np

from csfc_core import hookimpl
from csfc_core.contracts.errors import InputError
from csfc_core.contracts.interfaces import Postprocessor, PostRequest
from csfc_core.contracts.model import MoveKind, air_breaks

#: Shortest move time the controller accepts (s).
MIN_TIME_S = 0.001


def move_times(tips: np.ndarray, joints: np.ndarray, kinds: np.ndarray, post: dict) -> np.ndarray:
    """Seconds of the move arriving at each point (NaN for rapids and the first point)."""
    length = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    turn = np.linalg.norm(np.diff(joints[:, 3:], axis=0), axis=1)
    feed = np.where(kinds[1:] == MoveKind.FEED, post["feed"], post["plunge_feed"])
    seconds = np.where(length > 1e-9, length / feed, turn / post["rotary_feed"]) * 60.0
    seconds = np.maximum(seconds, MIN_TIME_S)
    seconds[kinds[1:] == MoveKind.RAPID] = np.nan
    return np.r_[np.nan, seconds]


class AcmePost(Postprocessor):
    """Acme CNC-5 program: joint coordinates with inverse-time (T seconds) moves."""

    name = "acme"
    description = "Acme CNC-5 (.acm): joint-coordinate MOVE lines with move times in seconds"
    extension = ".acm"

    def write(self, request: PostRequest) -> bytes:
        path, kin = request.toolpath, request.kinematics
        if kin is None:
            raise InputError("the acme postprocessor needs a machine ([machine] model)", field="post.formats")
        if path.tips is None or path.axes is None:
            raise InputError("the tool path has no orientation", field="post.formats")
        # (N, 5): X, Y, Z and the two rotary angles; a continuous axis unwinds at the rapids
        joints = kin.inverse(path.tips, path.axes, breaks=air_breaks(path.kinds))
        letters = [axis.letter for axis in kin.machine.rotary]
        seconds = move_times(path.tips, joints, path.kinds, request.post)
        cutter = request.cutter
        lines = [
            f'PROGRAM {request.post["program_number"]} "{request.job_name}"',
            f"TOOL {request.post['tool_number']} {cutter.kind.upper()} R{cutter.radius:.3f}",
            f"SPINDLE {request.post['spindle']:.0f}",
        ]
        for k, (x, y, z, r1, r2) in enumerate(joints):
            words = f"X{x:.3f} Y{y:.3f} Z{z:.3f} {letters[0]}{r1:.3f} {letters[1]}{r2:.3f}"
            if k == 0 or path.kinds[k] == MoveKind.RAPID:
                lines.append(f"RAPID {words}")
            else:
                lines.append(f"MOVE {words} T{seconds[k]:.3f}")
        lines += ["SPINDLE OFF", "END"]
        return ("\n".join(lines) + "\n").encode("ascii")


@hookimpl
def csfc_register_posts(registry):
    """Register the ``acme`` postprocessor."""
    registry.add(AcmePost)
