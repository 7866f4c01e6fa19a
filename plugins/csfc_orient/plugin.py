"""Registers csfc's built-in orientation policy."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_orientations(registry):
    from .gouge_free import GougeFreeOrientation

    registry.add(GougeFreeOrientation)
