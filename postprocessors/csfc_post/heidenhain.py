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
    ANGLE_DECIMALS,
    LENGTH_DECIMALS,
    CoordinateWords,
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
    """Heidenhain TNC conversational program with M128 (TCPM) on TCP machines."""

    name = "heidenhain"
    description = "Heidenhain TNC conversational (.h): BEGIN PGM, TOOL CALL, L blocks, M128 TCPM on TCP machines"
    extension = ".h"

    def write(self, request: PostRequest) -> bytes:
        poses = poses_of(request, need_kinematics=True)
        tcp = poses.tcp
        table = block_table(poses, request, tcp=tcp)
        xyz = CoordinateWords.build(table.coords, ("X", "Y", "Z"), LENGTH_DECIMALS, signed=True)
        rot = CoordinateWords.build(table.angles, poses.letters, ANGLE_DECIMALS, signed=True)
        xyz.force(~(xyz.any_changed() | rot.any_changed()))
        feed = format_column(np.nan_to_num(table.per_minute()), FEED_DECIMALS, "F")
        f_words = [" R0 FMAX" if r else f" R0 {f}" for r, f in zip(table.rapid.tolist(), feed)]
        moves = [f"L {b}" for b in join_blocks([*xyz.columns(), *rot.columns(), f_words])]

        number = int(post_value(request, "program_number"))
        tool, spindle = tool_and_spindle(request)
        safe = f"Z{table.safe_z:+.{LENGTH_DECIMALS}f}"
        mode = "part coordinates, M128 TCPM" if tcp else "joint coordinates"
        blocks = [
            f"; csfc {comment_text(request.job_name)}",
            f"; {machine_summary(poses, mode)}",
            f"; {comment_text(cutter_summary(request))}",
            f"TOOL CALL {tool} Z S{spindle}",
            f"L {safe} R0 FMAX M3",
            *(["M128"] if tcp else []),
            *moves,
            f"L {safe} R0 FMAX",
            *(["M129"] if tcp else []),
            "M5",
            "M30",
        ]
        lines = [f"0 BEGIN PGM {number} MM"]
        lines += [f"{k} {b}" for k, b in enumerate(blocks, start=1)]
        lines.append(f"{len(lines)} END PGM {number} MM")
        return lines_bytes(lines)
