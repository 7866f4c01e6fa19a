"""The CL path as CSV: one row per pose, fixed precision.

Columns: ``index, kind, x, y, z, i, j, k, feed`` (tool tip and unit tool axis
in part coordinates, feed in mm/min, empty for rapids), followed by the
machine joints ``X, Y, Z`` and the two rotary letters when the request
carries a machine.
"""

from __future__ import annotations

import numpy as np

from csfc_core.contracts.interfaces import Postprocessor, PostRequest
from csfc_core.contracts.model import MoveKind

from ._common import ANGLE_DECIMALS, LENGTH_DECIMALS, VECTOR_DECIMALS, feeds_of, format_column, lines_bytes, poses_of


class CsvPost(Postprocessor):
    """CSV table of the CL path (and the joints when a machine is given)."""

    name = "csv"
    description = "CSV table (.csv): tool tip, tool axis, move kind and feed per pose, plus machine joints"
    extension = ".csv"

    def write(self, request: PostRequest) -> bytes:
        poses = poses_of(request, need_kinematics=False)
        n = len(poses)
        header = ["index", "kind", "x", "y", "z", "i", "j", "k", "feed"]
        cols = [list(map(str, range(n))), [MoveKind(k).name.lower() for k in poses.kinds.tolist()]]
        cols += [format_column(poses.tips[:, c], LENGTH_DECIMALS) for c in range(3)]
        cols += [format_column(poses.axes[:, c], VECTOR_DECIMALS) for c in range(3)]
        feeds = feeds_of(poses.kinds, request)
        feed_text = format_column(np.nan_to_num(feeds), LENGTH_DECIMALS)
        cols.append(["" if np.isnan(f) else t for f, t in zip(feeds.tolist(), feed_text)])
        if poses.joints is not None:
            header += ["X", "Y", "Z", *poses.letters]
            cols += [format_column(poses.joints[:, c], LENGTH_DECIMALS) for c in range(3)]
            cols += [format_column(poses.joints[:, c], ANGLE_DECIMALS + 1) for c in (3, 4)]
        return lines_bytes([",".join(header), *map(",".join, zip(*cols))])
