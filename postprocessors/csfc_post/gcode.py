"""RS274 G-code for LinuxCNC and Fanuc-style controllers.

Coordinates and feed mode follow the machine's tool-centre-point flag:

* TCP off (the default machines): X, Y, Z and the rotary words are *joint*
  positions from the inverse kinematics, so the controller needs no 5-axis
  kinematics (LinuxCNC trivial kinematics, Fanuc without G43.4). Feed moves
  are written in **G93 inverse time** with an F on every G1: the tool tip
  then moves at the programmed feed whatever the rotary axes do, which G94
  cannot express when rotary and linear joints move together (LinuxCNC
  applies G94 F to the XYZ joint motion only).
* TCP on: X, Y, Z are the tool tip in part coordinates and the rotary words
  the same joint angles; LinuxCNC needs its trt kinematics active (type 0 of
  ``xyzac-trt-kins``), Fanuc gets ``G43.4``. Feeds are G94 mm/min (deg/min
  on a pure rotary move, as RS274 defines it).

The program starts safe (``G17 G21 G40 G49 G80 G90 G94``, tool change,
length offset, spindle on, retract to the safe height, position above the
first pose) and ends safe (retract, spindle off, M2/M30). Lengths carry 4
decimals (mm, G21 always: rotary words are degrees and never pass through a
length conversion), angles 5 decimals for LinuxCNC (the tool axis then
round-trips to 1e-7 rad) and 4 for Fanuc (the IS-C increment).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from csfc_core.contracts.interfaces import Postprocessor, PostRequest, ProgramMotion

from ._common import (
    LENGTH_DECIMALS,
    BlockTable,
    coolant_off,
    coolant_on,
    smoothing_tolerance,
    CoordinateWords,
    block_table,
    changed_mask,
    comment_text,
    cutter_summary,
    join_blocks,
    lines_bytes,
    machine_summary,
    poses_of,
    post_value,
    quantized,
    tool_and_spindle,
    word_column,
    words,
)
from .rs274_reader import read_rs274

#: Decimals of inverse-time F (1/min) and of G94 F (mm/min).
INVERSE_TIME_DECIMALS = 5
FEED_DECIMALS = 3


def motion_blocks(table: BlockTable, letters: tuple[str, str], *, inverse_time: bool) -> list[str]:
    """One block per row of ``table``: modal G0/G1, changed coordinate words, F.

    Every block carries at least one axis word (a repeated pose repeats X), so
    each row is one motion of the interpreter.
    """
    xyz_values, angle_values = table.written()
    xyz = CoordinateWords.build(xyz_values, ("X", "Y", "Z"), table.length_decimals)
    rot = CoordinateWords.build(angle_values, letters, table.angle_decimals)
    nothing = ~(xyz.any_changed() | rot.any_changed())
    xyz.force(nothing)
    g = np.where(table.rapid, "G0", "G1")
    g_words = words(g.tolist(), changed_mask(g))
    feed_rows = ~table.rapid
    if inverse_time:
        f_values, decimals = table.inverse_time(INVERSE_TIME_DECIMALS), INVERSE_TIME_DECIMALS
        f_mask = feed_rows  # G93 needs F on every G1
    else:
        f_values, decimals = table.per_minute(FEED_DECIMALS), FEED_DECIMALS
        # F is modal across rapids: compare each feed block with the previous feed block.
        idx = np.flatnonzero(feed_rows)
        f_mask = np.zeros(len(f_values), bool)
        f_mask[idx] = changed_mask(quantized(f_values[idx], decimals))
    f_words = word_column(f_values, decimals, "F", f_mask)
    return join_blocks([g_words, *xyz.columns(), *rot.columns(), f_words])


class GcodePost(Postprocessor):
    """Shared layout of the RS274 dialects.

    The program: header comments; ``G17 G21|G20 G40 G49 G80 G90 G94``; the
    work offset; tool change, length offset and retract to the clearance;
    the controller's smoothing mode; spindle and coolant; the rapid above
    pose 0; the path (G93 in joint programs); the retract; coolant and
    spindle off; the return home (Z first, then X Y, then the rotary axes)
    and the program end.
    """

    # Each dialect sets its own (no default that one of them could silently inherit).
    extension: ClassVar[str]
    angle_decimals: ClassVar[int]

    def read_motion(self, data: bytes, source: str) -> ProgramMotion:
        """The program's G0/G1 moves (:func:`csfc_post.rs274_reader.read_rs274`)."""
        return read_rs274(data, source)

    def write(self, request: PostRequest) -> bytes:
        poses = poses_of(request, need_kinematics=True)
        tcp = poses.tcp
        table = block_table(poses, request, tcp=tcp, angle_decimals=self.angle_decimals)
        motions = motion_blocks(table, poses.letters, inverse_time=not tcp)
        tool, spindle = tool_and_spindle(request)
        safe = f"{table.safe_z / table.scale:.{table.length_decimals}f}"
        mode = "part coordinates, TCP" if tcp else "joint coordinates, G93 inverse time"
        units = "G20" if table.scale != 1.0 else "G21"
        head = [
            *self.opening(request),
            f"({machine_summary(poses, mode)})",
            f"({comment_text(cutter_summary(request))}, tool {tool})",
            f"G17 {units} G40 G49 G80 G90 G94",
            str(post_value(request, "work_offset")),
            f"T{tool} M6",
            *self.length_offset(tool, tcp, safe),  # ends with the retract to the safe height
            *self.smoothing(request, table.scale),
            f"S{spindle} M3",
            *coolant_on(request),
        ]
        body = [motions[0], *(["G93"] if not tcp else []), *motions[1:]]
        tail = [
            *(["G94"] if not tcp else []),
            *self.smoothing_off(request),
            *coolant_off(request),
            "M5",
            *self.return_home(poses.letters),
            *self.closing(tcp),
        ]
        return lines_bytes([*head, *body, *tail])

    # ---- dialect hooks
    def opening(self, request: PostRequest) -> list[str]:
        raise NotImplementedError

    def length_offset(self, tool: int, tcp: bool, safe: str) -> list[str]:
        raise NotImplementedError

    def smoothing(self, request: PostRequest, scale: float) -> list[str]:
        return []

    def smoothing_off(self, request: PostRequest) -> list[str]:
        return []

    def return_home(self, letters: tuple[str, str]) -> list[str]:
        raise NotImplementedError

    def closing(self, tcp: bool) -> list[str]:
        raise NotImplementedError


class LinuxcncPost(GcodePost):
    """LinuxCNC (.ngc): G93 joint-space moves, or trt/TCP part coordinates; checked with ``rs274 -g``."""

    name = "linuxcnc"
    description = "LinuxCNC G-code (.ngc): G93 inverse-time joint moves, or part coordinates with TCP kinematics"
    extension = ".ngc"
    angle_decimals = 5

    def opening(self, request):
        number = int(post_value(request, "program_number"))
        return [f"(csfc program {number}: {comment_text(request.job_name)})"]

    def length_offset(self, tool, tcp, safe):
        # TCP comes from the INI's kinematics module; G43 is the ordinary length offset either way.
        return [f"G43 H{tool}", f"G0 Z{safe}"]

    def smoothing(self, request, scale):
        # Path blending: the trajectory planner keeps within P of the programmed path.
        return [f"G64 P{smoothing_tolerance(request) / scale:.{LENGTH_DECIMALS + 1}f}"]

    def return_home(self, letters):
        # G53: machine coordinates; machine zero is the home of every axis.
        return ["G53 G0 Z0", "G53 G0 X0 Y0", f"G53 G0 {letters[0]}0 {letters[1]}0"]

    def closing(self, tcp):
        return ["M2"]


class FanucPost(GcodePost):
    """Fanuc-style G-code (.nc): G43.4 tool-centre-point control on TCP machines."""

    name = "fanuc"
    description = "Fanuc-style G-code (.nc): G43.4 TCP on TCP machines, else G93 inverse-time joint moves"
    extension = ".nc"
    angle_decimals = 4

    def write(self, request: PostRequest) -> bytes:
        return b"%\n" + super().write(request) + b"%\n"

    def opening(self, request):
        number = int(post_value(request, "program_number"))
        return [f"O{number:04d} ({comment_text(request.job_name).upper()[:32]})"]

    def length_offset(self, tool, tcp, safe):
        return [f"G0 {'G43.4' if tcp else 'G43'} H{tool} Z{safe}"]

    def smoothing(self, request, scale):
        # AI contour control (look-ahead, smoothing within the machine's tolerance parameters).
        return ["G05.1 Q1"] if post_value(request, "fanuc_smoothing") else []

    def smoothing_off(self, request):
        return ["G05.1 Q0"] if post_value(request, "fanuc_smoothing") else []

    def return_home(self, letters):
        # G28 through the current point (G91 X0 = no intermediate move): Z first.
        return ["G91 G28 Z0", "G28 X0 Y0", f"G28 {letters[0]}0 {letters[1]}0", "G90"]

    def closing(self, tcp):
        return ["G49", "M30"]
