"""Registers csfc's built-in postprocessors (``[post] formats`` names).

Process data come from ``[post]``: ``feed``, ``plunge_feed``, ``spindle``,
``safe_height``, ``tool_number``, ``program_number`` and, optionally,
``rotary_feed`` (deg/min of moves that only turn the rotary axes, default
3600).
"""

from csfc_core import hookimpl

from .apt import AptClPost
from .gcode import FanucPost, LinuxcncPost
from .heidenhain import HeidenhainPost
from .sinumerik import SinumerikPost
from .table import CsvPost

POSTPROCESSORS = (LinuxcncPost, FanucPost, HeidenhainPost, SinumerikPost, AptClPost, CsvPost)

#: ezdxf takes a while to import: the DXF writer is loaded when a job uses it.
DXF_DESCRIPTION = "DXF drawing (.dxf): the tool-tip path as 3-D polylines, layers FEED and RAPID, millimetres"


@hookimpl
def csfc_register_posts(registry):
    for cls in POSTPROCESSORS:
        registry.add(cls)
    registry.add_lazy("dxf", DXF_DESCRIPTION, "csfc_post.dxf:DxfPost")
