"""Heidenhain TNC conversational (Klartext) programs (.h).

``BEGIN PGM <program_number> MM`` ... ``END PGM``, numbered blocks,
``TOOL CALL <tool> Z S<spindle>``, straight lines ``L X+.. Y+.. Z+.. <rotary> R0
F..`` (``FMAX`` for rapids, written on every block because FMAX acts on its
block only). On a TCP machine ``M128`` keeps the tool tip on the programmed
part coordinates while the rotary axes turn (cancelled by ``M129``); without
TCP the blocks carry joint coordinates and F is scaled per block so the tip
moves at the programmed feed (see :mod:`csfc_post._common`).
"""

from __future__ import annotations

import numpy as np

from csfc_core.contracts.interfaces import Postprocessor, PostRequest

from ._common import (
    BlockTable,
    CoordinateWords,
    coolant_off,
    coolant_on,
    smoothing_tolerance,
    block_table,
    comment_text,
    cutter_summary,
    format_column,
    join_blocks,
    lines_bytes,
    machine_summary,
    poses_of,
    post_value,
    tool_and_spindle,
)

FEED_DECIMALS = 3


class HeidenhainPost(Postprocessor):
    """Heidenhain TNC conversational program with M128 (TCPM) on TCP machines.

    Layout: ``BEGIN PGM``; the preset (``CYCL DEF 247``, ``Q339`` = the work
    offset's number, G54 = 1); ``TOOL CALL``; the tolerance cycle
    ``CYCL DEF 32``; retract, spindle and coolant; the path; the retract;
    coolant and spindle off; the return to the machine datum (``M91``: Z, then
    X Y, then the rotary axes); ``M30``; ``END PGM``.
    """

    name = "heidenhain"
    description = "Heidenhain TNC conversational (.h): BEGIN PGM, TOOL CALL, L blocks, M128 TCPM on TCP machines"
    extension = ".h"

    def write(self, request: PostRequest) -> bytes:
        poses = poses_of(request, need_kinematics=True)
        tcp = poses.tcp
        table = block_table(poses, request, tcp=tcp)
        moves = self.moves(table, poses.letters)
        number = int(post_value(request, "program_number"))
        tool, spindle = tool_and_spindle(request)
        digits = table.length_decimals
        safe = f"Z{table.safe_z / table.scale:+.{digits}f}"
        unit = "INCH" if table.scale != 1.0 else "MM"
        mode = "part coordinates, M128 TCPM" if tcp else "joint coordinates"
        preset = int(str(post_value(request, "work_offset"))[1:]) - 53
        a, b = poses.letters
        blocks = [
            f"; csfc {comment_text(request.job_name)}",
            f"; {machine_summary(poses, mode)}",
            f"; {comment_text(cutter_summary(request))}",
            "CYCL DEF 247 DATUM SETTING ~",
            f"  Q339=+{preset} ;DATUM NUMBER",
            f"TOOL CALL {tool} Z S{spindle}",
            "CYCL DEF 32.0 TOLERANCE",
            f"CYCL DEF 32.1 T{smoothing_tolerance(request) / table.scale:.{digits + 1}f}",
            f"L {safe} R0 FMAX M3",
            *coolant_on(request),
            *(["M128"] if tcp else []),
            *moves,
            *(["M129"] if tcp else []),
            *coolant_off(request),
            "M5",
            "L Z+0 R0 FMAX M91",
            "L X+0 Y+0 R0 FMAX M91",
            f"L {a}+0 {b}+0 R0 FMAX M91",
            "M30",
        ]
        lines = [f"0 BEGIN PGM {number} {unit}"]
        lines += [f"{k} {b}" for k, b in enumerate(blocks, start=1)]
        lines.append(f"{len(lines)} END PGM {number} {unit}")
        return lines_bytes(lines)

    @staticmethod
    def moves(table: BlockTable, letters: tuple[str, str]) -> list[str]:
        """``L`` blocks of every row: changed coordinates, ``R0 FMAX`` on rapids, else ``R0 F..``."""
        xyz_values, angle_values = table.written()
        xyz = CoordinateWords.build(xyz_values, ("X", "Y", "Z"), table.length_decimals, signed=True)
        rot = CoordinateWords.build(angle_values, letters, table.angle_decimals, signed=True)
        xyz.force(~(xyz.any_changed() | rot.any_changed()))
        feed = format_column(np.nan_to_num(table.per_minute(FEED_DECIMALS)), FEED_DECIMALS, "F")
        f_words = [" R0 FMAX" if r else f" R0 {f}" for r, f in zip(table.rapid.tolist(), feed)]
        return [f"L {b}" for b in join_blocks([*xyz.columns(), *rot.columns(), f_words])]
