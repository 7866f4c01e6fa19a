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
    VECTOR_DECIMALS,
    BlockTable,
    CoordinateWords,
    coolant_off,
    coolant_on,
    smoothing_tolerance,
    trim_number,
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
        moves = self.moves(table)
        number = int(post_value(request, "program_number"))
        tool, spindle = tool_and_spindle(request)
        safe = f"Z{table.safe_z / table.scale:.{table.length_decimals}f}"
        machine = poses.kinematics.machine.name if poses.kinematics is not None else "any"
        rotary = f"G0 SUPA {poses.letters[0]}0 {poses.letters[1]}0" if poses.kinematics is not None else None
        lines = [
            f"; csfc program {number}: {comment_text(request.job_name)}",
            f"; machine {comment_text(machine)}: TRAORI, tool tip and orientation vector in part coordinates",
            f"; {comment_text(cutter_summary(request))}",
            f"G17 G40 {'G700' if table.scale != 1.0 else 'G710'} G90 G94",
            str(post_value(request, "work_offset")),
            f"T{tool} D1",
            "M6",
            f"S{spindle} M3",
            *coolant_on(request),
            f"CYCLE832({trim_number(smoothing_tolerance(request) / table.scale, 6)},_ORI_FINISH,1)",
            "TRAORI",
            "ORIWKS",
            "ORIVECT",
            f"G0 {safe}",
            *moves,
            "CYCLE832(0,_OFF,1)",
            "TRAFOOF",
            *coolant_off(request),
            "M5",
            "G0 SUPA Z0 D0",
            "G0 SUPA X0 Y0",
            *([rotary] if rotary else []),
            "M30",
        ]
        return lines_bytes(lines)

    @staticmethod
    def moves(table: BlockTable) -> list[str]:
        """G0/G1 blocks: tip, orientation vector (all three components when one changes), modal F."""
        xyz_values, _ = table.written()
        xyz = CoordinateWords.build(xyz_values, ("X", "Y", "Z"), table.length_decimals)
        ori = CoordinateWords.build(table.axes, ("A3=", "B3=", "C3="), VECTOR_DECIMALS, together=True)
        xyz.force(~(xyz.any_changed() | ori.any_changed()))
        g = np.where(table.rapid, "G0", "G1")
        g_words = words(g.tolist(), changed_mask(g))
        f_values = table.per_minute(FEED_DECIMALS)
        idx = np.flatnonzero(~table.rapid)
        f_mask = np.zeros(len(f_values), bool)
        f_mask[idx] = changed_mask(quantized(f_values[idx], FEED_DECIMALS))
        f_words = word_column(f_values, FEED_DECIMALS, "F", f_mask)
        return join_blocks([g_words, *xyz.columns(), *ori.columns(), f_words])
