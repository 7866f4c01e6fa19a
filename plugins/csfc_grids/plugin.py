"""Registers csfc's built-in grids plugins."""

from csfc_core import hookimpl


@hookimpl
def csfc_register_grids(registry):
    """Nothing registered yet: the grids plugins are being built."""
