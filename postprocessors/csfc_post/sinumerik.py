"""Siemens Sinumerik programs (.mpf) with TRAORI and tool-orientation vectors.

Under ``TRAORI`` the controller's own five-axis transformation turns the
machine, so a block gives the tool tip in part coordinates and the unit tool
axis as the vector ``A3= B3= C3=`` (``ORIWKS``: in the workpiece frame): the
program does not depend on the chain. All three components are written
whenever one changes (unprogrammed components would be read as 0). When the
request carries a machine, its inverse kinematics still runs so unreachable
poses are reported before the program is written.
"""

from __future__ import annotations

import numpy as np

from csfc_core.contracts.interfaces import Postprocessor, PostRequest

from ._common import (
    LENGTH_DECIMALS,
    VECTOR_DECIMALS,
    CoordinateWords,
    block_table,
    changed_mask,
    comment_text,
    cutter_summary,
    join_blocks,
    lines_bytes,
    poses_of,
    post_value,
    quantized,
    tool_and_spindle,
    word_column,
    words,
)
from .gcode import FEED_DECIMALS


class SinumerikPost(Postprocessor):
    """Sinumerik 840D-style program: TRAORI, ORIWKS, G1 X Y Z A3= B3= C3= F."""

    name = "sinumerik"
    description = "Siemens Sinumerik (.mpf): TRAORI with A3/B3/C3 tool-orientation vectors in part coordinates"
    extension = ".mpf"

    def write(self, request: PostRequest) -> bytes:
        poses = poses_of(request, need_kinematics=False)
        table = block_table(poses, request, tcp=True)
        xyz = CoordinateWords.build(table.coords, ("X", "Y", "Z"), LENGTH_DECIMALS)
        ori = CoordinateWords.build(table.axes, ("A3=", "B3=", "C3="), VECTOR_DECIMALS, together=True)
        xyz.force(~(xyz.any_changed() | ori.any_changed()))
        g = np.where(table.rapid, "G0", "G1")
        g_words = words(g.tolist(), changed_mask(g))
        feed_rows = ~table.rapid
        f_values = table.per_minute()
        idx = np.flatnonzero(feed_rows)
        f_mask = np.zeros(len(f_values), bool)
        f_mask[idx] = changed_mask(quantized(f_values[idx], FEED_DECIMALS))
        moves = join_blocks([g_words, *xyz.columns(), *ori.columns(), word_column(f_values, FEED_DECIMALS, "F", f_mask)])

        number = int(post_value(request, "program_number"))
        tool, spindle = tool_and_spindle(request)
        safe = f"Z{table.safe_z:.{LENGTH_DECIMALS}f}"
        machine = poses.kinematics.machine.name if poses.kinematics is not None else "any"
        lines = [
            f"; csfc program {number}: {comment_text(request.job_name)}",
            f"; machine {comment_text(machine)}: TRAORI, tool tip and orientation vector in part coordinates",
            f"; {comment_text(cutter_summary(request))}",
            "G17 G40 G71 G90 G94",
            f"T{tool} D1",
            "M6",
            f"S{spindle} M3",
            "TRAORI",
            "ORIWKS",
            "ORIVECT",
            f"G0 {safe}",
            *moves,
            f"G0 {safe}",
            "TRAFOOF",
            "M5",
            "M30",
        ]
        return lines_bytes(lines)
