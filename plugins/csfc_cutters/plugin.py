"""Registers csfc's built-in cutter models: flat end, ball end, bull nose."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_cutters(registry):
    from .ball import BallCutter
    from .bull import BullCutter
    from .flat import FlatCutter

    registry.add(FlatCutter)
    registry.add(BallCutter)
    registry.add(BullCutter)
