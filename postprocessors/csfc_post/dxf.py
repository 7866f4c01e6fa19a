"""The tool-tip path as 3-D polylines in a DXF drawing (millimetres).

Each run of consecutive moves of one layer is one 3-D POLYLINE: layer
``FEED`` for cutting, plunge and retract moves, layer ``RAPID`` for rapid
moves. The drawing is byte-reproducible: ezdxf's date and GUID header
variables are written as fixed values (``write_fixed_meta_data_for_testing``),
the CLASSES section is filled in sorted order (ezdxf iterates a set there) and
entity handles are assigned in creation order.
"""

from __future__ import annotations

import io
from contextlib import contextmanager

import ezdxf
import numpy as np

from csfc_core.contracts.interfaces import Postprocessor, PostRequest
from csfc_core.contracts.model import MoveKind

from ._common import LENGTH_DECIMALS, poses_of, rounded

LAYERS = {"FEED": 3, "RAPID": 1}  # layer -> ACI colour (green, red)


@contextmanager
def _fixed_metadata():
    previous = ezdxf.options.write_fixed_meta_data_for_testing
    ezdxf.options.write_fixed_meta_data_for_testing = True
    try:
        yield
    finally:
        ezdxf.options.write_fixed_meta_data_for_testing = previous


def layer_runs(kinds: np.ndarray) -> list[tuple[str, int, int]]:
    """(layer, first point, last point + 1) of each polyline; move k arrives at point k.

    Examples
    --------
    >>> layer_runs(np.array([0, 1, 2, 2, 3, 0, 0]))
    [('FEED', 0, 5), ('RAPID', 4, 7)]
    """
    if len(kinds) < 2:
        return []
    layer = np.where(np.asarray(kinds[1:]) == MoveKind.RAPID, "RAPID", "FEED")
    breaks = np.flatnonzero(layer[1:] != layer[:-1]) + 1
    starts = np.concatenate([[0], breaks])
    ends = np.concatenate([breaks, [len(layer)]])
    return [(str(layer[s]), int(s), int(e) + 1) for s, e in zip(starts, ends)]


class DxfPost(Postprocessor):
    """3-D polylines of the tool-tip path on layers FEED and RAPID, in mm."""

    name = "dxf"
    description = "DXF drawing (.dxf): the tool-tip path as 3-D polylines, layers FEED and RAPID, millimetres"
    extension = ".dxf"

    def write(self, request: PostRequest) -> bytes:
        poses = poses_of(request, need_kinematics=False)
        tips = rounded(poses.tips, LENGTH_DECIMALS + 2)
        stream = io.StringIO()
        with _fixed_metadata():  # also while creating: ezdxf stamps its version marker then
            doc = ezdxf.new("R2010", units=4)  # 4 = millimetres ($INSUNITS); ezdxf's default is metres
            for name, colour in LAYERS.items():
                doc.layers.add(name, color=colour)
            msp = doc.modelspace()
            for layer, start, stop in layer_runs(poses.kinds):
                msp.add_polyline3d([tuple(p) for p in tips[start:stop].tolist()], dxfattribs={"layer": layer})
            # ezdxf adds the CLASS entries of the entity types in use by iterating a set, whose
            # order changes with Python's string hashing: add them in sorted order first
            # (add_class ignores names without a CLASS and names already added).
            for dxftype in sorted(doc.entitydb.dxf_types_in_use()):
                doc.classes.add_class(dxftype)
            doc.write(stream)
        return stream.getvalue().encode(doc.output_encoding)
